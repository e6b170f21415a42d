import math

import numpy as np

from hhi_ml.sim.paths import PATHS, SAMPLED, sample_path


def test_line_and_quarter_circle_closed_forms():
    p = sample_path([("line", 2.0), ("arc", 1.0, math.pi / 2)])
    assert math.isclose(p.length, 2.0 + math.pi / 2, rel_tol=1e-9)
    # a left quarter turn of radius 1 after 2 m ends at (3, 1) heading +90°
    np.testing.assert_allclose([p.x[-1], p.y[-1], p.heading[-1]], [3.0, 1.0, math.pi / 2], atol=1e-9)
    on_arc = p.s > 2.0 + 1e-9
    np.testing.assert_allclose(np.hypot(p.x[on_arc] - 2.0, p.y[on_arc] - 1.0), 1.0, atol=1e-9)
    np.testing.assert_allclose(p.curvature[on_arc], 1.0)


def test_full_circle_returns_to_start():
    p = sample_path([("arc", 0.5, -2 * math.pi)])
    np.testing.assert_allclose([p.x[-1], p.y[-1]], [0.0, 0.0], atol=1e-9)
    assert math.isclose(p.heading[-1], -2 * math.pi)


def test_protocol_paths_respect_the_study():
    assert len(PATHS) == 4
    for name, path in SAMPLED.items():
        assert 7.0 <= path.length <= 9.0, name
        assert np.abs(path.heading).max() <= math.pi / 2 + 1e-9, name
        assert path.x[-1] >= 6.5, name  # the 2.5–6 m window lies inside every path
        steps = np.hypot(np.diff(path.x), np.diff(path.y))
        np.testing.assert_allclose(steps, np.diff(path.s), rtol=1e-6)
