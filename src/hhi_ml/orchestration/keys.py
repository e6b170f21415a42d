"""Job keys: same key, same result.

A job's key hashes what determines the decoder it trains: the *resolved* job config (what
``conf/train.yaml`` composes into with the job's overrides — so an edit of
``conf/model/mlp.yaml`` changes it as surely as ``model.max_epochs=50`` does), the content
hash of the data it reads, and the version of the code that trains it. Bookkeeping that
cannot change a result is left out: where runs are logged and what they log (``tracking.*``),
torch threads and progress bars, absolute paths (the data's content is hashed instead), the
run's name and question tag.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import Any, Mapping

# Dotted keys (and whole sections) of a job config that cannot change what a decoder learns.
NOT_IN_KEY = ("paths", "tracking", "trainer.threads", "trainer.progress", "run_name", "question",
              "dataset.dir", "dataset.participants", "dataset.overwrite", "data.dir")

# Code that cannot change a trained decoder, left out of the code version. Data flow one way:
# what makes the data (simulator, importers, robot labels) reaches a job through the data's
# content hash; what plans jobs, analyses or serves their results never runs inside one. So a
# report sentence edited in study/ retrains nothing; an edit under models/ retrains everything.
NOT_TRAINING_CODE = ("sim", "importers", "robot", "study", "commands", "tuning", "live", "playback", "retrain",
                     "bench", "cli.py", "describe.py", "tables.py")


# A decoder trained in the loop also depends on the closed loop it was trained in: the simulated
# leader and arm (sim), the robot and its expert (robot), the followers and measures (playback).
NOT_LOOP_CODE = tuple(n for n in NOT_TRAINING_CODE if n not in ("sim", "robot", "playback"))


def source_hash(root: str | Path, skip: tuple[str, ...] = NOT_TRAINING_CODE) -> str:
    """Content hash of the ``.py`` files under ``root`` that can change a trained decoder
    (every one but those under the top-level names of ``skip``)."""
    root = Path(root)
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root).as_posix()
        if relative.split("/")[0] in skip or "__pycache__" in relative:
            continue
        digest.update(relative.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``<package version>+<source hash>`` of the installed hhi_ml, once per process.

    Unlike the git commit it sees uncommitted edits, and it works where the package was
    installed without its repository.
    """
    import hhi_ml

    return f"{hhi_ml.__version__}+{source_hash(Path(hhi_ml.__file__).resolve().parent)}"


@functools.lru_cache(maxsize=1)
def loop_code_version() -> str:
    """:func:`code_version` for a decoder trained in the loop (``looptrain``): the closed loop's code counts too."""
    import hhi_ml

    return f"{hhi_ml.__version__}+{source_hash(Path(hhi_ml.__file__).resolve().parent, NOT_LOOP_CODE)}"


# What a study's analyses between grids (Q2's dead time, Q3's playback) run: everything but the
# readers of recordings, the verbs, serving, sweeps, retraining and the benchmarks.
NOT_ANALYSIS_CODE = ("importers", "commands", "live", "tuning", "retrain", "bench", "cli.py")


@functools.lru_cache(maxsize=1)
def analysis_code_version() -> str:
    """:func:`code_version` of a study's analyses (their code includes the study's and the playback's)."""
    import hhi_ml

    return f"{hhi_ml.__version__}+{source_hash(Path(hhi_ml.__file__).resolve().parent, NOT_ANALYSIS_CODE)}"


def analysis_key(parts: Any, data_hash: str) -> str:
    """The key of one analysis result: what determines it (``parts``: decoders' run ids, options, …),
    the data's hash and the analysis code."""
    payload = {"parts": _plain(parts), "data": data_hash, "code": analysis_code_version()}
    return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]


def _plain(value: Any) -> Any:
    """A deep, plain copy in which 50.0 and 50 are one number (``data.delay_ms=50`` is ``=50.0``)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value if value is None or isinstance(value, (bool, int, float, str)) else str(value)


def result_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """A resolved job config without the keys of :data:`NOT_IN_KEY`."""
    out = _plain(config)
    for dotted in NOT_IN_KEY:
        *path, last = dotted.split(".")
        node = out
        for part in path:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return out


def job_key(config: Mapping[str, Any], data_hash: str, code: str | None = None) -> str:
    """The key of a job from its resolved config (a plain dict), its data's hash and the code version."""
    payload = {"config": result_config(config), "data": data_hash, "code": code or code_version()}
    return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]
