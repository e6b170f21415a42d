"""Robot labels for a trial: a differential-drive robot tracks the handle's path.

Per sample k, with the robot at pose p_k (it starts at rest on the first reference pose):

    e_k        = tracking_errors(p_k, ref_k)
    (v, ω)     = controller(e_k, v_r[k], ω_r[k], gains)
    (ω_L, ω_R) = saturate(twist_to_wheels(v, ω))     (then the wheel-acceleration limit, if any)
    (v, ω)     = wheels_to_twist(ω_L, ω_R)            ← the labels: what the robot can execute
    p_{k+1}    = step(p_k, v, ω, t_{k+1} − t_k)

The loop runs on Python floats: about 150k samples a cohort, once per sample, where numpy's
per-call overhead would dominate.
"""

from __future__ import annotations

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.robot.controllers import Gains, get_controller, tracking_errors
from hhi_ml.robot.reference import reference_from_path
from hhi_ml.robot.unicycle import (
    DiffDriveRobot,
    _is_positive,
    limit_wheel_accel,
    saturate_wheels,
    step,
    twist_to_wheels,
    wheels_to_twist,
)

WINDOW_BY = ("axis", "arc")
# A walk that turns back along X (a U-turn, a turn beyond 90° of the start heading) is not one
# stretch along the axis: the axis would cut the window on the way out and again on the way back.
# Backing up by more than this inside the window's span counts (the smoothed path: a gait's surge
# never moves the handle backwards, capture noise is below a millimetre).
TURN_BACK_M = 0.1


def track_reference(
    time,
    reference: dict,
    *,
    robot: DiffDriveRobot = DiffDriveRobot(),
    gains: Gains = Gains(),
    controller: str = "kanayama",
    pose0: tuple[float, float, float] | None = None,
) -> dict:
    """Closed-loop tracking of ``reference`` (as from ``reference_from_path``) at the times given.

    The robot starts at ``pose0`` (default: the first reference pose) with its wheels at rest.
    Returns arrays v, omega, wheel_left, wheel_right (the executed command at each sample) and
    robot_X, robot_Y, robot_theta (the pose at that sample, before its command acts).
    """
    law = get_controller(controller)
    t = np.asarray(time, dtype=float).tolist()
    x_r, y_r, theta_r, v_r, omega_r = (np.asarray(reference[k], dtype=float).tolist()
                                       for k in ("x_r", "y_r", "theta_r", "v_r", "omega_r"))
    n = len(t)
    if n < 2 or not all(len(a) == n for a in (x_r, y_r, theta_r, v_r, omega_r)):
        raise HhiError(f"reference and time lengths differ or are below 2 (time has {n} samples)")
    accel = robot.wheel_accel_max

    out_v, out_w, out_x, out_y, out_th, out_wl, out_wr = ([0.0] * n for _ in range(7))
    pose = (x_r[0], y_r[0], theta_r[0]) if pose0 is None else tuple(float(p) for p in pose0)
    prev_l = prev_r = 0.0
    dt_prev = t[1] - t[0]  # the robot was at rest one sample interval before the trial
    for k in range(n):
        out_x[k], out_y[k], out_th[k] = pose
        e = tracking_errors(pose, (x_r[k], y_r[k], theta_r[k]))
        v, w = law(e, v_r[k], omega_r[k], gains)
        wl, wr = saturate_wheels(*twist_to_wheels(v, w, robot), robot)
        if accel is not None:
            wl, wr = limit_wheel_accel(wl, wr, prev_l, prev_r, accel * dt_prev)
        v, w = wheels_to_twist(wl, wr, robot)
        out_v[k], out_w[k], out_wl[k], out_wr[k] = v, w, wl, wr
        prev_l, prev_r = wl, wr
        if k + 1 < n:
            dt_prev = t[k + 1] - t[k]
            pose = step(pose, v, w, dt_prev)

    return {
        "v": np.array(out_v),
        "omega": np.array(out_w),
        "robot_X": np.array(out_x),
        "robot_Y": np.array(out_y),
        "robot_theta": np.array(out_th),
        "wheel_left": np.array(out_wl),
        "wheel_right": np.array(out_wr),
    }


