"""Run a grid of decoder trainings in parallel processes.

A grid is a list of jobs; each job is a list of Hydra overrides on top of ``conf/train.yaml``
(plus the grid's common overrides). Each worker composes its own config
(:func:`hhi_ml.config.compose_job`, the same config Hydra's compose API gives) and trains with
:func:`hhi_ml.training.train_decoder`, so a job run here is exactly the run
``hhi-ml train <overrides>`` would make. Given ``batches`` (a study's runner plans them:
:func:`hhi_ml.batched.plan.plan_batches`), a worker trains each batch of jobs as one batched
network instead (:func:`hhi_ml.batched.jobs.train_batch`), still one run per job.

With ``per_trial`` a job also scores its decoder on each held-out trial separately
(:func:`per_trial_scores`) and logs the scores as the run's ``per_trial.json``: enough to
recompute the pooled test R² for any resample of the held-out trials (Q2's bootstrap).
"""

from __future__ import annotations

import multiprocessing
import os
import time
from typing import Any, Callable, Sequence

import numpy as np
from joblib import Parallel, delayed

from hhi_ml.errors import HhiError

PER_TRIAL = "per_trial.json"


def default_jobs() -> int:
    return max(1, min(len(os.sched_getaffinity(0)), os.cpu_count() or 1))


def realise_grid(key: str, values_ms: Sequence[float], rate_hz: float) -> list[float]:
    """Each grid point in ms as realised in whole samples at ``rate_hz``; refuses points that collapse.

    Two requested values that give the same number of samples would train the same decoder
    twice under two labels (15 and 25 ms at 100 Hz were both 2 samples).
    """
    from hhi_ml.models.windows import ms_to_samples

    by_samples: dict[int, list[float]] = {}
    for value in values_ms:
        by_samples.setdefault(ms_to_samples(float(value), rate_hz), []).append(float(value))
    clashes = [points for points in by_samples.values() if len(points) > 1]
    if clashes:
        step = 1000.0 / rate_hz
        said = "; ".join(f"{' and '.join(f'{p:g}' for p in points)} ms realise as the same "
                         f"{_samples(ms_to_samples(points[0], rate_hz))} ({ms_to_samples(points[0], rate_hz) * step:g} ms)"
                         for points in clashes)
        raise HhiError(f"{key}: {said} at {rate_hz:g} Hz (one sample = {step:g} ms); expected grid points "
                       f"at least one sample apart")
    return [ms_to_samples(float(v), rate_hz) * 1000.0 / rate_hz for v in values_ms]


def _samples(n: int) -> str:
    return f"{n} sample{'' if n == 1 else 's'}"


