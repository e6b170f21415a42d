# A small cohort for smoke tests.
defaults:
  - study
participants: 2
blocks: 2
