"""hhi-ml import as a command: reproducible, adds participants without touching the others, atomic."""

import json

from hhi_ml.dataset.io import dataset_hash, read_manifest, read_participant
from thesis_files import run_cli, tree_bytes, write_thesis


def _import(src, ds, *extra, fmt="thesis"):
    return run_cli("import", f"format={fmt}", f"input={src}", f"dataset.dir={ds}", *extra)


def test_importing_the_same_files_twice_gives_the_same_hash(thesis_folder, tmp_path):
    assert _import(thesis_folder, tmp_path / "a")[0] == 0
    assert _import(thesis_folder, tmp_path / "b")[0] == 0
    first = dataset_hash(tmp_path / "a")
    assert dataset_hash(tmp_path / "b") == first
    assert _import(thesis_folder, tmp_path / "a")[0] == 0  # again into the same dataset: replaces P01 by itself
    assert dataset_hash(tmp_path / "a") == first
    assert "started" in json.loads((tmp_path / "a" / "import_report.json").read_text())["last_import"]


def test_a_new_participant_leaves_the_others_byte_for_byte(labelled_frames, thesis_folder, tmp_path):
    ds = tmp_path / "ds"
    assert _import(thesis_folder, ds)[0] == 0
    before = (ds / "P01.parquet").read_bytes()
    write_thesis(labelled_frames["P02"], tmp_path / "day2", 2)
    code, out, err = _import(tmp_path / "day2", ds)
    assert code == 0, err
    assert "added to the existing dataset" in out
    assert (ds / "P01.parquet").read_bytes() == before
    manifest = read_manifest(ds)
    assert list(manifest.participants) == ["P01", "P02"] and manifest.labelled
    read_participant(ds, "P02", labelled=True)
    report = json.loads((ds / "import_report.json").read_text())
    assert set(report["participants"]) == {"P01", "P02"}


def test_importing_into_a_simulated_dataset_keeps_it_and_protects_the_import(tiny_dataset, thesis_folder, tmp_path):
    before = tree_bytes(tiny_dataset)
    code, _, err = _import(thesis_folder, tiny_dataset, "participant=R01")
    assert code == 0, err
    after = tree_bytes(tiny_dataset)
    assert after["P01.parquet"] == before["P01.parquet"] and after["P02.parquet"] == before["P02.parquet"]
    manifest = read_manifest(tiny_dataset)
    assert manifest.provenance["source"] == "simulator+import"  # `hhi-ml simulate` will not silently replace it
    assert not manifest.labelled  # the simulated participants are not labelled yet
    assert set(manifest.participants) == {"P01", "P02", "R01"}


def test_a_bad_file_writes_nothing_and_leaves_the_dataset_untouched(labelled_frames, thesis_folder, tmp_path):
    ds = tmp_path / "ds"
    assert _import(thesis_folder, ds)[0] == 0
    before = tree_bytes(ds)
    write_thesis(labelled_frames["P02"], tmp_path / "bad", 2)
    path = tmp_path / "bad" / "Part2_Block1_Trial3_robot.txt"
    lines = path.read_text().splitlines()
    lines[40] = lines[40].replace("\t", ",", 3)
    path.write_text("\n".join(lines) + "\n")
    code, out, err = _import(tmp_path / "bad", ds)
    assert code == 2
    assert err.count("\n") == 1 and f"{path}: line 41: " in err and "fields, expected 13" in err
    assert tree_bytes(ds) == before
    # no staging left beside it; the dataset's lock file (hhi_ml.dataset.io.dataset_lock) stays, as flock files do
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".ds")) == [".ds.lock"]


def test_command_line_errors_are_one_line(tmp_path):
    code, _, err = run_cli("import", "input=x", f"dataset.dir={tmp_path}/ds")
    assert code == 2 and "format" in err and err.count("\n") == 1
    code, _, err = run_cli("import", "format=thesis", f"dataset.dir={tmp_path}/ds")
    assert code == 2 and "input= is required" in err
    code, _, err = run_cli("import", "format=thesis", f"input={tmp_path}/nothing", f"dataset.dir={tmp_path}/ds")
    assert code == 2 and "nothing: no such file or folder" in err
    code, _, err = run_cli("import", "format=thesis", f"input={tmp_path}", f"dataset.dir={tmp_path}/ds",
                           "pipeline.gaps.long=maybe")
    assert code == 2 and "pipeline.gaps.long='maybe': expected one of void, split" in err


def test_a_different_sample_rate_is_refused_when_adding(thesis_folder, tmp_path):
    ds = tmp_path / "ds"
    assert _import(thesis_folder, ds)[0] == 0
    code, _, err = _import(thesis_folder, ds, "pipeline.sample_rate_hz=50", "participant=P09")
    assert code == 2 and "sample_rate_hz 100, but this import makes 50 Hz" in err


def test_dataset_dir_has_no_default(thesis_folder, tmp_path):
    code, _, err = run_cli("import", "format=thesis", f"input={thesis_folder}")
    assert code == 2 and "dataset.dir= is required" in err
    assert not (tmp_path / "data").exists()
