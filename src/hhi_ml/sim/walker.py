r"""Leader–follower walking through a shared handle: the dynamics behind the simulated cohort.

All trials are integrated together (arrays over trials, a loop over time) with explicit Euler
steps of ``dt`` (2 ms by default). Notation per trial, in the walking frame (X, Y, yaw ψ):

Leader (sets the pace, does not react to the follower; :class:`Leader`, one step at a time, is
also the closed-loop playback's leader, ``sim/guided.py``)
    ṡ_L → v_target(t, s_L) through a 0.4 s lag, where v_target ramps from rest to the cruise
    speed over ``ramp_s`` (raised cosine), slows on curves by 1 / (1 + c_κ |κ(s_L)|), carries a
    slow drift (±12 % at 0.15 Hz, ±6 % at 0.37 Hz), and is capped by √(2 a_stop (L − s_L)) to stop at the path's end.
    Hand: p_L = path(s_L) + sway_L(t) · n(θ_L) + surge_L(t) · t(θ_L),  θ_L = path heading at s_L;
    the leader's hand sways 1.5 cm at half the step frequency and moves 2.5 cm sideways and
    2 cm forward at the step frequency (one leader for all participants, as in the study).

Follower (blindfolded: steered only by the wrench, after the dead time τ)
    hand:    p_F = q + reach · t(ψ) + sway(t) · n(ψ)          t, n: unit tangent and normal
    wrench:  f = K (p_L − p_F) + B (ṗ_L − ṗ_F)                 (series arm impedance)
             f_up = K_up (bob_L − bob_F) + tan(α) f·t(θ_H)       (arm pitch α)
             τ_yaw = k_w (θ_L − ψ) + 0.1 k_w (θ̇_L − ψ̇)
    felt:    f_fwd = f·t(ψ), f_lat = f·n(ψ)  taken at t − τ, through
             φ(f) = f_sat tanh(dead(f) / f_sat), dead(f) = sign(f) max(|f| − f_0, 0)
    speed:   u̇ = (g_u β φ(f_fwd) − u) / T_u,  u ≥ −0.3 m/s,  β = brake_ratio for pushes, 1 for pulls
    turning: ṙ = (g_r φ(f_lat) + g_τ τ_yaw − r) / T_r,  ψ̇ = r
    body:    q̇ = (u + surge · g(u) · sin(ϕ)) t(ψ),  gait phase ϕ̇ = 2π f_step √(u / 1.2)
    gait:    sway(t) = g(u) · (a_sway · sin(ϕ / 2) + a_step · sin ϕ),  bob = a_bob · g(u) · sin(ϕ),  g(u) = min(u / 1.2, 1.3)

    These are the first-order follower's laws (``cohort.follower.model=first_order``); another
    family (``sim/followers.py``) replaces the speed and turn responses, the dead time, the
    gains, or turns the hand and the felt frame with a trunk ψ_T ≠ ψ. The loop asks the
    family's law for those pieces; the first order's are the arithmetic above, unchanged.

Handle (what motion capture sees)
    p_H = w p_L + (1 − w) p_F,  θ_H = w θ_L + (1 − w) ψ        (w = leader_share)

The wrench on the sensor (``arm_force``, ``wrist_torque``, ``handle_frame``, ``sensor_wrench``,
shared with the closed loop) is (f, f_up, τ_yaw) expressed in the level handle frame (z along
t(θ_H), x along n(θ_H), y up), moved to the sensor origin through the grip lever r (τ += r × f)
and rotated by the grip angles. Because the follower's walking speed settles where
g_u φ(f_fwd) = u, a steady pull carries the speed; because turning settles where the lateral
force and yaw torque balance the turn rate, they carry ω — each through that participant's own
gains, nonlinearity, delay and grip, which is what makes decoders participant-specific.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hhi_ml.sim import followers
from hhi_ml.sim.paths import SAMPLED, SampledPath

G_NORM = 1.2  # m/s at which gait amplitudes and step frequency are quoted
# One leader guided every participant: their gait is a constant of the protocol.
# The sideways amplitude at the step frequency is calibrated against the study's label statistics
# (issue 12, docs/simulator.md "Calibration"): the handle's lateral acceleration there is what
# spreads ω, and 1.2 cm left ω's std at 1.0 rad/s against the study's 1.4–2.5.
LEADER_SWAY = 0.015  # m, lateral hand sway at half the step frequency
LEADER_HAND_STEP = 0.025  # m, lateral hand motion at the step frequency
LEADER_SURGE = 0.02  # m, forward hand motion at the step frequency


@dataclass(frozen=True)
class TrialSpec:
    path: str
    cruise_speed: float  # this trial's leader cruise speed
    drift_phase: float  # phase of the leader's slow speed drift
    gait_phase: float  # follower's initial gait phase
    leader_phase: float  # leader's initial gait phase
    # the path itself when it is not one of the study's four (``cohort.paths``, a dataset's own)
    route: SampledPath | None = field(default=None, compare=False, repr=False)

    @property
    def sampled(self) -> SampledPath:
        if self.route is not None:
            return self.route
        if self.path not in SAMPLED:
            raise ValueError(f"path {self.path!r} is not one of the study's four ({', '.join(SAMPLED)}) "
                             "and the trial does not carry its segments")
        return SAMPLED[self.path]


def _dead_sat(f: np.ndarray, dead: np.ndarray, sat: np.ndarray) -> np.ndarray:
    mag = np.maximum(np.abs(f) - dead, 0.0)
    return sat * np.tanh(np.sign(f) * mag / sat)


def _rot_grip(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Sensor ← level-handle rotation; axes x left, y up, z forward (angles in rad)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])  # roll about z (forward)
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])  # pitch about x (left)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])  # yaw about y (up)
    return rz @ rx @ ry


class Leader:
    """The leader of a batch of trials, one :meth:`step` of ``dt`` at a time.

    It walks its path at its own pace and does not react to the follower, so its hand's
    trajectory can be computed ahead of a follower (the closed-loop playback does: the robot is
    the follower there) and is the same whoever follows.
    """

    def __init__(self, specs: list[TrialSpec], dt: float = 0.002, ramp_s: float = 1.6,
                 curve_slowdown: float = 0.3, stop_decel: float = 0.7):
        n = len(specs)
        self.dt, self.ramp_s, self.curve_slowdown, self.stop_decel = dt, ramp_s, curve_slowdown, stop_decel
        self.rows = np.arange(n)
        paths = [s.sampled for s in specs]
        self.length = np.array([p.length for p in paths])
        self.vc = np.array([s.cruise_speed for s in specs])
        self.drift_phase = np.array([s.drift_phase for s in specs])
        self.s_L = np.zeros(n)
        self.v_L = np.zeros(n)
        self.phase_L = np.array([s.leader_phase for s in specs])
        # All paths on one arc-length grid so the leader's lookup is one vectorised interpolation.
        self.ds = ds = 0.005
        self.grid = np.arange(0.0, self.length.max() + 2 * ds, ds)
        self.table = np.stack([np.stack(p.at(self.grid), axis=0) for p in paths])  # (n, 4, M): x, y, heading, κ

    def step(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance one dt from time t; the hand (n, 2), its path heading θ_L and vertical bob."""
        dt, rows, table, grid = self.dt, self.rows, self.table, self.grid
        pos = self.s_L / self.ds
        i0 = np.minimum(pos.astype(int), grid.size - 2)
        frac = (pos - i0)[:, None]
        xL, yL, thL, kap = (table[rows, :, i0] * (1 - frac) + table[rows, :, i0 + 1] * frac).T
        ramp_s = self.ramp_s
        ramp = np.where(t < ramp_s, 0.5 - 0.5 * np.cos(np.pi * min(t / ramp_s, 1.0)), 1.0)
        drift_phase = self.drift_phase
        drift = 1.0 + 0.12 * np.sin(2 * np.pi * 0.15 * t + drift_phase) + 0.06 * np.sin(2 * np.pi * 0.37 * t + 2 * drift_phase)
        v_tgt = self.vc * ramp * drift / (1.0 + self.curve_slowdown * np.abs(kap))
        v_tgt = np.minimum(v_tgt, np.sqrt(2 * self.stop_decel * np.maximum(self.length - self.s_L - 0.01, 0.0)))
        v_L = self.v_L
        v_L += (v_tgt - v_L) * dt / 0.4
        v_L = self.v_L = np.maximum(v_L, 0.0)
        self.s_L = np.minimum(self.s_L + v_L * dt, self.length)
        gL = np.minimum(v_L / G_NORM, 1.3)
        self.phase_L += 2 * np.pi * 1.9 * np.sqrt(np.maximum(v_L, 0.0) / G_NORM) * dt
        phase_L = self.phase_L
        sway_L = gL * (LEADER_SWAY * np.sin(phase_L / 2) + LEADER_HAND_STEP * np.sin(phase_L + 0.7))
        surge_L = gL * LEADER_SURGE * np.sin(phase_L + 1.3)
        bob_L = 0.01 * gL * np.sin(phase_L)
        nL = np.stack([-np.sin(thL), np.cos(thL)], axis=1)
        tL = np.stack([np.cos(thL), np.sin(thL)], axis=1)
        self.on_path = np.stack([xL, yL], axis=1)  # where the leader is on its path, without the gait
        pL = self.on_path + sway_L[:, None] * nL + surge_L[:, None] * tL
        return pL, thL, bob_L

    @property
    def arrived(self) -> np.ndarray:
        """Trials whose leader has come to rest at the end of the path."""
        return (self.s_L >= self.length - 0.011) & (self.v_L < 0.02)


