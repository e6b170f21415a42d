"""One retrain: scan, find who needs a decoder, train each under its lock, compare, promote, summarise.

Per participant that needs one (:mod:`hhi_ml.retrain.changes`), under its lock
(:mod:`hhi_ml.retrain.lock`) and after checking again that it still does: compose the recipe
(:mod:`hhi_ml.retrain.recipe`), train it as a child run of this retrain's parent run
(``tracking.register=true`` registers the next version of ``decoder-<participant>``), tag the
version with its data hash, recipe, delay and held-out metrics, score the champion on the
challenger's held-out trials (:mod:`hhi_ml.retrain.champion`) and move ``production`` only if
the rule says so. A training that raises leaves its run FAILED (and a failed run is recorded
when it broke off before one was opened), the alias where it was, and the next participant goes
on; only then is the retrain's exit code non-zero.
"""

from __future__ import annotations

import math
import re
import time
import uuid
from pathlib import Path
from typing import Callable

from omegaconf import DictConfig, OmegaConf

from hhi_ml.config import to_primitive
from hhi_ml.errors import HhiError
from hhi_ml.retrain.champion import judge, mean_baseline
from hhi_ml.retrain.changes import status
from hhi_ml.retrain.lock import ParticipantLock
from hhi_ml.retrain.recipe import compose_recipe, load_results, recipe_for
from hhi_ml.retrain.sources import Participant, scan
from hhi_ml.retrain.summary import Outcome, Summary
from hhi_ml.tracking import registry


def redact(uri: str) -> str:
    """A store URI without its password (summaries and logs may show it)."""
    return re.sub(r"(//[^:/@]+):[^@/]*@", r"\1:***@", uri)


