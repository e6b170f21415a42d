"""Differential-drive robot: wheel mapping, wheel limits and exact unicycle motion.

With track ``b`` (wheel to wheel) and wheel radius ``r``, the body twist (v, ω) and the wheel
speeds (ω_L, ω_R) [rad/s] are related by

    v = r (ω_R + ω_L) / 2          ω_L = (v − ω b/2) / r
    ω = r (ω_R − ω_L) / b          ω_R = (v + ω b/2) / r

and the pose (x, y, θ) moves as the unicycle ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω.

The scalar functions here take and return floats: the labelling loop calls them once per
sample, where math on floats is an order of magnitude faster than numpy on 0-d arrays.
``twist_to_wheels`` and ``wheels_to_twist`` are plain arithmetic and accept arrays too.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from hhi_ml.errors import HhiError


@dataclass(frozen=True)
class DiffDriveRobot:
    """A small differential-drive robot, by default shaped like the study's "dr12".

    track            wheel-to-wheel distance b [m]; 0.16 m as the dr12 (0.12 m long, 5 kg).
    wheel_radius     r [m]; 0.03 m, a typical wheel for a robot of that size (the thesis does
                     not give it).
    wheel_speed_max  |ω_L|, |ω_R| limit [rad/s]. A wheel reaches |v| + |ω| b/2 ≤ r ω_max, so
                     100 rad/s (≈ 955 rpm, r ω_max = 3 m/s) keeps the study's extremes,
                     v ≈ 2 m/s together with |ω| ≈ 9 rad/s (2 + 9·0.08 = 2.72 m/s), unsaturated.
    wheel_accel_max  |dω_wheel/dt| limit [rad/s²], or None for no limit (the kinematic labels
                     of the study had none).
    """

    track: float = 0.16
    wheel_radius: float = 0.03
    wheel_speed_max: float = 100.0
    wheel_accel_max: float | None = None

    def __post_init__(self):
        for name in ("track", "wheel_radius", "wheel_speed_max", "wheel_accel_max"):
            value = getattr(self, name)
            if value is None and name == "wheel_accel_max":
                continue
            if not _is_positive(value):
                raise HhiError(f"robot {name} is {value!r}, expected a positive number")

    @classmethod
    def from_config(cls, r) -> "DiffDriveRobot":
        """The robot of a ``conf/robot`` section (a mapping): its track, wheel radius and wheel-speed limit."""
        return cls(track=float(r["track"]), wheel_radius=float(r["wheel_radius"]),
                   wheel_speed_max=float(r["wheel_speed_max"]))

    @property
    def v_max(self) -> float:
        """Top straight-line speed r ω_max [m/s]."""
        return self.wheel_radius * self.wheel_speed_max


def twist_to_wheels(v, omega, robot: DiffDriveRobot):
    """(v, ω) → (ω_L, ω_R):  ω_L = (v − ω b/2) / r,  ω_R = (v + ω b/2) / r."""
    half_track = 0.5 * robot.track
    return (v - omega * half_track) / robot.wheel_radius, (v + omega * half_track) / robot.wheel_radius


def wheels_to_twist(wheel_left, wheel_right, robot: DiffDriveRobot):
    """(ω_L, ω_R) → (v, ω):  v = r (ω_R + ω_L) / 2,  ω = r (ω_R − ω_L) / b."""
    r = robot.wheel_radius
    return 0.5 * r * (wheel_right + wheel_left), r * (wheel_right - wheel_left) / robot.track


def saturate_wheels(wheel_left: float, wheel_right: float, robot: DiffDriveRobot) -> tuple[float, float]:
    """Scale both wheels by ω_max / max(|ω_L|, |ω_R|) when either exceeds ω_max.

    Scaling together keeps ω_R/ω_L, hence the curvature ω/v = 2 (ω_R − ω_L) / (b (ω_R + ω_L)):
    the robot slows down along the path it was asked to follow instead of clipping one wheel,
    which would bend it off that path.
    """
    peak = max(abs(wheel_left), abs(wheel_right))
    if peak <= robot.wheel_speed_max:
        return wheel_left, wheel_right
    scale = robot.wheel_speed_max / peak
    return wheel_left * scale, wheel_right * scale


def limit_wheel_accel(
    wheel_left: float, wheel_right: float, prev_left: float, prev_right: float, max_change: float
) -> tuple[float, float]:
    """Limit the change from the previous wheel speeds to ``max_change`` (= α_max Δt) per wheel.

    Both changes are scaled by one factor, so the step in wheel space keeps its direction. The
    result lies between the previous and the requested speeds, so if both are within the
    speed limit it is too.
    """
    d_left, d_right = wheel_left - prev_left, wheel_right - prev_right
    peak = max(abs(d_left), abs(d_right))
    if peak <= max_change:
        return wheel_left, wheel_right
    scale = max_change / peak
    return prev_left + d_left * scale, prev_right + d_right * scale


def step(pose: tuple[float, float, float], v: float, omega: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion over dt with (v, ω) held constant.

    The robot moves along an arc of radius v/ω; its displacement is the chord, of length
    2 (v/ω) sin(ω dt/2) = v dt · sinc(ω dt/2), along the mean heading θ + ω dt/2:

        x' = x + v dt sinc(ω dt/2) cos(θ + ω dt/2)
        y' = y + v dt sinc(ω dt/2) sin(θ + ω dt/2)
        θ' = θ + ω dt

    Written with sinc there is no 0/0 as ω → 0, where it becomes the straight line. θ is not
    wrapped, so a robot circling several times has a continuous heading.
    """
    x, y, theta = pose
    half = 0.5 * omega * dt
    sinc = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
    chord = v * dt * sinc
    mid = theta + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), theta + 2.0 * half


def _is_positive(value) -> bool:
    """A finite positive real number (numpy scalars included, bools not)."""
    real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    return real and math.isfinite(value) and value > 0
