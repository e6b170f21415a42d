r"""The follower's law: how a simulated person answers the wrench they feel (``cohort.follower.model``).

Q2 estimates a follower's dead time with a model of the follower; a cohort of followers of one
law only ever tests that model on its own family. So a cohort can be drawn from one of several
families a person could be. All share the walker's arm, gait and felt nonlinearity
(``sim/walker.py``): the forward and lateral force f_fwd, f_lat and the yaw torque τ_yaw felt τ
ago, through φ(f) = f_sat tanh(dead(f) / f_sat) and the brake ratio β on pushes. In each law
below u is the walking speed, r the turn rate, T_u, T_r the participant's time constants and
g_u, g_r, g_τ their gains (:data:`~hhi_ml.sim.participant.RANGES`):

first_order     u̇ = (g_u β φ(f_fwd) − u) / T_u
                ṙ = (g_r φ(f_lat) + g_τ τ_yaw − r) / T_r              (today's; the default)
second_order    ü = ω_u² (g_u β φ(f_fwd) − u) − 2 ζ_u ω_u u̇,   ω_u = 4 / T_u
                r̈ = ω_r² (g_r φ(f_lat) + g_τ τ_yaw − r) − 2 ζ_r ω_r ṙ,   ω_r = 4 / T_r
gait_yaw        first order; the trunk yaws with the stride, ψ_T = ψ + A g(u) sin(ϕ/2 + φ₀),
                and carries the hand: the hand, the felt frame and the recorded
                follower_heading turn with ψ_T, the walking direction ψ still integrates r
varying_delay   first order after a dead time τ(t) = τ̄ (1 + a s(t)), s = w mapped onto [−1, 1] by
                its extremes in the walk, w(t) = Σ_j sin(2π f_j t + φ_j): three slow waves
                (fatigue, attention); τ̄ is the mean over walks
directional     first order with g_u → g_u (1 − c sin² θ_f), θ_f = atan2(f_lat, f_fwd), and
                g_r → g_r √ρ to the left (f_lat > 0), g_r / √ρ to the right

Each law is a class with the integration step's pieces (``walker.simulate_trials`` calls them:
where the felt force is read, the gains, the speed and turn responses, the trunk's heading) and
its linearisation for the stability check (``participant.phase_margins``). The families' extra
parameters are drawn from a stream of their own (:data:`FAMILY_STREAM`), so the participant's
main stream — and with it every first-order cohort — is what it was.
"""

from __future__ import annotations

import math

import numpy as np

from hhi_ml.errors import HhiError

FAMILY_STREAM = 0x66616D6C  # "faml": a family's own parameters come from a generator of their own

#: family: {parameter: (low, high, unit, meaning)}; drawn uniformly once per participant
FAMILY_RANGES: dict[str, dict[str, tuple[float, float, str, str]]] = {
    "first_order": {},
    "second_order": {
        # overshoot exp(−ζπ/√(1−ζ²)) of 30 % down to 5 %: a person who overshoots a change of pace
        # or of heading, then settles
        "damping_ratio_speed": (0.35, 0.7, "1", "damping ratio ζ_u of the walking-speed response"),
        "damping_ratio_turn": (0.35, 0.7, "1", "damping ratio ζ_r of the turn-rate response"),
    },
    "gait_yaw": {
        # the pelvis turns ±3–7° over a stride at 1.2 m/s (it rotates with the stepping leg)
        "trunk_yaw_deg": (3.0, 7.0, "deg", "trunk yaw amplitude A at 1.2 m/s, at half the step frequency"),
        "trunk_yaw_phase": (0.0, 2 * math.pi, "rad", "phase φ₀ of the trunk's yaw against the stride"),
    },
    "varying_delay": {
        # fatigue and attention: up to ±20–30 % of the dead time, slowly (periods 5–30 s)
        "delay_variation": (0.2, 0.3, "1", "largest relative change a of the dead time within a trial"),
        "delay_wave_hz_1": (0.03, 0.06, "Hz", "frequency of the slowest of the dead time's three waves"),
        "delay_wave_hz_2": (0.06, 0.12, "Hz", "frequency of the middle wave"),
        "delay_wave_hz_3": (0.12, 0.2, "Hz", "frequency of the fastest wave"),
    },
    "directional": {
        # an oblique pull is read partly as a turn: the forward gain falls by c at 90°
        "oblique_drop": (0.2, 0.6, "1", "relative drop c of the forward gain for a force at 90° to the trunk"),
        # people are lateralised: one side's lateral gain up to 1.6 times the other's
        "turn_gain_left_right": (0.6, 1.6, "1", "ratio ρ of the lateral gain to the left over the right"),
    },
}
FOLLOWER_MODELS = tuple(FAMILY_RANGES)
DELAY_WAVES = 3
DELAY_HORIZON_S = 12.0  # s: about a trial of the study's paths (≈ 1 000 samples at 100 Hz)


