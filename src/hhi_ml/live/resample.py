"""Input at the sensor's rate (100 Hz to 7 kHz) → samples at the decoder's rate, causally.

A decoder learnt from samples at its dataset's rate (100 Hz for the simulated cohort); its
delay and history are counted in those samples. Faster input is low-pass filtered and then
decimated:

- **Filter**: a Butterworth low-pass (``order`` 4, second-order sections, ``scipy.signal``),
  designed at the input rate with its cut-off at ``cutoff_hz`` (default a quarter of the
  decoder's rate: 25 Hz for 100 Hz). Causal (no look-ahead), so it delays the wrench: a
  Butterworth's group delay at low frequency is Σ_k 1/sin((2k − 1)π / 2n) / (2π f_c) — 2.61/(2π f_c)
  for order 4, 17 ms at 25 Hz (order 2: 9 ms) — while what would alias onto the decoder's band is
  attenuated (at 50 Hz −24 dB, at 75 Hz −38 dB). A guiding hand's wrench lives well below 10 Hz,
  so the pass band keeps it whole. The filter starts at rest on the first sample (no step from
  zero). The delay is in the session summary (``filter_delay_ms``).
- **Decimation**: every ``rate_in / rate_out``-th filtered sample (an exact integer
  accumulator, also for non-integer ratios such as 7000/100 or 1000/120), the first at once.
- **Same rate**: samples pass through untouched (no filter), so served commands equal offline
  ``predict`` on the same samples.

Lost samples (a sequence gap) are filled by holding the last value, up to ``max_fill``;
a longer gap — or a sample marked :data:`~hhi_ml.live.batch.RESTART` (``gap < 0``: the sensor
began a new stream) — restarts the filter on that sample and reports a discontinuity, after
which the decoder's window must be refilled (the loop resets it).

Values must be finite: an IIR filter's state keeps a NaN for good. The loop holds a lost
channel's last finite value and, when it is finite again, restarts that channel's filter
(:meth:`Resampler.restart_channel`).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from scipy import signal

from hhi_ml.errors import HhiError

RATE_TOLERANCE = 1e-3  # |rate_in / rate_out − 1| below this is "the same rate"


class Resampler:
    def __init__(self, rate_in: float, rate_out: float, *, order: int = 4, cutoff_hz: float | None = None,
                 max_fill: int = 10, channels: int = 6):
        rate_in, rate_out = float(rate_in), float(rate_out)
        if rate_in < rate_out * (1 - RATE_TOLERANCE):
            raise HhiError(f"source.rate_hz={rate_in:g}: slower than the decoder's {rate_out:g} Hz; a decoder "
                           f"needs input at least at the rate it was trained at")
        self.rate_in, self.rate_out, self.max_fill = rate_in, rate_out, int(max_fill)
        self.passthrough = abs(rate_in / rate_out - 1) < RATE_TOLERANCE
        ratio = Fraction(rate_out / rate_in).limit_denominator(100_000) if not self.passthrough else Fraction(1)
        self._p, self._q = ratio.numerator, ratio.denominator  # emit when the accumulator passes q
        self.cutoff_hz = float(cutoff_hz) if cutoff_hz else rate_out / 4
        if not self.passthrough:
            if not 0 < self.cutoff_hz < rate_out / 2:
                raise HhiError(f"filter.cutoff_hz={self.cutoff_hz:g}: expected between 0 and the decoder's Nyquist "
                               f"frequency {rate_out / 2:g} Hz")
            self.sos = signal.butter(int(order), self.cutoff_hz, fs=rate_in, output="sos")
            self._zi_unit = signal.sosfilt_zi(self.sos)  # (sections, 2): the state at rest for input 1
            self._sections = [(float(b0), float(b1), float(b2), float(a1), float(a2))
                              for b0, b1, b2, _a0, a1, a2 in self.sos]
        self.channels = channels
        # what a datagram that completes no decoder-rate sample returns (most of them, when decimating)
        self._none = np.zeros((0, channels)), np.zeros(0, np.int64)
        for a in self._none:
            a.flags.writeable = False
        self.reset()

    def reset(self) -> None:
        """Forget the filter state and phase: the next sample starts afresh (emitted at once)."""
        self._zi = None
        self._acc = self._q - self._p
        self._last = None

    def restart_channel(self, channel: int, value: float) -> None:
        """One channel's filter at rest on ``value``, the others untouched: it was lost (held, or
        never finite) and is back."""
        if self._last is not None:
            self._last[channel] = value
        if not self.passthrough and self._zi is not None:
            for (z0, z1), (u0, u1) in zip(self._zi, self._zi_unit.tolist()):
                z0[channel], z1[channel] = u0 * value, u1 * value

    @property
    def delay_s(self) -> float:
        """The filter's group delay at low frequency (0 when passing through)."""
        if self.passthrough:
            return 0.0
        w, gd = signal.group_delay(signal.sos2tf(self.sos), w=[self.cutoff_hz / 20], fs=self.rate_in)
        return float(gd[0]) / self.rate_in

    def push(self, values: np.ndarray, gaps: np.ndarray) -> tuple[np.ndarray, np.ndarray, int | None]:
        """Decoder-rate samples for input rows ``values`` (n, channels) in time order, with
        ``gaps[i]`` samples lost just before row i (``RESTART``, negative: a new stream begins
        there). Returns (samples (m, channels), the index into ``values`` of the newest input
        each one used (−1: the previous batch's last), the first output after a gap longer than
        ``max_fill`` or a restart, or None)."""
        values = np.asarray(values, dtype=np.float64)
        gaps = np.asarray(gaps, dtype=np.int64)
        if not gaps.any():  # the usual case, kept cheap: the loop calls this for every datagram
            out, index = self._lean(values) if not self.passthrough and self._zi is not None and len(values) \
                else self._segment(values, None)
            return out, index, None
        long = np.flatnonzero((gaps > self.max_fill) | (gaps < 0))
        if not len(long):
            out, index = self._segment(values, gaps)
            return out, index, None
        parts, indices, restart = [], [], None
        bounds = [0, *long.tolist(), len(values)]
        for start, stop in zip(bounds[:-1], bounds[1:]):
            if start == stop:
                continue
            seg_gaps = gaps[start:stop].copy()
            if start in long:  # the window before the gap means nothing now: start afresh
                self.reset()
                seg_gaps[0] = 0
                restart = sum(len(p) for p in parts) if restart is None else restart
            out, index = self._segment(values[start:stop], seg_gaps)
            parts.append(out)
            indices.append(np.where(index >= 0, index + start, index if start == 0 else start - 1))
        return np.concatenate(parts), np.concatenate(indices), restart

    def _segment(self, values: np.ndarray, gaps: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        n = len(values)
        if n == 0:
            return np.zeros((0, self.channels)), np.zeros(0, np.int64)
        if gaps is not None and self._last is None and gaps[0]:
            gaps = gaps.copy()
            gaps[0] = 0  # nothing before the first sample to hold
        if gaps is not None and gaps.any():
            # hold the last value over the lost samples, so the time base stays true
            repeat = 1 + gaps
            source = np.repeat(np.arange(n), repeat)
            real = np.zeros(len(source), bool)
            real[np.cumsum(repeat) - 1] = True
            previous = np.vstack([values[:1] if self._last is None else self._last[None], values[:-1]])
            expanded = np.where(real[:, None], values[source], previous[source])
            index = np.where(real, source, source - 1)
        else:
            expanded, index = values, np.arange(n)
        self._last = values[-1].copy()
        if self.passthrough:
            return expanded, index
        if self._zi is None:  # at rest on the first value: per section, the two states of each channel
            first = expanded[0].tolist()
            self._zi = [([u0 * v for v in first], [u1 * v for v in first]) for u0, u1 in self._zi_unit.tolist()]
        filtered = self._biquads(expanded)
        emit, acc = [], self._acc
        for i in range(len(expanded)):  # every q/p-th sample, exactly
            acc += self._p
            if acc >= self._q:
                acc -= self._q
                emit.append(i)
        self._acc = acc
        return filtered[emit], index[emit]

    def _lean(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``_segment`` without gaps on a running filter, in Python floats: only the emitted
        rows become arrays (none, for most datagrams)."""
        self._last = values[-1].copy()
        rows = self._filter_rows(values.tolist())
        emit, acc, p, q = [], self._acc, self._p, self._q
        for i in range(len(rows)):
            acc += p
            if acc >= q:
                acc -= q
                emit.append(i)
        self._acc = acc
        if not emit:
            return self._none
        return np.asarray([rows[i] for i in emit], dtype=np.float64), np.asarray(emit, dtype=np.int64)

    def _biquads(self, x: np.ndarray) -> np.ndarray:
        """The cascade in direct form II transposed, as ``scipy.signal.sosfilt`` computes it (tested
        equal), without its per-call overhead: a tenth of a millisecond, ten times what one
        sample's arithmetic costs here — and the loop calls it for every datagram."""
        return np.asarray(self._filter_rows(x.tolist()), dtype=np.float64).reshape(x.shape)

    def _filter_rows(self, rows: list) -> list:
        """Filter rows (lists of floats, in time order) in place; Python floats: cheaper than numpy on six values."""
        for row in rows:
            for (b0, b1, b2, a1, a2), (z0, z1) in zip(self._sections, self._zi):
                for c, v in enumerate(row):
                    y = b0 * v + z0[c]
                    z0[c] = b1 * v - a1 * y + z1[c]
                    z1[c] = b2 * v - a2 * y
                    row[c] = y
        return rows
