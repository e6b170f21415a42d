"""The arrival rate against ``source.rate_hz`` (issue 19, item 6): a wrong rate refused in one
line within the first 0.4 s (before the robot may move), host jitter and stalls not taken for one.

Before: serve trusted ``source.rate_hz``; a sensor streaming at 100 Hz taken for 1 kHz fed the
decoder 10 Hz, silently.

Names new with the fix are imported inside the tests that use them, so that on the old code the
other tests fail by their behaviour, not at import.
"""

from __future__ import annotations

import json
import select
import socket
import threading
import time

import numpy as np
import pytest

from hhi_ml.dataset.schema import WRENCH
from hhi_ml.errors import HhiError
from hhi_ml.live import rdt
from hhi_ml.live.emulator import RdtEmulator
from hhi_ml.live.net import Clock
from hhi_ml.live.netft import NetFTSource
from hhi_ml.live.sources import UdpJsonSource
from live_helpers import run_serve

IDENTITY = list(WRENCH)


def _feed(arrival, stamps, steps=None):
    for t, n in zip(stamps, np.ones(len(stamps), int) if steps is None else steps):
        arrival.add(float(t), int(n))


def test_host_jitter_stalls_and_losses_are_not_a_wrong_rate():
    rng = np.random.default_rng(1)
    n = 600  # 0.6 s at 1 kHz
    produced = np.arange(n) / 1000.0
    delay = np.abs(rng.normal(0, 0.0003, n))  # a busy host's kernel: 0.3 ms of jitter, never early
    delay[:150] = 0.150 - produced[:150]  # a sender that stalled 150 ms at the start, then caught up at once
    delay[300:330] += 0.03 - (produced[300:330] - produced[300])  # and a 30 ms stall mid-window
    delay[380:420] += 0.2 - (produced[380:420] - produced[380])  # and 200 ms across the window's end (0.4 s)
    stamps = produced + np.maximum(delay, 0)
    keep = rng.random(n) > 0.02  # 2 % lost on the wire, counted from the sequence
    index = np.flatnonzero(keep)
    steps = np.diff(index, prepend=index[0] - 1)
    from hhi_ml.live.arrival import ArrivalRate

    arrival = ArrivalRate(1000.0)
    _feed(arrival, stamps[keep], steps)
    assert arrival.done and arrival.measured_hz == pytest.approx(1000.0, rel=0.005)


@pytest.mark.parametrize("sent, asked", [(100.0, 1000.0), (7000.0, 500.0), (1060.0, 1000.0)])
def test_a_wrong_rate_is_refused_in_one_line(sent, asked):
    from hhi_ml.live.arrival import ArrivalRate

    stamps = np.arange(int(0.6 * sent)) / sent + 5.0
    arrival = ArrivalRate(asked)
    with pytest.raises(HhiError) as info:
        _feed(arrival, stamps)
    message = str(info.value)
    assert message.startswith(f"source.rate_hz={asked:g}: samples arrive at {sent:.1f} Hz (measured from kernel "
                              f"receive stamps over the first 0.4 s") and f"set source.rate_hz={sent:.0f}" in message
    assert "\n" not in message
    # 4 % off is within the default 5 %
    ok = ArrivalRate(1000.0)
    _feed(ok, np.arange(600) / 1040.0)
    assert ok.done and ok.measured_hz == pytest.approx(1040.0)
    with pytest.raises(HhiError, match="rate_tolerance"):
        ArrivalRate(100.0, 1.5)


def _read_until(sources, seconds):
    """Read every source for ``seconds``; the error each raised (or None)."""
    errors = dict.fromkeys(sources)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(errors[s] is None for s in sources):
        live = [s for s in sources if errors[s] is None]
        select.select(live, [], [], 0.05)
        for s in live:
            try:
                s.read()
            except HhiError as exc:
                errors[s] = str(exc)
    return errors


def test_a_netft_streaming_at_100_hz_taken_for_1_khz_is_refused():
    w = np.zeros((400, 6))
    with RdtEmulator(w, 100.0) as slow, RdtEmulator(w, 100.0) as right:
        wrong = NetFTSource(slow.address, 1000.0, rdt.Calibration(1e6, 1e6), IDENTITY, Clock())
        good = NetFTSource(right.address, 100.0, rdt.Calibration(1e6, 1e6), IDENTITY, Clock())
        for s in (wrong, good):
            s.start()
        errors = _read_until([wrong, good], 0.9)
        for s in (wrong, good):
            s.close()
    print(f"netft: {errors[wrong]}; the right rate measured {good.stats.get('arrival_hz')} Hz")
    assert errors[wrong] and errors[wrong].startswith("source.rate_hz=1000: samples arrive at ")
    assert 97 < float(errors[wrong].split(" at ")[1].split(" Hz")[0]) < 103
    assert errors[good] is None and good.stats["arrival_hz"] == pytest.approx(100, rel=0.03)
    assert [e[1] for e in good.events] == ["source:rate"] and "Hz measured over the first 0.4 s" in good.events[0][2]


def test_a_udp_sender_at_100_hz_is_refused_as_1_khz_and_taken_as_100_hz_despite_jitter():
    wrong = UdpJsonSource(("127.0.0.1", 0), 1000.0, Clock())
    good = UdpJsonSource(("127.0.0.1", 0), 100.0, Clock())
    rng = np.random.default_rng(0)

    def send():  # 100 Hz on average, each datagram up to 3 ms late (a sender's own scheduling)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            t0 = time.monotonic()
            for i in range(80):
                time.sleep(max(0.0, t0 + i / 100 + rng.uniform(0, 0.003) - time.monotonic()))
                data = json.dumps({"t": i / 100, "seq": i, "Fx": 1.0}).encode()
                for s in (wrong, good):
                    tx.sendto(data, s.address)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    errors = _read_until([wrong, good], 0.9)
    sender.join(2)
    for s in (wrong, good):
        s.close()
    print(f"udp: {errors[wrong]}; the right rate measured {good.stats.get('arrival_hz')} Hz")
    assert errors[wrong] and errors[wrong].startswith("source.rate_hz=1000: samples arrive at ")
    assert errors[good] is None and good.stats["arrival_hz"] == pytest.approx(100, rel=0.03)


def test_serve_refuses_a_sensor_at_another_rate_and_never_drives(live_decoders, first_trial, serve_cfg, listener):
    with RdtEmulator(first_trial[IDENTITY].to_numpy()[:300], 100.0) as emu:
        cfg = serve_cfg(f"model_uri={live_decoders['P01']}", "source=netft", f"source.address=127.0.0.1:{emu.address[1]}",
                        "source.rate_hz=1000", f"sink.address={listener.address}", "duration_s=3",
                        "record.enabled=false")
        with pytest.raises(HhiError, match=r"source.rate_hz=1000: samples arrive at \d+\.\d Hz"):
            run_serve(cfg)
    moved = [m for m in listener.messages if m["v"] != 0 or m["omega"] != 0]
    assert not moved, (len(listener.messages), moved[:3])  # refused before it could move
