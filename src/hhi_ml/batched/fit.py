"""Fit M decoders' networks at once, each exactly as :func:`hhi_ml.models.lightning.fit_network` would alone.

What each member sees is its own run's: its own training set, shuffled every epoch by its own
generator (``torch.Generator().manual_seed(seed)``, one ``randperm`` per epoch, as
``DecoderModule`` draws it), walked in minibatches of ``batch_size`` with a short last one; the
MSE of each minibatch; its optimiser's step per minibatch; its validation loss once per epoch;
early stopping on it (Lightning's rule: better only by more than ``min_delta``, ``patience``
epochs without, or a non-finite loss); the best epoch's weights kept (``restore_best``) or the
last.

Members of unequal size are padded: every epoch is laid out as ``[steps, M, batch]`` indices
(pre-gathered, so a step slices tensors and calls no Python per member), padded rows weigh 0 in
the loss — so their gradient is exactly 0 — and a member whose epoch has fewer minibatches than
the longest takes no optimiser step in the extra ones (:class:`StackedOptimizer` ``active``). A
member that stops is written back into its network and dropped from the stack, so finished
members cost nothing. What can differ from a single run is floating-point summation order
(batched matrix kernels), which moves results by float32 rounding and, through the training
dynamics, by a little more: the equivalence test bounds it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import torch
from torch import nn

from hhi_ml.batched.optim import StackedOptimizer, clip_gradients
from hhi_ml.batched.stack import StackedMLP


@dataclass
class Member:
    """One decoder's network and z-scored data: ``train`` / ``val`` = (x (N, h, c), y (N, o)) float32."""

    net: nn.Module
    train: tuple[np.ndarray, np.ndarray]
    val: tuple[np.ndarray, np.ndarray]
    seed: int
    max_epochs: int
    patience: int | None = None
    min_delta: float = 0.0
    restore_best: bool = True
    rng_state: torch.Tensor | None = None  # the global generator's state for dropout (as after the net's init)
    max_steps: int = -1  # trainer.max_steps: optimiser steps in all (the epoch it is reached in is validated)


@dataclass
class Curves:
    """Per-epoch losses, the best validation epoch (0-based; −1 if none), optimiser steps taken —
    what :class:`hhi_ml.models.lightning.LossCurves` records for a single fit."""

    train: list[float] = field(default_factory=list)
    val: list[float] = field(default_factory=list)
    best: float = float("inf")
    best_epoch: int = -1
    steps: int = 0
    stopped: str = ""  # why it ended: max_epochs | max_steps | patience | non-finite | hook


class _Data:
    """The live members' data, padded to the longest: ``x`` ``[M, N, in]``, ``y`` ``[M, N, out]``, real rows ``mask``."""

    def __init__(self, parts: Sequence[tuple[np.ndarray, np.ndarray]]):
        self.sizes = np.array([len(y) for _, y in parts])
        longest = int(self.sizes.max())
        width, self.outputs = int(np.prod(parts[0][0].shape[1:])), parts[0][1].shape[1]
        x = np.zeros((len(parts), longest, width), np.float32)
        y = np.zeros((len(parts), longest, self.outputs), np.float32)
        for i, (xi, yi) in enumerate(parts):
            x[i, :len(yi)] = xi.reshape(len(yi), -1)
            y[i, :len(yi)] = yi
        self.x, self.y = torch.from_numpy(x), torch.from_numpy(y)
        self._masks()

    def _masks(self) -> None:
        self.longest = self.x.shape[1]
        self.mask = torch.from_numpy((np.arange(self.longest)[None, :] < self.sizes[:, None]).astype(np.float32))[..., None]
        self.count = torch.from_numpy(self.sizes * self.outputs).float()

    def keep(self, index: np.ndarray) -> None:
        self.sizes, i = self.sizes[index], torch.from_numpy(index)
        self.x, self.y = self.x.index_select(0, i), self.y.index_select(0, i)
        self._masks()

    def epoch(self, orders: Sequence[torch.Tensor], steps: int, batch: int):
        """This epoch's minibatches, pre-gathered: x, y ``[steps, M, batch, …]`` in each member's order
        (padding: its own first row, weighted 0)."""
        index = torch.zeros((len(orders), steps * batch), dtype=torch.long)
        for j, order in enumerate(orders):
            index[j, :len(order)] = order + j * self.longest
            index[j, len(order):] = j * self.longest
        flat = index.view(len(orders), steps, batch).transpose(0, 1).reshape(-1)
        x = self.x.view(-1, self.x.shape[-1]).index_select(0, flat).view(steps, len(orders), batch, -1)
        y = self.y.view(-1, self.outputs).index_select(0, flat).view(steps, len(orders), batch, -1)
        return x, y

    def loss(self, z: torch.Tensor) -> torch.Tensor:
        """Each member's MSE over its real rows (``z``: the stack's output on :attr:`x`)."""
        return (z - self.y).square_().mul_(self.mask).sum(dim=(1, 2)) / self.count


