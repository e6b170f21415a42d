# hhi-ml import format=<motive_daq|thesis|wrench_pose_csv|rosbag> input=PATH dataset.dir=DIR [participant=ID]
#
# Raw recordings → the canonical dataset, with an import report (docs/import.md).
# `format=` picks conf/format/<format>.yaml, which selects the reader's options
# (conf/importer/<format>.yaml, under `importer.`) and the pipeline defaults that suit it.
defaults:
  - paths: default
  - robot: dr12          # thesis format: wheel speeds and the learning window of the imported labels
  - hydra: default
  - _self_
  - importer: null       # set by format=
  - format: ???

input: ???               # a file or a folder (for thesis: files of one participant each)
participant: null        # the participant id, when the files do not say (or to rename the one they hold)

dataset:                 # (not conf/dataset: an import has no default folder to write into)
  dir: ???               # the dataset folder: created, or the named participants added / replaced in it
  overwrite: false       # true: replace the whole dataset by this import

# The format-independent pipeline (src/hhi_ml/importers/pipeline.py), applied to every block.
pipeline:
  sample_rate_hz: 100    # the dataset's rate; every stream is resampled to it
  clock:
    max_jitter_s: 0.05   # host stamps may scatter this much about the fitted device clock; beyond is an error
  antialias:
    cutoff: 0.4          # × sample_rate_hz: zero-phase Butterworth low-pass before decimating
    order: 4
  bias:
    method: auto         # auto: mean of the unloaded start/end stretches | none (a reader/session may give it)
    window_s: 0.5        # moving-std window for finding the quiet stretches
    min_s: 1.0           # a stretch must last this long …
    search_s: 15.0       # … and start (end) within this much of the block's start (end)
    quiet_factor: 4.0    # quiet = moving std ≤ factor × the block's quietest level, every channel
  align:
    method: xcorr        # xcorr: cross-correlate the alignment bumps | none: lag 0 (unless given)
    force: Fz            # the force channel showing the bumps (the study: Fz)
    pose: forward        # forward | lateral (block walking direction) | up | x | y | z (capture axes)
    signal: position     # position | velocity | acceleration of that axis
    sign: either         # either | positive | negative correlation
    band_hz: [0.2, 5.0]  # both signals band-passed (zero phase) before correlating
    max_lag_s: 5.0       # search ±this (the study's shifts were up to 2 s)
    min_segment_s: 3.0   # motion before the first trial shorter than this: correlate the whole block
    min_peak: 0.5        # a peak below this (or at the search limit) is weak …
    on_weak: void        # … void the block | error | use it anyway (reported either way)
  frame:
    heading_axis: x      # the rigid-body axis whose floor projection is the handle heading (may be -z, …)
    heading_offset_deg: auto  # auto: circular mean of walking direction − body heading | degrees
  rotation:
    per: trial           # trial: each trial along +X from its start | block: one angle per block (the mean)
    fit_m: 1.5           # the walking direction is fitted over the first fit_m metres
  trials:
    method: motion       # motion: speed hysteresis | whole: the record is one trial | given: times from the reader
    start_speed: 0.3     # m/s: walking starts above this …
    stop_speed: 0.1      # … and ends below this for min_still_s
    onset_speed: 0.03    # boundaries moved out to where the speed was below this
    min_still_s: 0.5
    smooth_s: 0.25       # Savitzky–Golay window for the speed
    min_duration_s: 2.0  # shorter walks are not trials (bumps, shuffles)
    min_extent_m: 0.5    # nor are walks reaching less than this from their start
    keep: forward        # forward: drop walks heading > 90° from the block's first (the walks back) | all
    pad_start_s: 0.0     # widen each detected trial before its onset …
    pad_end_s: 0.0       # … and after it comes to rest
  gaps:
    max_gap_s: 0.2       # pose (or wrench) gaps up to this are interpolated
    long: void           # a longer gap voids the trial | split: two trials
  checks:
    window_m: ["${robot.window.lo}", "${robot.window.hi}"]  # the learning window: trials reaching less are flagged short / empty
    min_extent_m: 0.2    # a trial reaching less than this from its start gives no heading: void
    min_samples: 20      # a trial (or split part) shorter than this is void

hydra:
  job:
    name: import
