"""Two imports into one dataset at once: dataset.json's read-modify-write is under the dataset's
lock, so neither loses the other's participant (issue 19, item 11)."""

from __future__ import annotations

import threading

import numpy as np
import pandas as pd
import pytest

import hhi_ml.importers.store as store
from hhi_ml.dataset.io import read_manifest, read_participant
from hhi_ml.errors import HhiError
from hhi_ml.importers.assemble import Assembly

RATE = 100.0


def _assembly(pid: str) -> Assembly:
    n = 50
    frame = pd.DataFrame({"participant": pid, "block": 1, "trial": 1, "time": np.arange(n) / RATE,
                          "X": np.linspace(0, 1, n), "Y": 0.0, "heading": 0.0,
                          **{c: 0.0 for c in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")}})
    meta = {"file": f"{pid}.parquet", "samples": n, "blocks": 1, "trials": 1, "channels_missing": [],
            "import": {"kept_trials": 1, "flagged_trials": 0, "void_trials": 0, "void_blocks": 0}}
    return Assembly(frames={pid: frame}, meta={pid: meta}, report={pid: {"blocks": []}}, labelled=False)


def _write(directory, pid):
    return store.write_import(directory, _assembly(pid), fmt="test", provenance={"format": "test"},
                              sample_rate_hz=RATE, labelling=None)


def test_two_concurrent_imports_keep_both_participants(tmp_path, monkeypatch):
    directory = tmp_path / "ds"
    _write(directory, "P01")
    # Each import, once it has read dataset.json, waits (at most 0.5 s) for the other to have read it
    # too: without a lock both then write what they read plus their own, and the later loses the other's.
    real, reads, both_read = store.read_manifest, [], threading.Event()

    def slow_read(path):
        manifest = real(path)
        reads.append(threading.current_thread().name)
        if len(reads) >= 2:
            both_read.set()
        both_read.wait(timeout=0.5)
        return manifest

    monkeypatch.setattr(store, "read_manifest", slow_read)
    errors = []

    def run(pid):
        try:
            _write(directory, pid)
        except Exception as exc:  # noqa: BLE001 -- reported by the assertion below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(pid,), name=pid) for pid in ("P02", "P03")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert not any(t.is_alive() for t in threads) and not errors, errors
    assert sorted(reads) == ["P02", "P03"]
    assert sorted(read_manifest(directory).participants) == ["P01", "P02", "P03"]
    for pid in ("P01", "P02", "P03"):
        assert len(read_participant(directory, pid)) == 50


def test_a_dataset_held_by_another_writer_is_a_one_line_error_after_the_wait(tmp_path, monkeypatch):
    import hhi_ml.dataset.io as io

    directory = tmp_path / "ds"
    _write(directory, "P01")
    before = (directory / "dataset.json").read_bytes()
    monkeypatch.setattr(io, "LOCK_TIMEOUT_S", 0.3)
    failed = []
    with io.dataset_lock(directory):  # another import or labelling, still writing
        worker = threading.Thread(target=lambda: _try(lambda: _write(directory, "P02"), failed))
        worker.start()
        worker.join(timeout=5)
    assert failed and "another import or labelling is writing this dataset" in failed[0] and "\n" not in failed[0]
    assert (directory / "dataset.json").read_bytes() == before


def _try(action, failed):
    try:
        action()
    except HhiError as exc:
        failed.append(str(exc))


@pytest.fixture(autouse=True)
def _bounded(monkeypatch):
    """The dataset lock's wait, bounded for the tests (the default is minutes)."""
    import hhi_ml.dataset.io as io

    monkeypatch.setattr(io, "LOCK_TIMEOUT_S", 5.0, raising=False)
