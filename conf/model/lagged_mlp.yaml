# An MLP over a window of past wrench samples.
name: lagged_mlp
kind: neural
history_ms: 200
net: {arch: mlp, hidden: [128, 128], activation: silu, dropout: 0.0}
optimizer: {name: adamw, lr: 0.001, weight_decay: 0.0001}
batch_size: 128
max_epochs: 300
patience: 20
min_delta: 0.001         # an epoch counts as better only by this much (z-scored MSE)
