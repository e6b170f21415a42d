"""``format=rosbag``: ROS 1 (``.bag``) or ROS 2 (a bag folder with ``metadata.yaml``) recordings.

Read with the ``rosbags`` package (no ROS install). A bag holds one block: a
``geometry_msgs/WrenchStamped`` topic (the handle's force/torque sensor) and the handle's pose as
a ``geometry_msgs/PoseStamped`` (or ``TransformStamped``) topic, or as a frame of a
``tf2_msgs/TFMessage`` topic (``/tf``, with ``pose_frame``); the follower's trunk, if named, likewise
(``follower_pose_topic``, ``follower_pose_frame``) into the optional follower columns. Topic names come from
``conf/importer/rosbag.yaml``. Time is the messages' header stamps (``time: receive`` uses the
bag's receive times instead), both topics on one clock, from the earliest message: that clock
gives the lag between the streams (``clock: shared``), unless their stamps come from different
hosts (``clock: separate``; then set ``pipeline.align.method=xcorr`` to find it from the
alignment bumps). The world is z-up (REP 103). A motion-capture driver publishes nothing for an occluded frame: the gaps in the
pose stamps become NaN rows on the pose's own nominal rate; the wrench's dropped messages are
found the same way by the pipeline's clock fit. Stamps may repeat (a coarse clock) but not go back.

``input`` is a bag or a folder of bags, one block each: block numbers from ``block<N>`` in the
names, else the name order; the folder's ``session.yaml`` applies as for ``motive_daq``.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.importers.base import WRENCH_CHANNELS, RawBlock, options_get
from hhi_ml.importers.frames import resample_pose
from hhi_ml.importers.naming import block_from_name, participant_from_name
from hhi_ml.importers.session import SESSION_FILE, Session, apply_session, load_session
from hhi_ml.importers.timebase import check_stamps, nominal_period, sample_index

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped", "tf2_msgs/msg/TFMessage")


def is_bag(path: Path) -> bool:
    return (path.is_file() and path.suffix == ".bag") or (path.is_dir() and (path / "metadata.yaml").is_file())


def _stamp(header) -> int:
    """ns: integer, as float seconds since 1970 keep only ~0.2 µs (and we subtract the start first)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _topic(reader, bag: Path, topic: str, types: tuple[str, ...], option: str):
    have = reader.topics
    if topic not in have:
        listed = ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(have.items())) or "none"
        raise HhiError(f"{bag}: no topic {topic!r} (importer.{option}); expected a {' or '.join(t.split('/')[-1] for t in types)} "
                       f"topic; the bag has: {listed}")
    msgtype = have[topic].msgtype
    if msgtype not in types:
        raise HhiError(f"{bag}: topic {topic!r} is {msgtype}; expected {' or '.join(types)} (importer.{option})")
    return [c for c in reader.connections if c.topic == topic], msgtype


def _read_topic(reader, bag: Path, topic: str, types, option: str, frame: str | None, use_header: bool):
    """(times ns, rows) of a topic: rows (n, 6) for a wrench, (n, 7) x y z qx qy qz qw for a pose."""
    connections, msgtype = _topic(reader, bag, topic, types, option)
    if msgtype.endswith("TFMessage") and not frame:
        body, key = ("the follower's", "follower_pose_frame") if option.startswith("follower") else ("the handle's", "pose_frame")
        raise HhiError(f"{bag}: topic {topic!r} is a TF topic; name {body} frame with importer.{key}=<child frame>")
    times, rows, frames_seen = [], [], set()
    width = {WRENCH_TYPE: 6, POSE_TYPES[0]: 7}.get(msgtype)
    try:
        for connection, receive_ns, raw in reader.messages(connections=connections):
            if width and (not reader.is2 or raw[:2] == b"\x00\x01"):
                times.append(_raw_stamp(raw, reader.is2) if use_header else int(receive_ns))
                rows.append(struct.unpack_from(f"<{width}d", raw, len(raw) - 8 * width))
                continue
            msg = reader.deserialize(raw, connection.msgtype)
            items = msg.transforms if msgtype.endswith("TFMessage") else [msg]
            for item in items:
                if frame is not None and msgtype.endswith(("TFMessage", "TransformStamped")):
                    child = item.child_frame_id.lstrip("/")
                    frames_seen.add(child)
                    if child != frame.lstrip("/"):
                        continue
                times.append(_stamp(item.header) if use_header else int(receive_ns))
                rows.append(_values(item, msgtype))
    except HhiError:
        raise
    except Exception as exc:  # rosbags raises its own error types for a corrupt bag
        raise HhiError(f"{bag}: topic {topic!r}: cannot read its messages ({type(exc).__name__}: {exc})") from None
    if not times:
        extra = f" (frames there: {', '.join(sorted(frames_seen)) or 'none'})" if frame and frames_seen else ""
        raise HhiError(f"{bag}: topic {topic!r} has no messages{' for frame ' + repr(frame) if frame else ''}{extra}; "
                       "expected the block's recording")
    t = np.asarray(times, dtype=np.int64)  # ns
    # a repeated stamp (a driver on a coarse clock) is accepted: the pipeline's clock fit times it
    check_stamps(t * 1e-9, f"{bag}: topic {topic!r}", np.arange(t.size), name="header stamp" if use_header
                 else "receive time", item="message",
                 hint=" (importer.time=receive uses the bag's receive times)" if use_header else "")
    return t, np.asarray(rows, dtype=float)


