# @package _global_
# Only question Q0_1.
study:
  questions: [q0_1]