class _Plan:
    """The layout of an epoch for the current members: steps, loss weights and who steps when."""

    def __init__(self, sizes: np.ndarray, batch: int, outputs: int):
        self.batch, members = batch, len(sizes)
        self.steps = np.array([math.ceil(n / batch) for n in sizes])  # minibatches per member per epoch
        self.length = int(self.steps.max())
        self.full = int(self.steps.min())  # steps every member takes
        rows = np.arange(self.length * batch)
        weight = np.zeros((members, self.length * batch), np.float32)
        for m, n in enumerate(sizes):
            last = n - (self.steps[m] - 1) * batch  # rows of the short last minibatch
            weight[m, :n] = 2.0 / (batch * outputs)  # mse_loss's gradient scale, 2 / numel
            weight[m, (self.steps[m] - 1) * batch:n] = 2.0 / (last * outputs)
        valid = rows[None, :] < sizes[:, None]
        self.weight = torch.from_numpy(self._steps_first(weight))[..., None]  # [S, M, B, 1]
        self.valid = torch.from_numpy(self._steps_first(valid.astype(np.float32)))[..., None]
        self.active = np.arange(self.length)[:, None] < self.steps[None, :]  # [S, M]

    def _steps_first(self, a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a.reshape(a.shape[0], self.length, self.batch).transpose(1, 0, 2))

    def epoch(self, take: np.ndarray, sizes: np.ndarray):
        """(loss weights, valid rows, who steps when, rows seen) of an epoch in which member j takes
        only its first ``take[j]`` minibatches (``trainer.max_steps`` reached inside the epoch)."""
        if (take >= self.steps).all():
            return self.weight, self.valid, self.active, sizes
        weight, valid, active = self.weight.clone(), self.valid.clone(), self.active.copy()
        for j in np.flatnonzero(take < self.steps):
            weight[take[j]:, j] = 0.0
            valid[take[j]:, j] = 0.0
            active[take[j]:, j] = False
        return weight, valid, active, np.minimum(sizes, take * self.batch)


