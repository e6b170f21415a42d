"""Is the stream as fast as the config says? Its rate measured from when its samples arrived.

A Net F/T streams at the rate set on the sensor, which drivers have seen it ignore; a UDP or
LSL sender at whatever its author chose. Serve low-passes and decimates by ``source.rate_hz``:
a 100 Hz stream taken for 1 kHz feeds the decoder 10 Hz, silently. So every socket source
measures its rate over its first :data:`WINDOW_S` and refuses (one line, from ``read()``) when
it differs from the configured one by more than ``tolerance`` — before the robot moves, which
waits ``healthy_ms`` of healthy input first; the loop brings it to rest on the error either way.

The rate is samples (those known lost included: the sensor produced them) per second of kernel
receive stamps, between two samples that arrived on time: in each half of the window the one
least late against the configured period (``t_recv − index / rate_hz`` smallest). A sample can
only be late — a host or sender that stalled, then caught up in a burst, a backlog handed over
at once — never early, so the least late ones are the stream's own pace; a wrong rate moves
them all alike and is measured exactly. Jitter of a fraction of a millisecond over half a
second is far below 5 %.
"""

from __future__ import annotations

import math

from hhi_ml.errors import HhiError
from hhi_ml.live.batch import RESTART

# Shorter than the envelope's healthy_ms (500 ms by default): the rate is judged before the
# robot may first move. Half a window of kernel stamps (0.2 s) still resolves 0.1 % at 1 kHz.
WINDOW_S = 0.4


class ArrivalRate:
    def __init__(self, rate_hz: float, tolerance: float = 0.05, *, window_s: float = WINDOW_S,
                 key: str = "source.rate_hz", how: str = "kernel receive stamps", events=None):
        if not 0 < tolerance < 1:
            raise HhiError(f"source.rate_tolerance={tolerance}: expected a fraction between 0 and 1 (0.05: 5 %)")
        self.rate_hz, self.tolerance, self.window_s, self.key = float(rate_hz), float(tolerance), float(window_s), key
        self.how, self.events = how, events  # events: the source's (t, kind, detail) list, told the rate measured
        self.measured_hz: float | None = None  # once the first window is over
        self.restart()

    def restart(self) -> None:
        """Measure again from the next sample (a new stream began)."""
        self._t0, self._index = math.nan, -1
        self._least_late: list = [None, None]  # per half of the window: (lateness, t_recv, index)
        self._second = (math.nan, 0)  # when the second half's first sample came, and how many since

    @property
    def done(self) -> bool:
        return self.measured_hz is not None

    def add(self, t_recv: float, samples: int = 1) -> None:
        """One sample received at ``t_recv`` (monotonic s), ``samples`` = 1 + those lost before it.
        Raises :class:`HhiError` when the first window is over and the rate is not the configured one."""
        if self.done:
            return
        if math.isnan(self._t0):
            self._t0, samples = t_recv, 1
        self._index += samples
        late = t_recv - self._index / self.rate_hz
        half = int(t_recv - self._t0 >= self.window_s / 2)
        best = self._least_late[half]
        if best is None or late < best[0]:
            self._least_late[half] = (late, t_recv, self._index)
        if half:
            began, n = self._second
            self._second = (t_recv if n == 0 else began, n + 1)
        if self._judgeable(t_recv):
            (_, t_a, i_a), (_, t_b, i_b) = self._least_late
            self.measured_hz = (i_b - i_a) / (t_b - t_a)
            self.check()
            if self.events is not None:
                self.events.append((t_recv, "source:rate", f"{self.measured_hz:.2f} Hz measured over the first "
                                                           f"{self.window_s:g} s ({self.key}={self.rate_hz:g})"))

    def _judgeable(self, t_recv: float) -> bool:
        """The window is over, and its second half long enough (a quarter window, three samples)
        that a stall across the window's end — the first sample after it late — is not all it holds."""
        began, n = self._second
        if t_recv - self._t0 < self.window_s or n < 3 or t_recv - began < self.window_s / 4:
            return False
        (_, t_a, i_a), (_, t_b, i_b) = self._least_late
        return t_b > t_a and i_b > i_a

    @property
    def stats(self) -> dict:
        return {} if self.measured_hz is None else {"arrival_hz": round(self.measured_hz, 2)}

    def check(self) -> None:
        measured = self.measured_hz
        if abs(measured / self.rate_hz - 1) > self.tolerance:
            raise HhiError(
                f"{self.key}={self.rate_hz:g}: samples arrive at {measured:.1f} Hz (measured from {self.how} "
                f"over the first {self.window_s:g} s, beyond the {self.tolerance:.0%} tolerance); set "
                f"{self.key}={measured:.0f} or the sender's rate (a Net F/T: its web page, Communications → RDT rate)")


def measure(arrival: ArrivalRate, t_recv: float, step: int) -> None:
    """A source's accepted sample (``step`` from its tracker: 1 + lost, or RESTART) into ``arrival``."""
    if arrival.done:
        return
    if step == RESTART:  # a new stream: its own first second
        arrival.restart()
    arrival.add(t_recv, max(step, 1))
