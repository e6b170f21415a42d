"""The handle's per-sample arithmetic, written out for speed, gives numpy's own numbers."""

import numpy as np

from hhi_ml.sim.sensor import WrenchSensor
from hhi_ml.sim.walker import _cross, handle_frame


def test_cross_is_numpys_cross_to_the_bit():
    rng = np.random.default_rng(0)
    for n in (1, 7, 5000):
        a, b = rng.normal(size=(n, 3)) * 0.05, rng.normal(size=(n, 3)) * 80.0
        assert np.array_equal(_cross(a, b), np.cross(a, b))


def test_handle_frame_is_the_projection_on_the_heading_and_its_normal():
    rng = np.random.default_rng(1)
    f, th = rng.normal(size=(5000, 2)) * 40.0, rng.uniform(-7.0, 7.0, 5000)
    fwd, lat = handle_frame(f, th)
    t = np.stack([np.cos(th), np.sin(th)], axis=1)
    n = np.stack([-np.sin(th), np.cos(th)], axis=1)
    assert np.array_equal(fwd, np.einsum("ij,ij->i", f, t)) and np.array_equal(lat, np.einsum("ij,ij->i", f, n))
    assert handle_frame(np.array([[3.0, 4.0]]), np.array([np.pi / 2]))[0] == np.array([4.0])  # closed form


def test_the_sensor_quantises_and_clips_per_channel():
    sensor = WrenchSensor(force_noise=0.0, torque_noise=0.0)
    raw = np.array([[0.03, 0.04, 700.0, 1 / 752.0 * 2.4, 0.0, -12.0]])
    measured, clipped = sensor.measure(raw, np.zeros(6), np.random.default_rng(0))
    assert clipped == 1
    assert np.allclose(measured, [[0.0, 0.0625, 580.0, 2 / 752.0, 0.0, -10.0]])
