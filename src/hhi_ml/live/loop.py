"""The serving loop: source → filter → decoder → shaper → envelope → sinks, one thread, bounded.

One ``select`` waits for a sample, a control message or the next watchdog tick. A batch of
input samples is checked (:func:`~hhi_ml.live.guard.health`), recorded, filtered and brought to
the decoder's rate; every decoder-rate sample goes through the decoder (its window must see
each one), and the newest becomes the command — in a burst the older ones are decoded but not
sent (``skipped``): a robot given ten commands at once would execute the last. With no sample
for 1.5 command periods a watchdog tick sends the envelope's command anyway (it decelerates
once the timeout passes, then holds zero). Latency is kernel receipt of the newest sample used
→ command sent; a command later than ``deadline_s`` after that receipt is a missed deadline.

At the end (``duration_s``, a ``shutdown`` message, a first Ctrl-C or SIGTERM, or a finite
source run out) the robot is brought to rest within the envelope before the loop returns. Every
exit — that end, an exception anywhere in the loop, a second interrupt — then sends
``rest_commands`` zero twists in state ``stopped`` to every sink, a command period apart (a
lossy link may drop some), before anything is closed; an exception is raised on after them.

Nothing from the network ends the loop: a control message that cannot be handled is answered
and logged. A sample is judged by when it reached the kernel (``Batch.t_recv``), so a backlog
read after a stall is stale and never commanded. Latencies and events are kept in bounded
buffers (:class:`Ring`, the last ``event_window`` events; their totals counted exactly): a
session may run for days.
"""

from __future__ import annotations

import contextlib
import gc
import math
import selectors
import sys
import time
from array import array
from collections import deque

import numpy as np

from hhi_ml.live import guard as guards, realtime
from hhi_ml.live.batch import CHANNELS
from hhi_ml.live.envelope import STOPPED, STOPPING

TICK = 1.5  # command periods without a sample before the watchdog ticks
DETAIL = 300  # characters of a control message kept in its event (a datagram may be 4 KiB)


class Ring:
    """The last ``size`` floats appended, and how many were: a day's latencies in bounded memory."""

    def __init__(self, size: int):
        self.size = max(1, int(size))
        self._a = array("d", bytes(8 * self.size))
        self.count = 0

    def append(self, x: float) -> None:
        self._a[self.count % self.size] = x
        self.count += 1

    def __len__(self) -> int:
        return min(self.count, self.size)

    def values(self) -> np.ndarray:
        """The kept values, oldest first (a copy)."""
        a = np.frombuffer(self._a, dtype=np.float64)
        if self.count <= self.size:
            return a[:self.count].copy()
        i = self.count % self.size
        return np.concatenate([a[i:], a[:i]])

    def recent(self, n: int) -> np.ndarray:
        """The newest ``n`` (or fewer) values, oldest first (a copy)."""
        first = max(0, self.count - min(n, self.size))
        return np.frombuffer(self._a, dtype=np.float64)[np.arange(first, self.count) % self.size]


def _take(events) -> list:
    """Everything in a list or deque of events, emptied one by one (another thread may append)."""
    pop = events.popleft if isinstance(events, deque) else (lambda: events.pop(0))
    items = []
    while events:
        items.append(pop())
    return items


