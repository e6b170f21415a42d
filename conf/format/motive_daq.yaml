# @package _global_
# format=motive_daq: a recording day (Motive CSV + DAQ log per block, optional session.yaml).
# Reader options: conf/importer/motive_daq.yaml (H5). The pipeline defaults (conf/import.yaml) suit it.
defaults:
  - override /importer: motive_daq
format: motive_daq
