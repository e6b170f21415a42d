"""Kernel receive stamps mapped onto the monotonic clock by their age, not a fixed offset.

The loop judges a sample's age by its receive stamp (issue 19, item 3); the kernel stamps in
realtime. With the offset fixed at the session's start, a wall-clock step (NTP, a person setting
the date) shifted every later stamp: a step back of 10 s made every sample look 10 s old and
the robot stop for good, a step forward made stale samples look fresh.
"""

from __future__ import annotations

import socket
import sys
import time

import pytest

from hhi_ml.live import net

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_TIMESTAMPNS is Linux's")


@pytest.mark.parametrize("step_s", [-10.0, 10.0])
def test_a_wall_clock_step_after_the_start_does_not_age_the_samples(monkeypatch, step_s):
    # the session started before a step of the wall clock: its offset was taken on the old wall
    # time, while the kernel's stamps and time.time() now read the stepped one (the real one here)
    real = time.time
    monkeypatch.setattr(net.time, "time", lambda: real() - step_s)
    clock = net.Clock()
    monkeypatch.setattr(net.time, "time", real)
    rx = net.Receiver(net.udp_bound(("127.0.0.1", 0), "test"), clock)
    try:
        assert rx.kernel_stamps
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(b"{}", rx.sock.getsockname())
        deadline, got = time.monotonic() + 2.0, []
        while not got and time.monotonic() < deadline:
            got = rx.read(4)
            time.sleep(0.001)
    finally:
        rx.close()
    assert got, "the datagram did not arrive"
    age = time.monotonic() - got[0][2]
    # a fixed offset gives an age of ≈ step (10 s old, or 10 s in the future); by age, milliseconds
    assert 0.0 <= age < 0.5, age
