"""The control port: one JSON object per UDP datagram, each answered to its sender.

======================================  =====================================================
``{"cmd": "stop"}``                     decelerate to a stop and hold zero until resumed
``{"cmd": "resume"}``                   release a stop (the robot moves once samples are healthy)
``{"cmd": "switch", "participant": "P03"}``   load ``models:/decoder-P03@<alias>`` in the
                                        background and hand over smoothly; ``"alias"`` or a
                                        ``"model"`` URI instead may be given
``{"cmd": "status"}``                   the state, participant, counters
``{"cmd": "shutdown"}``                 stop the robot, then end the session
======================================  =====================================================

Answers: ``{"ok": true, "cmd": …, "state": …, …}`` or ``{"ok": false, "error": "…"}``. Anyone who
can reach the port can stop and move the robot: it listens on 127.0.0.1 unless told otherwise.

Nothing a datagram holds can raise out of :func:`parse`: a datagram over :data:`MAX_BYTES`, not
UTF-8, nested deeper than :data:`MAX_DEPTH` (checked before ``json`` recurses), not an object,
an unknown command or a field of the wrong type or length is refused with a reason, counted
in ``ControlPort.counts`` (``rejected``, and per reason in ``reasons``) and answered.
"""

from __future__ import annotations

import json
import socket

from hhi_ml.live.net import Clock, Receiver, udp_bound

COMMANDS = ("stop", "resume", "switch", "status", "shutdown")
MAX_BYTES = 4096  # a control message is a few dozen bytes; the receiver reads no more than this
MAX_DEPTH = 4  # a control message is one flat object; json's parser recurses once per level
MAX_TEXT = 256  # characters of a participant, alias or model URI
SWITCH_FIELDS = ("participant", "alias", "model")  # text, when given


def depth(text: str) -> int:
    """The deepest nesting of [ and { outside JSON strings (a cheap scan, no recursion)."""
    level = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            level += 1
            deepest = max(deepest, level)
        elif ch in "]}":
            level -= 1
    return deepest


def parse(data: bytes) -> tuple[dict | None, str | None]:
    """(message, None) or (None, why it is not a control message). Never raises."""
    if len(data) > MAX_BYTES:
        return None, f"datagram over {MAX_BYTES} bytes"
    try:
        text = bytes(data).decode("utf-8")
    except UnicodeDecodeError:
        return None, "not UTF-8"
    if depth(text) > MAX_DEPTH:
        return None, f"nested deeper than {MAX_DEPTH} levels"
    try:
        msg = json.loads(text)
    except (ValueError, RecursionError):  # RecursionError: cannot happen below MAX_DEPTH; never out of here
        return None, "not JSON"
    if not isinstance(msg, dict) or not isinstance(msg.get("cmd"), str) or msg["cmd"] not in COMMANDS:
        return None, f"expected an object with cmd one of {', '.join(COMMANDS)}"
    if msg["cmd"] == "switch":
        return _switch(msg)
    return msg, None


def _switch(msg: dict) -> tuple[dict | None, str | None]:
    for key in SWITCH_FIELDS:
        value = msg.get(key)
        # printable: it goes into a model URI, the log and the session's Parquet (no lone surrogates)
        if value is not None and not (isinstance(value, str) and 0 < len(value) <= MAX_TEXT and value.isprintable()):
            return None, f"switch: {key} must be printable text of 1-{MAX_TEXT} characters"
    if msg.get("participant") is None and msg.get("model") is None:
        return None, "switch needs a participant (e.g. \"P03\") or a model URI"
    return msg, None


class ControlPort:
    def __init__(self, address: tuple[str, int], clock: Clock):
        self._rx = Receiver(udp_bound(address, "control.address"), clock)
        self.address = self._rx.sock.getsockname()[:2]
        self.counts = {"messages": 0, "rejected": 0}
        self.reasons: dict[str, int] = {}  # rejected datagrams per reason (a fixed set of texts: bounded)

    def fileno(self) -> int:
        return self._rx.fileno()

    def read(self, limit: int = 16) -> list[tuple[dict | None, str | None, tuple]]:
        """(message, error, sender) for each datagram waiting."""
        out = []
        for data, peer, _t in self._rx.read(limit):
            msg, error = parse(data)
            self.counts["messages" if msg else "rejected"] += 1
            if error:
                self.reasons[error] = self.reasons.get(error, 0) + 1
            out.append((msg, error, peer))
        return out

    def reply(self, peer: tuple, answer: dict) -> None:
        try:
            self._rx.sock.sendto(json.dumps(answer, default=str).encode(), peer)
        except OSError:  # the sender went away: its problem, not the robot's
            pass

    def close(self) -> None:
        self._rx.close()


def send(address: tuple[str, int], message: dict, timeout_s: float = 2.0) -> dict | None:
    """Send one control message and wait for its answer (for scripts and tests)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(timeout_s)
        sock.sendto(json.dumps(message).encode(), address)
        try:
            return json.loads(sock.recv(65535))
        except (socket.timeout, ValueError):
            return None
