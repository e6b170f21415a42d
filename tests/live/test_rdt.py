"""The Net F/T RDT protocol against hand-packed bytes (big-endian, as the ATI manual gives them)."""

from __future__ import annotations

import struct

import pytest

from hhi_ml.errors import HhiError
from hhi_ml.live import rdt
from hhi_ml.live.batch import RESTART


def test_request_bytes_are_the_manuals():
    assert rdt.request(rdt.CMD_START_REALTIME, 0) == bytes.fromhex("1234 0002 00000000")
    assert rdt.request(rdt.CMD_STOP) == bytes.fromhex("1234 0000 00000000")
    assert rdt.parse_request(bytes.fromhex("1234 0002 00000000")) == (2, 0)
    assert rdt.parse_request(bytes.fromhex("4321 0002 00000000")) is None  # wrong header
    assert rdt.parse_request(b"\x12\x34\x00\x02") is None


def test_record_parsing_and_wrong_sizes():
    data = struct.pack(">III6i", 7, 700, 0x80010000, 1_000_000, -2_000_000, 3, -4, 5, 2**31 - 1)
    assert len(data) == 36
    assert rdt.parse_record(data) == (7, 700, 0x80010000, (1_000_000, -2_000_000, 3, -4, 5, 2**31 - 1))
    assert rdt.parse_record(data[:35]) is None and rdt.parse_record(data + b"\x00") is None
    # the emulator's packing is the same bytes; counts saturate at int32
    assert rdt.record(7, 700, 0x80010000, [1e6, -2e6, 3, -4, 5, 1e12]) == data


def test_signed_32_bit_steps_wrap():
    assert rdt.seq_step(0, 0xFFFFFFFF) == 1
    assert rdt.seq_step(2, 0xFFFFFFFE) == 4
    assert rdt.seq_step(0xFFFFFFFF, 0) == -1
    assert rdt.seq_step(5, 5) == 0


def test_tracker_counts_lost_duplicate_reordered_and_restart():
    tr = rdt.SequenceTracker()
    seq = [(0xFFFFFFFE, 10), (0xFFFFFFFF, 17), (0, 24),  # wraps; ft advances by 7 (1 kHz of a 7 kHz box)
           (0, 24),  # a duplicate
           (3, 45),  # two records lost
           (2, 38),  # late: reordered
           (4, 52),
           (1, 59)]  # three behind: reordered, not a restart
    assert [tr.accept(r, f) for r, f in seq] == [1, 1, 1, 0, 3, 0, 1, 0]
    assert {k: tr.counts[k] for k in ("received", "lost", "duplicates", "reordered", "restarts")} == \
        {"received": 8, "lost": 2, "duplicates": 1, "reordered": 2, "restarts": 0}
    assert tr.index == 6  # unwrapped position of the last record used: the time base
    restarted = rdt.SequenceTracker()
    restarted.accept(100_000, 5)
    assert restarted.accept(1, 12) == RESTART and restarted.counts["restarts"] == 1  # far behind: it began again
    assert restarted.accept(2, 19) == 1 and restarted.index == 2


def test_status_classes():
    assert rdt.classify_status(0) == "healthy"
    assert rdt.classify_status(0x80010000) == "warning"
    assert rdt.classify_status(0x80020000) == "fault" and rdt.classify_status(1) == "fault"


def test_calinfo_round_trip_and_errors():
    answer = struct.pack(">HBBII6H", 0x1234, 2, 3, 1_000_000, 1_000, 1, 1, 1, 1, 1, 1)
    cal = rdt.parse_calinfo(answer, "test")
    assert (cal.counts_per_force, cal.counts_per_torque, cal.force_units, cal.torque_units) == (1e6, 1e3, "N", "N-m")
    assert rdt.calinfo_response(cal) == answer
    assert rdt.calinfo_request() == b"\x01" + b"\x00" * 19
    with pytest.raises(HhiError, match="24"):
        rdt.parse_calinfo(answer[:20], "test")
    pounds = rdt.parse_calinfo(struct.pack(">HBBII6H", 0x1234, 1, 1, 1, 1, *[1] * 6), "sensor")
    with pytest.raises(HhiError, match="lbf"):
        pounds.check_units("sensor")


def test_calibration_page():
    page = "<netftapi2><cfgcpf>1000000</cfgcpf><cfgcpt>1000</cfgcpt><scfgfu>N</scfgfu><scfgtu>Nm</scfgtu></netftapi2>"
    cal = rdt.parse_calibration_xml(page, "page").check_units("page")
    assert cal.scale().tolist() == [1e6] * 3 + [1e3] * 3
    with pytest.raises(HhiError, match="cfgcpf"):
        rdt.parse_calibration_xml("<netftapi2></netftapi2>", "page")
