import json

import numpy as np
import pandas as pd
import pytest

from hhi_ml.dataset.io import (
    read_manifest,
    read_participant,
    resolve_participants,
    update_dataset,
    write_dataset,
)
from hhi_ml.dataset.gaps import fill_gaps
from hhi_ml.errors import HhiError


def _corrupt(directory, pid, change):
    path = directory / f"{pid}.parquet"
    frame = pd.read_parquet(path)
    frame = change(frame)
    frame.to_parquet(path, index=False)
    return path


def test_round_trip_keeps_every_column(tiny_dataset, tiny_cohort):
    _, frames = tiny_cohort
    back = read_participant(tiny_dataset, "P01")
    pd.testing.assert_frame_equal(back, frames["P01"])
    manifest = read_manifest(tiny_dataset)
    assert manifest.sample_rate_hz == 100.0
    assert set(manifest.participants) == {"P01", "P02"}


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda f: f.drop(columns=["Fz"]), r"P01.parquet: missing column Fz"),
        (lambda f: f.assign(Ty=np.where(np.arange(len(f)) == 17, np.nan, f["Ty"])), r"column Ty .*first at row 17"),
        (lambda f: f.assign(time=np.where(np.arange(len(f)) == 40, 0.0, f["time"])), r"row 40 column time .*strictly increasing"),
        (lambda f: f.assign(Fx=f["Fx"].astype(str)), r"column Fx has dtype .*expected numbers"),
        (lambda f: f.assign(participant="P09"), r"column participant is 'P09', expected 'P01'"),
        (lambda f: f.assign(time=f["time"] * 1.2), r"median step of 0.012 s, expected 0.01 s"),
        (lambda f: pd.concat([f.iloc[500:], f.iloc[:500]]), r"not contiguous|strictly increasing"),
    ],
)
def test_bad_file_names_file_column_and_row(tiny_dataset, change, message):
    path = _corrupt(tiny_dataset, "P01", change)
    with pytest.raises(HhiError, match=message) as info:
        read_participant(tiny_dataset, "P01")
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_unknown_participant_lists_the_known_ones(tiny_dataset):
    manifest = read_manifest(tiny_dataset)
    with pytest.raises(HhiError, match=r"unknown participant P07 \(dataset has P01, P02\)"):
        resolve_participants(manifest, ["P01", "P07"], "here")
    with pytest.raises(HhiError, match="unknown participant P07"):
        read_participant(tiny_dataset, "P07")
    assert resolve_participants(manifest, "all", "here") == ["P01", "P02"]


def test_missing_or_broken_manifest(tmp_path, tiny_dataset):
    with pytest.raises(HhiError, match="no such dataset directory"):
        read_manifest(tmp_path / "nope")
    (tiny_dataset / "dataset.json").write_text("{not json")
    with pytest.raises(HhiError, match="dataset.json: not valid JSON"):
        read_manifest(tiny_dataset)
    (tiny_dataset / "dataset.json").write_text(json.dumps({"schema_version": 1, "participants": {}}))
    with pytest.raises(HhiError, match="missing key 'sample_rate_hz'"):
        read_manifest(tiny_dataset)


def test_unreadable_parquet(tiny_dataset):
    (tiny_dataset / "P02.parquet").write_bytes(b"garbage")
    with pytest.raises(HhiError, match="P02.parquet: not a readable Parquet file"):
        read_participant(tiny_dataset, "P02")


def test_labelled_read_of_unlabelled_dataset(tiny_dataset):
    with pytest.raises(HhiError, match="not labelled"):
        read_participant(tiny_dataset, "P01", labelled=True)


def test_failed_update_leaves_dataset_untouched(tiny_dataset):
    before = {p.name: p.read_bytes() for p in tiny_dataset.iterdir()}
    manifest = read_manifest(tiny_dataset)
    good = read_participant(tiny_dataset, "P01")
    bad = read_participant(tiny_dataset, "P02").drop(columns=["Tx"])
    with pytest.raises(HhiError, match="missing column Tx"):
        update_dataset(tiny_dataset, manifest, {"P01": good.assign(Fx=0.0), "P02": bad})
    after = {p.name: p.read_bytes() for p in tiny_dataset.iterdir()}
    assert after == before  # no temporary files left, nothing replaced


def test_write_refuses_to_clobber_without_overwrite(tiny_dataset, tiny_cohort):
    manifest, frames = tiny_cohort
    with pytest.raises(HhiError, match="already holds a dataset"):
        write_dataset(tiny_dataset, manifest, frames)
    write_dataset(tiny_dataset, manifest, {"P01": frames["P01"]}, overwrite=True)
    assert sorted(p.name for p in tiny_dataset.iterdir()) == ["P01.parquet", "dataset.json"]


def test_fill_gaps_interpolates_short_runs_and_rejects_long_ones():
    x = np.arange(10.0)
    x[3:5] = np.nan
    np.testing.assert_allclose(fill_gaps(x, 2, "t"), np.arange(10.0))
    x[3:7] = np.nan
    with pytest.raises(HhiError, match="samples 3–6 missing"):
        fill_gaps(x, 2, "t")
    y = np.arange(5.0)
    y[0] = np.nan
    with pytest.raises(HhiError, match="samples 0–0 missing"):
        fill_gaps(y, 2, "t")
