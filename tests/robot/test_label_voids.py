"""One trial the labeller cannot label is voided, not fatal: its cause in dataset.json, the other
trials labelled, training never sees it; only a dataset with no labellable trial is the error
(issue 19, item 12)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hhi_ml.dataset.io import read_manifest, read_participant

SLOW = "the path never moves faster than v_min = 0.05 m/s"


def _stand_still(directory, participant, trials):
    """The handle of those trials held where it started: the recording of a trial nobody walked."""
    path = directory / f"{participant}.parquet"
    frame = pd.read_parquet(path)
    for trial in trials:
        rows = (frame["block"] == 1) & (frame["trial"] == trial)
        first = frame.index[rows][0]
        frame.loc[rows, ["X", "Y"]] = frame.loc[first, ["X", "Y"]].to_numpy(float)
    frame.to_parquet(path, index=False)


def test_a_stationary_trial_is_voided_with_its_cause_and_the_others_labelled(tiny_dataset, cli, tmp_path):
    _stand_still(tiny_dataset, "P01", [3])
    result = cli(["label", f"dataset.dir={tiny_dataset}"], root=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "block 1 trial 3 void" in result.stdout and SLOW in result.stdout
    meta = json.loads((tiny_dataset / "dataset.json").read_text())["participants"]
    assert list(meta["P01"]["void_trials"]) == ["1-3"] and SLOW in meta["P01"]["void_trials"]["1-3"]
    assert "void_trials" not in meta["P02"]
    assert sorted(meta["P01"]["tracking_mse_m2"]) == ["1-1", "1-2", "1-4"]
    # training reads the labelled trials only (TwistDataModule.setup reads through this), every label finite
    frame = read_participant(tiny_dataset, "P01", labelled=True)
    assert sorted(frame["trial"].unique()) == [1, 2, 4]
    assert np.isfinite(frame[["v", "omega"]].to_numpy()).all() and frame["window"].any()
    # nothing recorded is lost: the void trial's samples stay in the file, unlabelled
    everything = read_participant(tiny_dataset, "P01", include_void=True)
    held = everything[everything["trial"] == 3]
    assert len(held) > 100 and held["v"].isna().all() and not held["window"].any()


def test_relabelling_tries_a_void_trial_again(tiny_dataset, cli, tmp_path):
    _stand_still(tiny_dataset, "P01", [2])
    assert cli(["label", f"dataset.dir={tiny_dataset}"], root=tmp_path).returncode == 0
    assert "void_trials" in read_manifest(tiny_dataset).participants["P01"]
    # another smoothing does not make a path that does not move labellable: it stays void, listed once
    assert cli(["label", f"dataset.dir={tiny_dataset}", "robot.smoothing_s=0.2"], root=tmp_path).returncode == 0
    assert list(read_manifest(tiny_dataset).participants["P01"]["void_trials"]) == ["1-2"]


def test_a_dataset_with_no_labellable_trial_is_a_one_line_error(tiny_dataset, cli, tmp_path):
    before = {p.name: p.read_bytes() for p in tiny_dataset.iterdir()}
    for participant in ("P01", "P02"):
        _stand_still(tiny_dataset, participant, [1, 2, 3, 4])
    written = {p.name: p.read_bytes() for p in tiny_dataset.iterdir()}
    result = cli(["label", f"dataset.dir={tiny_dataset}"], root=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no trial can be labelled (8 void: P01 block 1 trial 1:" in lines[0] and SLOW in lines[0]
    assert {p.name: p.read_bytes() for p in tiny_dataset.iterdir()} == written != before  # nothing written
    assert not read_manifest(tiny_dataset).labelled


@pytest.mark.parametrize("override, message", [
    ("robot.window.by=diagonal", "window_by is 'diagonal'"),
    ("robot.controller=pid", "unknown controller 'pid'"),
])
def test_a_bad_option_is_an_error_not_every_trial_void(tiny_dataset, cli, tmp_path, override, message):
    result = cli(["label", f"dataset.dir={tiny_dataset}", override], root=tmp_path)
    assert result.returncode == 2 and message in result.stderr and "void" not in result.stderr
