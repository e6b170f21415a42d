"""``format=wrench_pose_csv``: a wrench CSV and a pose CSV sampled together, no time column.

The wrench file's header names any subset of ``Fx Fy Fz Tx Ty Tz``; the pose file's
``x y z`` and a quaternion, either named (``qx qy qz qw``) or numbered ``q0 q1 q2 q3``; a unit
in brackets (``Fx (lbf)``, ``x [mm]``) is converted to N, N·m or m (``importers/text.py``). Row k
of both files is the same instant, at ``rate_hz`` (the KTH handover recordings: 120 Hz), so
the files must have the same number of rows and the lag between them is ``lag_s`` (0).

Quaternion order for ``q0..q3`` (``quaternion_order``): ``xyzw`` (ROS, scipy) or ``wxyz``;
``auto`` takes the component that is largest in magnitude on average as the scalar part — a
rigid body usually stays closer to the pose it was defined in than to a half turn from it. The
norm of every row is checked (a row of zeros is an occluded frame), and sign flips between
neighbouring rows (q and −q, the same rotation) are counted in the report. The KTH sample:
q3 ≈ −1 throughout, so it is read as x, y, z, w — a baton held near its defined pose. Either
reading differs mainly by a constant heading, which the pipeline's heading offset absorbs.

``up_axis``: ``y``, ``z`` or ``auto`` (of y and z, the axis along which the position varies
least: a hand carried at a fairly constant height).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.importers.base import WRENCH_CHANNELS, RawBlock
from hhi_ml.importers.text import parse_text

WRENCH_NAMES = {c.lower(): c for c in WRENCH_CHANNELS}
POSE_NAMES = {"x": "x", "y": "y", "z": "z", "q0": "q0", "q1": "q1", "q2": "q2", "q3": "q3",
              "qx": "qx", "qy": "qy", "qz": "qz", "qw": "qw"}
NORM_TOLERANCE = 0.05


def _paths(input: Path, options: Mapping[str, Any]) -> tuple[Path, Path]:
    wrench_name, pose_name = str(options.get("wrench_file")), str(options.get("pose_file"))
    if input.is_dir():
        wrench, pose = input / wrench_name, input / pose_name
    elif input.is_file():
        wrench, pose = input, input.parent / pose_name
    else:
        raise HhiError(f"{input}: no such file or folder (input=)")
    for path, key in ((wrench, "importer.wrench_file"), (pose, "importer.pose_file")):
        if not path.is_file():
            raise HhiError(f"{path}: no such file ({key}={path.name!r}); expected the recording's "
                           f"{'wrench' if path is wrench else 'pose'} CSV")
    return wrench, pose


def quaternions(table, order: str, where: str, notes: list[str]) -> np.ndarray:
    """(n, 4) unit quaternions (x, y, z, w); NaN rows for occluded frames."""
    cols = table.columns
    if all(k in cols for k in ("qx", "qy", "qz", "qw")):
        q = np.column_stack([cols["qx"], cols["qy"], cols["qz"], cols["qw"]])
        notes.append("quaternion columns named qx qy qz qw")
    elif all(k in cols for k in ("q0", "q1", "q2", "q3")):
        raw = np.column_stack([cols["q0"], cols["q1"], cols["q2"], cols["q3"]])
        if order == "auto":
            mean = np.nanmean(np.abs(raw), axis=0)
            order = "wxyz" if mean[0] > mean[3] else "xyzw"
            notes.append(f"quaternion order q0..q3 = {order} (auto: mean |q0..q3| = "
                         f"{', '.join(f'{m:.3f}' for m in mean)}; the largest is the scalar part)")
        else:
            notes.append(f"quaternion order q0..q3 = {order} (importer.quaternion_order)")
        if order not in ("xyzw", "wxyz"):
            raise HhiError(f"importer.quaternion_order={order!r}: expected auto, xyzw or wxyz")
        q = raw if order == "xyzw" else raw[:, [1, 2, 3, 0]]
    else:
        raise HhiError(f"{where}: line 1: no quaternion columns; expected q0 q1 q2 q3 or qx qy qz qw")
    norm = np.linalg.norm(q, axis=1)
    occluded = ~np.isfinite(norm) | (norm == 0)
    bad = ~occluded & (np.abs(norm - 1) > NORM_TOLERANCE)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise HhiError(f"{where}: line {table.lines[k]}: quaternion norm {norm[k]:.3f}; expected unit quaternions")
    q = np.where(occluded[:, None], np.nan, q / np.where(occluded, 1.0, norm)[:, None])
    good = np.flatnonzero(~occluded)
    flips = int(np.sum(np.sum(q[good[1:]] * q[good[:-1]], axis=1) < 0)) if good.size > 1 else 0
    notes.append(f"quaternion sign flips between rows: {flips}" + (" (q and −q: the same rotation)" if flips else ""))
    if occluded.any():
        notes.append(f"{int(occluded.sum())} occluded pose rows")
    return q


class WrenchPoseCsvReader:
    def read(self, input: Path, options: Mapping[str, Any]) -> list[RawBlock]:
        wrench_path, pose_path = _paths(Path(input), options)
        notes: list[str] = []
        wt = parse_text(wrench_path, WRENCH_NAMES, required=(), at_least_one_of=WRENCH_CHANNELS,
                        expected="a header row naming some of Fx Fy Fz Tx Ty Tz, comma-separated")
        pt = parse_text(pose_path, POSE_NAMES, required=("x", "y", "z"), may_be_empty=tuple(POSE_NAMES),
                        expected="a header row x, y, z, q0, q1, q2, q3 (or qx qy qz qw), comma-separated")
        if len(pt) != len(wt):
            short, longer = (pose_path, wrench_path) if len(pt) < len(wt) else (wrench_path, pose_path)
            raise HhiError(f"{short}: {min(len(pt), len(wt))} data rows, {longer.name} has {max(len(pt), len(wt))}; "
                           "expected one pose row per wrench row (the files share one clock at importer.rate_hz)")
        channels = tuple(c for c in WRENCH_CHANNELS if c in wt.columns)
        lacking = [c for c in WRENCH_CHANNELS if c not in channels]
        if lacking:
            notes.append(f"the wrench file has no {', '.join(lacking)}: recorded as missing channels")
        if wt.ignored or pt.ignored:
            notes.append("columns not used: " + ", ".join(wt.ignored + pt.ignored))
        for table, path in ((wt, wrench_path), (pt, pose_path)):
            if table.converted:  # the header's units, so a report shows what "Fx (lbf)" became
                notes.append(f"{path.name}: converted to SI: "
                             + ", ".join(f"{c} from {u}" for c, u in table.converted.items()))
        wrench = np.full((len(wt), 6), np.nan)
        for c in channels:
            wrench[:, WRENCH_CHANNELS.index(c)] = wt.columns[c]
        orientation = quaternions(pt, str(options.get("quaternion_order", "auto")), str(pose_path), notes)
        position = np.column_stack([pt.columns["x"], pt.columns["y"], pt.columns["z"]])
        position[~np.isfinite(orientation).all(axis=1)] = np.nan
        up = str(options.get("up_axis", "auto"))
        if up == "auto":
            spread = np.nanstd(position, axis=0)
            up = "y" if spread[1] < spread[2] else "z"
            notes.append(f"up axis {up} (auto: position std x {spread[0]:.3f}, y {spread[1]:.3f}, z {spread[2]:.3f} m)")
        elif up not in ("y", "z"):
            raise HhiError(f"importer.up_axis={up!r}: expected auto, y or z")
        rate = options.get("rate_hz")
        try:
            rate = float(rate)
            assert rate > 0
        except (TypeError, ValueError, AssertionError):
            raise HhiError(f"importer.rate_hz={rate!r}: expected the recording's sample rate in Hz") from None
        bias = options.get("bias", "none")
        if not isinstance(bias, str):
            bias = np.asarray(list(bias), dtype=float)
            if bias.shape != (6,):
                raise HhiError(f"importer.bias: expected auto, none or six numbers (Fx..Tz), got {bias.size}")
        lag = options.get("lag_s", 0.0)
        return [RawBlock(participant=options.get("participant"), block=int(options.get("block", 1)),
                         source=[wrench_path.name, pose_path.name], wrench_time=None, wrench=wrench,
                         channels=channels, pose_time=None, position=position, orientation=orientation, up_axis=up,
                         wrench_rate_hz=rate, pose_rate_hz=rate, bias=bias,
                         lag_s=None if lag is None else float(lag), notes=notes,
                         wrench_lines=wt.lines, pose_lines=pt.lines)]


READER = WrenchPoseCsvReader()
