"""The follower's body (a second rigid body / pose topic) into follower_X, follower_Y, follower_heading."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from hhi_ml.cli import main
from hhi_ml.dataset.io import read_participant
from hhi_ml.dataset.schema import FOLLOWER
from hhi_ml.errors import HhiError
from hhi_ml.importers.options import pipeline_options
from hhi_ml.importers.pipeline import process_block
from hhi_ml.importers.rosbag import READER as ROSBAG
from hhi_ml.sim.raw_files import POSE_TOPIC, WRENCH_TOPIC
from bags import write_ros2_bag
from raw_synthetic import motion_timeline

TRUNK_TOPIC = "/mocap/trunk/pose"
BEHIND = 0.4  # m: the trunk behind the handle, along the handle's heading


@pytest.fixture(scope="module")
def motive_day(tmp_path_factory):
    """One simulated participant's recording day as files (a Motive CSV with the rigid bodies
    'handle' and 'trunk', a DAQ log, the .cal, session.yaml naming both bodies)."""
    from hhi_ml.sim.cohort import simulate_clean
    from hhi_ml.sim.raw import write_raw

    raw = tmp_path_factory.mktemp("raw") / "raw"
    write_raw(simulate_clean(participants=1, blocks=1, seed=3), raw, ["motive_daq"])
    return raw / "motive_daq" / "P01"


def _import(day, dataset, *extra):
    main(["import", "format=motive_daq", f"input={day}", f"dataset.dir={dataset}", *extra])
    return read_participant(dataset, "P01")


def _session(day, tmp_path, **changes):
    import shutil

    copy = tmp_path / "day"
    shutil.copytree(day, copy)
    session = yaml.safe_load((copy / "session.yaml").read_text())
    session.update(changes)
    session = {k: v for k, v in session.items() if v is not None}
    (copy / "session.yaml").write_text(yaml.safe_dump(session))
    return copy


def test_a_motive_export_with_the_trunk_gives_the_follower_columns(motive_day, tmp_path):
    from hhi_ml.sim.raw import TRUNK_BEHIND_M

    frame = _import(motive_day, tmp_path / "ds")  # session.yaml names follower_rigid_body: trunk
    assert set(FOLLOWER) <= set(frame.columns)
    for _, trial in frame.groupby(["block", "trial"]):
        gap = np.hypot(trial["X"] - trial["follower_X"], trial["Y"] - trial["follower_Y"])
        assert gap.to_numpy() == pytest.approx(TRUNK_BEHIND_M, abs=0.01)  # rotated and cut with the handle
        assert np.abs(trial["follower_heading"] - trial["heading"]).max() < 0.05


def test_without_a_second_body_named_there_are_no_follower_columns(motive_day, tmp_path):
    day = _session(motive_day, tmp_path, follower_rigid_body=None)
    frame = _import(day, tmp_path / "ds")
    assert not set(FOLLOWER) & set(frame.columns)
    frame = _import(day, tmp_path / "ds2", "importer.follower_rigid_body=trunk")  # or named as an option
    assert set(FOLLOWER) <= set(frame.columns)


def test_a_named_body_the_export_lacks_is_one_line_naming_the_file(motive_day, tmp_path, capsys):
    day = _session(motive_day, tmp_path, follower_rigid_body="pelvis")
    with pytest.raises(SystemExit) as exit_info:
        _import(day, tmp_path / "ds")
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "P01_block1.csv" in err[0] and "no rigid body 'pelvis'" in err[0]
    assert "the export has handle, trunk" in err[0]
    assert not (tmp_path / "ds").exists()


def _bag_with_trunk(path, timeline, trunk: bool = True):
    """A ROS 2 bag: the wrench, the handle's pose and (optionally) the trunk's on one clock, z up."""
    ns = 1_566_000_000 * 10**9 + np.rint(timeline["t"] * 1e9).astype(np.int64)
    uw, heading = timeline["uw"], timeline["heading"]
    quat = np.column_stack([0 * heading, 0 * heading, np.sin(heading / 2), np.cos(heading / 2)])
    back = uw - BEHIND * np.column_stack([np.cos(heading), np.sin(heading)])
    topics = [(WRENCH_TOPIC, "wrench", ns, timeline["wrench"]),
              (POSE_TOPIC, "pose", ns, np.column_stack([uw, np.ones(len(uw)), quat]))]
    if trunk:
        topics.append((TRUNK_TOPIC, "pose", ns, np.column_stack([back, np.full(len(uw), 1.2), quat])))
    write_ros2_bag(path, topics)


@pytest.fixture(scope="module")
def bag(tiny_cohort, tmp_path_factory):
    _, frames = tiny_cohort
    trials = [g.reset_index(drop=True) for _, g in frames["P01"].groupby("trial")]
    path = tmp_path_factory.mktemp("bags") / "P01_block1"
    _bag_with_trunk(path, motion_timeline(trials, angle_deg=30.0))
    return path


def test_a_second_pose_topic_gives_the_follower_columns(bag):
    [block] = ROSBAG.read(bag, {"follower_pose_topic": TRUNK_TOPIC})
    np.testing.assert_allclose(block.follower_position[:, 2], 1.2)
    frames, report = process_block(block, pipeline_options({}), "P01")
    assert report["status"] == "kept" and frames
    for frame in frames:
        assert set(FOLLOWER) <= set(frame.columns)
        gap = np.hypot(frame["X"] - frame["follower_X"], frame["Y"] - frame["follower_Y"])
        assert gap.to_numpy() == pytest.approx(BEHIND, abs=0.005)
        np.testing.assert_allclose(frame["follower_heading"], frame["heading"], atol=1e-6)


def test_without_the_topic_named_the_bag_gives_no_follower_columns(bag):
    [block] = ROSBAG.read(bag, {})
    assert block.follower_position is None
    frames, _ = process_block(block, pipeline_options({}), "P01")
    assert frames and not set(FOLLOWER) & set(frames[0].columns)


def test_a_named_topic_the_bag_lacks_is_one_line_naming_the_bag(bag):
    with pytest.raises(HhiError, match=rf"P01_block1: no topic '/mocap/pelvis/pose' \(importer.follower_pose_topic\); "
                                       rf"expected a PoseStamped or TransformStamped or TFMessage topic; the bag has: "):
        ROSBAG.read(bag, {"follower_pose_topic": "/mocap/pelvis/pose"})
