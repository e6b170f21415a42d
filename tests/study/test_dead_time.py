"""The follower's dead time (study/dead_time.py): closed forms, open loop, the simulator's closed loop."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.signal import butter, cont2discrete, lfilter, lfilter_zi

from hhi_ml.errors import HhiError
from hhi_ml.sim.cohort import simulate_cohort
from hhi_ml.study import dead_time as D
from open_loop import open_loop_trials

RATE = 100.0


def test_the_lag_is_exact_for_a_ramp():
    """1/(Ts + 1) of the ramp t is t − T (1 − e^(−t/T)); the first-order hold is exact for it."""
    t = np.arange(300) / RATE
    for T in (0.003, 0.05, 0.4):
        y = D._lag(t[:, None], T, RATE)[:, 0]
        np.testing.assert_allclose(y, t - T * (1 - np.exp(-t / T)), atol=1e-12)
    np.testing.assert_allclose(D._lag(np.full((5, 2), 3.0), 0.2, RATE), 3.0)  # starts at rest


def test_the_gait_model_finds_the_step_frequency_and_explains_the_surge():
    rng = np.random.default_rng(0)
    speeds, surges = [], []
    for _ in range(4):
        t = np.arange(1200) / RATE
        u = 1.25 * np.clip(t / 1.5, 0, 1) * np.clip((t[-1] - t) / 1.5, 0, 1) * (1 + 0.1 * np.sin(0.9 * t))
        phase = 2 * np.pi * 1.93 * np.cumsum(np.sqrt(u / 1.2)) / RATE + rng.uniform(0, 2 * np.pi)
        surges.append(0.1 * np.minimum(u / 1.2, 1.3) * np.sin(phase))
        speeds.append(u + surges[-1] + 0.01 * rng.standard_normal(t.size))
    step = D.step_frequency(speeds, RATE)
    assert abs(step - 1.93) < 0.01
    for y, s in zip(speeds, surges):
        q = np.column_stack([np.ones(len(y)), D.gait_regressors(y, RATE, step)])
        fit = q @ np.linalg.lstsq(q, s, rcond=None)[0]
        assert 1 - np.var(s - fit) / np.var(s) > 0.98


def _first_order_lag(x: np.ndarray, T: float) -> np.ndarray:
    """1/(Ts + 1) by scipy (its first-order-hold discretisation, from rest at x[0]): the data are not
    made with the estimator's own functions."""
    b, a, _ = cont2discrete(([1.0], [T, 1.0]), 1 / RATE, method="foh")
    b = np.ravel(b)
    return lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])[0]


def _first_order_trials(tau_ms: float, T: tuple[float, float] = (0.3, 0.15), trials: int = 10, seed: int = 0):
    """Open loop: the follower's speed and turn rate first-order responses (scipy's) τ after a broadband
    wrench; four trials a block."""
    return open_loop_trials(tau_ms, lambda x: _first_order_lag(x, T[0]), lambda x: _first_order_lag(x, T[1]),
                            trials=trials, seed=seed, samples=1200, per_block=4)


@pytest.mark.parametrize("tau_ms", [40.0, 130.0])
def test_an_open_loop_first_order_response_gives_its_dead_time_and_time_constants(tau_ms):
    est = D.participant_dead_time(_first_order_trials(tau_ms), RATE, n_boot=40)
    assert est["source"] == "follower_body" and est["n_trials"] == 10
    assert abs(est["dead_time_ms"] - tau_ms) <= 10.0
    lo, hi = est["interval"]
    assert lo <= est["dead_time_ms"] <= hi
    assert est["time_constants_s"]["speed"] == pytest.approx(0.3, rel=0.2)
    assert est["time_constants_s"]["turn_rate"] == pytest.approx(0.15, rel=0.2)
    # a first-order follower is fitted with the first-order block, not the second-order one
    assert {b["order"] for b in est["linear_blocks"].values()} == {1}


