"""``make bench ARGS=cohort``.

Simulate and label the default cohort (6 × 6 × 4); target < 60 s on 2 cores."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def run() -> None:
    from hhi_ml.commands.label import labelling_options
    from hhi_ml.config import compose
    from hhi_ml.dataset.io import write_dataset
    from hhi_ml.robot.labelling import label_frame
    from hhi_ml.sim.cohort import simulate_cohort

    cfg = compose("label")
    started = time.perf_counter()
    manifest, frames = simulate_cohort(participants=6, blocks=6, seed=0)
    simulated = time.perf_counter()
    options = labelling_options(cfg.robot)
    labelled = {pid: label_frame(frame, **options)[0] for pid, frame in frames.items()}
    done = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        write_dataset(Path(tmp) / "ds", manifest, frames)
    written = time.perf_counter()
    samples = sum(len(f) for f in labelled.values())
    print(f"cohort: {samples} samples; simulate {simulated - started:.2f} s, label {done - simulated:.2f} s, "
          f"write {written - done:.2f} s; simulate+label {done - started:.2f} s (target < 60 s)")
