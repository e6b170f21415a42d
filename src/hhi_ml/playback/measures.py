r"""How much a robot's path resembles a human's, and how well a follower follows: pure numpy.

Resemblance (robot path p against the human handle path q, both sampled in time):

- **curvature_corr** — each path is resampled at ``arc_points`` stations of its *own* arc-length
  fraction, its direction of travel unwrapped, smoothed (Gaussian, σ = ``smooth_m``, which
  removes the gait's sway) and differentiated, κ = dθ/ds; the Pearson r of the two profiles.
  The first and last ``trim_m`` of each path are left out: while a walker starts and stops its
  direction of travel is noise. A constant heading drift shifts κ by a
  constant and a path that is shorter or longer stretches it: neither changes r.
- **heading_agreement** — both paths cut into the same number of segments (one per
  ``segment_m`` of the human path, by arc fraction); each segment's heading change is *left*,
  *right* or *straight* (|Δθ| < ``straight_deg``); the share of segments where they agree —
  "as the human turns right, the robot does the same".
- **speed_dtw** — dynamic time warping distance of the two speed profiles (``dtaidistance``,
  Sakoe–Chiba band ``dtw_window_s``), divided by √n: an RMS speed difference [m/s] after the
  best monotone re-timing, so a robot that is late is not punished for being late.

Beside them the measures that do punish drift: ``endpoint_error_m`` (final positions) and
``path_rmse_m`` (distance at equal times over their common duration).

Following (closed loop): ``lateral_mean_m``/``lateral_max_m`` (distance from the leader's
path), ``rms_force_n``/``peak_force_n`` (planar handle force), ``jerk_rms`` (RMS d²v/dt² of the
follower's commanded speed), ``oscillation`` (share of the commanded turn rate's variance above
``oscillation_hz``; NaN on runs shorter than two periods of it) and ``lag_ms`` (the follower's
speed changes behind the leader's, by cross-correlation; NaN on runs shorter than 2 ``max_lag_s``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class MeasureOptions:
    arc_points: int = 200
    smooth_m: float = 0.5
    segment_m: float = 1.0
    straight_deg: float = 10.0
    dtw_window_s: float = 1.0
    oscillation_hz: float = 0.5
    max_lag_s: float = 1.5
    min_length_m: float = 0.05  # a path shorter than this has no shape to compare
    trim_m: float = 0.3  # left out at both ends: starting and stopping, the direction of travel is noise


def arc_length(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))))


def _resampled(x, y, points: int, trim: float = 0.0):
    """(s, x, y) at ``points`` stations equally spaced in arc length, leaving out ``trim`` metres
    at either end (None if what is left is too short to have a shape)."""
    s = arc_length(x, y)
    keep = np.concatenate(([True], np.diff(s) > 1e-9))  # stations must increase strictly
    s, x, y = s[keep], x[keep], y[keep]
    trim = min(trim, 0.25 * s[-1]) if s.size else 0.0
    if s.size < 3 or s[-1] - 2 * trim <= 0:
        return None
    grid = np.linspace(trim, s[-1] - trim, points)
    return grid, np.interp(grid, s, x), np.interp(grid, s, y)


def smoothed_heading(x, y, points: int, opts: MeasureOptions = MeasureOptions()):
    """(station spacing, direction of travel) at ``points`` stations of arc fraction, smoothed by
    a Gaussian of σ = ``smooth_m`` along the path — which removes the gait's sway (a wavelength
    of 0.6–1.4 m at walking speed) but keeps the path's turns (radii 1.2–2 m, metres long)."""
    from scipy.ndimage import gaussian_filter1d

    r = _resampled(np.asarray(x, float), np.asarray(y, float), points, opts.trim_m)
    if r is None or r[0][-1] - r[0][0] < opts.min_length_m:
        return None
    s, xs, ys = r
    ds = s[1] - s[0]
    heading = np.unwrap(np.arctan2(np.gradient(ys), np.gradient(xs)))
    return ds, gaussian_filter1d(heading, max(opts.smooth_m / ds, 1e-9), mode="nearest")


