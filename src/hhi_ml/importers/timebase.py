"""One uniform time grid: a device's true clock from its stamps, and resampling onto the grid.

A DAQ or motion-capture device samples uniformly; what jitters is the *host's* stamp on each
sample (the study's LabVIEW log carries Windows time stamps, not the DAQ buffer's). So the
device clock is fitted as a line, stamp ≈ t0 + period · index, robustly (a median slope over
half-record spans, a median intercept, then least squares on the samples within 4 robust
standard deviations), and the samples are placed at the fitted times. Two things are not
jitter: dropped samples — a step of the stamps longer than 1.5 periods beyond their own noise,
after which the stamps sit a whole number of periods later — advance the sample index, so the
line is fitted through the true sample numbers and the missing samples become NaN rows (the
pipeline's gap rules then fill or void them, as for occlusions); and a coarse host clock's
tick (a 64 Hz Windows clock stamping a 1 kHz DAQ repeats each stamp ~16 times), through whose
middle the line is fitted.

Resampling to the dataset rate is linear interpolation at the grid times; when that decimates
(1000 or 120 Hz → 100 Hz) a zero-phase Butterworth low-pass at ``cutoff`` × the dataset rate
is applied first, so frequencies the grid cannot carry do not alias into it (zero-phase so the
filter adds no lag that alignment would have to absorb). NaN samples (occluded frames) stay
NaN: a grid point is NaN when either neighbouring sample is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.signals import lowpass


@dataclass(frozen=True)
class Clock:
    """A fitted device clock: sample k was taken at ``t0 + period * k`` (s).

    ``index`` (None: every sample is there) gives the device sample of each stamped record row
    when samples were dropped; ``gaps`` lists them as (first missing sample, how many, file line
    of the row after the gap, or -1); ``tick_s`` is a coarse host clock's resolution.
    """

    t0: float
    period: float
    n: int
    jitter_rms_s: float = 0.0
    jitter_max_s: float = 0.0
    index: np.ndarray | None = field(default=None, compare=False, repr=False)
    gaps: tuple[tuple[int, int, int], ...] = ()
    tick_s: float | None = None

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.period

    @property
    def times(self) -> np.ndarray:
        return self.t0 + self.period * np.arange(self.n)

    @property
    def end(self) -> float:
        return self.t0 + self.period * (self.n - 1)

    def expand(self, values: np.ndarray) -> np.ndarray:
        """One row per stamp → one row per device sample, NaN for the samples dropped."""
        values = np.asarray(values, dtype=float)
        if self.index is None:
            return values
        if len(values) != len(self.index):
            raise ValueError(f"{len(values)} rows for a clock of {len(self.index)} stamps")
        out = np.full((self.n,) + values.shape[1:], np.nan)
        out[self.index] = values
        return out

    def describe(self) -> dict:
        out = {"rate_hz": round(self.rate_hz, 6), "samples": self.n, "start_s": round(self.t0, 6),
               "jitter_rms_ms": round(1e3 * self.jitter_rms_s, 4), "jitter_max_ms": round(1e3 * self.jitter_max_s, 4)}
        if self.tick_s:
            out["tick_ms"] = round(1e3 * self.tick_s, 4)
        if self.gaps:
            sizes = [g for _, g, _ in self.gaps]
            # where: seconds from the record's first sample, as every stream's time counts from there
            at = [{"at_s": round(self.period * k, 3), "samples": int(g), **({"line": line} if line >= 0 else {})}
                  for k, g, line in self.gaps[:MAX_GAPS_LISTED]]
            out["gaps"] = {"count": len(sizes), "missing_samples": int(sum(sizes)), "longest_samples": int(max(sizes)),
                           "at": at}
        return out


MAX_GAPS_LISTED = 20    # the report lists the first gaps of a stream, and counts them all
REPEAT_SHARE = 0.05     # stamps repeating this often come from a clock coarser than the samples
GAP_STEP = 1.5          # a step longer than this many periods (beyond the stamps' own noise) may be a gap
NOISE_SPAN = 65         # samples: the running median the stamps' noise is measured about
LEVEL_SPAN = 1000       # samples each side of a gap whose median levels tell how many are missing


def _line(index: np.ndarray | None, lines: np.ndarray | None, k: int, item: str = "line") -> str:
    if lines is not None and 0 <= k < len(lines):
        return f"{item} {int(lines[k])}"
    return f"sample {k}"


def _seconds(value: float) -> str:
    # epoch stamps (a bag's) need their decimals; a log's seconds read better short
    return f"{value:.6f}" if abs(value) >= 1e5 else f"{value:.6g}"


def stamp_tick(stamps: np.ndarray) -> float | None:
    """The tick of a coarse host clock — one that gives several samples the same stamp — or None.

    A 1 kHz DAQ stamped by a 64 Hz Windows clock repeats each stamp ~16 times, then steps by
    one tick (15.6 ms): the typical non-zero step is the tick.
    """
    dt = np.diff(np.asarray(stamps, dtype=float))
    if dt.size == 0 or np.mean(dt == 0) < REPEAT_SHARE:
        return None
    moved = dt[dt > 0]
    return float(np.median(moved)) if moved.size else None


def check_stamps(stamps: np.ndarray, where: str, lines: np.ndarray | None = None, *, strict: bool = False,
                 name: str = "time", item: str = "line", hint: str = "") -> None:
    """The readers' one check of a stamp column: every stamp a number, none going back.

    A repeated stamp is a coarse clock's tick, normal for a host clock (the sample index carries
    the order, the clock fit the timing) — refused only when ``strict``. A stamp going back is
    refused, except by less than one tick of a coarse clock (within a tick the stamps carry no
    order). The error names the file's line (``lines``) or the ``item`` (message) number.
    """
    stamps = np.asarray(stamps, dtype=float)
    bad = ~np.isfinite(stamps)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise HhiError(f"{where}: {_line(None, lines, k, item)}: {name} stamp missing; expected a number of seconds")
    dt = np.diff(stamps)
    tick = None if strict else stamp_tick(stamps)
    wrong = (dt <= 0) if strict else (dt < -(tick or 0.0))
    if wrong.any():
        k = int(np.flatnonzero(wrong)[0]) + 1
        what = "repeats" if dt[k - 1] == 0 else "goes back from"
        expected = "strictly increasing" if strict else "never going back (repeats are a coarse clock's, accepted)"
        raise HhiError(f"{where}: {_line(None, lines, k, item)}: {name} {_seconds(stamps[k])} s {what} "
                       f"{_seconds(stamps[k - 1])} s; expected {name}s {expected}{hint}")


def _trimmed_mean(values: np.ndarray, cut: float) -> float:
    """The mean of ``values`` without the ``cut`` share at either end."""
    values = np.sort(values)
    drop = min(int(cut * values.size), (values.size - 1) // 2)
    return float(values[drop:values.size - drop].mean())


def nominal_period(stamps: np.ndarray, index: np.ndarray | None = None) -> float:
    """The device period behind ``stamps`` (at device samples ``index``), robust to jitter and ticks.

    The median step for a fine clock (dropped samples are rare steps); else the slope over
    half-record spans — their median, or for a coarse clock, whose spans come in whole ticks,
    their 25 %-trimmed mean (a median would pick one tick count).
    """
    t = np.asarray(stamps, dtype=float)
    k = np.arange(t.size, dtype=float) if index is None else np.asarray(index, dtype=float)
    coarse = stamp_tick(t) is not None
    if index is None and not coarse:
        return float(np.median(np.diff(t)))
    span = max(1, t.size // 2)
    slopes = (t[span:] - t[:-span]) / (k[span:] - k[:-span])
    return float(_trimmed_mean(slopes, 0.25) if coarse else np.median(slopes))


def _noise(t: np.ndarray, period: float, tick: float | None) -> float:
    """How far stamps stray from their local level: the running median keeps a gap's step sharp."""
    from scipy.ndimage import median_filter

    resid = t - period * np.arange(t.size)
    width = max(NOISE_SPAN, 4 * int(np.ceil((tick or 0.0) / period)) + 1) | 1
    width = min(width, t.size - (1 - t.size % 2))
    return float(np.quantile(np.abs(resid - median_filter(resid, width, mode="nearest")), 0.99))


