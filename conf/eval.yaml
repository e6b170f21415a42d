# Score a stored decoder: hhi-ml eval model=<run id | runs:/<id>/decoder | models:/decoder-P01/1>
defaults:
  - paths: default
  - dataset: sim
  - tracking: default
  - hydra: default
  - _self_

model_uri: ???          # `hhi-ml eval model=…` sets this (conf/model/ is the group of untrained models)
seed: 0
data:
  participant: ???       # whose data to score on
subset: auto             # auto: the test split for the decoder's own participant, all trials otherwise | test | all
question: eval
hydra:
  job:
    name: eval
