"""The study end to end on a tiny cohort: report, results.json, MLflow structure, resume after a kill.

The finished study runs on a dataset and a store whose paths hold a space and a comma.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import unquote, urlparse

import mlflow
import numpy as np
import pytest

from hhi_ml.config import compose, override
from hhi_ml.errors import HhiError
from hhi_ml.study.delay import pooled_r2

SMALL = ["study.q2.coarse_ms=[0,100]", "study.q2.folds=2", "study.q1.adapt_seconds=[5,all]",
         "study.q1.adapt_epochs=3", "model.max_epochs=4", "study.pairplot_points=300", "study.n_jobs=1",
         "study.q3.loop_rounds=1"]


FINISHED = ["experiment=all", "study.q2.coarse_ms=[0,104]"]  # 104 ms is 10 samples at 100 Hz: realised as 100 ms


def _study(dataset, root, out, *extra, popen=False):
    args = [sys.executable, "-m", "hhi_ml.cli", "study", override("dataset.dir", str(dataset)),
            override("tracking.uri", f"sqlite:///{root}/mlflow.db"), override("tracking.artifacts", f"{root}/artifacts"),
            override("out", str(out)), *SMALL, *extra]
    env = {**os.environ, "HHI_ML_ROOT": str(root)}
    if popen:
        return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                start_new_session=True)
    return subprocess.run(args, capture_output=True, text=True, env=env)


def _children(root, study="quick-mlp-trial"):
    client = mlflow.MlflowClient(f"sqlite:///{root}/mlflow.db")
    exp = client.get_experiment_by_name("hhi-ml")
    return client, client.search_runs([exp.experiment_id], f"tags.study = '{study}'", max_results=5000)


@pytest.fixture(scope="module")
def finished_study(blocks_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("study") / "store, 1"
    proc = _study(blocks_dataset, root, root / "out", *FINISHED)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return root, proc.stdout


def test_report_and_results_answer_every_question(finished_study, blocks_dataset):
    from hhi_ml.dataset.io import read_manifest

    root, _ = finished_study
    truth = {p: meta["truth"]["delay_ms"] for p, meta in read_manifest(blocks_dataset).participants.items()}
    report = (root / "out" / "report.md").read_text()
    for heading in ("## Q0", "## Q0-1", "## Q1", "## Q2", "## Q3"):
        assert heading in report
    assert report.count("**Answer.**") == 4
    assert "**Answer (playback" in report and "**Answer (in the loop" in report  # Q3, both parts
    assert "**Answer (loop training, kinematic).**" in report and "loop-trained · unseen paths" in report
    assert "Table 4.2" in report and "Table 4.4" in report
    results = json.loads((root / "out" / "results.json").read_text())
    for p in ("P01", "P02"):
        q2 = results["q2"][p]
        assert q2["true_delay_ms"] == truth[p]  # the simulator's truth (dataset.json): 136 and 66 ms
        for o, entry in q2["by_output"].items():
            # 12 held-out trials settle a 0-or-100 ms grid: the bootstrap draws agree on the peak (measured
            # [0, 0] for v, [100, 100] for ω) — an interval spanning the grid would say the data cannot tell
            assert entry["interval"] == [entry["best_delay_ms"]] * 2, (p, o, entry["interval"])
        # ω follows the torque by the follower's dead time: its best shift is the grid point nearer the truth
        # (v's peaks at 0 ms in this 4-epoch decoder — measured, not asserted: the best shift mixes in response lag)
        grid = q2["by_output"]["omega"]["coarse"]["delays_ms"]
        assert q2["by_output"]["omega"]["best_delay_ms"] == min(grid, key=lambda d: abs(d - q2["true_delay_ms"]))
        assert (q2["n_units"], q2["repetitions"]) == (12, 2)  # 3 blocks × 4 trials, 1 seed × 2 folds
        assert q2["by_output"]["v"]["coarse"]["delays_ms"] == [0.0, 100.0]  # realised, not the 104 asked for
        assert q2["by_output"]["v"]["grid"] == "coarse"
        assert set(results["q0"][p]["by_split"]) == {"trial", "block"}
    assert report.count("(n = 12 trials × 2 reps)") == 4  # beside each interval: 2 participants × 2 outputs
    assert results["q2"]["coarse_ms"] == [0.0, 100.0] and "| 100 ms |" in report
    assert "R² v (block)" in report and "R² ω (trial)" in report
    matrix = results["q1"]["matrices"]["r2_v"]
    assert set(matrix) == {"P01", "P02"} and set(matrix["P01"]) == {"P01", "P02"}
    assert {r["subset"] for r in results["q0_1"]["table"]} == {"all", "planar"}
    for figure in ("q0_pairs_P01.png", "q1_matrix_r2_v.png", "q1_adaptation_v.png", "q2_r2_vs_shift_v.png"):
        assert (root / "out" / "figures" / figure).stat().st_size > 1000


def _per_trial(run):
    return json.loads((Path(unquote(urlparse(run.info.artifact_uri).path)) / "per_trial.json").read_text())["trials"]


def test_q2s_curve_and_best_shift_are_those_of_its_runs_per_trial_scores(finished_study):
    """Recomputed from the child runs' per_trial.json: each run's pooled R² is its logged test R²,
    the folds pooled per delay give the reported curve, and the best shift is that curve's peak."""
    root, _ = finished_study
    results = json.loads((root / "out" / "results.json").read_text())["q2"]
    _, runs = _children(root)
    q2 = [r for r in runs if r.data.tags.get("question") == "q2" and r.data.tags.get("role") == "child"]
    assert sorted({r.data.tags["delay_ms"] for r in q2}) == ["0", "100"]  # realised (104 asked), as users filter for
    for p in ("P01", "P02"):
        for o in ("v", "omega"):
            curve = []
            for d in ("0", "100"):
                mine = [r for r in q2 if r.data.tags["participant"] == p and r.data.tags["delay_ms"] == d]
                assert len(mine) == 2  # two folds
                trials = []
                for run in mine:
                    scores = _per_trial(run)
                    stats = [np.array([t["n"] for t in scores])] + [np.array([t[o][k] for t in scores])
                                                                   for k in ("sse", "mean", "ss")]
                    np.testing.assert_allclose(pooled_r2(*stats), run.data.metrics[f"test_r2_{o}"], rtol=1e-6)
                    trials += scores
                assert sorted(t["trial"] for t in trials) == list(range(12))  # the folds partition the trials
                curve.append(pooled_r2(np.array([t["n"] for t in trials]),
                                       *(np.array([t[o][k] for t in trials]) for k in ("sse", "mean", "ss"))))
            est = results[p]["by_output"][o]
            np.testing.assert_allclose(est["coarse"]["mean_r2"], curve, rtol=1e-9)
            assert est["best_delay_ms"] == [0.0, 100.0][int(np.argmax(curve))]  # two points: no refinement


