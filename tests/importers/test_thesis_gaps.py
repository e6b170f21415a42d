"""A gap inside a trial of the study's processed files (issue 19, item 13): the files are cut to
the 2.5–6 m window by X, so a path that leaves the window and comes back lacks the rows in
between. Short gaps are filled, long ones split the trial (a too-short piece is void), each
decision in the import report — never fatal for the participant."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hhi_ml.dataset.io import read_participant
from hhi_ml.importers.thesis import READER
from thesis_files import run_cli, write_thesis


def _import(src, ds, *extra):
    return run_cli("import", "format=thesis", f"input={src}", f"dataset.dir={ds}", *extra)


def _cut(frame, trial: int, start: int, rows: int):
    """``frame`` without ``rows`` rows of ``trial`` from its row ``start``: a time gap of rows × 10 ms."""
    at = np.flatnonzero(frame["trial"].to_numpy() == trial)[start:start + rows]
    return frame.drop(index=frame.index[at]).reset_index(drop=True)


def _trials(ds) -> dict:
    report = json.loads((ds / "import_report.json").read_text())
    return {t["trial"]: t for t in report["participants"]["P01"]["blocks"][0]["trials"]}


@pytest.mark.parametrize("layout", ["trial", "complete"])
def test_a_0_46_s_gap_splits_the_trial_and_the_participant_imports(labelled_frames, tmp_path, layout):
    clean = labelled_frames["P01"]
    n2 = int((clean["trial"] == 2).sum())
    write_thesis(_cut(clean, 2, 300, 46), tmp_path / "src", 1, layout)
    code, _, err = _import(tmp_path / "src", tmp_path / "ds")
    assert code == 0, err  # refused before: "time stamp … is +0.46 s off the device's uniform clock"
    trials = _trials(tmp_path / "ds")
    first, second = trials[2], trials[5]  # the later piece takes the next free trial number
    assert first["status"] != "void" and second["status"] != "void" and second["split_from"] == 2
    assert (first["part"], second["part"]) == ("1/2", "2/2")
    assert first["long_gaps"] == [{"at_s": pytest.approx(3.0, abs=0.011), "samples": 46}]
    assert first["clock"]["gaps"]["missing_samples"] == 46
    assert first["samples"] == 300 and second["samples"] == n2 - 346
    for t in (1, 3, 4):
        assert trials[t]["status"] != "void"
    frame = read_participant(tmp_path / "ds", "P01", labelled=True)
    assert sorted(frame["trial"].unique()) == [1, 2, 3, 4, 5]
    piece = frame[frame["trial"] == 5]
    later = clean[clean["trial"] == 2].iloc[346:]
    assert np.max(np.abs(piece["X"].to_numpy() - later["X"].to_numpy())) < 1e-5  # the piece is the file's rows
    # the later piece starts well along X: judged by where it reaches in the walking frame, not from
    # its own first sample (which would flag a piece that runs to 6 m as reaching only a few metres)
    assert second["reach_m"] == pytest.approx(float(later["X"].max()), abs=1e-3)
    assert not any("empty window" in f for f in second.get("flags", []))
    md = (tmp_path / "ds" / "import_report.md").read_text()
    assert "part 1/2 of the trial split at gaps longer than gaps.max_gap_s (46 samples at 3 s)" in md
    assert "1 gap in the stamps (46 samples missing, longest 46)" in md


def test_a_short_gap_is_filled_and_a_piece_too_short_is_void_both_reported(labelled_frames, tmp_path):
    clean = labelled_frames["P01"]
    cut = _cut(_cut(clean, 1, 200, 15), 3, 10, 30)  # 0.15 s in trial 1; 0.3 s just after trial 3's start
    write_thesis(cut, tmp_path / "src", 1)
    code, _, err = _import(tmp_path / "src", tmp_path / "ds")
    assert code == 0, err
    trials = _trials(tmp_path / "ds")
    assert trials[1]["status"] != "void" and trials[1]["gaps_filled"] == [{"at_s": pytest.approx(2.0, abs=0.011),
                                                                           "samples": 15}]
    assert trials[3]["status"] == "void" and trials[3]["cause"] == ("10 samples between gaps; expected at least "
                                                                    "checks.min_samples=20")
    assert trials[5]["status"] != "void" and trials[5]["split_from"] == 3


def test_with_gaps_long_void_the_trial_is_voided_not_the_participant(labelled_frames, tmp_path):
    write_thesis(_cut(labelled_frames["P01"], 2, 300, 46), tmp_path / "src", 1)
    code, _, err = _import(tmp_path / "src", tmp_path / "ds", "pipeline.gaps.long=void")
    assert code == 0, err
    trials = _trials(tmp_path / "ds")
    assert trials[2]["status"] == "void" and "46 samples at 3 s" in trials[2]["cause"]
    assert [trials[t]["status"] != "void" for t in (1, 3, 4)] == [True] * 3


def test_a_forward_jump_in_a_one_trial_file_is_a_gap_not_a_restart(labelled_frames, tmp_path):
    write_thesis(_cut(labelled_frames["P01"], 2, 300, 70), tmp_path / "src", 1)  # 0.7 s > jump_s
    blocks = READER.read(tmp_path / "src", {})
    assert [t for t, _, _ in blocks[0].trial_rows] == [1, 2, 3, 4]


def test_a_trial_whose_clock_is_broken_is_void_and_the_others_import(labelled_frames, tmp_path):
    paths = write_thesis(labelled_frames["P01"], tmp_path / "src", 1)
    path = next(p for p in paths if p.name == "Part1_Block1_Trial3_robot.txt")
    lines = path.read_text().splitlines()
    start = float(lines[100].split("\t")[0])
    for k in range(100, len(lines)):  # from line 101 the time runs 30 % fast: no gap, a clock gone wrong
        cells = lines[k].split("\t")
        cells[0] = f"{start + 1.3 * (float(cells[0]) - start):.6f}"
        lines[k] = "\t".join(cells)
    path.write_text("\n".join(lines) + "\n")
    code, _, err = _import(tmp_path / "src", tmp_path / "ds")
    assert code == 0, err
    trials = _trials(tmp_path / "ds")
    assert trials[3]["status"] == "void" and "off the device's uniform clock" in trials[3]["cause"]
    assert [trials[t]["status"] != "void" for t in (1, 2, 4)] == [True] * 3
