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
