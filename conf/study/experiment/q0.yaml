# @package _global_
# Only question Q0.
study:
  questions: [q0]