def curvature_profile(x, y, opts: MeasureOptions = MeasureOptions()) -> np.ndarray | None:
    """κ(s) = dθ/ds [1/m] of the smoothed heading at ``arc_points`` stations of arc fraction."""
    h = smoothed_heading(x, y, opts.arc_points, opts)
    return None if h is None else np.gradient(h[1], h[0])


def curvature_corr(robot_xy, human_xy, opts: MeasureOptions = MeasureOptions()) -> float:
    a, b = curvature_profile(*robot_xy, opts=opts), curvature_profile(*human_xy, opts=opts)
    if a is None or b is None or np.std(a) < 1e-12 or np.std(b) < 1e-12:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def segment_turns(x, y, segments: int, opts: MeasureOptions = MeasureOptions()) -> np.ndarray | None:
    """Heading change [rad] of the smoothed heading over each of ``segments`` equal arc-fraction segments."""
    h = smoothed_heading(x, y, max(opts.arc_points, 20 * segments + 1), opts)
    if h is None:
        return None
    edges = np.linspace(0, h[1].size - 1, segments + 1).round().astype(int)
    return np.diff(h[1][edges])


def heading_agreement(robot_xy, human_xy, opts: MeasureOptions = MeasureOptions()) -> float:
    length = arc_length(*(np.asarray(a, float) for a in human_xy))[-1]
    segments = max(1, int(round(length / opts.segment_m)))
    a, b = segment_turns(*robot_xy, segments, opts), segment_turns(*human_xy, segments, opts)
    if a is None or b is None:
        return float("nan")
    tol = np.radians(opts.straight_deg)
    classes = [np.where(t > tol, 1, np.where(t < -tol, -1, 0)) for t in (a, b)]
    return float(np.mean(classes[0] == classes[1]))


def speed_dtw(robot_speed, human_speed, rate_hz: float, opts: MeasureOptions = MeasureOptions()) -> float:
    from dtaidistance import dtw

    a, b = (np.ascontiguousarray(np.asarray(s, dtype=np.double)) for s in (robot_speed, human_speed))
    # the band is widened by the length difference inside dtaidistance, so both ends can meet
    distance = dtw.distance(a, b, window=max(1, int(round(opts.dtw_window_s * rate_hz))), use_c=True)
    return float(distance / np.sqrt(max(a.size, b.size)))


def path_errors(robot_xy, human_xy) -> tuple[float, float]:
    """(end-point error, RMS distance at equal times over the common duration) [m]."""
    rx, ry = (np.asarray(a, float) for a in robot_xy)
    hx, hy = (np.asarray(a, float) for a in human_xy)
    n = min(rx.size, hx.size)
    end = float(np.hypot(rx[-1] - hx[-1], ry[-1] - hy[-1]))
    return end, float(np.sqrt(np.mean((rx[:n] - hx[:n]) ** 2 + (ry[:n] - hy[:n]) ** 2)))


def resemblance(robot: dict, human: dict, rate_hz: float, opts: MeasureOptions = MeasureOptions()) -> dict:
    """All resemblance measures of a robot run against a human path (dicts of x, y, speed)."""
    r_xy, h_xy = (robot["x"], robot["y"]), (human["x"], human["y"])
    end, rmse = path_errors(r_xy, h_xy)
    return {"curvature_corr": curvature_corr(r_xy, h_xy, opts), "heading_agreement": heading_agreement(r_xy, h_xy, opts),
            "speed_dtw": speed_dtw(robot["speed"], human["speed"], rate_hz, opts),
            "endpoint_error_m": end, "path_rmse_m": rmse}


