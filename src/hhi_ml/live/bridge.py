"""A robot-side watchdog: twists in from ``serve``'s UDP sink, on to the robot, zero on silence.

``serve`` brings the robot to rest on every fault it can see; it cannot when it is the fault
(a hung process, a pulled cable, a crashed host). So the robot's bridge keeps a timeout of its
own — a second line of defence — and this is a small one to copy or run::

    python -m hhi_ml.live.bridge --listen 127.0.0.1:9870 --forward 127.0.0.1:9871 --timeout-ms 200

It receives the sink's JSON twists (``{"seq", "t", "v", "omega", "state", …}``), forwards each
valid one (``v``, ``omega``, ``seq``, ``state``; to a UDP address, or as JSON lines on stdout
without ``--forward``), and after ``--timeout-ms`` without a valid twist sends a zero twist,
repeated every ``--repeat-ms`` while the silence lasts — also before the first twist. A
datagram that is not a twist (not JSON, a non-finite speed, nested, too long) or one older than
the last forwarded (by the sender's ``t``) is dropped and counted, never forwarded: it does not
reset the timeout either. On exit (Ctrl-C, SIGTERM, ``--duration-s``) it sends zero twists.
"""

from __future__ import annotations

import argparse
import json
import math
import select
import signal
import socket
import sys
import threading
import time

from hhi_ml.errors import HhiError
from hhi_ml.live.net import MAX_DATAGRAM, format_address, json_object, parse_address, udp_bound

RESTARTED_S = 1.0  # a twist this much older than the last is from a restarted sender, not a late datagram
ZEROS_ON_EXIT = 3  # a lossy link gets more than one


def parse_twist(data: bytes) -> dict | str:
    """A sink datagram → the twist to forward, or (a string) why it is not one. Never raises."""
    msg = json_object(data)
    if isinstance(msg, str):
        return msg
    out = {}
    for key in ("v", "omega", "t"):
        value = msg.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"no finite number {key!r}"
        out[key] = float(value)
    seq, state = msg.get("seq"), msg.get("state")
    out["seq"] = seq if isinstance(seq, int) and not isinstance(seq, bool) else None
    out["state"] = state if isinstance(state, str) and len(state) <= 32 else None
    return out


class Bridge:
    """The watchdog's state; :meth:`run` drives it from a socket, the tests may step it."""

    def __init__(self, listen: tuple[str, int], output, *, timeout_s: float = 0.2, repeat_s: float = 0.05):
        if not timeout_s > 0 or not repeat_s > 0:
            raise HhiError(f"--timeout-ms {timeout_s * 1000:g} --repeat-ms {repeat_s * 1000:g}: expected positive times")
        self.sock = udp_bound(listen, "--listen")
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()[:2]
        self.output, self.timeout_s, self.repeat_s = output, float(timeout_s), float(repeat_s)
        self.counts = {"forwarded": 0, "zeros": 0, "malformed": 0, "late": 0}
        self.last_error = ""
        self._last_t = -math.inf  # the sender's t of the last twist forwarded
        self._heard = time.monotonic()  # silence counts from the start: no twist yet is silence
        self._next_zero = self._heard + self.timeout_s
        self._seq = None

    def receive(self, now: float) -> None:
        """Every datagram waiting: forward the valid twists."""
        while True:
            try:
                data = self.sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue
            twist = parse_twist(data)
            if isinstance(twist, str):
                self.counts["malformed"] += 1
                self.last_error = twist
                continue
            if self._last_t - RESTARTED_S < twist["t"] <= self._last_t:  # overtaken by a newer one: stale
                self.counts["late"] += 1
                continue
            self._last_t, self._seq, self._heard = twist["t"], twist["seq"], now
            self._next_zero = now + self.timeout_s
            self.output({**twist, "t": now, "kind": "forward"})
            self.counts["forwarded"] += 1

    def watch(self, now: float) -> None:
        """Zero when silent for the timeout, and again every repeat period while it lasts."""
        if now >= self._next_zero:
            self.zero(now)
            self._next_zero = now + self.repeat_s

    def zero(self, now: float) -> None:
        self.output({"v": 0.0, "omega": 0.0, "t": now, "seq": self._seq, "state": "bridge-timeout", "kind": "zero"})
        self.counts["zeros"] += 1

    def run(self, duration_s: float | None = None, should_stop=lambda: False) -> dict:
        started = time.monotonic()
        try:
            while not should_stop() and (duration_s is None or time.monotonic() - started < duration_s):
                now = time.monotonic()
                wait = max(0.0, min(self._next_zero - now, 0.05))
                if select.select([self.sock], [], [], wait)[0]:
                    self.receive(time.monotonic())
                self.watch(time.monotonic())
        finally:
            for _ in range(ZEROS_ON_EXIT):
                self.zero(time.monotonic())
            self.sock.close()
        return dict(self.counts)


def udp_output(address: tuple[str, int]):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.connect(address)
    except OSError as exc:
        sock.close()
        raise HhiError(f"--forward {format_address(address)}: {exc.strerror or exc}") from None

    def send(twist: dict) -> None:
        try:
            sock.send(json.dumps(twist, separators=(",", ":")).encode())
        except OSError:  # nobody listening yet: the next twist (or zero) follows
            pass
    return send


def stdout_output(twist: dict) -> None:
    print(json.dumps(twist, separators=(",", ":")), flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hhi_ml.live.bridge", description=__doc__.split("\n\n")[0])
    parser.add_argument("--listen", default="127.0.0.1:9870", help="HOST:PORT where serve's sink sends (default %(default)s)")
    parser.add_argument("--forward", default=None, help="HOST:PORT of the robot's twist input (default: JSON lines on stdout)")
    parser.add_argument("--timeout-ms", type=float, default=200.0, help="silence before a zero twist (default %(default)s)")
    parser.add_argument("--repeat-ms", type=float, default=50.0, help="zero repeated this often while silent (default %(default)s)")
    parser.add_argument("--duration-s", type=float, default=None, help="end after this long (default: until Ctrl-C/SIGTERM)")
    args = parser.parse_args(argv)
    stop = []
    try:
        output = udp_output(parse_address(args.forward, "--forward")) if args.forward else stdout_output
        bridge = Bridge(parse_address(args.listen, "--listen"), output, timeout_s=args.timeout_ms / 1000,
                        repeat_s=args.repeat_ms / 1000)
    except HhiError as exc:
        print(f"bridge: error: {exc}", file=sys.stderr)
        return 2
    if threading.current_thread() is threading.main_thread():  # systemd/docker stop: zeros, then exit
        signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    print(f"bridge: listening on {format_address(bridge.address)}, zero after {args.timeout_ms:g} ms of silence",
          file=sys.stderr, flush=True)
    try:
        counts = bridge.run(args.duration_s, lambda: bool(stop))
    except KeyboardInterrupt:
        counts = bridge.counts
    print(f"bridge: {json.dumps(counts)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
