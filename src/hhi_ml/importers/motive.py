r"""OptiTrack Motive CSV exports of rigid bodies (importers/motive_daq.py pairs them with DAQ logs).

A Motive export (format 1.2x, Motive 2 and 3) starts with one key/value line::

    Format Version,1.23,Take Name,P03_block2,…,Capture Frame Rate,100.000000,
    Export Frame Rate,100.000000,…,Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global

then a blank line and header rows found by their labels (second cell), not their positions::

    ,Type,Rigid Body,Rigid Body,…            asset type of each column
    ,Name,handle,handle,…                    asset name
    ,ID,1,1,…                                asset id
    ,Parent,…                                (Motive 3 only)
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,

and one line per frame; an occluded frame has empty cells. Rotation is a quaternion (X Y Z W)
or Euler angles in degrees (Rotation Type XYZ or another order, read as intrinsic rotations in
that order); lengths are in the stated Length Units (converted to m). Motive is y-up: the floor
is the X–Z plane.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.importers.text import split_unit, unit_factor
from hhi_ml.importers.timebase import check_stamps

LENGTH_UNITS = {"meters": 1.0, "meter": 1.0, "m": 1.0, "centimeters": 0.01, "centimeter": 0.01, "cm": 0.01,
                "millimeters": 0.001, "millimeter": 0.001, "mm": 0.001}
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
HEADER_LABELS = ("Type", "Name", "ID", "Parent")


@dataclass(frozen=True)
class RigidBodyTrack:
    name: str
    position: np.ndarray            # (m, 3) m, NaN where occluded
    orientation: np.ndarray         # (m, 4) quaternion x y z w, NaN where occluded
    marker_error: np.ndarray | None  # (m,) m, mean marker error


@dataclass(frozen=True)
class MotiveTake:
    path: Path
    info: dict[str, str]            # the first line's key/value pairs
    frame: np.ndarray
    time: np.ndarray                # (m,) s, Time (Seconds)
    rate_hz: float | None           # Export Frame Rate
    bodies: dict[str, RigidBodyTrack]
    lines: np.ndarray | None = None  # (m,) file line of each frame

    @property
    def rigid_bodies(self) -> list[str]:
        return list(self.bodies)


def is_motive_csv(path: Path) -> bool:
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as handle:
            return handle.readline().lstrip().startswith("Format Version")
    except OSError:
        return False


def _cells(line: str, sep: str) -> list[str]:
    return [c.strip() for c in next(csv.reader(io.StringIO(line), delimiter=sep))] if line.strip() else []


def _label(cells: list[str]) -> str:
    """A header row's label: Motive writes it in the second cell (',Type,…'), some tools in the first."""
    return (cells[1] if len(cells) > 1 and cells[1] and not cells[0] else cells[0] if cells else "").strip()


