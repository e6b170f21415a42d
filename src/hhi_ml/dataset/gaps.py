"""Fill short motion-capture dropouts, as a capture pipeline does before analysis."""

from __future__ import annotations

import numpy as np

from hhi_ml.errors import HhiError


def nan_runs(values: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of NaN in a 1-D array."""
    bad = np.isnan(values).astype(np.int8)
    edges = np.diff(np.concatenate([[0], bad, [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def fill_gaps(values: np.ndarray, max_gap: int, where: str) -> np.ndarray:
    """Linearly interpolate NaN runs of at most ``max_gap`` samples.

    A longer gap, or one touching either end (nothing to interpolate from), is an error:
    inventing motion over it would hand the labeller a made-up path.
    """
    values = np.asarray(values, dtype=float)
    runs = nan_runs(values)
    if not runs:
        return values
    for start, stop in runs:
        if stop - start > max_gap or start == 0 or stop == values.size:
            raise HhiError(
                f"{where}: samples {start}–{stop - 1} missing ({stop - start} samples); "
                f"expected gaps of at most {max_gap} samples inside the trial"
            )
    good = ~np.isnan(values)
    idx = np.arange(values.size)
    out = values.copy()
    out[~good] = np.interp(idx[~good], idx[good], values[good])
    return out
