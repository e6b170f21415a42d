# Causal temporal convolutions (dilations double until the field covers history_ms).
name: tcn
kind: neural
history_ms: 300
net: {arch: tcn, channels: 24, kernel: 4, activation: relu, dropout: 0.0}
optimizer: {name: adamw, lr: 0.003, weight_decay: 0.0001}
batch_size: 512
max_epochs: 120
patience: 10
min_delta: 0.001         # an epoch counts as better only by this much (z-scored MSE)
