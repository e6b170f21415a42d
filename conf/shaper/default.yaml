# The command shaper between decoder and robot (src/hhi_ml/robot/shaper.py), the same for
# playback and live driving. The wheel-speed limit is the robot's (conf/robot: wheel_speed_max).
# null disables a limit. Human walking commands (the labels) reach about 2.7 m/s² (95th
# percentile, mostly the gait's surge) and a dr12-size base's motors about 5 m/s².
accel_max: 3.0            # m/s², linear
angular_accel_max: 30.0   # rad/s²
jerk_max: 60.0            # m/s³
angular_jerk_max: 600.0   # rad/s³
