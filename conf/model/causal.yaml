# Signed low-pass admittances (models/decoders/causal.py): each output is a non-negative mix of
# exponential low-passes of the channels that drive it, with the sign physics gives. It cannot
# learn the effect for the cause: ω cannot turn away from the pull, v cannot slow on a pull.
# Sensor axes: x left, y up, z forward (Fz forward force, Ty yaw torque, Fx the pull to the left).
name: causal
kind: causal
history_ms: 600          # the robot waits at rest until a window is full: with 1.5 s the leader walked off (P01, seed 5)
window: false            # data.window's default for this model: whole trials, whose starts and stops pin the gain down
drives:                  # output -> {channel: sign}: +1 = more of this channel, more of this output
  v: {Fz: 1}             # pull forward -> faster; push -> brake
  omega: {Ty: 1, Fx: 1}  # yaw torque and the pull to the left -> turn left
taus_s: [0.02, 0.05, 0.1, 0.2]  # s, each at most a third of the window (a lag below 90° at every frequency); up to
                         # 0.2 s smooths v's gait surge (jerk 14 -> 9 m/s³ on training trials, the same force)
alpha: 0.001             # ridge penalty on the mix (z-scored units): shrinks filters the data do not need to 0
