"""The rosbag reader on small ROS 2 and ROS 1 bags written here with rosbags."""

from __future__ import annotations

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.importers.rosbag import READER, fill_dropped
from hhi_ml.sim.raw_files import POSE_TOPIC, WRENCH_TOPIC, write_bag

BASE_NS = 1_566_000_000 * 10**9


def small_bag(path, *, wrench_hz=100.0, pose_hz=50.0, seconds=2.0, drop=(20, 21, 22), wrench_late_s=0.004,
              pose_seconds=None):
    tw = np.arange(0, seconds, 1 / wrench_hz)
    tp = np.arange(0, seconds if pose_seconds is None else pose_seconds, 1 / pose_hz)
    keep = np.ones(tp.size, bool)
    keep[list(drop)] = False
    wrench = np.column_stack([np.sin(tw), np.cos(tw), tw, 0.1 * tw, -0.1 * tw, 0.01 + 0 * tw])
    position = np.column_stack([tp, 0.5 * tp, 1.0 + 0 * tp])[keep]
    quat = np.column_stack([0 * tp, 0 * tp, np.sin(tp / 4), np.cos(tp / 4)])[keep]
    write_bag(path, wrench_ns=BASE_NS + np.rint((tw + wrench_late_s) * 1e9).astype(np.int64), wrench=wrench,
              pose_ns=BASE_NS + np.rint(tp[keep] * 1e9).astype(np.int64), position=position, quaternion=quat)
    return tw, wrench, tp, keep


def test_a_ros2_bag_gives_one_block_with_dropped_frames_as_nan(tmp_path):
    tw, wrench, tp, keep = small_bag(tmp_path / "P04_block3")
    [block] = READER.read(tmp_path / "P04_block3", {})
    assert (block.participant, block.block, block.up_axis) == ("P04", 3, "z")
    np.testing.assert_allclose(block.wrench, wrench, atol=1e-12)
    np.testing.assert_allclose(block.wrench_time, tw + 0.004, atol=1e-8)  # from the earliest stamp (a pose)
    np.testing.assert_allclose(block.pose_time, tp, atol=1e-8)  # the dropped stamps filled in on the 50 Hz grid
    assert np.isnan(block.position[~keep]).all() and np.isfinite(block.position[keep]).all()
    np.testing.assert_allclose(block.position[keep][:, 0], tp[keep], atol=1e-12)
    assert block.pose_rate_hz == pytest.approx(50.0) and block.wrench_rate_hz == pytest.approx(100.0)
    assert "3 dropped frames as NaN" in block.notes[0]
    assert block.lag_s == pytest.approx(-0.004, abs=1e-9)  # one clock: the first wrench came 4 ms after the first pose
    [separate] = READER.read(tmp_path / "P04_block3", {"clock": "separate", "follower_pose_topic": POSE_TOPIC})
    assert separate.lag_s is None
    # a follower's topic is read onto the handle's pose stamps (here: the same topic)
    np.testing.assert_allclose(separate.follower_position, block.position, atol=1e-9)


def test_fast_decoding_matches_the_rosbags_deserialiser(tmp_path):
    from rosbags.highlevel import AnyReader

    small_bag(tmp_path / "bag")
    [block] = READER.read(tmp_path / "bag", {})
    with AnyReader([tmp_path / "bag"]) as reader:
        rows = []
        for conn, _, raw in reader.messages([c for c in reader.connections if c.topic == POSE_TOPIC]):
            msg = reader.deserialize(raw, conn.msgtype)
            p, q = msg.pose.position, msg.pose.orientation
            rows.append([p.x, p.y, p.z, q.x, q.y, q.z, q.w])
    kept = np.isfinite(block.position[:, 0])
    np.testing.assert_array_equal(np.column_stack([block.position, block.orientation])[kept], np.array(rows))


def test_a_bag_without_the_topic_names_it_and_lists_what_is_there(tmp_path):
    small_bag(tmp_path / "bag")
    with pytest.raises(HhiError, match=rf"bag: no topic '/netft/data' \(importer.wrench_topic\); expected a "
                                       rf"WrenchStamped topic; the bag has: {WRENCH_TOPIC} \(geometry_msgs/msg/WrenchStamped\), "
                                       rf"{POSE_TOPIC} \(geometry_msgs/msg/PoseStamped\)"):
        READER.read(tmp_path / "bag", {"wrench_topic": "/netft/data"})
    with pytest.raises(HhiError, match=rf"topic '{WRENCH_TOPIC}' is geometry_msgs/msg/WrenchStamped; expected "
                                       "geometry_msgs/msg/PoseStamped"):
        READER.read(tmp_path / "bag", {"pose_topic": WRENCH_TOPIC})


