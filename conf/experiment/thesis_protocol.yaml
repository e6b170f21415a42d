# @package _global_
# One decoder trained exactly as the study trained its own: the 3×100 sigmoid MLP on a random
# 80/20 split of samples, the whole 3200-epoch budget, last epoch's weights kept.
#   hhi-ml train experiment=thesis_protocol data.participant=P03
# (Its test score is inflated by near-copies of test samples in the training set; see the README.)
defaults:
  - override /model: thesis_mlp
model:
  patience: null
  restore_best: false
data:
  split:
    kind: thesis