def check_model(model: str) -> str:
    """The model's name, or a one-line error naming the key and the choices."""
    if model not in FAMILY_RANGES:
        raise HhiError(f"cohort.follower.model={model!r}: expected one of {', '.join(FOLLOWER_MODELS)}")
    return model


def family_rng(seed: int, participant: int) -> np.random.Generator:
    """The family's own generator for participant ``participant`` of cohort ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(participant), FAMILY_STREAM]))


def draw_family(model: str, rng: np.random.Generator) -> dict[str, float]:
    """One participant's family parameters, uniform over :data:`FAMILY_RANGES`."""
    return {name: float(rng.uniform(lo, hi)) for name, (lo, hi, _, _) in FAMILY_RANGES[check_model(model)].items()}


def draw_trial(model: str, rng: np.random.Generator) -> dict[str, float]:
    """One trial's own family draws: the varying delay's wave phases (each trial is a new walk)."""
    if model != "varying_delay":
        return {}
    return {f"delay_wave_phase_{j}": float(rng.uniform(0.0, 2 * math.pi)) for j in range(1, DELAY_WAVES + 1)}


class FirstOrder:
    r"""u̇ = (g_u β φ(f_fwd) − u) / T_u,   ṙ = (g_r φ(f_lat) + g_τ τ_yaw − r) / T_r, after τ.

    ``P``: per-trial arrays of the participant parameters (and the family's); ``steps``: the
    integration's length; ``dt``: its step. The arithmetic is the walker's before there were
    families, operation for operation, so a first-order cohort is unchanged to the bit.
    """

    def __init__(self, P: dict[str, np.ndarray], steps: int, dt: float):
        self.P, self.dt = P, dt
        self.delay = np.rint(P["delay_ms"] / 1000.0 / dt).astype(int)  # whole steps

    def felt_at(self, k: int) -> np.ndarray:
        """The step whose felt wrench drives step ``k``, per trial."""
        return np.maximum(k - self.delay, 0)

    def trunk(self, psi: np.ndarray, phase: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The trunk's heading, which carries the hand: the walking direction ψ."""
        return psi

    def gains(self, f_fwd: np.ndarray, f_lat: np.ndarray):
        """(g_u, g_r) for the felt force."""
        return self.P["speed_gain"], self.P["turn_gain"]

    def speed(self, u: np.ndarray, command: np.ndarray) -> np.ndarray:
        u += (command - u) * self.dt / self.P["speed_tau"]
        return u

    def turn(self, r: np.ndarray, command: np.ndarray) -> np.ndarray:
        r += (command - r) * self.dt / self.P["turn_tau"]
        return r

    # --- the linearisation for the stability check (scalars of one participant) ---
    @staticmethod
    def linear(person, family: dict) -> dict:
        """The loops' pieces: the dead time [s] to check at, the speed and turn responses'
        denominators (H = 1 / den(s)) and the largest speed and lateral gains."""
        return {"tau": person.delay_ms / 1000.0,
                "speed_den": lambda s: person.speed_tau * s + 1,
                "turn_den": lambda s: person.turn_tau * s + 1,
                "speed_gain": person.speed_gain, "turn_gain": person.turn_gain}


# ω_n T of the second-order responses. 4 puts the overshoot's peak at t_p = π T / (4 √(1−ζ²)),
# 0.84–1.1 T over ζ 0.35–0.7: where the first order has come 63 % of the way, so the time scale
# stays the participant's. ω_n = 2ζ/T (the impulse response's centroid at T) would leave no
# participant stable: docs/simulator.md "Follower families".
SECOND_ORDER_SPEED_C = 4.0
SECOND_ORDER_TURN_C = 4.0


class SecondOrder(FirstOrder):
    r"""ü = ω_u² (g_u β φ − u) − 2 ζ_u ω_u u̇,  r̈ = ω_r² (r_cmd − r) − 2 ζ_r ω_r ṙ,  ω = 4 / T
    (semi-implicit Euler: the rate first, then the value with the new rate).

    A step of the command overshoots by exp(−ζπ/√(1−ζ²)) at t_p = π / (ω_n √(1−ζ²)).
    """

    def __init__(self, P, steps, dt):
        super().__init__(P, steps, dt)
        self.zeta_u, self.zeta_r = P["damping_ratio_speed"], P["damping_ratio_turn"]
        self.wn_u = SECOND_ORDER_SPEED_C / P["speed_tau"]
        self.wn_r = SECOND_ORDER_TURN_C / P["turn_tau"]
        self.du = np.zeros(len(self.delay))
        self.dr = np.zeros(len(self.delay))

    def speed(self, u, command):
        self.du += (self.wn_u ** 2 * (command - u) - 2 * self.zeta_u * self.wn_u * self.du) * self.dt
        u = u + self.du * self.dt
        self.du = np.where(u < -0.3, np.maximum(self.du, 0.0), self.du)  # stepping back stops at the walker's floor
        return u

    def turn(self, r, command):
        self.dr += (self.wn_r ** 2 * (command - r) - 2 * self.zeta_r * self.wn_r * self.dr) * self.dt
        return r + self.dr * self.dt

    @staticmethod
    def linear(person, family):
        zu, zr = family["damping_ratio_speed"], family["damping_ratio_turn"]
        wu, wr = SECOND_ORDER_SPEED_C / person.speed_tau, SECOND_ORDER_TURN_C / person.turn_tau
        return {**FirstOrder.linear(person, family),
                "speed_den": lambda s: (s * s + 2 * zu * wu * s + wu * wu) / (wu * wu),
                "turn_den": lambda s: (s * s + 2 * zr * wr * s + wr * wr) / (wr * wr)}


class GaitYaw(FirstOrder):
    r"""First order; the trunk ψ_T = ψ + A g(u) sin(ϕ/2 + φ₀) carries the hand (a disturbance the
    linear loops do not see: their check is the first order's)."""

    def __init__(self, P, steps, dt):
        super().__init__(P, steps, dt)
        self.amplitude = np.radians(P["trunk_yaw_deg"])
        self.phase0 = P["trunk_yaw_phase"]

    def trunk(self, psi, phase, g):
        return psi + self.amplitude * g * np.sin(phase / 2 + self.phase0)


class VaryingDelay(FirstOrder):
    r"""First order after τ(t) = τ̄ (1 + a s(t)), in whole steps; checked at the largest τ̄ (1 + a)."""

    def __init__(self, P, steps, dt):
        super().__init__(P, steps, dt)
        self.delays = delay_steps(P, steps, dt)  # (steps, n): vectorised once, not per step

    def felt_at(self, k):
        return np.maximum(k - self.delays[k], 0)

    @staticmethod
    def linear(person, family):
        return {**FirstOrder.linear(person, family), "tau": person.delay_ms / 1000.0 * (1 + family["delay_variation"])}


def _waves(P: dict[str, np.ndarray], t: np.ndarray) -> np.ndarray:
    """w(t) = Σ_j sin(2π f_j t + φ_j), (len(t), n)."""
    return sum(np.sin(2 * np.pi * np.asarray(P[f"delay_wave_hz_{j}"])[None, :] * t[:, None]
                      + np.asarray(P[f"delay_wave_phase_{j}"])[None, :]) for j in range(1, DELAY_WAVES + 1))


def delay_wave(P: dict[str, np.ndarray], t: np.ndarray) -> np.ndarray:
    """s(t) (len(t), n) of every trial: w mapped onto [−1, 1] by its least and greatest value in
    the first :data:`DELAY_HORIZON_S`, so the dead time runs from τ̄ (1 − a) to τ̄ (1 + a) within
    the walk (clipped to them beyond, on a longer walk). Over walks (uniform phases, so w and −w
    alike) s averages 0 and τ averages τ̄. A trial's own parameters alone fix it, whichever trials
    are integrated with it."""
    span = _waves(P, np.arange(0.0, DELAY_HORIZON_S, 0.01))
    lo, hi = span.min(axis=0), span.max(axis=0)
    return np.clip(2 * (_waves(P, t) - lo) / (hi - lo) - 1, -1.0, 1.0)


def delay_steps(P: dict[str, np.ndarray], steps: int, dt: float) -> np.ndarray:
    """τ(t) = τ̄ (1 + a s(t)) in whole integration steps, (steps, n)."""
    t = np.arange(steps) * dt
    tau = P["delay_ms"][None, :] / 1000.0 * (1 + P["delay_variation"][None, :] * delay_wave(P, t))
    return np.rint(tau / dt).astype(int)


class Directional(FirstOrder):
    r"""First order with g_u (1 − c sin² θ_f), θ_f = atan2(f_lat, f_fwd), and g_r √ρ to the
    left, g_r / √ρ to the right (√ρ keeps the two sides' geometric mean at g_r)."""

    def __init__(self, P, steps, dt):
        super().__init__(P, steps, dt)
        root = np.sqrt(P["turn_gain_left_right"])
        self.left, self.right = P["turn_gain"] * root, P["turn_gain"] / root

    def gains(self, f_fwd, f_lat):
        oblique = np.sin(np.arctan2(f_lat, f_fwd)) ** 2
        return self.P["speed_gain"] * (1 - self.P["oblique_drop"] * oblique), np.where(f_lat > 0, self.left, self.right)

    @staticmethod
    def linear(person, family):
        # the forward gain only falls; the steering loop is checked on the stronger side
        root = math.sqrt(family["turn_gain_left_right"])
        return {**FirstOrder.linear(person, family), "turn_gain": person.turn_gain * max(root, 1 / root)}


LAWS: dict[str, type[FirstOrder]] = {"first_order": FirstOrder, "second_order": SecondOrder, "gait_yaw": GaitYaw,
                                     "varying_delay": VaryingDelay, "directional": Directional}
assert tuple(LAWS) == FOLLOWER_MODELS


def law(model: str, P: dict[str, np.ndarray], steps: int, dt: float) -> FirstOrder:
    """The integration's follower law of ``model`` for per-trial parameters ``P``."""
    return LAWS[check_model(model)](P, steps, dt)
