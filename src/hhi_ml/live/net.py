"""Sockets for the live loop: ``HOST:PORT`` addresses, and UDP receives with kernel timestamps.

Latency is measured from the moment the kernel received a datagram (``SO_TIMESTAMPNS`` on
Linux), not from when the loop got round to reading it: a datagram that waited in the socket
buffer while the loop was busy counts its wait. Elsewhere the receive call's own time is used.
"""

from __future__ import annotations

import json
import socket
import struct
import sys
import time

from hhi_ml.errors import HhiError

_SO_TIMESTAMPNS = 35  # Linux (asm-generic); Python's socket module does not name it
_TIMESPEC = struct.Struct("@qq")
MAX_DATAGRAM = 4096  # an RDT record is 36 bytes, a JSON sample < 300: a longer datagram is not one of ours
MAX_JSON_BYTES = 2048  # a JSON sample or twist is < 300 bytes: a longer datagram is not parsed
MAX_BRACKETS = 8  # ours are flat objects; more brackets than this and json's recursion is not risked


def json_object(data: bytes, max_bytes: int = MAX_JSON_BYTES, max_brackets: int = MAX_BRACKETS) -> dict | str:
    """A datagram → the flat JSON object it holds, or (a string) why not. Never raises: size and
    bracket count are bounded before ``json`` sees it (``[`` × 4000 would exhaust its recursion)."""
    if len(data) > max_bytes:
        return f"a datagram of {len(data)} bytes (at most {max_bytes})"
    if data.count(b"[") + data.count(b"{") > max_brackets:
        return "nested: expected one flat JSON object"
    try:
        msg = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):  # JSONDecodeError is a ValueError
        return "not JSON (UTF-8)"
    return msg if isinstance(msg, dict) else "not a JSON object"


def parse_address(value, key: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``"HOST:PORT"`` (or ``":PORT"``, or a bare port) → (host, port)."""
    text = str(value).strip()
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "", text
    try:
        number = int(port)
    except ValueError:
        raise HhiError(f"{key}={value!r}: expected HOST:PORT, e.g. 127.0.0.1:9870") from None
    if not 0 <= number <= 65535:
        raise HhiError(f"{key}={value!r}: port {number} is outside 0-65535")
    return host.strip("[]") or default_host, number


def format_address(address: tuple[str, int]) -> str:
    return f"{address[0]}:{address[1]}"


class Clock:
    """The host's monotonic clock, and the offset that maps kernel (realtime) stamps onto it.

    ``offset`` is the session's start offset (recorded with the session, for its bag's times).
    A receive stamp is mapped by its *age*: the realtime clock read beside the monotonic one at
    each read (:meth:`now_pair`), so a wall-clock step (NTP, a person setting the date) moves
    only the stamps of datagrams that straddle it, not every later one — with a fixed offset,
    a step back would make every sample look stale (and one forward, every stale one fresh)."""

    def __init__(self):
        self.offset = time.time() - time.monotonic()

    def from_realtime(self, seconds: float, pair: tuple[float, float]) -> float:
        wall, mono = pair
        return mono - max(0.0, wall - seconds)  # a stamp "from the future" (a step back) is taken as now

    @staticmethod
    def now_pair() -> tuple[float, float]:
        return time.time(), time.monotonic()


class Receiver:
    """A non-blocking UDP socket whose reads return (payload, peer, monotonic receive time)."""

    def __init__(self, sock: socket.socket, clock: Clock):
        self.sock, self.clock = sock, clock
        sock.setblocking(False)
        self.kernel_stamps = False
        if sys.platform.startswith("linux"):
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.kernel_stamps = True
            except OSError:
                pass
        # A 1 kHz stream must survive a loop that stalls for a moment (a rendered status line,
        # a Parquet chunk): 1 MiB is ~25 000 RDT records.
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self, limit: int) -> list[tuple[bytes, tuple, float]]:
        """Up to ``limit`` datagrams waiting now (never blocks)."""
        out = []
        pair = self.clock.now_pair() if self.kernel_stamps else None
        for _ in range(limit):
            try:
                if self.kernel_stamps:
                    data, ancillary, _flags, peer = self.sock.recvmsg(MAX_DATAGRAM, 64)
                    stamp = None
                    for level, kind, payload in ancillary:
                        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(payload) >= _TIMESPEC.size:
                            sec, nsec = _TIMESPEC.unpack_from(payload)
                            stamp = self.clock.from_realtime(sec + nsec * 1e-9, pair)
                    out.append((data, peer, time.monotonic() if stamp is None else stamp))
                else:
                    data, peer = self.sock.recvfrom(MAX_DATAGRAM)
                    out.append((data, peer, time.monotonic()))
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:  # an ICMP "port unreachable" for an earlier send: not data
                continue
        return out

    def close(self) -> None:
        self.sock.close()


def udp_bound(address: tuple[str, int], key: str) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise HhiError(f"{key}={format_address(address)}: cannot listen there ({exc.strerror or exc})") from None
    return sock
