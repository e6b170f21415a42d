"""The decoders' DataModule: one participant's (or a pool's) decoder windows, split.

It has LightningDataModule's interface (``setup``, ``*_dataloader``) but is a plain class: the
Lightning fit is handed its dataloaders, and a process that never trains through Lightning (a
batched study worker, ``predict``, ``serve``) need not import Lightning (about 5 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hhi_ml.dataset.io import read_manifest, read_participant
from hhi_ml.models.splits import Split, split_indices
from hhi_ml.models.windows import Windows, make_windows, ms_to_samples, realised_ms, resolve_inputs


class OneBatch:
    """An iterable yielding the whole (inputs, targets) tensor pair once per epoch."""

    def __init__(self, tensors: tuple[torch.Tensor, torch.Tensor]):
        self.tensors = tensors

    def __iter__(self):
        yield self.tensors

    def __len__(self) -> int:
        return 1


class TwistDataModule:
    """Serves (wrench window → twist) samples of one participant as in-memory windows.

    ``delay_ms`` takes the wrench from that much earlier than the twist it predicts;
    ``history_ms`` adds that span of past samples to each window. Neither crosses a trial. Both
    are realised in whole samples at the dataset's rate (halves round up): after :meth:`setup`,
    ``delay_ms`` and ``history_ms`` are the realised values and ``requested`` holds what was
    asked for. The split keeps whole trials (or blocks) apart unless ``split.kind == "thesis"``.

    The windows are in physical units: scaling belongs to the decoder, which fits its scalers on
    ``train`` (the dataloaders serve the same unscaled windows as tensor pairs).
    """

    def __init__(self, dataset_dir: str, participant, inputs="all", outputs=("v", "omega"),
                 delay_ms: float = 0.0, history_ms: float = 0.0, window: bool = True,
                 split: dict | None = None, scale_inputs: bool = True, limit_s: float | None = None):
        self.dataset_dir = Path(dataset_dir)
        # one participant, or several pooled (their trials and blocks stay distinct for the split)
        self.participants = [str(p) for p in participant] if isinstance(participant, (list, tuple)) else [str(participant)]
        self.participant = "+".join(self.participants)
        self.inputs, self.outputs = resolve_inputs(inputs), tuple(outputs)
        self.requested = {"delay_ms": float(delay_ms), "history_ms": float(history_ms)}
        self.delay_ms, self.history_ms, self.window = float(delay_ms), float(history_ms), bool(window)
        self.split_cfg = dict(split or {})
        self.scale_inputs = bool(scale_inputs)  # passed on to the decoder, which owns the scalers
        self.limit_s = None if limit_s is None else float(limit_s)
        self.manifest = None

    def setup(self, stage: str | None = None) -> None:
        if self.manifest is not None:
            return
        self.manifest = read_manifest(self.dataset_dir)
        self.sample_rate_hz = rate = self.manifest.sample_rate_hz
        self.delay = ms_to_samples(self.requested["delay_ms"], rate)
        self.history = 1 + ms_to_samples(self.requested["history_ms"], rate)
        self.delay_ms = realised_ms(self.requested["delay_ms"], rate)
        self.history_ms = realised_ms(self.requested["history_ms"], rate)
        parts, self.frames = [], {}
        for pid in self.participants:
            frame = read_participant(self.dataset_dir, pid, labelled=True, manifest=self.manifest)
            self.frames[pid] = frame
            w = make_windows(frame, self.inputs, self.outputs, self.delay, self.history,
                             learning_window=self.window, where=str(self.dataset_dir / f"{pid}.parquet"))
            if parts:
                w.trial = w.trial + parts[-1].trial.max() + 1
                w.block = w.block + parts[-1].block.max() + 1
            parts.append(w)
        self.frame = self.frames[self.participants[0]]
        self.all = parts[0] if len(parts) == 1 else Windows.concatenate(parts)
        self.split: Split = split_indices(self.all.trial, block=self.all.block, **self.split_cfg)
        train, val = self.split.train, self.split.val
        if self.limit_s is not None:
            # Adaptation: learn from the first limit_s seconds of training data, in recording
            # order, and select on nothing else (validation = the same samples).
            keep = max(1, int(round(self.limit_s * rate)))
            train = val = np.sort(train)[:keep]
        self.train, self.val, self.test = (self.all.subset(i) for i in (train, val, self.split.test))

    def _tensors(self, part: Windows) -> OneBatch:
        return OneBatch((torch.from_numpy(part.inputs), torch.from_numpy(part.targets)))

    def train_dataloader(self):
        return self._tensors(self.train)

    def val_dataloader(self):
        return self._tensors(self.val)

    def test_dataloader(self):
        return self._tensors(self.test)

    def describe(self) -> dict:
        return {"samples": len(self.all), "train": len(self.train), "val": len(self.val), "test": len(self.test),
                "trials": int(len(np.unique(self.all.trial))), "blocks": int(len(np.unique(self.all.block))),
                "delay_samples": self.delay, "history_samples": self.history,
                "delay_ms": self.delay_ms, "history_ms": self.history_ms}
