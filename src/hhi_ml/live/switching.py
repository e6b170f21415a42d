"""Per-participant decoders: the active one, and a hand-over to the next without a missed deadline.

A switch (``{"cmd": "switch", "participant": "P03"}``) loads the new decoder in a background
thread — the registry lookup, the weights, its stream predictor (an MLP's or TCN's numpy fast
path), or else its first prediction (TorchScript traces the network on first use, tens of
milliseconds the loop must not wait for) — and primes its
window with the decoder-rate samples the loop has already seen, so it is ready on arrival.
The loop adopts it at a command boundary and, from then on, feeds both; the twist ramps
linearly from the old decoder's to the new one's over ``ramp_steps`` commands (both inside the
envelope, which limits whatever the mix asks for), and then the old one is dropped.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.live import realtime
from hhi_ml.live.batch import CHANNELS
from hhi_ml.live.guard import DistributionGuard


@dataclass
class Loaded:
    """A decoder ready to serve: its streaming predictor, the columns it reads, its guard."""

    uri: str
    participant: str | None
    decoder: object
    predictor: object
    columns: np.ndarray  # indices into CHANNELS of the predictor's inputs
    twist: np.ndarray  # indices of v and omega among its outputs
    guard: DistributionGuard

    def __post_init__(self):
        # the usual decoder reads all six channels in order and outputs (v, omega): no fancy indexing per sample
        self.all_channels = np.array_equal(self.columns, np.arange(len(CHANNELS)))
        self.plain_twist = np.array_equal(self.twist, [0, 1]) and len(self.predictor.outputs) == 2

    def read(self, x: np.ndarray) -> np.ndarray:
        return x if self.all_channels else x[self.columns]

    def decode(self, x: np.ndarray) -> np.ndarray:
        """The twist [v, ω] for a decoder-rate sample in CHANNELS order (its inputs already taken)."""
        y = self.predictor.push(x)
        return y if self.plain_twist else y[self.twist]


def prepare(decoder, uri: str, participant: str | None, z_limit: float, output_z_limit: float) -> Loaded:
    """Check a decoder can drive the robot, make its predictor, and run it once (warm-up)."""
    missing = [c for c in decoder.inputs if c not in CHANNELS]
    if missing:
        raise HhiError(f"model={uri}: reads {', '.join(missing)}, which no wrench source gives "
                       f"(expected inputs among {', '.join(CHANNELS)})")
    if not {"v", "omega"} <= set(decoder.outputs):
        raise HhiError(f"model={uri}: outputs {', '.join(decoder.outputs)}; a robot needs v and omega")
    predictor = decoder.stream()
    mean = predictor.input_mean if predictor.input_mean is not None else np.zeros(len(predictor.inputs))
    if not predictor.fast:  # its windows go through the network: trace it now, not on the loop
        decoder.predict(np.tile(np.asarray(mean, np.float32), (1, predictor.history, 1)))
    return Loaded(uri, participant, decoder, predictor, np.asarray([CHANNELS.index(c) for c in decoder.inputs]),
                  np.asarray([decoder.outputs.index("v"), decoder.outputs.index("omega")]),
                  DistributionGuard.for_predictor(predictor, z_limit, output_z_limit))


class DecoderSlot:
    """The decoder(s) the loop pushes each decoder-rate sample through."""

    def __init__(self, active: Loaded, ramp_steps: int, keep: int = 4096):
        self.active = active
        self.ramp_steps = max(1, int(ramp_steps))
        self.incoming: Loaded | None = None
        self.events: deque[tuple[str, str]] = deque(maxlen=1000)  # drained by the loop; bounded if not
        self._alpha = 0.0
        self._ring = np.zeros((keep, len(CHANNELS)))
        self._count = 0  # decoder-rate samples pushed since the last reset
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._result: tuple[Loaded | None, int, str | None] | None = None

    @property
    def sample_rate_hz(self) -> float:
        return self.active.predictor.sample_rate_hz

    @property
    def participant(self) -> str | None:
        return self.active.participant

    @property
    def columns(self) -> np.ndarray:
        """Channels any serving decoder reads (what the health check must look at)."""
        if self.incoming is None:
            return self.active.columns
        return np.union1d(self.active.columns, self.incoming.columns)

    @property
    def busy(self) -> bool:
        return self._thread is not None or self.incoming is not None

    # -- switching ------------------------------------------------------------------------
    def request(self, uri: str, participant: str | None, load: Callable[[str], object],
                z_limit: float, output_z_limit: float) -> str | None:
        """Start loading ``uri`` in the background; an error text if a switch is under way."""
        if self.busy:
            return "a switch is already under way"
        self.events.append(("switch:requested", f"{participant or ''} {uri}".strip()))

        def work():
            realtime.background()  # started by a real-time loop: load at normal priority, never ahead of it
            try:
                loaded = prepare(load(uri), uri, participant, z_limit, output_z_limit)
                if abs(loaded.predictor.sample_rate_hz - self.sample_rate_hz) > 1e-9:
                    raise HhiError(f"model={uri}: trained at {loaded.predictor.sample_rate_hz:g} Hz, the session "
                                   f"serves {self.sample_rate_hz:g} Hz")
                primed = self._prime(loaded)
                self._result = (loaded, primed, None)
            except Exception as exc:  # reported on the control port and in the log; the loop goes on
                self._result = (None, 0, f"{type(exc).__name__}: {exc}" if not isinstance(exc, HhiError) else str(exc))

        self._thread = threading.Thread(target=work, name="hhi-ml-switch", daemon=True)
        self._thread.start()
        return None

    def _prime(self, loaded: Loaded) -> int:
        """Fill the new window with what the loop has seen (short of a full window, so no
        prediction is made here); returns the sample count it was primed up to."""
        p = loaded.predictor
        need = p.delay + p.history - 1
        with self._lock:
            count = self._count
            n = min(need, count, len(self._ring))
            rows = self._ring[(count - n + np.arange(n)) % len(self._ring)].copy()
        p.reset()
        for row in rows:
            p.push(row[loaded.columns])
        return count

    def _adopt(self) -> None:
        loaded, primed, error = self._result
        self._thread.join()
        self._thread, self._result = None, None
        if error:
            self.events.append(("switch:failed", error))
            return
        if primed != self._count:  # samples the loop pushed meanwhile (a command or two)
            behind = min(self._count - primed, len(self._ring))
            if primed > self._count or behind > loaded.predictor.delay + loaded.predictor.history:
                loaded.predictor.reset()  # a reset came between: it fills from live samples
            else:
                for i in range(self._count - behind, self._count):
                    loaded.predictor.push(self._ring[i % len(self._ring)][loaded.columns])
        self.incoming, self._alpha = loaded, 0.0
        self.events.append(("switch:handover", f"{self.active.participant} → {loaded.participant} "
                                               f"over {self.ramp_steps} commands"))

    # -- per decoder-rate sample ------------------------------------------------------------
    def push(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, str | None]:
        """(twist [v, ω] — NaN while no full window, the old decoder's raw twist, guard
        verdict) for one decoder-rate sample in CHANNELS order."""
        if self._result is not None:
            self._adopt()
        with self._lock:
            self._ring[self._count % len(self._ring)] = x
            self._count += 1
        a = self.active
        xa = a.read(x)
        y_old = a.decode(xa)
        verdict = a.guard.check(xa, y_old)
        if self.incoming is None:
            return y_old, y_old, verdict
        b = self.incoming
        xb = b.read(x)
        y_new = b.decode(xb)
        verdict = verdict or b.guard.check(xb, y_new)
        if not np.isfinite(y_new).all():
            return y_old, y_old, verdict
        if not np.isfinite(y_old).all():
            self._alpha = 1.0
        else:
            self._alpha = min(1.0, self._alpha + 1.0 / self.ramp_steps)
        y = (1.0 - self._alpha) * y_old + self._alpha * y_new
        if self._alpha >= 1.0:
            self.events.append(("switch:done", f"now {b.participant} ({b.uri})"))
            self.active, self.incoming = b, None
        return y, y_old, verdict

    def reset(self) -> None:
        """A discontinuity in the input: every window starts again from live samples."""
        with self._lock:
            self._count = 0
        self.active.predictor.reset()
        if self.incoming is not None:
            self.incoming.predictor.reset()

    def close(self) -> None:
        if self._thread is not None:
            self._thread.join(timeout=30)
