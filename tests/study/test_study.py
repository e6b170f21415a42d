"""The finished study end to end on a tiny cohort: report, results.json, MLflow structure, nothing trained again
(the other end-to-end runs, a killed study's among them: test_study_runs.py).

The finished study runs on a dataset and a store whose paths hold a space and a comma.
"""

import json
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest

from hhi_ml.study.delay import pooled_r2
from study_runs import _children, _study

FINISHED = ["experiment=all", "study.q2.coarse_ms=[0,104]"]  # 104 ms is 10 samples at 100 Hz: realised as 100 ms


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


def test_q3_answers_from_its_own_numbers(finished_study):
    """Q3 of the finished study: the behaviour-cloned and the loop-trained decoders beside both references,
    behind the own leader, a new leader and on unseen paths, and the rounds; every sentence from its numbers."""
    root, _ = finished_study
    results = json.loads((root / "out" / "results.json").read_text())["q3"]
    md = (root / "out" / "report.md").read_text()
    overall = results["overall"]["window/kinematic"]
    assert overall["human"]["completed_fraction"] == 1.0 and overall["human"]["trials"] == 2
    assert set(overall) >= {"open_loop", "labels", "decoder", "admittance", "new leader", "new leader: human"}
    assert set(results["participants"]) == {"P01", "P02"}
    assert "**Answer (playback, window/kinematic).**" in md
    assert "**Answer (in the loop, window/kinematic).**" in md and "224 ± 194 ms" in md
    done = overall["decoder"]["completed"]
    assert f"({done} of 2 trials)" in md  # the sentence is written from this run's numbers
    figures = {f.name: f.stat().st_size for f in (root / "out" / "figures").glob("q3_*.png")}
    assert len(figures) >= 3 and min(figures.values()) > 1000
    # beside it, each participant's decoder trained in the loop (round 0 is behaviour cloning), on paths unseen too
    looped = results["overall"]["loop/kinematic"]
    assert looped["decoder"]["trials"] == 2 and looped["unseen paths"]["trials"] == 4  # 2 participants × 2 paths
    assert looped["unseen paths: human"]["completed_fraction"] == 1.0
    rounds = results["loop_training"]["kinematic"]["rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and all(r["trials"] >= 2 for r in rounds)
    assert f"round 1: {rounds[1]['completed']} of {rounds[1]['trials']} completed" in md
    assert "q3_loop_kinematic_rounds.png" in figures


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
