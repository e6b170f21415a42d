"""``source=udp|replay|lsl``: the other ways a wrench reaches the loop (``netft`` has its own module).

Each source has ``start()``, ``read(limit) -> Batch`` (never blocking), ``close()`` and
``stats``; a source with a socket has ``fileno()`` for the loop's ``select``, the others say
when to look again (``next_due``). ``idle(now)`` is called when nothing has come for a while.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
import pandas as pd

from hhi_ml.config import conf_values
from hhi_ml.errors import HhiError
from hhi_ml.live.arrival import ArrivalRate, measure
from hhi_ml.live.batch import CHANNELS, FAULT, HEALTHY, RESTART, WARNING, Batch, channel_map, gap_of, place
from hhi_ml.live.net import Clock, Receiver, json_object, udp_bound
from hhi_ml.live.rdt import classify_status
from hhi_ml.live.sequence import SourceTime, StreamTracker, stamp_step

# Built outside serve too (tests, benchmarks): their defaults are conf/source/<kind>.yaml's, not copies.
_UDP, _LSL = conf_values("source/udp.yaml"), conf_values("source/lsl.yaml")

_STATUS_NAMES = {"healthy": HEALTHY, "warning": WARNING, "fault": FAULT}
SEQ_LIMIT = 2**62  # a larger "seq" is not a sample counter (and its steps would overflow int64 columns)


class UdpSample(NamedTuple):
    t: float
    seq: int | None
    status: int  # HEALTHY, WARNING or FAULT
    values: list  # CHANNELS order, NaN where absent


def _number(value) -> float:
    """A channel's value: a JSON number (or numeric string) as float, else NaN (a fault if read)."""
    if value is None or isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond float (10**400)
        return math.nan


