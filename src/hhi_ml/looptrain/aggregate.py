"""The aggregated data set of loop training: the recorded trials' split plus every round's rollouts.

A rollout is a trial of its own: its windows are made by the recorded data's machinery
(:func:`~hhi_ml.models.windows.make_windows`, the decoder's delay and history, never across a
trial), with trial and block ids above every recorded one (:data:`ROLLOUT_TRIAL_BASE`), so the
split never confuses the two. Whole rollouts go to validation (a share of each round's) or to
training; the test set is the recorded held-out trials, the same in every round.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from hhi_ml.errors import HhiError
from hhi_ml.models.windows import Windows, make_windows

ROLLOUT_TRIAL_BASE = 1_000_000  # trial ids of rollouts start here; a recorded participant has far fewer trials


@dataclass
class RolloutSet:
    """Rollouts of one or more rounds: windows per rollout and where each came from."""

    windows: list[Windows] = field(default_factory=list)
    sources: list[dict] = field(default_factory=list)  # round, block, trial (the recorded trial walked), seed

    def add(self, frame: pd.DataFrame, source: dict, inputs, outputs, delay: int, history: int,
            stride: int = 1) -> bool:
        """Windows of one rollout frame, every ``stride``-th target kept (neighbouring samples at
        the dataset rate are near copies: training time, not information); False (and nothing
        added) if it is shorter than one window."""
        if len(frame) <= delay + history - 1:
            return False
        number = len(self.windows)
        trial_frame = frame.assign(block=int(source["round"]), trial=number)
        w = make_windows(trial_frame, tuple(inputs), tuple(outputs), delay, history, learning_window=False,
                         where=f"rollout of round {source['round']} on block {source['block']} trial {source['trial']}")
        w = w.subset(np.arange(0, len(w), max(1, int(stride))))
        w.trial = np.full(len(w), ROLLOUT_TRIAL_BASE + number)
        w.block = np.full(len(w), ROLLOUT_TRIAL_BASE + int(source["round"]))
        self.windows.append(w)
        self.sources.append(dict(source, samples=len(w)))
        return True

    def rolled_out(self) -> list[tuple[int, int]]:
        """The recorded trials (block, trial) whose leaders were walked, in order, once each."""
        return list(dict.fromkeys((int(s["block"]), int(s["trial"])) for s in self.sources))


class Aggregate:
    """The recorded DataModule with rollouts added to training and validation (its test unchanged).

    Behaves as the DataModule for :mod:`hhi_ml.training`'s logging (``train``, ``val``, ``test``,
    ``describe``, ``frame`` …: every other attribute is the recorded one's).
    """

    def __init__(self, recorded, rollouts: RolloutSet, val_share: float, seed: int, keep_recorded: bool = True):
        self.recorded = recorded
        held_out = set(np.unique(recorded.test.trial).tolist())
        if held_out & {int(t) for w in rollouts.windows for t in np.unique(w.trial)}:
            raise HhiError("loop-train: a rollout has the trial id of a held-out recorded trial")  # never: ids differ
        n = len(rollouts.windows)
        order = np.random.default_rng(seed).permutation(n)
        n_val = int(round(n * float(val_share))) if n > 1 else 0
        val_idx, train_idx = set(order[:n_val].tolist()), order[n_val:]
        base_train = [recorded.train] if keep_recorded else []
        self.train = Windows.concatenate(base_train + [rollouts.windows[i] for i in sorted(train_idx)])
        self.val = Windows.concatenate([recorded.val] + [rollouts.windows[i] for i in sorted(val_idx)])
        self.test = recorded.test
        self.rollout_samples = int(sum(len(w) for w in rollouts.windows))
        if len(self.train) == 0:
            raise HhiError("loop-train: no training samples (loop.keep_recorded=false and no rollout long enough)")

    def __getattr__(self, name):
        if name == "recorded":  # not yet set (a copy being made): no recursion
            raise AttributeError(name)
        return getattr(self.recorded, name)

    def describe(self) -> dict:
        return {**self.recorded.describe(), "train": len(self.train), "val": len(self.val), "test": len(self.test),
                "rollout_samples": self.rollout_samples,
                "samples": len(self.train) + len(self.val) + len(self.test)}
