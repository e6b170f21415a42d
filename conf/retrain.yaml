# hhi-ml retrain dataset.dir=DIR tracking.uri=URI [model=gru model.max_epochs=…] [retrain.delay.results=…]
# Train a decoder for every participant whose data are new or changed since their decoder (by
# content hash), register it as the next version of decoder-<participant>, and move the
# production alias to it only if it scores at least as well as the production version on the
# same held-out trials, by compare-and-set (only if production still holds the version compared against: a
# person's promote/rollback made meanwhile wins). A challenger below the floor (every output's held-out R² above
# the training mean's and ≥ retrain.min_r2) is registered and kept, never promoted — a first decoder too.
# Safe from cron / a systemd timer (a lock per store and participant).
# Last stdout line: {"trained": […], "promoted": […], "kept": […], "failed": […], "unchanged": […]};
# exit code 1 if anything failed.
defaults:
  - paths: default
  - dataset: sim           # dataset.dir: the canonical dataset to scan; dataset.participants: all or a list
  - tracking: default      # tracking.uri: the store (SQLite file, or http://host:5000 for a tracking server)
  - hydra: default
  - model: null            # model=<name> (+ model.* overrides) trains that model for everyone; by default
                           # each participant's sweep winner, else retrain.default_model
  - _self_

retrain:
  datasets: []             # more canonical datasets to scan besides dataset.dir (a participant in one only)
  raw: []                  # raw recording folders, imported (and labelled) before the scan, e.g.
                           # [{format: motive_daq, input: /lab/raw/P07, dataset: /lab/data/imported, participant: P07}]
  force: []                # participants to train even if unchanged ([P03]), or true for all
  default_model: gru       # without model= and without a sweep winner for the participant
  winners_dir: ${paths.experiments_dir}/conf/experiment   # where `hhi-ml sweep` writes best_<name>.yaml
  train_overrides: []      # extra conf/train.yaml overrides for every training, e.g. [data.inputs=planar]
  delay:                   # the delay chosen by the Q2 procedure, when configured (else the recipe's data.delay_ms)
    results: null          # a study's results.json: q2.<participant>.best_delay_ms
    output: null           # read q2.<participant>.by_output.<output>.best_delay_ms instead (v or omega)
    table: {}              # per participant, wins over results: {P01: 40, P02: 60}
  tolerance: 0.0           # promote if challenger R² ≥ champion R² − tolerance (mean held-out R² over outputs)
  min_r2: 0.2              # the floor's absolute part: no output's held-out R² below this is promoted (a first decoder
                           # too; ridge/gru reach 0.8–0.9 on the cohort, the mean ≈ 0; .nan is refused, -.inf turns it off)
  lock_dir: ${paths.experiments_dir}/locks   # lock files for a server store (a SQLite store keeps them beside it)
  lock_timeout_s: 3600     # how long to wait for a participant another retrain is training
  registry_lock_timeout_s: 60   # how long to wait for the registry write lock to promote (a person's promote/rollback
                           # holds it for seconds; the same file as `hhi-ml registry`'s lock under lock_dir); else kept
  out_dir: ${paths.experiments_dir}/retrain   # summaries: retrain-<UTC time>-<pid>.json and latest.json
hydra:
  job:
    name: retrain