def read_motive_csv(path: Path, names: list[str | None], max_marker_error_m: float | None = None) -> MotiveTake:
    """Parse a Motive export and keep the rigid bodies in ``names`` (None: the only one there is)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise HhiError(f"{path}: cannot read as text ({exc}); expected a Motive CSV export") from None
    if not lines or not lines[0].lstrip().startswith("Format Version"):
        raise HhiError(f"{path}: line 1: expected a Motive CSV export starting 'Format Version,…'")
    sep = "\t" if "\t" in lines[0] else ","
    first = _cells(lines[0], sep)
    info = {first[i]: first[i + 1] for i in range(0, len(first) - 1, 2) if first[i]}
    frame_row = next((i for i, line in enumerate(lines[:50]) if re.match(r"\s*Frame\s*[,\t]\s*Time", line)), None)
    if frame_row is None:
        raise HhiError(f"{path}: no 'Frame,Time (Seconds),…' header row in the first 50 lines; "
                       "expected Motive's Type, Name, ID and axis header rows")
    rows = {_label(c): c for c in (_cells(line, sep) for line in lines[1:frame_row]) if _label(c) in HEADER_LABELS}
    for needed in ("Type", "Name"):
        if needed not in rows:
            raise HhiError(f"{path}: no '{needed}' header row before line {frame_row + 1} (the Frame row); "
                           "expected the Type, Name and ID rows of 'Include Header Information'")
    fields = _cells(lines[frame_row - 1], sep)
    if _label(fields) in HEADER_LABELS or not any(f in ("Rotation", "Position") for f in fields):
        raise HhiError(f"{path}: line {frame_row}: expected the ',,Rotation,…,Position,…' row just above the Frame row")
    axes = _cells(lines[frame_row], sep)
    if len(axes) < 2 or not axes[1].startswith("Time"):
        raise HhiError(f"{path}: line {frame_row + 1}: expected 'Frame,Time (Seconds),…'")
    time_scale = unit_factor(split_unit(axes[1])[1], "time", f"{path}: line {frame_row + 1} column {axes[1]!r}")
    width = max(len(axes), len(fields), len(rows["Type"]), len(rows["Name"]))
    pad = lambda cells: cells + [""] * (width - len(cells))  # noqa: E731 -- Motive drops trailing empties
    types, labels, fields, axes = pad(rows["Type"]), pad(rows["Name"]), pad(fields), pad(axes)

    unit_name = info.get("Length Units", "Meters")
    unit = LENGTH_UNITS.get(unit_name.strip().lower())
    if unit is None:
        raise HhiError(f"{path}: line 1: Length Units {unit_name!r}; expected Meters, Centimeters or Millimeters")
    rotation_type = info.get("Rotation Type", "Quaternion").strip()
    if rotation_type != "Quaternion" and rotation_type.upper() not in EULER_ORDERS:
        raise HhiError(f"{path}: line 1: Rotation Type {rotation_type!r}; expected Quaternion or an Euler "
                       f"order ({', '.join(EULER_ORDERS)})")
    if info.get("Coordinate Space", "Global").strip() not in ("Global", ""):
        raise HhiError(f"{path}: line 1: Coordinate Space {info['Coordinate Space']!r}; expected Global")

    bodies_present = list(dict.fromkeys(labels[i] for i in range(2, width) if types[i] == "Rigid Body"))
    wanted: list[str] = []
    for name in names:
        if name is None:
            if len(bodies_present) != 1:
                raise HhiError(f"{path}: {len(bodies_present)} rigid bodies ({', '.join(bodies_present) or 'none'}); "
                               "name the handle's with importer.rigid_body= or 'rigid_body:' in session.yaml")
            name = bodies_present[0]
        if name not in bodies_present:
            raise HhiError(f"{path}: no rigid body {name!r} (the export has {', '.join(bodies_present) or 'none'}); "
                           "expected Type 'Rigid Body' columns of that Name")
        wanted.append(name)
    columns = {}
    for name in wanted:
        cols = {(fields[i], axes[i]): i for i in range(2, width) if types[i] == "Rigid Body" and labels[i] == name}
        rot_axes = ("X", "Y", "Z", "W") if rotation_type == "Quaternion" else ("X", "Y", "Z")
        need = [("Rotation", a) for a in rot_axes] + [("Position", a) for a in "XYZ"]
        missing = [f"{f} {a}" for f, a in need if (f, a) not in cols]
        if missing:
            raise HhiError(f"{path}: rigid body {name!r} has no {', '.join(missing)} column; "
                           f"expected Rotation ({' '.join(rot_axes)}) and Position (X Y Z) for Rotation Type {rotation_type}")
        err = next((i for (f, _), i in cols.items() if f in ("Mean Marker Error", "Error Per Marker")), None)
        columns[name] = ([cols[k] for k in need], err)

    rows = _fast_rows(lines, frame_row, sep, width, columns)
    if rows is None:  # the exact, slower parse: it names the line and column of what is wrong
        rows = _slow_rows(path, lines, frame_row, sep, columns, fields, axes)
    frames, times, numbers, values = rows
    if not frames:
        raise HhiError(f"{path}: no frames after the header (line {frame_row + 1}); expected one line per frame")
    time = np.asarray(times, dtype=float) * time_scale
    for name, data in values.items():
        bad = np.isinf(np.asarray(data, dtype=float)).any(axis=1)
        if bad.any():
            raise HhiError(f"{path}: line {numbers[int(np.flatnonzero(bad)[0])]}: {name} has an infinite value; "
                           "expected a number or an empty cell (occluded)")
    # a repeated Time is accepted as a coarse clock's (the pipeline's clock fit times it); going back is not
    check_stamps(time, str(path), np.asarray(numbers), name="Time")
    rate = _number(info.get("Export Frame Rate") or info.get("Capture Frame Rate"))
    bodies = {name: _track(name, np.asarray(values[name], dtype=float), rotation_type, unit, max_marker_error_m)
              for name in wanted}
    return MotiveTake(path=path, info=info, frame=np.asarray(frames), time=time, rate_hz=rate, bodies=bodies,
                      lines=np.asarray(numbers))


def _fast_rows(lines, frame_row, sep, width, columns):
    """The frame table by pandas' C parser, or None when anything is unusual (then: _slow_rows)."""
    import pandas as pd

    body = lines[frame_row + 1:]
    numbers = [frame_row + 2 + i for i, line in enumerate(body) if line.strip()]
    if not numbers:
        return None
    wanted = sorted({0, 1, *(i for idx, err in columns.values() for i in idx + ([err] if err is not None else []))})
    try:
        table = pd.read_csv(io.StringIO("\n".join(body)), sep=sep, header=None, names=range(width), usecols=wanted,
                            dtype=float, keep_default_na=False, na_values=[""], skip_blank_lines=True, engine="c")
    except (ValueError, pd.errors.ParserError, IndexError):
        return None
    frame, time = table[0].to_numpy(), table[1].to_numpy()
    if len(table) != len(numbers) or not np.isfinite(frame).all() or np.any(frame != np.round(frame)) \
            or not np.isfinite(time).all():
        return None
    values = {name: table[idx + ([err] if err is not None else [])].to_numpy() for name, (idx, err) in columns.items()}
    return frame.astype(int).tolist(), time, numbers, values


