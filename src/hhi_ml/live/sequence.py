"""Ordering, loss and restarts of a sample stream: one rule for every source (rdt, UDP, LSL).

A source says how far each sample is from the last one it used (``step``: from a sequence
counter, or from its timestamps) and when the kernel received it; :class:`StreamTracker` says
whether to use it, how many samples were lost before it, or that a new stream begins:

- ``step`` ≥ 1 and no further ahead than the stream could have come since the last sample (by
  the kernel's receive stamps): the next sample, ``step − 1`` lost before it.
- ``step`` == 0: a duplicate, dropped.
- behind (``step`` < 0) and counted lost a moment ago: a late datagram, dropped as reordered
  (UDP reorders by a few packets, not by :data:`REORDER_WINDOW`).
  A stream ordered by timestamps alone (no counter) cannot say what was lost: there, a sample
  at most :data:`STAMP_REORDER_WINDOW` periods behind is late.
- behind and received a moment ago (within :data:`DUPLICATE_S`, by kernel stamp): a duplicate.
- behind and *not* lost — a sample number used a while ago, or from before the stream began — or
  further behind than that, or ahead of what the time since the last sample allows
  (``t = 1e9`` after ``t = 3``): the sender began again. Accepted as the first sample of a new
  stream (:data:`~hhi_ml.live.batch.RESTART`), counted and described in ``events``.

A wrongly seen restart costs a filter and a decoder window started afresh; a restart taken for
reorders (the old rule: anything < 1024 behind) dropped the new stream's first second.
"""

from __future__ import annotations

import math
from collections import deque

from hhi_ml.live.batch import RESTART

# Further behind than this is a restarted stream, never a reordered datagram: UDP reorders by a
# few packets. Kept small so that a restart after a short stream is not taken for a reorder.
REORDER_WINDOW = 64
# A forward step is a loss only if the stream could have produced it in the time since the last
# sample: (elapsed × rate) × this + REORDER_WINDOW (room for a sender's burst and clock drift).
FORWARD_SLACK = 2.0
STAMP_REORDER_WINDOW = 8  # periods: a timestamped sample this late is a reordered datagram, further a new stream
DUPLICATE_S = 0.1  # a network duplicate arrives within milliseconds; a sender that began again took longer
EVENTS_KEPT = 256  # restart events awaiting the loop's drain; older ones are dropped (the count stays)
# a stream restarting on every sample (t sent in ms, say) reports this many a second, and counts all
EVENTS_PER_S = 5
STEP_LIMIT = 1 << 62  # a step this large is a new stream whatever the clock says (and fits int64)


def stamp_step(t: float, last_t: float, rate_hz: float) -> int:
    """The step of a stream ordered by its stamps: whole periods from ``last_t`` to ``t``, at
    least one either way (0: the same stamp, a duplicate), saturating at ±STEP_LIMIT."""
    if t == last_t:
        return 0
    n = abs(t - last_t) * rate_hz
    return (1 if t > last_t else -1) * (max(1, int(round(n))) if n < STEP_LIMIT else STEP_LIMIT)