def _integer(value) -> int | None:
    """``seq``: an integer (or an integral float) within ±SEQ_LIMIT, else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, float):
        value = int(value) if math.isfinite(value) and value.is_integer() else None
    return value if isinstance(value, int) and -SEQ_LIMIT <= value <= SEQ_LIMIT else None


def _status(value) -> int:
    if isinstance(value, str):
        return _STATUS_NAMES.get(value, FAULT)
    word = _number(value)
    return _STATUS_NAMES[classify_status(int(word) if math.isfinite(word) else -1)]


def parse_sample(data: bytes) -> UdpSample | str:
    """One datagram → its sample, or (a string) why it is not one. Never raises: whatever the
    network brings is counted as ``malformed`` at worst."""
    msg = json_object(data)
    if isinstance(msg, str):
        return msg
    t = _number(msg.get("t"))
    if not math.isfinite(t):
        return "no finite number \"t\""
    seq = msg.get("seq")
    if seq is not None and (seq := _integer(seq)) is None:
        return "\"seq\" is not an integer within ±2**62"
    return UdpSample(t, seq, _status(msg.get("status", 0)), [_number(msg.get(c)) for c in CHANNELS])


class UdpJsonSource:
    """One JSON object per datagram: ``{"t": s, "Fx": N, …, "Tz": N·m}``, optionally ``"seq"``
    (an increasing integer) and ``"status"`` (0 / an RDT status word / "healthy|warning|fault").
    Absent channels are NaN (a fault if the decoder reads them); a datagram that is not such an
    object (:func:`parse_sample`) is dropped and counted as ``malformed``. Order, loss and
    restarts: by ``seq`` if sent, else by ``t`` (:class:`~hhi_ml.live.sequence.StreamTracker`)."""

    kind = "udp"

    def __init__(self, address: tuple[str, int], rate_hz: float, clock: Clock, *,
                 rate_tolerance: float = _UDP["rate_tolerance"]):
        if not rate_hz > 0:
            raise HhiError(f"source.rate_hz={rate_hz}: expected the sender's sample rate in Hz (> 0)")
        self.address, self.rate_hz = address, float(rate_hz)
        self._rx = Receiver(udp_bound(address, "source.address"), clock)
        self.address = self._rx.sock.getsockname()[:2]  # the port chosen, if 0 was asked for
        self.counts = {"received": 0, "malformed": 0, "warnings": 0, "faults": 0}
        self.last_malformed = ""
        self.tracker = StreamTracker(self.rate_hz)
        self.events = self.tracker.events  # restarts and the rate measured, drained by the loop
        self.arrival = ArrivalRate(self.rate_hz, rate_tolerance, events=self.events)
        self._last: UdpSample | None = None
        self._time = SourceTime(self.rate_hz)

    def start(self) -> None:
        pass

    def fileno(self) -> int:
        return self._rx.fileno()

    def idle(self, now: float) -> None:
        pass

    def _step(self, sample: UdpSample) -> int:
        """Samples from the last one used to this one, by seq if both have one, else by t."""
        last = self._last
        if sample.seq is not None and last.seq is not None:
            return sample.seq - last.seq
        return stamp_step(sample.t, last.t, self.rate_hz)

    def _describe(self, sample: UdpSample) -> str:
        last = self._last
        if sample.seq is not None and last.seq is not None:
            return f"seq {last.seq} → {sample.seq}"
        return f"t {last.t:.6g} → {sample.t:.6g} s"

    def read(self, limit: int = 512) -> Batch:
        rows, values = [], []
        for data, _peer, t_recv in self._rx.read(limit):
            self.counts["received"] += 1
            sample = parse_sample(data)
            if isinstance(sample, str):
                self.counts["malformed"] += 1
                self.last_malformed = sample
                continue
            if self._last is None:  # ordered by a counter only if the sender sends one
                self.tracker.counted = sample.seq is not None
            step = self.tracker.accept(self._step(sample) if self._last else 1, t_recv,
                                       lambda: self._describe(sample))
            if not step:
                continue
            self._last = sample
            measure(self.arrival, t_recv, step)
            if sample.status != HEALTHY:
                self.counts["warnings" if sample.status == WARNING else "faults"] += 1
            rows.append((self.tracker.index if sample.seq is None else sample.seq, self._time(sample.t, step == RESTART),
                         t_recv, sample.status, gap_of(step)))
            values.append(sample.values)
        return Batch.of(rows, np.asarray(values, dtype=np.float64)) if rows else Batch.empty()

    def close(self) -> None:
        self._rx.close()

    @property
    def stats(self) -> dict:
        out = {**self.tracker.counts, **self.counts, **self.arrival.stats}
        if self.last_malformed:
            out["last_malformed"] = self.last_malformed
        return out


class ReplaySource:
    """A recorded or simulated wrench (``time`` + channel columns, one trial or a session's
    inputs), at its own rate in real time or as fast as the loop takes it (one sample per read,
    so every sample makes a command)."""

    kind = "replay"

    def __init__(self, frame: pd.DataFrame, rate_hz: float, *, realtime: bool = True, where: str = "source"):
        missing = [c for c in ("time",) if c not in frame]
        if missing or not any(c in frame for c in CHANNELS):
            raise HhiError(f"{where}: a replay needs a time column and wrench channels ({', '.join(CHANNELS)})")
        self.rate_hz, self.realtime = float(rate_hz), bool(realtime)
        self.wrench = np.column_stack([frame[c].to_numpy(np.float64) if c in frame else np.full(len(frame), np.nan)
                                       for c in CHANNELS])
        self.time = frame["time"].to_numpy(np.float64) - float(frame["time"].iloc[0])
        self.counts = {"received": 0, "replayed_of": len(frame)}
        self.events: list = []  # a replay never restarts: nothing for the loop to drain
        self._next = 0
        self._t0 = None

    def start(self) -> None:
        self._t0 = time.monotonic()

    @property
    def exhausted(self) -> bool:
        return self._next >= len(self.time)

    def next_due(self, now: float) -> float:
        """Seconds until the next sample is due (0: now)."""
        if self.exhausted or not self.realtime:
            return 0.0 if not self.exhausted else math.inf
        return max(0.0, self._t0 + self.time[self._next] - now)

    def idle(self, now: float) -> None:
        pass

    def read(self, limit: int = 512) -> Batch:
        now = time.monotonic()
        if self.exhausted:
            return Batch.empty()
        if self.realtime:
            stop = int(np.searchsorted(self.time, now - self._t0, side="right"))
            stop = min(max(stop, self._next), self._next + limit)
        else:
            stop = self._next + 1
        i = np.arange(self._next, stop)
        self._next = stop
        self.counts["received"] += len(i)
        n = len(i)
        return Batch(self.wrench[i], i.astype(np.int64), self.time[i], np.full(n, now),
                     np.zeros(n, np.int8), np.zeros(n, np.int64))

    def close(self) -> None:
        pass

    @property
    def stats(self) -> dict:
        return dict(self.counts)


def lsl_available() -> str | None:
    """None if liblsl loads here, else why not (one line)."""
    try:
        import pylsl

        pylsl.library_version()
    except Exception as exc:  # ImportError, OSError/RuntimeError of a missing shared library
        return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    return None


class LslSource:
    """A Lab Streaming Layer stream. Its channels are mapped by their labels
    (``desc/channels/channel/label``) when they name our channels, else by ``source.channels`` in
    stream order; its timestamps become the source time. :meth:`find` resolves a stream by name
    or type; the source itself only needs an inlet (``open_stream``, ``pull_chunk``,
    ``close_stream``)."""

    kind = "lsl"
    poll_s = 0.001  # pull_chunk does not block: look again after this long

    def __init__(self, inlet, labels: list[str], channels, rate_hz: float, name: str = "lsl", *,
                 rate_tolerance: float = _LSL["rate_tolerance"]):
        spec = labels if labels and all(label.lstrip("+-") in CHANNELS for label in labels) else list(channels)
        self.inlet = inlet
        self.targets, self.signs = channel_map(spec, "source.channels")
        self.rate_hz = float(rate_hz or 0)
        if not self.rate_hz > 0:
            raise HhiError(f"source=lsl: the stream {name!r} has an irregular rate; set source.rate_hz")
        self.counts = {"malformed": 0}  # a sample without a finite stamp
        self.tracker = StreamTracker(self.rate_hz, counted=False)  # by its stamps: LSL has no counter
        self.events = self.tracker.events
        # no kernel stamps here: the time pull_chunk returned, which a chunked outlet makes coarser
        self.arrival = ArrivalRate(self.rate_hz, rate_tolerance, how="receive times", events=self.events)
        self._last_t: float | None = None
        self._time = SourceTime(self.rate_hz)

    @classmethod
    def find(cls, name: str | None, stream_type: str | None, channels, resolve_timeout_s: float,
             rate_hz=None, rate_tolerance: float = _LSL["rate_tolerance"]) -> "LslSource":
        problem = lsl_available()
        if problem:
            raise HhiError(f"source=lsl: the Lab Streaming Layer library does not load here ({problem}); "
                           f"use source=udp with a bridge, or install liblsl")
        import pylsl

        prop, value = ("name", name) if name else ("type", stream_type or "Wrench")
        found = pylsl.resolve_byprop(prop, value, 1, float(resolve_timeout_s))
        if not found:
            raise HhiError(f"source=lsl: no stream with {prop}={value!r} within {resolve_timeout_s} s")
        inlet = pylsl.StreamInlet(found[0], max_buflen=2, processing_flags=pylsl.proc_clocksync)
        labels = cls._labels(inlet.info())
        if len(labels) != found[0].channel_count():
            labels = []
        if not labels and len(list(channels)) != found[0].channel_count():
            raise HhiError(f"source.channels={list(channels)}: the stream {found[0].name()!r} has "
                           f"{found[0].channel_count()} channels")
        return cls(inlet, labels, channels, rate_hz or found[0].nominal_srate(), found[0].name(),
                   rate_tolerance=rate_tolerance)

    @staticmethod
    def _labels(info) -> list[str]:
        out, ch = [], info.desc().child("channels").child("channel")
        while not ch.empty():
            out.append(ch.child_value("label"))
            ch = ch.next_sibling()
        return out

    def start(self) -> None:
        self.inlet.open_stream(timeout=5.0)

    def next_due(self, now: float) -> float:
        return self.poll_s

    def idle(self, now: float) -> None:
        pass

    def read(self, limit: int = 512) -> Batch:
        chunk, stamps = self.inlet.pull_chunk(timeout=0.0, max_samples=limit)
        if not stamps:
            return Batch.empty()
        now = time.monotonic()
        keep, rows = [], []
        for j, t in enumerate(stamps):  # a clock-synced stream is ordered; what is not is late or a new stream
            t = float(t)
            if not math.isfinite(t):
                self.counts["malformed"] += 1
                continue
            last = self._last_t
            step = self.tracker.accept(1 if last is None else stamp_step(t, last, self.rate_hz), now,
                                       lambda: f"stamp {last:.6g} → {t:.6g} s")
            if not step:
                continue
            self._last_t = t
            measure(self.arrival, now, step)
            keep.append(j)
            rows.append((self.tracker.index, self._time(t, step == RESTART), now, HEALTHY,
                         gap_of(step)))
        if not rows:
            return Batch.empty()
        values = np.asarray(chunk, dtype=np.float64)[keep]
        return Batch.of(rows, place(values, self.targets, self.signs))

    def close(self) -> None:
        self.inlet.close_stream()

    @property
    def stats(self) -> dict:
        return {**self.tracker.counts, **self.counts, **self.arrival.stats}

