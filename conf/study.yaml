# hhi-ml study experiment=q0|q0_1|q1|q2|all|thesis profile=quick|full dataset.dir=… tracking.uri=… out=…
defaults:
  - paths: default
  - dataset: sim
  - data: default
  - model: mlp
  - trainer: default
  - tracking: default
  - hydra: default
  - profile: quick
  - experiment: all
  - _self_

seed: 0
out: ${paths.experiments_dir}/${study.name}     # experiments/<study>/report.md, results.json, figures/
hydra:
  job:
    name: study