class SourceTime:
    """A sender's stamps as the source time: 0 at its first sample and, after a restart (whose
    stamps may begin anywhere), on by one period from where it was — never back."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / rate_hz
        self.last = -self.period
        self._t0: float | None = None

    def __call__(self, t: float, restart: bool = False) -> float:
        if self._t0 is None or restart:
            self._t0 = t - (self.last + self.period)
        self.last = t - self._t0
        return self.last


class StreamTracker:
    """Decides, sample by sample, in a position of its own (``index``: unwrapped, +1 per sample
    used or lost, +1 at a restart), so that a source's own counter may wrap or start again."""

    def __init__(self, rate_hz: float | None = None, *, counted: bool = True):
        self.rate_hz, self.counted = rate_hz, counted  # counted: steps from a sequence counter, not from stamps
        self.counts = {"received": 0, "lost": 0, "duplicates": 0, "reordered": 0, "restarts": 0}
        self.events: deque = deque(maxlen=EVENTS_KEPT)  # (t_recv, "source:restart", detail), drained by the loop
        self.index = -1
        self._started = False
        self._last_recv = math.nan
        self._missing: set[int] = set()  # positions counted lost within REORDER_WINDOW of the newest
        self._seen: deque = deque(maxlen=REORDER_WINDOW)  # (position, t_recv) of the latest received
        self._expect_restart = False
        self._second = (-math.inf, 0, 0)  # this second of restart events: its start, reported, not reported

    def expect_restart(self) -> None:
        """The stream was asked for again (a re-sent start request): a sample behind is a new stream."""
        self._expect_restart = True

    def accept(self, step: int, t_recv: float = math.nan, describe=None) -> int:
        """``step`` (this sample's position − the last used one's) → 1 + samples lost before it,
        0 to drop it, or :data:`RESTART`. ``describe()`` names a restart for its event."""
        self.counts["received"] += 1
        if not self._started:
            self._started = True
            return self._use(1, t_recv)
        if step == 0:
            self.counts["duplicates"] += 1
            return 0
        if step < 0 and not self._expect_restart:
            kind = self._behind(step, t_recv)
            if kind:
                self.counts[kind] += 1
                return 0
        if step < 0 or self._too_far(step, t_recv):
            return self.restart(t_recv, describe() if describe else f"step {step}")
        self.counts["lost"] += step - 1
        if step > 1 and self.counted:
            self._missing.update(range(max(self.index + 1, self.index + step - REORDER_WINDOW), self.index + step))
        return self._use(step, t_recv)

    def restart(self, t_recv: float, detail: str) -> int:
        """A new stream begins with this sample (also when a source knows it by other means)."""
        self.counts["restarts"] += 1
        began, reported, unreported = self._second
        if not t_recv - began < 1.0:  # a new second (a NaN stamp: every one reported)
            more = f" (and {unreported} more unreported since {t_recv - began:.1f} s ago)" if unreported else ""
            self.events.append((t_recv, "source:restart", detail + more))
            self._second = (t_recv, 1, 0)
        elif reported < EVENTS_PER_S:
            self.events.append((t_recv, "source:restart", detail))
            self._second = (began, reported + 1, unreported)
        else:
            self._second = (began, reported, unreported + 1)
        self._missing.clear()
        self._seen.clear()
        self._use(1, t_recv)
        return RESTART

    def _behind(self, step: int, t_recv: float) -> str | None:
        """A sample behind the last: "reordered" (late), "duplicates", or None (a new stream)."""
        if not self.counted:
            return "reordered" if -step <= STAMP_REORDER_WINDOW else None
        if -step > REORDER_WINDOW:
            return None
        position = self.index + step
        if position in self._missing:
            self._missing.discard(position)
            self._seen.append((position, t_recv))  # a second copy of it is a duplicate
            return "reordered"
        for seen, t in self._seen:
            if seen == position and t_recv - t < DUPLICATE_S:
                return "duplicates"
        return None

    def _too_far(self, step: int, t_recv: float) -> bool:
        if not self.rate_hz or not math.isfinite(t_recv) or not math.isfinite(self._last_recv):
            return step >= STEP_LIMIT  # no clock to judge by: only an absurd jump is a new stream
        possible = max(0.0, t_recv - self._last_recv) * self.rate_hz * FORWARD_SLACK + REORDER_WINDOW
        return step > possible

    def _use(self, step: int, t_recv: float) -> int:
        self.index += step
        self._last_recv = t_recv
        self._seen.append((self.index, t_recv))
        self._expect_restart = False  # the stream went on (or began again): the hint is spent
        if self._missing:  # forget what can no longer arrive as a reorder
            self._missing = {p for p in self._missing if p >= self.index - REORDER_WINDOW}
        return step
