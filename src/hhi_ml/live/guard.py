"""Checks on what goes into the decoder and what comes out, before the envelope acts on it.

- :func:`health` — per input sample: finite on the channels the decoder reads, within the
  sensor's range (a saturated or disconnected transducer reads its rail), and a status that is
  not a fault. An unhealthy sample is a watchdog fault.
- :class:`DistributionGuard` — inputs (and twists) far outside the decoder's training
  distribution, by the statistics saved with it (``input_mean``/``input_std`` of its training
  windows, its output scaler): an input with ``max_i |x_i − μ_i| / σ_i > z_limit``, or a
  twist faster than it learnt, ``max_j (|y_j| − |μ_j|) / σ_j > output_z_limit``. A decoder trained on one
  participant and driven by another can ask for several m/s where its own participant would
  not (the study's Q1 matrix); the envelope then slows the robot (``limited``) and counts it.
"""

from __future__ import annotations

import math

import numpy as np

from hhi_ml.live.batch import CHANNELS, FAULT


def sensor_range(spec, key: str = "source.range") -> np.ndarray:
    """Per-channel |value| limits (CHANNELS order) from a list of six numbers or a mapping."""
    from hhi_ml.errors import HhiError

    if isinstance(spec, dict):
        values = [spec.get(c) for c in CHANNELS]
    else:
        values = list(spec)
    try:
        out = np.asarray([np.inf if v is None else float(v) for v in values], dtype=np.float64)
    except (TypeError, ValueError):
        out = np.zeros(0)
    if out.shape != (len(CHANNELS),) or not (out > 0).all():
        raise HhiError(f"{key}={spec!r}: expected six positive limits, |{'|, |'.join(CHANNELS)}| (N, N·m)")
    return out


