"""The walking paths, built from straight and circular segments: the protocol's four and any others.

A path is a list of segments, in configuration (``cohort.paths``, ``dataset.json``) form
``[line, length_m]`` or ``[arc, radius_m, angle_deg]``, the angle signed: **positive turns left**
(counter-clockwise seen from above, towards +Y), negative right. :func:`parse_paths` checks such
a mapping and gives the integration form (angles in radians) that :func:`sample_path` takes.

Every path starts at the origin heading along +X. The study's four (:data:`STUDY_PATHS`, the
default) stay within 90° of that heading and end at least 6.5 m down the walking axis, so the
study's 2.5–6 m window always lies inside them. Other paths may turn any amount (U-turns,
loops); they need only be long enough along their arc for the window (:data:`MIN_LENGTH_M`) —
how the window is cut on a walk that turns back is ``robot/labelling.py``'s (docs/simulator.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hhi_ml.errors import HhiError

Segment = tuple

# Where the turns sit relative to the 2.5–6 m window is calibrated (issue 12): the study's labels
# average ω 0.15–0.16 rad/s in the window, so its paths must have turned left there on balance
# (net +0.12, +0.44, +1.15 and +0.47 rad over the window below, ≈ 0.15 rad/s at walking speed;
# the earlier layout's −0.25, −0.20, +0.70, +0.36 rad averaged 0.06 rad/s). Every path still
# runs straight for its first 1.6 m (the importers fit a trial's direction there) and its last
# 1.5 m (the pair stops walking straight, not turning). The order is the cohort's: each block
# shuffles this list, so reordering it would change the default cohort.
STUDY_PATHS: dict[str, list[list]] = {
    # a gentle S: left then right, the right turn ending just past the window
    "s_curve": [["line", 2.7], ["arc", 2.0, 45], ["line", 1.0], ["arc", 2.0, -45], ["line", 1.5]],
    # a bend to the left, partly undone: the walk ends 25° left of where it began
    "left_bend": [["line", 2.6], ["arc", 1.5, 60], ["arc", 1.5, -35], ["line", 2.9]],
    # right, then a sharper left, then right: a zig-zag
    "zigzag": [["line", 1.6], ["arc", 1.2, -40], ["line", 0.8], ["arc", 1.2, 80], ["line", 1.6],
               ["arc", 1.2, -40], ["line", 1.5]],
    # a long right turn to 70° off the start heading and back
    "right_sweep": [["line", 1.6], ["arc", 2.0, -70], ["arc", 2.0, 70], ["line", 1.9]],
}

# A path must be at least this long along its arc: the study's window ends at 6 m and the pair
# needs about half a metre to stop (the study's four end 6.5 m or more down the walking axis).
MIN_LENGTH_M = 6.5


def parse_paths(spec: Mapping | None, where: str = "cohort.paths") -> dict[str, list[Segment]]:
    """name → segments (angles in radians) from the configuration form; ``None``: the study's four.

    A bad entry is one line naming its key: an unknown segment kind, a length or radius that is
    not a positive number of metres, a zero or non-finite angle, a path shorter than
    :data:`MIN_LENGTH_M`.
    """
    if spec is None:
        spec = STUDY_PATHS
    if not isinstance(spec, Mapping) or not spec:
        raise HhiError(f"{where}: expected a mapping of path name → segments "
                       f"([line, length_m] or [arc, radius_m, angle_deg]), got {spec!r}")
    paths = {}
    for name, segments in spec.items():
        key = f"{where}.{name}"
        if not isinstance(name, str) or not name.strip():
            raise HhiError(f"{where}: path name {name!r} is not a non-empty string")
        if isinstance(segments, (str, bytes)) or not hasattr(segments, "__len__") or not len(segments):
            raise HhiError(f"{key}: expected a non-empty list of segments, got {segments!r}")
        paths[name] = [_segment(seg, f"{key}[{i}]") for i, seg in enumerate(segments)]
        length = sum(_length(seg) for seg in paths[name])
        if length < MIN_LENGTH_M:
            raise HhiError(f"{key}: {length:.2f} m long, expected at least {MIN_LENGTH_M:g} m "
                           f"(the study's 2.5–6 m window and a stop)")
    return paths


def _segment(seg, key: str) -> Segment:
    """One segment in integration form: ("line", length) or ("arc", radius, angle_rad)."""
    if isinstance(seg, (str, bytes)) or not hasattr(seg, "__len__") or not len(seg):
        raise HhiError(f"{key}: expected [line, length_m] or [arc, radius_m, angle_deg], got {seg!r}")
    kind, values = seg[0], list(seg[1:])
    arity = {"line": 1, "arc": 2}
    if kind not in arity:
        raise HhiError(f"{key}: unknown segment kind {kind!r}, expected line or arc")
    if len(values) != arity[kind]:
        form = "[line, length_m]" if kind == "line" else "[arc, radius_m, angle_deg]"
        raise HhiError(f"{key}: {list(seg)!r}, expected {form}")
    numbers = []
    for value in values:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise HhiError(f"{key}: {list(seg)!r}, expected finite numbers")
        numbers.append(float(value))
    if numbers[0] <= 0:
        what = "length" if kind == "line" else "radius"
        raise HhiError(f"{key}: {what} {numbers[0]:g}, expected a positive number of metres")
    if kind == "line":
        return ("line", numbers[0])
    if numbers[1] == 0:
        raise HhiError(f"{key}: angle 0, expected a turn in degrees (positive left, negative right)")
    return ("arc", numbers[0], math.radians(numbers[1]))


def _length(seg: Segment) -> float:
    return seg[1] if seg[0] == "line" else seg[1] * abs(seg[2])


PATHS: dict[str, list[Segment]] = parse_paths(STUDY_PATHS)


@dataclass(frozen=True)
class SampledPath:
    """A path sampled densely by arc length: positions, heading and curvature per station."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Interpolated (x, y, heading, curvature) at arc lengths ``s`` (clipped to the path)."""
        s = np.clip(s, 0.0, self.length)
        return (np.interp(s, self.s, self.x), np.interp(s, self.s, self.y),
                np.interp(s, self.s, self.heading), np.interp(s, self.s, self.curvature))


