defaults:
  - paths: default
  - dataset: sim
  - cohort: study
  - hydra: default
  - _self_

seed: 0
raw:
  dir: null                      # also write the cohort as raw recordings here (motive_daq/, rosbag/, truth.json)
  formats: [motive_daq, rosbag]  # which (see src/hhi_ml/sim/raw.py and docs/import.md)
  capture_noise: true            # false: motion capture without its noise (occlusions kept), to test the import alone
hydra:
  job:
    name: simulate