class _Stopping:
    """Per member: the best weights (LossCurves: strictly lower validation loss) and early stopping
    (Lightning's EarlyStopping for "min": current − min_delta < best with min_delta ≤ 0; patience;
    a non-finite loss stops), by original member index."""

    def __init__(self, members: Sequence[Member], flat: torch.Tensor):
        n = len(members)
        self.best = flat.clone()
        self.best_loss = torch.full((n,), float("inf"))
        self.es_best = torch.full((n,), float("inf"))
        self.wait = np.zeros(n, np.int64)
        self.patience = np.array([-1 if m.patience is None else int(m.patience) for m in members])
        self.min_delta = torch.tensor([-abs(float(m.min_delta)) for m in members], dtype=torch.float32)

    def update(self, alive: np.ndarray, val_loss: torch.Tensor, flat: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """(improved: new best weights kept, better: early stopping's improvement) of the live members."""
        keep = torch.from_numpy(alive)
        improved = val_loss < self.best_loss[keep]
        if improved.any():
            self.best_loss[keep] = torch.where(improved, val_loss, self.best_loss[keep])
            self.best.index_copy_(0, keep, torch.where(improved[:, None], flat, self.best.index_select(0, keep)))
        better = (val_loss - self.min_delta[keep]) < self.es_best[keep]
        self.es_best[keep] = torch.where(better, val_loss, self.es_best[keep])
        return improved.numpy(), better.numpy()

    def reason(self, m: int, loss: float, better: bool) -> str:
        if self.patience[m] < 0:
            return ""
        if not math.isfinite(loss):
            return "non-finite"
        self.wait[m] = 0 if better else self.wait[m] + 1
        return "patience" if self.wait[m] >= self.patience[m] else ""


def fit_members(members: Sequence[Member], *, optimizer: dict, batch_size: int,
                gradient_clip_val: float | None = None, gradient_clip_algorithm: str = "norm",
                on_epoch: Callable[[int, np.ndarray, np.ndarray], np.ndarray | None] | None = None) -> list[Curves]:
    """Fit every member's ``net`` in place (eval mode at the end); one :class:`Curves` per member.

    ``on_epoch(epoch, members, val_losses)`` may return a boolean array: members to stop now
    (``members``: the original indices of those still training).
    """
    fit = _Fit(members, optimizer, int(batch_size), gradient_clip_val, gradient_clip_algorithm)
    epoch = 0
    while len(fit.alive):
        take, train_loss = fit.train_epoch()
        with torch.no_grad():  # every member's validation loss in one forward pass
            val_loss = fit.val.loss(fit.stack.forward(fit.val.x, keep=False))
        improved, better = fit.stopping.update(fit.alive, val_loss, fit.stack.flat)
        losses = val_loss.tolist()
        hook = on_epoch(epoch, fit.alive.copy(), np.array(losses)) if on_epoch else None
        stop = fit.record(epoch, take, train_loss, losses, improved, better, hook)
        epoch += 1
        if stop.any():  # the others go on without it
            fit.drop(stop)
    return fit.curves


class _Fit:
    """The stacked members still training (``alive``: their original indices) and what each has recorded."""

    def __init__(self, members: Sequence[Member], optimizer: dict, batch: int, clip_val: float | None, clip_algorithm: str):
        self.members, self.batch, self.clip = members, batch, (clip_val, clip_algorithm)
        self.curves = [Curves() for _ in members]
        self.nets = [m.net for m in members]
        for net in self.nets:
            net.train()
        self.stack = StackedMLP(self.nets)
        self.opt = StackedOptimizer(self.stack.flat, self.stack.grad, optimizer)
        self.data, self.val = _Data([m.train for m in members]), _Data([m.val for m in members])
        self.shuffles = [torch.Generator().manual_seed(int(m.seed)) for m in members]  # DecoderModule's, per member
        self.drops = [_generator(m.rng_state) for m in members] if self.stack.dropout else []
        self.stopping = _Stopping(members, self.stack.flat)
        self.max_epochs = np.array([int(m.max_epochs) for m in members])
        self.budget = np.array([int(m.max_steps) if int(m.max_steps) >= 0 else np.iinfo(np.int64).max for m in members])
        self.alive = np.arange(len(members))  # original index of each stacked member
        self.plan = _Plan(self.data.sizes, batch, self.data.outputs)

    def train_epoch(self) -> tuple[np.ndarray, list[float]]:
        """One epoch of every member's minibatches; the steps each took and its train_loss."""
        stack, data, plan, alive = self.stack, self.data, self.plan, self.alive
        orders = [torch.randperm(int(n), generator=self.shuffles[m]) for n, m in zip(data.sizes, alive)]
        xe, ye = data.epoch(orders, plan.length, plan.batch)
        out = torch.empty_like(ye)
        take = np.minimum(plan.steps, self.budget[alive] - np.array([self.curves[m].steps for m in alive]))
        weight, valid, active, seen = plan.epoch(take, data.sizes)
        full, last = min(plan.full, int(take.min())), int(take.max())
        for s in range(last):
            masks = _dropout_masks(weight, stack, s, alive, self.drops) if self.drops else None
            z, saved = stack.forward(xe[s], masks, out=out[s])
            stack.backward(torch.sub(z, ye[s]).mul_(weight[s]), saved, masks)
            clip_gradients(stack.grad, *self.clip)
            self.opt.step(None if s < full else active[s])
        # train_loss: Σ over the epoch's minibatches of loss × rows / rows = SSE / (rows seen · outputs)
        sse = ((out[:last] - ye[:last]).square_().mul_(valid[:last])).sum(dim=(0, 2, 3))
        return take, (sse / torch.from_numpy(seen * data.outputs).float()).tolist()

    def record(self, epoch: int, take, train_loss, losses, improved, better, hook) -> np.ndarray:
        """The epoch into each member's curves; those finished (a boolean per stacked member) written
        back into their own networks, their best (or last) weights."""
        stop = np.zeros(len(self.alive), bool)
        for j, m in enumerate(self.alive):
            c = self.curves[m]
            c.train.append(train_loss[j])
            c.val.append(losses[j])
            c.steps += int(take[j])
            if improved[j]:
                c.best, c.best_epoch = losses[j], epoch
            reason = self._reason(m, epoch, losses[j], bool(better[j]), hook is not None and bool(hook[j]))
            if reason:
                c.stopped, stop[j] = reason, True
                if self.members[m].restore_best and c.best_epoch >= 0:
                    self.stack.write_back(m, self.nets[m], self.stopping.best)
                else:
                    self.stack.write_back(j, self.nets[m])
                self.nets[m].eval()
        return stop

    def _reason(self, m: int, epoch: int, loss: float, better: bool, hooked: bool) -> str:
        """Why member ``m`` stops after this epoch ("" if it goes on); early stopping's reason first."""
        reason = self.stopping.reason(m, loss, better)
        if not reason and epoch + 1 >= self.max_epochs[m]:
            reason = "max_epochs"
        if not reason and self.curves[m].steps >= self.budget[m]:
            reason = "max_steps"
        if not reason and hooked:
            reason = "hook"
        return reason

    def drop(self, stop: np.ndarray) -> None:
        """The finished members out of the stack, its optimiser and data: they cost nothing more."""
        rest = np.flatnonzero(~stop)
        index = torch.from_numpy(rest)
        self.stack.keep(index)
        self.opt.keep(index, self.stack.flat, self.stack.grad)
        self.data.keep(rest)
        self.val.keep(rest)
        self.alive = self.alive[rest]
        if len(self.alive):
            self.plan = _Plan(self.data.sizes, self.batch, self.data.outputs)


def _generator(state: torch.Tensor | None) -> torch.Generator:
    g = torch.Generator()
    g.set_state(state if state is not None else torch.get_rng_state())
    return g


def _dropout_masks(weight: torch.Tensor, stack: StackedMLP, s: int, alive: np.ndarray, gens) -> list[torch.Tensor]:
    """Each member's dropout multipliers for step ``s``, drawn from its own generator in the order
    and shapes ``nn.Dropout`` draws them alone (``bernoulli_(1 − p)`` on its minibatch's rows)."""
    p, B = stack.dropout, weight.shape[2]
    masks = [torch.zeros((len(alive), B, out_features)) for out_features, _ in stack.shapes[:-1]]
    rows = weight[s, :, :, 0] > 0
    counts = rows.sum(dim=1).tolist()
    for j, m in enumerate(alive):
        if not counts[j]:
            continue
        for mask in masks:  # layer by layer, as the forward pass draws them
            mask[j, :counts[j]] = torch.empty((counts[j], mask.shape[2])).bernoulli_(1 - p, generator=gens[m]).div_(1 - p)
    return masks
