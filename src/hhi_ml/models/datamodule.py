"""The Lightning DataModule: one participant's windows, split, scaled on the training set only."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import torch

from hhi_ml.dataset.io import read_manifest, read_participant
from hhi_ml.models.scaler import ZScore
from hhi_ml.models.splits import Split, split_indices
from hhi_ml.models.windows import Windows, make_windows, ms_to_samples, resolve_inputs


class OneBatch:
    """An iterable yielding the whole (inputs, targets) tensor pair once per epoch."""

    def __init__(self, tensors: tuple[torch.Tensor, torch.Tensor]):
        self.tensors = tensors

    def __iter__(self):
        yield self.tensors

    def __len__(self) -> int:
        return 1


class TwistDataModule(L.LightningDataModule):
    """Serves (wrench window → twist) samples of one participant as in-memory tensors.

    ``delay_ms`` takes the wrench from that much earlier than the twist it predicts;
    ``history_ms`` adds that span of past samples to each window. Neither crosses a trial.
    The split keeps whole trials apart unless ``split.kind == "thesis"``. Scalers are fitted on
    the training samples only and are handed to the decoder, which saves them.
    """

    def __init__(self, dataset_dir: str, participant, inputs="all", outputs=("v", "omega"),
                 delay_ms: float = 0.0, history_ms: float = 0.0, window: bool = True,
                 split: dict | None = None, scale_inputs: bool = True, limit_s: float | None = None):
        super().__init__()
        self.dataset_dir = Path(dataset_dir)
        # one participant, or several pooled (their trials stay distinct for the split)
        self.participants = [str(p) for p in participant] if isinstance(participant, (list, tuple)) else [str(participant)]
        self.participant = "+".join(self.participants)
        self.inputs, self.outputs = resolve_inputs(inputs), tuple(outputs)
        self.delay_ms, self.history_ms, self.window = float(delay_ms), float(history_ms), bool(window)
        self.split_cfg = dict(split or {})
        self.scale_inputs = bool(scale_inputs)
        self.limit_s = None if limit_s is None else float(limit_s)
        self.manifest = None
        self._given_scalers = None

    def use_scalers(self, input_scaler: ZScore, output_scaler: ZScore) -> None:
        """Serve data scaled as an existing decoder expects (fine-tuning keeps its scalers)."""
        self._given_scalers = (input_scaler, output_scaler)
        if self.manifest is not None:
            self.input_scaler, self.output_scaler = input_scaler, output_scaler

    def setup(self, stage: str | None = None) -> None:
        if self.manifest is not None:
            return
        self.manifest = read_manifest(self.dataset_dir)
        self.sample_rate_hz = self.manifest.sample_rate_hz
        self.delay = ms_to_samples(self.delay_ms, self.sample_rate_hz)
        self.history = 1 + ms_to_samples(self.history_ms, self.sample_rate_hz)
        parts, self.frames = [], {}
        for pid in self.participants:
            frame = read_participant(self.dataset_dir, pid, labelled=True, manifest=self.manifest)
            self.frames[pid] = frame
            w = make_windows(frame, self.inputs, self.outputs, self.delay, self.history,
                             learning_window=self.window, where=str(self.dataset_dir / f"{pid}.parquet"))
            if parts:
                w.trial = w.trial + parts[-1].trial.max() + 1
            parts.append(w)
        self.frame = self.frames[self.participants[0]]
        self.all = parts[0] if len(parts) == 1 else Windows.concatenate(parts)
        self.split: Split = split_indices(self.all.trial, **self.split_cfg)
        train, val = self.split.train, self.split.val
        if self.limit_s is not None:
            # Adaptation: learn from the first limit_s seconds of training data, in recording
            # order, and select on nothing else (validation = the same samples).
            keep = max(1, int(round(self.limit_s * self.sample_rate_hz)))
            train = val = np.sort(train)[:keep]
        self.train, self.val, self.test = (self.all.subset(i) for i in (train, val, self.split.test))
        if self._given_scalers is not None:
            self.input_scaler, self.output_scaler = self._given_scalers
        else:
            self.input_scaler = ZScore.fit(self.train.inputs, enabled=self.scale_inputs)
            self.output_scaler = ZScore.fit(self.train.targets)

    def scaled(self, part: Windows) -> tuple[np.ndarray, np.ndarray]:
        return self.input_scaler.transform(part.inputs), self.output_scaler.transform(part.targets)

    def _tensors(self, part: Windows) -> OneBatch:
        x, y = self.scaled(part)
        return OneBatch((torch.from_numpy(x), torch.from_numpy(y)))

    def train_dataloader(self):
        return self._tensors(self.train)

    def val_dataloader(self):
        return self._tensors(self.val)

    def test_dataloader(self):
        return self._tensors(self.test)

    def describe(self) -> dict:
        return {"samples": len(self.all), "train": len(self.train), "val": len(self.val), "test": len(self.test),
                "trials": int(len(np.unique(self.all.trial))), "delay_samples": self.delay,
                "history_samples": self.history}
