"""``hhi-ml simulate``: write a simulated cohort as a canonical dataset."""

from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hhi_ml.config import to_primitive
from hhi_ml.dataset.io import MANIFEST, read_manifest, write_dataset
from hhi_ml.errors import HhiError
from hhi_ml.sim.cohort import simulate_clean, simulate_cohort


def run(cfg: DictConfig) -> Path:
    target = Path(cfg.dataset.dir)
    overwrite = bool(cfg.dataset.overwrite)
    if (target / MANIFEST).is_file():
        # Regenerating simulated data loses nothing (the seed recreates it); anything else might.
        overwrite = overwrite or read_manifest(target).provenance.get("source") == "simulator"
    c = cfg.cohort
    if int(c.participants) < 1 or int(c.blocks) < 1:
        raise HhiError(f"cohort.participants={c.participants} cohort.blocks={c.blocks}: expected at least 1 of each")
    raw_dir = cfg.get("raw", {}).get("dir")
    raw_formats = list(cfg.get("raw", {}).get("formats") or [])
    if raw_dir is not None:
        _check_raw_target(Path(raw_dir), raw_formats)
    paths = c.get("paths")  # None: the study's four; a bad path is one line (sim.paths.parse_paths)
    paths = to_primitive(paths) if OmegaConf.is_config(paths) else paths
    # the followers' family (sim/followers.py); an unknown one is one line naming cohort.follower.model
    follower = str(OmegaConf.select(c, "follower.model", default="first_order"))
    started = time.perf_counter()
    try:
        clean = simulate_clean(int(c.participants), int(c.blocks), int(cfg.seed), float(c.dt), paths, follower)
        manifest, frames = simulate_cohort(participants=int(c.participants), blocks=int(c.blocks),
                                           seed=int(cfg.seed), sample_rate_hz=float(c.sample_rate_hz),
                                           dt=float(c.dt), max_gap_samples=int(c.max_gap_samples), clean=clean,
                                           follower_tracking=bool(c.get("follower_tracking", False)), paths=paths,
                                           follower_model=follower)
    except ValueError as exc:
        raise HhiError(f"cohort: {exc}") from None
    path = write_dataset(target, manifest, frames, overwrite=overwrite)
    if raw_dir is not None:
        from hhi_ml.sim.raw import write_raw

        raw = write_raw(clean, raw_dir, raw_formats, capture_noise=bool(cfg.raw.get("capture_noise", True)))
        print(f"raw recordings ({', '.join(raw_formats)}) with their ground truth → {raw}")
    samples = sum(len(f) for f in frames.values())
    per_block = len(paths) if paths else 4
    print(f"simulated {len(frames)} participants × {c.blocks} blocks × {per_block} trial{'s' * (per_block != 1)} = {samples} samples "
          f"in {time.perf_counter() - started:.1f} s → {path}")
    return path


def _check_raw_target(raw: Path, formats: list[str]) -> None:
    """raw.dir is replaced whole: only an earlier simulator's raw folder (it has truth.json) or nothing."""
    from hhi_ml.sim.raw import FORMATS, TRUTH

    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise HhiError(f"raw.formats={formats}: expected some of {', '.join(FORMATS)}")
    if raw.exists() and (not raw.is_dir() or (any(raw.iterdir()) and not (raw / TRUTH).is_file())):
        raise HhiError(f"raw.dir={raw}: exists and is not a simulator's raw folder (no {TRUTH}); "
                       "expected a new or earlier raw.dir, which is replaced whole")
