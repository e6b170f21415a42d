r"""Q2's two delay estimates, as pure functions.

**Best shift** (the study's quantity). Decoders are trained with the wrench taken d ms before the
twist it predicts, over a grid of d, several seeds and held-out-trial folds. The best shift is
the d of highest mean test R²; its uncertainty comes from a bootstrap over the repetitions
(seeds × folds): resample them, take the argmax of the mean curve, report the 2.5–97.5 %
interval. A parabola through the peak and its neighbours refines the estimate between grid
points.

**Dead time from the handle's own kinematics** (not the robot labels, whose controller adds its
own lag). A causal FIR model — ridge regression of the handle's motion y(t) (speed along its
path and turn rate, each z-scored) on the wrench at lags 0 … L:

    y(t) = Σ_c Σ_{l=0..L} β_{c,l} F_c(t − l) + ε

is fitted within trials (no lag crosses a trial boundary). Its impulse-response energy per lag,
e_l = Σ_c β_{c,l}² (inputs z-scored), is zero until the response begins; the dead time is the
first lag at which e_l reaches ``threshold`` (one half) of max e — the onset of the response, not its peak,
so the follower's own response lag (the time constant after the onset) does not inflate it.

Limits. Force and motion are in a closed loop: the follower's motion changes the force at once
(the arm is a spring between the two hands), and the leader's own motion moves the handle and
the force together at lag 0. On closed-loop data both effects put energy at short lags, so the
onset estimate is biased toward zero and should be read as a lower bound; on open-loop data
(motion a function of delayed force) it recovers the delay. The best shift, for its part,
mixes dead time with response lag and with the labelling controller's lag.
"""

from __future__ import annotations

import numpy as np

from hhi_ml.errors import HhiError


def best_shift(delays_ms, scores, *, n_boot: int = 2000, seed: int = 0, refine: bool = True) -> dict:
    """Best delay from an R² grid ``scores`` of shape (n_delays, n_repetitions).

    Returns ``best_delay_ms`` (parabola-refined if ``refine``), ``grid_best_ms``, ``interval``
    (bootstrap 95 % over repetitions), the mean curve and its 95 % band, and the percentage
    change of the mean from the zero shift (the study's tables).
    """
    delays = np.asarray(delays_ms, dtype=float)
    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.shape[0] != delays.size or delays.size < 2:
        raise HhiError(f"best_shift: scores shape {scores.shape} does not match {delays.size} delays")
    order = np.argsort(delays)
    delays, scores = delays[order], scores[order]
    mean = np.nanmean(scores, axis=1)
    rng = np.random.default_rng(seed)
    reps = scores.shape[1]
    boot_best = np.empty(n_boot)
    boot_means = np.empty((n_boot, delays.size))
    for b in range(n_boot):
        sample = scores[:, rng.integers(0, reps, reps)]
        boot_means[b] = np.nanmean(sample, axis=1)
        boot_best[b] = _peak(delays, boot_means[b], refine)
    zero = np.flatnonzero(delays == 0)
    change = (100.0 * (mean - mean[zero[0]]) / abs(mean[zero[0]])) if zero.size and mean[zero[0]] != 0 else None
    return {
        "best_delay_ms": float(_peak(delays, mean, refine)),
        "grid_best_ms": float(delays[int(np.nanargmax(mean))]),
        "interval": [float(np.percentile(boot_best, 2.5)), float(np.percentile(boot_best, 97.5))],
        "delays_ms": delays.tolist(),
        "mean_r2": mean.tolist(),
        "band": [np.percentile(boot_means, 2.5, axis=0).tolist(), np.percentile(boot_means, 97.5, axis=0).tolist()],
        "change_from_zero_pct": None if change is None else change.tolist(),
        "repetitions": int(reps),
    }


def _peak(x: np.ndarray, y: np.ndarray, refine: bool) -> float:
    i = int(np.nanargmax(y))
    if not refine or i == 0 or i == len(x) - 1:
        return float(x[i])
    x0, x1, x2 = x[i - 1:i + 2]
    y0, y1, y2 = y[i - 1:i + 2]
    # vertex of the parabola through three (possibly unevenly spaced) points
    denom = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denom
    b = (x2**2 * (y0 - y1) + x1**2 * (y2 - y0) + x0**2 * (y1 - y2)) / denom
    if a >= 0:
        return float(x1)
    return float(np.clip(-b / (2 * a), x0, x2))


def handle_kinematics(time: np.ndarray, x: np.ndarray, y: np.ndarray, smoothing_s: float = 0.1) -> np.ndarray:
    """Speed along the path and turn rate of the handle, (n, 2), by smoothed differentiation."""
    from hhi_ml.robot.reference import reference_from_path

    ref = reference_from_path(time, x, y, smoothing_s=smoothing_s)
    return np.column_stack([ref["v_r"], ref["omega_r"]])


def fir_response(force: np.ndarray, motion: np.ndarray, trial: np.ndarray, max_lag: int,
                 alpha: float = 1.0) -> np.ndarray:
    """Ridge FIR from force (n, k) to motion (n, m) at lags 0..max_lag, within trials.

    Returns the impulse-response energy per lag, shape (max_lag + 1,), summed over inputs and
    outputs (both z-scored).
    """
    force = np.asarray(force, float)
    motion = np.asarray(motion, float)
    force = (force - force.mean(0)) / np.where(force.std(0) > 0, force.std(0), 1)
    motion = (motion - motion.mean(0)) / np.where(motion.std(0) > 0, motion.std(0), 1)
    rows, targets = [], []
    for t in np.unique(trial):
        idx = np.flatnonzero(trial == t)
        if len(idx) <= max_lag:
            continue
        f = force[idx]
        # row j: f[j + L], f[j + L − 1], …, f[j]  → lags 0..L for target j + L
        view = np.lib.stride_tricks.sliding_window_view(f, max_lag + 1, axis=0)[:, :, ::-1]  # (n−L, k, L+1)
        rows.append(view.reshape(len(view), -1))
        targets.append(motion[idx][max_lag:])
    if not rows:
        raise HhiError(f"fir_response: no trial longer than the {max_lag}-sample lag window")
    A, Y = np.concatenate(rows), np.concatenate(targets)
    A = A - A.mean(0)
    Y = Y - Y.mean(0)
    beta = np.linalg.solve(A.T @ A + alpha * len(A) * 1e-3 * np.eye(A.shape[1]), A.T @ Y)  # (k·(L+1), m)
    k = force.shape[1]
    beta = beta.reshape(k, max_lag + 1, -1)
    return (beta**2).sum(axis=(0, 2))


def dead_time(force, motion, trial, rate_hz: float, max_lag_ms: float = 400.0, threshold: float = 0.5,
              alpha: float = 1.0) -> dict:
    """Onset of the FIR impulse response from force to handle motion, in ms (see module doc)."""
    max_lag = int(round(max_lag_ms * rate_hz / 1000.0))
    energy = fir_response(force, motion, trial, max_lag, alpha)
    onset = int(np.flatnonzero(energy >= threshold * energy.max())[0])
    return {"dead_time_ms": onset * 1000.0 / rate_hz, "peak_ms": float(np.argmax(energy)) * 1000.0 / rate_hz,
            "energy": (energy / energy.max()).tolist(), "lag_ms": (np.arange(max_lag + 1) * 1000.0 / rate_hz).tolist()}
