"""A person's rollback during a retrain wins; two moves at once both reach the alias history.

Both races are made deterministic: the second writer acts at the exact point between the first
one's reading and its writing (a hook), instead of hoping the scheduler interleaves them.
"""

from __future__ import annotations

import json
import threading

import mlflow
import pytest

from hhi_ml.commands import registry as registry_command
from hhi_ml.config import compose, override
from hhi_ml.errors import HhiError
from hhi_ml.retrain import service
from hhi_ml.tracking import registry

from retrain_helpers import FAST, retrain, take


def _uri(store):
    return store[0].split("=", 1)[1]


def _person(store, action, version=None, reason="by hand"):
    """``hhi-ml registry <action>`` as a person runs it (composed here, run where the test says)."""
    extra = [] if version is None else [f"version={version}"]
    cfg = compose("registry", [f"action={action}", "participant=P01", override("reason", reason), store[0], store[2], *extra])
    return lambda: registry_command.run(cfg)


def test_a_rollback_made_while_a_retrain_trains_is_not_overwritten(cohort, store, tmp_path, monkeypatch):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    retrain(ds, store, *FAST)  # v1, promoted
    cl = registry.client(_uri(store))
    v1 = cl.get_model_version("decoder-P01", "1")
    cl.create_model_version("decoder-P01", source=v1.source, run_id=v1.run_id)  # v2: the same decoder, registered again
    _person(store, "promote", version=2, reason="try it")()

    rollback = _person(store, "rollback", reason="wobbly on the robot")
    judged = []

    def judge_then_a_person_rolls_back(*args, **kwargs):
        verdict = real_judge(*args, **kwargs)
        judged.append(verdict)
        rollback()  # alice: production v2 → v1, after the challenger was compared against v2, before its promotion
        return verdict

    real_judge = service.judge
    monkeypatch.setattr(service, "judge", judge_then_a_person_rolls_back)
    # a tolerance so the challenger (the same recipe on the same data as v2) certainly wins its comparison
    summary, _ = retrain(ds, store, *FAST, "retrain.force=[P01]", "retrain.tolerance=0.5")

    assert len(judged) == 1 and judged[0].champion_version == "2"  # compared against v2, which alice then left
    assert str(registry.production(cl, "decoder-P01").version) == "1"  # alice's rollback stands
    assert summary.lists()["kept"] == ["P01"] and summary.lists()["promoted"] == []
    reason = summary.outcomes[0].reason
    assert "is v1, not v2" in reason and "rollback by" in reason and "wobbly on the robot" in reason
    assert cl.get_model_version("decoder-P01", "3").tags["decision"] == "kept"
    history = registry.history(cl, "decoder-P01")
    assert [(e["action"], e["version"]) for e in history] == [("retrain", "1"), ("promote", "2"), ("rollback", "1")]

    again, _ = retrain(ds, store, *FAST)  # the kept v3 covers these data: nothing retrained, alice's choice stays
    assert again.lists()["unchanged"] == ["P01"] and str(registry.production(cl, "decoder-P01").version) == "1"


def test_two_moves_at_once_both_reach_the_history(store, monkeypatch):
    cl = registry.client(_uri(store))
    cl.create_registered_model("decoder-P01")
    for i in range(3):  # three versions; no decoder behind them is needed to move an alias
        cl.create_model_version("decoder-P01", source=f"{store[1].split('=', 1)[1]}/nowhere-{i}")
    _person(store, "promote", version=1)()
    second = _person(store, "promote", version=3, reason="bob, at the same moment")
    done, errors = threading.Event(), []

    def bob():
        try:
            second()
        except Exception as exc:  # reported below, not lost in the thread
            errors.append(exc)
        finally:
            done.set()

    real_set_tag = mlflow.MlflowClient.set_registered_model_tag
    started = []

    def set_tag_after_bob(self, name, key, value):
        if key == registry.HISTORY and not started:  # carol has read the history, not written it yet
            started.append(threading.Thread(target=bob))
            started[0].start()
            done.wait(0.5)  # bob's move may finish now — unless carol's lock makes him wait
        return real_set_tag(self, name, key, value)

    monkeypatch.setattr(mlflow.MlflowClient, "set_registered_model_tag", set_tag_after_bob)
    _person(store, "promote", version=2, reason="carol")()
    started[0].join(timeout=30)
    assert done.is_set() and not errors, errors
    assert str(registry.production(cl, "decoder-P01").version) == "3"  # bob's move came last
    history = json.loads(cl.get_registered_model("decoder-P01").tags[registry.HISTORY])  # three moves: one page
    assert [(e["action"], e["version"]) for e in history] == [("promote", "1"), ("promote", "2"), ("promote", "3")]


def test_a_full_history_page_is_archived_not_dropped(store, monkeypatch):
    monkeypatch.setattr(registry, "HISTORY_CHARS", 450)  # a page of about two moves instead of about thirty
    cl = registry.client(_uri(store))
    cl.create_registered_model("decoder-P01")
    for i in range(2):
        cl.create_model_version("decoder-P01", source=f"{store[1].split('=', 1)[1]}/nowhere-{i}")
    moves = ["1", "2", "1", "2", "1", "2", "1"]
    for version in moves:
        registry.promote(cl, "P01", version, by="dana", why="bench test of the handle", lock_dir=".", timeout_s=5)
    tags = cl.get_registered_model("decoder-P01").tags
    assert [e["version"] for e in registry.history(cl, "decoder-P01")] == moves  # every move, oldest first
    assert f"{registry.HISTORY}.2" in tags and all(len(v) <= 450 for k, v in tags.items() if k.startswith(registry.HISTORY))


def test_a_move_waits_for_the_registry_lock_and_says_who_holds_it(store):
    cl = registry.client(_uri(store))
    cl.create_registered_model("decoder-P01")
    cl.create_model_version("decoder-P01", source=f"{store[1].split('=', 1)[1]}/nowhere")
    held = registry.write_lock(_uri(store), "P01", ".")
    assert held.try_acquire() and held.path.name == "mlflow.db.registry-P01.lock"  # beside the SQLite store
    try:
        cfg = compose("registry", ["action=promote", "participant=P01", "lock_timeout_s=0.2", store[0]])
        with pytest.raises(HhiError, match=r"registry lock stayed held for 0\.2 s \(pid \d+ on .*\); another promote"):
            registry_command.run(cfg)
        assert registry.production(cl, "decoder-P01") is None
    finally:
        held.release()
    registry_command.run(cfg)
    assert str(registry.production(cl, "decoder-P01").version) == "1"


def test_a_retrain_that_cannot_take_the_registry_lock_keeps_its_challenger(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    held = registry.write_lock(_uri(store), "P01", ".")
    assert held.try_acquire()  # a person's rollback that hangs (a slow server, a stopped terminal)
    try:
        summary, _ = retrain(ds, store, *FAST, "retrain.registry_lock_timeout_s=0.2")
    finally:
        held.release()
    assert summary.lists()["kept"] == ["P01"] and "registry lock stayed held" in summary.outcomes[0].reason
    cl = registry.client(_uri(store))
    assert registry.production(cl, "decoder-P01") is None and cl.get_model_version("decoder-P01", "1").tags["decision"] == "kept"