def test_every_run_sits_under_its_question_parent(finished_study):
    root, _ = finished_study
    client, runs = _children(root)
    parents = {r.data.tags["question"]: r for r in runs if r.data.tags.get("role") == "parent"}
    assert set(parents) == {"q0", "q0_1", "q1", "q2", "q3"}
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


def test_the_runs_table_compares_runs_names_data_figures_models_and_summaries(finished_study):
    """What the MLflow UI shows: run names unique within a question (Q2's folds ``-f0``/``-f1``),
    each child's data as dataset inputs, a grid run's figures, the decoders the study reuses as
    models (and no other), and every parent's summary metrics."""
    root, _ = finished_study
    client, runs = _children(root)
    children = [r for r in runs if r.data.tags.get("role") == "child"]
    by_question = {}
    for c in children:
        by_question.setdefault(c.data.tags["question"], []).append(c)
    for question, mine in by_question.items():
        names = [c.info.run_name for c in mine]
        assert len(names) == len(set(names)), f"{question}: {sorted(names)}"
    assert {c.info.run_name.rsplit("-", 1)[1] for c in by_question["q2"]} == {"f0", "f1"}
    assert {c.info.run_name.rsplit("-", 1)[1] for c in by_question["q1"] if c.data.params["init_from"] != "None"} \
        == {"k5", "kall"}
    for c in children:
        inputs = c.inputs.dataset_inputs
        assert {i.dataset.name.rsplit("/", 1)[1] for i in inputs} == set(c.data.tags["participant"].split("+"))
        assert all(i.dataset.name.startswith(str(Path(c.data.params["data.dir"]).resolve())) for i in inputs)
        assert {i.dataset.digest for i in inputs} == {c.data.tags["dataset_hash"]}
        assert {(t.key, t.value) for i in inputs for t in i.tags} >= {("mlflow.data.context", "training")}
    grid = by_question["q2"][0]
    assert {a.path for a in client.list_artifacts(grid.info.run_id, "plots")} == {
        "plots/predicted_vs_actual.png", "plots/loss_curves.png"}
    with_model = {c.info.run_id for c in children if c.outputs.model_outputs}
    reused = {c.info.run_id for c in by_question["q0"] if c.data.tags["split"] == "trial"} | {
        c.info.run_id for c in by_question["q1"] if c.data.params["init_from"] == "None"}  # Q1's pooled decoders
    assert with_model == reused and len(reused) == 4
    parents = {r.data.tags["question"]: r.data.metrics for r in runs if r.data.tags.get("role") == "parent"}
    results = json.loads((root / "out" / "results.json").read_text())
    assert parents["q1"]["diagonal_median_r2_v"] == pytest.approx(results["q1"]["diagonal_median"]["v"])
    assert parents["q1"]["off_diagonal_median_r2_omega"] == pytest.approx(results["q1"]["off_diagonal_median"]["omega"])
    assert parents["q2"]["best_delay_ms_v/P01"] == results["q2"]["P01"]["by_output"]["v"]["best_delay_ms"]
    assert parents["q0"]["median_r2_v"] == pytest.approx(np.median([results["q0"][p]["r2_v"] for p in ("P01", "P02")]))
    assert "median_r2_v_block" in parents["q0"] and "median_change_pct_v_planar" in parents["q0_1"]


