# @package study
# The full study (`make study`): every axis subset, 3 seeds on the coarse delay grid, a 10 ms grid.
defaults:
  - quick
  - _self_
profile_name: full
q0_1:
  subsets: [all, planar, minus_Fx, minus_Fy, minus_Fz, minus_Tx, minus_Ty, minus_Tz,
            only_Fx, only_Fy, only_Fz, only_Tx, only_Ty, only_Tz]
q1:
  adapt_seconds: [2, 5, 10, 30, 60, 120, all]
q2:
  seeds: [0, 1, 2]
  folds: 2                 # 3 seeds × 2 held-out-trial folds = 6 repetitions per coarse point
  fine_step_ms: 10
  fine_seeds: [0]
  dead_time:
    alt_n_boot: 200        # the other estimator's interval too
q3:                        # the held-out trials of every participant on both robots (all trials: ~10 min more)
  trials: test
  backends: [kinematic, mujoco]
  transients: true
  loop_rounds: 3           # loop-train's default rounds, on both robots
  unseen_blocks: 2