def label_trial(
    time,
    x,
    y,
    robot: DiffDriveRobot = DiffDriveRobot(),
    gains: Gains = Gains(),
    controller: str = "kanayama",
    smoothing_s: float = 0.15,
    window: tuple[float, float] = (2.5, 6.0),
    window_by: str = "axis",
) -> tuple[dict, float]:
    """Label one trial's handle path (time [s], x, y [m] in the walking frame) with robot commands.

    Returns ``(labels, tracking_mse)``. ``labels`` holds one array per sample, in the order of
    ``hhi_ml.dataset.schema.LABELS``: v [m/s], omega [rad/s], robot_X, robot_Y [m], robot_theta
    [rad, unwrapped], wheel_left, wheel_right [rad/s], s [m], window [bool].

    s is the arc length of the smoothed reference path from the first sample. window marks the
    samples kept for learning (the study kept 2.5–6 m): with ``window_by="axis"`` the distance
    along the walking axis x − x[0], with ``"arc"`` the arc length s, inside [lo, hi]. A walk
    that turns back along X inside the window's span (:func:`axis_turns_back`, which says why)
    is cut along s even with ``"axis"``.

    tracking_mse = mean over samples of (x_r − x)² + (y_r − y)² [m²], the squared distance
    between reference and robot. The thesis's per-trial "MSE" (0.03–0.13) is quoted in metres,
    a unit a squared error does not have, and came from a dynamic V-REP simulation: compare
    with care.
    """
    lo, hi = _window(window)
    if window_by not in WINDOW_BY:
        raise HhiError(f"window_by is {window_by!r}, expected one of {', '.join(WINDOW_BY)}")
    ref = reference_from_path(time, x, y, smoothing_s=smoothing_s)
    labels = track_reference(time, ref, robot=robot, gains=gains, controller=controller)

    s = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(ref["x_r"]), np.diff(ref["y_r"])))))
    x = np.asarray(x, dtype=float)
    along = x - x[0] if window_by == "axis" and axis_turns_back(x - x[0], lo, hi) is None else s
    labels["s"] = s
    labels["window"] = (along >= lo) & (along <= hi)

    squared = (ref["x_r"] - labels["robot_X"]) ** 2 + (ref["y_r"] - labels["robot_Y"]) ** 2
    return labels, float(np.mean(squared))


def axis_turns_back(along, lo: float, hi: float) -> str | None:
    """Why the walking axis cannot cut the [lo, hi] window of this path (``along``: the handle's
    distance down the walking axis, X − X₀), or None: the walk backs up along X by more than
    :data:`TURN_BACK_M` while inside the window's span, so it passes through the span more than once.
    (The importers flag such a trial with it too.)"""
    along = np.asarray(along, dtype=float)
    behind = np.maximum.accumulate(along) - along
    back = (along >= lo) & (along <= hi) & (behind > TURN_BACK_M)
    if not back.any():
        return None
    return (f"the walk turns back along X (from {float(np.max(along)):.2f} m to {float(along[-1]):.2f} m), so the axis "
            f"would cut the {lo:g}–{hi:g} m window twice; cut along the arc length s instead")


def labelling_options(robot_cfg) -> dict:
    """label_trial() keyword arguments from a ``conf/robot`` config (a DictConfig or an attribute mapping)."""
    r = robot_cfg
    try:
        return {
            "robot": DiffDriveRobot(track=float(r.track), wheel_radius=float(r.wheel_radius),
                                    wheel_speed_max=float(r.wheel_speed_max),
                                    wheel_accel_max=None if r.wheel_accel_max is None else float(r.wheel_accel_max)),
            "gains": Gains(**{k: float(v) for k, v in r.gains.items()}),
            "controller": str(r.controller),
            "smoothing_s": float(r.smoothing_s),
            "window": (float(r.window.lo), float(r.window.hi)),
            "window_by": str(r.window.by),
        }
    except (TypeError, ValueError) as exc:
        raise HhiError(f"robot config: {exc}") from None


