defaults:
  - paths: default
  - dataset: sim
  - data: default
  - model: mlp
  - trainer: default
  - tracking: default
  - hydra: default
  - _self_
  - experiment: null     # experiment=<file in conf/experiment/> overrides a few keys (e.g. best_<sweep>)

seed: 0
question: train          # tag: which study question a run belongs to
run_name: null           # default: <model>-<participant>-<inputs>-d<delay_ms>-<split>-s<seed>
init_from: null          # fine-tune a stored decoder (run id / runs:/ / models:/) instead of starting afresh
hydra:
  job:
    name: train
  # experiment=<name> also finds the files `hhi-ml sweep` writes (experiments/conf/experiment/best_<sweep>.yaml):
  # winners are results of the workspace, not source.
  searchpath:
    - file://${oc.env:HHI_ML_ROOT,.}/experiments/conf
