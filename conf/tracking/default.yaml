# MLflow: a SQLite store and artefacts under experiments/, passed explicitly everywhere.
uri: ${sqlite_uri:${paths.experiments_dir}/mlflow.db}
artifacts: ${paths.experiments_dir}/mlartifacts
experiment: hhi-ml
register: false          # register the decoder as decoder-<participant>
log_model: true          # log the decoder as an MLflow model (grids of hundreds may turn it off)
log_plots: true          # predicted-vs-actual, residual and loss-curve figures
plots: [predicted_vs_actual, residuals_heldout_trial, loss_curves]   # which of them (a study's grids: the first and last)