def test_the_study_s_open_loop_case_from_the_handle():
    """tests/study/test_delay.py's open-loop participant, rebuilt here (velocity a static function of
    the force 80 ms earlier, the handle's path its integral): no follower columns, so the source is the
    handle, and in open loop the handle's motion does show the delay."""
    rng = np.random.default_rng(0)
    b, a = butter(2, 2.5 / (RATE / 2))
    d, n, parts = 8, 1200, []
    for k in range(12):
        f = lfilter(b, a, rng.normal(size=(n + d, 6)), axis=0) * 8.0
        early, f = f[:n], f[d:]
        v = 1.1 + 0.15 * np.tanh(early[:, 2] / 2.0) + 0.02 * rng.normal(size=n)
        w = 0.8 * np.tanh(early[:, 4] / 2.0) + 0.3 * np.sin(early[:, 0] / 3.0) + 0.05 * rng.normal(size=n)
        heading = np.concatenate([[0.0], np.cumsum(w[:-1]) / RATE])
        x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(heading[:-1])) / RATE])
        y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(heading[:-1])) / RATE])
        parts.append(pd.DataFrame({"block": 1 + k // 4, "trial": 1 + k % 4, "time": np.arange(n) / RATE, "X": x,
                                   "Y": y, "heading": heading,
                                   **{c: f[:, i] for i, c in enumerate(("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"))}}))
    est = D.participant_dead_time(pd.concat(parts, ignore_index=True), RATE, n_boot=20)
    assert est["source"] == "handle"
    assert abs(est["dead_time_ms"] - 80.0) <= 10.0


@pytest.fixture(scope="module")
def closed_loop():
    manifest, frames = simulate_cohort(participants=1, blocks=2, seed=0, follower_tracking=True)
    return manifest.participants["P01"]["truth"]["delay_ms"], frames["P01"]


def test_the_simulated_closed_loop_delay_is_recovered_from_the_follower_s_body(closed_loop):
    truth, frame = closed_loop
    est = D.participant_dead_time(frame, RATE, n_boot=50)
    assert est["source"] == "follower_body" and est["n_trials"] == 8
    assert abs(est["dead_time_ms"] - truth) <= 10.0, (truth, est)
    lo, hi = est["interval"]
    assert lo <= est["dead_time_ms"] <= hi and hi - lo < 40
    assert set(est["by_output"]) == {"speed", "turn_rate"}
    assert est["profile"]["lag_ms"][-1] == 300.0 and not est["at_limit"]


def test_from_the_handle_alone_the_delay_is_not_there(closed_loop):
    """The handle moves with the leader's hand, force and handle together: the same estimator
    finds the response at lag ≈ 0 however late the follower is — reported as source ``handle``."""
    truth, frame = closed_loop
    est = D.participant_dead_time(frame.drop(columns=["follower_X", "follower_Y", "follower_heading"]), RATE,
                                  n_boot=0)
    assert est["source"] == "handle" and est["interval"] is None
    assert est["dead_time_ms"] < truth - 40


def test_bad_inputs_are_one_line_errors(closed_loop):
    _, frame = closed_loop
    with pytest.raises(HhiError, match=r"dead time \(follower_body\): no column follower_X, follower_Y, "
                                       r"follower_heading in the data"):
        D.participant_dead_time(frame.drop(columns=["follower_X", "follower_Y", "follower_heading"]), RATE,
                                "follower_body")
    with pytest.raises(HhiError, match="dead time source 'trunk': expected one of follower_body, handle"):
        D.participant_dead_time(frame, RATE, "trunk")
    one = frame[(frame["block"] == 1) & (frame["trial"] == 1)]
    with pytest.raises(HhiError, match=r"dead time: 1 trial\(s\) longer than \d+ samples; expected at least 2"):
        D.participant_dead_time(one, RATE)
    broken = frame.copy()
    broken.loc[100, "Fz"] = np.nan
    with pytest.raises(HhiError, match="NaN/inf"):
        D.participant_dead_time(broken, RATE)