def _slow_rows(path, lines, frame_row, sep, columns, fields, axes):
    frames, times, numbers, values = [], [], [], {name: [] for name in columns}
    for number in range(frame_row + 1, len(lines)):
        line = lines[number]
        if not line.strip():
            continue
        cells = line.split(sep)
        if len(cells) < 2:
            raise HhiError(f"{path}: line {number + 1}: {line[:60]!r}; expected '{sep.strip() or 'tab'}'-separated "
                           "Frame, Time and rigid-body columns")
        numbers.append(number + 1)
        try:
            frames.append(int(cells[0]))
            times.append(float(cells[1]))
        except ValueError:
            raise HhiError(f"{path}: line {number + 1}: Frame {cells[0]!r}, Time {cells[1]!r}; expected an integer "
                           "frame and a time in seconds") from None
        for name, (idx, err) in columns.items():
            row = []
            for i in idx + ([err] if err is not None else []):
                text = cells[i].strip() if i < len(cells) else ""
                try:
                    row.append(float(text) if text else np.nan)
                except ValueError:
                    column = f"{fields[i]} {axes[i]}".strip()
                    raise HhiError(f"{path}: line {number + 1}: {name} {column} is {text!r}; "
                                   "expected a number or an empty cell (occluded)") from None
            values[name].append(row)
    if not frames:
        raise HhiError(f"{path}: no frames after the header (line {frame_row + 1}); expected one line per frame")
    return frames, times, numbers, values


def _number(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else None
    except ValueError:
        return None
    return value if value is not None and np.isfinite(value) and value > 0 else None


def _track(name: str, data: np.ndarray, rotation_type: str, unit: float, max_error_m: float | None) -> RigidBodyTrack:
    from scipy.spatial.transform import Rotation

    n_rot = 4 if rotation_type == "Quaternion" else 3
    rot, pos = data[:, :n_rot], data[:, n_rot:n_rot + 3] * unit
    error = data[:, n_rot + 3] * unit if data.shape[1] > n_rot + 3 else None
    bad = np.any(np.isnan(rot), axis=1) | np.any(np.isnan(pos), axis=1)
    if max_error_m is not None and error is not None:
        bad |= error > max_error_m
    quat = np.full((len(data), 4), np.nan)
    good = ~bad
    if good.any():
        if n_rot == 4:
            q = rot[good]
            norm = np.linalg.norm(q, axis=1, keepdims=True)
            quat[good] = q / np.where(norm > 0, norm, 1.0)
            bad[good] |= norm[:, 0] == 0
        else:
            order = rotation_type.upper()
            angles = rot[good][:, ["XYZ".index(a) for a in order]]
            quat[good] = Rotation.from_euler(order, angles, degrees=True).as_quat()
    pos = pos.copy()
    pos[bad] = np.nan
    quat[bad] = np.nan
    return RigidBodyTrack(name=name, position=pos, orientation=quat, marker_error=error)


def euler_from_quat(quat: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """Motive's Euler columns (degrees, in X Y Z column order) for quaternions (x y z w) — the writer's inverse."""
    from scipy.spatial.transform import Rotation

    angles = Rotation.from_quat(quat).as_euler(order, degrees=True)
    out = np.empty_like(angles)
    for k, axis in enumerate(order):
        out[:, "XYZ".index(axis)] = angles[:, k]
    return out
