"""Q2's estimators against closed forms and an open-loop synthetic participant with a known delay."""

import numpy as np
import pandas as pd
import pytest
from scipy.signal import butter, lfilter

from hhi_ml.config import compose
from hhi_ml.dataset.io import DatasetManifest, update_dataset, write_dataset
from hhi_ml.dataset.schema import BASE, LABELS
from hhi_ml.study.delay import best_shift
from hhi_ml.study.q2 import participant_dead_time
from hhi_ml.training import train_decoder

TAU_MS = 80.0
RATE = 100.0


def test_best_shift_finds_the_vertex_of_a_parabola_and_brackets_it():
    delays = np.arange(0, 301, 50)
    rng = np.random.default_rng(0)
    curve = 0.8 - 1e-5 * (delays - 110.0) ** 2
    scores = curve[:, None] + rng.normal(0, 0.002, (len(delays), 9))
    est = best_shift(delays, scores)
    assert est["grid_best_ms"] == 100.0
    assert abs(est["best_delay_ms"] - 110.0) < 5.0  # the parabola refines between grid points
    lo, hi = est["interval"]
    assert lo <= est["best_delay_ms"] <= hi and hi - lo < 40
    np.testing.assert_allclose(est["change_from_zero_pct"][0], 0.0)
    assert est["change_from_zero_pct"][2] > 0  # 100 ms beats no shift on this curve


def _open_loop_dataset(tmp_path, tau_ms=TAU_MS, trials=12, seconds=12.0, seed=0):
    """Velocity a known nonlinear function of the force τ earlier, plus noise; the handle path
    integrates it (so the 'handle kinematics' are those velocities)."""
    rng = np.random.default_rng(seed)
    b, a = butter(2, 2.5 / (RATE / 2))
    d = int(round(tau_ms * RATE / 1000))
    n = int(seconds * RATE)
    parts = []
    for k in range(trials):
        f = lfilter(b, a, rng.normal(size=(n + d, 6)), axis=0) * 8.0
        delayed = f[:n]  # force at t − τ for the samples t of the trial
        f = f[d:]
        v = 1.1 + 0.15 * np.tanh(delayed[:, 2] / 2.0) + 0.02 * rng.normal(size=n)
        w = 0.8 * np.tanh(delayed[:, 4] / 2.0) + 0.3 * np.sin(delayed[:, 0] / 3.0) + 0.05 * rng.normal(size=n)
        heading = np.concatenate([[0.0], np.cumsum(w[:-1]) / RATE])
        x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(heading[:-1])) / RATE])
        y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(heading[:-1])) / RATE])
        frame = pd.DataFrame({"participant": "P01", "block": 1 + k // 4, "trial": 1 + k % 4,
                              "time": np.arange(n) / RATE, "X": x, "Y": y, "heading": heading,
                              **{c: f[:, i] for i, c in enumerate(("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"))}})
        labels = {"v": v, "omega": w, "robot_X": x, "robot_Y": y, "robot_theta": heading,
                  "wheel_left": v, "wheel_right": v, "s": np.cumsum(v) / RATE, "window": np.ones(n, bool)}
        parts.append(frame.assign(**labels))
    frame = pd.concat(parts, ignore_index=True)
    manifest = DatasetManifest(sample_rate_hz=RATE, participants={"P01": {"file": "P01.parquet", "truth": {"delay_ms": tau_ms}}},
                               provenance={"source": "synthetic open loop"})
    directory = write_dataset(tmp_path / "openloop", manifest, {"P01": frame[list(BASE)]})
    manifest.labelled = True
    update_dataset(directory, manifest, {"P01": frame}, required=BASE + LABELS)
    return directory, frame


@pytest.fixture(scope="module")
def open_loop(tmp_path_factory):
    return _open_loop_dataset(tmp_path_factory.mktemp("q2"))


def test_dead_time_from_handle_kinematics_recovers_the_open_loop_delay(open_loop):
    _, frame = open_loop
    estimate = participant_dead_time(frame, RATE, max_lag_ms=300)
    assert abs(estimate["dead_time_ms"] - TAU_MS) <= 10.0


def test_best_shift_of_the_decoder_recovers_the_open_loop_delay(open_loop):
    directory, _ = open_loop
    delays = np.arange(40.0, 121.0, 10.0)
    scores = np.empty((len(delays), 2))
    for i, d in enumerate(delays):
        for fold in range(2):
            cfg = compose("train", [f"dataset.dir={directory}", "data.participant=P01", "model=mlp",
                                    "model.max_epochs=25", f"data.delay_ms={d}", "data.split.kind=kfold",
                                    "data.split.folds=2", f"data.split.fold={fold}"])
            result = train_decoder(cfg, track=False)
            scores[i, fold] = (result.metrics["test_r2_v"] + result.metrics["test_r2_omega"]) / 2
    est = best_shift(delays, scores)
    assert abs(est["best_delay_ms"] - TAU_MS) <= 10.0, est