def arm_force(K, B, p_lead, p_follow, prev_lead, prev_follow, dt: float) -> np.ndarray:
    """Planar force on the follower's side, f = K (p_L − p_F) + B (ṗ_L − ṗ_F) (velocities as differences)."""
    return K[:, None] * (p_lead - p_follow) + B[:, None] * ((p_lead - prev_lead) - (p_follow - prev_follow)) / dt


def wrist_torque(k_w, th_lead, th_follow, prev_lead, prev_follow, dt: float) -> np.ndarray:
    """Yaw torque τ = k_w (θ_L − ψ) + 0.1 k_w (θ̇_L − ψ̇)."""
    return k_w * (th_lead - th_follow) + 0.1 * k_w * ((th_lead - prev_lead) - (th_follow - prev_follow)) / dt


def handle_frame(f: np.ndarray, thH: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The planar force along the handle's heading and to its left: (f·t(θ_H), f·n(θ_H))."""
    c, s = np.cos(thH), np.sin(thH)
    return f[:, 0] * c + f[:, 1] * s, f[:, 0] * -s + f[:, 1] * c


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b of (n, 3) arrays: np.cross's products and differences, in its order (the same
    numbers), without its broadcasting set-up, which is most of its cost for the one row of a
    closed-loop step."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def sensor_wrench(f_fwd_H, f_lat_H, f_up, tau_yaw, lever: np.ndarray, grips: np.ndarray) -> np.ndarray:
    """The wrench (n, 6) on the sensor: level handle frame (x left, y up, z forward), moved to
    the sensor origin through the grip lever (τ += r × f) and rotated by the grip angles."""
    F_lvl = np.stack([f_lat_H, f_up, f_fwd_H], axis=1)
    T_lvl = np.zeros((len(F_lvl), 3)); T_lvl[:, 1] = tau_yaw
    T_lvl += _cross(lever, F_lvl)
    return np.concatenate([np.einsum("nij,nj->ni", grips, F_lvl), np.einsum("nij,nj->ni", grips, T_lvl)], axis=1)


