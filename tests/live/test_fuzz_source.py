"""No datagram may raise out of the UDP source (issue 19, item 2): fuzzed bytes, alone and into a running loop.

Before: ``[`` × 4000 raised RecursionError, ``{"t": 0, "seq": 1e400}`` and ``{"t": 1e400}``
OverflowError — out of ``read()``, ending the loop.

Names new with the fix are imported inside the tests that use them, so that on the old code the
other tests fail by their behaviour, not at import.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from hhi_ml.dataset.schema import WRENCH
from hhi_ml.live import rdt
from hhi_ml.live.batch import FAULT, HEALTHY, RESTART, WARNING
from hhi_ml.live.net import Clock
from hhi_ml.live.sources import UdpJsonSource
from live_helpers import run_serve, wait_for

# the deadline bounds a hang (a datagram parses in microseconds); generation may be slow on a shared CPU
FUZZ = settings(max_examples=300, deadline=1000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])

_leaf = (st.none() | st.booleans() | st.integers(-10**30, 10**30) | st.floats(allow_nan=True, allow_infinity=True)
         | st.text(max_size=6))
_value = st.recursive(_leaf, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner,
                                                                                            max_size=3), max_leaves=8)
_objects = st.dictionaries(st.sampled_from(["t", "seq", "status", *WRENCH, "x"]), _value, max_size=9).map(
    lambda d: json.dumps(d).encode())
# literals json turns into inf, OverflowError on int(), or a 400-digit integer
_literal = st.sampled_from([b"1e400", b"-1e400", b"NaN", b"Infinity", b"-Infinity", b"9" * 400, b"0.5", b"3", b"true",
                            b'"7"', b"[]", b"{}"])
_templated = st.tuples(_literal, _literal, _literal).map(lambda x: b'{"t": %s, "seq": %s, "Fx": %s}' % x)
_nested = st.tuples(st.integers(1, 5000), st.sampled_from([b"[", b"{", b'{"t":'])).map(lambda x: x[1] * x[0])
DATAGRAMS = st.binary(max_size=2100) | _objects | _templated | _nested


def _check(result) -> None:
    from hhi_ml.live.sources import UdpSample

    if isinstance(result, str):
        assert result and "\n" not in result
        return
    assert isinstance(result, UdpSample) and math.isfinite(result.t)
    assert result.seq is None or (isinstance(result.seq, int) and abs(result.seq) <= 2**62)
    assert result.status in (HEALTHY, WARNING, FAULT)
    assert len(result.values) == len(WRENCH) and all(isinstance(v, float) for v in result.values)


@FUZZ
@given(DATAGRAMS)
def test_the_parser_never_raises(data):
    from hhi_ml.live.sources import parse_sample

    _check(parse_sample(data))


@pytest.mark.parametrize("data", [b"[" * 4000, b'{"t": 0, "seq": 1e400}', b'{"t": 1e400}', b'{"t": NaN}',
                                  b'{"t": 0, "seq": 1.5}', b'{"t": 0, "seq": "5"}', b'{"t": 0, "seq": true}',
                                  b'{"t": 0, "seq": 18446744073709551616}', b'[1, 2]', b'\xff\xfe{"t": 0}',
                                  b'{"t": "inf"}', b'{"t": 1}' + b" " * 3000])
def test_what_used_to_kill_the_loop_is_malformed(data):
    src = UdpJsonSource(("127.0.0.1", 0), 100.0, Clock())
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(data, src.address)
        deadline = time.monotonic() + 1
        while src.stats["received"] < 1 and time.monotonic() < deadline:
            src.read()  # must not raise
            time.sleep(0.001)
    finally:
        src.close()
    assert src.stats["received"] == src.stats["malformed"] == 1
    from hhi_ml.live.sources import parse_sample

    assert isinstance(parse_sample(data), str)


def test_values_beyond_float_are_nan_not_an_error():
    from hhi_ml.live.sources import parse_sample

    sample = parse_sample(b'{"t": 0, "seq": 3, "Fx": 1' + b"0" * 400 + b', "Fy": 1e400, "status": 1e300}')
    assert math.isnan(sample.values[0]) and sample.values[1] == math.inf and sample.status == FAULT


@settings(max_examples=200, deadline=1000, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1),
                          st.floats(0, 1e6, allow_nan=False)), max_size=60))
def test_the_tracker_decides_every_record(records):
    tr = rdt.SequenceTracker(1000.0)
    steps = [tr.accept(r, f, t) for r, f, t in records]
    assert all(s == RESTART or s >= 0 for s in steps)
    dropped = tr.counts["duplicates"] + tr.counts["reordered"]
    assert tr.counts["received"] == len(records) == dropped + sum(s != 0 for s in steps)


def _steady(port, stop, rate=100.0):
    """A well-behaved sender with a sequence counter, at ``rate``, until ``stop`` is set."""
    def go():
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            t0, i = time.monotonic(), 0
            while not stop.is_set() and i < 1000:
                time.sleep(max(0.0, t0 + i / rate - time.monotonic()))
                s.sendto(json.dumps({"t": i / rate, "seq": i, **{c: 0.1 for c in WRENCH}}).encode(), ("127.0.0.1", port))
                i += 1
    thread = threading.Thread(target=go, daemon=True)
    thread.start()
    return thread


def test_a_running_loop_keeps_serving_through_fuzzed_datagrams(live_decoders, serve_cfg):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    cfg = serve_cfg(f"model_uri={live_decoders['P01']}", "source=udp", f"source.address=127.0.0.1:{port}",
                    "sink=none", "duration_s=30", "record.enabled=false")  # a bound; ended below
    sent, seen = [], {}

    def during(loop):
        stop = threading.Event()
        steady = _steady(port, stop)
        time.sleep(0.6)  # the arrival rate is measured on the steady stream's first 0.4 s
        seen["before"] = loop.counts["inputs"]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            @FUZZ
            @given(DATAGRAMS)
            def fuzz(data):
                tx.sendto(data, ("127.0.0.1", port))
                sent.append(data)
                time.sleep(0.001)

            fuzz()
        time.sleep(0.3)  # the steady stream goes on after the fuzz
        # every datagram sent is read before the session ends, however slow this minute's CPU
        from hhi_ml.live.sources import parse_sample

        expected = sum(isinstance(parse_sample(d), str) for d in sent)
        wait_for(lambda: loop.source.stats["malformed"] >= expected, timeout_s=10)
        seen["after"] = loop.counts["inputs"]
        stop.set()
        steady.join(2)
        loop.interrupt("the test is done")

    summary = run_serve(cfg, during=during)
    from hhi_ml.live.sources import parse_sample

    rejected = sum(isinstance(parse_sample(d), str) for d in sent)
    print(f"fuzz: {len(sent)} datagrams into the running loop, {rejected} malformed, "
          f"{summary['source']['restarts']} restarts, {summary['commands']} commands")
    assert len(sent) >= 100 and rejected >= 50
    assert summary["source"]["malformed"] == rejected  # every malformed datagram counted, none raised
    assert seen["after"] > seen["before"] and summary["state"] == "stopped" and summary["commands"] > 100
