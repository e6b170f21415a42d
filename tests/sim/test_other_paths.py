"""Other paths (issue 20, item 3): ``cohort.paths``, turns beyond 90° and U-turns, participants by seed alone."""

import math

import numpy as np
import pytest

from hhi_ml.dataset.io import read_manifest, read_participant
from hhi_ml.robot.labelling import label_trial
from hhi_ml.sim.paths import SAMPLED, sample_path

HOOK = "{hook: [[line, 2.0], [arc, 1.5, 120], [line, 2.0]]}"  # the interface line
HOOK_SEGMENTS = [["line", 2.0], ["arc", 1.5, 120.0], ["line", 2.0]]


def _runs(mask: np.ndarray) -> int:
    """How many separate stretches of True a boolean series has."""
    m = np.asarray(mask, dtype=int)
    return int(np.sum(np.diff(np.concatenate([[0], m])) == 1))


@pytest.fixture(scope="module")
def hook_cohort(tmp_path_factory):
    """The interface line, on one participant and one block (one trial), simulated and labelled."""
    import sys

    from hhi_ml.cli import main

    d = tmp_path_factory.mktemp("hook") / "ds"
    base = [f"dataset.dir={d}", "seed=3", "cohort.participants=1", "cohort.blocks=1"]
    argv = list(sys.argv)
    try:
        main(["simulate", *base, f"cohort.paths={HOOK}"])
        main(["label", f"dataset.dir={d}"])
    finally:
        sys.argv[:] = argv  # main() sets it for Hydra
    return d


def test_the_interface_line_walks_the_given_segments(hook_cohort):
    manifest = read_manifest(hook_cohort)
    assert manifest.provenance["paths"] == {"hook": HOOK_SEGMENTS}  # recorded, so playback can rebuild the leader
    (trial,) = manifest.participants["P01"]["truth"]["trials"]
    assert trial["path"] == "hook" and trial["completed"]
    frame = read_participant(hook_cohort, "P01", labelled=True, manifest=manifest)
    assert set(frame["path"]) == {"hook"}
    # closed form: 2 m, a left arc of 1.5 m radius through 120°, 2 m at 120°
    from hhi_ml.sim.paths import dataset_paths

    path = dataset_paths(manifest.provenance)["hook"]
    assert math.isclose(path.length, 4.0 + 1.5 * math.radians(120), rel_tol=1e-9)
    end = (2.0 + 1.5 * math.sin(math.radians(120)) + 2.0 * math.cos(math.radians(120)),
           1.5 - 1.5 * math.cos(math.radians(120)) + 2.0 * math.sin(math.radians(120)))
    np.testing.assert_allclose([path.x[-1], path.y[-1], path.heading[-1]], [*end, math.radians(120)], atol=1e-9)
    # the pair walked it: the handle stops near the path's end, heading 120° (the follower's arm
    # and reach keep it a few decimetres short; a walk still heading +X would end ≈ 4 m away)
    x, y, heading = frame["X"].to_numpy(), frame["Y"].to_numpy(), frame["heading"].to_numpy()
    assert np.hypot(x[-1] - end[0], y[-1] - end[1]) < 0.6
    assert abs(heading[-1] - math.radians(120)) < math.radians(15)


def test_a_walk_turning_back_has_its_window_cut_once_along_its_arc(hook_cohort):
    manifest = read_manifest(hook_cohort)
    frame = read_participant(hook_cohort, "P01", labelled=True, manifest=manifest)
    # the hook turns back along X (out to 3.5 m, back to 2.3 m): along X the window would be cut twice
    notes = manifest.participants["P01"]["window_by_arc"]
    assert list(notes) == ["1-1"] and "turns back along X" in notes["1-1"]
    window = frame["window"].to_numpy()
    assert _runs(window) == 1
    s = frame["s"].to_numpy()[window]
    assert 2.5 <= s.min() < 2.6 and 5.9 < s.max() <= 6.0


