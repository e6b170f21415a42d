"""Samples for decoders: each target twist with the wrench history that may predict it.

For a target at sample t of a trial, the input window is the wrench at samples
t − d − h + 1 … t − d, where d is the delay and h the history length in samples. Windows never
reach across a trial boundary: a target without a full window inside its own trial is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from hhi_ml.dataset.schema import INPUT_SUBSETS
from hhi_ml.errors import HhiError


def resolve_inputs(inputs) -> tuple[str, ...]:
    """A named subset (``all``, ``planar``, …) or an explicit list of columns."""
    if isinstance(inputs, str):
        if inputs not in INPUT_SUBSETS:
            raise HhiError(f"data.inputs={inputs!r}: expected a subset ({', '.join(INPUT_SUBSETS)}) or a list of columns")
        return tuple(INPUT_SUBSETS[inputs])
    columns = tuple(str(c) for c in inputs)
    if not columns:
        raise HhiError("data.inputs is empty: expected at least one input column")
    return columns


def inputs_tag(inputs) -> str:
    """A short name for an input selection, for run names and tags."""
    if isinstance(inputs, str):
        return inputs
    cols = tuple(inputs)
    for name, subset in INPUT_SUBSETS.items():
        if cols == tuple(subset):
            return name
    return "+".join(cols)


def ms_to_samples(ms: float, rate_hz: float) -> int:
    return int(round(float(ms) * rate_hz / 1000.0))


@dataclass
class Windows:
    """Decoder samples: inputs (N, h, k), targets (N, m), trial id and source row per sample."""

    inputs: np.ndarray
    targets: np.ndarray
    trial: np.ndarray  # integer trial id per sample (for grouped splits)
    row: np.ndarray  # row of the target in the participant's frame
    time: np.ndarray  # time of the target within its trial [s]

    def __len__(self) -> int:
        return len(self.targets)

    def subset(self, index: np.ndarray) -> "Windows":
        return Windows(self.inputs[index], self.targets[index], self.trial[index], self.row[index], self.time[index])

    @staticmethod
    def concatenate(parts: list["Windows"]) -> "Windows":
        return Windows(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("inputs", "targets", "trial", "row", "time")))


def make_windows(
    frame: pd.DataFrame,
    inputs: tuple[str, ...],
    outputs: tuple[str, ...],
    delay: int,
    history: int,
    *,
    learning_window: bool = True,
    where: str = "data",
) -> Windows:
    """Build decoder samples from one participant's frame (``delay``/``history`` in samples).

    ``history`` counts the samples in each input window (1 = the instantaneous wrench).
    With ``learning_window`` only targets inside the labelled ``window`` are kept.
    Targets may be absent (``outputs=()``) to build inputs for prediction.
    """
    missing = [c for c in (*inputs, *outputs) if c not in frame.columns]
    if missing:
        have = ", ".join(c for c in frame.columns)
        raise HhiError(f"{where}: no column {', '.join(missing)} in the dataset (it has {have})")
    if delay < 0 or history < 1:
        raise HhiError(f"{where}: delay must be ≥ 0 samples and history ≥ 1 (got {delay}, {history})")
    if learning_window and "window" not in frame:
        raise HhiError(f"{where}: no 'window' column; label the dataset first (hhi-ml label)")
    wrench = frame[list(inputs)].to_numpy(dtype=np.float32)
    target = frame[list(outputs)].to_numpy(dtype=np.float32) if outputs else np.zeros((len(frame), 0), np.float32)
    keep = frame["window"].to_numpy(dtype=bool) if learning_window else np.ones(len(frame), bool)
    times = frame["time"].to_numpy(dtype=np.float64)
    span = delay + history - 1
    xs, ys, ids, rows = [], [], [], []
    groups = frame.groupby(["block", "trial"], sort=False).indices
    for trial_id, ((block, trial), index) in enumerate(groups.items()):
        index = np.sort(index)
        if len(index) <= span:
            raise HhiError(
                f"{where}: delay {delay} + history {history} samples is longer than block {block} trial {trial} "
                f"({len(index)} samples)"
            )
        # window j covers rows index[j : j + history] and predicts index[j + span]
        view = np.lib.stride_tricks.sliding_window_view(wrench[index], history, axis=0)  # (n-h+1, k, h)
        targets_at = index[span:]
        sel = keep[targets_at]
        xs.append(view[: len(targets_at)][sel].transpose(0, 2, 1))
        ys.append(target[targets_at][sel])
        rows.append(targets_at[sel])
        ids.append(np.full(int(sel.sum()), trial_id))
    rows_all = np.concatenate(rows)
    return Windows(
        inputs=np.ascontiguousarray(np.concatenate(xs)),
        targets=np.concatenate(ys),
        trial=np.concatenate(ids),
        row=rows_all,
        time=times[rows_all],
    )
