r"""A simulated leader guiding a *robot* through the handle: the world of the closed-loop playback.

The leader is the walker's (:class:`~hhi_ml.sim.walker.Leader`): it walks its path at its own
pace and does not react to whoever follows, so its hand's trajectory is computed ahead
(:func:`leader_tracks`, at the integration step, then sampled at the dataset rate).

The robot takes the follower's place. It holds the handle through a mount as compliant as the
participant's arm — the cohort's series impedance (K, B) between the leader's hand p_L and the
robot's mount point p_R (the robot's reference point) — so the leader feels the partner the
decoder was trained with, and the wrench is the cohort's for the same motion:

    f    = K (p_L − p_R) + B (ṗ_L − ṗ_R)                     (walker.arm_force)
    p_H  = w p_L + (1 − w) p_R,   θ_H = w θ_L + (1 − w) θ     (w = leader share; θ the robot's heading)
    τ    = k_w (θ_L − θ) + 0.1 k_w (θ̇_L − θ̇),   f_up = ½ K bob_L + tan(α) f·t(θ_H)

expressed on the sensor through the grip lever and rotation of the participant whose robot it
is (``walker.sensor_wrench``) and measured with the dataset's sensor model (a bias per trial,
noise, quantisation, range). The leader lets go — the trial is lost — when the arm is stretched
beyond its reach, |p_L − p_R| > reach (:data:`MAX_STRETCH_M` unless given).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hhi_ml.sim.paths import SAMPLED, SampledPath
from hhi_ml.sim.participant import RANGES
from hhi_ml.sim.sensor import WrenchSensor
from hhi_ml.sim.walker import (
    LEADER_KEYS,
    Leader,
    TrialSpec,
    arm_force,
    grip_geometry,
    handle_frame,
    sensor_wrench,
    simulate_trials,
    wrist_torque,
)


# How far the arm may stretch before the leader lets go. Not the participants' ``reach`` (their
# hand's look-ahead in front of the body, 0.35–0.5 m), which the cohort's own followers exceed
# (up to 0.58 m on the default cohort): an arm's length.
MAX_STRETCH_M = 0.8


def leader_spec(path: str, cruise_speed: float, seed, block: int, trial: int,
                route: SampledPath | None = None) -> TrialSpec:
    """The leader of a recorded trial: its path and cruise speed (dataset.json records both);
    the slow drift and gait phases, which it does not record, drawn from ``(seed, block, trial)``.
    ``route``: the path itself when it is not one of the study's four (a dataset's own paths)."""
    rng = np.random.default_rng([int(seed), int(block), int(trial)])
    drift, gait, lead = rng.uniform(0, 2 * np.pi, 3)
    return TrialSpec(path=str(path), cruise_speed=float(cruise_speed), drift_phase=float(drift),
                     gait_phase=float(gait), leader_phase=float(lead), route=route)


def _track(rec: dict, stopped: int, end: int, decimation: int, rate_hz: float, spec: TrialSpec, length: float) -> dict:
    """A leader's record at the integration step → at the dataset rate, up to ``end``."""
    track = {key: np.asarray(rec[key][:end:decimation], float) for key in LEADER_KEYS}
    track["time"] = np.arange(len(track["x"])) / rate_hz
    track["arrived"] = None if stopped < 0 else int(math.ceil(stopped / decimation))
    track["path"], track["length"] = spec.path, float(length)
    track["polyline"] = path_polyline(spec.sampled)  # what lateral deviation is measured from
    return track


def leader_tracks(specs: list[TrialSpec], rate_hz: float, dt: float = 0.002, settle_s: float = 1.0,
                  ramp_s: float = 1.6) -> list[dict]:
    """Each leader's hand at the dataset rate: time, x, y, theta (path heading), bob, v (pace),
    s (arc length walked), path_x, path_y (its place on the path, without the gait's sway), until
    ``settle_s`` after it comes to rest at the end (``arrived``: that sample, or None)."""
    decimation = max(1, int(round(1.0 / (rate_hz * dt))))
    leader = Leader(specs, dt, ramp_s)
    steps = int((float(np.max(leader.length / leader.vc)) + ramp_s + 6.0) / dt)  # as simulate_trials
    n = len(specs)
    rec = {key: np.zeros((steps, n)) for key in LEADER_KEYS}
    stopped = np.full(n, -1)
    for k in range(steps):
        pL, thL, bob = leader.step(k * dt)
        for key, value in zip(LEADER_KEYS, (pL[:, 0], pL[:, 1], thL, bob, leader.v_L, leader.s_L,
                                            leader.on_path[:, 0], leader.on_path[:, 1])):
            rec[key][k] = value
        stopped[leader.arrived & (stopped < 0)] = k
        if np.all(stopped >= 0) and k >= stopped.max() + settle_s / dt:
            break
    ends = [k + 1 if stopped[i] < 0 else min(k + 1, stopped[i] + int(settle_s / dt)) for i in range(n)]
    return [_track({key: rec[key][:, i] for key in rec}, int(stopped[i]), ends[i], decimation, rate_hz, specs[i],
                   leader.length[i]) for i in range(n)]


