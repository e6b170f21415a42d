"""How the study's end-to-end tests run a study: a subprocess ``hhi-ml study`` on small grids, and its runs."""

import os
import subprocess
import sys

import mlflow

from hhi_ml.config import override

SMALL = ["study.q2.coarse_ms=[0,100]", "study.q2.folds=2", "study.q1.adapt_seconds=[5,all]",
         "study.q1.adapt_epochs=3", "model.max_epochs=4", "study.pairplot_points=300", "study.n_jobs=1",
         "study.q3.loop_rounds=1"]


def _study(dataset, root, out, *extra, popen=False):
    args = [sys.executable, "-m", "hhi_ml.cli", "study", override("dataset.dir", str(dataset)),
            override("tracking.uri", f"sqlite:///{root}/mlflow.db"), override("tracking.artifacts", f"{root}/artifacts"),
            override("out", str(out)), *SMALL, *extra]
    env = {**os.environ, "HHI_ML_ROOT": str(root)}
    if popen:
        return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                start_new_session=True)
    return subprocess.run(args, capture_output=True, text=True, env=env)


def _children(root, study="quick-mlp-trial"):
    client = mlflow.MlflowClient(f"sqlite:///{root}/mlflow.db")
    exp = client.get_experiment_by_name("hhi-ml")
    return client, client.search_runs([exp.experiment_id], f"tags.study = '{study}'", max_results=5000)
