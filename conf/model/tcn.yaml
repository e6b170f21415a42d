# Causal temporal convolutions (dilations double until the field covers history_ms).
name: tcn
kind: neural
history_ms: 300
net: {arch: tcn, channels: 32, kernel: 3, activation: relu, dropout: 0.1}
optimizer: {name: adamw, lr: 0.002, weight_decay: 0.0001}
batch_size: 256
max_epochs: 200
patience: 15
