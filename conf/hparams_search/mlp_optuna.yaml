# Search space for the neural MLP decoder (hhi-ml sweep hparams_search=mlp_optuna).
# Each key of `params` is a dotted key of conf/train.yaml; a trial sets it with a Hydra
# override. Types: float | int (low, high, log: false, step: null) | categorical (choices; a
# choice may be a list, e.g. hidden layer widths). Nested mappings mean the same as dotted keys,
# so a parameter can be added from the command line: '+hparams_search.params.model.net.dropout={type:float,low:0,high:0.3}'.
name: mlp_optuna
# The objective is the decoder's best validation loss (z-scored MSE), so `minimize`. Test
# metrics are only recorded per trial: choosing hyperparameters on the test set would leak it.
direction: minimize
n_trials: 30             # a total over every run and worker of the study, not per invocation
sampler:
  seed: ${seed}          # TPE; a resumed sweep offsets it by the trials already in the study, so it does not
                         # re-sample the same start-up points; give concurrent workers different seeds
  n_startup_trials: 10   # random trials before TPE models the results
pruner:                  # median pruning on the per-epoch validation loss
  n_startup_trials: 5    # trials that run to the end before any is pruned
  n_warmup_steps: 10     # epochs before a trial can be pruned (early epochs say little)
params:
  model.optimizer.lr: {type: float, low: 1.0e-4, high: 1.0e-2, log: true}
  model.optimizer.weight_decay: {type: float, low: 1.0e-6, high: 1.0e-2, log: true}
  model.batch_size: {type: categorical, choices: [64, 128, 256]}
  model.net.hidden: {type: categorical, choices: [[64, 64], [128, 128], [128, 128, 128], [256, 256], [256, 256, 256]]}
