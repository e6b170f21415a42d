"""What ``make bench ARGS=study`` and ``ARGS=thesis_full`` measure about batching (bench/study.py and
bench/thesis_full.py print it). It runs whole studies and study grids, so it sits at the top with the
benchmarks, not in batched/ (which the study is built on).

Each figure is taken beside its unbatched counterpart in the same run: a study profile run twice
on fresh stores (``study.batched=true`` and ``false``), its decoders matched by job key to
compare test R²; a batch of grid jobs trained with and without tracking to price bookkeeping; the
thesis protocol's six decoders trained as the study trains them.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

OUTPUTS = ("v", "omega")


def load_note() -> str:
    """``measured under load (load average 5.2 on 2 cores)``: other work on the machine inflates every figure."""
    load = os.getloadavg()[0]
    return f"measured under load (load average {load:.1f} on {os.cpu_count()} cores)"


def study_run(dataset: Path, profile: str, batched: bool, *extra: str) -> dict[str, Any]:
    """One ``hhi-ml study`` on fresh stores: seconds, decoders trained, its store and results."""
    from hhi_ml.commands import study
    from hhi_ml.config import compose, override

    tmp = Path(tempfile.mkdtemp(prefix=f"hhi-bench-{profile}-{'b' if batched else 'u'}-"))
    uri = f"sqlite:///{tmp}/mlflow.db"
    cfg = compose("study", [override("dataset.dir", str(dataset)), f"profile={profile}", "experiment=all",
                            override("tracking.uri", uri), override("tracking.artifacts", f"{tmp}/artifacts"),
                            override("out", f"{tmp}/out"), override("paths.experiments_dir", f"{tmp}/experiments"),
                            f"study.batched={str(batched).lower()}", *extra])
    started, cpu = time.perf_counter(), _cpu()
    study.run(cfg)
    seconds, cpu = time.perf_counter() - started, _cpu() - cpu
    results = json.loads((tmp / "out" / "results.json").read_text())
    return {"seconds": seconds, "cpu": cpu, "trained": results["_meta"]["decoders_trained"], "uri": uri,
            "study": str(cfg.study.name), "results": results, "dir": tmp}


def _cpu() -> float:
    """CPU seconds of this process and its ended children (the study's workers end with it)."""
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def child_scores(uri: str, study: str) -> dict[tuple[str, str], dict[str, float]]:
    """Test R² per output of every finished child run of ``study``, by question and run name (unique in a
    question; job keys differ between stores where a job fine-tunes another run's decoder, Q1's adaptation)."""
    import mlflow

    client = mlflow.MlflowClient(uri)
    experiment = client.get_experiment_by_name("hhi-ml").experiment_id
    runs, token = [], None
    while True:
        page = client.search_runs([experiment], f"tags.study = '{study}' and tags.role = 'child'",
                                  max_results=1000, page_token=token)
        runs += page
        token = page.token
        if not token:
            break
    return {(r.data.tags["question"], r.info.run_name): {o: r.data.metrics.get(f"test_r2_{o}", float("nan"))
                                                         for o in OUTPUTS}
            for r in runs if r.info.status == "FINISHED"}


def compare(a: dict[str, dict[str, float]], b: dict[str, dict[str, float]], tolerance: float = 0.02) -> dict:
    """Decoders of both runs matched (question, run name): how many, the largest |ΔR²| per output, how many within ``tolerance``."""
    keys = sorted(set(a) & set(b))
    worst = {o: max((abs(a[k][o] - b[k][o]) for k in keys), default=float("nan")) for o in OUTPUTS}
    within = sum(all(abs(a[k][o] - b[k][o]) <= tolerance for o in OUTPUTS) for k in keys)
    return {"matched": len(keys), "worst": worst, "within": within, "only_a": len(set(a) - set(b)),
            "only_b": len(set(b) - set(a))}


def bookkeeping(dataset: Path, members: int = 12) -> dict[str, float]:
    """Per decoder of a batch of Q2-like grid jobs: training, and bookkeeping (metrics, figures, MLflow
    writes) with the study's grid figures and without figures — CPU seconds, so other load counts less."""
    from hhi_ml.batched.jobs import train_batch
    from hhi_ml.config import compose, override

    tmp = Path(tempfile.mkdtemp(prefix="hhi-bench-bookkeeping-"))
    base = [override("dataset.dir", str(dataset)), override("tracking.uri", f"sqlite:///{tmp}/mlflow.db"),
            override("tracking.artifacts", f"{tmp}/artifacts"), "trainer.threads=1", "tracking.log_model=false"]
    jobs = [[f"data.participant=P0{1 + i % 6}", f"data.delay_ms={50 * (i // 6)}", "data.split.kind=kfold",
             "data.split.folds=2", f"data.split.fold={i % 2}"] for i in range(members)]
    figures = ["tracking.log_plots=true", "tracking.plots=[predicted_vs_actual,loss_curves]"]
    out = {}
    train_batch([compose("train", base + ["tracking.log_plots=false"] + jobs[0])])  # first contact: the store's tables
    for name, extra, track in (("untracked", [], False), ("no_figures", ["tracking.log_plots=false"], True),
                               ("figures", figures, True)):
        cfgs = [compose("train", base + extra + job) for job in jobs]
        started = time.process_time()
        results = train_batch(cfgs, track=track, extra_tags=[{"question": "bench"}] * members)
        out[name] = (time.process_time() - started) / members
        out["fit"] = results[0].info.get("batch_fit_seconds", 0.0) / members
    return out


def thesis_q0(dataset: Path, epochs: int, workers: int, participants: Sequence[str]) -> dict[str, Any]:
    """The study's exact protocol for Q0's decoders: one thesis_mlp per participant (random split, batch 32,
    ``epochs`` epochs, no early stopping, last weights), batched as the study's runner batches them."""
    from hhi_ml.batched.plan import plan_batches
    from hhi_ml.config import compose_job, override, to_primitive
    from hhi_ml.orchestration.grid import run_grid

    tmp = Path(tempfile.mkdtemp(prefix="hhi-bench-thesis-"))
    common = [override("dataset.dir", str(dataset)), "model=thesis_mlp", "data.split.kind=thesis",
              f"model.max_epochs={epochs}", "model.patience=null", "model.restore_best=false", "trainer.threads=1",
              override("tracking.uri", f"sqlite:///{tmp}/mlflow.db"), override("tracking.artifacts", f"{tmp}/artifacts")]
    jobs = [[override("data.participant", p), "data.delay_ms=0", "seed=0", "tracking.log_model=true"]
            for p in participants]  # as Q0's own decoders: every figure and the model logged
    batches = plan_batches([to_primitive(compose_job(common, j)) for j in jobs], "auto", workers)
    started = time.perf_counter()
    rows = run_grid(common, jobs, n_jobs=workers, batches=batches)
    return {"seconds": time.perf_counter() - started, "rows": rows, "batches": [len(b) for b in batches]}