def grip_geometry(params: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per trial: the grip lever (n, 3) and the sensor ← level-handle rotations (n, 3, 3)."""
    P = params
    lever = np.stack([P["lever_x"], P["lever_y"], P["lever_z"]], axis=1)
    grips = np.stack([_rot_grip(*np.radians([P["grip_roll_deg"][i], P["grip_pitch_deg"][i],
                                              P["grip_yaw_deg"][i]])) for i in range(len(lever))])
    return lever, grips


LEADER_KEYS = ("x", "y", "theta", "bob", "v", "s", "path_x", "path_y")
FOLLOWER_KEYS = ("follower_X", "follower_Y", "follower_heading")  # the body q and its heading ψ per step


def simulate_trials(specs: list[TrialSpec], params: dict[str, np.ndarray], dt: float = 0.002,
                    settle_s: float = 1.0, ramp_s: float = 1.6, curve_slowdown: float = 0.3,
                    stop_decel: float = 0.7, record_leader: bool = False, follower_model: str = "first_order"):
    """Integrate every trial; return per-trial dicts of arrays at the integration rate.

    ``params`` maps each :class:`~hhi_ml.sim.participant.Participant` field to an array with one
    value per trial (trials of different participants can be simulated together), and with
    ``follower_model`` (``sim/followers.py``, one for all the trials) that family's parameters.
    ``record_leader`` adds ``leader``: the leader's hand (x, y), path heading, bob, pace v, arc
    length s and place on the path (path_x, path_y) per step — the closed-loop playback's leader.
    Every trial also carries the follower's body q and heading ψ (``FOLLOWER_KEYS``) per step.
    """
    n = len(specs)
    rows = np.arange(n)
    leader = Leader(specs, dt, ramp_s, curve_slowdown, stop_decel)
    t_max = float(np.max(leader.length / leader.vc)) + ramp_s + 6.0
    steps = int(t_max / dt)
    P = params
    follower = followers.law(follower_model, P, steps, dt)
    K, B, w, reach = P["arm_stiffness"], P["arm_damping"], P["leader_share"], P["reach"]
    k_w = P["wrist_stiffness"]
    tan_pitch = np.tan(np.radians(P["arm_pitch_deg"]))
    lever, grips = grip_geometry(P)

    # state
    q = np.zeros((n, 2)); q[:, 0] = -reach
    psi = np.zeros(n); u = np.zeros(n); r = np.zeros(n)
    phase = np.array([s.gait_phase for s in specs])
    felt = np.zeros((steps, 3, n))  # f_fwd, f_lat, τ_yaw as felt, for the delay line
    prev_pL = prev_pF = None
    prev_thL = np.zeros(n); prev_trunk = np.zeros(n)
    stopped_at = np.full(n, -1)
    out = {k: np.zeros((steps, n)) for k in ("X", "Y", "heading", "u", "r", *FOLLOWER_KEYS)}
    wrench = np.zeros((steps, n, 6))
    lead = {k: np.zeros((steps, n)) for k in LEADER_KEYS} if record_leader else None

    for k in range(steps):
        t = k * dt
        pL, thL, bob_L = leader.step(t)
        if lead is not None:
            for key, value in zip(LEADER_KEYS, (pL[:, 0], pL[:, 1], thL, bob_L, leader.v_L, leader.s_L,
                                                leader.on_path[:, 0], leader.on_path[:, 1])):
                lead[key][k] = value

        # --- follower's hand and the handle ---
        g = np.clip(u / G_NORM, 0.0, 1.3)
        tW = np.stack([np.cos(psi), np.sin(psi)], axis=1)  # the walking direction
        trunk = follower.trunk(psi, phase, g)  # the trunk's heading carries the hand (ψ but for gait_yaw)
        if trunk is psi:  # the hand's frame is the walking frame, computed as it always was
            tF, nF = tW, np.stack([-np.sin(psi), np.cos(psi)], axis=1)
        else:
            tF = np.stack([np.cos(trunk), np.sin(trunk)], axis=1)
            nF = np.stack([-np.sin(trunk), np.cos(trunk)], axis=1)
        sway = g * (P["sway_m"] * np.sin(phase / 2) + P["hand_step_m"] * np.sin(phase))
        bob = P["bob_m"] * g * np.sin(phase)
        pF = q + reach[:, None] * tF + sway[:, None] * nF
        if prev_pL is None:
            prev_pL, prev_pF = pL.copy(), pF.copy()
        f = arm_force(K, B, pL, pF, prev_pL, prev_pF, dt)
        thH = w * thL + (1 - w) * trunk
        pH = w[:, None] * pL + (1 - w[:, None]) * pF
        f_fwd_H, f_lat_H = handle_frame(f, thH)
        f_up = 0.5 * K * (bob_L - bob) + tan_pitch * f_fwd_H
        tau_yaw = wrist_torque(k_w, thL, trunk, prev_thL, prev_trunk, dt)
        prev_pL, prev_pF, prev_thL, prev_trunk = pL, pF, thL, trunk.copy()

        wrench[k] = sensor_wrench(f_fwd_H, f_lat_H, f_up, tau_yaw, lever, grips)
        out["X"][k], out["Y"][k], out["heading"][k] = pH[:, 0], pH[:, 1], thH
        out["u"][k], out["r"][k] = u, r
        # the follower's body (trunk) pose, what a second rigid body would see
        out["follower_X"][k], out["follower_Y"][k], out["follower_heading"][k] = q[:, 0], q[:, 1], trunk

        # --- the follower feels the wrench now and responds to what it felt τ ago ---
        felt[k, 0] = np.einsum("ij,ij->i", f, tF)
        felt[k, 1] = np.einsum("ij,ij->i", f, nF)
        felt[k, 2] = tau_yaw
        idx = follower.felt_at(k)
        f_fwd, f_lat, t_yaw = felt[idx, 0, rows], felt[idx, 1, rows], felt[idx, 2, rows]
        g_u, g_r = follower.gains(f_fwd, f_lat)
        drive = _dead_sat(f_fwd, P["deadband"], P["saturation"])
        drive = np.where(drive < 0, P["brake_ratio"] * drive, drive)
        u = follower.speed(u, g_u * drive)
        u = np.maximum(u, -0.3)  # a follower may step back, not walk backwards
        r_cmd = g_r * _dead_sat(f_lat, P["deadband"], P["saturation"]) + P["turn_torque_gain"] * t_yaw
        r = follower.turn(r, r_cmd)
        u_eff = u + P["surge"] * g * np.sin(phase)
        q = q + (u_eff * dt)[:, None] * tW
        psi = psi + r * dt
        phase = phase + 2 * np.pi * P["step_hz"] * np.sqrt(np.maximum(u, 0.0) / G_NORM) * dt

        done = leader.arrived & (stopped_at < 0)
        stopped_at[done] = k
        if np.all(stopped_at >= 0) and k >= stopped_at.max() + settle_s / dt:
            break

    n_steps = k + 1
    end = np.where(stopped_at >= 0, stopped_at + int(settle_s / dt), n_steps)
    end = np.minimum(end, n_steps)
    trials = []
    for i in range(n):
        e = int(end[i])
        trials.append({
            "time": np.arange(e) * dt,
            **{key: out[key][:e, i] for key in out},
            "wrench": wrench[:e, i, :],
            "completed": bool(stopped_at[i] >= 0),
        })
        if lead is not None:
            trials[-1]["leader"] = {key: lead[key][:e, i] for key in LEADER_KEYS}
            trials[-1]["leader"].update(length=float(leader.length[i]), stopped=int(stopped_at[i]))
    return trials
