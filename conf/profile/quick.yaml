# @package study
# Coarse grids, one seed: every question in a few minutes (`make run`).
profile_name: quick
# One study per profile, decoder and split: `hhi-ml study model=gru` has its own parent runs,
# out/ and lock, and never touches the mlp study's runs. Set study.name=… for another.
name: ${study.profile_name}-${model.name}-${data.split.kind}
n_jobs: null               # parallel training processes (default: the cores available)
participants: all
pairplot_points: 1500
log_models: reused         # child runs logging their decoder as a model: reused (Q0's, Q1's pooled: loaded again) | all
q0:
  splits: [trial, block]   # Q0's table: one decoder per participant and split kind (the study's own first)
q0_1:
  subsets: [all, planar]
q1:
  lopo: true
  adapt_seconds: [5, 30, all]
  adapt_epochs: 30
  adapt_lr: 0.0003
q2:
  coarse_ms: [0, 50, 100, 150, 200, 300]
  seeds: [0]
  folds: 2
  fine_step_ms: null       # no fine grid
  fine_max_ms: 300
  fine_seeds: [0]
  deadtime_max_lag_ms: 400  # the FIR onset on the handle's kinematics (study/delay.py)
  dead_time:               # the follower's dead time, wrench → body motion (study/dead_time.py, docs/q2.md)
    source: auto           # auto: follower_body when the data have the follower's columns, else handle
    max_delay_ms: 300
    n_boot: 200            # the headline's bootstrap draws for its interval
    # The headline estimator (docs/q2.md "Robustness, measured"): hammerstein, the Hammerstein fit
    # with a first- or second-order linear block, is within a few ms of the truth (median) on all
    # five of the simulator's follower families; kernel, the onset of a regularised impulse
    # response, assumes no response family but is late by ~15 ms on every family. The other one
    # is reported beside it under q2.<P>.dead_time_alt.
    method: hammerstein
    alt_n_boot: 0          # the other estimator's draws: its estimate only (a kernel interval costs ~30 s a participant)
    # The bootstrap's unit: auto draws blocks for an imported participant (force and motion are
    # aligned once per block, so one alignment lag moves a block's trials together) and trials
    # for a simulated one; block or trial forces it.
    resample: auto
q3:                        # robot playback: one trial per participant on the kinematic robot, closed loop included
  trials: 1
  backends: [kinematic]
  closed_loop: true
  partners: 1              # another participant's decoder, and a new leader, in the loop
  transients: false
  figures: 1
  playback: []
  # Each participant's decoder (the study's model) trained in the loop on each of these robots, as
  # `hhi-ml loop-train` trains it (conf/loop_train.yaml): round 0 is behaviour cloning; null: none
  loop_rounds: 2
  loop_overrides: []       # more conf/loop_train.yaml overrides, e.g. ["loop.beta=0.3"]
  # Paths no decoder trained on, walked by the same participants (a simulated cohort's seed,
  # OUT/unseen_paths); {} for none. Segments as cohort.paths (docs/simulator.md "Other paths").
  unseen_paths:
    hook: [[line, 2.0], [arc, 1.5, 120], [line, 2.0]]
    u_turn: [[line, 3.0], [arc, 1.2, 180], [line, 3.5]]
  unseen_blocks: 1         # each unseen path walked this many times per participant
