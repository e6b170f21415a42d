"""A sender that begins again (issue 19, item 4): a new stream, accepted whole, marked and reported.

Before: after a stream shorter than 1024 records a Net F/T's restart was taken for reordered
records (500 records, then a new stream from 1: 100 of 600 accepted), and one UDP datagram with
``t = 1e9`` blinded the UDP source for good (none of the later samples accepted).
"""

from __future__ import annotations

import json
import select
import socket
import time

import numpy as np

from hhi_ml.live import rdt
from hhi_ml.live.batch import RESTART
from hhi_ml.live.emulator import RdtEmulator
from hhi_ml.live.net import Clock
from hhi_ml.live.netft import NetFTSource
from hhi_ml.live.sources import LslSource, UdpJsonSource
from test_sources import FakeInlet

IDENTITY = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]


def test_a_restart_after_a_short_stream_is_a_new_stream():
    tr = rdt.SequenceTracker()
    first = [tr.accept(i, 7 * i) for i in range(1, 501)]
    again = [tr.accept(i, 7 * i) for i in range(1, 601)]  # the sensor rebooted: both counters from 1
    assert first == [1] * 500
    assert sum(s != 0 for s in again) == 600, "every record of the new stream is used"
    assert again[0] == RESTART and again[1:] == [1] * 599
    assert tr.counts["restarts"] == 1 and tr.counts["reordered"] == 0 and tr.counts["lost"] == 0
    assert [e[1:] for e in tr.events] == [("source:restart", "rdt_sequence 500 → 1, ft_sequence 3500 → 7")]
    assert tr.index == 1099  # the time base runs on (from 0): one step at the restart


def test_a_re_requested_stream_and_a_reboot_are_restarts_a_reorder_is_not():
    tr = rdt.SequenceTracker(1000.0)
    for i in range(1, 31):  # 30 records at 1 kHz (kernel stamps in s)
        tr.accept(i, 7 * i, i / 1000)
    # a stream asked for again a second later: rdt_sequence from 1, the sensor's ft_sequence running on
    assert tr.accept(1, 7 * 40, 1.03) == RESTART and tr.accept(2, 7 * 41, 1.031) == 1
    # a reboot: ft back to the start, rdt on
    assert tr.accept(3, 7, 3.0) == RESTART
    # in the new stream a record overtaken by its successor is still late, and its copy a duplicate;
    # so is a copy of a record used a moment ago — but the same number seconds later begins a stream
    steps = [tr.accept(r, 7 * r, t) for r, t in ((5, 3.002), (4, 3.0021), (4, 3.0022), (6, 3.003), (5, 3.0031))]
    assert steps == [2, 0, 0, 1, 0]
    assert tr.counts["restarts"] == 2 and tr.counts["reordered"] == 1 and tr.counts["duplicates"] == 2
    assert tr.counts["lost"] == 1  # record 4, counted when 5 came and then dropped as late
    assert tr.accept(1, 7, 9.0) == RESTART and tr.counts["restarts"] == 3


def test_a_rebooted_emulator_is_a_new_stream_for_the_netft_source():
    w = np.tile(np.arange(6.0), (200, 1))
    with RdtEmulator(w, 1000.0, script={100: ("restart",)}) as emu:
        src = NetFTSource(emu.address, 1000.0, rdt.Calibration(1e6, 1e6), IDENTITY, Clock())
        src.start()
        parts, deadline = [], time.monotonic() + 5
        while sum(map(len, parts)) < 200 and time.monotonic() < deadline:
            select.select([src], [], [], 0.05)
            parts.append(src.read())
        src.close()
    seq = np.concatenate([p.seq for p in parts])
    gap = np.concatenate([p.gap for p in parts])
    t = np.concatenate([p.t_source for p in parts])
    assert len(seq) == 200 and seq[:100].tolist() == list(range(1, 101)) and seq[100:].tolist() == list(range(1, 101))
    assert np.flatnonzero(gap == RESTART).tolist() == [100] and (gap[gap != RESTART] == 0).all()
    assert (np.diff(t) > 0).all()  # the source time never goes back
    assert src.stats["restarts"] == 1 and [e[1] for e in src.events if e[1] != "source:rate"] == ["source:restart"]