@pytest.fixture()
def seen_weights(monkeypatch):
    """Every trial-weight matrix the fit evaluates (row 0: the data; then one row per draw)."""
    seen = []
    real = D._output_costs

    def spy(out, grid, weights, *rest):
        seen.append(np.array(weights))
        return real(out, grid, weights, *rest)

    monkeypatch.setattr(D, "_output_costs", spy)
    return seen


def test_without_units_the_bootstrap_is_the_one_it_always_was(seen_weights):
    """units=None draws trials exactly as before units existed (af5c54d): every draw's trial counts
    are ``default_rng(seed).multinomial`` over the trials, the data's row all ones."""
    seen = seen_weights
    est = D.participant_dead_time(_first_order_trials(90.0, trials=8, seed=3), RATE, n_boot=20, seed=5)
    assert est["unit"] == "trial" and est["n_units"] == 8
    expected = np.vstack([np.ones(8), np.random.default_rng(5).multinomial(8, np.full(8, 1 / 8), 20)])
    draws = [w for w in seen if len(w) > 1]
    assert draws and all(np.array_equal(w, expected) for w in draws)
    lo, hi = est["interval"]
    assert lo <= est["sampling_interval"][0] <= est["sampling_interval"][1] <= hi  # the interval holds the bootstrap's


def test_the_interval_carries_the_outputs_disagreement_and_the_quantisation():
    """The scale factor is the Birge ratio of the two outputs' dead times (each variance floored by
    Δ²/12), and the interval stretches the bootstrap's sides by it, with z·Δ/√12 in quadrature."""
    step, q = 10.0, 100.0 / 12
    rng = np.random.default_rng(0)
    speed = np.concatenate([[80.0], 80.0 + 2.0 * rng.standard_normal(400)])
    turn = np.concatenate([[81.0], 81.0 + 2.0 * rng.standard_normal(400)])
    assert D._scale_factor({"speed": speed, "turn_rate": turn}, step) == 1.0  # agreeing: no model error
    late = np.concatenate([[110.0], turn[1:] + 29.0])
    v = np.var(speed[1:]) + q + np.var(late[1:]) + q
    assert D._scale_factor({"speed": speed, "turn_rate": late}, step) == pytest.approx(30.0 / np.sqrt(v))
    z = 1.959964
    lo, hi = D._widened(80.0, [78.0, 83.0], 3.0, step)
    assert lo == pytest.approx(80.0 - np.sqrt(36.0 + z * z * q)) and hi == pytest.approx(80.0 + np.sqrt(81.0 + z * z * q))
    assert D._widened(80.0, None, 1.0, step) is None
    lo, hi = D._widened(70.0, [72.0, 75.0], 1.0, step)  # τ̂ outside the bootstrap's (a draw-shy profile)
    assert hi == pytest.approx(70.0 + np.sqrt(25.0 + z * z * q)) and lo == pytest.approx(70.0 - z * np.sqrt(q))


def test_block_units_draw_a_block_s_trials_together(seen_weights):
    """Every draw weights a block's trials alike (the block's count), the data's row all ones."""
    seen = seen_weights
    frame = _first_order_trials(90.0, trials=12)  # blocks 1, 2, 3 of four trials each
    units = [int(b) for (b, _), _ in frame.groupby(["block", "trial"], sort=False)]
    est = D.participant_dead_time(frame, RATE, n_boot=30, units=units)
    assert est["unit"] == "block" and est["n_units"] == 3 and est["n_trials"] == 12
    draws = [w for w in seen if len(w) > 1]
    assert draws and all(len(w) == 31 for w in draws)
    w = draws[-1]
    np.testing.assert_array_equal(w[0], 1.0)
    blocks = w[1:].reshape(30, 3, 4)
    assert (blocks == blocks[:, :, :1]).all()  # a block's four trials together
    np.testing.assert_array_equal(blocks[:, :, 0].sum(axis=1), 3)  # three blocks drawn per draw
    assert (blocks[:, :, 0] != 1).any()  # and they are resampled, not the data again
    with pytest.raises(HhiError, match="dead time: 2 unit labels for 12 trials; expected one per trial"):
        D.participant_dead_time(frame, RATE, n_boot=0, units=[1, 2])
