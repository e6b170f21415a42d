# @package _global_
# format=thesis: trials, alignment and walking frame are the study's own; the pipeline only regrids.
defaults:
  - override /importer: thesis
format: thesis
pipeline:
  gaps:
    long: split          # a gap inside a trial is its path leaving the study's 2.5–6 m window and coming back:
                         #   both pieces are window data (a piece under checks.min_samples is void)
