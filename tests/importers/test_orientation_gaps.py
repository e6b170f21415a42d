"""The follower's pose topic read at the handle's pose stamps: orientation by slerp on the short
arc across dropouts and sign flips, long dropouts left NaN (issue 19, item 11).

The closed form: a body turning about z at a constant rate, q(t) = (0, 0, sin(ωt/2), cos(ωt/2)),
stored with w ≥ 0 as motion capture often does (so q flips sign where the turn passes π). Slerp
between two recorded neighbours is exact for such a motion; component-wise interpolation across
the flip lands near the zero quaternion, i.e. a rotation off by up to 180°.
"""

from __future__ import annotations

import numpy as np
import pytest

from bags import write_ros2_bag
from hhi_ml.importers.rosbag import READER as ROSBAG
from hhi_ml.sim.raw_files import POSE_TOPIC, WRENCH_TOPIC

RATE = 100.0
OMEGA = 2 * np.pi  # rad/s: one turn a second
TRUNK = "/mocap/trunk/pose"
SHORT = (45, 55)  # trunk messages 45..54 lost: 0.1 s around the sign flip at t = 0.5 s
LONG = (120, 170)  # 0.5 s lost: longer than the pipeline's gaps.max_gap_s = 0.2 s


def turning(t: np.ndarray) -> np.ndarray:
    half = OMEGA * t / 2
    q = np.column_stack([0 * t, 0 * t, np.sin(half), np.cos(half)])
    return np.where(q[:, 3:] < 0, -q, q)  # w ≥ 0: the sign flips where the angle passes π


def rotation_error_deg(q: np.ndarray, exact: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q * exact, axis=1)), 0, 1)))


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """Two seconds of a ROS 2 bag: wrench and handle pose at 100 Hz, the trunk's pose with two dropouts."""
    k = np.arange(200)
    t = k / RATE
    ns = 1_566_000_000 * 10**9 + k * 10_000_000
    kept = np.ones(k.size, dtype=bool)
    for a, b in (SHORT, LONG):
        kept[a:b] = False
    position = np.column_stack([t, 0 * t, np.ones_like(t)])
    path = tmp_path_factory.mktemp("bags") / "P01_block1"
    write_ros2_bag(path, [(WRENCH_TOPIC, "wrench", ns, np.zeros((k.size, 6))),
                          (POSE_TOPIC, "pose", ns, np.column_stack([position, turning(t)])),
                          (TRUNK, "pose", ns[kept], np.column_stack([position - [0.4, 0, 0], turning(t)])[kept])])
    return path


def test_a_short_dropout_across_a_sign_flip_is_bridged_exactly_by_slerp(bag):
    [block] = ROSBAG.read(bag, {"follower_pose_topic": TRUNK})
    t = np.arange(200) / RATE
    inside = slice(*SHORT)
    # the closed form, to a few nanoradians (the bag's float64 and the stamps' nanoseconds)
    assert rotation_error_deg(block.follower_orientation[inside], turning(t[inside])).max() < 1e-6
    np.testing.assert_allclose(block.follower_position[inside, 0], t[inside] - 0.4, atol=1e-9)
    # what component-wise interpolation of the same neighbours gives: up to a half turn off
    a, b = SHORT[0] - 1, SHORT[1]
    u = (t[inside] - t[a])[:, None] / (t[b] - t[a])
    q = turning(t)
    naive = q[a] + u * (q[b] - q[a])
    assert rotation_error_deg(naive, turning(t[inside])).max() > 90


def test_a_long_dropout_is_left_nan_not_bridged(bag):
    [block] = ROSBAG.read(bag, {"follower_pose_topic": TRUNK})
    lost = slice(*LONG)
    assert np.isnan(block.follower_orientation[lost]).all() and np.isnan(block.follower_position[lost]).all()
    recorded = np.r_[0:SHORT[0], SHORT[1]:LONG[0], LONG[1]:200]
    assert np.isfinite(block.follower_orientation[recorded]).all()
    # a longer allowance (importer.follower_max_gap_s; the YAML default is pipeline.gaps.max_gap_s) bridges
    # it — by the short arc, which over these 0.51 s (a turn of 184°) is the wrong way round: why it stays short
    [wide] = ROSBAG.read(bag, {"follower_pose_topic": TRUNK, "follower_max_gap_s": 1.0})
    assert np.isfinite(wide.follower_orientation[lost]).all()
    assert rotation_error_deg(wide.follower_orientation[lost], turning(np.arange(200)[lost] / RATE)).max() > 90


def test_slerp_takes_the_short_arc_and_resample_pose_leaves_the_ends_nan():
    from hhi_ml.importers.frames import resample_pose, slerp

    q0 = np.array([[0.0, 0.0, np.sin(0.4), np.cos(0.4)]])
    q1 = -np.array([[0.0, 0.0, np.sin(0.6), np.cos(0.6)]])  # the same rotation as +q1
    np.testing.assert_allclose(np.abs(slerp(q0, q1, np.array([0.5]))), [[0, 0, np.sin(0.5), np.cos(0.5)]], atol=1e-12)
    rows = np.column_stack([np.arange(3.0), np.zeros((3, 2)), np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))])
    out = resample_pose(np.array([1.0, 2.0, 3.0]), rows, np.array([0.5, 1.5, 3.5]), max_gap=2.0)
    assert np.isnan(out[[0, 2]]).all() and out[1, 0] == 0.5


def test_a_trial_with_a_long_trunk_dropout_is_voided_and_reported_not_fatal(bag):
    from hhi_ml.importers.options import pipeline_options
    from hhi_ml.importers.pipeline import process_block

    [block] = ROSBAG.read(bag, {"follower_pose_topic": TRUNK})
    plain = {"trials": {"method": "whole"}, "align": {"method": "none"}, "bias": {"method": "none"}}
    frames, report = process_block(block, pipeline_options(plain), "P01")
    [trial] = report["trials"]
    assert not frames and trial["status"] == "void" and "longer than gaps.max_gap_s=0.2 s" in trial["cause"]
    assert trial["long_gaps"][0]["at_s"] == pytest.approx(LONG[0] / RATE, abs=0.02)
    split, report = process_block(block, pipeline_options({**plain, "gaps": {"long": "split"}}), "P01")
    assert len(split) == 2 and all(np.isfinite(f["follower_heading"]).all() for f in split)
