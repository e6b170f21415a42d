"""A study-sized tiny cohort: 2 participants × 3 blocks (a block split needs three), labelled, in a
folder whose name has a space and a comma (every override a study builds must quote it)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def blocks_dataset(tmp_path_factory):
    from cohorts import write_labelled
    from hhi_ml.sim.cohort import simulate_cohort

    manifest, frames = simulate_cohort(participants=2, blocks=3, seed=7)
    return write_labelled(tmp_path_factory.mktemp("blocks") / "my data, v2" / "ds", manifest, frames)


@pytest.fixture()
def ctx(labelled_dataset, tmp_path):
    """A study's context (ridge, one process) on the tiny labelled cohort, its store in tmp_path."""
    from hhi_ml.config import compose
    from hhi_ml.study.context import StudyContext

    cfg = compose("study", [f"dataset.dir={labelled_dataset}", f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
                            f"tracking.artifacts={tmp_path}/artifacts", f"out={tmp_path}/out", "model=ridge",
                            "study.n_jobs=1", f"paths.root_dir={tmp_path}"])
    context = StudyContext(cfg, log=lambda m: None)
    yield context
    context.close()