def human_followers(specs: list[TrialSpec], truth, rate_hz: float, dt: float = 0.002, settle_s: float = 1.0):
    """(leader tracks, human runs): the simulated human follower (``truth``: a participant's
    parameters, or one per spec) behind each leader, integrated by ``walker.simulate_trials`` with
    the leader recorded, both at the dataset rate — all in one integration, however many
    participants. A human run holds the handle's x, y, heading, the follower's own twist (u, r)
    and the true wrench."""
    truths = [truth] * len(specs) if isinstance(truth, dict) else list(truth)
    params = {name: np.array([float(t[name]) for t in truths]) for name in RANGES}
    decimation = max(1, int(round(1.0 / (rate_hz * dt))))
    runs = simulate_trials(specs, params, dt=dt, settle_s=settle_s, record_leader=True)
    tracks, humans = [], []
    for spec, r in zip(specs, runs):
        lead = r["leader"]
        tracks.append(_track(lead, lead["stopped"], len(r["X"]), decimation, rate_hz, spec, lead["length"]))
        sl = slice(0, None, decimation)
        humans.append({"time": np.arange(len(r["X"][sl])) / rate_hz, "x": r["X"][sl], "y": r["Y"][sl],
                       "heading": r["heading"][sl], "u": r["u"][sl], "r": r["r"][sl], "wrench": r["wrench"][sl]})
    return tracks, humans


@dataclass(frozen=True)
class Arm:
    """The arm between the leader's hand and the robot's mount (from a participant's truth)."""

    stiffness: float  # K [N/m]
    damping: float  # B [N·s/m]
    wrist: float  # k_w [N·m/rad]
    leader_share: float  # w
    tan_pitch: float
    reach: float  # m: beyond this stretch the leader lets go

    @classmethod
    def from_truth(cls, truth: dict, reach: float = MAX_STRETCH_M) -> "Arm":
        return cls(float(truth["arm_stiffness"]), float(truth["arm_damping"]), float(truth["wrist_stiffness"]),
                   float(truth["leader_share"]), math.tan(math.radians(float(truth["arm_pitch_deg"]))), float(reach))


class Handle:
    """The wrench on the handle between the leader's hand and a robot, one sample at a time, as
    its sensor reports it.

    ``arm``: the leader's and the mount's impedance (whose hand guides); ``grip``: the
    participant whose robot holds the sensor (lever and rotation); ``sensor``: the dataset's
    sensor model; ``rng``: bias and noise.
    """

    def __init__(self, arm: Arm, grip_truth: dict, sensor: WrenchSensor, rng: np.random.Generator, dt: float):
        self.arm, self.sensor, self.rng, self.dt = arm, sensor, rng, float(dt)
        self.lever, self.grips = grip_geometry({k: np.array([float(grip_truth[k])]) for k in RANGES})
        self._K, self._B, self._kw = (np.array([v]) for v in (arm.stiffness, arm.damping, arm.wrist))
        self.bias = sensor.block_bias(rng)
        self._prev = None

    def wrench(self, lead: tuple[float, float, float, float], pose: tuple[float, float, float]):
        """(measured wrench (6,), true planar force (2,) [N], arm stretch [m], handle (x, y)) for
        the leader's hand (x, y, path heading, bob) and the robot's pose (x, y, θ)."""
        w = self.arm.leader_share
        pL = np.array([[lead[0], lead[1]]])
        pR = np.array([[pose[0], pose[1]]])
        thL, th = np.array([lead[2]]), np.array([pose[2]])
        if self._prev is None:
            self._prev = (pL, pR, thL, th)
        prev_pL, prev_pR, prev_thL, prev_th = self._prev
        f = arm_force(self._K, self._B, pL, pR, prev_pL, prev_pR, self.dt)
        f_fwd, f_lat = handle_frame(f, w * thL + (1 - w) * th)
        f_up = 0.5 * self._K * lead[3] + self.arm.tan_pitch * f_fwd
        tau = wrist_torque(self._kw, thL, th, prev_thL, prev_th, self.dt)
        self._prev = (pL, pR, thL, th)
        true = sensor_wrench(f_fwd, f_lat, f_up, tau, self.lever, self.grips)
        measured, _ = self.sensor.measure(true, self.bias, self.rng)
        handle = w * pL[0] + (1 - w) * pR[0]
        return measured[0], f[0], float(np.hypot(*(pL[0] - pR[0]))), (float(handle[0]), float(handle[1]))


def path_polyline(path: str | SampledPath) -> np.ndarray:
    """The leader's path (M, 2), densely sampled: what lateral deviation is measured from
    (a name: one of the study's four)."""
    p = SAMPLED[path] if isinstance(path, str) else path
    return np.column_stack([p.x, p.y])
