import math

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.robot import (
    DiffDriveRobot,
    limit_wheel_accel,
    saturate_wheels,
    step,
    twist_to_wheels,
    wheels_to_twist,
)

ROBOT = DiffDriveRobot()


def test_wheel_mapping_closed_form():
    # Spinning in place at 1 rad/s moves each wheel rim at b/2 = 0.08 m/s, in opposite directions.
    wl, wr = twist_to_wheels(0.0, 1.0, ROBOT)
    assert wl == pytest.approx(-0.08 / 0.03)
    assert wr == pytest.approx(0.08 / 0.03)
    wl, wr = twist_to_wheels(0.9, 0.0, ROBOT)
    assert wl == wr == pytest.approx(30.0)


def test_wheel_mapping_round_trips_on_arrays():
    rng = np.random.default_rng(0)
    v, omega = rng.uniform(-2, 2, 100), rng.uniform(-9, 9, 100)
    v2, omega2 = wheels_to_twist(*twist_to_wheels(v, omega, ROBOT), ROBOT)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(omega2, omega, atol=1e-12)


def test_default_robot_reaches_the_study_extremes_unsaturated():
    for v, omega in [(2.0, 9.0), (2.0, -9.0), (0.0, 9.0), (-2.0, 9.0)]:
        wl, wr = twist_to_wheels(v, omega, ROBOT)
        assert max(abs(wl), abs(wr)) < ROBOT.wheel_speed_max
        assert saturate_wheels(wl, wr, ROBOT) == (wl, wr)
    assert ROBOT.v_max == pytest.approx(3.0)


@pytest.mark.parametrize("v, omega", [(5.0, 3.0), (-5.0, 3.0), (4.0, -20.0), (0.0, 60.0), (2.5, 50.0)])
def test_saturation_hits_the_limit_and_keeps_the_curvature(v, omega):
    wl, wr = saturate_wheels(*twist_to_wheels(v, omega, ROBOT), ROBOT)
    assert max(abs(wl), abs(wr)) == pytest.approx(ROBOT.wheel_speed_max)
    v_sat, omega_sat = wheels_to_twist(wl, wr, ROBOT)
    # Same direction in the (v, ω) plane: same curvature, same sense, smaller magnitude.
    assert v_sat * omega - omega_sat * v == pytest.approx(0.0, abs=1e-9)
    assert v_sat * v + omega_sat * omega > 0
    assert math.hypot(v_sat, omega_sat) < math.hypot(v, omega)


def test_accel_limit_bounds_the_change_and_keeps_its_direction():
    wl, wr = limit_wheel_accel(50.0, 10.0, 0.0, 0.0, 5.0)
    assert (wl, wr) == pytest.approx((5.0, 1.0))
    assert limit_wheel_accel(3.0, -2.0, 0.0, 0.0, 5.0) == (3.0, -2.0)
    wl, wr = limit_wheel_accel(-10.0, 20.0, 10.0, 10.0, 4.0)
    assert (wl, wr) == pytest.approx((6.0, 12.0))


def test_step_straight_line_is_exact():
    x, y, theta = step((1.0, 2.0, math.pi / 6), 1.5, 0.0, 2.0)
    a = math.pi / 6
    assert (x, y, theta) == pytest.approx((1.0 + 3.0 * math.cos(a), 2.0 + 3.0 * math.sin(a), a))


def test_step_follows_the_circle_exactly():
    # Radius v/ω = 2 centred at (0, 2): a quarter turn lands at (2, 2), a full turn back at the start.
    v, omega = 1.0, 0.5
    assert step((0.0, 0.0, 0.0), v, omega, (math.pi / 2) / omega) == pytest.approx((2.0, 2.0, math.pi / 2))
    x, y, theta = step((0.0, 0.0, 0.0), v, omega, 2 * math.pi / omega)
    assert (x, y) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert theta == pytest.approx(2 * math.pi)
    # Clockwise: centred at (0, -2).
    assert step((0.0, 0.0, 0.0), v, -omega, (math.pi / 2) / omega) == pytest.approx((2.0, -2.0, -math.pi / 2))


def test_step_composes_as_exact_integration_does():
    # Euler integration would not compose: two half steps differ from one step at O(dt²).
    pose, v, omega = (0.3, -0.2, 1.0), 1.2, 2.5
    one = step(pose, v, omega, 0.4)
    two = step(step(pose, v, omega, 0.15), v, omega, 0.25)
    assert one == pytest.approx(two, abs=1e-14)


def test_step_matches_the_arc_formula_and_its_small_turn_limit():
    x0, y0, theta0, v, dt = 0.1, -0.4, 0.7, 1.3, 0.5
    for omega in (-3.0, 1e-3, 4.1e-4, 3.9e-4):  # either side of the series switch at |ω dt/2| = 1e-4
        # x' = x + (v/ω)(sin(θ + ω dt) − sin θ), y' = y − (v/ω)(cos(θ + ω dt) − cos θ)
        expected = (
            x0 + v / omega * (math.sin(theta0 + omega * dt) - math.sin(theta0)),
            y0 - v / omega * (math.cos(theta0 + omega * dt) - math.cos(theta0)),
            theta0 + omega * dt,
        )
        assert step((x0, y0, theta0), v, omega, dt) == pytest.approx(expected, abs=1e-11)
    for omega in (1e-5, -1e-9, 0.0):
        # Where the textbook form cancels catastrophically, its expansion to O(ω dt²) is exact enough.
        expected = (
            x0 + v * dt * math.cos(theta0) - 0.5 * v * omega * dt**2 * math.sin(theta0),
            y0 + v * dt * math.sin(theta0) + 0.5 * v * omega * dt**2 * math.cos(theta0),
            theta0 + omega * dt,
        )
        assert step((x0, y0, theta0), v, omega, dt) == pytest.approx(expected, abs=1e-11)


@pytest.mark.parametrize(
    "field, value",
    [("track", 0.0), ("wheel_radius", -0.03), ("wheel_speed_max", float("nan")), ("wheel_accel_max", 0.0),
     ("track", "wide")],
)
def test_bad_robot_is_a_user_error(field, value):
    with pytest.raises(HhiError):
        DiffDriveRobot(**{field: value})
