"""``make bench ARGS=thesis_full``.

The study's full 3200-epoch budget against early stopping, the naive baselines, and the study's exact
protocol for Q0 (6 × thesis_mlp, random split, batch 32, no early stopping) batched as the study trains it,
beside P01's decoder alone. ``HHI_ML_BENCH_THESIS_EPOCHS`` shortens the budget (e.g. 320) to re-measure fast."""

from __future__ import annotations

import time

from hhi_ml.bench.common import default_dataset, train_p01


def run() -> None:
    import os

    import torch

    from hhi_ml.bench import batching
    from hhi_ml.cli import startup
    from hhi_ml.dataset.io import read_manifest

    startup()
    epochs = int(os.environ.get("HHI_ML_BENCH_THESIS_EPOCHS", 3200))
    early = train_p01("thesis_mlp")
    dm = early.datamodule
    x, y = (torch.from_numpy(a) for a in early.decoder.scaled(dm.train))
    plain, naive = _naive_epoch_seconds(x, y)
    print(f"baselines per epoch ({len(x)} samples, batch 32): plain PyTorch loop {plain:.3f} s, naive Lightning "
          f"DataLoader {naive:.3f} s → 3200 epochs ≈ {plain * 3200:.0f} s and ≈ {naive * 3200:.0f} s (extrapolated)")
    full = train_p01("thesis_mlp", "model.patience=null", "model.restore_best=false", f"model.max_epochs={epochs}")
    for o in early.decoder.outputs:
        a, b = early.metrics[f"test_r2_{o}"], full.metrics[f"test_r2_{o}"]
        print(f"thesis_mlp R² {o}: early-stopped {a:.3f} in {early.info['fit_seconds']:.1f} s "
              f"({len(early.decoder.curves.val)} epochs) vs the study's full {epochs} epochs (last weights) {b:.3f} in "
              f"{full.info['fit_seconds']:.0f} s (difference {a - b:+.3f}; target: within 0.02 or better)")
    # The study's exact protocol for Q0: every participant's decoder on the random split, batched, beside P01 alone
    participants = sorted(read_manifest(default_dataset()).participants)
    protocol = ("data.split.kind=thesis", "model.patience=null", "model.restore_best=false", f"model.max_epochs={epochs}")
    alone = train_p01("thesis_mlp", *protocol, "trainer.threads=1")  # one thread, as each of a study's workers
    q0 = batching.thesis_q0(default_dataset(), epochs, 2, participants)
    one = alone.info["fit_seconds"]
    print(f"thesis protocol, Q0 ({len(participants)} × thesis_mlp, {epochs} epochs of batch 32, random split, no early "
          f"stopping), {batching.load_note()}: batched {q0['seconds'] / 60:.1f} min in all, tracked, on 2 processes "
          f"(batches of {q0['batches']}; target ≤ 10 min) vs one at a time ≈ {len(participants) * one / 60:.0f} min "
          f"({one:.0f} s for P01 alone, measured here; ≈ {len(participants) * one / 120:.0f} min on 2 processes)")
    row = next(r for r in q0["rows"] if r["participant"] == participants[0])
    for o in alone.decoder.outputs:
        a, b = row[f"test_r2_{o}"], alone.metrics[f"test_r2_{o}"]
        print(f"  {participants[0]} test R² {o}: batched {a:.3f} vs alone {b:.3f} (difference {a - b:+.4f}; "
              f"target within ±0.02)")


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
