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

    def __init__(self, dataset_dir: str, participant: str, inputs="all", outputs=("v", "omega"),
                 delay_ms: float = 0.0, history_ms: float = 0.0, window: bool = True,
                 split: dict | None = None, scale_inputs: bool = True):
        super().__init__()
        self.dataset_dir, self.participant = Path(dataset_dir), str(participant)
        self.inputs, self.outputs = resolve_inputs(inputs), tuple(outputs)
        self.delay_ms, self.history_ms, self.window = float(delay_ms), float(history_ms), bool(window)
        self.split_cfg = dict(split or {})
        self.scale_inputs = bool(scale_inputs)
        self.manifest = None

    def setup(self, stage: str | None = None) -> None:
        if self.manifest is not None:
            return
        self.manifest = read_manifest(self.dataset_dir)
        self.sample_rate_hz = self.manifest.sample_rate_hz
        frame = read_participant(self.dataset_dir, self.participant, labelled=True, manifest=self.manifest)
        self.frame = frame
        where = f"{self.dataset_dir / (self.participant + '.parquet')}"
        self.delay = ms_to_samples(self.delay_ms, self.sample_rate_hz)
        self.history = 1 + ms_to_samples(self.history_ms, self.sample_rate_hz)
        self.all = make_windows(frame, self.inputs, self.outputs, self.delay, self.history,
                                learning_window=self.window, where=where)
        self.split: Split = split_indices(self.all.trial, **self.split_cfg)
        self.train, self.val, self.test = (self.all.subset(i) for i in (self.split.train, self.split.val, self.split.test))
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
