"""One block through the import pipeline: RawBlock in, canonical trials and a report out.

1. both streams on the dataset-rate grid (device clocks fitted, anti-aliased when decimating;
   samples dropped from a stamped stream — found by stamp — are NaN rows, which step 5's gap
   rules fill, split or void like occlusions, and the block's ``clock`` report lists them);
2. bias from the unloaded start/end stretches (or given, or none);
3. trials cut from motion (or given, or the whole record), walks back to the start dropped;
4. force aligned to motion by the bumps (or a given lag), read onto the motion grid;
5. per trial (:mod:`hhi_ml.importers.trial`): gaps, floor rotation, checks, time from 0.

Readers that hand over trials already cut and in the walking frame (the study's processed
files: ``RawBlock.trial_rows`` and ``walking_frame``) skip 2–4. Every decision goes into the
block's report; a bad trial is voided there, never raised — only a malformed block is an error.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from hhi_ml.errors import HhiError
from hhi_ml.importers.align import Alignment, bandpass, derive, xcorr_lag
from hhi_ml.importers.base import WRENCH_CHANNELS, RawBlock
from hhi_ml.importers.bias import BiasEstimate, estimate_bias
from hhi_ml.importers.frames import body_heading, circular_mean, heading_offset, initial_direction, to_floor
from hhi_ml.importers.options import PipelineOptions
from hhi_ml.importers.timebase import UniformSignal, fit_clock, grid, unwrap_nan
from hhi_ml.importers.trial import Segment, finish_trial
from hhi_ml.importers.trials import Walk, detect_walks, floor_speed, screen_walks
from hhi_ml.signals import bridge_nan

VOID_MARKED = "marked void by the recording (file name or session.yaml)"


def _check_raw(raw: RawBlock, where: str) -> None:
    wrench, pos, quat = (np.asarray(a, dtype=float) for a in (raw.wrench, raw.position, raw.orientation))
    if wrench.ndim != 2 or wrench.shape[1] != 6:
        raise HhiError(f"{where}: wrench has shape {wrench.shape}, expected (n, 6) Fx Fy Fz Tx Ty Tz")
    if pos.ndim != 2 or pos.shape[1] not in (2, 3) or quat.shape[0] != pos.shape[0]:
        raise HhiError(f"{where}: position {pos.shape} and orientation {quat.shape} do not match; expected (m, 3) and (m, 4)")
    if len(wrench) < 2 or len(pos) < 2:
        raise HhiError(f"{where}: {len(wrench)} wrench and {len(pos)} pose samples; expected an non-empty block")
    for name, times, n in (("wrench", raw.wrench_time, len(wrench)), ("pose", raw.pose_time, len(pos))):
        if times is not None and len(times) != n:
            raise HhiError(f"{where}: {len(times)} {name} time stamps for {n} samples")
    unknown = [c for c in raw.channels if c not in WRENCH_CHANNELS]
    if unknown or not raw.channels:
        raise HhiError(f"{where}: wrench channels {list(raw.channels)}; expected some of {', '.join(WRENCH_CHANNELS)}")


def _bias(raw: RawBlock, opts: PipelineOptions, wrench_grid: np.ndarray, t0: float) -> BiasEstimate:
    present = np.array([c in raw.channels for c in WRENCH_CHANNELS])
    if isinstance(raw.bias, str):
        method = raw.bias if raw.bias != "auto" else opts.bias.method
        if method == "none":
            return BiasEstimate(np.where(present, 0.0, np.nan), "none")
        b = opts.bias
        est = estimate_bias(np.where(present, wrench_grid, np.nan), opts.sample_rate_hz, window_s=b.window_s,
                            min_s=b.min_s, search_s=b.search_s, quiet_factor=b.quiet_factor, t0=t0)
        est.value = np.where(present, est.value, np.nan)
        return est
    value = np.asarray(raw.bias, dtype=float).reshape(6)
    return BiasEstimate(np.where(present, value, np.nan), "given")


def _walks(raw: RawBlock, opts: PipelineOptions, t: np.ndarray, xy: np.ndarray, report: dict) -> list[Walk]:
    rate, o = opts.sample_rate_hz, opts.trials
    n = len(t)
    if raw.trial_times is not None:
        walks = []
        for start, stop in raw.trial_times:
            a, b = int(np.ceil((start - t[0]) * rate - 1e-6)), int(np.floor((stop - t[0]) * rate + 1e-6)) + 1
            if not (0 <= a < b <= n):
                raise HhiError(f"{report['where']}: given trial {start:g}–{stop:g} s is outside the motion record "
                               f"({t[0]:g}–{t[-1]:g} s)")
            walks.append(Walk(a, b))
        report["trial_cut"] = "given"
        return walks
    if o.method == "whole":
        report["trial_cut"] = "whole record"
        return [Walk(0, n)]
    if o.method == "given":
        raise HhiError(f"{report['where']}: pipeline.trials.method=given but the reader found no trial times")
    speed = floor_speed(xy, rate, o.smooth_s)
    walks = detect_walks(speed, rate, start_speed=o.start_speed, stop_speed=o.stop_speed, onset_speed=o.onset_speed,
                         min_still_s=o.min_still_s, pad_start_s=o.pad_start_s, pad_end_s=o.pad_end_s)
    fit = opts.rotation.fit_m
    screen_walks(walks, xy, rate, min_duration_s=o.min_duration_s, min_extent_m=o.min_extent_m, keep=o.keep,
                 direction_of=lambda a, b: initial_direction(xy[a:b], fit)[0])
    report["trial_cut"] = "motion"
    for w in walks:
        if w.dropped:
            report["dropped"].append({"what": "walk", "start_s": round(float(t[w.start]), 3),
                                      "stop_s": round(float(t[w.stop - 1]), 3), "why": w.dropped})
    return [w for w in walks if not w.dropped]


def _pose_axis(kind: str, xy: np.ndarray, height: np.ndarray, up_axis: str, direction: float) -> np.ndarray:
    if kind in ("forward", "lateral"):
        unit = np.array([np.cos(direction), np.sin(direction)])
        if kind == "lateral":
            unit = np.array([-unit[1], unit[0]])
        return (xy - np.nanmean(xy, axis=0)) @ unit
    if kind == "up":
        return height
    # capture axes back from the floor coordinates (see frames.to_floor)
    capture = {"x": xy[:, 0], "y": height if up_axis == "y" else xy[:, 1], "z": -xy[:, 1] if up_axis == "y" else height}
    return capture[kind]


def _align(raw, opts, where, tp, xy, height, tw, wrench_w, bias, direction, first_start) -> Alignment:
    a = opts.align
    if raw.lag_s is not None:
        return Alignment(float(raw.lag_s), "given")
    if a.method == "none":
        return Alignment(0.0, "none")
    channel = WRENCH_CHANNELS.index(a.force)
    if a.force not in raw.channels:
        raise HhiError(f"{where}: pipeline.align.force={a.force} but the recording has no {a.force} "
                       f"(it has {', '.join(raw.channels)})")
    rate = opts.sample_rate_hz
    stop = first_start if first_start is not None else len(tp)
    if stop < a.min_segment_s * rate:  # too little before the first trial: use everything
        stop = len(tp)
    motion = _pose_axis(a.pose, xy, height, raw.up_axis, direction)[:stop]
    motion = derive(bandpass(motion, rate, a.band_hz), rate, a.signal)
    force = bandpass(wrench_w[:, channel] - bias.value[channel], rate, a.band_hz)
    found = xcorr_lag(motion, tp[0], force, tw[0], rate, a.max_lag_s, a.sign)
    found.compared = f"{a.force} against the pose's {a.pose} {a.signal}, {tp[0]:.2f}–{tp[stop - 1]:.2f} s of motion"
    return found


def process_block(raw: RawBlock, opts: PipelineOptions, participant: str) -> tuple[list[pd.DataFrame], dict]:
    """The canonical trials of one block and its report (``status`` kept or void, with the cause)."""
    where = f"{participant} block {raw.block} ({', '.join(raw.source) or 'no file'})"
    report = {"where": where, "block": raw.block, "source": list(raw.source), "notes": list(raw.notes),
              "channels": list(raw.channels), "trials": [], "dropped": [], "status": "kept"}
    _check_raw(raw, where)
    if raw.trial_rows is not None:
        segments, walking_frame = _pre_cut(raw, opts, where, report), True
    else:
        segments, walking_frame = _continuous(raw, opts, where, report), raw.walking_frame
    if report["status"] == "void":
        return [], report
    for seg in segments:
        if seg.trial in raw.void_trials:
            report["trials"].append({"trial": seg.trial, "status": "void", "cause": VOID_MARKED,
                                     "start_s": round(seg.start_s, 3)})
    kept = [seg for seg in segments if seg.trial not in raw.void_trials]
    angle = _block_angle(raw, opts, kept, walking_frame)
    given = [t for t, _, _ in raw.trial_rows or []]  # a trial voided before it became a segment keeps its number
    numbers = iter(range(max([s.trial for s in segments] + given, default=0) + 1, 10 ** 6))  # parts of split trials
    frames = []
    for seg in kept:
        made, entries = finish_trial(seg, opts, participant, raw.block, walking_frame=walking_frame,
                                     angle=angle, next_number=lambda: next(numbers))
        frames.extend(made)
        report["trials"].extend(entries)
    report["trials"].sort(key=lambda e: e["trial"])
    report["kept_trials"] = sum(1 for e in report["trials"] if e["status"] != "void")
    return frames, report


def _block_angle(raw: RawBlock, opts: PipelineOptions, kept: list[Segment], walking_frame: bool) -> float | None:
    """The floor rotation the block's trials share: given by the recording, or (``rotation.per=block``,
    not yet in the walking frame) the circular mean of their initial walking directions; else None."""
    if raw.angle_deg is not None:
        return np.radians(float(raw.angle_deg))
    if walking_frame or opts.rotation.per != "block" or not kept:
        return None
    return circular_mean(np.array([initial_direction(seg.xy, opts.rotation.fit_m)[0] for seg in kept]))


def _pre_cut(raw: RawBlock, opts: PipelineOptions, where: str, report: dict) -> list[Segment]:
    rate = opts.sample_rate_hz
    if raw.pose_time is None:
        raise HhiError(f"{where}: trials given as rows but no time column")
    if len(raw.wrench) != len(raw.position):
        raise HhiError(f"{where}: {len(raw.wrench)} wrench rows for {len(raw.position)} pose rows; expected one row each")
    heading = raw.heading if raw.heading is not None else np.full(len(raw.position), np.nan)
    label_cols = [] if raw.labels is None else [c for c in raw.labels.columns]
    table = np.column_stack([raw.position[:, :2], heading, raw.wrench,
                             *([raw.labels[c].to_numpy(float) for c in label_cols])])
    segments = []
    for trial, a, b in raw.trial_rows:
        lines = None if raw.pose_lines is None else raw.pose_lines[a:b]
        try:  # a gap inside a trial is found here (and filled, split or voided later); a broken clock voids it
            clock = fit_clock(raw.pose_time[a:b], f"{where} trial {trial}", lines=lines,
                              max_jitter_s=opts.clock.max_jitter_s)
        except HhiError as exc:
            cause = VOID_MARKED if trial in raw.void_trials else str(exc)
            report["trials"].append({"trial": int(trial), "status": "void", "cause": cause,
                                     "start_s": round(float(raw.pose_time[a]), 3)})
            continue
        t = grid(clock.t0, clock.end, rate)
        values = UniformSignal.prepare(clock, table[a:b], rate, opts.antialias.cutoff, opts.antialias.order).at(t)
        labels = {c: values[:, 9 + j] for j, c in enumerate(label_cols)}
        segments.append(Segment(trial=int(trial), t=t, xy=values[:, :2], heading=values[:, 2], wrench=values[:, 3:9],
                                channels=raw.channels, labels=labels, start_s=float(t[0]), clock=clock.describe()))
    report["trial_cut"] = "given by the file"
    return segments


def _continuous(raw: RawBlock, opts: PipelineOptions, where: str, report: dict) -> list[Segment]:
    """Trials cut from a continuous recording: both streams on the grid, the bias, the walks, the
    heading offset and the force aligned to the motion (steps 1–4 of the module docstring)."""
    pclock, wclock = _clocks(raw, opts, where, report)
    tp, pose, tw, wrench_w, wsig = _on_grid(raw, opts, pclock, wclock, report)
    # dropped force samples are NaN on the grid; the quiet stretches are judged across them
    bias = _bias(raw, opts, bridge_nan(wrench_w), tw[0])
    report["bias"] = bias.describe()
    xy, yaw = pose[:, :2], pose[:, 3]
    walks = _walks(raw, opts, tp, xy, report)
    if not walks:
        report.update(status="void", cause="no walking found (no trial)")
        return []
    direction = walks[0].direction
    if not np.isfinite(direction):
        direction = initial_direction(xy[walks[0].start:walks[0].stop], opts.rotation.fit_m)[0]
    offset_rad = _heading_offset_rad(raw, opts, xy, yaw, report)
    alignment = _align(raw, opts, where, tp, xy, pose[:, 2], tw, wrench_w, bias, direction, walks[0].start)
    report["alignment"] = alignment.describe()
    if _voided_as_weak(alignment, opts, where, report):
        return []
    wrench = wsig.at(tp + alignment.lag_s) - np.nan_to_num(bias.value)
    present = np.array([c in raw.channels for c in WRENCH_CHANNELS])
    wrench[:, ~present] = np.nan
    return _walk_segments(raw, walks, tp, pose, wrench, offset_rad)


def _clocks(raw: RawBlock, opts: PipelineOptions, where: str, report: dict):
    """The pose's and the wrench's device clocks, fitted, each counting from its own first sample."""
    jitter = opts.clock.max_jitter_s
    pclock = fit_clock(raw.pose_time, f"{where} pose", rate_hz=raw.pose_rate_hz, n=len(raw.position),
                       lines=raw.pose_lines, max_jitter_s=jitter)
    wclock = fit_clock(raw.wrench_time, f"{where} wrench", rate_hz=raw.wrench_rate_hz, n=len(raw.wrench),
                       lines=raw.wrench_lines, max_jitter_s=jitter)
    report["clock"] = {"pose": pclock.describe(), "wrench": wclock.describe()}
    # each record's time counts from its own first sample: that is what a lag (the study's
    # "force shifted up 1.98 s") and given trial times refer to
    return replace(pclock, t0=0.0), replace(wclock, t0=0.0)


def _pose_columns(raw: RawBlock, opts: PipelineOptions) -> np.ndarray:
    """[floor x, y, height, heading] of the leader, then [x, y, heading] of a tracked follower."""
    if raw.walking_frame:
        floor, height = np.asarray(raw.position, float)[:, :2], np.zeros(len(raw.position))
        yaw = raw.heading if raw.heading is not None else np.full(len(floor), np.nan)
    else:
        floor, height = to_floor(raw.position, raw.up_axis)
        yaw = body_heading(raw.orientation, raw.up_axis, opts.frame.heading_axis)
    columns = [floor, height[:, None], unwrap_nan(yaw)[:, None]]
    if raw.follower_position is not None:
        f_floor, _ = to_floor(raw.follower_position, raw.up_axis)
        f_yaw = body_heading(raw.follower_orientation, raw.up_axis, opts.frame.heading_axis) \
            if raw.follower_orientation is not None else np.full(len(f_floor), np.nan)
        columns += [f_floor, unwrap_nan(f_yaw)[:, None]]
    return np.column_stack(columns)


def _on_grid(raw: RawBlock, opts: PipelineOptions, pclock, wclock, report: dict):
    """The pose on its dataset-rate grid ``tp``, the wrench on its own ``tw`` (and as a signal to
    read again at the aligned times), each anti-aliased when decimated."""
    rate, cut, order = opts.sample_rate_hz, opts.antialias.cutoff, opts.antialias.order
    tp = grid(pclock.t0, pclock.end, rate)
    pose = UniformSignal.prepare(pclock, _pose_columns(raw, opts), rate, cut, order).at(tp)
    wsig = UniformSignal.prepare(wclock, raw.wrench, rate, cut, order)
    tw = grid(wclock.t0, wclock.end, rate)
    report["resampled"] = {
        "pose": f"{pclock.rate_hz:.6g} Hz → {rate:g} Hz",
        "wrench": f"{wclock.rate_hz:.6g} Hz → {rate:g} Hz" + (f", low-pass {wsig.filtered_hz:g} Hz" if wsig.filtered_hz else ""),
    }
    return tp, pose, tw, wsig.at(tw), wsig


def _heading_offset_rad(raw: RawBlock, opts: PipelineOptions, xy: np.ndarray, yaw: np.ndarray, report: dict) -> float:
    """The marker body's heading offset from the walking direction (``frame.heading_offset_deg``)."""
    offset = opts.frame.heading_offset_deg
    if raw.walking_frame:
        offset_rad = 0.0
    elif offset == "auto":
        offset_rad = heading_offset(xy, yaw, opts.sample_rate_hz, opts.trials.start_speed)
        if not np.isfinite(offset_rad):
            offset_rad = 0.0
            report["notes"].append("heading offset: no walking sample with an orientation; 0° used")
    else:
        offset_rad = np.radians(float(offset))
    report["heading_offset_deg"] = round(float(np.degrees(offset_rad)), 3)
    return offset_rad


