# The dr12-like base in MuJoCo (src/hhi_ml/robot/assets/dr12.xml, docs/playback.md) under a
# closed-loop wheel-velocity controller: the MJCF's velocity actuators plus an integral term.
name: mujoco
model: dr12.xml          # a shipped model in robot/assets/, or a path to an MJCF file
ki: 20.0                 # 1/s: integral gain of the wheel-speed loop (ctrl = ω* + ki ∫ (ω* − ω) dt)
windup: 20.0             # rad/s: bound on the integral term
settle_s: 0.2            # s at rest before a trial, so the contacts start settled
