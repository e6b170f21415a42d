"""``hhi-ml simulate``: write a simulated cohort as a canonical dataset."""

from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig

from hhi_ml.dataset.io import MANIFEST, read_manifest, write_dataset
from hhi_ml.errors import HhiError
from hhi_ml.sim.cohort import simulate_cohort


def run(cfg: DictConfig) -> Path:
    target = Path(cfg.dataset.dir)
    overwrite = bool(cfg.dataset.overwrite)
    if (target / MANIFEST).is_file():
        # Regenerating simulated data loses nothing (the seed recreates it); anything else might.
        overwrite = overwrite or read_manifest(target).provenance.get("source") == "simulator"
    c = cfg.cohort
    if int(c.participants) < 1 or int(c.blocks) < 1:
        raise HhiError(f"cohort.participants={c.participants} cohort.blocks={c.blocks}: expected at least 1 of each")
    started = time.perf_counter()
    try:
        manifest, frames = simulate_cohort(participants=int(c.participants), blocks=int(c.blocks),
                                           seed=int(cfg.seed), sample_rate_hz=float(c.sample_rate_hz),
                                           dt=float(c.dt), max_gap_samples=int(c.max_gap_samples))
    except ValueError as exc:
        raise HhiError(f"cohort: {exc}") from None
    path = write_dataset(target, manifest, frames, overwrite=overwrite)
    samples = sum(len(f) for f in frames.values())
    print(f"simulated {len(frames)} participants × {c.blocks} blocks × 4 trials = {samples} samples "
          f"in {time.perf_counter() - started:.1f} s → {path}")
    return path
