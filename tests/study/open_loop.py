"""Open-loop followers for the dead-time tests, made by scipy's filters (never the estimator's own)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.signal import butter, lfilter

RATE = 100.0
WRENCH_SCALE = np.array([3, 1, 12, 0.1, 0.3, 0.1])  # N, N, N, N·m, N·m, N·m


def open_loop_trials(tau_ms: float, speed_response, turn_response, *, trials: int, seed: int, samples: int,
                     per_block: int) -> pd.DataFrame:
    """The follower's speed and turn rate ``speed_response`` / ``turn_response`` (1-D signal → signal)
    τ after a broadband wrench (the forward force through a dead band), plus noise on the speed; the
    trunk's pose integrates them, the handle 0.4 m ahead of it."""
    rng = np.random.default_rng(seed)
    b, a = butter(2, 4.0 / (RATE / 2))
    d, n = int(round(tau_ms * RATE / 1000)), samples
    frames = []
    for k in range(trials):
        w = lfilter(b, a, rng.normal(size=(n + d, 6)), axis=0) * WRENCH_SCALE
        w[:, 2] += 8.0
        early, w = w[:n], w[d:]  # the wrench τ before each sample
        drive_u = 0.12 * np.sign(early[:, 2]) * np.maximum(np.abs(early[:, 2]) - 1.0, 0)
        u = speed_response(drive_u) + 0.01 * rng.standard_normal(n)
        r = turn_response(0.08 * early[:, 0] + 0.6 * early[:, 4])
        psi = np.cumsum(r) / RATE
        x, y = np.cumsum(u * np.cos(psi)) / RATE, np.cumsum(u * np.sin(psi)) / RATE
        frames.append(pd.DataFrame({"participant": "P01", "block": 1 + k // per_block, "trial": 1 + k % per_block,
                                    "time": np.arange(n) / RATE, "X": x + 0.4 * np.cos(psi),
                                    "Y": y + 0.4 * np.sin(psi), "heading": psi,
                                    **{c: w[:, j] for j, c in enumerate(("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"))},
                                    "follower_X": x, "follower_Y": y, "follower_heading": psi}))
    return pd.concat(frames, ignore_index=True)
