"""Training neural decoders with Lightning, fast.

The data are tiny (thousands of samples), so they live in memory as tensors: each epoch is one
"batch" holding the whole training set, and ``training_step`` walks it in shuffled minibatches
with manual optimisation. Lightning then pays its per-step overhead once per epoch rather than
once per minibatch — the difference between ~875 s and seconds for the study's budget.

Lightning still counts what happens: every minibatch is one optimiser step on
``trainer.global_step`` (so ``max_steps``, step-based schedules and checkpoints see real steps),
and the trainer options a user can set (:mod:`hhi_ml.models.trainer_options`) either work or are refused.
Early stopping on validation loss ends a run once it has converged; the best weights are kept.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Mapping

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback, EarlyStopping
from torch import nn
from torch.nn import functional as F

from hhi_ml.errors import HhiError
from hhi_ml.models.datamodule import OneBatch
from hhi_ml.models.trainer_options import trainer_options

OPTIMIZERS = {"rmsprop": torch.optim.RMSprop, "adam": torch.optim.Adam, "adamw": torch.optim.AdamW}

class DecoderModule(L.LightningModule):
    """Trains ``net`` (a plain ``nn.Module``, owned by the decoder) with MSE in shuffled minibatches."""

    def __init__(self, net: nn.Module, optimizer: dict, batch_size: int, seed: int = 0,
                 gradient_clip_val: float | None = None, gradient_clip_algorithm: str = "norm"):
        super().__init__()
        self.save_hyperparameters(ignore=["net"])
        self.net = net
        self.automatic_optimization = False
        self._shuffle = torch.Generator().manual_seed(seed)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def configure_optimizers(self):
        spec = dict(self.hparams.optimizer)
        name = spec.pop("name")
        if name not in OPTIMIZERS:
            raise HhiError(f"model.optimizer.name={name!r}: expected one of {', '.join(OPTIMIZERS)}")
        return OPTIMIZERS[name](self.parameters(), **spec)

    def training_step(self, batch, batch_idx):
        x, y = batch
        # The bare optimiser and loss.backward(): on one CPU device in fp32 this is what
        # manual_backward/LightningOptimizer.step do, without their per-minibatch hook overhead
        # (a fifth of an epoch at batch 32). Each step is still counted where Lightning counts
        # manual steps, so trainer.global_step is the number of minibatches and max_steps holds.
        opt = self.optimizers().optimizer
        steps = self.trainer.fit_loop.epoch_loop.manual_optimization.optim_step_progress
        max_steps = self.trainer.max_steps
        clip, algorithm = self.hparams.gradient_clip_val, self.hparams.gradient_clip_algorithm
        params = [p for p in self.net.parameters() if p.requires_grad]
        size = int(self.hparams.batch_size)
        order = torch.randperm(len(x), generator=self._shuffle)
        total, seen = torch.zeros(()), 0
        for start in range(0, len(x), size):
            if 0 <= max_steps <= steps.total.completed:
                break
            idx = order[start:start + size]
            loss = F.mse_loss(self.net(x[idx]), y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if clip is not None:
                if algorithm == "norm":
                    nn.utils.clip_grad_norm_(params, float(clip))
                else:
                    nn.utils.clip_grad_value_(params, float(clip))
            steps.increment_ready()
            opt.step()
            steps.increment_completed()
            total += loss.detach() * len(idx)
            seen += len(idx)
        self.log("train_loss", total / max(seen, 1), on_step=False, on_epoch=True)

    def validation_step(self, batch, batch_idx):
        x, y = batch
        self.log("val_loss", F.mse_loss(self(x), y), on_step=False, on_epoch=True)


class LossCurves(Callback):
    """Keeps the per-epoch losses (for plots) and the weights of the best validation epoch,
    restored at the end unless ``restore_best`` is false (the study kept its last epoch's);
    ``steps`` is the number of optimiser steps (minibatches) taken."""

    def __init__(self, restore_best: bool = True):
        self.restore_best = restore_best
        self.train, self.val = [], []
        self.best, self.best_state, self.best_epoch = float("inf"), None, -1
        self.steps = 0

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
            self.best_state = copy.deepcopy(module.net.state_dict())

    def on_train_end(self, trainer, module):
        self.steps = int(trainer.global_step)
        if self.restore_best and self.best_state is not None:
            module.net.load_state_dict(self.best_state)


def fit_network(net: nn.Module, train: tuple[torch.Tensor, torch.Tensor], val: tuple[torch.Tensor, torch.Tensor], *,
                optimizer: dict, batch_size: int, max_epochs: int, patience: int | None, min_delta: float = 0.0,
                restore_best: bool = True, seed: int = 0, logger=None, callbacks: list[Callback] | None = None,
                trainer: Mapping[str, Any] | None = None) -> LossCurves:
    """Fit ``net`` in place on z-scored tensors; ``patience=None`` spends the whole epoch budget
    (the study's protocol). ``trainer`` holds the checked :func:`trainer_options`; extra
    ``callbacks`` (e.g. an Optuna pruner reading ``val_loss``) join the run."""
    options = trainer_options(trainer)
    module = DecoderModule(net, optimizer=dict(optimizer), batch_size=int(batch_size), seed=seed,
                           gradient_clip_val=options["gradient_clip_val"],
                           gradient_clip_algorithm=options["gradient_clip_algorithm"])
    curves = LossCurves(restore_best)
    callbacks = [curves, *(callbacks or [])]
    if patience is not None:
        callbacks.append(EarlyStopping(monitor="val_loss", patience=int(patience), min_delta=min_delta, mode="min"))
    fit = L.Trainer(
        max_epochs=int(max_epochs), max_steps=int(options["max_steps"]), accelerator="cpu", devices=1,
        logger=logger if logger is not None else False, callbacks=callbacks, enable_checkpointing=False,
        enable_progress_bar=bool(options["progress"]), enable_model_summary=False, num_sanity_val_steps=0,
        log_every_n_steps=1, deterministic=True,
    )
    fit.fit(module, train_dataloaders=OneBatch(train), val_dataloaders=OneBatch(val))
    return curves


def steps_per_epoch(samples: int, batch_size: int) -> int:
    return math.ceil(samples / int(batch_size))
