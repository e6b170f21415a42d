"""Fuzzing the Motive reader and the day reader: damaged files give one line naming the file, or read."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings, strategies as st

from fuzzing import check_error, mutated
from hhi_ml.errors import HhiError
from hhi_ml.importers.motive import read_motive_csv
from hhi_ml.importers.motive_daq import READER
from test_motive import MOTIVE2
from test_motive_day import daq_text, motive_text

FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None)


@FUZZ
@given(mutated(MOTIVE2))
def test_damaged_motive_exports(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "P01_block1.csv"
        path.write_text(text)
        try:
            take = read_motive_csv(path, ["handle"])
        except HhiError as exc:
            check_error(exc, str(path))
            return
        body = take.bodies["handle"]
        assert len(take.time) == len(body.position) == len(body.orientation) > 0
        assert np.all(np.diff(take.time) >= 0)  # a coarse clock's repeats are read
        good = np.isfinite(body.orientation).all(axis=1)
        np.testing.assert_allclose(np.linalg.norm(body.orientation[good], axis=1), 1.0)


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(frames=st.integers(1, 400), samples=st.integers(1, 400), mismatch=st.floats(0.5, 3.0))
def test_recordings_of_different_lengths(frames, samples, mismatch):
    """A pose file shorter (or longer) than its force file: read when close, else named."""
    with tempfile.TemporaryDirectory() as folder:
        day = Path(folder)
        (day / "P01_block1.csv").write_text(motive_text("P01_block1", frames))
        (day / "P01_block1.txt").write_text(daq_text(samples))
        options = {"rigid_body": "handle", "scale": [1] * 6, "max_length_mismatch_s": mismatch}
        try:
            [block] = READER.read(day, options)
        except HhiError as exc:
            check_error(exc, str(day / "P01_block1.csv"), str(day / "P01_block1.txt"))
            short = "P01_block1.csv" if frames < samples else "P01_block1.txt"
            assert str(exc).startswith(str(day / short)) or "samples" in str(exc) or "frames" in str(exc)
            return
        assert abs((frames - 1) - (samples - 1)) / 100 <= mismatch + 0.01
        assert len(block.position) == frames and len(block.wrench) == samples