def _voided_as_weak(alignment: Alignment, opts: PipelineOptions, where: str, report: dict) -> bool:
    """Whether a weak cross-correlation voids the block (``align.on_weak``: error, void, or use with a note)."""
    weak = alignment.method == "xcorr" and (abs(alignment.peak or 0.0) < opts.align.min_peak or alignment.at_limit)
    if not weak:
        return False
    why = (f"force/motion alignment is weak: correlation peak {alignment.peak:.2f} "
           f"(pipeline.align.min_peak={opts.align.min_peak:g})" + (" at the ±max_lag_s search limit" if alignment.at_limit else ""))
    if opts.align.on_weak == "error":
        raise HhiError(f"{where}: {why}; give the lag in session.yaml or set pipeline.align.on_weak=void")
    if opts.align.on_weak == "void":
        report.update(status="void", cause=why)
        return True
    report["notes"].append(why + "; used anyway (pipeline.align.on_weak=use)")
    return False


def _walk_segments(raw: RawBlock, walks: list[Walk], tp: np.ndarray, pose: np.ndarray, wrench: np.ndarray,
                   offset_rad: float) -> list[Segment]:
    """One segment per walk, numbered from 1, headings turned by the offset (the follower's too)."""
    xy, yaw = pose[:, :2], pose[:, 3]
    segments = []
    for number, w in enumerate(walks, start=1):
        rows = slice(w.start, w.stop)
        seg = Segment(trial=number, t=tp[rows], xy=xy[rows], heading=yaw[rows] + offset_rad, wrench=wrench[rows],
                      channels=raw.channels, start_s=float(tp[w.start]))
        if raw.follower_position is not None:
            seg.follower = (pose[rows, 4:6], pose[rows, 6] + offset_rad)
        segments.append(seg)
    return segments