class ControlLoop:
    """The control loop of one serving session: each wrench sample in, a safe command out (the rules above)."""

    def __init__(self, *, source, slot, resampler, shaper, envelope, sinks, ranges, control=None,
                 recorder=None, status=None, switch=None, duration_s=None, deadline_s=None, end_when_exhausted=True,
                 max_batch: int = 4096, stop_timeout_s: float = 5.0, realtime_priority: int | None = None,
                 rest_commands: int = 5, latency_window: int = 100_000, event_window: int = 10_000):
        self.source, self.slot, self.resampler, self.shaper, self.envelope = source, slot, resampler, shaper, envelope
        self.sinks, self.ranges, self.control = list(sinks), ranges, control
        self.recorder, self.status, self.switch = recorder, status, switch or {}
        self.period = 1.0 / slot.sample_rate_hz
        self.duration_s = None if duration_s is None else float(duration_s)
        self.deadline_s = float(deadline_s) if deadline_s else self.period
        self.end_when_exhausted, self.max_batch, self.stop_timeout_s = end_when_exhausted, max_batch, stop_timeout_s
        self.realtime_priority = realtime_priority  # SCHED_FIFO for the loop's thread (live/realtime.py); None: normal
        self.scheduling = realtime.NORMAL
        self.rest_commands = max(1, int(rest_commands))  # zero twists on every exit (a lossy link drops some)
        self.latencies, self.compute = Ring(latency_window), Ring(latency_window)
        self.counts = {"commands": 0, "sample_commands": 0, "timer_commands": 0, "rest_commands": 0, "skipped": 0,
                       "missed_deadlines": 0, "unhealthy_samples": 0, "inputs": 0, "discontinuities": 0,
                       "control_errors": 0, "events": 0}
        self.events: deque[tuple[float, str, str]] = deque(maxlen=max(1, int(event_window)))  # the recorder has all
        self._target = (0.0, 0.0)
        self._ready = False
        self._seq, self._t_recv, self._t_source = -1, math.nan, math.nan  # of the newest sample commanded
        self._previous = None  # the last batch (its newest sample: what a held sample used)
        self._checked = (None, ())  # the channels health-checked, and their (channel, limit) pairs
        self._read_at = math.nan  # when the loop took the current batch from its socket
        self._next_tick = math.inf
        self._dirty = False  # unhealthy samples were held in the filter and window: restart them
        self._last_good = np.zeros(len(CHANNELS))  # what an unhealthy sample is replaced by
        self._lost = np.zeros(len(CHANNELS), bool)  # channels whose newest value was not finite (held)
        self._holding = False  # any of them (a Python bool: checked every datagram)
        self._filtered = None  # the last row given to the filter (every channel finite)
        self._shutdown = False
        self._interrupted = None  # what interrupted the session (Ctrl-C, a signal), for its log

    # -- events ---------------------------------------------------------------------------
    def _drain_events(self, now: float) -> None:
        source = getattr(self.source, "events", None)  # (t, kind, detail): a restart, a rate measured
        if not self.envelope.events and not self.slot.events and not source:  # after every command: usually nothing
            return
        pending = _take(self.envelope.events) + [(now, k, d) for k, d in _take(self.slot.events)] + \
            (_take(source) if source else [])
        for t, kind, detail in pending:
            self.event(t, kind, detail)

    def event(self, now: float, kind: str, detail: str = "") -> None:
        self.events.append((now, kind, detail))
        self.counts["events"] += 1
        if self.recorder:
            self.recorder.event(now, kind, detail)

    # -- control --------------------------------------------------------------------------
    def _control(self, now: float) -> None:
        """Every waiting control message, each answered; none can end the loop (a bug handling
        one is logged, answered and counted as ``control_errors``)."""
        try:
            messages = self.control.read()
        except Exception as exc:  # the port's socket itself failed: log it, serve on
            self.counts["control_errors"] += 1
            self.event(now, "control:error", f"reading the control port: {type(exc).__name__}: {exc}"[:DETAIL])
            return
        for msg, error, peer in messages:
            try:
                self._control_message(now, msg, error, peer)
            except Exception as exc:
                self.counts["control_errors"] += 1
                self.event(now, "control:error", f"{type(exc).__name__}: {exc}"[:DETAIL])
                self.control.reply(peer, {"ok": False, "error": "the message could not be handled; it was ignored"})

    def _control_message(self, now: float, msg, error, peer) -> None:
        if msg is None:
            self.event(now, "control:rejected", error)
            self.control.reply(peer, {"ok": False, "error": error})
            return
        cmd, answer = msg["cmd"], {"ok": True, "cmd": msg["cmd"]}
        self.event(now, f"control:{cmd}", str({k: v for k, v in msg.items() if k != "cmd"})[:DETAIL])
        if cmd == "stop":
            self.envelope.stop(now, "stop on the control port")
        elif cmd == "resume":
            self.envelope.resume(now)
        elif cmd == "shutdown":
            self.envelope.stop(now, "shutdown")
            self._shutdown = True
        elif cmd == "switch":
            participant = msg.get("participant")
            uri = msg.get("model") or f"models:/decoder-{participant}@{msg.get('alias', self.switch.get('alias'))}"
            error = self.slot.request(uri, participant, self.switch["load"], self.switch["z_limit"],
                                      self.switch["output_z_limit"])
            answer = {"ok": error is None, "cmd": cmd, "model": uri, **({"error": error} if error else {})}
        answer.update(state=self.envelope.state, participant=self.slot.participant)
        if cmd == "status":
            answer.update(commands=self.counts["commands"], switching=self.slot.busy,
                          source=self.source.stats, envelope=self.envelope.counts)
        self.control.reply(peer, answer)

    # -- samples --------------------------------------------------------------------------
    def _samples(self, batch) -> None:
        now = self._read_at = time.monotonic()
        self.counts["inputs"] += len(batch)
        if self.recorder:
            self.recorder.inputs(batch)
        columns = self.slot.columns
        if columns is not self._checked[0]:  # the decoder's channels changed (a switch)
            self._checked = (columns, guards.limit_pairs(columns, self.ranges))
        values = batch.wrench
        # the kernel's receive stamp, not the loop's clock: a backlog read late is as old as it is
        received = min(float(batch.t_recv[-1]), now)
        if guards.healthy(values, batch.status, self._checked[1]):
            self._last_good = values[-1]
            if self._dirty:  # healthy again: windows start afresh, not from held values
                self.resampler.reset()
                self.slot.reset()
                self._dirty = False
                self.counts["discontinuities"] += 1
            self.envelope.sample(received)
        else:
            values = self._unhealthy(batch, columns, now, received)
        if self._holding or not guards.finite(values):
            values = self._hold_lost(values, now)
        self._filtered = values[-1]
        out, index, restart = self.resampler.push(values, batch.gap)
        previous, self._previous = self._previous, batch
        if not len(out):
            return
        # index −1: a sample held over a loss at the batch's start, whose newest input came before
        # it (the previous batch's last, appended); Python lists: a burst's few rows, no numpy calls
        held = (-1, math.nan, math.nan) if previous is None else \
            (int(previous.seq[-1]), float(previous.t_recv[-1]), float(previous.t_source[-1]))
        seq, recv, src = (a.tolist() + [h] for a, h in zip((batch.seq, batch.t_recv, batch.t_source), held))
        index = index.tolist()
        rows = []
        for j in range(len(out)):
            if restart is not None and j == restart:
                self.slot.reset()
                self.counts["discontinuities"] += 1
            y, _old, verdict = self.slot.push(out[j])
            if verdict:
                self.envelope.out_of_distribution(now, verdict)
            rows.append(y)
        i = index[-1]
        self._seq, self._t_recv, self._t_source = seq[i], recv[i], src[i]
        v, w = self._target = tuple(rows[-1].tolist())
        self._ready = math.isfinite(v) and math.isfinite(w)
        sent = self._command("sample")
        for j in range(len(out) - 1):  # decoded, superseded by the newest within this burst
            i = index[j]
            self.counts["skipped"] += 1
            missed = sent - recv[i] > self.deadline_s
            self.counts["missed_deadlines"] += int(missed)
            self._record("skipped", seq[i], sent, recv[i], src[i], out[j], rows[j], (math.nan,) * 2,
                         (math.nan,) * 2, self.envelope.state, math.nan, missed)
        self._record_last(out[-1])

    def _unhealthy(self, batch, columns, now: float, received: float) -> np.ndarray:
        """Faults for the unhealthy samples, and the values to filter (each unhealthy one held)."""
        reason = guards.health(batch.wrench, batch.status, columns, self.ranges)
        self.counts["unhealthy_samples"] += int((reason != 0).sum())
        for kind, detail in guards.faults(batch, reason):
            self.envelope.fault(now, kind, detail, arrived=True, received=received)
        # hold the last healthy value: NaN or a rail must never enter the filter's or the window's state
        values, self._last_good = guards.hold(batch.wrench, reason, self._last_good)
        self._dirty = True
        if not reason[-1]:
            self.envelope.sample(received)
        return values

    def _hold_lost(self, values: np.ndarray, now: float) -> np.ndarray:
        """A channel no decoder reads now may still go NaN (a loose cable, a sender's null): its
        last finite value is held, so the filter's state stays finite for a decoder that reads it
        later, and its filter restarts on the value it comes back with."""
        was = self._lost.copy()
        values, recovered = guards.hold_lost(values, self._filtered, self._lost)
        self._holding = bool(self._lost.any())
        for c in np.flatnonzero(self._lost & ~was).tolist():
            self.event(now, "channel:lost", f"{CHANNELS[c]} not finite: its last finite value is held")
        for c, v in recovered.items():
            self.resampler.restart_channel(c, v)
            self.event(now, "channel:recovered", f"{CHANNELS[c]} finite again ({v:.4g}): its filter restarts on it")
        return values

    # -- commands -------------------------------------------------------------------------
    def _command(self, kind: str, scheduled: float | None = None) -> float:
        """Shape, envelope and send one command for the current target; returns when it went out."""
        now = time.monotonic()
        if kind == "sample":  # older than the timeout (a backlog after a stall): a timeout, not a command
            self.envelope.check_age(now, self._t_recv)
        if self.envelope.state in (STOPPING, STOPPED):
            self.shaper.reset()  # the robot is (coming) to rest: shape the next start from rest
        target = self._target if self._ready else (math.nan, math.nan)
        sv, sw = self.shaper.step(float(target[0]), float(target[1]), self.period)
        v, w, state = self.envelope.step(sv, sw, now, ready=self._ready)
        message = {"seq": self._seq, "t": now, "v": v, "omega": w, "state": state, "participant": self.slot.participant}
        for sink in self.sinks:
            sink.send(message)
        sent = time.monotonic()
        self.counts["commands"] += 1
        self.counts[f"{kind}_commands"] += 1
        if kind == "sample":
            self._next_tick = sent + TICK * self.period
        else:  # every period while no sample comes; after a stall, from now (no catch-up burst)
            self._next_tick = scheduled + self.period if scheduled + self.period > sent else sent + self.period
        latency = sent - (self._t_recv if kind == "sample" else scheduled)
        missed = latency > self.deadline_s
        self.counts["missed_deadlines"] += int(missed)
        if kind == "sample":
            self.latencies.append(latency)
            self.compute.append(sent - self._read_at)  # of which the loop's own work (the rest: waiting for a core)
        self._last = (kind, sent, (sv, sw), (v, w), state, latency, missed)
        self._drain_events(sent)
        if self.status is not None and self.status.due(sent):
            # handed to the status line's own thread: a terminal write never blocks the loop
            self.status.show(sent, self.counts["commands"], self.latencies.recent(2000), message,
                             {"lost": self.source.stats.get("lost", 0), "faults": self.envelope.counts["faults"],
                              "ood": self.envelope.counts["out_of_distribution"]})
        return sent

    def _record_last(self, x) -> None:
        kind, sent, shaped, out, state, latency, missed = self._last
        self._record(kind, self._seq, sent, self._t_recv if kind == "sample" else math.nan,
                     self._t_source if kind == "sample" else math.nan, x, self._target if kind == "sample" else
                     (math.nan, math.nan), shaped, out, state, latency * 1000, missed)

    def _record(self, kind, seq, t, t_recv, t_source, x, decoded, shaped, out, state, latency_ms, missed) -> None:
        if self.recorder:
            x = x.tolist() if isinstance(x, np.ndarray) else map(float, x)  # Python floats either way
            self.recorder.command((kind, int(seq), float(t), float(t_recv), float(t_source), *x,
                                   float(decoded[0]), float(decoded[1]), float(shaped[0]), float(shaped[1]),
                                   float(out[0]), float(out[1]), state, self.slot.participant, float(latency_ms),
                                   bool(missed)))

    def _tick(self) -> None:
        scheduled = self._next_tick
        self._command("timer", scheduled)
        self._record_last((math.nan,) * len(CHANNELS))

    # -- the loop -------------------------------------------------------------------------
    def run(self) -> dict:
        import torch
        from threadpoolctl import threadpool_limits

        threads, switch_interval = torch.get_num_threads(), sys.getswitchinterval()
        torch.set_num_threads(1)  # batch-1 inference: more threads only contend for 2 cores
        blas = threadpool_limits(1, user_api="blas")  # numpy's too (fast paths): its 2nd thread is not real-time
        sys.setswitchinterval(0.0005)  # a background load or writer holds the GIL 0.5 ms at most
        gc.collect()
        gc.freeze()  # the loop's collections scan only what it allocates
        self.scheduling, token = realtime.enter(self.realtime_priority)
        selector = selectors.DefaultSelector()
        try:
            self.source.start()
            fd = getattr(self.source, "fileno", None)
            if fd is not None:
                selector.register(self.source, selectors.EVENT_READ, "source")
            if self.control is not None:
                selector.register(self.control, selectors.EVENT_READ, "control")
            started = time.monotonic()
            cpu0 = time.process_time()
            self.event(started, "start", f"source {self.source.kind}, decoder {self.slot.active.uri}, "
                                         f"{self.scheduling.describe()}")
            self._next_tick = started + TICK * self.period
            self._serve(selector, fd, started)
            self._rest("session end")
            wall = time.monotonic() - started
            cpu = time.process_time() - cpu0
            self._drain_events(time.monotonic())
            return self.summary(wall, cpu)
        except BaseException as exc:  # a bug, a source's error, a second Ctrl-C: the robot at rest first
            with contextlib.suppress(BaseException):  # the first error is the one to report
                self._rest(f"{type(exc).__name__}: {exc}"[:DETAIL], interruptible=False)
            raise
        finally:
            realtime.leave(token)
            selector.close()
            gc.unfreeze()
            sys.setswitchinterval(switch_interval)
            torch.set_num_threads(threads)
            blas.restore_original_limits()

    def _serve(self, selector, fd, started: float) -> None:
        ending = None
        while True:
            try:
                ending = self._iteration(selector, fd, started, ending)
            except KeyboardInterrupt:  # the first Ctrl-C (or SIGTERM) stops the robot within the envelope; a second aborts
                if self._shutdown:
                    raise
                self.interrupt("Ctrl-C")
                continue
            if ending is True:
                return

    def interrupt(self, why: str) -> bool:
        """End the session as a first Ctrl-C does; safe in a signal handler (it sets flags only).
        False if an end was under way already: the caller aborts then."""
        if self._shutdown:
            return False
        self._shutdown, self._interrupted = True, why
        return True

    def _rest(self, why: str, interruptible: bool = True) -> None:
        """Zero twists, state ``stopped``, to every sink, ``rest_commands`` times a command period
        apart (a lossy link drops some): the end of every session, however it ends. A sink that
        fails does not keep the others from theirs; an interrupt while waiting only shortens the
        waits (raised after, when ``interruptible``)."""
        now = time.monotonic()
        with contextlib.suppress(Exception):
            self.envelope.halt(now, why)  # normally at rest already; if not, zero now, not braking
        participant = getattr(self.slot, "participant", None)
        wait, interrupted, failed = min(self.period, 0.02), None, 0
        for k in range(self.rest_commands):
            message = {"seq": self._seq, "t": time.monotonic(), "v": 0.0, "omega": 0.0, "state": STOPPED,
                       "participant": participant}
            for sink in self.sinks:
                try:
                    sink.send(message)
                except Exception:
                    failed += 1
            self.counts["commands"] += 1
            self.counts["rest_commands"] += 1
            if k + 1 < self.rest_commands and interrupted is None:
                try:
                    time.sleep(wait)
                except KeyboardInterrupt as exc:
                    interrupted = exc
        self._drain_events(now)
        self.event(now, "rest", f"{self.rest_commands} zero twists sent to {len(self.sinks)} sink(s)"
                                + (f", {failed} sends failed" if failed else "") + f": {why}")
        if interrupted is not None and interruptible:
            raise interrupted

    def _iteration(self, selector, fd, started: float, ending):
        """One wait and what it brought. Returns when the end began (None: not yet; True: done)."""
        now = time.monotonic()
        if ending is None and ((self.duration_s is not None and now - started >= self.duration_s)
                               or self._shutdown or (self.end_when_exhausted and
                                                     getattr(self.source, "exhausted", False))):
            ending = now
            if self._interrupted:
                self.event(now, "interrupt", f"{self._interrupted}: the robot is stopped within the envelope, "
                                             f"then the session ends")
            self.envelope.stop(now, f"session end ({self._interrupted})" if self._interrupted else "session end")
        if ending is not None and (self.envelope.state == STOPPED or now - ending > self.stop_timeout_s):
            return True
        timeout = max(0.0, self._next_tick - now)
        if fd is None:
            timeout = min(timeout, self.source.next_due(now))
        if self.duration_s is not None and ending is None:
            timeout = min(timeout, max(0.0, started + self.duration_s - now))
        ready = {key.data for key, _ in selector.select(timeout)} if selector.get_map() else \
            (time.sleep(timeout) or set())
        now = time.monotonic()
        if "control" in ready:
            self._control(now)
        batch = self.source.read(self.max_batch) if (fd is None or "source" in ready) else None
        if batch is not None and len(batch):
            self._samples(batch)
        if time.monotonic() >= self._next_tick:  # no sample command for 1.5 periods
            self._tick()
            self.source.idle(time.monotonic())
        if self.recorder:
            self.recorder.maybe_flush(time.monotonic())
        return ending

    def summary(self, wall: float, cpu: float) -> dict:
        """Counts exact; latency percentiles over the newest ``latency_window`` commands."""
        lat = self.latencies.values() * 1000
        work = self.compute.values() * 1000
        pct = (lambda x, q: float(np.percentile(x, q)) if len(x) else float("nan"))
        return {"duration_s": wall, "cpu_percent": 100 * cpu / max(wall, 1e-9), **self.counts,
                "p50_ms": pct(lat, 50), "p99_ms": pct(lat, 99), "max_ms": pct(lat, 100),
                "compute_p50_ms": pct(work, 50), "compute_p99_ms": pct(work, 99),
                "lost": int(self.source.stats.get("lost", 0)), "source": self.source.stats,
                "envelope": dict(self.envelope.counts), "shaper": dict(self.shaper.counts),
                "state": self.envelope.state, "participant": self.slot.participant, "model": self.slot.active.uri,
                "filter_delay_ms": self.resampler.delay_s * 1000, "scheduling": self.scheduling.describe(),
                "latency_samples": self.latencies.count, "latency_window": len(self.latencies)}
