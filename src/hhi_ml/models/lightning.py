"""Training neural decoders with Lightning, fast.

The data are tiny (thousands of samples), so they live in memory as tensors: each epoch is one
"batch" holding the whole training set, and ``training_step`` walks it in shuffled minibatches
with manual optimisation. Lightning then pays its per-step overhead once per epoch rather than
once per minibatch — the difference between ~875 s and seconds for the study's budget.
Early stopping on validation loss ends a run once it has converged; the best weights are kept.
"""

from __future__ import annotations

import copy
import logging
import warnings

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback, EarlyStopping
from torch.nn import functional as F

from hhi_ml.models.networks import build_network

# Lightning's banner lines (GPU/TPU availability, a logging tip) on every fit are noise here.
for _name in ("lightning.pytorch.utilities.rank_zero", "lightning.pytorch.accelerators.cuda", "lightning.fabric"):
    logging.getLogger(_name).setLevel(logging.WARNING)
warnings.filterwarnings("ignore", message=".*isinstance\\(treespec, LeafSpec\\).*")
warnings.filterwarnings("ignore", message=".*does not have many workers.*")

OPTIMIZERS = {"rmsprop": torch.optim.RMSprop, "adam": torch.optim.Adam, "adamw": torch.optim.AdamW}


class DecoderModule(L.LightningModule):
    """A twist regressor; every constructor argument is a primitive (checkpoints load weights_only)."""

    def __init__(self, net: dict, n_inputs: int, history: int, n_outputs: int, optimizer: dict,
                 batch_size: int, seed: int = 0):
        super().__init__()
        self.save_hyperparameters()
        self.net = build_network(net, n_inputs, history, n_outputs)
        self.automatic_optimization = False
        self._shuffle = torch.Generator().manual_seed(seed)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def configure_optimizers(self):
        spec = dict(self.hparams.optimizer)
        name = spec.pop("name")
        if name not in OPTIMIZERS:
            raise ValueError(f"optimizer {name!r}: expected one of {', '.join(OPTIMIZERS)}")
        return OPTIMIZERS[name](self.parameters(), **spec)

    def training_step(self, batch, batch_idx):
        x, y = batch
        # The bare optimiser and loss.backward(): on one CPU device in fp32 this is what
        # manual_backward/LightningOptimizer do, without their per-minibatch hook overhead,
        # which at batch 32 doubles the cost of an epoch.
        opt = self.optimizers().optimizer
        size = int(self.hparams.batch_size)
        order = torch.randperm(len(x), generator=self._shuffle)
        total = torch.zeros(())
        for start in range(0, len(x), size):
            idx = order[start:start + size]
            loss = F.mse_loss(self.net(x[idx]), y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.detach() * len(idx)
        self.log("train_loss", total / len(x), on_step=False, on_epoch=True)

    def validation_step(self, batch, batch_idx):
        x, y = batch
        self.log("val_loss", F.mse_loss(self(x), y), on_step=False, on_epoch=True)


class LossCurves(Callback):
    """Keeps the per-epoch losses (for plots) and the weights of the best validation epoch,
    restored at the end unless ``restore_best`` is false (the study kept its last epoch's)."""

    def __init__(self, restore_best: bool = True):
        self.restore_best = restore_best
        self.train, self.val = [], []
        self.best, self.best_state, self.best_epoch = float("inf"), None, -1

    def on_train_epoch_end(self, trainer, module):
        if "train_loss" in trainer.callback_metrics:
            self.train.append(float(trainer.callback_metrics["train_loss"]))

    def on_validation_epoch_end(self, trainer, module):
        if trainer.sanity_checking or "val_loss" not in trainer.callback_metrics:
            return
        loss = float(trainer.callback_metrics["val_loss"])
        self.val.append(loss)
        if loss < self.best:
            self.best, self.best_epoch = loss, trainer.current_epoch
            self.best_state = copy.deepcopy(module.state_dict())

    def on_fit_end(self, trainer, module):
        if self.restore_best and self.best_state is not None:
            module.load_state_dict(self.best_state)


def fit_module(module: DecoderModule, datamodule: L.LightningDataModule, *, max_epochs: int,
               patience: int | None, min_delta: float = 0.0, logger=None, progress: bool = False,
               callbacks: list[Callback] | None = None, restore_best: bool = True) -> LossCurves:
    """Fit in memory; ``patience=None`` spends the whole epoch budget (the study's protocol).

    Extra ``callbacks`` (e.g. an Optuna pruner reading ``val_loss``) join the run.
    """
    curves = LossCurves(restore_best)
    callbacks = [curves, *(callbacks or [])]
    if patience is not None:
        callbacks.append(EarlyStopping(monitor="val_loss", patience=int(patience), min_delta=min_delta, mode="min"))
    trainer = L.Trainer(
        max_epochs=int(max_epochs), accelerator="cpu", devices=1, logger=logger if logger is not None else False,
        callbacks=callbacks, enable_checkpointing=False, enable_progress_bar=progress,
        enable_model_summary=False, num_sanity_val_steps=0, log_every_n_steps=1, deterministic=True,
    )
    trainer.fit(module, datamodule=datamodule)
    return curves
