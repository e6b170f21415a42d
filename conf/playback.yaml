# Drive a robot with a stored decoder (docs/playback.md):
#   hhi-ml playback model=<run id | runs:/… | models:/…> data.participant=P01 backend=kinematic|mujoco
#                   mode=open_loop|closed_loop out=OUT          → OUT/playback.json, figures, an MLflow run
defaults:
  - paths: default
  - dataset: sim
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

model_uri: ???           # `hhi-ml playback model=…` sets this (conf/model/ is the group of untrained models)
data:
  participant: ???       # whose trials are played back (closed loop: whose leader, arm and grip)
mode: open_loop          # open_loop: the decoded (v, omega) of the recorded wrench | closed_loop: the leader in the loop
trials: all              # all | test (the decoder's held-out trials; on another dataset of its participant, every trial it never saw) | a count (held-out trials first) | [block-trial, …]
seed: 0                  # closed loop: the leader's drift and gait phases, the sensor's bias and noise
figures: 4               # per-trial figures for the first this many trials
threads: 1               # torch threads: one sample at a time gains nothing from more, and loses a lot on a busy machine
out: ${paths.experiments_dir}/playback/${data.participant}-${mode}-${backend.name}
question: q3
closed_loop:             # conf/closed_loop/default.yaml, and:
  decoders: []           # other stored decoders in this participant's loop (e.g. another participant's)
  new_leader: []         # participants whose leader (arm, pace) guides this participant's robot and decoder
hydra:
  job:
    name: playback
