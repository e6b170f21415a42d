"""Which jobs can train together, and in what batches.

Decoders train in one batch when their networks have one shape and their fits one schedule:
the same MLP (hidden widths, activation, dropout) over the same input width (channels × history
samples) and outputs, the same optimiser settings, minibatch size and gradient clipping. Data,
seed, delay, participant, fold, split, epochs and early stopping may all differ per member. This
is decided from the job configs alone (no data are read); :mod:`hhi_ml.batched.jobs` checks the
real networks again and trains anything that does not fit alone.

Batches hold up to ``size`` members of one group, in a multiple of the workers' number of batches
while a group has enough jobs (so the workers share it evenly), members of similar training-set
size together (padding costs what the longest member costs), and fit in ``memory_mb`` by a
generous estimate.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from hhi_ml.batched.optim import optimizer_settings

# Members per batch by default. Not "as many as fit": a batch's step streams every member's weights,
# gradients and optimiser state, and at 32 members of the 3×128 MLP that is ≈ 17 MB a step against a
# 2 MB L2 per core; 16 trained the same 32 Q2 decoders in ≈ 6 % less CPU time (median of 6
# alternated runs, two processes at once, as a study runs them), and 8 or 4 were no better.
DEFAULT_SIZE = 16


@functools.lru_cache(maxsize=16)
def _manifest(directory: str, stamp: float):
    from hhi_ml.dataset.io import read_manifest

    return read_manifest(Path(directory))


def _rate_and_sizes(data: Mapping[str, Any]) -> tuple[float, dict[str, int]]:
    directory = Path(str(data["dir"]))
    try:
        manifest = _manifest(str(directory), (directory / "dataset.json").stat().st_mtime)
    except Exception:
        return 100.0, {}
    key = "window_samples" if data.get("window", True) else "samples"
    sizes = {p: int(v.get(key) or v.get("samples") or 0) for p, v in manifest.participants.items()}
    return float(manifest.sample_rate_hz), sizes


def _width(cfg: Mapping[str, Any]) -> int:
    """A job's network input width: channels × history samples."""
    from hhi_ml.models.windows import ms_to_samples, resolve_inputs

    data = cfg.get("data") or {}
    rate, _ = _rate_and_sizes(data)
    return len(resolve_inputs(data["inputs"])) * (1 + ms_to_samples(float(data["history_ms"]), rate))


def batch_key(cfg: Mapping[str, Any]) -> str | None:
    """The group a resolved job config (a plain dict) trains in, or None if it trains alone."""
    model, trainer, data = cfg.get("model") or {}, cfg.get("trainer") or {}, cfg.get("data") or {}
    net = model.get("net") or {}
    if model.get("kind") != "neural" or net.get("arch") != "mlp":
        return None
    settings = optimizer_settings(model.get("optimizer") or {})
    if settings is None:
        return None
    try:
        width = _width(cfg)
    except Exception:
        return None
    shape = {k: net.get(k) for k in ("hidden", "activation", "dropout")}
    return json.dumps({"net": shape, "width": width, "outputs": len(data.get("outputs") or []), "opt": settings,
                       "batch": model.get("batch_size"), "clip": trainer.get("gradient_clip_val"),
                       "clip_algorithm": trainer.get("gradient_clip_algorithm", "norm"),
                       "warm": bool(cfg.get("init_from"))}, sort_keys=True, default=str)


def samples_hint(cfg: Mapping[str, Any]) -> int:
    """Roughly how many training windows a job has (its participants' learning windows, or its limit)."""
    data = cfg.get("data") or {}
    rate, sizes = _rate_and_sizes(data)
    who = data.get("participant")
    who = [str(p) for p in who] if isinstance(who, (list, tuple)) else [str(who)]
    total = sum(sizes.get(p, 0) for p in who)
    if data.get("limit_s") is not None:
        total = min(total, int(float(data["limit_s"]) * rate) + 1)
    return max(total, 1)


def _member_bytes(cfg: Mapping[str, Any]) -> int:
    """A generous estimate of one member's memory: its data padded and gathered for an epoch (x, y,
    outputs, loss weights), validation data, weights with gradient, optimiser state and best copy,
    and a minibatch's activations."""
    model = cfg.get("model") or {}
    hidden = [int(h) for h in (model.get("net") or {}).get("hidden", [])]
    n, width, outputs = samples_hint(cfg), _width(cfg), len((cfg.get("data") or {}).get("outputs") or [2])
    params = sum(o * i + o for i, o in zip([width, *hidden], [*hidden, outputs]))
    activations = 3 * int(model.get("batch_size") or 128) * sum(hidden)
    return 4 * (3 * n * (width + 2 * outputs + 1) + 6 * params + activations)


def plan_batches(cfgs: Sequence[Mapping[str, Any]], size: int | str = "auto", workers: int = 1,
                 memory_mb: float = 1024.0) -> list[list[int]]:
    """Job indices in batches, largest first; a job that cannot be batched is a batch of one."""
    cap = DEFAULT_SIZE if size in (None, "auto") else max(1, int(size))
    groups: dict[str, list[int]] = {}
    batches: list[list[int]] = []
    for i, cfg in enumerate(cfgs):
        key = batch_key(cfg)
        if key is None:
            batches.append([i])
        else:
            groups.setdefault(key, []).append(i)
    for members in groups.values():
        heaviest = max(_member_bytes(cfgs[i]) for i in members)
        fits = max(1, int(memory_mb * 2 ** 20 // heaviest))
        limit = min(cap, fits)
        workers = max(1, workers)
        count = math.ceil(len(members) / limit)
        if len(members) >= workers:  # a whole number of rounds: no worker idles while another trains the last batch
            count = workers * math.ceil(count / workers)
        else:
            count = len(members)
        ordered = sorted(members, key=lambda i: (samples_hint(cfgs[i]), i))
        cuts = [round(k * len(ordered) / count) for k in range(count + 1)]  # sizes differ by one at most
        batches += [ordered[a:b] for a, b in zip(cuts, cuts[1:]) if b > a]
    return sorted(batches, key=lambda b: (-sum(samples_hint(cfgs[i]) for i in b), b[0]))
