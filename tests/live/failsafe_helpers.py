"""A serving loop assembled in the test, for the fail-safe tests: a paced in-process source whose
samples' kernel stamps, gaps and timing a test controls, a decoder that always asks for the same
twist, and a sink that keeps what it was sent. Everything else (the filter, the shaper, the
envelope, the loop) is the real thing with the shipped configuration."""

from __future__ import annotations

import copy
import functools
import time
from types import SimpleNamespace

import numpy as np

from hhi_ml.config import compose, to_primitive
from hhi_ml.live.batch import HEALTHY, Batch
from hhi_ml.live.envelope import Envelope, EnvelopeConfig
from hhi_ml.live.guard import sensor_range
from hhi_ml.live.loop import ControlLoop
from hhi_ml.live.resample import Resampler
from hhi_ml.robot.shaper import shaper_from_config
from hhi_ml.robot.unicycle import DiffDriveRobot

RATE = 100.0  # the decoder's rate, as the tiny cohort's


def serve_config(*overrides: str) -> dict:
    return copy.deepcopy(_composed(overrides))


@functools.lru_cache(maxsize=8)
def _composed(overrides: tuple) -> dict:  # Hydra's compose takes a few hundred ms: once per set of overrides
    return to_primitive(compose("serve", ["model_uri=x", *overrides]))


class PacedSource:
    """Samples due at ``rate_hz`` from ``start()``, handed over when the loop looks (no socket:
    it asks ``next_due``), each stamped with when it was due — what a kernel stamp is — made
    ``age(seq)`` older. ``on_read(seq)`` runs before each read (a stall sleeps there);
    ``gap(seq)`` marks losses or a restart; ``wrench(seq)`` gives each sample's six values."""

    kind = "paced"

    def __init__(self, rate_hz: float = RATE, wrench=None):
        self.rate_hz = float(rate_hz)
        self.wrench = wrench or (lambda seq: [20.0, 0.0, 50.0, 0.0, 1.0, 0.0])
        self.age = lambda seq: 0.0
        self.gap = lambda seq: 0
        self.on_read = lambda seq: None
        self.stats = {"lost": 0}
        self.events: list[tuple[float, str, str]] = []
        self._next, self._t0 = 0, None

    def start(self) -> None:
        self._t0 = time.monotonic()

    def next_due(self, now: float) -> float:
        return max(0.0, self._t0 + self._next / self.rate_hz - now)

    def idle(self, now: float) -> None:
        pass

    def read(self, limit: int = 512) -> Batch:
        self.on_read(self._next)
        due = int((time.monotonic() - self._t0) * self.rate_hz) + 1
        seqs = list(range(self._next, min(due, self._next + limit)))
        self._next += len(seqs)
        rows = [(s, s / self.rate_hz, self._t0 + s / self.rate_hz - self.age(s), HEALTHY, self.gap(s)) for s in seqs]
        return Batch.of(rows, np.asarray([self.wrench(s) for s in seqs], dtype=np.float64))

    def close(self) -> None:
        pass


class ConstantSlot:
    """A decoder slot whose decoder always asks for (v, ω), reading every channel."""

    sample_rate_hz = RATE
    busy = False

    def __init__(self, v: float = 0.8, w: float = 0.0):
        self.twist = np.array([v, w])
        self.columns = np.arange(6)
        self.events: list[tuple[str, str]] = []
        self.participant = "P01"
        self.active = SimpleNamespace(uri="test:constant")
        self.resets = 0

    def push(self, x):
        return self.twist.copy(), self.twist.copy(), None

    def reset(self) -> None:
        self.resets += 1

    def close(self) -> None:
        pass


class ListSink:
    def __init__(self):
        self.messages: list[dict] = []

    def send(self, message: dict) -> None:
        self.messages.append(dict(message))

    def close(self) -> None:
        pass


def make_loop(source, slot, sinks, *, cfg=None, rate_in: float = RATE, **kw) -> ControlLoop:
    cfg = cfg or serve_config("envelope.watchdog.healthy_ms=100")
    r = cfg["robot"]
    robot = DiffDriveRobot(track=float(r["track"]), wheel_radius=float(r["wheel_radius"]),
                           wheel_speed_max=float(r["wheel_speed_max"]))
    envelope = Envelope(EnvelopeConfig.from_dict(cfg["envelope"]), 1.0 / RATE)
    resampler = Resampler(rate_in, RATE, max_fill=max(1, int(round(envelope.cfg.timeout_s * rate_in))))
    return ControlLoop(source=source, slot=slot, resampler=resampler, shaper=shaper_from_config(robot, cfg["shaper"]),
                  envelope=envelope, sinks=sinks, ranges=sensor_range([1000] * 3 + [100] * 3), **kw)


def when_running(loop, at_least_v: float, action):
    """Wrap the shaper so that ``action()`` runs once, at the first command after the envelope is
    in ``run`` with v ≥ ``at_least_v``; the wrapper's calls are counted."""
    step, state = loop.shaper.step, {"done": False}

    def wrapped(v, w, dt):
        if not state["done"] and loop.envelope.state == "run" and loop.envelope.twist[0] >= at_least_v:
            state["done"] = True
            action()
        return step(v, w, dt)

    loop.shaper.step = wrapped
    return state