def _raw_stamp(raw: bytes, is2: bool) -> int:
    """The header stamp of a serialised WrenchStamped / PoseStamped without deserialising it.

    Both start with the header's stamp at byte 4 (after the CDR encapsulation in ROS 2, after
    ``seq`` in ROS 1) and end with their float64 fields (6 for a wrench, 7 for a pose): reading
    those directly is ~50× faster than building message objects (checked against rosbags'
    deserialiser in the tests); other types and big-endian CDR go through the deserialiser.
    """
    sec, nanosec = struct.unpack_from("<iI" if is2 else "<II", raw, 4)
    return sec * 1_000_000_000 + nanosec


def _values(msg, msgtype: str) -> list[float]:
    if msgtype == WRENCH_TYPE:
        f, m = msg.wrench.force, msg.wrench.torque
        return [f.x, f.y, f.z, m.x, m.y, m.z]
    if msgtype.endswith("PoseStamped"):
        p, q = msg.pose.position, msg.pose.orientation
    else:
        p, q = msg.transform.translation, msg.transform.rotation
    return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]


def fill_dropped(time: np.ndarray, rows: np.ndarray, gap_factor: float = 1.5) -> tuple[np.ndarray, np.ndarray, float]:
    """NaN rows where messages are missing, on the stream's nominal period; (time, rows, rate_hz).

    Gaps are found by :func:`~hhi_ml.importers.timebase.sample_index` (a step longer than
    ``gap_factor`` periods beyond the stamps' own jitter); a missing message's time lies
    between its neighbours'.
    """
    if len(time) < 3:
        return time, rows, float("nan")
    index = sample_index(time, gap_factor)
    rate = 1.0 / nominal_period(time, index)
    if index[-1] == len(time) - 1:
        return time, rows, rate
    every = np.arange(index[-1] + 1)
    out = np.full((every.size, rows.shape[1]), np.nan)
    out[index] = rows
    return np.interp(every, index, time), out, rate


