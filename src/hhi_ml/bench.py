"""``make bench``: measured speed figures, printed (never asserted by unit tests).

``python -m hhi_ml.bench [name …]`` runs the named benchmarks (all by default).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

BENCHMARKS = {}


def benchmark(fn):
    BENCHMARKS[fn.__name__.removeprefix("bench_")] = fn
    return fn


@benchmark
def bench_cohort():
    """Simulate and label the default cohort (6 × 6 × 4); target < 60 s on 2 cores."""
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


def _default_dataset() -> Path:
    """The default cohort, labelled: data/sim if `make run` made it, else a fresh copy."""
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


def _train(model: str, *overrides: str):
    from hhi_ml.config import compose
    from hhi_ml.training import train_decoder

    cfg = compose("train", [f"dataset.dir={_default_dataset()}", "data.participant=P01", f"model={model}",
                            "trainer.threads=2", *overrides])
    return train_decoder(cfg, track=False)


def _single_sample_ms(decoder, windows, repeats: int = 2000) -> float:
    import numpy as np

    x = windows[:1]
    for _ in range(50):
        decoder.predict(x)
    times = []
    for i in range(repeats):
        x = windows[i % len(windows)][None]
        t = time.perf_counter()
        decoder.predict(x)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)


def _naive_epoch_seconds(x, y, epochs: int = 5) -> tuple[float, float]:
    """Per-epoch cost of the study's loop (batch 32) as a plain PyTorch loop and through a naive
    Lightning DataLoader (TensorDataset, automatic optimisation) — the baselines."""
    import lightning as L
    import torch
    from torch.utils.data import DataLoader, TensorDataset

    from hhi_ml.models.networks import MLP

    torch.manual_seed(0)
    net = MLP(x.shape[2], x.shape[1], y.shape[1])
    opt = torch.optim.RMSprop(net.parameters(), lr=1e-3)
    started = time.perf_counter()
    for _ in range(epochs):
        order = torch.randperm(len(x))
        for i in range(0, len(x), 32):
            idx = order[i:i + 32]
            loss = torch.nn.functional.mse_loss(net(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    plain = (time.perf_counter() - started) / epochs

    class Naive(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.net = MLP(x.shape[2], x.shape[1], y.shape[1])

        def training_step(self, batch, _):
            loss = torch.nn.functional.mse_loss(self.net(batch[0]), batch[1])
            self.log("train_loss", loss)
            return loss

        def configure_optimizers(self):
            return torch.optim.RMSprop(self.parameters(), lr=1e-3)

    loader = DataLoader(TensorDataset(x, y), batch_size=32, shuffle=True)
    trainer = L.Trainer(max_epochs=epochs, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")
    started = time.perf_counter()
    trainer.fit(Naive(), loader)
    return plain, (time.perf_counter() - started) / epochs


@benchmark
def bench_decoders():
    """Training time and test R² of every neural decoder on P01; single-sample inference."""
    import torch

    targets = {"thesis_mlp": 30.0, "mlp": 10.0, "lagged_mlp": 60.0, "tcn": 60.0, "gru": 60.0}
    for model, target in targets.items():
        result = _train(model)
        r2 = "  ".join(f"R² {o} {result.metrics[f'test_r2_{o}']:.3f}" for o in result.decoder.outputs)
        torch.set_num_threads(1)
        infer = _single_sample_ms(result.decoder, result.datamodule.test.inputs)
        print(f"{model:<11} fit {result.info['fit_seconds']:6.1f} s (target ≤ {target:.0f} s), "
              f"{len(result.decoder.curves.val)} epochs, {result.info.get('n_train', len(result.datamodule.train))} "
              f"training samples, {r2}; single-sample inference median {infer:.3f} ms (target ≤ 0.2 ms)")


@benchmark
def bench_thesis_full():
    """The study's full 3200-epoch budget against early stopping, and the naive baselines."""
    import torch

    early = _train("thesis_mlp")
    dm = early.datamodule
    x, y = (torch.from_numpy(a) for a in dm.scaled(dm.train))
    plain, naive = _naive_epoch_seconds(x, y)
    print(f"baselines per epoch ({len(x)} samples, batch 32): plain PyTorch loop {plain:.3f} s, naive Lightning "
          f"DataLoader {naive:.3f} s → 3200 epochs ≈ {plain * 3200:.0f} s and ≈ {naive * 3200:.0f} s (extrapolated)")
    full = _train("thesis_mlp", "model.patience=null", "model.restore_best=false")  # the study's run
    for o in early.decoder.outputs:
        a, b = early.metrics[f"test_r2_{o}"], full.metrics[f"test_r2_{o}"]
        print(f"thesis_mlp R² {o}: early-stopped {a:.3f} in {early.info['fit_seconds']:.1f} s "
              f"({len(early.decoder.curves.val)} epochs) vs the study's full 3200 epochs (last weights) {b:.3f} in "
              f"{full.info['fit_seconds']:.0f} s (difference {a - b:+.3f}; target: within 0.02 or better)")


@benchmark
def bench_study():
    """The whole default study (full profile, mlp) on the default cohort; target ≤ 20 min on 2 cores."""
    from hhi_ml.commands import study
    from hhi_ml.config import compose

    tmp = Path(tempfile.mkdtemp(prefix="hhi-bench-study-"))
    cfg = compose("study", [f"dataset.dir={_default_dataset()}", "profile=full", "experiment=all",
                            f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"tracking.artifacts={tmp}/artifacts",
                            f"out={tmp}/out"])
    started = time.perf_counter()
    study.run(cfg)
    elapsed = time.perf_counter() - started
    import json

    trained = json.loads((tmp / "out" / "results.json").read_text())["_meta"]["decoders_trained"]
    print(f"study (full profile, mlp, 6 participants): {elapsed / 60:.1f} min, {trained} decoders trained "
          f"(target ≤ 20 min); report {tmp / 'out' / 'report.md'}")


def main(argv: list[str] | None = None) -> None:
    names = list(sys.argv[1:] if argv is None else argv) or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise SystemExit(f"unknown benchmark {', '.join(unknown)} (have {', '.join(BENCHMARKS)})")
    for name in names:
        BENCHMARKS[name]()


if __name__ == "__main__":
    main()
