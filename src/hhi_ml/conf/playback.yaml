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
measures:                # src/hhi_ml/playback/measures.py
  arc_points: 200        # stations of arc fraction for curvature and heading
  smooth_m: 0.5          # m: Gaussian σ along the path (removes the gait's sway, keeps the turns)
  trim_m: 0.3            # m left out at both ends (starting and stopping)
  segment_m: 1.0         # m of the human path per heading-change segment
  straight_deg: 10.0     # a segment turning less than this is straight
  dtw_window_s: 1.0      # Sakoe-Chiba band of the speed DTW
  oscillation_hz: 0.5    # turn-rate power above this counts as oscillation
  max_lag_s: 1.5         # longest follower lag searched
closed_loop:
  references: [human, admittance]   # the simulated human follower behind the same leader; a classical admittance
  decoders: []           # other stored decoders in this participant's loop (e.g. another participant's)
  new_leader: []         # participants whose leader (arm, pace) guides this participant's robot and decoder
  settle_s: 1.0          # s the leader stands at the end before the trial counts as completed
  max_stretch_m: 0.8     # m of arm stretch beyond which the leader lets go (an arm's length; the cohort's humans stay below 0.6 m)
admittance:              # the admittance follower: M, D, J, D_theta fitted by admittance.model on the training trials
  deadband_n: 1.0        # N on the forward force (a published mobile-base node used 6.5 N for its heavier base)
  deadband_nm: 0.02      # N*m on the yaw torque
  lowpass_hz: 2.0        # first-order low-pass on the wrench
hydra:
  job:
    name: playback