def _pooled_period(t: np.ndarray, edges: list[int], fallback: float) -> float:
    """The median slope over half-stretch spans of every stretch between candidate gaps: a gap
    between stretches cannot skew it, nor a late stamp inside one."""
    slopes = []
    for a, b in zip(edges[:-1], edges[1:]):
        span = (b - a) // 2
        if span >= 1:
            slopes.append((t[a + span:b] - t[a:b - span]) / span)
    period = float(np.median(np.concatenate(slopes))) if slopes else fallback
    return period if np.isfinite(period) and period > 0 else fallback


def _level_shift(level: np.ndarray, index: np.ndarray, period: float, prev: int, at: int, nxt: int) -> float:
    """How much later (s) the stamps from ``at`` sit than those before it, beyond the index step.

    Levels are 10 %-trimmed means: robust to late stamps like a median, but not held to the
    values of a coarse clock's ticks as a median is."""
    after = _trimmed_mean(level[at:min(nxt, at + LEVEL_SPAN)], 0.1)
    before = _trimmed_mean(level[max(prev, at - LEVEL_SPAN):at], 0.1)
    return float(after - before + period * (index[at] - index[at - 1] - 1))


def sample_index(stamps: np.ndarray, step: float = GAP_STEP) -> np.ndarray:
    """The device sample of each stamp: 0, 1, 2, … advancing past the samples dropped at a gap.

    A candidate gap is a step longer than ``step`` periods plus 2.5 × the stamps' own noise
    (host jitter, a coarse clock's tick; measured about a running median, which keeps a gap's
    step sharp), so jitter and ticks are never taken for gaps. It is a gap when the stamps after
    it sit later than those before by what the step says — the difference of their levels
    (:func:`_level_shift`), rounded to whole periods: a late stamp is a step up and back down
    with no change of level. A gap shorter than the stamps' noise cannot be told from jitter and
    stays jitter. Stamps must be finite.
    """
    t = np.asarray(stamps, dtype=float)
    k = np.arange(t.size)
    if t.size < 3:
        return k
    period = nominal_period(t)
    if not np.isfinite(period) or period <= 0:
        return k
    noise = _noise(t, period, stamp_tick(t))
    steps = np.diff(t)
    starts = (np.flatnonzero(steps > step * period + 2.5 * noise) + 1).tolist()
    if not starts:
        return k
    edges = [0, *starts, t.size]
    period = _pooled_period(t, edges, period)
    index = k
    for _ in range(2):  # again with the period refitted through the first pass's index
        level = t - period * index
        lost = np.zeros(t.size, dtype=int)
        gaps = []  # a candidate's levels are measured up to its neighbours; the sizes then up to real gaps
        for prev, at, nxt in zip(edges[:-2], edges[1:-1], edges[2:]):
            shift = _level_shift(level, index, period, prev, at, nxt)
            # half a period of slack: the step is one sample's period plus the gap, give or take the noise
            if shift >= 0.5 * period and shift >= steps[at - 1] - 1.5 * period - 2.5 * noise:
                gaps.append(at)
        bounds = [0, *gaps, t.size]
        for prev, at, nxt in zip(bounds[:-2], bounds[1:-1], bounds[2:]):
            lost[at] = max(0, int(np.rint(_level_shift(level, index, period, prev, at, nxt) / period)))
        index = k + np.cumsum(lost)
        period = nominal_period(t, index)
    return index


