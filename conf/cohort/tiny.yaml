# A small cohort for smoke tests.
defaults:
  - study
participants: 2
blocks: 2
follower:
  model: first_order   # the families: conf/cohort/study.yaml
