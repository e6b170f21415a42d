# @package _global_
# The study's exact protocol, for comparison: thesis_mlp on a random 80/20 split of samples.
# (Its numbers are inflated by near-duplicate neighbours across the split; see README.)
defaults:
  - override /model: thesis_mlp
study:
  questions: [q0, q0_1, q1, q2]
  name: ${study.profile_name}-thesis   # quick-thesis, full-thesis: apart from the decoders on held-out trials
data:
  split:
    kind: thesis
