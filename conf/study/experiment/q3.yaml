# @package _global_
# Only question Q3: decoded velocities on a simulated robot, open loop and with the leader in the loop.
study:
  questions: [q3]
