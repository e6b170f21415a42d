# The default simulated cohort: the study's protocol (see docs/simulator.md).
participants: 6
blocks: 6                # 4 trials each: the four paths in a shuffled order
sample_rate_hz: 100.0
dt: 0.002                # integration step [s]; the neuromotor delay is realised in these steps
max_gap_samples: 20      # motion-capture dropouts up to this length are interpolated
# The follower's trunk as a second rigid body (follower_X, follower_Y, follower_heading), with the
# handle's motion-capture noise and gaps from a stream of its own: every other column is the same
# with it off (Q2's dead time needs it; false gives the handle-only dataset).
follower_tracking: true
# The paths walked, each once per block in a shuffled order: null = the study's four
# (src/hhi_ml/sim/paths.py STUDY_PATHS), or a mapping name → segments, each [line, length_m] or
# [arc, radius_m, angle_deg] with the angle positive to the left, e.g.
#   cohort.paths='{u_turn: [[line, 3.0], [arc, 1.0, 180], [line, 3.0]]}'
# Every path starts at the origin heading +X and must be at least 6.5 m long (docs/simulator.md).
# The participants depend on the seed alone: the same seed with other paths gives the same people.
paths: null
# The follower's law (src/hhi_ml/sim/followers.py, docs/simulator.md "Follower families"):
#   first_order    today's: delayed dead-band/saturation, then first-order speed and turn responses
#   second_order   second-order speed and turn responses with 5–30 % overshoot
#   gait_yaw       the trunk yaws ±3–7° with the stride and carries the hand (and follower_heading)
#   varying_delay  the dead time wanders ±20–30 % within a trial (truth.delay_ms: its mean)
#   directional    the forward gain falls for oblique pulls; left and right lateral gains differ
# Every family's true parameters are in dataset.json (truth.follower_model, truth.follower).
follower:
  model: first_order