def read_bag(bag: Path, number: int, session: Session, options: Mapping[str, Any]) -> RawBlock:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    mode = str(options_get(options, "time", "header"))
    if mode not in ("header", "receive"):
        raise HhiError(f"importer.time={mode!r}: expected header or receive")
    clock = str(options_get(options, "clock", "shared"))
    if clock not in ("shared", "separate"):
        raise HhiError(f"importer.clock={clock!r}: expected shared or separate")
    use_header = mode == "header"
    wrench_topic = str(options_get(options, "wrench_topic", "/ft_sensor/wrench"))
    pose_topic = str(options_get(options, "pose_topic", "/mocap/handle/pose"))
    frame = options_get(options, "pose_frame")
    follower_topic = options_get(options, "follower_pose_topic")
    follower_frame = options_get(options, "follower_pose_frame")
    try:
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:
        raise HhiError(f"{bag}: not a readable ROS bag ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
    try:
        wt, wrench = _read_topic(reader, bag, wrench_topic, (WRENCH_TYPE,), "wrench_topic", None, use_header)
        pt, pose = _read_topic(reader, bag, pose_topic, POSE_TYPES, "pose_topic", frame, use_header)
        follower = None
        if follower_topic:
            ft, follower = _read_topic(reader, bag, str(follower_topic), POSE_TYPES, "follower_pose_topic",
                                       follower_frame, use_header)
            # on the handle's pose stamps: orientation by slerp, dropouts beyond the max gap left NaN
            max_gap_ns = float(options_get(options, "follower_max_gap_s", 0.2)) * 1e9
            follower = resample_pose(ft - pt[0], follower, pt - pt[0], max_gap_ns)
    finally:
        reader.close()
    origin = min(wt[0], pt[0])
    wt, pt = (wt - origin) * 1e-9, (pt - origin) * 1e-9
    both = pose if follower is None else np.hstack([pose, follower])
    pt, both, pose_rate = fill_dropped(pt, both)
    pose, follower = both[:, :7], (None if follower is None else both[:, 7:])
    # the wrench's dropped messages are found (and made NaN) by the pipeline's clock fit; counted here
    w_index = sample_index(wt)
    wrench_rate = 1.0 / nominal_period(wt, w_index) if len(wt) > 2 else None
    w_dropped = int(w_index[-1] + 1 - len(wt))
    bs = session.block(number)
    dropped = int(np.isnan(pose[:, 0]).sum())
    block = RawBlock(
        participant=session.participant_of(number) or participant_from_name(bag.name)
        or participant_from_name(bag.parent.name),
        block=number, source=[str(bag)], wrench_time=wt, wrench=wrench, channels=WRENCH_CHANNELS,
        pose_time=pt, position=pose[:, :3], orientation=pose[:, 3:], up_axis="z",
        wrench_rate_hz=wrench_rate, pose_rate_hz=pose_rate if np.isfinite(pose_rate) else None,
        notes=[f"block {number}: bag {bag.name}: {len(wt)} wrench messages on {wrench_topic} (≈{wrench_rate or 0:.1f} Hz, "
               f"{w_dropped} dropped), "
               f"{len(pt) - dropped} poses on {pose_topic}{' frame ' + str(frame) if frame else ''} "
               f"(≈{pose_rate:.1f} Hz, {dropped} dropped frames as NaN), {mode} stamps"],
    )
    if follower is not None:
        block.follower_position, block.follower_orientation = follower[:, :3], follower[:, 3:]
    if clock == "shared":
        # The pipeline counts each stream from its own first sample; on one ROS clock the lag
        # between them is known: an event at stamp S is at force time S − w0, motion time S − p0.
        block.lag_s = float(pt[0] - wt[0])
        block.notes.append(f"block {number}: lag {block.lag_s:+.4f} s from the shared ROS clock (first pose − first "
                           "wrench stamp); importer.clock=separate to find it from the alignment bumps instead")
    apply_session(block, bs)
    return block


class RosbagReader:
    """The ``rosbag`` format (see the module docstring)."""

    def read(self, input: Path, options: Mapping[str, Any]) -> list[RawBlock]:
        path = Path(input)
        if not path.exists():
            raise HhiError(f"{path}: no such bag or folder")
        if is_bag(path):
            bags, folder = [path], path.parent
        else:
            folder = path
            bags = sorted(p for p in path.iterdir() if is_bag(p) and not p.name.startswith("."))
            if not bags:
                raise HhiError(f"{path}: no ROS bags; expected a .bag file or ROS 2 bag folders (with metadata.yaml)")
        session = load_session(folder)
        named = {bs.bag: n for n, bs in session.blocks.items() if bs.bag}
        blocks, voids = [], []
        for index, bag in enumerate(bags, start=1):
            number = named.get(bag.name) or block_from_name(bag.name) or index
            if session.block(number).void:
                voids.append(f"block {number} ({bag.name}) void in {SESSION_FILE}, not imported")
                continue
            blocks.append(read_bag(bag, number, session, options))
        if blocks and voids:
            blocks[0].notes.extend(voids)
        missing = [name for name in named if not (folder / name).exists()]
        if missing:
            raise HhiError(f"{folder / SESSION_FILE}: bag {missing[0]!r} not found in {folder}")
        if not blocks:
            raise HhiError(f"{path}: every block is void in {SESSION_FILE}; nothing to import")
        return blocks


READER = RosbagReader()
