defaults:
  - paths: default
  - dataset: sim
  - hydra: default
  - _self_

window: true             # describe the 2.5-6 m window (the study's) or whole trials
out: ${dataset.dir}/describe
hydra:
  job:
    name: describe