def _window(window) -> tuple[float, float]:
    try:
        lo, hi = (float(w) for w in window)
    except (TypeError, ValueError):
        raise HhiError(f"window is {window!r}, expected (lo, hi) in metres") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise HhiError(f"window is ({lo:g}, {hi:g}), expected finite lo < hi in metres")
    return lo, hi


def label_frame(frame, **options) -> tuple["pd.DataFrame", dict[str, float]]:
    """Label every trial of one participant's canonical frame; a trial that cannot be labelled is an error.

    Returns a copy with the label columns added (replacing any from an earlier labelling) and
    each trial's tracking MSE keyed ``"<block>-<trial>"``. ``options`` go to :func:`label_trial`.
    (``hhi-ml label`` uses :func:`label_participant`, which voids such a trial instead.)
    """
    out, mse, void = label_participant(frame, **options)
    if void:
        key, cause = next(iter(void.items()))
        block, trial = key.split("-")
        raise HhiError(f"block {block} trial {trial}: {cause}")
    return out, mse


def label_participant(frame, notes: dict | None = None,
                      **options) -> tuple["pd.DataFrame", dict[str, float], dict[str, str]]:
    """Label every trial of one participant's frame, voiding those that cannot be labelled.

    Returns (the frame with label columns, tracking MSE per labelled trial, cause per void trial),
    both keyed ``"<block>-<trial>"``. A void trial keeps its rows (the recording is not lost, and
    a later labelling may succeed) with NaN labels and ``window`` false; the dataset's readers
    skip it once the manifest lists it (``hhi_ml.dataset.io.void_trials``). A bad option is an
    error, not a void: it is checked once, before any trial. ``notes``, if given, receives the
    trials whose window was cut along s though asked along the axis, with the reason
    (:func:`axis_turns_back`).
    """
    import pandas as pd

    from hhi_ml.dataset.schema import LABELS

    check_options(**options)
    out = frame.drop(columns=[c for c in LABELS if c in frame]).reset_index(drop=True)
    columns = {name: np.zeros(len(out), dtype=bool) if name == "window" else np.full(len(out), np.nan)
               for name in LABELS}
    mse, void = {}, {}
    for (block, trial), rows in out.groupby(["block", "trial"], sort=False).indices.items():
        key = f"{int(block)}-{int(trial)}"
        try:
            labels, trial_mse = label_trial(out["time"].to_numpy()[rows], out["X"].to_numpy()[rows],
                                            out["Y"].to_numpy()[rows], **options)
        except HhiError as exc:  # this trial's path (too slow, too short, not finite): the others go on
            void[key] = str(exc)
            continue
        for name in LABELS:
            columns[name][rows] = labels[name]
        mse[key] = float(trial_mse)
        if notes is not None and options.get("window_by", "axis") == "axis":  # as label_trial decided it
            x = out["X"].to_numpy()[rows]
            note = axis_turns_back(x - x[0], *_window(options.get("window", (2.5, 6.0))))
            if note:
                notes[key] = note
    return pd.concat([out, pd.DataFrame(columns)], axis=1), mse, void


def check_options(*, window=(2.5, 6.0), window_by: str = "axis", smoothing_s: float = 0.15,
                  controller: str = "kanayama", **_) -> None:
    """The labelling options that do not depend on a trial, as :func:`label_trial` would refuse them."""
    _window(window)
    if window_by not in WINDOW_BY:
        raise HhiError(f"window_by is {window_by!r}, expected one of {', '.join(WINDOW_BY)}")
    if not _is_positive(smoothing_s):
        raise HhiError(f"smoothing_s is {smoothing_s!r}, expected a positive number of seconds")
    get_controller(controller)
