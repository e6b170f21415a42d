# @package _global_
# Only question Q2.
study:
  questions: [q2]
