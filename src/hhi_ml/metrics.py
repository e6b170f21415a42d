"""Per-output regression metrics, in the outputs' own units."""

from __future__ import annotations

import numpy as np


def r2(y_true: np.ndarray, y_pred: np.ndarray) -> np.ndarray:
    """Coefficient of determination per column: 1 − SS_res / SS_tot (negative when worse than the mean)."""
    y_true, y_pred = np.asarray(y_true, float), np.asarray(y_pred, float)
    ss_res = ((y_true - y_pred) ** 2).sum(axis=0)
    ss_tot = ((y_true - y_true.mean(axis=0)) ** 2).sum(axis=0)
    return 1.0 - ss_res / np.where(ss_tot > 0, ss_tot, np.nan)


def regression_metrics(y_true: np.ndarray, y_pred: np.ndarray, outputs, prefix: str = "test") -> dict[str, float]:
    """``{prefix}_r2_<out>``, ``{prefix}_mse_<out>``, ``{prefix}_mae_<out>`` for every output."""
    y_true, y_pred = np.asarray(y_true, float), np.asarray(y_pred, float)
    err = y_pred - y_true
    values = {"r2": r2(y_true, y_pred), "mse": (err**2).mean(axis=0), "mae": np.abs(err).mean(axis=0)}
    return {f"{prefix}_{name}_{out}": float(v[i]) for name, v in values.items() for i, out in enumerate(outputs)}
