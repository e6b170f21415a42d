"""The Net F/T client against the RDT emulator on 127.0.0.1: start, stop, scaling, counting."""

from __future__ import annotations

import select
import socket
import time

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.live import rdt
from hhi_ml.live.batch import FAULT, HEALTHY, WARNING
from hhi_ml.live.emulator import RdtEmulator
from hhi_ml.live.net import Clock
from hhi_ml.live.netft import NetFTSource, read_calibration_tcp, read_calibration_xml

IDENTITY = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]


def _wrench(n):
    t = np.arange(n)[:, None]
    return np.hstack([0.01 * t + np.arange(3), -0.001 * t + 0.1 * np.arange(3)])


def _read(source, n, timeout_s=5.0):
    """Batches until n samples (or the timeout)."""
    parts, got, deadline = [], 0, time.monotonic() + timeout_s
    while got < n and time.monotonic() < deadline:
        select.select([source], [], [], 0.05)
        b = source.read()
        if len(b):
            parts.append(b)
            got += len(b)
    return parts


def _client(emu, **kw):
    cal = rdt.Calibration(emu.cal.counts_per_force, emu.cal.counts_per_torque)
    return NetFTSource(emu.address, emu.rate_hz, cal, kw.pop("channels", IDENTITY), Clock(), **kw)


def test_streams_scaled_wrench_and_sends_stop_on_close():
    w = _wrench(60)
    with RdtEmulator(w, 500.0, counts_per_force=1e6, counts_per_torque=1e5) as emu:
        src = _client(emu)
        src.start()
        parts = _read(src, 60)
        src.close()
        time.sleep(0.05)
        assert [c for c, _ in emu.commands][0] == rdt.CMD_START_REALTIME
        assert emu.commands[-1][0] == rdt.CMD_STOP
    wrench = np.concatenate([p.wrench for p in parts])
    np.testing.assert_allclose(wrench, w, atol=1.5e-5)  # one count of 1e5 per N·m
    seq = np.concatenate([p.seq for p in parts])
    np.testing.assert_array_equal(seq, np.arange(1, 61))  # ft_sequence of each sample
    t = np.concatenate([p.t_source for p in parts])
    np.testing.assert_allclose(t, np.arange(60) / 500.0)
    assert src.stats["lost"] == 0 and src.stats["received"] == 60


def test_a_looping_emulator_counts_on():
    with RdtEmulator(_wrench(10), 500.0, loop=True) as emu:  # a trial replayed over and over
        src = _client(emu)
        src.start()
        parts = _read(src, 25)
        src.close()
    seq = np.concatenate([p.seq for p in parts])
    assert seq[:25].tolist() == list(range(1, 26)) and src.stats["lost"] == src.stats["reordered"] == 0


def test_counts_what_the_wire_does_to_records():
    script = {5: ("drop",), 9: ("duplicate",), 14: ("reorder",), 20: ("garbage",), 25: ("status", 0x80010000),
              30: ("status", 0x40000000), 35: ("drop",), 36: ("drop",)}
    # counters that wrap during the run, and a sensor whose ft_sequence advances 7 per record
    with RdtEmulator(_wrench(50), 500.0, script=script, ft_step=7, start_rdt=2**32 - 10,
                     start_ft=2**32 - 30) as emu:
        src = _client(emu)
        src.start()
        parts = _read(src, 50 - 4)
        src.close()
    st = np.concatenate([p.status for p in parts])
    seq = np.concatenate([p.seq for p in parts])
    # the record overtaken by its successor counts as lost when the successor arrives, and is
    # dropped as reordered when it comes late: 3 dropped + 1 overtaken were never used
    assert src.stats["lost"] == 4 and src.stats["duplicates"] == 1 and src.stats["reordered"] == 1
    assert src.stats["wrong_size"] == 1 and src.stats["warnings"] == 1 and src.stats["faults"] == 1
    assert len(seq) == 46 and (np.diff(seq.astype(np.int64)) % 2**32 == 7 * (1 + np.concatenate(
        [p.gap for p in parts])[1:])).all()  # in order, once each, across the wrap of both counters
    assert (st == WARNING).sum() == 1 and (st == FAULT).sum() == 1 and (st == HEALTHY).sum() == 44
    gaps = np.concatenate([p.gap for p in parts])
    assert sorted(gaps[gaps > 0].tolist()) == [1, 1, 2]


