"""Dropped samples in a time-stamped stream (issue 19, item 8): found by stamp in every stream,
timed right, NaN rows that the gap rules fill or void, and listed in the import report."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hhi_ml.importers.motive_daq import READER as MOTIVE_DAQ
from hhi_ml.importers.options import pipeline_options
from hhi_ml.importers.pipeline import process_block
from hhi_ml.importers.report import _block_lines
from hhi_ml.importers.rosbag import READER as ROSBAG
from hhi_ml.importers import timebase
from hhi_ml.importers.timebase import fit_clock
from hhi_ml.sim.raw_files import write_bag, write_cal
from raw_synthetic import motion_timeline, raw_block
from test_motive_day import HANDLE, daq_text, motive_text


def _record_times(clock, stamps) -> np.ndarray:
    """The fitted time of each recorded sample. A clock of as many samples as stamps (the base
    code's always) places row k at sample k; one with dropped samples at its device sample."""
    return clock.times if clock.n == len(stamps) else clock.times[clock.index]


def _wrench_stamps(seed: int = 0, n: int = 20000, drop: slice = slice(10000, 10080)):
    """A 1 kHz force sensor's true sample times, and host stamps (±0.5 ms) with ``drop`` lost."""
    true = 3.0 + np.arange(n) / 1000.0
    stamps = true + np.random.default_rng(seed).uniform(-0.0005, 0.0005, n)
    keep = np.ones(n, bool)
    keep[drop] = False
    return true[keep], stamps[keep]


def test_80_samples_dropped_from_a_1khz_wrench_leave_both_halves_timed_within_a_fraction_of_a_sample():
    true, stamps = _wrench_stamps()
    clock = fit_clock(stamps, "wrench")
    error = np.abs(_record_times(clock, stamps) - true)
    # taken for jitter, the 80 ms would tilt the fit and mis-time each half by ±20 ms
    assert error.max() < 1e-3, f"worst timing error {error.max() * 1e3:.2f} ms"
    assert clock.rate_hz == pytest.approx(1000.0, rel=1e-5)
    assert clock.gaps == ((10000, 80, -1),) and clock.n == 20000
    assert clock.describe()["gaps"]["at"] == [{"at_s": 10.0, "samples": 80}]


@pytest.mark.parametrize("jitter_s, rate", [(0.004, 1000.0), (0.0, 120.0), (0.002, 100.0)])
def test_jitter_and_late_stamps_are_not_taken_for_gaps(jitter_s, rate):
    rng = np.random.default_rng(5)
    stamps = np.arange(20000) / rate + rng.uniform(-jitter_s, jitter_s, 20000)
    stamps[::997] += 0.02  # the occasional late stamp: up and back down, no change of level
    assert np.array_equal(timebase.sample_index(stamps), np.arange(20000))  # (new: absent on the base)


def test_frequent_short_dropouts_are_each_found():
    rng = np.random.default_rng(2)
    keep = rng.random(5000) > 0.05  # a motion-capture driver publishing nothing for occluded frames
    keep[0] = True
    stamps = (np.arange(5000) / 120.0)[keep]
    assert np.array_equal(timebase.sample_index(stamps), np.flatnonzero(keep))


@pytest.fixture(scope="module")
def synthetic(tiny_cohort):
    _, frames = tiny_cohort
    trials = [g.reset_index(drop=True) for _, g in frames["P01"].groupby("trial")]
    timeline = motion_timeline(trials, angle_deg=48.0)
    return timeline, raw_block(timeline, lag_s=0.7, jitter_s=0.0005)


def _drop_wrench(raw, start_s: float, samples: int):
    keep = np.ones(len(raw.wrench), bool)
    at = int(round(start_s * 1000.0))
    keep[at:at + samples] = False
    return replace(raw, wrench_time=raw.wrench_time[keep], wrench=raw.wrench[keep])


def test_a_short_wrench_gap_is_filled_and_reported_and_the_rest_of_the_block_is_unchanged(synthetic):
    timeline, raw = synthetic
    opts = pipeline_options({})
    intact, _ = process_block(raw, opts, "P01")
    at_s = timeline["spans"][1][0] / 100 + 1.5 + 0.7  # 1.5 s into trial 2, on the force clock
    frames, report = process_block(_drop_wrench(raw, at_s, 80), opts, "P01")
    gaps = report["clock"]["wrench"]["gaps"]
    assert gaps["count"] == 1 and gaps["missing_samples"] == 80
    assert gaps["at"][0]["at_s"] == pytest.approx(at_s, abs=2e-3)
    trial2 = next(t for t in report["trials"] if t["trial"] == 2)
    filled = trial2["gaps_filled"]
    assert trial2["status"] == "kept" and [g["samples"] for g in filled] in ([8], [9])
    assert len(frames) == len(intact) == 4
    for before, after in zip(intact, frames):
        differs = np.abs(before["Fz"].to_numpy() - after["Fz"].to_numpy()) > 1e-3
        assert differs.sum() <= 15  # only around the bridged 80 ms: every other sample is timed as before
    text = "\n".join(_block_lines(report))
    assert "wrench clock: " in text and "1 gap in the stamps (80 samples missing, longest 80)" in text


def test_a_long_wrench_gap_voids_the_trial_by_the_gap_rules_and_the_block_goes_on(synthetic):
    timeline, raw = synthetic
    at_s = timeline["spans"][1][0] / 100 + 1.5 + 0.7
    frames, report = process_block(_drop_wrench(raw, at_s, 500), pipeline_options({}), "P01")
    status = {t["trial"]: t["status"] for t in report["trials"]}
    assert status == {1: "kept", 2: "void", 3: "kept", 4: "kept"} and len(frames) == 3
    trial2 = next(t for t in report["trials"] if t["trial"] == 2)
    assert "missing for longer than gaps.max_gap_s=0.2 s" in trial2["cause"]


def test_lines_missing_from_a_daq_log_and_a_motive_export_are_gaps_named_by_line(tmp_path):
    day = tmp_path / "day"
    day.mkdir()
    motive = motive_text("P06_block1", 400).splitlines()
    del motive[7 + 250:7 + 255]  # 5 frames the export lacks (its header is 7 lines)
    (day / "P06_block1.csv").write_text("\n".join(motive) + "\n")
    lines = daq_text(400).splitlines()
    del lines[2 + 150:2 + 170]  # 20 samples (0.2 s) of the 100 Hz log lost
    (day / "P06_block1_forces").write_text("\n".join(lines) + "\n")
    write_cal(day / "FT100.cal", "FT100", np.diag([10.0, 10.0, 20.0, 0.5, 0.5, 0.5]))
    [block] = MOTIVE_DAQ.read(day, HANDLE)
    _, report = process_block(block, pipeline_options({}), "P06")
    wrench, pose = report["clock"]["wrench"]["gaps"], report["clock"]["pose"]["gaps"]
    assert wrench["count"] == 1 and wrench["at"] == [{"at_s": 1.5, "samples": 20, "line": 153}]  # the line after it
    assert pose["count"] == 1 and pose["at"] == [{"at_s": 2.5, "samples": 5, "line": 258}]


def test_wrench_messages_missing_from_a_bag_are_counted_and_found(tmp_path):
    base = 1_566_000_000 * 10**9
    tw, tp = np.arange(0, 3, 0.01), np.arange(0, 3, 0.02)
    keep = np.ones(tw.size, bool)
    keep[120:150] = False  # the F/T driver lost 0.3 s
    write_bag(tmp_path / "P01_block1", wrench_ns=base + np.rint(tw[keep] * 1e9).astype(np.int64),
              wrench=np.zeros((keep.sum(), 6)), pose_ns=base + np.rint(tp * 1e9).astype(np.int64),
              position=np.column_stack([tp, 0 * tp, 1 + 0 * tp]), quaternion=np.tile([0, 0, 0, 1.0], (tp.size, 1)))
    [block] = ROSBAG.read(tmp_path / "P01_block1", {})
    assert "(≈100.0 Hz, 30 dropped)" in block.notes[0]
    _, report = process_block(block, pipeline_options({"align": {"method": "none"}}), "P01")
    assert report["clock"]["wrench"]["gaps"]["missing_samples"] == 30
