# hhi-ml registry list|promote|rollback [participant=P03] [version=N] [reason="…"] tracking.uri=URI
#   list      each participant's production decoder: version, model, held-out R², delay, data hash, age, who/why
#   promote   production → version N (default: the newest) of decoder-<participant>
#   rollback  production → version N (default: the version that held it before the current one)
# A move is written on the version it lands on: by=$USER, why=<reason>, action, at, previous_version,
# under the participant's registry write lock (the one a retrain promotes under, compare-and-set).
defaults:
  - paths: default
  - tracking: default
  - hydra: default
  - _self_

action: list
participant: null
version: null
reason: null             # why (promote/rollback); written on the version as `why`
json: false              # list: one JSON array instead of the table
lock_dir: ${paths.experiments_dir}/locks   # the per-participant registry write lock for a server store (a SQLite
                         # store keeps it beside the file); must be retrain.lock_dir's folder, on every machine that moves aliases
lock_timeout_s: 60       # wait this long for a promote/rollback/retrain moving the same participant (held for seconds)
hydra:
  job:
    name: registry