def lateral_deviation(x, y, polyline: np.ndarray) -> np.ndarray:
    """Distance [m] of each (x, y) from the nearest point of a densely sampled path (M, 2)."""
    points = np.column_stack([np.asarray(x, float), np.asarray(y, float)])
    polyline = np.asarray(polyline, float)
    out = np.empty(len(points))
    finite = np.isfinite(points).all(axis=1)
    if finite.any():
        # a k-d tree, not all n × M distances: a study measures thousands of closed-loop runs of
        # thousands of samples against paths of thousands of points (the same nearest point, exactly)
        out[finite] = cKDTree(polyline).query(points[finite])[0]
    # the tree refuses the others: a lost (NaN) sample has no distance, a runaway (infinite) one is infinitely far
    out[~finite] = np.where(np.isnan(points[~finite]).any(axis=1), np.nan, np.inf)
    return out


def jerk_rms(speed, rate_hz: float) -> float:
    v = np.asarray(speed, float)
    if v.size < 3:
        return float("nan")
    return float(np.sqrt(np.mean((np.diff(v, 2) * rate_hz * rate_hz) ** 2)))


def oscillation(turn_rate, rate_hz: float, opts: MeasureOptions = MeasureOptions()) -> float:
    """Share of the (mean-removed) signal's power above ``oscillation_hz`` (0 smooth … 1 all wobble);
    NaN for a run shorter than two periods of ``oscillation_hz`` (no frequency below it to compare)."""
    w = np.asarray(turn_rate, float)
    if w.size < max(8, 2.0 * rate_hz / opts.oscillation_hz):
        return float("nan")
    power = np.abs(np.fft.rfft(w - w.mean())) ** 2
    freq = np.fft.rfftfreq(w.size, 1.0 / rate_hz)
    total = power[1:].sum()
    return float(power[freq > opts.oscillation_hz].sum() / total) if total > 0 else 0.0


def lag_ms(leader_speed, follower_speed, rate_hz: float, opts: MeasureOptions = MeasureOptions()) -> float:
    """Delay [ms] of the follower's speed changes behind the leader's: the lag (0 … ``max_lag_s``)
    that best correlates the two speed derivatives (each smoothed over 0.2 s, where the gait is
    averaged out) — the start, the slow-downs on curves, the drift and the stop."""
    from scipy.ndimage import uniform_filter1d

    a, b = np.asarray(leader_speed, float), np.asarray(follower_speed, float)
    n = min(a.size, b.size)
    if n < 2 * opts.max_lag_s * rate_hz:  # too short to tell a lag from the run's own length
        return float("nan")
    width = max(1, int(round(0.2 * rate_hz)))
    a, b = (np.diff(uniform_filter1d(z[:n], width, mode="nearest")) for z in (a, b))
    lags = np.arange(0, min(a.size - 10, int(opts.max_lag_s * rate_hz)) + 1)
    if lags.size == 0 or not (a.std() > 0 and b.std() > 0):
        return float("nan")
    score = [np.corrcoef(a[: a.size - k], b[k:])[0, 1] for k in lags]
    return float(lags[int(np.nanargmax(score))] * 1000.0 / rate_hz)


def following(run: dict, leader: dict, polyline: np.ndarray, rate_hz: float,
              opts: MeasureOptions = MeasureOptions()) -> dict:
    """Closed-loop measures of one follower run (x, y, force (n, 2), v_cmd, omega_cmd)."""
    lateral = lateral_deviation(run["x"], run["y"], polyline)
    force = np.hypot(run["force"][:, 0], run["force"][:, 1])
    return {"lateral_mean_m": float(lateral.mean()), "lateral_max_m": float(lateral.max()),
            "rms_force_n": float(np.sqrt(np.mean(force ** 2))), "peak_force_n": float(force.max()),
            "jerk_rms": jerk_rms(run["v_cmd"], rate_hz), "oscillation": oscillation(run["omega_cmd"], rate_hz, opts),
            "lag_ms": lag_ms(leader["v"], run["v_cmd"], rate_hz, opts)}
