# MLflow: a SQLite store and artefacts under experiments/, passed explicitly everywhere.
uri: ${sqlite_uri:${paths.experiments_dir}/mlflow.db}
artifacts: ${paths.experiments_dir}/mlartifacts
experiment: hhi-ml
register: false          # register the decoder as decoder-<participant>
