"""``make bench ARGS=loop_train``.

``hhi-ml loop-train`` of P01 (gru, the default rounds, kinematic) on the default cohort, beside one
ordinary ``hhi-ml train`` of the same model, participant and data keys; target ≤ 5 min on 2 cores."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from hhi_ml.bench.common import default_dataset, fmt


def run() -> None:
    import json

    from hhi_ml.cli import startup
    from hhi_ml.commands import loop_train, train
    from hhi_ml.config import compose

    startup()  # the command line's quiet MLflow and Lightning: the figures, not their banners
    directory = default_dataset()
    with tempfile.TemporaryDirectory() as tmp:
        store = [f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"tracking.artifacts={tmp}/artifacts"]
        common = [f"dataset.dir={directory}", "data.participant=P01", "model=gru", *store]
        looped = compose("loop_train", [*common, "backend=kinematic", f"out={tmp}/loop"])
        window = f"data.window={str(bool(looped.data.window)).lower()}"  # the loop's data keys, for a like comparison
        started = time.perf_counter()
        train.run(compose("train", [*common, window]))
        train_s = time.perf_counter() - started
        started = time.perf_counter()
        loop_train.run(looped)
        loop_s = time.perf_counter() - started
        result = json.loads((Path(tmp) / "loop" / "loop_train.json").read_text())
    for row in result["rounds"]:
        print(f"loop_train round {row['round']}: {row['samples']} samples, held-out R² v {row['r2_v']:.3f} "
              f"ω {row['r2_omega']:.3f}; closed loop completed {row['completed_fraction']:.2f}, rms force "
              f"{row['rms_force_n']:.1f} N, lag {fmt(row['lag_ms'], '.0f')} ms, curvature r "
              f"{fmt(row['curvature_corr'], '.2f')}")
    refs = result["references"]
    print("loop_train references: " + "; ".join(
        f"{k} completed {v['completed_fraction']:.2f}, rms force {v['rms_force_n']:.1f} N" for k, v in refs.items()))
    print(f"loop_train: P01 gru, {len(result['rounds']) - 1} rounds, kinematic: {loop_s:.0f} s (target ≤ 300 s); one "
          f"hhi-ml train of the same ({window}): {train_s:.0f} s")
