"""No datagram on the control port can raise out of its parser or end the loop: arbitrary bytes,
deep nesting, huge numbers, wrong types — each refused with a reason and counted, the loop
serving on. Hypothesis, bounded by ``max_examples`` and a deadline; the live part sends to a
loop on 127.0.0.1 for about a second."""

from __future__ import annotations

import json
import socket
import threading
import time

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from failsafe_helpers import ConstantSlot, ListSink, PacedSource, make_loop
from hhi_ml.live.control import ControlPort, parse, send
from hhi_ml.live.net import Clock
from live_helpers import wait_for

FIGURES: dict[str, int] = {}  # the counts of this module's fuzzing, printed for the closing note

json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                       max_size=4), max_leaves=12)
near_commands = st.builds(
    lambda cmd, extra: json.dumps({"cmd": cmd, **extra}, allow_nan=True).encode(),
    st.one_of(st.sampled_from(["stop", "resume", "status", "switch", "fly", ""]), json_values),
    st.dictionaries(st.sampled_from(["participant", "alias", "model", "x"]), json_values, max_size=3))
deep = st.builds(lambda opener, n, tail: opener * n + tail, st.sampled_from([b"[", b"{\"a\":", b"[{\"cmd\":"]),
                 st.integers(5, 4000), st.binary(max_size=8))
huge = st.builds(lambda digits, e: b'{"cmd": "status", "seq": ' + b"9" * digits + b"e" + str(e).encode() + b"}",
                 st.integers(1, 3000), st.integers(-99999, 99999))
datagrams = st.one_of(st.binary(max_size=5000), near_commands, deep, huge,
                      st.text(max_size=300).map(lambda t: t.encode("utf-8", "surrogatepass")))


def _checked(data: bytes):
    msg, error = parse(data)
    assert (msg is None) != (error is None)
    if msg is None:
        assert isinstance(error, str) and error and "\n" not in error
    else:
        assert isinstance(msg, dict) and msg["cmd"] in ("stop", "resume", "switch", "status", "shutdown")
    return msg, error


@settings(max_examples=400, deadline=500, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(datagrams)
def test_no_datagram_raises_out_of_the_parser(data):
    FIGURES["parser_examples"] = FIGURES.get("parser_examples", 0) + 1
    _checked(data)


def test_what_used_to_escape_is_refused_with_a_reason():
    assert parse(b"[" * 4000)[1] == "nested deeper than 4 levels"  # was a RecursionError
    assert parse(b'{"cmd": "status", "x": "' + b"[" * 3000 + b'"}')[0] is not None  # brackets inside a string: text
    assert parse(b"\xff\xfe")[1] == "not UTF-8"
    assert parse(b" " * 5000)[1] == "datagram over 4096 bytes"
    assert "cmd one of" in parse(b'{"cmd": ["stop"]}')[1] and "cmd one of" in parse(b"[1, 2]")[1]
    assert "printable text" in parse(b'{"cmd": "switch", "participant": 3}')[1]
    assert "printable text" in parse(b'{"cmd": "switch", "participant": "P\\ud800"}')[1]  # no lone surrogate in the log
    assert parse(b'{"cmd": "status", "seq": 1e400}')[0] == {"cmd": "status", "seq": float("inf")}  # harmless: unused
    assert parse(b'{"cmd": "status", "seq": ' + b"9" * 4000 + b"}")[0]["cmd"] == "status"


def test_a_fuzzed_control_port_never_stops_the_loop_serving():
    source, sink = PacedSource(), ListSink()
    control = ControlPort(("127.0.0.1", 0), Clock())

    def broken_load(uri):
        raise RuntimeError("no registry in this test")

    loop = make_loop(source, ConstantSlot(), [sink], control=control, duration_s=4.0,
                         switch={"load": broken_load, "alias": "production", "z_limit": 8.0, "output_z_limit": 4.0})
    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("summary", loop.run()), daemon=True)
    thread.start()
    port = ("127.0.0.1", control.address[1])
    assert wait_for(lambda: len(sink.messages) > 10, 10)
    sent = {"datagrams": 0, "malformed": 0}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        @settings(max_examples=200, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
        @given(datagrams)
        def fuzz(data):
            msg, _ = parse(data[:4096])  # what the port reads of it
            assume(msg is None or msg["cmd"] not in ("shutdown", "switch"))  # those end or change the session
            sock.sendto(data, port)
            sent["datagrams"] += 1
            sent["malformed"] += msg is None
            if sent["datagrams"] % 50 == 0:
                time.sleep(0.005)  # the loop reads 16 a wake: keep within the socket's buffer

        t0 = time.monotonic()
        fuzz()
        fuzz_s = time.monotonic() - t0
    assert thread.is_alive(), result  # still serving
    answered = send(port, {"cmd": "status"}, timeout_s=2)
    assert answered and answered["ok"] and answered["cmd"] == "status"
    counted = lambda: control.counts["rejected"] + control.counts["messages"]  # noqa: E731
    assert wait_for(lambda: counted() >= sent["datagrams"] + 1, 5)
    before = len(sink.messages)
    assert wait_for(lambda: len(sink.messages) > before + 20, 2)  # commands keep coming
    loop.interrupt("end of the test")
    thread.join(10)
    assert not thread.is_alive() and "summary" in result
    assert control.counts["rejected"] == sent["malformed"] and loop.counts["control_errors"] == 0
    FIGURES.update(live_datagrams=sent["datagrams"], live_malformed=sent["malformed"],
                   rejected_counted=control.counts["rejected"], reasons=len(control.reasons))
    print(f"fuzz figures: {FIGURES}, {fuzz_s:.2f} s of fuzzing; rejected by reason: {control.reasons}")
