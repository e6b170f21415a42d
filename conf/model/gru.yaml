# A GRU over history_ms of past wrench, read every 3rd sample (30 ms steps: 11 recurrent steps
# bound single-sample latency); the last hidden state predicts the twist.
name: gru
kind: neural
history_ms: 300
net: {arch: gru, hidden: 48, layers: 1, stride: 3}
optimizer: {name: adamw, lr: 0.003, weight_decay: 0.0001}
batch_size: 256
max_epochs: 200
patience: 15
min_delta: 0.001         # an epoch counts as better only by this much (z-scored MSE)
