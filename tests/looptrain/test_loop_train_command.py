"""``hhi-ml loop-train`` end to end on the tiny cohort: loop_train.json, the runs, the final model."""

import io
import json
import sys
from contextlib import redirect_stderr, redirect_stdout

import mlflow
import numpy as np
import pytest

ROUNDS = 2
# loop_train.json's round fields (the contract; also hhi_ml.looptrain.record.ROUND_KEYS)
ROUND_KEYS = ("round", "run_id", "samples", "r2_v", "r2_omega", "completed_fraction", "rms_force_n", "lag_ms",
              "curvature_corr")


def run_cli(args, root):
    """``hhi-ml …`` in this process: (exit code, stdout, stderr)."""
    from hhi_ml.cli import main

    out, err, code = io.StringIO(), io.StringIO(), 0
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HHI_ML_ROOT", str(root))
        mp.setattr(sys, "argv", list(sys.argv))
        with redirect_stdout(out), redirect_stderr(err):
            try:
                main([str(a) for a in args])
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def looped(labelled_dataset, tmp_path_factory):
    """Two rounds of a small mlp (3 epochs a round, warm-started) on P01 of the tiny cohort."""
    root = tmp_path_factory.mktemp("loop")
    uri = f"sqlite:///{root}/mlflow.db"
    code, out, err = run_cli(["loop-train", f"dataset.dir={labelled_dataset}", "data.participant=P01", "model=mlp",
                              "model.max_epochs=3", "model.net.hidden=[16,16]", f"loop.rounds={ROUNDS}",
                              "loop.warm_start=true", f"tracking.uri={uri}", f"tracking.artifacts={root}/art",
                              "tracking.log_plots=false", f"out={root}/out"], root)
    assert code == 0, err
    result = json.loads((root / "out" / "loop_train.json").read_text())
    return {"root": root, "uri": uri, "out": out, "result": result, "dataset": labelled_dataset}


def test_loop_train_json_has_every_round_and_the_references(looped):
    result = looped["result"]
    assert result["participant"] == "P01" and result["model"] == "mlp"
    assert [r["round"] for r in result["rounds"]] == list(range(ROUNDS + 1))
    for row in result["rounds"]:
        assert set(ROUND_KEYS) <= set(row)
        assert all(row[k] is not None for k in ("run_id", "samples", "r2_v", "r2_omega", "completed_fraction",
                                                "rms_force_n", "curvature_corr"))
        assert 0.0 <= row["completed_fraction"] <= 1.0 and row["rms_force_n"] > 0
    samples = [r["samples"] for r in result["rounds"]]
    assert samples[0] < samples[1] < samples[2]  # each round adds its rollouts to all earlier data
    assert result["rounds"][2]["rollout_samples"] > result["rounds"][1]["rollout_samples"] > 0
    refs = result["references"]
    assert refs["human"]["completed_fraction"] == 1.0 and 5.0 < refs["human"]["rms_force_n"] < 30.0
    assert refs["admittance"]["completed_fraction"] is not None and refs["admittance"]["rms_force_n"] > 0
    assert result["final_run_id"] == result["rounds"][-1]["run_id"]
    assert looped["out"].strip().splitlines()[-1] == f"run_id={result['final_run_id']}"


def test_no_held_out_trial_is_ever_rolled_out(looped):
    from hhi_ml.dataset.io import read_participant

    result = looped["result"]
    frame = read_participant(looped["dataset"], "P01", labelled=True)
    every = {f"{b}-{t}" for b, t in frame.groupby(["block", "trial"]).groups}
    held = set(result["held_out"])
    assert held and held < every
    for row in result["rounds"][1:]:
        walked = set(row["rolled_out"])
        assert walked == every - held  # every other trial walked, none held out
        assert row["rollouts"]["rollouts"] == len(walked)


def test_every_round_is_a_child_run_of_the_parent_with_its_metrics(looped):
    result = looped["result"]
    client = mlflow.MlflowClient(looped["uri"])
    parent = client.get_run(result["parent_run_id"])
    assert parent.info.status == "FINISHED" and parent.data.tags["role"] == "loop-train-parent"
    assert any(a.path == "loop_train.json" for a in client.list_artifacts(parent.info.run_id))
    history = client.get_metric_history(parent.info.run_id, "completed_fraction")
    assert sorted(m.step for m in history) == list(range(ROUNDS + 1))
    for row in result["rounds"]:
        run = client.get_run(row["run_id"])
        assert run.info.status == "FINISHED"
        assert run.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert run.data.tags["loop_rounds"] == str(row["round"]) and run.data.tags["loop_backend"] == "kinematic"
        assert run.data.metrics["test_r2_v"] == pytest.approx(row["r2_v"])
        assert run.data.metrics["cl_completed_fraction"] == pytest.approx(row["completed_fraction"])
        assert run.data.metrics["cl_rms_force_n"] == pytest.approx(row["rms_force_n"])
    final = client.get_run(result["final_run_id"])
    assert final.data.tags["loop_final"] == "true" and final.data.tags["loop_rounds"] == str(ROUNDS)


def test_the_final_decoder_is_a_model_like_any_other(looped):
    from hhi_ml.dataset.io import read_participant
    from hhi_ml.playback.session import held_out_trials
    from hhi_ml.tracking.models import load_decoder
    from hhi_ml.tracking.runs import configure

    result = looped["result"]
    root = looped["root"]
    configure(looped["uri"], f"{root}/art", "hhi-ml")
    decoder = load_decoder(f"runs:/{result['final_run_id']}/decoder")
    assert decoder.provenance["loop_rounds"] == ROUNDS and decoder.provenance["loop_backend"] == "kinematic"
    # playback's trials=test finds the same held-out trials the loop never walked
    held = held_out_trials(decoder, looped["dataset"], "P01")
    assert [f"{b}-{t}" for b, t in held] == result["held_out"]
    frame = read_participant(looped["dataset"], "P01", labelled=True).head(60)
    stream = decoder.stream()
    streamed = np.array([stream.push(x) for x in frame[list(decoder.inputs)].to_numpy()])
    batch = decoder.predict_frame(frame)[["v_pred", "omega_pred"]].to_numpy()
    ready = ~np.isnan(batch[:, 0])
    assert ready.sum() > 50 and np.allclose(streamed[ready], batch[ready], atol=1e-5)


@pytest.mark.parametrize("override, message", [
    ("loop.bogus=1", "loop.bogus"),
    ("loop.rounds=-1", "loop.rounds=-1: expected a whole number ≥ 0"),
    ("loop.sample_stride=0", "loop.sample_stride=0: expected a whole number ≥ 1"),
])
def test_a_bad_loop_key_is_one_line(labelled_dataset, tmp_path, override, message):
    code, _, err = run_cli(["loop-train", f"dataset.dir={labelled_dataset}", "data.participant=P01", "model=ridge",
                            override, f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
                            f"tracking.artifacts={tmp_path}/art", f"out={tmp_path}/out"], tmp_path)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and message in lines[0], err
    assert not (tmp_path / "out" / "loop_train.json").exists()