def _send_and_read(src, messages, pause_before=()):
    """Send ``messages`` (a pause of 0.15 s before those indexed in ``pause_before``); read them."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for i, m in enumerate(messages):
            if i in pause_before:
                time.sleep(0.15)  # a sender restarting takes longer than a duplicate's milliseconds
            tx.sendto(json.dumps(m).encode(), src.address)
    parts, deadline = [], time.monotonic() + 2
    while src.stats["received"] < len(messages) and time.monotonic() < deadline:  # every datagram taken
        select.select([src], [], [], 0.05)
        parts.append(src.read())
    return parts


def test_one_far_datagram_does_not_blind_the_udp_source():
    src = UdpJsonSource(("127.0.0.1", 0), 100.0, Clock())
    before = [{"t": i / 100, "Fx": 1.0} for i in range(100)]
    later = [{"t": 1.0 + i / 100, "Fx": 2.0} for i in range(206)]
    parts = _send_and_read(src, before + [{"t": 1e9, "Fx": 3.0}] + later)
    src.close()
    gap = np.concatenate([p.gap for p in parts])
    fx = np.concatenate([p.wrench[:, 0] for p in parts])
    t = np.concatenate([p.t_source for p in parts])
    assert (fx == 2.0).sum() == 206, "every later sample is used (before: none of them)"
    assert np.flatnonzero(gap == RESTART).tolist() == [100, 101]  # into the far one, and out of it
    assert src.stats["restarts"] == 2 and src.stats["lost"] == 0 and src.stats["reordered"] == 0
    assert (np.diff(t) > 0).all() and t[-1] < 4  # source time runs on by a period at each restart
    assert [e[2] for e in src.events if e[1] == "source:restart"] == ["t 0.99 → 1e+09 s", "t 1e+09 → 1 s"]


def test_a_udp_sender_counting_again_or_far_ahead_is_a_new_stream():
    src = UdpJsonSource(("127.0.0.1", 0), 100.0, Clock())
    msgs = [{"t": i / 100, "seq": i, "Fx": 1.0} for i in range(1, 41)]  # a short stream
    msgs += [{"t": 0.0, "seq": s, "Fx": 1.0} for s in (1, 2, 4, 3)]  # begun again; 3 arrives late
    msgs += [{"t": 0.0, "seq": 10**12, "Fx": 1.0}]  # far ahead of what 10 ms allow: not 10¹² lost
    parts = _send_and_read(src, msgs, pause_before={40})
    src.close()
    seq = np.concatenate([p.seq for p in parts]).tolist()
    gap = np.concatenate([p.gap for p in parts]).tolist()
    assert seq == list(range(1, 41)) + [1, 2, 4, 10**12]
    assert gap[40:] == [RESTART, 0, 1, RESTART]
    assert src.stats["restarts"] == 2 and src.stats["lost"] == 1 and src.stats["reordered"] == 1


def test_an_lsl_stream_whose_stamps_begin_again_is_a_new_stream():
    rows = [[1.0] * 6] * 3
    inlet = FakeInlet([(rows, [50.00, 50.01, 50.02]), (rows, [3.00, 3.01, 3.02]), ([rows[0]], [3.015])])
    src = LslSource(inlet, IDENTITY, IDENTITY, 100.0)
    a, b, c = src.read(), src.read(), src.read()
    assert len(a) == len(b) == 3 and len(c) == 0  # the last: late by half a period, dropped
    assert b.gap.tolist() == [RESTART, 0, 0] and src.stats["restarts"] == 1 and src.stats["reordered"] == 1
    assert (np.diff(np.concatenate([a.t_source, b.t_source])) > 0).all()


def test_a_stream_restarting_on_every_sample_reports_five_a_second_and_counts_all():
    from hhi_ml.live.sequence import StreamTracker

    tr = StreamTracker(128.0, counted=False)  # stamps of 1/128 s: exact in binary
    steps = [tr.accept(1 if i == 0 else 10_000, i / 128) for i in range(320)]  # t in ms taken for s: 2.5 s
    assert steps[1:] == [RESTART] * 319 and tr.counts["restarts"] == 319
    assert [e[0] * 128 for e in tr.events] == [1, 2, 3, 4, 5, 129, 130, 131, 132, 133, 257, 258, 259, 260, 261]
    assert tr.events[5][2] == "step 10000 (and 123 more unreported since 1.0 s ago)"
