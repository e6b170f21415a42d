"""What every source hands the loop: a batch of wrench samples with their sequence and times.

A source turns whatever its device speaks into a :class:`Batch` in the training frame's
channel order (``Fx Fy Fz Tx Ty Tz``, N and N·m), so the loop, the filter and the guards never
see a protocol. Channels a source does not deliver are NaN; only the decoder's inputs are
checked and used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hhi_ml.dataset.schema import WRENCH
from hhi_ml.errors import HhiError

CHANNELS = tuple(WRENCH)
HEALTHY, WARNING, FAULT = 0, 1, 2  # per-sample status codes (a Net F/T's status word, classified)
# ``gap`` of a sample that begins a new stream (the sensor or sender restarted): not a count of lost
# samples but a discontinuity — the filter and the decoder's window start afresh on it.
RESTART = -1


def gap_of(step: int) -> int:
    """A tracker's step (1 + samples lost, or RESTART) → the sample's ``gap``."""
    return RESTART if step == RESTART else step - 1


@dataclass
class Batch:
    """``n`` samples, oldest first."""

    wrench: np.ndarray  # (n, 6) float64, CHANNELS order
    seq: np.ndarray  # (n,) int64: the sensor's ft_sequence, or the input index
    t_source: np.ndarray  # (n,) float64 s: the source's own time base (sample index / rate, or its stamps)
    t_recv: np.ndarray  # (n,) float64 s: host monotonic time the datagram reached the kernel
    status: np.ndarray  # (n,) int8: HEALTHY, WARNING or FAULT
    gap: np.ndarray  # (n,) int64: samples known to be lost just before each one; RESTART: a new stream begins

    def __len__(self) -> int:
        return len(self.seq)

    @staticmethod
    def of(rows: list[tuple], wrench: np.ndarray) -> "Batch":
        """From per-sample tuples (seq, t_source, t_recv, status, gap) and (n, 6) wrench rows."""
        if not rows:
            return Batch.empty()
        seq, t_source, t_recv, status, gap = zip(*rows)
        return Batch(np.asarray(wrench, dtype=np.float64).reshape(len(rows), len(CHANNELS)),
                     np.asarray(seq, dtype=np.int64), np.asarray(t_source, dtype=np.float64),
                     np.asarray(t_recv, dtype=np.float64), np.asarray(status, dtype=np.int8),
                     np.asarray(gap, dtype=np.int64))

    @staticmethod
    def empty() -> "Batch":
        return Batch(np.zeros((0, len(CHANNELS))), *(np.zeros(0, dtype=d) for d in
                                                     (np.int64, np.float64, np.float64, np.int8, np.int64)))


def channel_map(spec, key: str) -> tuple[np.ndarray, np.ndarray]:
    """Where each of a device's channels goes in :data:`CHANNELS`, and its sign.

    ``spec`` names, for the device's channels in order, the training-frame channel each one is,
    optionally negated: ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (identity) or ``[-Fy, Fx, Fz, -Ty, Tx, Tz]``
    (a sensor mounted a quarter turn about z). ``out[:, index] = sign * device``.
    """
    names = [str(s).strip() for s in spec]
    targets, signs = [], []
    for name in names:
        sign = -1.0 if name.startswith("-") else 1.0
        bare = name.lstrip("+-")
        if bare not in CHANNELS:
            raise HhiError(f"{key}: {name!r} is not a channel (expected names from {', '.join(CHANNELS)}, "
                           f"optionally prefixed by '-')")
        targets.append(CHANNELS.index(bare))
        signs.append(sign)
    if len(set(targets)) != len(targets):
        raise HhiError(f"{key}={names}: a channel appears twice")
    return np.asarray(targets, dtype=np.int64), np.asarray(signs, dtype=np.float64)


def place(values: np.ndarray, targets: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """Device rows (n, k) → (n, 6) in CHANNELS order; absent channels NaN."""
    out = np.full((values.shape[0], len(CHANNELS)), np.nan)
    out[:, targets] = values * signs
    return out
