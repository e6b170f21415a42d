# @package _global_
# Every question with the default decoder (mlp) on held-out trials.
study:
  questions: [q0, q0_1, q1, q2, q3]
