"""Shared fixtures: tiny simulated cohorts, written once per session."""

from __future__ import annotations

import pytest

from hhi_ml.dataset.io import write_dataset
from hhi_ml.sim.cohort import simulate_cohort


@pytest.fixture(scope="session")
def tiny_cohort():
    """(manifest, frames) of 2 participants × 1 block, seed 7."""
    return simulate_cohort(participants=2, blocks=1, seed=7)


@pytest.fixture()
def tiny_dataset(tiny_cohort, tmp_path):
    """A fresh on-disk copy of the tiny cohort (unlabelled), safe to modify."""
    manifest, frames = tiny_cohort
    return write_dataset(tmp_path / "ds", manifest, {k: v.copy() for k, v in frames.items()})


@pytest.fixture(scope="session")
def labelled_dataset(tiny_cohort, tmp_path_factory):
    """The tiny cohort on disk, labelled with the default robot (shared: do not modify)."""
    from cohorts import write_labelled

    manifest, frames = tiny_cohort
    return write_labelled(tmp_path_factory.mktemp("labelled") / "ds", manifest, frames)


@pytest.fixture()
def cli(capsys, monkeypatch):
    """``hhi-ml <verb> …`` in this process (``hhi_ml.cli.main``, what the script calls): returncode,
    stdout and stderr, as ``subprocess.run`` gives them, without a new interpreter's imports."""
    import sys
    from types import SimpleNamespace

    from hhi_ml.cli import main

    monkeypatch.setattr(sys, "argv", list(sys.argv))  # main() sets it for Hydra: restored after the test

    def run(args, root=None):
        if root is not None:
            monkeypatch.setenv("HHI_ML_ROOT", str(root))
        capsys.readouterr()
        code = 0
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        said = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=said.out, stderr=said.err)

    return run


@pytest.fixture()
def tracking(tmp_path):
    """Overrides pointing MLflow at a temporary SQLite store."""
    return [f"tracking.uri=sqlite:///{tmp_path}/mlflow.db", f"tracking.artifacts={tmp_path}/artifacts"]


# The slowest files (end-to-end studies, servers, CLI processes), first. Under `make test`'s
# --dist loadfile, xdist sends the files with the most tests first and this order only breaks its
# ties: sending these first (--no-loadscope-reorder) was measured slower (544 s against 497 s of
# pytest on a clean clone: the end-to-end files then contend for the two cores together).
SLOW_FIRST = ("study/test_study.py", "models/test_training.py", "orchestration/test_submitit.py",
              "servers/test_servers.py", "orchestration/test_multirun.py",
              "ui/test_mlflow_ui.py", "playback/test_playback_command.py", "live/test_sources.py",
              "retrain/test_retrain_cli.py", "retrain/test_retrain.py")


def pytest_collection_modifyitems(config, items):
    def rank(item) -> int:
        path = item.nodeid.split("::")[0]
        return next((i for i, slow in enumerate(SLOW_FIRST) if path.endswith(slow)), len(SLOW_FIRST))

    items.sort(key=rank)  # stable: every file's own order is kept
