"""Q2's dead time with a second-order linear block (study/dead_time.py): the block against its closed
form, and an open-loop second-order follower (made by scipy, not by the estimator) whose onset the
fit recovers — where a first-order block alone is late by tens of ms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lsim

from hhi_ml.study import dead_time as D
from open_loop import open_loop_trials

RATE = 100.0


def _ramp_response(t: np.ndarray, zeta: float, omega: float) -> np.ndarray:
    """ω²/(s² + 2ζωs + ω²) of the ramp t from rest (ζ < 1), by inverse Laplace transform."""
    wd = omega * np.sqrt(1 - zeta ** 2)
    return (t - 2 * zeta / omega
            + np.exp(-zeta * omega * t) / omega * (2 * zeta * np.cos(wd * t)
                                                   + (2 * zeta ** 2 - 1) / np.sqrt(1 - zeta ** 2) * np.sin(wd * t)))


@pytest.mark.parametrize("zeta, omega", [(0.3, 25.0), (0.7, 8.0), (0.99, 40.0)])
def test_the_second_order_block_is_exact_for_a_ramp(zeta, omega):
    """Inputs linear between samples are what the first-order hold assumes: exact for a ramp, from rest."""
    t = np.arange(300) / RATE
    y = D.response(np.column_stack([t, 2 * t]), (zeta, omega), RATE)
    np.testing.assert_allclose(y[:, 0], _ramp_response(t, zeta, omega), atol=1e-10)
    np.testing.assert_allclose(y[:, 1], 2 * _ramp_response(t, zeta, omega), atol=1e-10)
    np.testing.assert_allclose(D.response(np.full((6, 2), -1.5), (zeta, omega), RATE), -1.5)  # starts at rest


def _second_order(x: np.ndarray, zeta: float, omega: float) -> np.ndarray:
    """scipy's continuous-time simulation (lsim, linear between samples) from rest at x[0]."""
    t = np.arange(len(x)) / RATE
    return x[0] + lsim(([omega ** 2], [1.0, 2 * zeta * omega, omega ** 2]), x - x[0], t)[1]


def _trials(tau_ms: float, zeta: tuple[float, float], omega: tuple[float, float], trials: int = 4, seed: int = 1):
    """Open loop: speed and turn rate second-order responses (scipy's) τ after a broadband wrench;
    two trials a block."""
    return open_loop_trials(tau_ms, lambda x: _second_order(x, zeta[0], omega[0]),
                            lambda x: _second_order(x, zeta[1], omega[1]), trials=trials, seed=seed, samples=800,
                            per_block=2)


def test_an_open_loop_second_order_response_gives_its_onset_within_a_sample():
    """Overshoot 30 % (speed) and 10 % (turning): the block is chosen second order on both outputs,
    the onset found within a sample, and the ζ's within the fine grid's step (25 %) of the truth."""
    est = D.participant_dead_time(_trials(70.0, zeta=(0.36, 0.6), omega=(12.0, 20.0)), RATE, n_boot=0, gait=False,
                                  max_delay_ms=150.0)
    assert abs(est["dead_time_ms"] - 70.0) <= 1000 / RATE, est["dead_time_ms"]
    blocks = est["linear_blocks"]
    assert blocks["speed"]["order"] == 2 and blocks["turn_rate"]["order"] == 2, blocks
    assert blocks["speed"]["damping_ratio"] == pytest.approx(0.36, rel=0.25)
    assert blocks["turn_rate"]["damping_ratio"] == pytest.approx(0.6, rel=0.25)
    # the time constant reported is the block's centroid 2ζ/ω
    assert est["time_constants_s"]["speed"] == pytest.approx(2 * 0.36 / 12.0, rel=0.25)
