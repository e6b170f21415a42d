"""One trial, from grid rows to a canonical frame: gaps, floor rotation, checks, time from 0."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd
from scipy.signal import savgol_filter

from hhi_ml.dataset.gaps import fill_gaps
from hhi_ml.importers.base import WRENCH_CHANNELS
from hhi_ml.importers.frames import initial_direction, rotate
from hhi_ml.importers.options import PipelineOptions
from hhi_ml.importers.trials import plan_gaps
from hhi_ml.robot.labelling import axis_turns_back


@dataclass
class Segment:
    """A trial's rows on the dataset-rate grid (motion clock), before gaps and rotation."""

    trial: int
    t: np.ndarray  # (k,) s, motion clock
    xy: np.ndarray  # (k, 2) floor coordinates (capture floor, or the walking frame)
    heading: np.ndarray  # (k,) rad; all NaN: derive from the path
    wrench: np.ndarray  # (k, 6), NaN columns for channels not recorded
    channels: tuple[str, ...]
    labels: dict[str, np.ndarray] = field(default_factory=dict)
    start_s: float = 0.0
    follower: tuple[np.ndarray, np.ndarray] | None = None  # (k, 2) floor position, (k,) heading
    clock: dict | None = None


def path_heading(x: np.ndarray, y: np.ndarray, rate_hz: float, min_speed: float = 0.05) -> np.ndarray:
    """Direction of travel (rad, unwrapped), held through slow stretches: for files without one."""
    n = len(x)
    width = min(max(5, int(round(0.25 * rate_hz)) | 1), n - (1 - n % 2))
    if width < 3:
        return np.zeros(n)
    vx = savgol_filter(x, width, 2, deriv=1)
    vy = savgol_filter(y, width, 2, deriv=1)
    angle = pd.Series(np.where(np.hypot(vx, vy) * rate_hz >= min_speed, np.arctan2(vy, vx), np.nan))
    angle = angle.ffill().bfill().fillna(0.0).to_numpy()
    return np.unwrap(angle)


def _fill(column: np.ndarray, max_gap: int, where: str) -> np.ndarray:
    if not np.isfinite(column).any():
        return column
    return fill_gaps(column, max_gap, where)


