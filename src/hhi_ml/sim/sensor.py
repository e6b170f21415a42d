"""Measurement models: what the force/torque sensor and motion capture add to the true signals.

Defaults follow an ATI Mini45 (SI-290-10) read through a DAQ and an OptiTrack system:
force resolution 1/16 N and torque 1/752 N·m (of the order the datasheet gives), white noise
about 1.5 resolution steps, a bias per block (the sensor is tared between blocks, imperfectly),
range ±290 N (Fx, Fy), ±580 N (Fz), ±10 N·m; motion capture with sub-millimetre noise and
short dropouts when markers are occluded.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WrenchSensor:
    force_resolution: float = 1.0 / 16.0
    torque_resolution: float = 1.0 / 752.0
    force_noise: float = 0.09
    torque_noise: float = 0.002
    force_bias: float = 0.4  # std of the per-block bias, N
    torque_bias: float = 0.01  # N*m
    force_range: tuple[float, float, float] = (290.0, 290.0, 580.0)
    torque_range: float = 10.0

    @functools.cached_property
    def _steps(self) -> tuple[np.ndarray, np.ndarray]:
        """(resolution, range) per channel: built once, not at every sample of a closed loop."""
        return (np.array([self.force_resolution] * 3 + [self.torque_resolution] * 3),
                np.array([*self.force_range, *(self.torque_range,) * 3]))

    def block_bias(self, rng: np.random.Generator) -> np.ndarray:
        return np.concatenate([rng.normal(0, self.force_bias, 3), rng.normal(0, self.torque_bias, 3)])

    def measure(self, wrench: np.ndarray, bias: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, int]:
        """Noisy, biased, quantised, clipped wrench (n, 6) and the count of clipped samples."""
        noise = np.concatenate([rng.normal(0, self.force_noise, (len(wrench), 3)),
                                rng.normal(0, self.torque_noise, (len(wrench), 3))], axis=1)
        raw = wrench + bias + noise
        res, limit = self._steps
        clipped = int(np.any(np.abs(raw) > limit, axis=1).sum())
        return np.clip(np.round(raw / res) * res, -limit, limit), clipped


@dataclass(frozen=True)
class MotionCapture:
    position_noise: float = 0.0005  # m
    heading_noise: float = 0.004  # rad
    dropouts_per_s: float = 0.15
    dropout_samples: tuple[int, int] = (2, 12)

    def capture(self, x: np.ndarray, y: np.ndarray, heading: np.ndarray, rate_hz: float, rng: np.random.Generator):
        """Noisy pose with NaN over simulated occlusions; returns (x, y, heading, n_dropouts)."""
        n = len(x)
        x = x + rng.normal(0, self.position_noise, n)
        y = y + rng.normal(0, self.position_noise, n)
        heading = heading + rng.normal(0, self.heading_noise, n)
        duration = n / rate_hz
        count = int(rng.poisson(self.dropouts_per_s * duration))
        lo, hi = self.dropout_samples
        placed = 0
        for _ in range(count):
            length = int(rng.integers(lo, hi + 1))
            start = int(rng.integers(1, max(2, n - length - 1)))
            # Two occlusions that touched would be one gap longer than the model's (and than the
            # importers' gap limit allows); skip it, drawing the same numbers either way.
            if np.isnan(x[start - 1:start + length + 1]).any():
                continue
            x[start:start + length] = y[start:start + length] = heading[start:start + length] = np.nan
            placed += 1
        return x, y, heading, placed
