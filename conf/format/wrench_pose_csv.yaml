# @package _global_
# format=wrench_pose_csv: one synchronous recording, one trial (a handover, a short walk).
defaults:
  - override /importer: wrench_pose_csv
format: wrench_pose_csv
pipeline:
  align:
    method: none         # the files share one clock (importer.lag_s)
  trials:
    method: whole        # the recording is one trial
