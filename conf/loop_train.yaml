# Train a decoder in the loop (docs/playback.md, "Loop training"; the DAgger family):
#   hhi-ml loop-train dataset.dir=D data.participant=P01 model=gru loop.rounds=3 backend=kinematic|mujoco out=OUT
#   → OUT/loop_train.json, a loop-train parent run with one child run per round; last line run_id=<final decoder>
# Round 0 is `hhi-ml train` with the same data/model/trainer keys; the closed loop is `hhi-ml playback`'s.
defaults:
  - paths: default
  - dataset: sim
  - data: default
  - model: gru
  - trainer: default
  - tracking: default
  - robot: dr12
  - shaper: default
  - backend: kinematic
  - measures: default
  - closed_loop: default
  - admittance: default
  - model@admittance.model: admittance
  - hydra: default
  - _self_

seed: 0                  # the networks' initial weights and the recorded trials' split (as in hhi-ml train)
question: loop_train     # tag of every round's run
run_name: null           # set per round: loop-<model>-<participant>-<backend>-r<round>
init_from: null          # round 0 starts afresh (a stored decoder to fine-tune is not supported here)
data:
  window: false          # learn from whole trials: the loop visits starts, stops and turns (the window cuts them away)
out: ${paths.experiments_dir}/loop_train/${data.participant}-${model.name}-${backend.name}
loop:
  rounds: 3              # rounds after round 0 (each: roll out, label by the expert, aggregate, retrain)
  beta: 0.5              # round 1's share of the expert in the executed command (β-DAgger); 0 = pure DAgger
  beta_decay: 0.5        # β of round r = beta · beta_decay^(r − 1): 0.5, 0.25, 0.125, …
  noise_v: 0.05          # m/s: σ of the low-pass noise added to the executed v (DART: states off the expert's path)
  noise_omega: 0.2       # rad/s: σ of that noise on ω
  noise_tau_s: 0.5       # s: its correlation time (white noise at 100 Hz the shaper and the arm would smooth away)
  noise_decay: 1.0       # the noise of round r = noise · noise_decay^(r − 1)
  takeover_m: 0.6        # m of arm stretch beyond which the expert drives alone (the leader lets go at max_stretch_m)
  release_m: 0.3         # m of stretch below which the decoder's share comes back (hysteresis)
  rollouts_per_trial: 1  # rollouts per recorded (non-held-out) trial and round, each with its own leader seed
  sample_stride: 4       # keep every 4th rollout sample (100 Hz neighbours are near copies): a quarter of the training time
  val_share: 0.2         # share of each round's rollouts (whole ones) kept for validation, beside the recorded val trials
  warm_start: true       # neural decoders continue from the last round's weights (false: afresh each round, lower
                         # force but 2–3× the time, docs/playback.md); closed-form ones (ridge, admittance) are refitted
  keep_recorded: true    # aggregate the recorded training trials too (false: only the expert's labels of rollouts)
  seed: 1000             # leader seeds of the rollouts: seed + round·rollouts_per_trial + rollout (≠ the playback's)
# The closed loop: conf/measures, conf/closed_loop, conf/admittance, as hhi-ml playback composes them
playback_seed: 0         # the held-out trials' leaders and sensor noise: playback's `seed` (same numbers as trials=test)
hydra:
  job:
    name: loop_train
