import math

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.robot import CONTROLLERS, Gains, get_controller, lyapunov, step, tracking_errors, wrap_angle

GAINS = Gains()


@pytest.mark.parametrize(
    "angle, wrapped",
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (-3 * math.pi / 2, math.pi / 2),
        (math.pi + 1e-9, -math.pi + 1e-9),
        (-math.pi + 1e-9, -math.pi + 1e-9),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_angle_to_half_open_interval(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)


def test_wrap_angle_on_arrays_stays_in_range_and_only_removes_turns():
    a = np.random.default_rng(1).uniform(-50, 50, 10_000)
    w = wrap_angle(a)
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    turns = (a - w) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)


def test_tracking_errors_are_in_the_robot_frame():
    # Robot at the origin facing +y: ahead is +y, its left is −x.
    pose = (0.0, 0.0, math.pi / 2)
    assert tracking_errors(pose, (0.0, 1.0, math.pi / 2)) == pytest.approx((1.0, 0.0, 0.0), abs=1e-15)
    assert tracking_errors(pose, (-1.0, 0.0, math.pi)) == pytest.approx((0.0, 1.0, math.pi / 2), abs=1e-15)
    # Heading error is wrapped: −170° vs +170° is a 20° turn, not 340°.
    e3 = tracking_errors((0, 0, math.radians(170)), (0, 0, math.radians(-170)))[2]
    assert e3 == pytest.approx(math.radians(20))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_zero_error_gives_the_feedforward(name):
    assert CONTROLLERS[name]((0.0, 0.0, 0.0), 1.3, -0.7, GAINS) == pytest.approx((1.3, -0.7))


def test_control_laws_closed_form():
    e, vr, wr = (0.1, -0.2, 0.3), 1.5, 0.4
    v, w = CONTROLLERS["kanayama"](e, vr, wr, GAINS)
    assert v == pytest.approx(1.5 * math.cos(0.3) + 2 * 0.1)
    assert w == pytest.approx(0.4 + 2 * 1.5 * -0.2 + 1 * 1.5 * math.sin(0.3))
    v, w = CONTROLLERS["fierro_lewis"](e, vr, wr, GAINS)
    assert v == pytest.approx(1.5 * math.cos(0.3) + 2 * 0.1)
    assert w == pytest.approx(0.4 + 2 * 1.5 * -0.2 * math.sin(0.3) / 0.3 + 1 * 0.3)


def test_fierro_lewis_is_smooth_at_zero_heading_error():
    law = CONTROLLERS["fierro_lewis"]
    at_zero = law((0.0, 0.5, 0.0), 1.0, 0.0, GAINS)[1]
    assert at_zero == pytest.approx(2 * 0.5)  # sin(e3)/e3 → 1
    for e3 in (1e-12, -1e-8, 0.99e-4, 1.01e-4):
        expected = 2 * 0.5 * math.sin(e3) / e3 + e3
        assert law((0.0, 0.5, e3), 1.0, 0.0, GAINS)[1] == pytest.approx(expected, rel=1e-14)


def _pose_with_errors(e, reference):
    """The robot pose at which ``reference`` has robot-frame error e."""
    e1, e2, e3 = e
    x_r, y_r, theta_r = reference
    theta = theta_r - e3
    c, s = math.cos(theta), math.sin(theta)
    return x_r - (c * e1 - s * e2), y_r - (s * e1 + c * e2), theta


def _v_dot(name, e, vr, gains):
    e1, _, e3 = e
    if name == "kanayama":
        return -gains.k1 * e1**2 - gains.k3 / gains.k2 * vr * math.sin(e3) ** 2
    return -gains.k1 * e1**2 - gains.k3 / gains.k2 * e3**2


@pytest.mark.parametrize("name", CONTROLLERS)
def test_lyapunov_derivative_matches_the_closed_form(name):
    # Over a tiny step of the true kinematics ΔV/Δt → V̇, which is −k1 e1² − (k3/k2) v_r sin² e3
    # (kanayama) or −k1 e1² − (k3/k2) e3² (fierro_lewis): checks each law against its V.
    rng = np.random.default_rng(2)
    gains, h = Gains(1.5, 3.0, 0.7), 1e-6
    for _ in range(50):
        e = tuple(rng.uniform([-1, -1, -2.5], [1, 1, 2.5]))
        vr, wr = rng.uniform(0.2, 2.0), rng.uniform(-3, 3)
        reference = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi))
        pose = _pose_with_errors(e, reference)
        v, w = CONTROLLERS[name](tracking_errors(pose, reference), vr, wr, gains)
        e_next = tracking_errors(step(pose, v, w, h), step(reference, vr, wr, h))
        rate = (lyapunov(e_next, gains, name) - lyapunov(e, gains, name)) / h
        assert rate == pytest.approx(_v_dot(name, e, vr, gains), abs=1e-4)
        assert rate <= 1e-4


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize(
    "e0", [(0.5, 0.3, 0.4), (-0.4, 0.6, -1.0), (0.2, -0.8, 2.5), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)]
)
def test_lyapunov_is_non_increasing_in_closed_loop(name, e0):
    # No saturation, small dt; the reference moves at v_r = 1 with a varying turn rate.
    dt, law = 1e-3, CONTROLLERS[name]
    reference = (0.0, 0.0, 0.0)
    pose = _pose_with_errors(e0, reference)
    values = []
    for k in range(12_000):
        vr, wr = 1.0, 0.5 * math.sin(k * dt)
        e = tracking_errors(pose, reference)
        values.append(lyapunov(e, GAINS, name))
        pose = step(pose, *law(e, vr, wr, GAINS), dt)
        reference = step(reference, vr, wr, dt)
    values = np.array(values)
    assert values[0] == pytest.approx(lyapunov(e0, GAINS, name))
    assert np.diff(values).max() <= 1e-10  # O(dt²) where V̇ = 0 for an instant
    assert values[-1] < 1e-5 * values[0]


def test_lyapunov_closed_forms():
    e = (0.3, -0.4, 1.0)
    assert lyapunov(e, GAINS, "kanayama") == pytest.approx(0.125 + (1 - math.cos(1.0)) / 2)
    assert lyapunov(e, GAINS, "fierro_lewis") == pytest.approx(0.125 + 1.0 / 4)


def test_unknown_controller_and_bad_gains_are_user_errors():
    with pytest.raises(HhiError, match="kanayama"):
        get_controller("pid")
    with pytest.raises(HhiError):
        lyapunov((0, 0, 0), GAINS, "pid")
    with pytest.raises(HhiError):
        Gains(k2=0.0)
    with pytest.raises(HhiError):
        Gains(k1=float("inf"))
    assert get_controller("fierro_lewis") is CONTROLLERS["fierro_lewis"]