def test_start_is_retried_then_fails_clearly():
    with RdtEmulator(_wrench(20), 200.0, ignore_starts=2) as emu:  # a sensor busy for two requests
        src = _client(emu, start_attempts=5, retry_s=0.1)
        src.start()
        assert [c for c, _ in emu.commands].count(rdt.CMD_START_REALTIME) == 3
        src.close()
    with RdtEmulator(_wrench(20), 200.0, ignore_starts=100) as emu:
        src = _client(emu, start_attempts=3, retry_s=0.1)
        started = time.monotonic()
        with pytest.raises(HhiError, match="3 start requests 100 ms apart.*one client"):
            src.start()
        assert 0.25 < time.monotonic() - started < 2.0
        src.close()


def test_calibration_from_the_sensor_by_tcp_and_xml():
    with RdtEmulator(_wrench(5), 100.0, counts_per_force=1e6, counts_per_torque=1e3) as emu:
        tcp = read_calibration_tcp(*emu.tcp_address)
        page = read_calibration_xml(*emu.http_address)
    for cal in (tcp, page):
        assert (cal.counts_per_force, cal.counts_per_torque, cal.force_units, cal.torque_units) == (1e6, 1e3, "N", "N-m")
    with pytest.raises(HhiError, match="cannot read the calibration"):
        read_calibration_tcp("127.0.0.1", emu.tcp_address[1], timeout_s=0.5)  # closed now


def test_forces_must_stay_forces():
    with RdtEmulator(_wrench(5), 100.0) as emu:
        with pytest.raises(HhiError, match="forces to forces"):
            _client(emu, channels=["Tx", "Fy", "Fz", "Fx", "Ty", "Tz"])


def _netft_src(emu, **extra):
    return {"kind": "netft", "address": f"127.0.0.1:{emu.address[1]}", "rate_hz": emu.rate_hz, "calibration": "config",
            "counts_per_force": 1e6, "counts_per_torque": 1e6, "force_units": "N", "torque_units": "N-m",
            "units_trusted": False, "calibration_port": None, **extra}


def test_config_units_are_confirmed_by_the_sensor():
    """Issue 19, item 6: source.calibration=config used to take the config's counts unasked — an
    lbf box read 4.45× too strong. Now the sensor's READCALINFO answer must agree."""
    from hhi_ml.live.factory import make_source

    with RdtEmulator(_wrench(5), 100.0, force_units="lbf", torque_units="lbf-in") as pounds:
        with pytest.raises(HhiError) as info:
            make_source(_netft_src(pounds), Clock(), None, None).close()
        assert str(info.value) == (f"source.force_units=N source.torque_units=N-m, but the sensor at 127.0.0.1:"
                                   f"{pounds.tcp_address[1]} reports lbf and lbf-in: set its units on its web page "
                                   f"(Settings → Units) to N and N-m, as the decoders learnt")
        # stating the box's units passes the comparison, and is refused as units the decoders never saw
        with pytest.raises(HhiError, match="reports lbf and lbf-in; expected N and N-m"):
            make_source(_netft_src(pounds, force_units="lbf", torque_units="lbf-in"), Clock(), None, None).close()
    with RdtEmulator(_wrench(5), 100.0) as emu:  # N and N-m, 1e6 counts: as the config says
        assert emu.tcp_address[1] == emu.address[1] - 1  # the Net F/T's layout: commands on RDT port − 1
        source = make_source(_netft_src(emu), Clock(), None, None)
        source.close()
        assert source.scale.tolist() == [1e6] * 6
        with pytest.raises(HhiError, match=r"source.counts_per_force=100000, but the sensor at 127.0.0.1:\d+ reports "
                                           r"1e\+06: use source.calibration=tcp"):
            make_source(_netft_src(emu, counts_per_force=1e5), Clock(), None, None).close()
        make_source(_netft_src(emu, calibration="tcp"), Clock(), None, None).close()  # calibration_port null found it


def test_a_sensor_that_cannot_be_asked_is_refused_unless_trusted():
    from hhi_ml.live.factory import make_source

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:  # a port where nobody answers
        probe.bind(("127.0.0.1", 0))
        closed = probe.getsockname()[1]
    with RdtEmulator(_wrench(5), 100.0) as emu:  # as a device speaking RDT without the Net F/T's command port
        with pytest.raises(HhiError) as info:
            make_source(_netft_src(emu, calibration_port=closed), Clock(), None, None).close()
        message = str(info.value)
        assert message.startswith(f"source.calibration=config, asking the units (127.0.0.1:{closed}): cannot read")
        assert "source.units_trusted=true" in message and "\n" not in message
        trusted = make_source(_netft_src(emu, calibration_port=closed, units_trusted=True), Clock(), None, None)
        trusted.close()
        assert trusted.scale.tolist() == [1e6] * 6
