# The safety envelope for a base following a person at walking speed (docs/serve.md).
# Review every value for your robot before serving: these are what it may do.
# Acceleration and jerk equal the shaper's (conf/shaper/default.yaml), so in `run` the robot
# does what playback measured and the envelope bounds velocity, stops and states; lower them
# here for a heavier base, never raise them above what the base can brake.
linear:                        # v, m/s (as diff_drive_controller's linear.x)
  max_velocity: 1.5            # brisk walking; the study's window rarely exceeds it
  min_velocity: -0.3           # reversing is slow: the follower walks forwards
  max_acceleration: 3.0        # m/s²
  max_deceleration: 3.0        # m/s², used to stop (watchdog, stop, end): 1.5 m/s → 0 in 0.55 s, ≈ 0.4 m
  max_jerk: 60.0               # m/s³
angular:                       # ω, rad/s (angular.z)
  max_velocity: 2.0            # ≈ 115°/s: a person turning while walking
  min_velocity: -2.0
  max_acceleration: 30.0       # rad/s²
  max_deceleration: 30.0
  max_jerk: 600.0              # rad/s³
limited_fraction: 0.3          # velocity caps while the guard trips (0.45 m/s, 0.6 rad/s)
watchdog:
  timeout_ms: 100              # no sample this long → stop. diff_drive_controller's cmd_vel_timeout (500 ms) is
                               # for teleoperation; a 100 Hz-7 kHz sensor stream 10+ samples late is a fault,
                               # and 500 ms at 1.5 m/s is 0.75 m before braking even starts
  healthy_ms: 500              # samples healthy this long before moving again after a stop
guard:
  z_limit: 8.0                 # an input channel this many training SDs from its training mean → limited
                               # (a participant's own whole trials, start and stop included, reach ~6)
  output_z_limit: 4.0          # a decoded |v| or |ω| this many SDs beyond the training twists → limited (faster
                               # than it learnt: another participant's decoder asking for several m/s)
  clear_ms: 500                # in distribution this long → run again
  stop_after_s: 2.0            # out of distribution this long without a break of clear_ms → stop, latched as a
                               # control-port stop: {"cmd": "resume"} releases it (slowed to limited_fraction
                               # meanwhile). A decoder that long unlike its training wants a person to look
