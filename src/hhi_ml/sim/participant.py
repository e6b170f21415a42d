"""A simulated follower's parameters: what makes one participant's forces differ from another's.

Every parameter is drawn uniformly from the range in :data:`RANGES` (documented in
``docs/simulator.md``). The draw is the participant's ground truth and is written to
``dataset.json`` so that analyses can be checked against it. The follower's law is one of
the families of ``sim/followers.py`` (``cohort.follower.model``); a family's own parameters
are drawn beside these, from a stream of their own (:func:`draw_follower`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from hhi_ml.sim.followers import LAWS, check_model, draw_family

#: name: (low, high, unit, meaning)
RANGES: dict[str, tuple[float, float, str, str]] = {
    "delay_ms": (40.0, 160.0, "ms", "neuromotor dead time between the wrench and the follower's response"),
    # arm and handle coupling
    "arm_stiffness": (40.0, 80.0, "N/m", "series stiffness of leader and follower arms through the handle"),
    "arm_damping": (6.0, 15.0, "N*s/m", "series damping of the arms"),
    "leader_share": (0.6, 0.8, "1", "how much of the handle's motion the leader's (stiffer) arm sets"),
    "reach": (0.35, 0.5, "m", "follower's hand ahead of the body: a look-ahead for steering"),
    "wrist_stiffness": (1.0, 2.5, "N*m/rad", "yaw stiffness between handle and follower's hand"),
    "arm_pitch_deg": (-20.0, 20.0, "deg", "arm inclination: a pull along the arm has a vertical part"),
    # the follower's response (after the delay)
    "speed_gain": (0.09, 0.16, "(m/s)/N", "steady walking speed per newton of forward pull"),
    "speed_tau": (0.30, 0.50, "s", "time constant of the walking-speed response"),
    "brake_ratio": (0.7, 1.4, "1", "gain on pushes relative to pulls (asymmetric response)"),
    "turn_gain": (0.04, 0.12, "(rad/s)/N", "turn rate per newton of lateral force"),
    "turn_torque_gain": (0.3, 0.9, "(rad/s)/(N*m)", "turn rate per N*m of yaw torque"),
    "turn_tau": (0.15, 0.35, "s", "time constant of the turn-rate response"),
    "deadband": (0.3, 1.5, "N", "forces below this are ignored"),
    "saturation": (12.0, 25.0, "N", "responses saturate (tanh) beyond this force"),
    # grip: where the hand holds the sensor and how the handle is turned in it
    "lever_x": (-0.04, 0.04, "m", "grip point from the sensor origin, sensor x (left)"),
    "lever_y": (-0.06, -0.02, "m", "grip point from the sensor origin, sensor y (up): below it"),
    "lever_z": (-0.03, 0.03, "m", "grip point from the sensor origin, sensor z (forward)"),
    "grip_roll_deg": (-15.0, 15.0, "deg", "handle rotated in the hand about its forward axis"),
    "grip_pitch_deg": (-10.0, 10.0, "deg", "handle rotated about its left axis"),
    "grip_yaw_deg": (-10.0, 10.0, "deg", "handle rotated about the vertical"),
    # gait. hand_step_m is calibrated (issue 12) so that the robot labels' window statistics fall
    # in the study's (docs/simulator.md, "Calibration"): ω's spread comes mostly from the handle's
    # lateral acceleration at the step frequency (∝ amplitude · f²).
    "step_hz": (1.7, 2.1, "Hz", "step frequency at 1.2 m/s (lateral sway runs at half of it)"),
    "sway_m": (0.015, 0.04, "m", "lateral sway amplitude of the hand at 1.2 m/s"),
    "bob_m": (0.01, 0.025, "m", "vertical bob amplitude of the hand at 1.2 m/s"),
    "hand_step_m": (0.015, 0.035, "m", "lateral hand motion at the step frequency, at 1.2 m/s"),
    "surge": (0.06, 0.16, "m/s", "forward speed oscillation within a step"),
    # the leader, as this participant experienced it; narrow so that every participant's window
    # mean speed lands in the study's 1.13–1.23 m/s (about 0.9 of the cruise speed: ramps, curves)
    "cruise_speed": (1.26, 1.34, "m/s", "the leader's mean walking speed with this follower"),
}


MIN_MARGIN_DEG = 30.0
MAX_DRAWS = 1000
_OMEGA = np.geomspace(0.05, 80.0, 4000)


def _margin(loop: np.ndarray) -> float:
    """Smallest phase margin [deg] over the gain crossings of a sampled open loop."""
    mag, phase = np.abs(loop), np.unwrap(np.angle(loop))
    crossings = np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))
    if crossings.size == 0:
        return 180.0
    return float(min(180.0 + np.degrees(phase[i]) for i in crossings))


@dataclass(frozen=True)
class Participant:
    """One simulated follower (with the leader's speed for them)."""

    delay_ms: float
    arm_stiffness: float
    arm_damping: float
    leader_share: float
    reach: float
    wrist_stiffness: float
    arm_pitch_deg: float
    speed_gain: float
    speed_tau: float
    brake_ratio: float
    turn_gain: float
    turn_torque_gain: float
    turn_tau: float
    deadband: float
    saturation: float
    lever_x: float
    lever_y: float
    lever_z: float
    grip_roll_deg: float
    grip_pitch_deg: float
    grip_yaw_deg: float
    step_hz: float
    sway_m: float
    bob_m: float
    hand_step_m: float
    surge: float
    cruise_speed: float

    @classmethod
    def draw(cls, rng: np.random.Generator, dt: float, min_margin_deg: float = MIN_MARGIN_DEG) -> "Participant":
        """Draw from :data:`RANGES` until the follower is a stable controller (of the first-order
        family; :func:`draw_follower` for the others).

        People who react late also react gently: a draw whose linearised speed or steering
        loop has less than ``min_margin_deg`` of phase margin is rejected, as a follower who
        oscillated with the leader would not walk the protocol.
        """
        return draw_follower(rng, dt, min_margin_deg=min_margin_deg)[0]

    def phase_margins(self, model: str = "first_order", family: dict | None = None) -> dict[str, float]:
        """Phase margins [deg] of the linearised speed and steering loops (see walker.py) of this
        participant as a follower of ``model`` with the family's parameters ``family``.

        speed:    L = g_u (K + B s) e^{-sτ} H_u(s) / s
        steering: L = (u/s + reach) g_r (K + B s) D / (1 + g_τ k_w (1 + 0.1 s) D),
                  D = e^{-sτ} H_r(s) / s, at u = 0.5 and 1.4 m/s; and its inner yaw loop.
        First order: H = 1 / (T s + 1). Each family (``followers.<law>.linear``) gives its own H,
        the dead time to check at (a varying delay's largest) and its largest gains.
        """
        lin = LAWS[check_model(model)].linear(self, family or {})
        s = 1j * _OMEGA
        tau = lin["tau"]
        K, B = self.arm_stiffness, self.arm_damping
        speed = lin["speed_gain"] * (K + B * s) * np.exp(-s * tau) / (s * lin["speed_den"](s))
        D = np.exp(-s * tau) / (s * lin["turn_den"](s))
        inner = self.turn_torque_gain * self.wrist_stiffness * (1 + 0.1 * s) * D
        margins = {"speed": _margin(speed), "yaw": _margin(inner)}
        for u in (0.5, 1.4):
            steer = (u / s + self.reach) * lin["turn_gain"] * (K + B * s) * D / (1 + inner)
            margins[f"steering_{u}"] = _margin(steer)
        return margins

    def to_dict(self) -> dict[str, float]:
        return {k: round(v, 6) for k, v in asdict(self).items()}


def draw_follower(rng: np.random.Generator, dt: float, model: str = "first_order",
                  family_rng: np.random.Generator | None = None,
                  min_margin_deg: float = MIN_MARGIN_DEG) -> tuple[Participant, dict[str, float]]:
    """(participant, family parameters) of a follower of ``model`` (``sim/followers.py``).

    The participant is first drawn from ``rng`` as a first-order follower, as it always has been,
    and that family's parameters from ``family_rng``. Whatever the family, ``rng`` is used for that
    and nothing else, so the trials drawn after it from the same stream are the first order's: the
    families walk the same trials. A person whom the family would destabilise (a second order's
    overshoot on a stiff velocity coupling, a varying delay at its longest) is no follower of it;
    then person and family are drawn together from ``family_rng`` until they are stable.
    """
    check_model(model)
    person = _stable(rng, None, dt, "first_order", min_margin_deg)[0]
    if model == "first_order":
        return person, {}
    family = draw_family(model, family_rng)
    if min(person.phase_margins(model, family).values()) >= min_margin_deg:
        return person, family
    return _stable(family_rng, family_rng, dt, model, min_margin_deg)


def _stable(rng, family_rng, dt: float, model: str, min_margin_deg: float) -> tuple[Participant, dict[str, float]]:
    """Draw a participant (``rng``) and their family's parameters (``family_rng``) until the pair
    has ``min_margin_deg`` of phase margin in every loop."""
    for _ in range(MAX_DRAWS):
        values = {name: float(rng.uniform(lo, hi)) for name, (lo, hi, _, _) in RANGES.items()}
        # The dead time is realised in whole integration steps; record the realised value.
        step_ms = dt * 1000.0
        values["delay_ms"] = round(values["delay_ms"] / step_ms) * step_ms
        candidate = Participant(**values)
        family = draw_family(model, family_rng) if model != "first_order" else {}
        if min(candidate.phase_margins(model, family).values()) >= min_margin_deg:
            return candidate, family
    raise RuntimeError(f"no stable {model} follower found in {MAX_DRAWS} draws; the ranges are inconsistent")


def truth_digest(truth) -> str | None:
    """A short hash of a simulated participant's parameters (dataset.json ``truth``, the
    :data:`RANGES` keys as recorded, and the follower's family with its parameters when it is not
    the first order): equal for the same person whatever paths they walked, None for a
    participant without them (a real recording)."""
    import hashlib
    import json

    if not truth or any(k not in truth for k in RANGES):
        return None
    values = {k: round(float(truth[k]), 6) for k in RANGES}
    model = truth.get("follower_model", "first_order")
    if model != "first_order":  # a first-order person's digest is what it was before the families
        values["follower_model"] = model
        values["follower"] = {k: round(float(v), 6) for k, v in (truth.get("follower") or {}).items()}
    return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:16]
