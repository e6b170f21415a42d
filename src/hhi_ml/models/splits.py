"""Train / validation / test splits.

``trial`` (default) keeps whole trials apart: neighbouring 100 Hz samples are near copies, so a
sample-level split scores a decoder on data it has all but seen. ``kfold`` does the same over
``folds`` trial folds. ``thesis`` reproduces the study's protocol — a random 80/20 split of
samples — and is reported as such, beside ``trial``, never instead of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hhi_ml.errors import HhiError

KINDS = ("trial", "kfold", "thesis")


@dataclass
class Split:
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


def _take(n: int, fraction: float) -> int:
    return max(1, int(round(n * fraction)))


def split_indices(trial: np.ndarray, kind: str = "trial", test: float = 0.2, val: float = 0.2,
                  seed: int = 0, folds: int = 5, fold: int = 0) -> Split:
    """Index arrays into the samples, given each sample's trial id."""
    if kind not in KINDS:
        raise HhiError(f"data.split.kind={kind!r}: expected one of {', '.join(KINDS)}")
    if not (0 < test < 1 and 0 < val < 1):
        raise HhiError(f"data.split: test={test}, val={val}; expected fractions strictly between 0 and 1")
    rng = np.random.default_rng(seed)
    if kind == "thesis":
        order = rng.permutation(len(trial))
        n_test = _take(len(order), test)
        rest = order[n_test:]
        n_val = _take(len(rest), val)
        split = Split(train=np.sort(rest[n_val:]), val=np.sort(rest[:n_val]), test=np.sort(order[:n_test]))
    else:
        trials = rng.permutation(np.unique(trial))
        if kind == "trial":
            test_trials = trials[: _take(len(trials), test)]
        else:
            if not 2 <= folds <= len(trials) or not 0 <= fold < folds:
                raise HhiError(f"data.split: fold {fold} of {folds} folds over {len(trials)} trials is not a valid fold")
            test_trials = np.array_split(trials, folds)[fold]
        rest = np.setdiff1d(trials, test_trials, assume_unique=True)
        rest = rng.permutation(rest)
        val_trials = rest[: _take(len(rest), val)] if len(rest) > 1 else rest[:0]
        train_trials = np.setdiff1d(rest, val_trials, assume_unique=True)
        split = Split(train=np.flatnonzero(np.isin(trial, train_trials)),
                      val=np.flatnonzero(np.isin(trial, val_trials)),
                      test=np.flatnonzero(np.isin(trial, test_trials)))
    for name in ("train", "val", "test"):
        if len(getattr(split, name)) == 0:
            raise HhiError(
                f"data.split: the {name} set is empty ({kind} split of {len(np.unique(trial))} trials, "
                f"{len(trial)} samples); expected at least 3 trials, or use more data"
            )
    return split
