# hhi-ml sweep [hparams_search=mlp_optuna] [sweep.n_trials=…] [model=… data.participant=… model.max_epochs=…]
# Optuna (TPE, median pruning) over conf/hparams_search/<name>.yaml. Every trial is a train job:
# conf/train.yaml composed with this config's model/data/dataset/trainer/tracking/paths choices
# (including any override given here) and the trial's sampled parameters, tracked as a child
# MLflow run of the sweep's parent run. The best trial becomes experiments/conf/experiment/best_<name>.yaml
# (the trial's whole train config: participant, inputs, delay, history, model, schedule, seed),
# which the train verb finds from the workspace root (or with HHI_ML_ROOT set):
#   hhi-ml train experiment=best_<name>       (the sweep prints the exact command)
defaults:
  - paths: default
  - dataset: sim
  - data: default
  - model: mlp
  - trainer: default
  - tracking: default
  - hydra: default
  - hparams_search: mlp_optuna
  - _self_

seed: 0
sweep:
  name: ${model.name}_${data.participant}   # the Optuna study, the MLflow parent run and best_<name>.yaml
  # Any SQLAlchemy URL. The SQLite default suits one worker (or a few on one machine: writers
  # take turns on the file lock and contend). For several workers on several machines point
  # them all at one server, e.g. postgresql://user@host/hhi_optuna (needs psycopg2), and start
  # `hhi-ml sweep` with the same sweep.name on each: they share one study.
  storage: ${sqlite_uri:${paths.experiments_dir}/optuna.db}
  n_trials: ${hparams_search.n_trials}     # total (COMPLETE + PRUNED); a resumed sweep runs only the rest
  base_overrides: []     # extra conf/train.yaml overrides for every trial, e.g. [model.max_epochs=100]; a study
                         # keeps the overrides it was started with (resuming with others is refused)
  # Where best_<name>.yaml goes: a folder named experiment. conf/train.yaml searches
  # ${oc.env:HHI_ML_ROOT,.}/experiments/conf, which is this default; a winner elsewhere (a moved
  # paths.experiments_dir, say) needs hydra.searchpath=[file://<its conf folder>] — the sweep prints it.
  best_dir: ${paths.experiments_dir}/conf/experiment
  folds: null           # k: score each trial over k folds of its split (trials or blocks held out in turn), its
                         # k decoders trained as one batched network; the objective is their mean best val_loss
  heartbeat_s: 60        # a worker killed mid-trial: its trial is failed after 2 heartbeats and runs again
tracking:
  log_model: false       # trials are for choosing; train the winner with `hhi-ml train experiment=best_<name>`
hydra:
  job:
    name: sweep
