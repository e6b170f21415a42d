import math

import numpy as np
import pytest

from hhi_ml.dataset import schema
from hhi_ml.errors import HhiError
from hhi_ml.robot import (
    DiffDriveRobot,
    Gains,
    get_controller,
    label_trial,
    reference_from_path,
    track_reference,
    tracking_errors,
    twist_to_wheels,
)


def line(speed, rate, seconds, heading=0.0, x0=0.0):
    t = np.arange(0.0, seconds, 1.0 / rate)
    return t, x0 + speed * t * math.cos(heading), speed * t * math.sin(heading)


def circle(radius, speed, laps, rate, clockwise=False):
    t = np.arange(0.0, laps * 2 * math.pi * radius / speed, 1.0 / rate)
    phase = speed / radius * t
    sign = -1.0 if clockwise else 1.0
    return t, radius * np.sin(phase), sign * radius * (1 - np.cos(phase))


def steady(a, rate, start=1.0, end=0.5):
    """After the transient, before the one-sided smoothing at the end of the trial."""
    return a[int(start * rate) : -int(end * rate)]


def test_labels_follow_the_schema():
    t, x, y = line(1.0, 100, 3)
    labels, mse = label_trial(t, x, y)
    assert tuple(labels) == schema.LABELS
    for key, values in labels.items():
        assert values.shape == t.shape, key
        assert values.dtype == (bool if key == "window" else float), key
    assert isinstance(mse, float)


@pytest.mark.parametrize("controller", ["kanayama", "fierro_lewis"])
def test_straight_line(controller):
    t, x, y = line(1.2, 100, 5, heading=math.radians(-40))
    labels, mse = label_trial(t, x, y, controller=controller)
    np.testing.assert_allclose(steady(labels["v"], 100, 0.2), 1.2, atol=1e-6)
    np.testing.assert_allclose(steady(labels["omega"], 100, 0.2), 0.0, atol=1e-6)
    np.testing.assert_allclose(labels["robot_theta"], math.radians(-40), atol=1e-6)
    assert (labels["robot_X"][0], labels["robot_Y"][0]) == pytest.approx((x[0], y[0]), abs=1e-12)
    np.testing.assert_allclose(labels["wheel_left"], labels["wheel_right"], atol=1e-4)
    assert mse < 1e-10


@pytest.mark.parametrize("controller", ["kanayama", "fierro_lewis"])
@pytest.mark.parametrize("pose0", [(0.0, 0.3, 0.0), (-0.4, -0.2, 0.8), (0.3, 0.0, -1.2)])
def test_robot_starting_off_the_path_converges(controller, pose0):
    # Linearised, e2 decays like exp(−k3 v_r t / 2) = exp(−t/2) at the study's gains: 16 s is plenty.
    t, x, y = line(1.0, 100, 16)
    ref = reference_from_path(t, x, y)
    out = track_reference(t, ref, controller=controller, pose0=pose0)
    error = np.hypot(ref["x_r"] - out["robot_X"], ref["y_r"] - out["robot_Y"])
    assert error[0] > 0.2
    assert error[-100:].max() < 1e-3
    assert np.abs(out["robot_theta"][-100:]).max() < 1e-3
    np.testing.assert_allclose(out["v"][-100:-50], 1.0, atol=1e-3)
    np.testing.assert_allclose(out["omega"][-100:-50], 0.0, atol=1e-3)


@pytest.mark.parametrize("controller", ["kanayama", "fierro_lewis"])
@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_three_laps(controller, clockwise):
    radius, speed, rate = 1.0, 1.4, 100
    t, x, y = circle(radius, speed, 3, rate, clockwise)
    labels, mse = label_trial(t, x, y, controller=controller)
    sign = -1.0 if clockwise else 1.0
    omega = steady(labels["omega"], rate)
    np.testing.assert_allclose(omega, sign * speed / radius, rtol=1e-3)
    np.testing.assert_allclose(steady(labels["v"], rate), speed, rtol=1e-3)
    # The heading crosses ±π six times: no spike in ω, no jump in the robot's heading.
    assert np.abs(np.diff(omega)).max() < 1e-3
    assert np.abs(np.diff(labels["robot_theta"])).max() < 1.1 * speed / radius / rate
    assert abs(labels["robot_theta"][-1]) > 6 * math.pi - 0.1
    assert mse < 1e-6


