"""Filters shared by the readers of recordings (:mod:`hhi_ml.importers.timebase`) and the study's
signals (:mod:`hhi_ml.study.follower_signals`): one Butterworth design, one zero-phase low-pass.

Zero-phase (forward and back, ``sosfiltfilt``): a time shift would bias what is measured from the
filtered signal (a lag, a dead time), so the filter must not delay; its gain is the design's
squared (at the cutoff −6 dB, not −3 dB). Each caller keeps its own order and shortest record.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import signal


def butterworth(order: int, hz: float | tuple[float, float], rate_hz: float, kind: str = "lowpass") -> np.ndarray:
    """Second-order sections of a digital Butterworth filter (``kind``: lowpass, highpass, bandpass with
    ``hz`` a pair), designed once per set of numbers (the study asks for the same one per trial)."""
    return _design(int(order), hz if np.isscalar(hz) else tuple(map(float, hz)), float(rate_hz), kind).copy()


@lru_cache(maxsize=32)
def _design(order: int, hz, rate_hz: float, kind: str) -> np.ndarray:
    # a copy to each caller: scipy's filters want a writable array, and the cached one must stay as designed
    return signal.butter(order, hz, btype=kind, fs=rate_hz, output="sos")


def bridge_nan(values: np.ndarray) -> np.ndarray:
    """Each column's NaN runs bridged linearly (a column of NaN only stays so; ends held): for
    filters and estimates that need every sample."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return _bridge(values)
    return np.column_stack([_bridge(values[:, j]) for j in range(values.shape[1])])


def _bridge(column: np.ndarray) -> np.ndarray:
    good = np.isfinite(column)
    if good.all() or not good.any():
        return column
    idx = np.arange(column.size)
    return np.interp(idx, idx[good], column[good])


def lowpass(values: np.ndarray, rate_hz: float, cutoff_hz: float | None, order: int,
            min_samples: int | None = None) -> np.ndarray:
    """Zero-phase Butterworth low-pass of ``order`` along axis 0 (module docstring); NaN samples stay
    NaN (bridged beneath the filter, so a dropout does not spread over its column).

    Returned unfiltered (a float copy) when there is nothing to filter: no cutoff, a cutoff at or
    above Nyquist, or fewer than ``min_samples`` rows (default 3 (2 ``order`` + 1), what the
    forward-backward pass pads at either end).
    """
    values = np.asarray(values, dtype=float)
    shortest = 3 * (2 * order + 1) if min_samples is None else min_samples
    if not cutoff_hz or cutoff_hz >= 0.5 * rate_hz or values.shape[0] < shortest:
        return values.copy()
    sos = butterworth(order, float(cutoff_hz), float(rate_hz))
    finite = np.isfinite(values)
    if finite.all():
        return signal.sosfiltfilt(sos, values, axis=0)
    out = signal.sosfiltfilt(sos, bridge_nan(values), axis=0)
    out[~finite] = np.nan
    return out