def finish_trial(seg: Segment, opts: PipelineOptions, participant: str, block: int, *, walking_frame: bool,
                 angle: float | None, next_number: Callable[[], int] | None = None) -> tuple[list[pd.DataFrame], list[dict]]:
    """Canonical frames of a trial (more than one when a long gap splits it) and their report entries."""
    rate = opts.sample_rate_hz
    present = [WRENCH_CHANNELS.index(c) for c in seg.channels]
    derive_heading = not np.isfinite(seg.heading).any()
    missing = ~np.isfinite(seg.xy).all(axis=1) | ~np.isfinite(seg.wrench[:, present]).all(axis=1)
    if not derive_heading:
        missing |= ~np.isfinite(seg.heading)
    for values in seg.labels.values():
        missing |= ~np.isfinite(values)
    if seg.follower is not None:  # the trunk's columns are written too: its dropouts are gaps like the handle's
        fxy, fh = seg.follower
        missing |= ~np.isfinite(fxy).all(axis=1) | (~np.isfinite(fh) if np.isfinite(fh).any() else False)
    max_gap = int(round(opts.gaps.max_gap_s * rate))
    plan = plan_gaps(missing, max_gap, opts.gaps.long)
    base = {"trial": seg.trial, "start_s": round(float(seg.t[0]), 3), "stop_s": round(float(seg.t[-1]), 3)}
    if seg.clock:
        base["clock"] = seg.clock
    long = [{"at_s": round(float(seg.t[a]), 3), "samples": b - a} for a, b in plan.long]
    if not plan.segments:
        cause = ("no sample with pose and wrench" if not (~missing).any() else
                 f"pose or wrench missing for longer than gaps.max_gap_s={opts.gaps.max_gap_s:g} s "
                 f"({', '.join('%d samples at %g s' % (g['samples'], g['at_s']) for g in long)})")
        return [], [{**base, "status": "void", "cause": cause, "long_gaps": long}]
    frames, entries = [], []
    for part, (a, b) in enumerate(plan.segments):
        number = seg.trial if part == 0 or next_number is None else next_number()
        entry = {**base, "trial": number, "start_s": round(float(seg.t[a]), 3), "stop_s": round(float(seg.t[b - 1]), 3)}
        if part:
            entry["split_from"] = seg.trial
        if len(plan.segments) > 1:  # each piece says it is one, so the split shows on the first as well
            entry["part"] = f"{part + 1}/{len(plan.segments)}"
        if plan.trimmed != (0, 0) and part in (0, len(plan.segments) - 1):
            entry["trimmed_rows"] = list(plan.trimmed)
        filled = [{"at_s": round(float(seg.t[x]), 3), "samples": y - x} for x, y in plan.filled if a <= x < b]
        if filled:
            entry["gaps_filled"] = filled
        if long:
            entry["long_gaps"] = long
        if b - a < opts.checks.min_samples:
            entries.append({**entry, "status": "void", "cause": f"{b - a} samples between gaps; expected at least "
                                                                  f"checks.min_samples={opts.checks.min_samples}"})
            continue
        where = f"{participant} block {block} trial {number}"
        xy = np.column_stack([_fill(seg.xy[a:b, j], max_gap, where) for j in range(2)])
        heading = seg.heading[a:b] if derive_heading else _fill(seg.heading[a:b], max_gap, where)
        wrench = np.column_stack([_fill(seg.wrench[a:b, j], max_gap, where) for j in range(6)])
        labels = {k: _fill(v[a:b], max_gap, where) for k, v in seg.labels.items()}
        reach = float(np.max(np.hypot(*(xy - xy[0]).T)))
        columns = {}
        if walking_frame:
            X, Y = xy[:, 0], xy[:, 1]
        else:
            if reach < opts.checks.min_extent_m:
                entries.append({**entry, "status": "void", "cause": f"reaches only {reach:.2f} m from its start "
                                f"(checks.min_extent_m={opts.checks.min_extent_m:g}): too little motion to give a heading"})
                continue
            alpha = angle if angle is not None else initial_direction(xy, opts.rotation.fit_m)[0]
            entry["angle_deg"] = round(float(np.degrees(alpha)), 4)
            X, Y = rotate(xy - xy[0], alpha).T
            heading = heading - alpha
            if np.isfinite(heading[0]):  # unwrapped over the block's walks back: start each trial within ±π
                heading = heading - 2 * np.pi * np.round(heading[0] / (2 * np.pi))
            if seg.follower is not None:
                fxy, fh = seg.follower
                fxy = np.column_stack([_fill(fxy[a:b, j], max_gap, where) for j in range(2)])
                fX, fY = rotate(fxy - xy[0], alpha).T
                fh = _fill(fh[a:b], max_gap, where) - alpha
                if np.isfinite(fh[0]) and np.isfinite(heading[0]):  # the same turn as the handle's, not 2π off
                    fh = fh - 2 * np.pi * np.round((fh[0] - heading[0]) / (2 * np.pi))
                columns.update(follower_X=fX, follower_Y=fY, follower_heading=fh)
        if derive_heading:
            heading = path_heading(X, Y, rate)
            entry["heading"] = "derived from the path (the file carries none)"
        # a walking-frame file (the study's) is in the frame whose origin is the start line, so a
        # piece of a split trial is judged by how far along X it reaches, not from its own first sample
        along = X if walking_frame else X - X[0]
        extent = float(np.max(along))
        lo, hi = opts.checks.window_m
        flags = []
        if extent < lo:
            flags.append(f"empty window: reaches {extent:.2f} m along X, short of the {lo:g}–{hi:g} m window")
        elif extent < hi:
            flags.append(f"short: reaches {extent:.2f} m along X, inside the {lo:g}–{hi:g} m window")
        # a U-turn or a turn beyond 90°: the window is not one stretch along X (``hhi-ml label`` cuts it along s)
        turned = axis_turns_back(along, lo, hi)
        if turned:
            flags.append(f"turns back: {turned} by hhi-ml label")
        entry.update(status="flagged" if flags else "kept", samples=int(b - a), reach_m=round(extent, 3))
        if flags:
            entry["flags"] = flags
        frame = {"participant": participant, "block": int(block), "trial": int(number),
                 "time": np.arange(b - a) / rate, "X": X, "Y": Y, "heading": heading}
        frame.update({c: wrench[:, WRENCH_CHANNELS.index(c)] for c in WRENCH_CHANNELS if c in seg.channels})
        frame.update(columns)
        frame.update(labels)
        frames.append(pd.DataFrame(frame))
        entries.append(entry)
    return frames, entries
