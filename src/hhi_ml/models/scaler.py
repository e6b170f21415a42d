"""Z-scoring fitted on training data only, saved with the decoder."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ZScore:
    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, values: np.ndarray, enabled: bool = True) -> "ZScore":
        """Per-channel statistics over every axis but the last (samples, and history steps)."""
        values = np.asarray(values, dtype=np.float64)
        channels = values.shape[-1]
        if not enabled:
            return cls(np.zeros(channels), np.ones(channels))
        flat = values.reshape(-1, channels)
        std = flat.std(axis=0)
        # A constant channel (a dead sensor axis) would divide by zero; leave it unscaled.
        return cls(flat.mean(axis=0), np.where(std > 1e-12, std, 1.0))

    def __post_init__(self):
        # float32 copies: decoders run on float32, and a single-sample call must not pay casts
        self._mean32 = np.asarray(self.mean, dtype=np.float32)
        self._std32 = np.asarray(self.std, dtype=np.float32)

    def transform(self, values: np.ndarray) -> np.ndarray:
        return (np.asarray(values, dtype=np.float32) - self._mean32) / self._std32

    def inverse(self, values: np.ndarray) -> np.ndarray:
        return np.asarray(values, dtype=np.float64) * self.std + self.mean

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "ZScore":
        return cls(np.asarray(data["mean"], dtype=np.float64), np.asarray(data["std"], dtype=np.float64))