def test_a_finished_study_trains_nothing_again(finished_study, blocks_dataset):
    root, _ = finished_study
    before = len(_children(root)[1])
    first = json.loads((root / "out" / "results.json").read_text())
    again = _study(blocks_dataset, root, root / "out", *FINISHED)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "] 0 decoders trained" in again.stdout  # (the log line reads "[ … s] N decoders trained")
    assert "2 participants × robots, 2 already done, training 0" in again.stdout  # Q3's loop trainings read back
    # Q2's dead times and Q3's playbacks are kept too: read back, not computed again
    assert "[q2] 2 analyses: 2 read back, 0 computed" in again.stdout
    assert "[q3] 4 analyses: 4 read back, 0 computed" in again.stdout  # (window, loop-trained) × 2 participants
    assert len(_children(root)[1]) == before
    second = json.loads((root / "out" / "results.json").read_text())
    assert second["q2"] == first["q2"] and second["q0"] == first["q0"]  # per-trial scores read back, same intervals
    assert second["q3"] == first["q3"]


@pytest.mark.parametrize("grid, named", [
    ("study.q2.coarse_ms=[0,10,12]", "study.q2.coarse_ms: 10 and 12 ms realise as the same 1 sample .10 ms."),
    ("study.q2.fine_step_ms=5", "study.q2.fine_step_ms=5: 5 and 10 ms realise as the same 1 sample .10 ms.; "
                                "15 and 20 ms realise as the same 2 samples .20 ms.")])
