"""Loop training's records: the MLflow parent run, each round's closed-loop metrics, ``loop_train.json``.

Each round is a child run (``mlflow.parentRunId``) made as ``hhi-ml train`` makes its run — the
decoder as the pyfunc ``decoder`` artefact, the held-out R² — plus its closed-loop medians on
the held-out trials (``cl_completed_fraction``, ``cl_rms_force_n``, …). The parent carries
every round's numbers per step and ``loop_train.json``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from hhi_ml.io_utils import write_text_atomic
from hhi_ml.looptrain.evaluate import MEASURES
from hhi_ml.playback.session import json_safe

ROUND_KEYS = ("round", "run_id", "samples", "r2_v", "r2_omega", *MEASURES)
RESULT = "loop_train.json"  # the file in OUT and the parent run's artefact


def open_parent(client, experiment_id: str, name: str, tags: dict, role: str) -> str:
    from hhi_ml.tracking.runs import git_commit

    run = client.create_run(experiment_id, run_name=name,
                            tags={**{k: str(v) for k, v in tags.items()}, "role": role, "git_commit": git_commit()})
    return run.info.run_id


def _numbers(values: dict, prefix: str = "") -> dict:
    return {f"{prefix}{k}": float(v) for k, v in values.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v == v}  # v == v: not NaN


def log_round(client, parent: str, row: dict, summary: dict) -> None:
    """The round's closed-loop medians on its own run, and its row on the parent (step = round)."""
    from mlflow.entities import Metric

    stamp = int(time.time() * 1000)
    own = [Metric(k, v, stamp, 0) for k, v in _numbers(summary, "cl_").items()]
    client.log_batch(row["run_id"], metrics=own)
    keys = {k: row[k] for k in ROUND_KEYS if k not in ("round", "run_id")}
    client.log_batch(parent, metrics=[Metric(k, v, stamp, int(row["round"])) for k, v in _numbers(keys).items()])


def round_row(r, summary: dict) -> dict:
    """One entry of ``rounds`` in loop_train.json (``r``: a :class:`~hhi_ml.looptrain.rounds.Round`);
    ``rolled_out``: the recorded trials whose leaders its rollouts walked (none held out)."""
    row = {"round": r.round, "run_id": r.run_id, "samples": r.samples, "r2_v": r.metrics.get("test_r2_v"),
           "r2_omega": r.metrics.get("test_r2_omega"), **{k: summary.get(k) for k in MEASURES},
           "rollout_samples": r.rollout_samples, "fit_seconds": r.fit_seconds, "rollouts": r.rollouts,
           "rolled_out": list(dict.fromkeys(r.rollouts.get("trials", []))), "closed_loop": summary}
    return json_safe(row)


def result(participant: str, model: str, backend: str, rows: list, final_run_id: str, references: dict,
           held_out, loop: dict, seconds: float, parent: str) -> dict:
    """The content of loop_train.json (the issue's keys first, then what explains them)."""
    return {"participant": participant, "model": model, "rounds": rows, "final_run_id": final_run_id,
            "references": references, "backend": backend, "held_out": [f"{b}-{t}" for b, t in held_out],
            "loop": loop, "seconds": seconds, "parent_run_id": parent}


def write_result(out: Path, result: dict) -> Path:
    target = Path(out) / RESULT
    write_text_atomic(json.dumps(json_safe(result), indent=2, allow_nan=False), target)
    return target
