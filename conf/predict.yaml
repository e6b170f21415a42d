# Write a stored decoder's (v, omega) for every sample of a dataset.
defaults:
  - paths: default
  - dataset: sim
  - tracking: default
  - hydra: default
  - _self_

model_uri: ???          # `hhi-ml eval model=…` sets this (conf/model/ is the group of untrained models)
out: ${dataset.dir}/predictions.parquet
window: false            # predict whole trials (playback) or only the learning window
hydra:
  job:
    name: predict
