"""Closed-loop playback: the leader walks the path holding the handle; the robot follows.

Per sample k at the dataset rate (``sim.guided`` has the world's equations):

    wrench_k     = sensor(arm(leader hand_k, robot pose_k))      what the handle's sensor reads
    (v, ω)_k     = follower(wrench_k)                             the decoder, with its delay/history
    (v, ω)_k     = shaper(v, ω)                                   the same limits as live driving
    pose_{k+1}   = backend.step(v, ω, 1/rate)                     which changes wrench_{k+1}

The trial is lost the moment the arm is stretched beyond its reach (the leader lets go), and
completed if the leader reaches the end of the path and stands ``settle_s`` without that. The
simulated human follower behind the same leader (``human_run``) is the yardstick.
"""

from __future__ import annotations

import numpy as np

from hhi_ml.playback.measures import MeasureOptions, following, resemblance
from hhi_ml.robot.reference import reference_from_path
from hhi_ml.sim.guided import Arm, Handle, path_polyline


def run_follower(track: dict, handle: Handle, follower, backend, shaper, rate_hz: float,
                 pose0=(0.0, 0.0, 0.0)) -> dict:
    """One closed-loop trial; arrays per sample until the end of the track or the leader lets go
    (x, y: the handle; robot_x, robot_y, theta: the robot; force, stretch: the arm's)."""
    dt = 1.0 / rate_hz
    n = len(track["time"])
    state = backend.reset(pose0)
    shaper.reset()
    follower.reset()
    keys = ("x", "y", "robot_x", "robot_y", "theta", "v_cmd", "omega_cmd", "speed", "omega", "wheel_left",
            "wheel_right", "stretch")
    out = {k: np.zeros(n) for k in keys}
    out["force"], out["wrench"] = np.zeros((n, 2)), np.zeros((n, 6))
    lost_at = None
    for k in range(n):
        lead = (track["x"][k], track["y"][k], track["theta"][k], track["bob"][k])
        wrench, force, stretch, (hx, hy) = handle.wrench(lead, state.pose)
        out["x"][k], out["y"][k] = hx, hy  # the handle: what is compared with the human's handle
        out["robot_x"][k], out["robot_y"][k], out["theta"][k] = state.x, state.y, state.theta
        out["force"][k], out["wrench"][k], out["stretch"][k] = force, wrench, stretch
        if stretch > handle.arm.reach:
            lost_at = k
            if k > 0:  # the robot was still doing what it did when the leader let go
                for key in ("v_cmd", "omega_cmd", "speed", "omega", "wheel_left", "wheel_right"):
                    out[key][k] = out[key][k - 1]
            break
        v, w = follower.command(wrench, state, k)
        if not follower.ready:
            v = w = 0.0  # no full window yet: wait at rest
        v, w = shaper.step(v, w, dt)
        out["v_cmd"][k], out["omega_cmd"][k] = v, w
        state = backend.step(v, w, dt)
        out["speed"][k], out["omega"][k] = state.v, state.omega
        out["wheel_left"][k], out["wheel_right"][k] = state.wheel_left, state.wheel_right
    end = n if lost_at is None else lost_at + 1
    run = {k: v[:end] for k, v in out.items()}
    run["completed"] = lost_at is None and track["arrived"] is not None
    run["lost_at_s"] = None if lost_at is None else lost_at * dt
    run["shaper"] = shaper.summary()
    return run


def human_run(track: dict, human: dict, arm: Arm, rate_hz: float) -> dict:
    """The simulated human follower's trial in the same terms: its handle path, the arm's force
    (the follower's hand p_F = (p_H − w p_L) / (1 − w) in place of the robot's mount), and its own
    twist (u, r) as its command."""
    n = min(len(track["time"]), len(human["x"]))
    w = arm.leader_share
    pL = np.column_stack([track["x"][:n], track["y"][:n]])
    pH = np.column_stack([human["x"][:n], human["y"][:n]])
    stretch_vec = (pL - pH) / (1.0 - w)  # p_L − p_F
    rate_of = np.diff(stretch_vec, axis=0, prepend=stretch_vec[:1]) * rate_hz
    force = arm.stiffness * stretch_vec + arm.damping * rate_of
    stretch = np.hypot(*stretch_vec.T)
    lost = np.flatnonzero(stretch > arm.reach)
    end = n if lost.size == 0 else int(lost[0]) + 1
    ref = reference_from_path(human["time"][:end], human["x"][:end], human["y"][:end]) if end >= 5 else None
    return {"x": pH[:end, 0], "y": pH[:end, 1], "force": force[:end], "stretch": stretch[:end],
            "v_cmd": human["u"][:end], "omega_cmd": human["r"][:end],
            "speed": ref["v_r"] if ref is not None else np.zeros(end),
            "completed": lost.size == 0 and track["arrived"] is not None,
            "lost_at_s": None if lost.size == 0 else float(lost[0]) / rate_hz}


def closed_loop_measures(run: dict, track: dict, human: dict | None, rate_hz: float,
                         opts: MeasureOptions = MeasureOptions()) -> dict:
    """Following measures of a run (``progress``: the share of the leader's path walked before the
    trial ended); resemblance to the human run behind the same leader (if given)."""
    walked = track["s"][min(len(run["x"]), len(track["s"])) - 1] / track["length"]
    out = {"completed": bool(run["completed"]), "lost_at_s": run["lost_at_s"],
           "progress": 1.0 if run["completed"] else float(walked),
           **following(run, track, _polyline(track), rate_hz, opts)}
    if human is not None:
        out.update(resemblance(_handle_speed(run, rate_hz), human, rate_hz, opts))
    if "wheel_left" in run:
        wheels = np.maximum(np.abs(run["wheel_left"]), np.abs(run["wheel_right"]))
        out["peak_wheel_speed"] = float(wheels.max()) if wheels.size else 0.0
        out["limited_fraction"] = float(run["shaper"]["limited_fraction"])
    return out


def _polyline(track: dict) -> np.ndarray:
    """The leader's path of a track: its own (``guided.leader_tracks`` records it: a dataset may
    walk paths other than the study's four), else the study's path of that name."""
    return track["polyline"] if "polyline" in track else path_polyline(track["path"])


def _handle_speed(run: dict, rate_hz: float) -> dict:
    """The run with ``speed`` = its handle's smoothed speed, as the human's is measured."""
    n = len(run["x"])
    if n < 5:
        return run
    ref = reference_from_path(np.arange(n) / rate_hz, run["x"], run["y"])
    return {**run, "speed": ref["v_r"]}
