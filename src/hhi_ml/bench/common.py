"""What the benchmarks share: the default cohort, P01's decoder trained on it, a measure's format."""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path


@functools.lru_cache(maxsize=1)
def default_dataset() -> Path:
    """The default cohort, labelled: data/sim if `make run` made it, else a fresh copy (once per process)."""
    from hhi_ml.config import compose
    from hhi_ml.dataset.io import read_manifest

    cfg = compose("train")
    directory = Path(cfg.dataset.dir)
    try:
        if read_manifest(directory).labelled:
            return directory
    except Exception:
        pass
    from hhi_ml.commands import label, simulate

    tmp = Path(tempfile.mkdtemp(prefix="hhi-bench-")) / "sim"
    simulate.run(compose("simulate", [f"dataset.dir={tmp}"]))
    label.run(compose("label", [f"dataset.dir={tmp}"]))
    return tmp


def train_p01(model: str, *overrides: str):
    """One untracked ``hhi-ml train`` of P01 on :func:`default_dataset` (two threads), ``overrides`` last."""
    from hhi_ml.config import compose
    from hhi_ml.training import train_decoder

    cfg = compose("train", [f"dataset.dir={default_dataset()}", "data.participant=P01", f"model={model}",
                            "trainer.threads=2", *overrides])
    return train_decoder(cfg, track=False)


def fmt(value, spec: str) -> str:
    """A measure as printed: ``n/a`` where it could not be measured."""
    return "n/a" if value is None else format(value, spec)

