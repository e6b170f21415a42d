defaults:
  - paths: default
  - dataset: sim
  - data: default
  - model: mlp
  - trainer: default
  - tracking: default
  - hydra: default
  - _self_

seed: 0
question: train          # tag: which study question a run belongs to
run_name: null           # default: <model>-<participant>-<inputs>-d<delay_ms>
hydra:
  job:
    name: train
