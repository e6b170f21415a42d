"""A recorded session as a ROS 2 bag (``rosbags``; no ROS installation needed).

``/wrench`` carries every input sample as ``geometry_msgs/msg/WrenchStamped`` (frame
``ft_sensor``, the training frame: y up, z forward), ``/cmd_vel`` every sent command as
``geometry_msgs/msg/TwistStamped`` (frame ``base_link``: linear.x = v, angular.z = ω). Stamps
are the host's wall clock at receipt (wrench) and at sending (twist): the session's monotonic
times plus the clock offset recorded in ``session.json``. The bag is written into a temporary
directory beside the session and renamed to ``rosbag/`` once complete.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from hhi_ml.live.batch import CHANNELS

TOPICS = {"/wrench": "geometry_msgs/msg/WrenchStamped", "/cmd_vel": "geometry_msgs/msg/TwistStamped"}


def _stamp(types, seconds: float):
    ns = int(round(seconds * 1e9))
    return types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), ns


def write_rosbag(directory: Path, clock_offset_s: float, name: str = "rosbag") -> Path:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    Header, Vector3 = T["std_msgs/msg/Header"], T["geometry_msgs/msg/Vector3"]
    target, tmp = directory / name, directory / f".{name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    inputs = pq.read_table(directory / "inputs.parquet").to_pandas()
    commands = pq.read_table(directory / "commands.parquet").to_pandas()
    commands = commands[commands["kind"] != "skipped"]
    with Writer(tmp, version=9) as writer:
        wrench = writer.add_connection("/wrench", TOPICS["/wrench"], typestore=store)
        twist = writer.add_connection("/cmd_vel", TOPICS["/cmd_vel"], typestore=store)
        values = np.nan_to_num(inputs[list(CHANNELS)].to_numpy(np.float64))
        for t, row in zip(inputs["t_recv"].to_numpy() + clock_offset_s, values):
            stamp, ns = _stamp(T, t)
            msg = T[TOPICS["/wrench"]](
                header=Header(stamp=stamp, frame_id="ft_sensor"),
                wrench=T["geometry_msgs/msg/Wrench"](force=Vector3(x=row[0], y=row[1], z=row[2]),
                                                     torque=Vector3(x=row[3], y=row[4], z=row[5])))
            writer.write(wrench, ns, store.serialize_cdr(msg, TOPICS["/wrench"]))
        for t, v, w in zip(commands["t"].to_numpy() + clock_offset_s, commands["v"].to_numpy(),
                           commands["omega"].to_numpy()):
            stamp, ns = _stamp(T, t)
            msg = T[TOPICS["/cmd_vel"]](
                header=Header(stamp=stamp, frame_id="base_link"),
                twist=T["geometry_msgs/msg/Twist"](linear=Vector3(x=float(v), y=0.0, z=0.0),
                                                   angular=Vector3(x=0.0, y=0.0, z=float(w))))
            writer.write(twist, ns, store.serialize_cdr(msg, TOPICS["/cmd_vel"]))
    shutil.rmtree(target, ignore_errors=True)
    tmp.rename(target)
    return target
