"""Hyperparameter sweeps: Optuna from Python, each trial a tracked train job.

A sweep is an Optuna study (TPE sampler, median pruner) in a SQLAlchemy storage and a parent
MLflow run; each trial composes conf/train.yaml with Hydra's compose API (the sweep's own
model/data/… choices, then the trial's sampled values) and is trained by
:func:`~hhi_ml.training.train_decoder` as a child run. The objective is the best validation loss
— never a test metric, which would leak the test set into the choice; test metrics are kept as
trial attributes to read, not to select on. ``n_trials`` is a total over every run and worker:
starting a sweep again only tops it up, with the overrides it was started with (other data or
another budget would make its trials incomparable). The best trial is written as an
``experiment/`` config that trains what it trained (:mod:`hhi_ml.tuning.winners`). One trial's
objective: :mod:`hhi_ml.tuning.trial`.
"""

from __future__ import annotations

import logging
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import optuna
from omegaconf import DictConfig, OmegaConf

from hhi_ml.config import model_choice, train_overrides
from hhi_ml.errors import HhiError
from hhi_ml.tracking.runs import shared_write
from hhi_ml.tuning.pruning import OptunaPruning
from hhi_ml.tuning.space import check_keys, parse_space
from hhi_ml.tuning.storage import count_states, open_storage, redact
from hhi_ml.tuning.trial import (Objective, QuietSurplus, SurplusTrial, SweepPlan, compose_trial, hydra_value,
                                 validation_loss)
from hhi_ml.tuning.winners import is_bookkeeping, train_command, train_composition, winner_dir, write_best

__all__ = ["OptunaPruning", "SweepResult", "hydra_value", "parse_space", "run_sweep", "validation_loss"]

# Failed trials do not count towards the total: a resumed sweep runs them again.
COUNTED = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


def check_resume(study: optuna.Study, base: Sequence[str]) -> None:
    """A study keeps the train overrides it was started with: trials on other data do not compare."""
    ours = [o for o in base if not is_bookkeeping(o)]
    theirs = study.user_attrs.get("train_overrides")
    if theirs is None:
        study.set_user_attr("train_overrides", ours)
    elif list(theirs) != ours:
        gone, new = [o for o in theirs if o not in ours], [o for o in ours if o not in theirs]
        raise HhiError(f"sweep.name={study.study_name}: its study was started with {' '.join(gone) or '(no such override)'}"
                       f", this sweep has {' '.join(new) or '(none of them)'}; give the same overrides to top it "
                       f"up, or another sweep.name for a new study")


def parent_run(client, experiment_id: str, name: str, tags: Mapping[str, str]) -> str:
    """The sweep's parent run, found again by its tags on resume (and by a second worker)."""
    from hhi_ml.tracking.runs import git_commit

    query = f"tags.sweep = '{name}' and tags.role = 'sweep-parent'"
    order = ["attributes.start_time ASC"]
    found = client.search_runs([experiment_id], query, order_by=order, max_results=1)
    if found:
        run_id = found[0].info.run_id
        client.update_run(run_id, status="RUNNING")
        return run_id
    ours = client.create_run(experiment_id, run_name=f"sweep-{name}", tags={
        **tags, "sweep": name, "role": "sweep-parent", "question": "sweep", "git_commit": git_commit()}).info.run_id
    # Two workers starting together may both create one: keep the earliest, drop ours if it lost.
    first = client.search_runs([experiment_id], query, order_by=order, max_results=1)[0].info.run_id
    if first != ours:
        client.delete_run(ours)
    return first


@dataclass
class SweepResult:
    name: str
    parent_run_id: str
    ran: list[int]                 # trial numbers this invocation ran
    counts: dict[str, int]         # trial states in the study at the end
    best_value: float | None
    best_trial: int | None
    best_path: Path | None
    train_command: str | None = None  # how to train the best: `hhi-ml train experiment=best_<name>` (+ …)


def run_sweep(cfg: DictConfig, *, pruner: optuna.pruners.BasePruner | None = None,
              log: Callable[[str], None] = print) -> SweepResult:
    """Run (or top up) the sweep ``cfg.sweep`` over ``cfg.hparams_search``; ``pruner`` replaces the median pruner."""
    import mlflow

    from hhi_ml.tracking.runs import configure

    plan = _plan(cfg)
    study = _open_study(cfg, plan, pruner)
    experiment_id = configure(cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment)
    client = mlflow.MlflowClient(cfg.tracking.uri)
    parent = _parent(cfg, plan, client, experiment_id)
    ran: list[int] = []
    status = "FINISHED"
    try:
        _top_up(study, plan, cfg.sweep, client, parent, ran, log)
    except KeyboardInterrupt:
        status = "KILLED"
        raise
    except BaseException:
        status = "FAILED"
        raise
    finally:  # the best so far is written and the parent run ended, however this worker stops
        counts, best, best_path = _close(study, plan, client, parent, status)
    if best is None:
        log(f"sweep {plan.name}: no trial has completed yet, so no best config")
        return SweepResult(plan.name, parent, ran, counts, None, None, None)
    log(f"sweep {plan.name}: best trial {best.number}, val_loss={best.value:.4g} → {best_path}")
    return SweepResult(plan.name, parent, ran, counts, float(best.value), best.number, best_path,
                       train_command(best_path))


