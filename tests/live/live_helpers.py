"""Helpers for the live tests (a UDP listener, serve() in a thread, bounded waits)."""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np

from hhi_ml.live.envelope import EnvelopeConfig

DT = 0.01  # the test decoders' rate is the tiny cohort's, 100 Hz


class Listener:
    """A UDP port on 127.0.0.1 collecting JSON datagrams (the robot's side of the sink)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.address = "127.0.0.1:%d" % self.sock.getsockname()[1]
        self.messages: list[dict] = []
        self._run = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        while self._run:
            try:
                self.messages.append(json.loads(self.sock.recv(65535)))
            except (socket.timeout, OSError):
                continue

    def close(self):
        self._run = False
        self._thread.join(timeout=2)
        self.sock.close()


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_serve(cfg: dict, during=None, timeout_s: float = 60.0, load=None) -> dict:
    """serve(cfg) in a thread; ``during(loop)`` runs in the caller's thread once it is up."""
    from hhi_ml.live.factory import serve
    from hhi_ml.tracking.models import load_decoder

    ready, result = threading.Event(), {}

    def on_ready(loop):
        result["loop"] = loop
        ready.set()

    def target():
        try:
            result["summary"] = serve(cfg, load or load_decoder, on_ready=on_ready)
        except BaseException as exc:  # re-raised in the test's thread
            result["error"] = exc
            ready.set()

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    assert ready.wait(timeout_s), "serve did not start"
    if "error" in result:
        raise result["error"]
    if during is not None:
        during(result["loop"])
    thread.join(timeout_s)
    assert not thread.is_alive(), "serve did not end within its bound"
    if "error" in result:
        raise result["error"]
    result["summary"]["loop"] = result["loop"]
    return result["summary"]


def wait_for(predicate, timeout_s: float = 10.0, every_s: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(every_s)
    return predicate()


def assert_within_limits(commands, envelope: dict):
    """Every sent command inside the envelope: velocity, acceleration (≤ deceleration), jerk."""
    cfg = EnvelopeConfig.from_dict(envelope)
    sent = commands[commands["kind"] != "skipped"]
    for column, lim in (("v", cfg.linear), ("omega", cfg.angular)):
        x = sent[column].to_numpy()
        assert lim.min_velocity - 1e-12 <= x.min() and x.max() <= lim.max_velocity + 1e-12, column
        a = np.diff(x) / DT
        assert np.abs(a).max() <= lim.max_deceleration + 1e-9, column
        assert np.abs(np.diff(a) / DT).max() <= lim.max_jerk * (1 + 1e-9) + 1e-6, column


def assert_stops_after(commands, events, kinds, envelope: dict) -> int:
    """After each fault of ``kinds``, the robot is at rest within the braking bound (in commands)."""
    lin = EnvelopeConfig.from_dict(envelope).linear
    sent = commands[commands["kind"] != "skipped"].reset_index(drop=True)
    checked = 0
    for t in events[events["kind"].isin([f"fault:{k}" for k in kinds])]["t"]:
        after = sent[sent["t"] >= t]
        if not len(after) or after["state"].iloc[0] not in ("stopping", "stopped"):
            continue
        v0 = abs(after["v"].iloc[0])
        bound = (2 * lin.max_deceleration / lin.max_jerk + v0 / lin.max_deceleration) / DT + 3
        at_rest = np.flatnonzero(after["v"].to_numpy() == 0)  # (stopped, or already running again if healthy)
        assert len(at_rest) and at_rest[0] <= bound, (t, v0, at_rest[:1], bound)
        assert (after["v"].to_numpy()[:at_rest[0]] >= 0).all()  # braked, never reversed
        checked += 1
    return checked
