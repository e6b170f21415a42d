"""hhi-ml retrain: only new or changed participants are trained; production moves only for a better challenger."""

from __future__ import annotations

import json

import lightning as L
import pandas as pd
import pytest

from hhi_ml.commands import retrain as retrain_command
from hhi_ml.config import compose
from hhi_ml.dataset.io import participant_path
from hhi_ml.errors import HhiError
from hhi_ml.retrain.sources import content_hash
from hhi_ml.tracking import registry
from hhi_ml.tracking.models import load_decoder
from hhi_ml.training import score

from retrain_helpers import FAST, add, drop_last_trial, retrain, take, write_thesis_files


def _client(store):
    return registry.client(store[0].split("=", 1)[1])


def test_a_new_participant_is_trained_and_then_nothing(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01", "P02", "P03"])
    first, _ = retrain(ds, store, *FAST)
    assert first.lists()["promoted"] == ["P01", "P02", "P03"]

    add(cohort, ds, "P04")  # a new participant recorded
    summary, lines = retrain(ds, store, *FAST)
    assert summary.lists() == {"trained": ["P04"], "promoted": ["P04"], "kept": [], "failed": [],
                               "unchanged": ["P01", "P02", "P03"]}
    assert any("P01: unchanged" in line and "nothing to do" in line for line in lines)  # says so
    cl = _client(store)
    v = registry.production(cl, "decoder-P04")
    assert str(v.version) == "1" and v.tags["data_hash"] == content_hash(ds, "P04", 100.0)
    assert v.tags["model"] == "ridge" and v.tags["action"] == "retrain" and float(v.tags["test_r2_v"]) > 0.3
    run = cl.get_run(v.run_id)
    assert run.data.tags["participant_data_hash"] == v.tags["data_hash"] and run.info.status == "FINISHED"
    assert cl.get_run(run.data.tags["mlflow.parentRunId"]).data.tags["role"] == "retrain-parent"

    again, _ = retrain(ds, store, *FAST)
    assert again.lists()["trained"] == [] and again.lists()["unchanged"] == ["P01", "P02", "P03", "P04"]
    assert [len(registry.versions(cl, f"decoder-P0{i}")) for i in range(1, 5)] == [1, 1, 1, 1]


def test_the_participant_whose_data_changed_is_retrained_and_a_worse_challenger_is_kept(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01", "P02"])
    retrain(ds, store, *FAST)
    drop_last_trial(ds, "P02")
    summary, _ = retrain(ds, store, "model=mean", "tracking.log_plots=false")  # the floor: worse than ridge
    assert summary.lists() == {"trained": ["P02"], "promoted": [], "kept": ["P02"], "failed": [], "unchanged": ["P01"]}
    cl = _client(store)
    assert str(registry.production(cl, "decoder-P02").version) == "1"  # production stays
    challenger = cl.get_model_version("decoder-P02", "2")
    tags = challenger.tags
    assert tags["decision"] == "kept" and tags["champion_version"] == "1" and "promote iff" in tags["promotion_rule"]
    assert float(tags["champion_score"]) > float(tags["challenger_score"])
    # the champion was scored on the challenger's held-out trials, by the same procedure
    champion = load_decoder("models:/decoder-P02/1")
    champion.provenance = {**champion.provenance, "split": json.loads(tags["heldout_split"])}
    metrics, _, _ = score(champion, str(ds), "P02", "test")
    assert float(tags["champion_score"]) == pytest.approx((metrics["test_r2_v"] + metrics["test_r2_omega"]) / 2, rel=1e-5)
    assert summary.outcomes[-1].details["champion_score"] == pytest.approx(float(tags["champion_score"]), rel=1e-5)


LOCKS = {"lock_dir": "unused: a SQLite store keeps its locks beside it", "timeout_s": 5.0}


def test_a_better_challenger_is_promoted_and_production_can_be_moved_back(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    first, _ = retrain(ds, store, "model=mean", "tracking.log_plots=false")
    assert first.lists()["kept"] == ["P01"]  # the mean is the floor, not above it; a person may still promote it
    cl = _client(store)
    registry.promote(cl, "P01", "1", by="carol", why="a champion to beat", **LOCKS)
    summary, _ = retrain(ds, store, *FAST, "retrain.force=[P01]")
    assert summary.lists()["promoted"] == ["P01"]
    v2 = registry.production(cl, "decoder-P01")
    assert str(v2.version) == "2" and float(v2.tags["challenger_score"]) >= float(v2.tags["champion_score"])
    assert "champion v1" in v2.tags["why"]

    version, previous = registry.rollback(cl, "P01", None, by="alice", why="wobbly on the robot", **LOCKS)
    assert (version, previous) == ("1", "2")
    v1 = registry.production(cl, "decoder-P01")
    assert (v1.tags["by"], v1.tags["why"], v1.tags["action"]) == ("alice", "wobbly on the robot", "rollback")
    assert cl.get_model_version("decoder-P01", "2").tags["rolled_back_by"] == "alice"
    registry.promote(cl, "P01", "2", by="bob", why="fixed the gain", **LOCKS)
    history = registry.history(cl, "decoder-P01")
    assert [(e["action"], e["version"]) for e in history] == [("promote", "1"), ("retrain", "2"), ("rollback", "1"),
                                                               ("promote", "2")]
    again, _ = retrain(ds, store, *FAST)  # a person's choice is not undone: the data have not changed
    assert again.lists()["unchanged"] == ["P01"] and str(registry.production(cl, "decoder-P01").version) == "2"


class Broken(L.Callback):
    def on_train_epoch_end(self, trainer, module):
        raise RuntimeError("the GPU caught fire")


def test_a_failed_training_marks_its_run_failed_and_leaves_the_alias(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    mlp = ["model=mlp", "model.max_epochs=5", "tracking.log_plots=false"]
    retrain(ds, store, *mlp)
    drop_last_trial(ds, "P01")
    summary, lines = retrain(ds, store, *mlp, callbacks=[Broken()])
    assert summary.lists()["failed"] == ["P01"] and summary.lists()["trained"] == []
    assert "the GPU caught fire" in summary.outcomes[0].reason
    cl = _client(store)
    assert str(registry.production(cl, "decoder-P01").version) == "1" and len(registry.versions(cl, "decoder-P01")) == 1
    run = cl.get_run(summary.outcomes[0].details["run_id"])
    assert run.info.status == "FAILED" and "caught fire" in run.data.tags["retrain_error"]
    assert cl.get_run(summary.parent_run_id).info.status == "FAILED"

    fixed, _ = retrain(ds, store, *mlp)  # the data are still new to every version: tried again
    assert fixed.lists()["trained"] == ["P01"] and fixed.lists()["failed"] == []


def test_a_training_that_cannot_start_is_recorded_failed(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    summary, _ = retrain(ds, store, *FAST, "retrain.train_overrides=['data.outputs=[v,nope]']")
    assert summary.lists()["failed"] == ["P01"] and "nope" in summary.outcomes[0].reason
    run = _client(store).get_run(summary.outcomes[0].details["run_id"])
    assert run.info.status == "FAILED" and "nope" in run.data.tags["retrain_error"]


def test_config_errors_name_the_key(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    with pytest.raises(HhiError, match=r"retrain\.delay\.results=.*missing\.json: cannot read it"):
        retrain(ds, store, *FAST, f"retrain.delay.results={tmp_path}/missing.json")
    with pytest.raises(HhiError, match=r"dataset\.participants: unknown participant P09"):
        retrain(ds, store, *FAST, "dataset.participants=[P09]")
    summary, _ = retrain(ds, store, *FAST, "retrain.train_overrides=['data.split.kind=thesis']")
    assert "held-out trials" in summary.outcomes[0].reason and summary.failed == ["P01"]


def test_a_raw_recording_folder_is_imported_and_its_participant_trained_once(cohort, store, tmp_path, capsys):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    raw = write_thesis_files(pd.read_parquet(participant_path(cohort, "P02")), tmp_path / "raw" / "P02", 2)
    entry = f"retrain.raw=[{{format: thesis, input: '{raw}', dataset: '{tmp_path / 'imported'}', participant: P07}}]"
    cfg = compose("retrain", [f"dataset.dir={ds}", *store, *FAST, entry])
    first = retrain_command.run(cfg)
    assert first.lists()["trained"] == ["P01", "P07"]
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["promoted"] == ["P01", "P07"]
    again = retrain_command.run(cfg)  # imported again: the same samples, the same hash
    assert again.lists()["unchanged"] == ["P01", "P07"] and again.lists()["trained"] == []
