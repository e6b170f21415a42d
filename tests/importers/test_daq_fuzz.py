"""Fuzzing the DAQ log and calibration readers: damaged files give one line naming the file, or read."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings, strategies as st

from fuzzing import check_error, mutated
from hhi_ml.errors import HhiError
from hhi_ml.importers.daq import read_calibration, read_daq_log
from hhi_ml.sim.raw_files import write_cal
from test_daq import LOG

FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None)
COMMA_LOG = LOG.replace("\t", ",")


@FUZZ
@given(st.one_of(mutated(LOG), mutated(COMMA_LOG)))
def test_damaged_daq_logs(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "P01_block1.txt"
        path.write_text(text)
        try:
            log = read_daq_log(path)
        except HhiError as exc:
            check_error(exc, str(path))
            return
        assert log.volts.shape[1] == 6 and len(log.volts) == len(log.lines) > 0
        assert np.isfinite(log.volts).all()
        if log.time is not None:
            assert log.time[0] == 0.0 and np.all(np.diff(log.time) >= 0)  # a coarse clock's repeats are read


def _cal_text() -> str:
    with tempfile.TemporaryDirectory() as folder:
        write_cal(Path(folder) / "x.cal", "FT1", np.eye(6))
        return (Path(folder) / "x.cal").read_text()


@settings(max_examples=30, deadline=None, derandomize=True, database=None)
@given(mutated(_cal_text()))
def test_damaged_calibration_files(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "FT1.cal"
        path.write_text(text)
        try:
            matrix, _ = read_calibration(path)
        except HhiError as exc:
            check_error(exc, str(path))
            return
        assert matrix.shape == (6, 6) and np.isfinite(matrix).all()
