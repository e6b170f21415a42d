# Every model on every participant, on held-out trials and (for comparison) the study's split.
defaults:
  - paths: default
  - dataset: sim
  - tracking: default
  - hydra: default
  - _self_

models: [mean, ridge, admittance, mlp, thesis_mlp, lagged_mlp, tcn, gru]
participants: all
splits: [trial, thesis]
outputs: [v, omega]      # the decoders' outputs (any labelled columns), as data.outputs
seed: 0
n_jobs: null             # parallel training processes (default: the cores available)
track: false             # log every run in MLflow too
out: ${paths.experiments_dir}/compare
hydra:
  job:
    name: compare
