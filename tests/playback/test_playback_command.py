"""``hhi-ml playback`` end to end on a tiny cohort, and the study's Q3 on it."""

import json

import mlflow
import pytest

from hhi_ml.config import compose
from hhi_ml.errors import HhiError
from hhi_ml.playback.session import ROW_KEYS


@pytest.fixture(scope="module")
def store(labelled_dataset, tmp_path_factory):
    """A ridge decoder of P01 in a fresh MLflow store: (dataset, tracking overrides, run id, root)."""
    from hhi_ml.training import train_decoder

    root = tmp_path_factory.mktemp("playback")
    tracking = [f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifacts={root}/artifacts"]
    cfg = compose("train", [f"dataset.dir={labelled_dataset}", "data.participant=P01", "model=ridge",
                            "data.window=false", "trainer.threads=1", "tracking.log_plots=false", *tracking])
    result = train_decoder(cfg)
    return labelled_dataset, tracking, result.run_id, root


def playback(store, *overrides):
    from hhi_ml.commands import playback as command

    dataset, tracking, run_id, root = store
    cfg = compose("playback", [f"model_uri={run_id}", f"dataset.dir={dataset}", "data.participant=P01", *tracking,
                               "figures=1", *overrides])
    return json.loads(command.run(cfg).read_text())


def test_open_loop_writes_every_trial_with_its_measures_and_logs_a_q3_run(store, tmp_path):
    result = playback(store, f"out={tmp_path}/open")
    assert result["mode"] == "open_loop" and result["backend"] == "kinematic"
    assert len(result["trials"]) == 4  # all of P01's trials, held-out ones first
    labels_of = {(r["block"], r["trial"]): r for r in result["references"]["labels"]}
    wheel_speed_max = compose("playback").robot.wheel_speed_max  # the robot's limit, from its config
    for row in result["trials"]:
        assert set(ROW_KEYS) <= set(row)
        assert row["completed"] is None and row["rms_force_n"] is None
        # a ridge decoder (held-out R² ≈ 0.85) retraces the handle's turns (measured 0.95–0.98; chance ≈ 0)
        assert row["curvature_corr"] > 0.9 and row["path_rmse_m"] < 2.5  # measured ≤ 1.75 m on ≈ 10 m walks
        # … but not its speed as closely as the labels it learnt from (measured 0.04–0.06 against 0.006–0.008)
        labels = labels_of[(row["block"], row["trial"])]
        assert labels["speed_dtw"] < row["speed_dtw"] < 0.2
        assert row["peak_wheel_speed"] <= wheel_speed_max * (1 + 1e-9)  # the shaper's limit holds
        # the fraction of shaped samples is the union of the limits' fractions
        parts = [row[k] for k in ("limited_wheel_speed", "limited_accel_v", "limited_accel_omega", "limited_jerk_v",
                                  "limited_jerk_omega", "limited_invalid")]
        assert max(parts) - 1e-9 <= row["limited_fraction"] <= min(1.0, sum(parts)) + 1e-9
    summary = result["summary"]
    assert summary["heading_agreement"] > 0.7  # measured 0.83; a decoder turning at random agrees on half the turns
    assert summary["trials"] == 4 and "curvature_corr" in summary
    labels = summary["references"]["labels"]
    assert labels["curvature_corr"] > 0.9  # the labels' own twist retraces the handle path's turns
    assert (tmp_path / "open" / "figures").is_dir() and len(list((tmp_path / "open" / "figures").iterdir())) == 1
    _, tracking, _, root = store
    client = mlflow.MlflowClient(f"sqlite:///{root}/mlflow.db")
    run = client.get_run(result["run_id"])
    assert run.info.status == "FINISHED" and run.data.tags["question"] == "q3"
    assert run.data.tags["backend"] == "kinematic" and "curvature_corr" in run.data.metrics
    assert any(a.path == "figures" for a in client.list_artifacts(result["run_id"]))


def test_closed_loop_has_the_references_and_the_other_cases(store, tmp_path):
    _, _, run_id, _ = store
    result = playback(store, f"out={tmp_path}/closed", "mode=closed_loop", "trials=1",
                      "closed_loop.new_leader=[P02]", f"closed_loop.decoders=[{run_id}]")
    (row,) = result["trials"]
    assert set(ROW_KEYS) <= set(row)
    refs = result["summary"]["references"]
    assert refs["human"]["completed_fraction"] == 1.0  # the simulated human follows its own leader
    assert 5.0 < refs["human"]["rms_force_n"] < 30.0
    # the decoder in the loop completes the trial as the human does, with more force on the handle than the
    # human follower needs but within partnered stepping's published 10–30 N (measured 23.4 N against 10.4 N)
    assert row["completed"] is True and row["progress"] == 1.0 and row["lost_at_s"] is None
    assert refs["human"]["rms_force_n"] < row["rms_force_n"] < result["published"]["partnered_stepping_force_n"][1]
    assert "rms_force_n" in refs["admittance"] and result["admittance"]["damping"] > 0
    assert set(result["cases"]["new_leader"]) == {"P02"} and set(result["cases"]["decoders"]) == {run_id}
    # behind the new leader, the same references walk the same loop: a force ratio and curvature r are measured there
    new = result["cases"]["new_leader"]["P02"]["summary"]
    assert set(new["references"]) == {"human", "admittance"}
    assert new["references"]["human"]["completed_fraction"] == 1.0 and new["curvature_corr"] is not None
    assert new["references"]["human"]["rms_force_n"] != refs["human"]["rms_force_n"]  # another leader's arm and pace
    assert result["published"]["partnered_stepping_force_n"] == [10.0, 30.0]


def test_user_errors_name_the_key(store, tmp_path, cli):
    with pytest.raises(HhiError, match="trials: block 9 trial 9"):
        playback(store, f"out={tmp_path}/x", "trials=[9-9]")
    with pytest.raises(HhiError, match="mode="):
        playback(store, f"out={tmp_path}/x", "mode=sideways")
    dataset, tracking, run_id, root = store
    proc = cli(["playback", f"model={run_id}", f"dataset.dir={dataset}", "data.participant=P07", *tracking,
                f"out={tmp_path}/y"], root)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "P07" in proc.stderr
