# The study's network: 3 x 100 sigmoid, RMSprop lr 1e-3, MSE, batch 32, 3200-epoch budget.
# Early stopping ends it once validation loss has stopped improving and keeps the best epoch's
# weights; `model.patience=null model.restore_best=false` spends the whole budget and keeps the
# last epoch's weights, as the study did.
name: thesis_mlp
kind: neural
history_ms: 0
net: {arch: mlp, hidden: [100, 100, 100], activation: sigmoid, dropout: 0.0}
optimizer: {name: rmsprop, lr: 0.001}
batch_size: 32
max_epochs: 3200
patience: 20
min_delta: 0.001         # an epoch counts as better only by this much (z-scored MSE)
restore_best: true       # keep the best validation epoch's weights