def _error(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return text if isinstance(exc, HhiError) else f"{type(exc).__name__}: {text}"


def _forced(value, participants: list[Participant]) -> set[str]:
    if value is True:
        return {p.id for p in participants}
    if value in (None, False):
        return set()
    if isinstance(value, str):
        value = [value]
    forced = {str(p) for p in value}
    unknown = forced - {p.id for p in participants}
    if unknown:
        raise HhiError(f"retrain.force: unknown participant {', '.join(sorted(unknown))}")
    return forced


def _number(rt: DictConfig, key: str, expected: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    value = rt.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
        raise HhiError(f"retrain.{key}={value!r}: expected {expected}")
    return float(value)


class Retrain:
    def __init__(self, cfg: DictConfig, *, log: Callable[[str], None] = print, callbacks: list | None = None):
        from hhi_ml.tracking.runs import configure

        self.cfg, self.rt, self.log, self.callbacks = cfg, cfg.retrain, log, callbacks
        self.uri = str(cfg.tracking.uri)
        self.tolerance = float(self.rt.tolerance)
        if not self.tolerance >= 0:
            raise HhiError(f"retrain.tolerance={self.rt.tolerance}: expected a number ≥ 0 (R² the challenger may lose)")
        self.min_r2 = _number(self.rt, "min_r2", "a held-out R² ≤ 1 every output must reach", hi=1.0)
        self.write_timeout_s = _number(self.rt, "registry_lock_timeout_s", "seconds ≥ 0", lo=0.0)
        datasets = [cfg.dataset.dir, *(self.rt.get("datasets") or [])]
        self.participants = scan(datasets, cfg.dataset.get("participants", "all"))
        self.forced = _forced(OmegaConf.to_object(self.rt.force) if OmegaConf.is_config(self.rt.force)
                              else self.rt.force, self.participants)
        self.q2 = load_results(self.rt.delay.results) if self.rt.delay.get("results") else None
        self.experiment_id = configure(self.uri, str(cfg.tracking.artifacts), str(cfg.tracking.experiment))
        self.client = registry.client(self.uri)
        self.id = uuid.uuid4().hex[:12]
        self.summary = Summary(redact(self.uri), sorted({str(p.dataset_dir) for p in self.participants}))
        self.since_ms = int(self.summary.started * 1000)
        self._parent: str | None = None

    # -- the run -----------------------------------------------------------------------
    def run(self) -> Summary:
        self.log(f"retrain: {len(self.participants)} participants in {', '.join(self.summary.datasets)}; "
                 f"store {self.summary.tracking_uri}")
        todo = []
        for p in self.participants:
            if p.error:
                self._failed(p, p.error)
                continue
            st = status(self.client, p, force=p.id in self.forced)
            if st.train:
                todo.append(p)
            else:
                self._unchanged(p, st.reason)
        waiting = []
        try:
            for p in todo:
                lock = ParticipantLock(self.uri, p.id, str(self.rt.lock_dir))
                if lock.try_acquire():
                    with lock:
                        self.handle(p)
                else:
                    self.log(f"  {p.id}: another retrain is training it ({lock.owner()}); coming back to it")
                    waiting.append((p, lock))
            for p, lock in waiting:
                if not lock.acquire(float(self.rt.lock_timeout_s)):
                    self._failed(p, f"its lock {lock.path} stayed held for retrain.lock_timeout_s="
                                    f"{self.rt.lock_timeout_s} s ({lock.owner()})")
                    continue
                with lock:
                    self.handle(p)
        finally:
            self.close()
        return self.summary

    def handle(self, p: Participant) -> None:
        """Train, register, compare and maybe promote one participant (its lock held)."""
        st = status(self.client, p, force=p.id in self.forced, since_ms=self.since_ms)  # again, under the lock
        if not st.train:
            self._unchanged(p, st.reason)
            return
        self.log(f"  {p.id}: {st.state} ({st.reason})")
        try:
            recipe = recipe_for(self.cfg, p, self.q2)
            train_cfg = compose_recipe(recipe)
        except HhiError as exc:
            self._failed(p, str(exc), record=True)
            return
        delay = "data.delay_ms of the recipe" if recipe.delay_ms is None else f"{recipe.delay_ms:g} ms"
        self.log(f"  {p.id}: training {recipe.model} ({recipe.source}), delay {delay} ({recipe.delay_source})")
        from hhi_ml.training import train_decoder

        tags = {"retrain": self.id, "role": "retrain-challenger", "participant_data_hash": p.data_hash,
                "retrain_state": st.state}
        started = time.perf_counter()
        try:
            result = train_decoder(train_cfg, parent_run_id=self.parent(), extra_tags=tags, callbacks=self.callbacks)
        except Exception as exc:  # the run, if one was opened, ended FAILED; the alias is untouched
            self._failed(p, f"training failed: {_error(exc)}", record=True, run_id=self._run_of(p))
            return
        try:
            self._register(p, st, recipe, train_cfg, result, time.perf_counter() - started)
        except Exception as exc:
            self._failed(p, f"trained (run {result.run_id}) but not compared: {_error(exc)}", run_id=result.run_id)

    def _register(self, p: Participant, st, recipe, train_cfg, result, seconds: float) -> None:
        from hhi_ml.tracking.models import load_decoder

        cl, name = self.client, registry.model_name(p.id)
        mv = registry.version_of_run(cl, name, result.run_id)
        if mv is None:
            raise HhiError(f"run {result.run_id} registered no version of {name}")
        shown = [o for o in recipe.overrides if not o.startswith(("tracking.", "hydra."))]  # no store credentials
        metrics = {k: v for k, v in result.metrics.items() if k.startswith("test_")}
        registry.tag_version(cl, name, mv.version, {
            "data_hash": p.data_hash, "dataset_dir": str(p.dataset_dir), "model": recipe.model,
            "recipe": recipe.source, "delay_ms": f"{result.decoder.delay_ms:g}", "delay_source": recipe.delay_source,
            "train_overrides": shown, "config_uri": f"runs:/{result.run_id}/config.json", "retrain": self.id, **metrics})
        try:
            champion, error = (load_decoder(f"models:/{name}/{st.production.version}"), None) if st.production else (None, None)
        except HhiError as exc:
            champion, error = None, str(exc)
        split = to_primitive(train_cfg.data.split)
        baseline = mean_baseline(result.decoder, result.datamodule.train)
        verdict = judge(result.decoder, str(p.dataset_dir), p.id, split, champion,
                        str(st.production.version) if st.production else None, self.tolerance, error,
                        baseline_decoder=baseline, min_r2=self.min_r2)
        self._decide(p, name, mv, verdict)
        decision = "promoted" if verdict.promote else "kept"
        cl.set_tag(result.run_id, "decision", decision)
        where = f"production → v{mv.version}" if verdict.promote else "production not moved by this retrain"
        self.log(f"  {p.id}: {name} v{mv.version} {decision} — {verdict.reason}; {where}")
        self.summary.add(Outcome(p.id, "trained", decision, verdict.reason, {
            "version": int(mv.version), "run_id": result.run_id, "model": recipe.model, "recipe": recipe.source,
            "delay_ms": result.decoder.delay_ms, "delay_source": recipe.delay_source, "data_hash": p.data_hash,
            "state": st.state, "challenger_score": verdict.challenger, "champion_score": verdict.champion,
            "champion_version": verdict.champion_version, "min_r2": self.min_r2,
            **{f"baseline_r2_{o}": r2 for o, r2 in verdict.baseline.items()}, "seconds": round(seconds, 2), **metrics}))

    def _decide(self, p: Participant, name: str, mv, verdict) -> None:
        """Promote by compare-and-set, or keep; the decision is written on the version either way.

        Under the registry write lock, production moves only if it still holds the version the
        challenger was compared against (``verdict.champion_version``, None: still unset); a
        person's move meanwhile, or a lock that stays held, keeps the challenger (fail safe)."""
        tags = lambda decision: {**verdict.tags, "decision": decision, "decision_reason": verdict.reason}  # noqa: E731
        if verdict.promote:
            try:
                with registry.writing(self.client, p.id, str(self.rt.lock_dir), self.write_timeout_s) as lock:
                    registry.move_production(self.client, name, mv.version, lock=lock, action="retrain",
                                             by=registry.user(), why=f"hhi-ml retrain {self.id}: {verdict.reason}",
                                             tags=tags("promoted"), expected=verdict.champion_version)
                return
            except HhiError as exc:  # registry.Moved, or the lock stayed held
                verdict.promote = False
                verdict.reason += (f"; but {exc} — a move made while this retrain trained is not overridden, not "
                                   f"promoted" if isinstance(exc, registry.Moved) else f"; not promoted: {exc}")
        registry.tag_version(self.client, name, mv.version, tags("kept"))

    # -- bookkeeping -------------------------------------------------------------------
    def parent(self) -> str:
        """This retrain's parent run, opened when the first participant is trained."""
        if self._parent is None:
            from hhi_ml.tracking.runs import git_commit

            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(self.summary.started))
            self._parent = self.client.create_run(self.experiment_id, run_name=f"retrain-{stamp}", tags={
                "role": "retrain-parent", "question": "retrain", "retrain": self.id, "git_commit": git_commit(),
                "by": registry.user()}).info.run_id
            self.summary.parent_run_id = self._parent
        return self._parent

    def _run_of(self, p: Participant) -> str | None:
        found = self.client.search_runs([self.experiment_id], f"tags.retrain = '{self.id}' and tags.participant = "
                                        f"'{p.id}' and tags.role = 'retrain-challenger'", max_results=1)
        return found[0].info.run_id if found else None

    def _failed(self, p: Participant, reason: str, *, record: bool = False, run_id: str | None = None) -> None:
        """Report ``p`` failed; tag its run with the error, or record a FAILED run if none was opened."""
        self.log(f"  {p.id}: FAILED — {reason}")
        try:
            if run_id is None and record:
                run_id = self.client.create_run(self.experiment_id, run_name=f"retrain-{p.id}-failed", tags={
                    "retrain": self.id, "role": "retrain-challenger", "participant": p.id, "question": "retrain",
                    "participant_data_hash": p.data_hash or "", "mlflow.parentRunId": self.parent()}).info.run_id
                self.client.set_terminated(run_id, status="FAILED")
            if run_id is not None:
                self.client.set_tag(run_id, "retrain_error", reason[:4000])
                self._mark_version_failed(p, run_id)
        except Exception as exc:  # the store itself is failing: the summary still says it all
            self.log(f"  {p.id}: could not record the failure in the store ({_error(exc)})")
        self.summary.add(Outcome(p.id, "failed", None, reason, {"run_id": run_id, "data_hash": p.data_hash}))

    def _mark_version_failed(self, p: Participant, run_id: str) -> None:
        name = registry.model_name(p.id)
        mv = registry.version_of_run(self.client, name, run_id) if registry.exists(self.client, name) else None
        if mv is not None:
            registry.tag_version(self.client, name, mv.version, {"decision": "failed"})

    def _unchanged(self, p: Participant, reason: str) -> None:
        self.log(f"  {p.id}: unchanged — {reason}; nothing to do")
        self.summary.add(Outcome(p.id, "unchanged", None, reason, {"data_hash": p.data_hash}))

    def close(self) -> None:
        self.summary.finished = time.time()
        if self._parent is not None:
            self.client.log_dict(self._parent, self.summary.to_json(), "retrain_summary.json")
            self.client.set_terminated(self._parent, status="FAILED" if self.summary.failed else "FINISHED")


def run_retrain(cfg: DictConfig, *, log: Callable[[str], None] = print, callbacks: list | None = None) -> Summary:
    """Retrain what needs it (see the module docstring); ``callbacks`` go to every neural fit."""
    return Retrain(cfg, log=log, callbacks=callbacks).run()


def summary_dir(cfg: DictConfig) -> Path:
    return Path(str(cfg.retrain.out_dir))
