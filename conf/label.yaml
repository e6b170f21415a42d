defaults:
  - paths: default
  - dataset: sim
  - robot: dr12
  - hydra: default
  - _self_

hydra:
  job:
    name: label
