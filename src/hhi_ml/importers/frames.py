"""From the capture frame to the canonical walking frame.

Capture frames: OptiTrack Motive is y-up (the floor is its X–Z plane), ROS and most other
systems are z-up (the floor is X–Y). Both are right-handed, so the y-up frame maps to a z-up
one by (x, y, z) → (x, −z, y); on that floor plane (u, w) headings are counter-clockwise about
the up axis. The handle's heading is the floor projection of one body axis of its rigid body
(``heading_axis``), plus an offset for how the rigid body was defined in the capture software:
``auto`` takes the circular mean of (walking direction − body heading) over the block's
walking samples, i.e. assumes the handle points, on average, where the pair walks.

Each trial is then rotated about its start so it walks along +X: the angle is the direction of
the principal axis of the positions within ``fit_m`` of the start (oriented start → there), and
the start is moved to the origin. Limit: a path that turns within ``fit_m`` gets the mean
direction of that stretch, not the exact initial tangent.

A second pose stream (the follower's trunk on its own topic) is read at the handle's pose times
by :func:`resample_pose`: positions linearly, orientations by slerp on the short arc, gaps
longer than the pipeline's ``gaps.max_gap_s`` left NaN.
"""

from __future__ import annotations

import numpy as np

UP_AXES = ("y", "z")


def to_floor(position: np.ndarray, up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) floor coordinates (u, w) and (n,) height from capture-frame positions (n, 3)."""
    p = np.asarray(position, dtype=float)
    if up_axis == "y":
        return np.stack([p[:, 0], -p[:, 2]], axis=1), p[:, 1]
    if up_axis == "z":
        return p[:, :2].copy(), p[:, 2]
    raise ValueError(f"up_axis {up_axis!r}: expected one of {', '.join(UP_AXES)}")


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of unit quaternions (x, y, z, w); NaN rows stay NaN."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


def body_heading(orientation: np.ndarray, up_axis: str, heading_axis: str = "x") -> np.ndarray:
    """Heading (rad, CCW about up, from the floor's u axis) of a body axis, per sample.

    ``heading_axis`` is ``x``, ``y`` or ``z``, optionally signed (``-z``).
    """
    sign = -1.0 if heading_axis.startswith("-") else 1.0
    axis = heading_axis.lstrip("+-")
    if axis not in ("x", "y", "z"):
        raise ValueError(f"heading_axis {heading_axis!r}: expected x, y or z (optionally signed)")
    e = np.zeros(3)
    e["xyz".index(axis)] = sign
    world = quaternion_matrix(orientation) @ e
    floor, _ = to_floor(world, up_axis)
    return np.arctan2(floor[:, 1], floor[:, 0])


def rotate(xy: np.ndarray, angle: float) -> np.ndarray:
    """Coordinates of ``xy`` in a frame rotated by ``angle`` (rad): R(−angle) · xy."""
    c, s = np.cos(angle), np.sin(angle)
    xy = np.asarray(xy, dtype=float)
    return np.stack([c * xy[:, 0] + s * xy[:, 1], -s * xy[:, 0] + c * xy[:, 1]], axis=1)


def initial_direction(xy: np.ndarray, fit_m: float) -> tuple[float, float]:
    """(angle rad, distance used m): the walking direction over the first ``fit_m`` of a trial."""
    xy = np.asarray(xy, dtype=float)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 2:
        return float("nan"), 0.0
    dist = np.hypot(*(xy - xy[0]).T)
    beyond = np.flatnonzero(dist >= fit_m)
    stop = int(beyond[0]) + 1 if beyond.size else len(xy)
    part = xy[:stop]
    centred = part - part.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    axis = vt[0]
    if np.dot(part[-1] - part[0], axis) < 0:
        axis = -axis
    return float(np.arctan2(axis[1], axis[0])), float(dist[:stop].max())


def wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def circular_mean(angles: np.ndarray) -> float:
    angles = np.asarray(angles, dtype=float)
    angles = angles[np.isfinite(angles)]
    if angles.size == 0:
        return float("nan")
    return float(np.arctan2(np.mean(np.sin(angles)), np.mean(np.cos(angles))))


def heading_offset(xy: np.ndarray, heading: np.ndarray, rate_hz: float, min_speed: float = 0.3) -> float:
    """Circular mean of (walking direction − body heading) where the handle moves faster than ``min_speed``."""
    xy = np.asarray(xy, dtype=float)
    velocity = np.gradient(xy, axis=0) * rate_hz
    speed = np.hypot(*velocity.T)
    moving = np.isfinite(speed) & (speed > min_speed) & np.isfinite(heading)
    if not moving.any():
        return float("nan")
    direction = np.arctan2(velocity[moving, 1], velocity[moving, 0])
    return circular_mean(wrap(direction - np.asarray(heading)[moving]))


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rotations a fraction ``u`` of the way from ``q0`` to ``q1`` (unit quaternions x y z w, (n, 4)).

    Along the short arc: q and −q are one rotation, so ``q1`` is flipped where it points away
    from ``q0`` — component-wise interpolation across such a flip passes near the zero
    quaternion and turns the body the long way round.
    """
    q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    theta = np.arccos(dot)[:, None]
    u = np.asarray(u, dtype=float).reshape(-1, 1)
    close = theta[:, 0] < 1e-6  # nearly one rotation: the chord is the arc (and sin θ would vanish)
    sin = np.where(close[:, None], 1.0, np.sin(theta))
    out = np.where(close[:, None], (1 - u) * q0 + u * q1,
                   (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / sin)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def resample_pose(t_from: np.ndarray, rows: np.ndarray, t_to: np.ndarray, max_gap: float) -> np.ndarray:
    """A pose stream (n, 7: x y z, quaternion x y z w; NaN rows where lost) read at the times ``t_to``.

    Between the recorded neighbours of each time, the position is interpolated linearly and the
    orientation by :func:`slerp`. A time whose neighbours are more than ``max_gap`` apart (a
    dropout longer than the pipeline would fill), or outside the record, is NaN: the pipeline
    then fills, splits or voids it as it does the handle's gaps, instead of a made-up turn.
    """
    t_from, t_to = np.asarray(t_from, dtype=float), np.asarray(t_to, dtype=float)
    rows = np.asarray(rows, dtype=float)
    good = np.isfinite(rows).all(axis=1) & (np.linalg.norm(np.nan_to_num(rows[:, 3:]), axis=1) > 0)
    out = np.full((t_to.size, 7), np.nan)
    t, r = t_from[good], rows[good]
    if t.size == 0:
        return out
    after = np.searchsorted(t, t_to, side="left")
    exact = (after < t.size) & (t[np.minimum(after, t.size - 1)] == t_to)
    out[exact] = r[after[exact]]
    inside = ~exact & (after > 0) & (after < t.size)
    hi = after[inside]
    lo = hi - 1
    span = t[hi] - t[lo]
    near = span <= max_gap
    lo, hi, idx = lo[near], hi[near], np.flatnonzero(inside)[near]
    u = (t_to[idx] - t[lo]) / (t[hi] - t[lo])
    out[idx, :3] = r[lo, :3] + u[:, None] * (r[hi, :3] - r[lo, :3])
    out[idx, 3:] = slerp(r[lo, 3:], r[hi, 3:], u)
    return out