def test_a_grid_whose_points_share_a_sample_is_refused_before_training(labelled_dataset, tmp_path, grid, named):
    from hhi_ml.commands import study

    cfg = compose("study", [override("dataset.dir", str(labelled_dataset)), override("paths.root_dir", str(tmp_path)),
                            override("tracking.uri", f"sqlite:///{tmp_path}/mlflow.db"), "experiment=all", grid])
    with pytest.raises(HhiError, match=named):
        study.run(cfg)
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "experiments").exists()  # nothing touched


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


def test_a_study_of_other_outputs_answers_for_those(labelled_dataset, tmp_path):
    """data.outputs=[v]: every question reports v only (the study's own reference figures aside);
    a one-block cohort gets no block split in Q0, said so; a mean decoder is not fine-tuned."""
    import shutil

    from hhi_ml.commands import study

    spaced = tmp_path / "one block, v" / "ds"
    shutil.copytree(labelled_dataset, spaced)
    cfg = compose("study", [override("dataset.dir", str(spaced)), override("paths.root_dir", str(tmp_path)),
                            override("tracking.uri", f"sqlite:///{tmp_path}/store, 2/mlflow.db"), "model=mean",
                            "data.outputs=[v]", "experiment=all", *[o for o in SMALL if not o.startswith("model.")]])
    path = study.run(cfg)
    report, results = path.read_text(), json.loads((path.parent / "results.json").read_text())
    assert set(results["q2"]["P01"]["by_output"]) == {"v"}
    assert set(results["q1"]["matrices"]) == {"r2_v", "mse_v"}
    assert {k for k in results["q0_1"] if k.startswith("r2_")} == {"r2_v"}
    assert "pearson_v" in results["q0"]["P01"] and "pearson_omega" not in results["q0"]["P01"]
    assert set(results["q0"]["P01"]["by_split"]) == {"trial"}
    assert "block split for P01, P02: fewer than 3 blocks" in report
    assert "Adaptation: not run (`mean`" in report
    assert sorted(p.name for p in (path.parent / "figures").glob("q2_*")) == ["q2_dead_time.png", "q2_r2_vs_shift_v.png"]
    assert path.parent.name == "quick-mean-trial"


def _whose(item: int) -> tuple[int, int]:
    import os

    return item * item, os.getpid()


def test_the_analyses_between_grids_run_on_the_workers_in_order():
    """``StudyContext.map``: results in the items' order, computed in the worker processes when the
    study has more than one (one worker: here, in this process)."""
    import os
    from types import SimpleNamespace

    from hhi_ml.study.context import StudyContext

    items = list(range(8))
    two = StudyContext.map(SimpleNamespace(study=SimpleNamespace(n_jobs=2)), _whose, items)
    assert [r for r, _ in two] == [i * i for i in items]
    assert os.getpid() not in {pid for _, pid in two}
    one = StudyContext.map(SimpleNamespace(study=SimpleNamespace(n_jobs=1)), _whose, items)
    assert [r for r, _ in one] == [i * i for i in items] and {pid for _, pid in one} == {os.getpid()}


def _timed(item: float) -> tuple[float, float, float]:
    import time

    start = time.monotonic()
    time.sleep(item)
    return item, start, time.monotonic()


def test_the_costliest_analysis_starts_first():
    """``costs``: the costly item, last in the list, starts before any cheap one has ended (in list
    order it would wait for three of them on two workers); the results keep the items' order."""
    from types import SimpleNamespace

    from hhi_ml.study.context import StudyContext

    items = [0.1] * 7 + [0.3]
    done = StudyContext.map(SimpleNamespace(study=SimpleNamespace(n_jobs=2)), _timed, items, costs=items)
    assert [r for r, _, _ in done] == items
    costly_start = done[-1][1]
    assert costly_start < min(end for _, _, end in done[:-1])
