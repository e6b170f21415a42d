"""The reader → pipeline contract every import format meets.

A *reader* turns one format's files into :class:`RawBlock` s — arrays as the recording holds
them, on their own clocks, in their own frames — and nothing more. Everything a block goes
through afterwards (time grid, bias, alignment, frame and floor rotation, trial cutting, gap
filling) is the format-independent pipeline (:mod:`hhi_ml.importers.pipeline`), so every format
is processed, reported and tested the same way.

Fields a per-day ``session.yaml`` can give (parsed by ``importers/session.py``) map onto the
RawBlock fields of the same meaning: ``participant``, ``void`` (whole block: return it with
every trial in ``void_trials``, or leave it out with a note), ``void_trials``, ``lag_s``,
``angle_deg``, ``trials`` → ``trial_times``, ``bias``.

Conventions the pipeline relies on:

- Times: each stream's clock counts from its own first sample. ``lag_s`` is how much later an
  event appears on the force clock than on the motion clock (event at motion time τ → force
  time τ + lag_s; the study's "force shifted up 1.98 s" is +1.98). ``trial_times`` are seconds
  from the first pose sample.
- ``angle_deg`` is the walking direction on the floor, counter-clockwise seen from above, from
  the capture x axis (for y-up Motive the floor's second axis is −z): a trial's coordinates
  become R(−angle) · (p − p_start).
- A recorded block, as the pipeline expects it (and as a simulator should write it): an
  unloaded "float" of ≥ 1 s at the start (and end) for the bias, then the alignment bumps
  (the handle pushed along the walking direction and back, a few cm, three times at uneven
  spacing, seen both in ``pipeline.align.force`` — Fz — and in the position, the force
  following the displacement), a pause, then the trials with the walks back between them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Protocol

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

WRENCH_CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")


@dataclass
class RawBlock:
    """One block of a recording as a reader found it, before any processing."""

    participant: str | None          # id from file names, session.yaml or config (None: use the import's participant=)
    block: int
    source: list[str]                # files it came from (for messages and the report)
    wrench_time: np.ndarray | None   # (n,) s on the force device's clock; host stamps may be non-uniform; None → uniform at wrench_rate_hz
    wrench: np.ndarray               # (n, 6) N and N·m, sensor frame, columns Fx Fy Fz Tx Ty Tz; a column of NaN for a channel the recording lacks
    channels: tuple[str, ...]        # the wrench channels present
    pose_time: np.ndarray | None     # (m,) s on the motion clock; None → uniform at pose_rate_hz
    position: np.ndarray             # (m, 3) m, capture frame; NaN rows where occluded
    orientation: np.ndarray          # (m, 4) unit quaternion (x, y, z, w), capture frame; NaN rows where occluded
    up_axis: str = "y"               # "y" (OptiTrack Motive) or "z" (ROS, most other systems)
    wrench_rate_hz: float | None = None
    pose_rate_hz: float | None = None
    follower_position: np.ndarray | None = None     # optional second rigid body (the follower's trunk), same clock as pose
    follower_orientation: np.ndarray | None = None
    bias: np.ndarray | str = "auto"  # "auto": estimate from the unloaded start/end segments; "none"; or a given (6,) bias
    lag_s: float | None = None       # given force→motion lag (session.yaml) instead of the automatic one
    angle_deg: float | None = None   # given floor rotation instead of the automatic per-trial one
    trial_times: list[tuple[float, float]] | None = None   # given trial (start, stop) on the motion clock
    void_trials: tuple[int, ...] = ()
    labels: "pd.DataFrame | None" = None   # already-made labels (the thesis format's v, omega), on the pose clock
    notes: list[str] = field(default_factory=list)   # reader decisions for the import report
    # --- additions (optional; readers may leave them at their defaults) ---
    # Trials already cut by the reader (the thesis format: one row range per trial, on the pose
    # clock): (trial number, start index, stop index) into the pose arrays. With these the
    # pipeline skips alignment/bias/trial detection and only regrids and rotates.
    trial_rows: list[tuple[int, int, int]] | None = None
    # The pose is already in the canonical walking frame (X, Y on the floor, heading in rad in
    # ``heading``), as in the study's processed files: no frame mapping, no floor rotation.
    heading: np.ndarray | None = None
    walking_frame: bool = False
    # File line of each wrench / pose sample, so clock errors name the line (None: "sample k").
    wrench_lines: np.ndarray | None = None
    pose_lines: np.ndarray | None = None


class Reader(Protocol):
    """A format: ``read(input, options)`` returns the blocks of a file or folder, in order.

    ``options`` is the format's config group (``conf/importer/<format>.yaml``) as a mapping.
    A problem with the input is one :class:`~hhi_ml.errors.HhiError` naming the file, the line
    (or column, or topic) and what was expected.
    """

    def read(self, input: Path, options: Mapping[str, Any]) -> list[RawBlock]: ...


def options_get(options: Mapping[str, Any] | None, key: str, default: Any = None) -> Any:
    """A reader's option ``key``, or ``default`` when it is absent or null (a YAML ``key:`` left empty
    in ``conf/importer/<format>.yaml`` means "the default", not None)."""
    value = options.get(key, default) if options is not None else default
    return default if value is None else value
