"""Resemblance and following measures against paths whose answer is known."""

import numpy as np
import pytest

from hhi_ml.playback import measures as M
from hhi_ml.sim.paths import SAMPLED

RATE = 100.0


def walk(path="s_curve", speed=1.2, heading_drift=0.0, sway=0.0, scale=1.0):
    """A path walked at constant speed, optionally with a heading drift [rad/m], a gait sway [m]
    and a length scale, sampled at RATE."""
    p = SAMPLED[path]
    s = np.arange(0.0, p.length * scale, speed / RATE)
    x, y, heading, _ = p.at(s / scale)
    x, y = x * scale, y * scale
    if heading_drift:  # rotate each point about the start by a drift growing with s: a slow bias in ω
        a = heading_drift * s
        x, y = np.cos(a) * x - np.sin(a) * y, np.sin(a) * x + np.cos(a) * y
    if sway:
        x, y = x - sway * np.sin(heading) * np.sin(2 * np.pi * s / 1.3), y + sway * np.cos(heading) * np.sin(2 * np.pi * s / 1.3)
    return x, y


def test_curvature_correlation_ignores_drift_scale_and_sway_but_not_mirroring():
    human = walk()
    assert M.curvature_corr(human, human) == pytest.approx(1.0)
    assert M.curvature_corr(walk(heading_drift=0.01), human) > 0.95  # slow heading drift
    assert M.curvature_corr(walk(scale=0.7), human) > 0.95  # a shorter walk of the same shape
    assert M.curvature_corr(walk(sway=0.03), human) > 0.9  # the gait's sway is smoothed out
    mirrored = (human[0], -human[1])
    assert M.curvature_corr(mirrored, human) < -0.9
    # Another shape: the right sweep turns right first. (Since the calibration of issue 12 moved
    # the zig-zag's last right turn later, its left-then-right lines up with the S's, r = 0.71.)
    other = walk("right_sweep")
    assert M.curvature_corr(other, human) < 0.5


def test_heading_agreement_counts_turns_in_the_same_direction():
    human = walk("zigzag")
    assert M.heading_agreement(human, human) == 1.0
    assert M.heading_agreement(walk("zigzag", heading_drift=0.005), human) >= 0.8
    mirrored = (human[0], -human[1])
    agreement = M.heading_agreement(mirrored, human)
    turns = M.segment_turns(*human, max(1, round(M.arc_length(*human)[-1])))
    straight = np.mean(np.abs(turns) < np.radians(10))
    assert agreement == pytest.approx(straight)  # only the straight segments still agree


def test_speed_dtw_forgives_a_late_start_rms_does_not():
    t = np.arange(0, 10, 1 / RATE)
    human = np.clip(t / 1.5, 0, 1) * 1.2
    late = np.clip((t - 0.4) / 1.5, 0, 1) * 1.2
    rms = np.sqrt(np.mean((late - human) ** 2))
    assert M.speed_dtw(late, human, RATE) < 0.2 * rms
    assert M.speed_dtw(human, human, RATE) == 0.0
    assert M.speed_dtw(human * 0.5, human, RATE) > 0.3  # too slow all along is not re-timing


def test_path_errors_and_lateral_deviation():
    x, y = walk("left_bend")
    end, rmse = M.path_errors((x, y + 0.1), (x, y))
    assert end == pytest.approx(0.1) and rmse == pytest.approx(0.1)
    poly = np.column_stack([SAMPLED["left_bend"].x, SAMPLED["left_bend"].y])
    lateral = M.lateral_deviation(x[:50], y[:50] + 0.05, poly)  # the first metre is straight along X
    assert lateral == pytest.approx(np.full(50, 0.05), abs=1e-3)


def test_jerk_oscillation_and_lag():
    t = np.arange(0, 10, 1 / RATE)
    smooth = np.clip(t / 2, 0, 1)
    assert M.jerk_rms(smooth * 0 + 1.0, RATE) == 0.0
    wobble = 0.3 * np.sin(2 * np.pi * 2.0 * t)
    assert M.oscillation(wobble, RATE) > 0.99 and M.oscillation(np.sin(2 * np.pi * 0.1 * t), RATE) < 0.05
    leader = 1.0 + 0.2 * np.sin(2 * np.pi * 0.3 * t) + np.clip(t, 0, 1)
    follower = np.concatenate([np.full(25, leader[0]), leader[:-25]])  # 250 ms behind
    assert M.lag_ms(leader, follower, RATE) == pytest.approx(250.0, abs=20.0)


def test_lateral_deviation_is_the_nearest_point_of_the_path():
    """Against every distance, brute force: off the path, on it, beyond its ends, and no samples."""
    rng = np.random.default_rng(3)
    poly = np.column_stack([SAMPLED["left_bend"].x, SAMPLED["left_bend"].y])
    pts = np.vstack([rng.uniform(poly.min(0) - 1.0, poly.max(0) + 1.0, (300, 2)), poly[::97]])
    brute = _brute(pts, poly)
    lateral = M.lateral_deviation(pts[:, 0], pts[:, 1], poly)
    assert lateral == pytest.approx(brute, abs=1e-12)
    assert np.all(lateral[300:] == 0.0)  # points of the path itself
    assert M.lateral_deviation([], [], poly).shape == (0,)
    gap = M.lateral_deviation([0.5, np.nan, 0.5], [0.05, 0.0, np.inf], poly)  # a lost sample, a runaway one
    assert gap[0] == pytest.approx(_brute(np.array([[0.5, 0.05]]), poly)[0]) and np.isnan(gap[1]) and gap[2] == np.inf


def _brute(points, poly):
    """Every point's distance to every point of the path, the smallest."""
    return np.sqrt(((points[:, None, :] - poly[None, :, :]) ** 2).sum(-1).min(1))
