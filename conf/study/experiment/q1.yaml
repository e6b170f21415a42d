# @package _global_
# Only question Q1.
study:
  questions: [q1]