def per_trial_scores(trial: np.ndarray, targets: np.ndarray, prediction: np.ndarray, outputs: Sequence[str],
                     block: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Per held-out trial and output: ``n``, ``sse`` (Σ (y − ŷ)²), ``mean`` (of y), ``ss`` (Σ (y − ȳ)²).

    Pooled over any set of trials, R² = 1 − Σ sse / (Σ ss + Σ n (mean − pooled mean)²).
    """
    trial = np.asarray(trial)
    targets, prediction = np.asarray(targets, float), np.asarray(prediction, float)
    records = []
    for t in np.unique(trial):
        rows = trial == t
        y, err = targets[rows], targets[rows] - prediction[rows]
        record: dict[str, Any] = {"trial": int(t), "n": int(rows.sum())}
        if block is not None:
            record["block"] = int(np.asarray(block)[rows][0])
        for i, o in enumerate(outputs):
            mean = float(y[:, i].mean())
            record[o] = {"sse": float((err[:, i] ** 2).sum()), "mean": mean, "ss": float(((y[:, i] - mean) ** 2).sum())}
        records.append(record)
    return records


def _row(cfg, job: Sequence[str], result, started: float) -> dict[str, Any]:
    from hhi_ml.training import participant_tag

    row = {"overrides": list(job), "run_id": result.run_id, "participant": participant_tag(cfg.data),
           "model": str(cfg.model.name), "split": str(cfg.data.split.kind), "delay_ms": float(cfg.data.delay_ms),
           "seed": int(cfg.seed), "wall_s": time.perf_counter() - started, **result.metrics}
    row.update({k: v for k, v in result.info.items() if isinstance(v, (int, float))})
    return row


def _log_per_trial(cfg, result, track: bool) -> list[dict[str, Any]]:
    test = result.datamodule.test
    scores = per_trial_scores(test.trial, test.targets, result.decoder.predict(test.inputs),
                              list(result.decoder.outputs), getattr(test, "block", None))
    if track and result.run_id:
        import mlflow

        # logged after the run ended FINISHED: a run without it is read back as unfinished
        mlflow.MlflowClient(str(cfg.tracking.uri)).log_dict(result.run_id, {"trials": scores}, PER_TRIAL)
    return scores


def _run_job(common: Sequence[str], job: Sequence[str], track: bool, parent_run_id: str | None,
             extra_tags: dict | None, per_trial: bool = False) -> dict[str, Any]:
    from hhi_ml.config import compose_job
    from hhi_ml.training import train_decoder

    cfg = compose_job(common, job)
    started = time.perf_counter()
    result = train_decoder(cfg, parent_run_id=parent_run_id, extra_tags=extra_tags, track=track)
    row = _row(cfg, job, result, started)
    if per_trial:
        row["per_trial"] = _log_per_trial(cfg, result, track)
    return row


def _run_batch(common: Sequence[str], jobs: Sequence[Sequence[str]], track: bool, parent_run_id: str | None,
               extra_tags: Sequence[dict], per_trial: bool = False) -> list[dict[str, Any]]:
    """:func:`_run_job` for several jobs trained as one batch (:func:`hhi_ml.batched.jobs.train_batch`):
    the same rows, one run per job, each finished (and its per-trial scores logged) before the next is written."""
    from hhi_ml.batched.jobs import train_batch
    from hhi_ml.config import compose_job

    if len(jobs) == 1:  # nothing to batch: today's path
        return [_run_job(common, jobs[0], track, parent_run_id, extra_tags[0], per_trial)]
    cfgs = [compose_job(common, job) for job in jobs]
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []

    def after(i, result) -> None:
        row = _row(cfgs[i], jobs[i], result, started)
        if per_trial:
            row["per_trial"] = _log_per_trial(cfgs[i], result, track)
        rows.append(row)

    train_batch(cfgs, parent_run_id=parent_run_id, extra_tags=extra_tags, track=track, after=after)
    return rows


def run_grid(common: Sequence[str], jobs: Sequence[Sequence[str]], *, n_jobs: int | None = None,
             track: bool = True, parent_run_id: str | None = None, extra_tags: dict | None = None,
             extra_tags_per_job: Sequence[dict] | None = None, per_trial: bool = False,
             progress: Callable[[int, int, dict], None] | None = None,
             batches: Sequence[Sequence[int]] | None = None, keep_workers: bool = False) -> list[dict[str, Any]]:
    """Train every job; returns one row (overrides, run id, metrics, timing) per job, in order.

    ``batches`` (job indices; :func:`hhi_ml.batched.plan.plan_batches`) trains each batch as one
    batched network; without, each job alone. ``keep_workers`` leaves the worker processes up for
    the next grid (the caller ends them: :func:`shutdown_workers`).
    """
    n_jobs = n_jobs or default_jobs()
    rows: list[dict[str, Any]] = [None] * len(jobs)  # type: ignore[list-item]
    per_job = [{**(extra_tags or {}), **tags} for tags in (extra_tags_per_job or [{}] * len(jobs))]
    if batches is None:
        tasks = [(delayed(_run_job)(list(common), list(job), track, parent_run_id, tags, per_trial), [i])
                 for i, (job, tags) in enumerate(zip(jobs, per_job))]
    else:
        tasks = [(delayed(_run_batch)(list(common), [list(jobs[i]) for i in batch], track, parent_run_id,
                                      [per_job[i] for i in batch], per_trial), list(batch)) for batch in batches]
        assert sorted(i for _, b in tasks for i in b) == list(range(len(jobs))), "every job in exactly one batch"
    runner = Parallel(n_jobs=n_jobs, return_as="generator_unordered", backend="loky") if n_jobs > 1 else None
    results = runner(delayed(_tagged)(b, t) for t, b in tasks) if runner else (_tagged(b, t) for t, b in tasks)
    done = 0
    try:
        for index, out in results:
            for i, row in zip(index, out):
                rows[i] = row
                done += 1
                if progress:
                    progress(done, len(jobs), row)
    finally:
        if runner and not keep_workers:
            shutdown_workers()
    return rows


def _tagged(index: list[int], task) -> tuple[list[int], list[dict[str, Any]]]:
    fn, args, kwargs = task
    if multiprocessing.parent_process() is not None:  # a worker: as quiet as the command that started it
        from hhi_ml.models.quiet import quiet_lightning
        from hhi_ml.tracking.runs import quiet_mlflow

        quiet_lightning()
        quiet_mlflow()
    out = fn(*args, **kwargs)
    return index, out if isinstance(out, list) else [out]


def shutdown_workers() -> None:
    """End joblib's worker processes (it keeps them for reuse), so none outlives the study or grid."""
    from joblib.externals.loky import get_reusable_executor, reusable_executor

    if getattr(reusable_executor, "_executor", True) is not None:  # none started: do not start one to end it
        get_reusable_executor().shutdown(wait=True, kill_workers=True)