def health(wrench: np.ndarray, status: np.ndarray, columns: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Reason codes per sample: 0 healthy, 1 not finite, 2 out of range, 3 fault status."""
    x = wrench[:, columns]
    reason = np.zeros(len(wrench), np.int8)
    reason[status == FAULT] = 3
    reason[(np.abs(x) > limits[columns]).any(axis=1)] = 2
    reason[~np.isfinite(x).all(axis=1)] = 1
    return reason


REASONS = {1: "nan", 2: "range", 3: "status"}


def faults(batch, reason: np.ndarray) -> list[tuple[str, str]]:
    """(kind, detail) per reason present in a batch: the first sample with it, all its channels."""
    out = []
    for code in np.unique(reason[reason != 0]):
        first = int(np.argmax(reason == code))
        out.append((REASONS[int(code)], f"seq {int(batch.seq[first])}: "
                    + ", ".join(f"{c}={batch.wrench[first, i]:.4g}" for i, c in enumerate(CHANNELS))))
    return out


def hold(wrench: np.ndarray, reason: np.ndarray, last_good: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The wrench with each unhealthy sample replaced by the last healthy one before it, and the
    new last healthy sample."""
    values = wrench.copy()
    for i in range(len(values)):
        if reason[i]:
            values[i] = last_good
        else:
            last_good = values[i]
    return values, last_good
SMALL = 16  # batches up to this size are checked in Python floats (the loop's usual 1–2 samples)


def finite(values: np.ndarray) -> bool:
    """Every value of every channel finite (a few rows in Python floats, as :func:`healthy`)."""
    if len(values) > SMALL:
        return bool(np.isfinite(values).all())
    for row in values.tolist():
        for v in row:
            if v - v != 0.0:  # NaN and ±inf
                return False
    return True


def hold_lost(values: np.ndarray, before: np.ndarray | None, lost: np.ndarray) -> tuple[np.ndarray, dict[int, float]]:
    """Every channel finite, for the filter: a non-finite value becomes the last finite one of its
    channel (from ``before``, the row filtered before this batch; 0 before a channel ever had
    one). ``lost``: channels whose newest value was not finite, updated in place. A channel finite
    again after being lost takes its first new value from the batch's start (what came before is
    meaningless) and is returned with that value ({channel: value}), so its filter can restart on it.

    The health check sees the raw values first: this only keeps a channel no decoder reads now
    (or a fault already reported) from poisoning the state a later decoder would read."""
    values = values.copy()
    bad = ~np.isfinite(values)
    recovered = {}
    for c in np.flatnonzero(bad.any(axis=0) | lost).tolist():
        x, b = values[:, c], bad[:, c]  # a view: filled in place
        good = np.flatnonzero(~b)
        start = 0.0 if before is None else float(before[c])
        if lost[c] and len(good):
            start = recovered[c] = float(x[good[0]])
        index = np.maximum.accumulate(np.where(b, -1, np.arange(len(x))))  # the last finite row at or before each
        x[:] = np.where(index >= 0, x[np.maximum(index, 0)], start)
        lost[c] = b[-1]
    return values, recovered


def limit_pairs(columns: np.ndarray, limits: np.ndarray) -> tuple[tuple[int, float], ...]:
    """(channel, |limit|) of the channels checked, for :func:`healthy`."""
    return tuple(zip(np.asarray(columns).tolist(), np.asarray(limits)[columns].tolist()))


def healthy(wrench: np.ndarray, status: np.ndarray, pairs) -> bool:
    """True when every sample is healthy (``health`` all 0) — per wake, before the reasons are
    needed. A few samples are checked as Python floats, a tenth of numpy's per-call overhead."""
    if len(wrench) > SMALL:
        return not (status == FAULT).any() and bool(np.isfinite(x := wrench[:, [c for c, _ in pairs]]).all()) \
            and not (np.abs(x) > np.asarray([lim for _, lim in pairs])).any()
    if FAULT in status.tolist():
        return False
    for row in wrench.tolist():
        for c, lim in pairs:
            v = row[c]
            # NaN fails the comparison; ±inf passes it against an infinite limit but not v − v == 0
            if not (abs(v) <= lim and v - v == 0.0):
                return False
    return True


class DistributionGuard:
    """z-score limits against the decoder's training statistics (None: that side unchecked)."""

    def __init__(self, input_mean, input_std, output_mean, output_std, z_limit: float, output_z_limit: float,
                 input_names=None, output_names=None):
        def prep(m, s):
            if m is None or s is None:
                return None
            s = np.asarray(s, dtype=np.float64)
            return np.asarray(m, dtype=np.float64), np.where(s > 1e-12, s, 1.0)

        self.inputs, self.outputs = prep(input_mean, input_std), prep(output_mean, output_std)
        self.z_limit, self.output_z_limit = float(z_limit), float(output_z_limit)
        self.input_names = list(input_names or [f"input {i}" for i in range(len(input_mean if input_mean is not None else []))])
        self.output_names = list(output_names or ["v", "omega"])
        # per command, on a handful of values: Python floats (the same IEEE arithmetic) cost a
        # fifth of numpy's per-call overhead; (μ, σ) per input, (|μ|, σ) per output
        self._in = None if self.inputs is None else tuple(zip(*(a.tolist() for a in self.inputs)))
        self._out = None if self.outputs is None else \
            tuple((abs(m), s) for m, s in zip(*(a.tolist() for a in self.outputs)))

    @classmethod
    def for_predictor(cls, predictor, z_limit: float, output_z_limit: float) -> "DistributionGuard":
        out = predictor.decoder.output_scaler
        return cls(predictor.input_mean, predictor.input_std, out.mean, out.std, z_limit, output_z_limit,
                   predictor.inputs, predictor.outputs)

    def check(self, x: np.ndarray, y: np.ndarray | None) -> str | None:
        """Why ``x`` (decoder inputs) or ``y`` (its twist) is out of distribution, or None."""
        if self._in is not None and self.z_limit > 0:
            at, worst = _worst(x.tolist(), self._in, False)
            if worst > self.z_limit:
                return f"{self.input_names[at]} = {x[at]:.3g} is {worst:.1f} SD from the " \
                       f"training mean (limit {self.z_limit:g})"
        if y is not None and self._out is not None and self.output_z_limit > 0:
            ys = y.tolist()
            # one-sided: asking for more speed than it learnt is suspect, asking for less is not
            at, worst = _worst(ys, self._out, True)
            if worst > self.output_z_limit:  # NaN (a twist not yet finite) is never beyond
                return f"|{self.output_names[at]}| {abs(ys[at]):.2f} is {worst:.1f} SD beyond " \
                       f"the training twists (limit {self.output_z_limit:g})"
        return None


def _worst(values: list, stats, one_sided: bool) -> tuple[int, float]:
    """(index, value) of the first largest z — |v − μ| / σ, or (|v| − |μ|) / σ when one-sided —
    as numpy's argmax/max give it; NaN where numpy's maximum is NaN (an input NaN) or the twist
    is not finite (that side is skipped then), which no limit test passes."""
    at, worst = 0, -math.inf
    for i, (v, (m, s)) in enumerate(zip(values, stats)):
        if one_sided:
            if v - v != 0.0:
                return i, math.nan
            z = (abs(v) - m) / s
        else:
            z = abs(v - m) / s
            if z != z:
                return i, math.nan
        if z > worst:
            at, worst = i, z
    return at, worst
