"""Kinematic tracking controllers for a unicycle (thesis eq. 13–16).

The reference (x_r, y_r, θ_r) moves with (v_r, ω_r); the robot is at (x, y, θ). The tracking
error in the robot frame is (Kanayama et al. 1990)

    e1 =  cos θ (x_r − x) + sin θ (y_r − y)
    e2 = −sin θ (x_r − x) + cos θ (y_r − y)
    e3 =  wrap(θ_r − θ)                          wrap to (−π, π]

and, for a robot driven by (v, ω), it evolves as

    ė1 =  ω e2 − v + v_r cos e3
    ė2 = −ω e1 + v_r sin e3
    ė3 =  ω_r − ω

Both controllers command v = v_r cos e3 + k1 e1 and differ in ω and in the Lyapunov function
that proves them (the derivatives follow by substituting the error dynamics):

  kanayama      ω = ω_r + k2 v_r e2 + k3 v_r sin e3                                  (eq. 14)
                V = ½(e1² + e2²) + (1 − cos e3)/k2                                   (eq. 13)
                V̇ = −k1 e1² − (k3/k2) v_r sin² e3   ≤ 0 while v_r ≥ 0

  fierro_lewis  ω = ω_r + k2 v_r e2 sin(e3)/e3 + k3 e3                               (eq. 16)
                V = ½(e1² + e2²) + e3²/(2 k2)        (eq. 15 with k4 = k2, divided by k2)
                V̇ = −k1 e1² − (k3/k2) e3²            ≤ 0 for any v_r

The study used the gains k1 = 2, k2 = 2, k3 = 1. Functions take and return floats (see
``unicycle``); ``wrap_angle`` also accepts arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hhi_ml.errors import HhiError
from hhi_ml.robot.unicycle import _is_positive

TAU = 2.0 * math.pi


@dataclass(frozen=True)
class Gains:
    """Controller gains; the defaults are the study's (k1 = 2, k2 = 2, k3 = 1)."""

    k1: float = 2.0
    k2: float = 2.0
    k3: float = 1.0

    def __post_init__(self):
        for name in ("k1", "k2", "k3"):
            value = getattr(self, name)
            if not _is_positive(value):
                raise HhiError(f"controller gain {name} is {value!r}, expected a positive number")


def wrap_angle(angle):
    """Wrap to (−π, π]: π − ((π − a) mod 2π). Floats or numpy arrays."""
    # A floor-mod (Python's % and numpy's) lands in [0, 2π), which maps to (−π, π]: +π stays +π.
    return math.pi - (math.pi - angle) % TAU


def tracking_errors(pose, reference) -> tuple[float, float, float]:
    """(e1, e2, e3): the reference pose seen from the robot, see the module docstring."""
    x, y, theta = pose
    x_r, y_r, theta_r = reference
    dx, dy = x_r - x, y_r - y
    c, s = math.cos(theta), math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(theta_r - theta)


def kanayama(e, v_r: float, omega_r: float, gains: Gains) -> tuple[float, float]:
    """Eq. 14: v = v_r cos e3 + k1 e1,  ω = ω_r + k2 v_r e2 + k3 v_r sin e3."""
    e1, e2, e3 = e
    v = v_r * math.cos(e3) + gains.k1 * e1
    omega = omega_r + v_r * (gains.k2 * e2 + gains.k3 * math.sin(e3))
    return v, omega


def fierro_lewis(e, v_r: float, omega_r: float, gains: Gains) -> tuple[float, float]:
    """Eq. 16: v = v_r cos e3 + k1 e1,  ω = ω_r + k2 v_r e2 sin(e3)/e3 + k3 e3."""
    e1, e2, e3 = e
    v = v_r * math.cos(e3) + gains.k1 * e1
    omega = omega_r + gains.k2 * v_r * e2 * _sinc(e3) + gains.k3 * e3
    return v, omega


def _sinc(a: float) -> float:
    """sin(a)/a, → 1 at a = 0 (the Taylor term keeps full precision below 1e-4)."""
    return 1.0 - a * a / 6.0 if abs(a) < 1e-4 else math.sin(a) / a


CONTROLLERS = {"kanayama": kanayama, "fierro_lewis": fierro_lewis}


def lyapunov(e, gains: Gains, controller: str = "kanayama") -> float:
    """The controller's Lyapunov function V(e): eq. 13 for kanayama, eq. 15 for fierro_lewis."""
    e1, e2, e3 = e
    position = 0.5 * (e1 * e1 + e2 * e2)
    if controller == "kanayama":
        return position + (1.0 - math.cos(e3)) / gains.k2
    if controller == "fierro_lewis":
        return position + e3 * e3 / (2.0 * gains.k2)
    raise HhiError(f"unknown controller {controller!r}, expected one of {', '.join(CONTROLLERS)}")


def get_controller(name: str):
    """The control law registered under ``name``, or an HhiError naming the choices."""
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise HhiError(f"unknown controller {name!r}, expected one of {', '.join(CONTROLLERS)}") from None
