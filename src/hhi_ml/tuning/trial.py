"""One trial of a sweep (:mod:`hhi_ml.tuning.sweep`): the objective Optuna calls, and what stops a
worker's trial beyond the sweep's total.

A trial composes conf/train.yaml with the sweep's overrides and its sampled values, trains it as a
child run of the sweep (or its folds as one batched network) and returns the best validation loss —
never a test metric: those are kept as trial attributes, to read, not to select on.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import optuna
from omegaconf import DictConfig

from hhi_ml.config import compose, override_value as hydra_value
from hhi_ml.errors import HhiError
from hhi_ml.tuning.pruning import OptunaPruning
from hhi_ml.tuning.winners import train_composition


@dataclass
class SweepPlan:
    """A sweep's settings, checked before any trial runs (:func:`hhi_ml.tuning.sweep.run_sweep`); its
    trials read them."""

    name: str
    total: int       # n_trials over every run and worker
    direction: str
    best_dir: Path   # where the winner's experiment/ config goes
    space: list      # the search space's parameters
    base: list[str]  # the train overrides every trial starts from
    model: str
    storage: str     # redacted: for messages and tags


def compose_trial(base: Sequence[str], values: Mapping[str, Any], extra: Sequence[str] = ()) -> DictConfig:
    """conf/train.yaml with the sweep's ``base`` overrides, then a trial's sampled ``values``, then ``extra``."""
    overrides = [*base, *(f"{k}={hydra_value(v)}" for k, v in values.items()), *extra]
    try:
        return compose("train", overrides)
    except Exception as exc:
        raise HhiError(f"sweep: cannot compose train with {' '.join(overrides)}: {exc}") from None


class SurplusTrial(Exception):
    """A trial asked for while other workers' trials already made up the total: ended FAIL, untrained."""


class QuietSurplus(logging.Filter):
    """Optuna logs a caught exception as a failed trial, traceback and all; a surplus trial is said once, by us."""

    def __init__(self):
        super().__init__()
        self.numbers: set[int] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        return not any(record.getMessage().startswith(f"Trial {n} failed") for n in self.numbers)


def beyond_total(study: optuna.Study, trial: optuna.Trial, total: int) -> bool:
    """Whether ``total`` trials numbered before ``trial`` are done or running (a FAIL does not count).

    Workers that ask at once each get a trial; the callback stopping them at the total only sees
    trials that have ended, so without this the last round overshoots by a trial per worker.
    """
    before = [t for t in study.get_trials(deepcopy=False)
              if t.number < trial.number and t.state != optuna.trial.TrialState.FAIL]
    return len(before) >= total


def validation_loss(result) -> float:
    """Best validation loss (z-scored MSE): the curve's minimum, or the same measure for a fitted baseline."""
    curves = result.decoder.curves
    if curves is not None and len(curves.val):
        return float(min(curves.val))
    val, scaler = result.datamodule.val, result.decoder.output_scaler
    predicted = scaler.transform(result.decoder.predict(val.inputs))
    return float(np.mean((predicted - scaler.transform(val.targets)) ** 2))


class Objective:
    """One trial: a train job (or its folds) on the sampled values, its best validation loss returned."""

    def __init__(self, study: optuna.Study, plan: SweepPlan, sw, client, parent: str, ran: list[int], quiet: QuietSurplus,
                 log: Callable[[str], None]):
        self.study, self.plan, self.sw, self.client, self.parent = study, plan, sw, client, parent
        self.ran, self.quiet, self.log = ran, quiet, log

    def __call__(self, trial: optuna.Trial) -> float:
        plan = self.plan
        if beyond_total(self.study, trial, plan.total):
            self._surplus(trial)
        self.ran.append(trial.number)
        values = {p.key: p.suggest(trial) for p in plan.space}
        trial.set_user_attr("config", values)
        train_cfg = compose_trial(plan.base, values, ["question=sweep",
                                                      f"run_name={hydra_value(f'{plan.name}-trial{trial.number:03d}')}"])
        # what the winner must set to train this again (JSON in the study, as Optuna keeps attrs)
        trial.set_user_attr("train", train_composition(train_cfg))
        tags = {"sweep": plan.name, "role": "sweep-trial", "trial": trial.number, "question": "sweep",
                "optuna_study": plan.name}
        shown = " ".join(f"{k.rsplit('.', 1)[-1]}={v:.3g}" if isinstance(v, float) else
                         f"{k.rsplit('.', 1)[-1]}={v}" for k, v in values.items())
        if self.sw.get("folds"):  # the trial's folds, trained as one batched network
            from hhi_ml.batched.folds import fold_trial

            return fold_trial(train_cfg, int(self.sw.folds), trial, self.parent, tags, self.client, shown,
                              validation_loss, self.log)
        return self._train(trial, train_cfg, tags, shown)

    def _surplus(self, trial: optuna.Trial) -> None:
        self.quiet.numbers.add(trial.number)
        trial.set_user_attr("surplus", True)
        self.log(f"  trial {trial.number}: not run, the study has its {self.plan.total} trials (other workers)")
        self.study.stop()
        raise SurplusTrial(f"n_trials={self.plan.total} reached by other workers")

    def _train(self, trial: optuna.Trial, train_cfg: DictConfig, tags: dict, shown: str) -> float:
        from hhi_ml.training import train_decoder

        pruning, client = OptunaPruning(trial), self.client
        try:
            result = train_decoder(train_cfg, parent_run_id=self.parent, extra_tags=tags, callbacks=[pruning])
        except optuna.TrialPruned:
            if pruning.run_id is not None:  # train_decoder ended it FAILED: it was stopped, not broken
                client.set_tag(pruning.run_id, "pruned", "true")
                client.set_tag(pruning.run_id, "pruned_epoch", str(pruning.pruned_epoch))
                client.set_terminated(pruning.run_id, status="KILLED")
                trial.set_user_attr("run_id", pruning.run_id)
            self.log(f"  trial {trial.number}: pruned at epoch {pruning.pruned_epoch}  ({shown})")
            raise
        value = validation_loss(result)
        trial.set_user_attr("run_id", result.run_id)
        for key, metric in result.metrics.items():
            if key.startswith("test_"):  # for reading only: selecting on them would leak the test set
                trial.set_user_attr(key, float(metric))
        client.log_metric(result.run_id, "best_val_loss", value)
        client.set_tag(result.run_id, "pruned", "false")
        self.log(f"  trial {trial.number}: best val_loss={value:.4g}  ({shown})")
        return value
