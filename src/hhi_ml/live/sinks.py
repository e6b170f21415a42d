"""Where commands go: a UDP port (the robot's bridge), a simulated robot, a status line.

The UDP sink sends one JSON object per datagram::

    {"seq": 1234, "t": 5.01, "v": 0.42, "omega": -0.1, "state": "run", "participant": "P01"}

``seq`` is the ft_sequence (Net F/T) or input index of the newest sample the command used,
``t`` the host's monotonic clock in seconds. A robot-side bridge turns it into its own command
(a ROS 2 ``TwistStamped`` on ``cmd_vel``, a serial frame) and should apply its own timeout.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.live.net import format_address


class UdpSink:
    def __init__(self, address: tuple[str, int]):
        self.address = address
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect(address)
        except OSError as exc:
            self._sock.close()
            raise HhiError(f"sink.address={format_address(address)}: {exc.strerror or exc}") from None
        self._sock.setblocking(False)
        self.counts = {"sent": 0, "send_errors": 0}

    def send(self, message: dict) -> None:
        try:
            self._sock.send(encode(message))
            self.counts["sent"] += 1
        except OSError:  # nobody listening yet (ICMP refused), a full buffer: the next command follows
            self.counts["send_errors"] += 1

    def close(self) -> None:
        self._sock.close()


_TAILS: dict = {}  # (state, participant) → the message's JSON tail


def encode(message: dict) -> bytes:
    """The command as compact JSON, what ``json.dumps(message, separators=(",", ":"))`` gives (tested),
    in a third of its time: one format of the numbers, the strings' JSON cached per state and
    participant. Anything else (a non-finite number, other keys) goes through ``json``."""
    seq, t, v, w = message["seq"], message["t"], message["v"], message["omega"]
    if len(message) != 6 or type(seq) is not int or not (type(t) is type(v) is type(w) is float) \
            or not (math.isfinite(t) and math.isfinite(v) and math.isfinite(w)):
        return json.dumps(message, separators=(",", ":")).encode()
    key = (message["state"], message["participant"])
    tail = _TAILS.get(key)
    if tail is None:
        if len(_TAILS) > 1024:  # bounded: participants come and go over a long session
            _TAILS.clear()
        tail = _TAILS[key] = f',"state":{json.dumps(key[0])},"participant":{json.dumps(key[1])}}}'
    # float.__repr__ is what json writes for a finite float
    return f'{{"seq":{seq},"t":{t!r},"v":{v!r},"omega":{w!r}{tail}'.encode()


class RobotSink:
    """A playback robot (``hhi_ml.robot.backends``: kinematic or MuJoCo) driven by the commands."""

    def __init__(self, backend, dt: float):
        self.backend, self.dt = backend, float(dt)
        self.state = backend.reset((0.0, 0.0, 0.0))
        self.steps = 0

    def send(self, message: dict) -> None:
        self.state = self.backend.step(float(message["v"]), float(message["omega"]), self.dt)
        self.steps += 1

    def close(self) -> None:
        pass


class StatusLine:
    """A live terminal line (``rich``): command rate, p99 latency, the command, state, counters.

    Drawn by its own thread: the loop only hands over the newest values (one slot, overwritten —
    a line not drawn yet is dropped, never queued, and the loop never waits). A terminal write
    can block for as long as the terminal likes (Ctrl-S, a slow SSH link); it blocks this thread,
    not the real-time one."""

    def __init__(self, every_s: float = 0.5, robot: RobotSink | None = None, file=None):
        from rich.console import Console
        from rich.live import Live
        from rich.text import Text

        self._Text = Text
        self.console = Console(stderr=True) if file is None else Console(file=file, force_terminal=True)
        self._live = Live(Text("starting…"), console=self.console, auto_refresh=False, transient=False)
        self.every_s, self.robot = float(every_s), robot
        self._next = 0.0
        self._count_at, self._t_at = 0, time.monotonic()
        self.counts = {"handed": 0, "drawn": 0, "dropped": 0}
        self._latest = None  # the newest values not drawn yet
        self._wake = threading.Event()
        self._closing = False
        self._thread = threading.Thread(target=self._draw_loop, name="hhi-ml-status", daemon=True)
        self._thread.start()

    def due(self, now: float) -> bool:
        return now >= self._next

    def show(self, now: float, commands: int, latencies: np.ndarray, message: dict, counters: dict) -> None:
        """Hand the newest values to the drawing thread (called after a command has gone out;
        ``latencies`` must be the caller's copy). Never waits."""
        self._next = now + self.every_s
        robot = None if self.robot is None else self.robot.state
        if self._latest is not None:
            self.counts["dropped"] += 1
        self._latest = (now, commands, latencies, dict(message), dict(counters), robot)
        self.counts["handed"] += 1
        self._wake.set()

    def _draw_loop(self) -> None:
        from hhi_ml.live import realtime

        realtime.background()  # never ahead of the loop, whatever thread started it
        try:
            self._live.start()
            while not self._closing:
                self._wake.wait()
                self._wake.clear()
                latest, self._latest = self._latest, None
                if latest is not None:
                    self._draw(*latest)
                    self.counts["drawn"] += 1
            self._live.stop()
        except Exception:  # a terminal gone away (a closed SSH session): the robot does not need the line
            pass

    def _draw(self, now: float, commands: int, latencies: np.ndarray, message: dict, counters: dict, robot) -> None:
        rate = (commands - self._count_at) / max(now - self._t_at, 1e-9)
        self._count_at, self._t_at = commands, now
        p99 = float(np.percentile(latencies, 99)) * 1000 if len(latencies) else float("nan")
        style = {"run": "green", "limited": "yellow", "stopping": "red", "stopped": "bold red"}.get(message["state"], "")
        text = self._Text()
        text.append(f"{message['state']:<8}", style=style)
        text.append(f"  v {message['v']:+.2f} m/s  ω {message['omega']:+.2f} rad/s  {message.get('participant') or ''}")
        text.append(f"  {rate:5.0f} cmd/s  p99 {p99:.2f} ms")
        text.append("  " + "  ".join(f"{k} {v}" for k, v in counters.items() if v))
        if robot is not None:
            text.append(f"  robot ({robot.x:+.2f}, {robot.y:+.2f}) m {np.degrees(robot.theta):+.0f}°")
        self._live.update(text, refresh=True)

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop drawing; a thread stuck in a blocked write is left behind (a daemon), not waited for."""
        self._closing = True
        self._wake.set()
        self._thread.join(timeout_s)