def _robust_line(t: np.ndarray, k: np.ndarray, slope: float) -> tuple[float, float]:
    """(intercept, slope) of stamps ``t`` at samples ``k``: a median intercept, then least squares
    on the stamps within 4 robust standard deviations of that line."""
    intercept = float(np.median(t - slope * k))
    resid = t - (intercept + slope * k)
    mad = 1.4826 * float(np.median(np.abs(resid - np.median(resid))))
    inlier = np.abs(resid) <= max(4.0 * mad, 1e-9 * max(1.0, abs(t[-1])))
    if inlier.sum() >= 2:
        slope, intercept = np.polyfit(k[inlier], t[inlier], 1)
    return float(intercept), float(slope)


def _gaps(k: np.ndarray, lines: np.ndarray | None) -> tuple[tuple[int, int, int], ...]:
    """(first missing sample, how many, file line after the gap or -1) for each jump of the index."""
    steps = np.diff(k).astype(int)
    return tuple((int(k[j]) + 1, int(steps[j] - 1), int(lines[j + 1]) if lines is not None else -1)
                 for j in np.flatnonzero(steps > 1))


def fit_clock(stamps: np.ndarray | None, where: str, *, rate_hz: float | None = None, n: int | None = None,
              lines: np.ndarray | None = None, max_jitter_s: float = 0.05) -> Clock:
    """The device clock behind ``stamps`` (or a uniform one at ``rate_hz`` from 0 s for ``n`` samples).

    Gaps (dropped samples) are found by stamp first (:func:`sample_index`), so the line is fitted
    through each stamp's true sample number and a gap cannot skew it. A coarse host clock reads
    the time of its last tick, so its stamps are on average half a tick early: the line is
    fitted through the middle of each tick. Stamps that stray more than ``max_jitter_s`` from
    the fitted line are not jitter but a broken record (a clock reset, a stamp out of place): one
    error naming the line.
    """
    if stamps is None:
        if rate_hz is None or not np.isfinite(rate_hz) or rate_hz <= 0:
            raise HhiError(f"{where}: no time stamps and no rate; expected a positive sample rate (Hz) in the config")
        if n is None or n < 2:
            raise HhiError(f"{where}: {n or 0} samples; expected at least 2")
        return Clock(0.0, 1.0 / float(rate_hz), int(n))
    t = np.asarray(stamps, dtype=float)
    if t.size < 2:
        raise HhiError(f"{where}: {t.size} samples; expected at least 2")
    if not np.isfinite(t).all():
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise HhiError(f"{where}: {_line(None, lines, k)}: time stamp missing; expected a number of seconds")
    tick = stamp_tick(t)
    if tick is not None:
        t = t + 0.5 * tick
    k = sample_index(t).astype(float)
    span = max(1, t.size // 2)
    slope = float(np.median((t[span:] - t[:-span]) / (k[span:] - k[:-span])))
    if not np.isfinite(slope) or slope <= 0:
        raise HhiError(f"{where}: time stamps do not advance (median step {slope:.3g} s); expected increasing time")
    missing = int(k[-1]) + 1 - t.size
    if missing > t.size:  # more lost than recorded: not dropped samples but a clock jump
        at = int(np.argmax(np.diff(k))) + 1
        raise HhiError(f"{where}: {_line(None, lines, at)}: time jumps {t[at] - t[at - 1]:.6g} s, more than the whole "
                       "record; expected dropped samples at most (the clock reset?)")
    intercept, slope = _robust_line(t, k, slope)
    resid = t - (intercept + slope * k)
    worst = int(np.argmax(np.abs(resid)))
    if abs(resid[worst]) > max_jitter_s:
        raise HhiError(f"{where}: {_line(None, lines, worst)}: time stamp {t[worst]:.6g} s is {resid[worst]:+.3g} s off "
                       f"the device's uniform clock ({1 / slope:.6g} Hz); expected host jitter below {max_jitter_s:g} s "
                       "(the clock reset, or a stamp out of place?)")
    gaps = _gaps(k, lines)
    return Clock(float(intercept), float(slope), int(k[-1]) + 1, float(np.sqrt(np.mean(resid ** 2))),
                 float(np.max(np.abs(resid))), index=k.astype(int) if gaps else None, gaps=gaps, tick_s=tick)


def grid(start: float, stop: float, rate_hz: float) -> np.ndarray:
    """Times start, start + 1/rate, … up to ``stop`` (inclusive within a nanosecond)."""
    count = int(np.floor((stop - start) * rate_hz + 1e-6)) + 1
    return start + np.arange(max(count, 0)) / rate_hz


@dataclass
class UniformSignal:
    """Samples of a device on its fitted clock, ready to be read at any times."""

    clock: Clock
    values: np.ndarray  # (n, c)
    filtered_hz: float | None = None  # the anti-alias cutoff applied, if any

    @classmethod
    def prepare(cls, clock: Clock, values: np.ndarray, target_rate_hz: float, cutoff: float = 0.4,
                order: int = 4) -> "UniformSignal":
        values = clock.expand(values)  # one row per device sample: NaN where samples were dropped
        if values.ndim == 1:
            values = values[:, None]
        if clock.rate_hz > target_rate_hz * (1 + 1e-6):
            cut = min(cutoff * target_rate_hz, 0.45 * clock.rate_hz)
            return cls(clock, lowpass(values, clock.rate_hz, cut, order), cut)
        return cls(clock, values, None)

    def at(self, times: np.ndarray) -> np.ndarray:
        """Values at ``times`` (s on this device's clock); NaN outside the record or next to a NaN."""
        times = np.asarray(times, dtype=float)
        pos = (times - self.clock.t0) / self.clock.period
        n = self.clock.n
        out = np.full((times.size, self.values.shape[1]), np.nan)
        inside = (pos >= -1e-6) & (pos <= n - 1 + 1e-6)
        nearest = np.rint(pos)
        if np.all(np.abs(pos[inside] - nearest[inside]) < 1e-6):  # the grid is this device's own samples
            out[inside] = self.values[nearest[inside].astype(int)]
            return out
        p = np.clip(pos[inside], 0, n - 1)
        lo = np.minimum(np.floor(p).astype(int), n - 2)
        frac = (p - lo)[:, None]
        a, b = self.values[lo], self.values[lo + 1]
        mixed = a + frac * (b - a)
        # a point exactly on a good sample is not spoilt by a NaN neighbour
        mixed = np.where(frac < 1e-9, a, np.where(frac > 1 - 1e-9, b, mixed))
        out[inside] = mixed
        return out


def unwrap_nan(angle: np.ndarray) -> np.ndarray:
    """np.unwrap over the finite samples, NaN kept where it was."""
    angle = np.asarray(angle, dtype=float)
    out = angle.copy()
    good = np.isfinite(angle)
    if good.any():
        out[good] = np.unwrap(angle[good])
    return out
