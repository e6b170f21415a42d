"""Quantised host clocks (issue 19, item 9): repeated stamps are read and fitted through, by the
DAQ, Motive and bag readers alike; stamps going back are still refused, naming file and line."""

from __future__ import annotations

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.importers.daq import read_daq_log
from hhi_ml.importers.motive import read_motive_csv
from hhi_ml.importers.motive_daq import READER as MOTIVE_DAQ
from hhi_ml.importers.options import pipeline_options
from hhi_ml.importers.pipeline import process_block
from hhi_ml.importers.rosbag import READER as ROSBAG
from hhi_ml.importers.timebase import fit_clock
from hhi_ml.sim.raw_files import POSE_TOPIC, WRENCH_TOPIC, write_bag, write_cal
from test_motive import MOTIVE2, write
from test_motive_day import HANDLE, motive_text

TICK = 1 / 64  # a Windows host clock: 15.625 ms
BASE_NS = 1_566_000_000 * 10**9


def _coarse(true: np.ndarray) -> np.ndarray:
    """What a 64 Hz clock reads at ``true``: the time of its last tick."""
    return np.floor(true / TICK) * TICK


def _daq_log(path, true: np.ndarray) -> None:
    rows = "\n".join(f"{t:.6f}\t0.1\t0.2\t0.3\t0.4\t0.5\t0.6" for t in _coarse(true))
    names = "\t".join(["Time (s)"] + [f"ai{i}" for i in range(6)])
    path.write_text(f"# LabVIEW DAQ log\n# Sample rate: 1000 Hz\n# {names}\n{rows}\n")


def test_a_1khz_daq_log_on_a_64hz_clock_is_read_and_its_clock_fitted_within_a_fraction_of_a_sample(tmp_path):
    true = 517.0031 + np.arange(20000) / 1000.0  # 20 s of a 1 kHz DAQ; each stamp repeats ~16 times
    _daq_log(tmp_path / "P01_block1", true)
    log = read_daq_log(tmp_path / "P01_block1")  # refused before: "time 0 s repeats 0 s"
    assert np.mean(np.diff(log.time) == 0) > 0.9
    clock = fit_clock(log.time, "log")
    error = clock.times - (true - _coarse(true)[0])  # the log's time counts from its first stamp
    assert np.max(np.abs(error)) < 0.25e-3, f"worst {np.max(np.abs(error)) * 1e3:.3f} ms"
    assert clock.rate_hz == pytest.approx(1000.0, rel=1e-5) and clock.tick_s == pytest.approx(TICK)
    assert clock.describe()["tick_ms"] == 15.625 and not clock.gaps


def test_a_recording_day_with_a_coarse_daq_clock_imports(tmp_path):
    day = tmp_path / "day"
    day.mkdir()
    (day / "P06_block1.csv").write_text(motive_text("P06_block1", 300))
    _daq_log(day / "P06_block1_forces", 40.0 + np.arange(3000) / 1000.0)
    write_cal(day / "FT100.cal", "FT100", np.diag([10.0, 10.0, 20.0, 0.5, 0.5, 0.5]))
    [block] = MOTIVE_DAQ.read(day, HANDLE)
    _, report = process_block(block, pipeline_options({}), "P06")
    wrench = report["clock"]["wrench"]
    assert wrench["rate_hz"] == pytest.approx(1000.0, rel=1e-4) and wrench["tick_ms"] == 15.625
    assert "gaps" not in wrench


def test_a_repeated_motive_time_is_read_but_going_back_is_refused(tmp_path):
    take = read_motive_csv(write(tmp_path, MOTIVE2.replace("2,0.020000,", "2,0.010000,")), ["handle"])
    assert take.time.tolist() == [0.0, 0.01, 0.01, 0.03]
    with pytest.raises(HhiError, match=r"P03_block2.csv: line 10: Time 0.005 s goes back from 0.01 s"):
        read_motive_csv(write(tmp_path, MOTIVE2.replace("2,0.020000,", "2,0.005000,")), ["handle"])


def _pose(n):
    t = np.arange(n) / 50.0
    return BASE_NS + np.rint(t * 1e9).astype(np.int64), np.column_stack([t, 0 * t, 1 + 0 * t]), \
        np.tile([0, 0, 0, 1.0], (n, 1))


def test_a_bag_whose_wrench_driver_stamps_by_a_coarse_clock_is_read_and_fitted(tmp_path):
    true = np.arange(300) / 100.0
    pose_ns, position, quat = _pose(150)
    write_bag(tmp_path / "P01_block1", wrench_ns=BASE_NS + np.rint(_coarse(true) * 1e9).astype(np.int64),
              wrench=np.zeros((300, 6)), pose_ns=pose_ns, position=position, quaternion=quat)
    [block] = ROSBAG.read(tmp_path / "P01_block1", {})  # refused before: "header stamp … repeats"
    assert np.any(np.diff(block.wrench_time) == 0)
    clock = fit_clock(block.wrench_time, "bag")
    assert clock.rate_hz == pytest.approx(100.0, rel=1e-3)
    assert np.max(np.abs(clock.times - true)) < 0.25 / 100.0


def _bag_out_of_order(path, wrench_ns, pose_ns, position) -> None:
    """A ROS 2 bag whose messages are received in order, whatever their header stamps say."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types

    def header(ns: int, frame: str):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id=frame)

    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    force = T["geometry_msgs/msg/Wrench"](force=zero, torque=zero)
    still = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    with Writer(path, version=9) as writer:
        wrench = writer.add_connection(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", typestore=store)
        pose = writer.add_connection(POSE_TOPIC, "geometry_msgs/msg/PoseStamped", typestore=store)
        for k, ns in enumerate(wrench_ns):
            msg = T["geometry_msgs/msg/WrenchStamped"](header=header(int(ns), "ft"), wrench=force)
            writer.write(wrench, BASE_NS + k * 10_000_000, store.serialize_cdr(msg, msg.__msgtype__))
        for ns, x in zip(pose_ns, position[:, 0]):
            where = T["geometry_msgs/msg/Point"](x=float(x), y=0.0, z=1.0)
            msg = T["geometry_msgs/msg/PoseStamped"](header=header(int(ns), "w"),
                                                     pose=T["geometry_msgs/msg/Pose"](position=where, orientation=still))
            writer.write(pose, int(ns) + 1_000_000, store.serialize_cdr(msg, msg.__msgtype__))


def test_a_bag_header_stamp_going_back_is_refused_naming_the_message(tmp_path):
    stamps = BASE_NS + np.arange(40) * 10_000_000
    stamps[20] -= 50_000_000  # the driver's clock stepped back 50 ms
    pose_ns, position, _ = _pose(20)
    _bag_out_of_order(tmp_path / "back", stamps, pose_ns, position)
    with pytest.raises(HhiError, match=rf"back: topic '{WRENCH_TOPIC}': message 20: header stamp 1566000000.150000 s "
                                       r"goes back from 1566000000.190000 s; expected header stamps never going back"):
        ROSBAG.read(tmp_path / "back", {})