def test_receive_times_and_backwards_stamps(tmp_path):
    small_bag(tmp_path / "bag", wrench_late_s=0.0)
    [block] = READER.read(tmp_path / "bag", {"time": "receive"})
    assert block.wrench_time[0] == 0.0  # received 0.2 ms after its stamp, the first pose 1 ms after
    tw = np.arange(0, 1, 0.01)
    stamps = BASE_NS + np.rint(tw * 1e9).astype(np.int64)
    stamps[50] = stamps[10]  # the bag keeps receive order: message 11 repeats message 10's stamp
    write_bag(tmp_path / "late", wrench_ns=stamps, wrench=np.zeros((tw.size, 6)), pose_ns=stamps,
              position=np.zeros((tw.size, 3)), quaternion=np.tile([0, 0, 0, 1.0], (tw.size, 1)))
    # a repeated stamp is a coarse clock's, read (stamps going back: tests/importers/test_repeated_stamps.py)
    [late] = READER.read(tmp_path / "late", {})
    assert late.wrench_time[11] == late.wrench_time[10] and len(late.wrench_time) == tw.size
    with pytest.raises(HhiError, match="importer.time='sometimes': expected header or receive"):
        READER.read(tmp_path / "late", {"time": "sometimes"})


def _tf_bag(path, frames=("world_to_leader", "handle")):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    msgs = []
    for k in range(60):
        ns = BASE_NS + k * 10_000_000
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        transforms = [T["geometry_msgs/msg/TransformStamped"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="world"), child_frame_id=name,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=0.01 * k * (i + 1), y=0.0, z=1.0),
                rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
            for i, name in enumerate(frames)]
        wrench = T["geometry_msgs/msg/WrenchStamped"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="ft"),
            wrench=T["geometry_msgs/msg/Wrench"](force=T["geometry_msgs/msg/Vector3"](x=1.0, y=2.0, z=3.0),
                                                 torque=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)))
        msgs.append((ns, T["tf2_msgs/msg/TFMessage"](transforms=transforms), wrench))
    with Writer(path, version=9) as writer:
        tf = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)
        ft = writer.add_connection(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", typestore=store)
        for ns, tfm, w in msgs:
            writer.write(tf, ns, store.serialize_cdr(tfm, "tf2_msgs/msg/TFMessage"))
            writer.write(ft, ns, store.serialize_cdr(w, "geometry_msgs/msg/WrenchStamped"))


def test_pose_from_a_tf_frame(tmp_path):
    _tf_bag(tmp_path / "tf")
    [block] = READER.read(tmp_path / "tf", {"pose_topic": "/tf", "pose_frame": "handle"})
    np.testing.assert_allclose(block.position[:, 0], 0.02 * np.arange(60))
    with pytest.raises(HhiError, match=r"'/tf' is a TF topic; name the handle's frame with importer.pose_frame"):
        READER.read(tmp_path / "tf", {"pose_topic": "/tf"})
    with pytest.raises(HhiError, match=r"no messages for frame 'wand' \(frames there: handle, world_to_leader\)"):
        READER.read(tmp_path / "tf", {"pose_topic": "/tf", "pose_frame": "wand"})


def test_a_ros1_bag(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    T = store.types
    path = tmp_path / "P02_block1.bag"
    with Writer(path) as writer:
        ft = writer.add_connection(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", typestore=store)
        mo = writer.add_connection(POSE_TOPIC, "geometry_msgs/msg/PoseStamped", typestore=store)
        for k in range(50):
            ns = BASE_NS + k * 20_000_000
            header = T["std_msgs/msg/Header"](seq=k, stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                              frame_id="a_long_frame_name")
            V = T["geometry_msgs/msg/Vector3"]
            w = T["geometry_msgs/msg/WrenchStamped"](header=header, wrench=T["geometry_msgs/msg/Wrench"](
                force=V(x=float(k), y=0.0, z=0.0), torque=V(x=0.0, y=0.0, z=-1.0)))
            p = T["geometry_msgs/msg/PoseStamped"](header=header, pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=1.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
            writer.write(ft, ns, store.serialize_ros1(w, "geometry_msgs/msg/WrenchStamped"))
            writer.write(mo, ns, store.serialize_ros1(p, "geometry_msgs/msg/PoseStamped"))
    [block] = READER.read(tmp_path, {})
    assert (block.participant, block.block) == ("P02", 1)
    np.testing.assert_allclose(block.wrench[:, 0], np.arange(50))
    np.testing.assert_allclose(block.wrench[:, 5], -1.0)
    np.testing.assert_allclose(block.position[:, 0], 0.1 * np.arange(50))
    np.testing.assert_allclose(block.pose_time, 0.02 * np.arange(50), atol=1e-9)


def test_a_bag_with_an_empty_pose_stream(tmp_path):
    small_bag(tmp_path / "P01_block1", pose_seconds=0.0, drop=())
    with pytest.raises(HhiError, match=rf"P01_block1: topic '{POSE_TOPIC}' has no messages; expected the block's recording"):
        READER.read(tmp_path / "P01_block1", {})


def test_not_a_bag(tmp_path):
    with pytest.raises(HhiError, match="no ROS bags; expected a .bag file or ROS 2 bag folders"):
        READER.read(tmp_path, {})
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 99}\n")
    with pytest.raises(HhiError, match=r"broken: not a readable ROS bag"):
        READER.read(tmp_path / "broken", {})


def test_fill_dropped_restores_the_nominal_grid():
    t = np.array([0.0, 0.1, 0.2, 0.5, 0.6])
    rows = np.arange(5.0)[:, None]
    tt, rr, rate = fill_dropped(t, rows)
    np.testing.assert_allclose(tt, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert np.isnan(rr[[3, 4], 0]).all() and rate == pytest.approx(10.0)