def test_a_u_turn_labels_one_window_along_its_arc():
    # a synthetic U-turn (3 m, a half circle of 1 m, 4 m back) walked at 1.2 m/s with a smooth start
    p = sample_path([("line", 3.0), ("arc", 1.0, math.pi), ("line", 4.0)])
    t = np.arange(0.0, p.length / 1.2 + 2.0, 0.01)
    # at rest for 1 s, speeding up evenly to 1.2 m/s over 1 s, then walking on to the end
    s = np.clip(np.where(t < 2.0, 0.6 * (t - 1.0).clip(0) ** 2, 1.2 * (t - 2.0) + 0.6), 0, p.length)
    x, y, _, _ = p.at(s)
    labels, _ = label_trial(t, x, y)
    window = labels["window"]
    # along X the window runs from 2.5 m out, round the turn (which peaks at 4 m) and half a metre back:
    # it takes in the walk's s ≈ 2.5–6.6 m, the start of the walk back with it
    along_x = (x - x[0] >= 2.5) & (x - x[0] <= 6.0)
    assert labels["s"][along_x].max() > 6.5
    assert _runs(window) == 1  # cut along the walk instead: 2.5–6 m of it
    walked = labels["s"][window]
    assert 2.5 <= walked.min() < 2.55 and 5.95 < walked.max() <= 6.0


def test_the_study_paths_keep_their_window_along_the_axis():
    # a guard, not a fix: none of the study's four turns back, so their labels stay as they were
    for name, p in SAMPLED.items():
        t = np.arange(0.0, p.length / 1.2 + 2.0, 0.01)
        s = np.clip(np.where(t < 2.0, 0.6 * (t - 1.0).clip(0) ** 2, 1.2 * (t - 2.0) + 0.6), 0, p.length)
        x, y, _, _ = p.at(s)
        labels, _ = label_trial(t, x, y)
        np.testing.assert_array_equal(labels["window"], (x - x[0] >= 2.5) & (x - x[0] <= 6.0), err_msg=name)


def test_same_seed_same_participants_whatever_the_paths(monkeypatch):
    from hhi_ml.sim import cohort

    # the participants are drawn before any trial: the integration does not enter into it
    monkeypatch.setattr(cohort, "simulate_trials", lambda specs, params, dt, **_: [{} for _ in specs])
    paths = {"u_turn": [["line", 3.0], ["arc", 1.0, 180], ["line", 3.5]], "hook": HOOK_SEGMENTS}
    default = cohort.simulate_clean(participants=3, blocks=2, seed=5)
    other = cohort.simulate_clean(participants=3, blocks=2, seed=5, paths=paths)
    assert [p.to_dict() for p in other.people] == [p.to_dict() for p in default.people]
    assert len({p.delay_ms for p in default.people}) == 3  # three people, not one thrice
    assert sorted(s.path for s in other.specs[:2]) == ["hook", "u_turn"]  # each path once a block
    assert other.paths == {k: [[seg[0], *map(float, seg[1:])] for seg in v] for k, v in paths.items()}
    assert default.paths is None  # the default cohort's dataset.json records no paths: it is as it was


def test_the_dataset_truth_is_the_seed_alone(hook_cohort):
    from hhi_ml.sim.participant import Participant

    # P01 of seed 3 with the hook is the first draw of seed 3's first participant stream: the
    # default cohort's P01 of seed 3
    rng = np.random.default_rng(np.random.SeedSequence(3).spawn(1)[0])
    drawn = Participant.draw(rng, 0.002).to_dict()
    truth = read_manifest(hook_cohort).participants["P01"]["truth"]
    assert {k: truth[k] for k in drawn} == drawn


@pytest.mark.parametrize("paths, key, expected", [
    ("{a: [[spiral, 2.0]]}", "cohort.paths.a[0]", "unknown segment kind 'spiral'"),
    ("{a: [[line, 7.0], [line, 0]]}", "cohort.paths.a[1]", "length 0, expected a positive number of metres"),
    ("{a: [[line, 7.0], [arc, -1.0, 90]]}", "cohort.paths.a[1]", "radius -1, expected a positive number"),
    ("{a: [[line, 7.0], [arc, 1.0]]}", "cohort.paths.a[1]", "expected [arc, radius_m, angle_deg]"),
    ("{a: [[line, 3.0], [arc, 1.0, 90]]}", "cohort.paths.a", "4.57 m long, expected at least 6.5 m"),
])
def test_a_bad_path_is_one_line_naming_its_key(cli, tmp_path, paths, key, expected):
    result = cli(["simulate", f"dataset.dir={tmp_path}/ds", "cohort.participants=1", "cohort.blocks=1",
                  f"cohort.paths={paths}"])
    assert result.returncode == 2
    line = result.stderr.strip().splitlines()[-1]
    assert key in line and expected in line, line
    assert not (tmp_path / "ds" / "dataset.json").exists()