@pytest.mark.parametrize("controller", ["kanayama", "fierro_lewis"])
def test_sample_rate_independence(controller):
    steady_values = {}
    for rate in (100, 120):
        t, x, y = circle(0.8, 1.1, 2, rate)
        labels, mse = label_trial(t, x, y, controller=controller)
        steady_values[rate] = [np.mean(steady(labels[k], rate)) for k in ("v", "omega")]
        assert mse < 1e-6
    np.testing.assert_allclose(steady_values[100], steady_values[120], rtol=1e-4)
    np.testing.assert_allclose(steady_values[120], [1.1, 1.1 / 0.8], rtol=1e-3)


def test_window_flags_on_a_straight_line():
    t, x, y = line(1.0, 100, 8, x0=0.7)
    labels, _ = label_trial(t, x, y)
    along = x - x[0]
    np.testing.assert_array_equal(labels["window"], (along >= 2.5) & (along <= 6.0))
    assert labels["window"].sum() == pytest.approx(350, abs=2)
    np.testing.assert_allclose(labels["s"], along, atol=1e-9)


def test_window_by_arc_differs_from_axis_on_a_diagonal():
    heading = math.radians(60)  # x advances at cos 60° = half the walking speed
    t, x, y = line(1.0, 100, 14, heading=heading)
    by_axis, _ = label_trial(t, x, y, window=(2.0, 3.0), window_by="axis")
    by_arc, _ = label_trial(t, x, y, window=(2.0, 3.0), window_by="arc")
    np.testing.assert_array_equal(by_axis["window"], (x >= 2.0) & (x <= 3.0))
    np.testing.assert_array_equal(by_arc["window"], (by_arc["s"] >= 2.0) & (by_arc["s"] <= 3.0))
    assert t[by_axis["window"]][0] == pytest.approx(4.0, abs=0.011)
    assert t[by_arc["window"]][0] == pytest.approx(2.0, abs=0.011)


@pytest.mark.parametrize("controller", ["kanayama", "fierro_lewis"])
def test_labels_are_the_saturated_controller_commands(controller):
    robot = DiffDriveRobot(wheel_speed_max=40.0)  # r ω_max = 1.2 m/s, less than the path needs
    t, x, y = circle(0.5, 1.5, 2, 100)
    ref = reference_from_path(t, x, y)
    labels, mse = label_trial(t, x, y, robot=robot, controller=controller)
    law = get_controller(controller)
    commands = np.array([
        law(tracking_errors(pose, ref_pose), vr, wr, Gains())
        for pose, ref_pose, vr, wr in zip(
            zip(labels["robot_X"], labels["robot_Y"], labels["robot_theta"]),
            zip(ref["x_r"], ref["y_r"], ref["theta_r"]), ref["v_r"], ref["omega_r"])
    ])
    peak = np.abs(np.stack(twist_to_wheels(commands[:, 0], commands[:, 1], robot))).max(axis=0)
    scale = np.minimum(1.0, 40.0 / peak)
    assert (scale < 0.9).mean() > 0.5  # mostly saturated
    # Each label is the controller's command at the recorded pose, scaled to the wheel limit.
    np.testing.assert_allclose(labels["v"], scale * commands[:, 0], atol=1e-9)
    np.testing.assert_allclose(labels["omega"], scale * commands[:, 1], atol=1e-9)
    wheels = np.abs(np.stack([labels["wheel_left"], labels["wheel_right"]]))
    assert wheels.max() <= 40.0 + 1e-9
    assert mse > 1e-2  # the robot falls behind


def test_wheel_acceleration_limit():
    robot = DiffDriveRobot(wheel_accel_max=200.0)
    rate = 100
    t, x, y = circle(1.0, 1.0, 1, rate)
    labels, _ = label_trial(t, x, y, robot=robot)
    for side in ("wheel_left", "wheel_right"):
        wheel = np.concatenate(([0.0], labels[side]))  # from rest
        assert np.abs(np.diff(wheel)).max() <= 200.0 / rate + 1e-9
    assert labels["v"][0] < 0.1  # it cannot jump to walking speed
    np.testing.assert_allclose(steady(labels["v"], rate, 3.0), 1.0, rtol=1e-2)  # but catches up


@pytest.mark.parametrize(
    "kwargs",
    [{"controller": "pid"}, {"window": (6.0, 2.5)}, {"window": (1.0,)}, {"window_by": "time"},
     {"smoothing_s": -0.1}],
)
def test_bad_options_are_user_errors(kwargs):
    t, x, y = line(1.0, 100, 2)
    with pytest.raises(HhiError):
        label_trial(t, x, y, **kwargs)


def test_bad_paths_are_user_errors():
    t, x, y = line(1.0, 100, 2)
    x[7] = np.nan
    with pytest.raises(HhiError):
        label_trial(t, x, y)
    t2 = t.copy()
    t2[30] = t2[10]
    with pytest.raises(HhiError):
        label_trial(t2, x, y)
