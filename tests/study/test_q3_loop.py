"""Q3's loop training: resumable like the study's decoders, its round-by-round numbers, the unseen paths."""

import numpy as np
import pytest

from hhi_ml.study import q3_loop


def _round(r, done, trials, force, r2v, lag=40.0):
    return {"round": r, "completed_fraction": done / trials, "rms_force_n": force, "lag_ms": lag, "curvature_corr": 0.9,
            "r2_v": r2v, "r2_omega": 0.5, "closed_loop": {"completed": done, "trials": trials}}


def test_per_round_pools_completion_and_takes_medians_over_participants():
    results = {"P01": {"rounds": [_round(0, 0, 3, 20.0, 0.9), _round(1, 3, 3, 10.0, 0.88)],
                       "references": {"human": {"rms_force_n": 9.0}, "admittance": {"rms_force_n": 15.0}}},
               "P02": {"rounds": [_round(0, 1, 2, 30.0, 0.8), _round(1, 1, 2, 14.0, 0.86)],
                       "references": {"human": {"rms_force_n": 11.0}, "admittance": {"rms_force_n": 19.0}}}}
    rounds = q3_loop.per_round(results)
    # pooled: (0 + 1) of (3 + 2), not the median of 0 % and 50 %
    assert [(r["completed"], r["trials"]) for r in rounds] == [(1, 5), (4, 5)]
    assert rounds[0]["completed_fraction"] == pytest.approx(0.2) and rounds[1]["completed_fraction"] == 0.8
    assert rounds[0]["rms_force_n"] == 25.0 and rounds[1]["r2_v"] == pytest.approx(0.87)
    refs = q3_loop.references(results)
    assert refs["human"]["rms_force_n"] == 10.0 and refs["admittance"]["rms_force_n"] == 17.0
    answer = q3_loop.round_answer("kinematic", rounds, refs)
    assert "completion went from 20 % to 80 %" in answer and "from 25.0 to 12.0 N" in answer
    assert "simulated human 10.0 N" in answer and "R² barely moved (v 0.85 → 0.87" in answer
    table = q3_loop.round_table(rounds, refs)
    assert "round 0 (behaviour cloning)" in table and "admittance" in table
    fig = q3_loop.round_figure("t", results, rounds, refs)
    assert len(fig.axes) == 4 and [round(v, 2) for v in fig.axes[0].lines[-1].get_ydata()] == [0.2, 0.8]


def test_a_resumed_study_reads_finished_loop_trainings_back_and_retrains_a_killed_one(ctx):
    # round 0 alone (behaviour cloning, measured in the loop): the bookkeeping is that of any number of rounds
    first = q3_loop.train(ctx, ["kinematic"], 0)["kinematic"]
    assert set(first) == {"P01", "P02"} and all(len(r["rounds"]) == 1 for r in first.values())
    client = ctx.study.client
    parents = ctx.study._search(f"tags.study = '{ctx.study.name}' and tags.role = 'loop-train-parent'")
    assert len(parents) == 2 and all(p.info.status == "FINISHED" for p in parents)
    again = q3_loop.train(ctx, ["kinematic"], 0)["kinematic"]
    assert {p: r["final_run_id"] for p, r in again.items()} == {p: r["final_run_id"] for p, r in first.items()}
    assert len(ctx.study._search("tags.role = 'loop-train-parent'")) == 2  # nothing trained again
    # a study killed mid-way leaves P02's loop training RUNNING: it is deleted with its rounds, and run again
    killed = first["P02"]["parent_run_id"]
    client.update_run(killed, status="RUNNING")
    rounds_of_killed = [r.info.run_id for r in ctx.study._search(f"tags.mlflow.parentRunId = '{killed}'")]
    assert len(rounds_of_killed) == 1
    third = q3_loop.train(ctx, ["kinematic"], 0)["kinematic"]
    assert third["P01"]["final_run_id"] == first["P01"]["final_run_id"]
    assert third["P02"]["parent_run_id"] != killed
    assert all(client.get_run(i).info.lifecycle_stage == "deleted" for i in [killed, *rounds_of_killed])
    # another number of rounds is another loop training (its key), not the finished one
    keys = {key for *_, key in q3_loop.configs(ctx, ["kinematic"], 0)}
    assert keys.isdisjoint(key for *_, key in q3_loop.configs(ctx, ["kinematic"], 1))


def test_the_unseen_paths_are_the_same_participants_on_other_walks(ctx):
    from hhi_ml.sim.participant import truth_digest

    paths = {"hook": [["line", 2.0], ["arc", 1.5, 120], ["line", 2.0]]}
    directory, manifest = q3_loop.unseen_dataset(ctx, paths, 1)
    assert directory == ctx.out / "unseen_paths"
    for p in ("P01", "P02"):
        assert truth_digest(manifest.participants[p]["truth"]) == truth_digest(ctx.truth(p))
        assert [t["path"] for t in manifest.participants[p]["truth"]["trials"]] == ["hook"]
    assert q3_loop.unseen_dataset(ctx, {}, 1) == (None, "not asked (study.q3.unseen_paths is empty)")
    ctx.manifest.provenance["source"] = "motive_daq"  # a recording: no one to walk other paths
    directory, why = q3_loop.unseen_dataset(ctx, paths, 1)
    assert directory is None and "recording" in why
    assert np.isfinite(manifest.sample_rate_hz)