def _plan(cfg: DictConfig) -> SweepPlan:
    hs, sw = cfg.hparams_search, cfg.sweep
    name = str(sw.name)
    if not NAME.match(name):
        raise HhiError(f"sweep.name={name!r}: use letters, digits, '_', '.' and '-' (it names a config file)")
    total = int(sw.n_trials)
    if total < 0:
        raise HhiError(f"sweep.n_trials={total}: expected a number ≥ 0")
    direction = str(hs.get("direction", "minimize"))
    if direction != "minimize":
        raise HhiError(f"hparams_search.direction={direction!r}: the objective is a validation loss, so minimize")
    best_dir = winner_dir(cfg)  # a bad one is refused before any trial runs
    space = parse_space(OmegaConf.to_container(hs.params, resolve=True))
    base = train_overrides(cfg) + [str(o) for o in cfg.sweep.get("base_overrides") or []]
    check_keys(compose_trial(base, {}), space)
    return SweepPlan(name, total, direction, best_dir, space, base, model_choice(cfg), redact(str(sw.storage)))


def _open_study(cfg: DictConfig, plan: SweepPlan, pruner: optuna.pruners.BasePruner | None) -> optuna.Study:
    """The sweep's Optuna study, created or found again (then checked to be the same sweep), with its
    sampler and pruner."""
    hs, sw = cfg.hparams_search, cfg.sweep
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the sweep reports each trial itself
    storage = open_storage(str(sw.storage), sw.get("heartbeat_s"))
    try:
        study = optuna.create_study(storage=storage, study_name=plan.name, direction=plan.direction,
                                    load_if_exists=True)
    except Exception as exc:
        raise HhiError(f"sweep.storage={plan.storage}: cannot create study {plan.name!r} ({exc})") from None
    if study.direction.name.lower() != plan.direction:
        raise HhiError(f"study {plan.name!r} in {plan.storage} is to {study.direction.name.lower()}, "
                       f"hparams_search.direction says {plan.direction}")
    check_resume(study, plan.base)
    if storage.get_heartbeat_interval() is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)  # trials of killed workers: FAIL, so they are redone
    sampler = _sampler(hs.get("sampler") or {}, len(study.trials))
    pruner_cfg = hs.get("pruner") or {}
    pruner = pruner or optuna.pruners.MedianPruner(n_startup_trials=int(pruner_cfg.get("n_startup_trials", 5)),
                                                   n_warmup_steps=int(pruner_cfg.get("n_warmup_steps", 0)))
    return optuna.load_study(study_name=plan.name, storage=storage, sampler=sampler, pruner=pruner)


def _sampler(options: Mapping, trials_so_far: int) -> optuna.samplers.TPESampler:
    # A fixed seed would replay the same random start-up points on every resume.
    seed = options.get("seed")
    seed = None if seed is None else int(seed) + trials_so_far
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=int(options.get("n_startup_trials", 10)))


def _parent(cfg: DictConfig, plan: SweepPlan, client, experiment_id: str) -> str:
    """The sweep's parent MLflow run (found again on resume), with its search space logged."""
    from hhi_ml.training import participant_tag

    hs = cfg.hparams_search
    parent = parent_run(client, experiment_id, plan.name, {
        "optuna_study": plan.name, "optuna_storage": plan.storage, "model": plan.model,
        "participant": participant_tag(cfg.data), "hparams_search": str(hs.get("name", ""))})
    client.log_dict(parent, {"direction": plan.direction, "base_overrides": plan.base,
                             "params": OmegaConf.to_container(hs.params, resolve=True)}, "search_space.json")
    return parent


def _top_up(study: optuna.Study, plan: SweepPlan, sw, client, parent: str, ran: list[int],
            log: Callable[[str], None]) -> None:
    """Run the trials still missing from ``plan.total`` (``ran``: their numbers, as they start)."""
    counts = count_states(study)
    done = counts["COMPLETE"] + counts["PRUNED"]
    todo = max(0, plan.total - done)
    if todo == 0:
        log(f"sweep {plan.name}: {done} of n_trials={plan.total} trials already done; nothing to run "
            f"(raise sweep.n_trials to run more)")
        return
    log(f"sweep {plan.name}: {done} of {plan.total} trials done ({counts['COMPLETE']} complete, "
        f"{counts['PRUNED']} pruned; {counts['FAIL']} failed, which do not count); running {todo} "
        f"more, study in {plan.storage}")
    # n_trials caps this worker; the callback stops it once all workers together reach the total.
    quiet, optimize_log = QuietSurplus(), logging.getLogger("optuna.study._optimize")
    optimize_log.addFilter(quiet)
    try:
        study.optimize(Objective(study, plan, sw, client, parent, ran, quiet, log), n_trials=todo,
                       catch=(SurplusTrial,), callbacks=[optuna.study.MaxTrialsCallback(plan.total, states=COUNTED)])
    finally:
        optimize_log.removeFilter(quiet)


def _close(study: optuna.Study, plan: SweepPlan, client, parent: str, status: str):
    """The study's counts and best trial at the end; the best written as an experiment/ config and
    logged on the parent run, which ends with ``status``."""
    counts = count_states(study)
    best_path = best = None
    if counts["COMPLETE"]:
        best = study.best_trial
        # trials of a sweep before winners kept their composition: the same base gives it again
        composition = best.user_attrs.get("train") or train_composition(
            compose_trial(plan.base, best.user_attrs.get("config") or best.params))
        best_path = write_best(plan.best_dir / f"best_{plan.name}.yaml", trial=best, study_name=plan.name,
                               direction=plan.direction, model=plan.model, composition=composition, overrides=plan.base)
        client.log_artifact(parent, str(best_path))
        client.log_metric(parent, "best_value", float(best.value))
        shared_write(client.set_tag, parent, "best_trial", str(best.number))
        if best.user_attrs.get("run_id"):
            shared_write(client.set_tag, parent, "best_run_id", best.user_attrs["run_id"])
    shared_write(client.set_terminated, parent, status=status)
    return counts, best, best_path
