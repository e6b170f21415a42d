"""Shared fixtures: tiny simulated cohorts, written once per session."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest

from hhi_ml.dataset.io import write_dataset
from hhi_ml.sim.cohort import simulate_cohort


# The tests' files in memory (a tmpfs, /dev/shm) unless --basetemp is given. MLflow's SQLite store
# commits with fsync, many times per run, and a disk that other processes write to makes every
# fsync wait: here a new store took 6.5 s with another job writing to the disk, 1.2 s on an idle
# disk and 1.0 s in memory (1.0 s of CPU in each case). What a test checks is unchanged; only where
# its temporary files live. Kept after a failed session (to look at), removed after a passed one;
# too little free memory: the default on disk.
RAM_TEMP, RAM_TEMP_MIN_FREE = Path("/dev/shm"), 4 << 30  # bytes free before the tests use it
RAM_TEMP_KEEP_S = 6 * 3600  # a failed session's files are removed by a session started this much later
_RAM_KEY = pytest.StashKey[Path]()


@pytest.hookimpl(tryfirst=True)  # before pytest's own tmp_path factory reads the option
def pytest_configure(config):
    if config.option.basetemp is not None or hasattr(config, "workerinput"):  # given, or an xdist worker
        return
    try:
        free = shutil.disk_usage(RAM_TEMP).free
    except OSError:
        return
    if free < RAM_TEMP_MIN_FREE or not os.access(RAM_TEMP, os.W_OK):
        return
    prefix = f"hhi-ml-tests-{os.getuid()}-"
    for old in RAM_TEMP.glob(prefix + "*"):  # failed sessions' files, long after (memory is not a disk)
        if time.time() - old.stat().st_mtime > RAM_TEMP_KEEP_S:
            shutil.rmtree(old, ignore_errors=True)
    ram = Path(tempfile.mkdtemp(prefix=prefix, dir=RAM_TEMP))
    ram.chmod(0o711)  # like /tmp, others may pass through to what is theirs (tests/servers' PostgreSQL)
    config.option.basetemp = str(ram / "pytest")
    os.environ["TMPDIR"] = str(ram)  # tempfile in the workers and every process they start (inherited)
    tempfile.tempdir = None  # re-read TMPDIR here too
    config.stash[_RAM_KEY] = ram


def pytest_sessionfinish(session, exitstatus):
    ram = session.config.stash.get(_RAM_KEY, None)
    if ram is not None and exitstatus == 0:
        shutil.rmtree(ram, ignore_errors=True)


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


@pytest.fixture(scope="session")
def empty_store(tmp_path_factory):
    """A new MLflow SQLite store, made once per worker: MLflow builds a store's tables by running
    every migration (≈ 1 s of CPU), which ~60 tests would otherwise each pay."""
    import mlflow

    path = tmp_path_factory.mktemp("empty-store") / "mlflow.db"
    mlflow.MlflowClient(f"sqlite:///{path}").search_experiments()
    return path


@pytest.fixture()
def tracking(tmp_path, empty_store):
    """Overrides pointing MLflow at a temporary SQLite store (a copy of a new one: the same file
    MLflow would make; the experiment and its artefact folder are made by the code under test)."""
    shutil.copyfile(empty_store, tmp_path / "mlflow.db")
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