def sample_path(segments: list[Segment], ds: float = 0.005) -> SampledPath:
    """Integrate the segments exactly (arcs in closed form) at stations every ``ds`` metres."""
    xs, ys, hs, ks, ss = [0.0], [0.0], [0.0], [0.0], [0.0]
    for seg in segments:
        kind = seg[0]
        if kind == "line":
            length, kappa = float(seg[1]), 0.0
        elif kind == "arc":
            radius, angle = float(seg[1]), float(seg[2])
            length, kappa = radius * abs(angle), math.copysign(1.0 / radius, angle)
        else:
            raise ValueError(f"unknown segment kind {kind!r}")
        n = max(1, int(round(length / ds)))
        x0, y0, h0, s0 = xs[-1], ys[-1], hs[-1], ss[-1]
        for i in range(1, n + 1):
            d = length * i / n
            h = h0 + kappa * d
            if kappa == 0.0:
                x, y = x0 + d * math.cos(h0), y0 + d * math.sin(h0)
            else:
                x = x0 + (math.sin(h) - math.sin(h0)) / kappa
                y = y0 - (math.cos(h) - math.cos(h0)) / kappa
            xs.append(x), ys.append(y), hs.append(h), ks.append(kappa), ss.append(s0 + d)
    return SampledPath(np.array(ss), np.array(xs), np.array(ys), np.array(hs), np.array(ks))


SAMPLED = {name: sample_path(segs) for name, segs in PATHS.items()}


def sampled_paths(spec: Mapping | None, where: str = "cohort.paths") -> dict[str, SampledPath]:
    """name → :class:`SampledPath` of a configuration mapping (``None``: the study's four, sampled once)."""
    if spec is None:
        return dict(SAMPLED)
    return {name: sample_path(segs) for name, segs in parse_paths(spec, where).items()}


def dataset_paths(provenance: Mapping) -> dict[str, SampledPath]:
    """The paths a simulated dataset's trials walk: ``provenance.paths`` of its dataset.json when
    the cohort was given its own (``cohort.paths``), else the study's four."""
    return sampled_paths(provenance.get("paths"), "dataset.json provenance.paths")
