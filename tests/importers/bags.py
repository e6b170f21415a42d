"""ROS 2 bags made in a test: a wrench topic and pose topics, each from stamps and value rows."""

from __future__ import annotations

import numpy as np


def write_ros2_bag(path, topics) -> None:
    """``topics``: ``(name, kind, stamps_ns, values)`` with kind ``wrench`` (rows Fx…Tz) or ``pose``
    (rows x y z qx qy qz qw); the messages are written in stamp order across topics, as recorded."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from hhi_ml.sim.raw_files import _cdr_messages

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    Header, Time, Vector3 = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"], T["geometry_msgs/msg/Vector3"]
    zero = Vector3(x=0.0, y=0.0, z=0.0)
    templates = {
        "wrench": T["geometry_msgs/msg/WrenchStamped"](header=Header(stamp=Time(sec=0, nanosec=0), frame_id="ft"),
                                                       wrench=T["geometry_msgs/msg/Wrench"](force=zero, torque=zero)),
        "pose": T["geometry_msgs/msg/PoseStamped"](
            header=Header(stamp=Time(sec=0, nanosec=0), frame_id="world"),
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))),
    }
    with Writer(path, version=9) as writer:
        queue = []
        for order, (name, kind, stamps, values) in enumerate(topics):
            msg = templates[kind]
            conn = writer.add_connection(name, msg.__msgtype__, typestore=store)
            stamps = np.asarray(stamps, dtype=np.int64)
            queue += [(int(s), order, i, conn, data) for i, (s, data) in
                      enumerate(zip(stamps, _cdr_messages(store, msg, stamps, values)))]
        for stamp, _order, _i, conn, data in sorted(queue, key=lambda m: m[:3]):
            writer.write(conn, stamp, data)
