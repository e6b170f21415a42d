"""The study end to end on a tiny cohort: report, results.json, MLflow structure, resume after a kill."""

import json
import os
import signal
import subprocess
import sys
import time

import mlflow
import pytest

SMALL = ["study.q2.coarse_ms=[0,100]", "study.q2.folds=2", "study.q1.adapt_seconds=[5,all]",
         "study.q1.adapt_epochs=3", "model.max_epochs=4", "study.pairplot_points=300", "study.n_jobs=1"]


def _study(dataset, root, out, *extra, popen=False):
    args = [sys.executable, "-m", "hhi_ml.cli", "study", f"dataset.dir={dataset}",
            f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifacts={root}/artifacts", f"out={out}",
            *SMALL, *extra]
    env = {**os.environ, "HHI_ML_ROOT": str(root)}
    if popen:
        return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                start_new_session=True)
    return subprocess.run(args, capture_output=True, text=True, env=env)


def _children(root, study="quick"):
    client = mlflow.MlflowClient(f"sqlite:///{root}/mlflow.db")
    exp = client.get_experiment_by_name("hhi-ml")
    return client, client.search_runs([exp.experiment_id], f"tags.study = '{study}'", max_results=5000)


@pytest.fixture(scope="module")
def finished_study(labelled_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    proc = _study(labelled_dataset, root, root / "out", "experiment=all")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return root, proc.stdout


def test_report_and_results_answer_every_question(finished_study):
    root, _ = finished_study
    report = (root / "out" / "report.md").read_text()
    for heading in ("## Q0", "## Q0-1", "## Q1", "## Q2"):
        assert heading in report
    assert report.count("**Answer.**") == 4
    assert "Table 4.2" in report and "Table 4.4" in report
    results = json.loads((root / "out" / "results.json").read_text())
    for p in ("P01", "P02"):
        q2 = results["q2"][p]
        assert q2["best_delay_ms"] in (0.0, 100.0) or 0 <= q2["best_delay_ms"] <= 100
        lo, hi = q2["interval"]
        assert lo <= q2["best_delay_ms"] <= hi
        assert q2["true_delay_ms"] is not None
    matrix = results["q1"]["matrices"]["r2_v"]
    assert set(matrix) == {"P01", "P02"} and set(matrix["P01"]) == {"P01", "P02"}
    assert {r["subset"] for r in results["q0_1"]["table"]} == {"all", "planar"}
    for figure in ("q0_pairs_P01.png", "q1_matrix_r2_v.png", "q1_adaptation_v.png", "q2_r2_vs_shift_v.png"):
        assert (root / "out" / "figures" / figure).stat().st_size > 1000


def test_every_run_sits_under_its_question_parent(finished_study):
    root, _ = finished_study
    client, runs = _children(root)
    parents = {r.data.tags["question"]: r for r in runs if r.data.tags.get("role") == "parent"}
    assert set(parents) == {"q0", "q0_1", "q1", "q2"}
    assert all(p.info.status == "FINISHED" for p in parents.values())
    children = [r for r in runs if r.data.tags.get("role") == "child"]
    parent_ids = {p.info.run_id for p in parents.values()}
    assert children and all(c.data.tags["mlflow.parentRunId"] in parent_ids for c in children)
    assert all(c.info.status == "FINISHED" for c in children)
    keys = [c.data.tags["job_key"] for c in children]
    assert len(keys) == len(set(keys))  # one run per job
    for tag in ("participant", "inputs", "delay_ms", "model", "split", "question"):
        assert all(tag in c.data.tags for c in children)
    names = {a.path for a in client.list_artifacts(parents["q1"].info.run_id)}
    assert "matrix_r2_v.csv" in names and "report.md" in names


def test_a_finished_study_trains_nothing_again(finished_study, labelled_dataset):
    root, _ = finished_study
    before = len(_children(root)[1])
    again = _study(labelled_dataset, root, root / "out", "experiment=all")
    assert again.returncode == 0, again.stdout + again.stderr
    assert "0 decoders trained" in again.stdout
    assert len(_children(root)[1]) == before


def test_a_killed_study_resumes_without_retraining_or_duplicates(labelled_dataset, tmp_path):
    proc = _study(labelled_dataset, tmp_path, tmp_path / "out", "experiment=q2", popen=True)
    seen, deadline = [], time.time() + 240
    for line in proc.stdout:
        seen.append(line)
        if "[q2] 3/" in line or time.time() > deadline:
            break
    os.killpg(proc.pid, signal.SIGKILL)  # mid-grid, as a crash or a pulled plug would
    proc.wait()
    assert any("[q2] 3/" in line for line in seen), "".join(seen)
    _, runs = _children(tmp_path)
    done_before = sum(r.info.status == "FINISHED" and r.data.tags.get("role") == "child" for r in runs)
    assert done_before >= 3
    resumed = _study(labelled_dataset, tmp_path, tmp_path / "out", "experiment=q2")
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert f"{done_before} already done" in resumed.stdout
    _, runs = _children(tmp_path)
    children = [r for r in runs if r.data.tags.get("role") == "child"]
    keys = [c.data.tags["job_key"] for c in children]
    assert len(keys) == len(set(keys)) == 8  # 2 participants × 2 delays × 2 folds, each once
    assert all(c.info.status == "FINISHED" for c in children)
