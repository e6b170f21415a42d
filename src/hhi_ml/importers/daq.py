"""LabVIEW / NI-DAQ text logs of the six force-sensor channels, and ATI calibrations.

The log, as the study's LabVIEW program wrote it: ``#``-commented header lines, then one sample
per line, tab- or comma-separated — a host time stamp (s) and six channel voltages, or just the
six voltages when the log has no time column (then ``rate_hz`` gives the DAQ rate). The stamps
are the Windows host's, not the DAQ buffer's: non-uniform, and on a coarse host clock
repeated (a 64 Hz clock gives ~16 samples of a 1 kHz DAQ one stamp), but they must not go
back (the pipeline fits the DAQ's uniform clock through them and finds dropped samples by
them). Time is made relative to the first sample.

Volts become N and N·m through an ATI calibration, either

* the sensor's ``.cal`` XML file: ``<Calibration ForceUnits="N" TorqueUnits="N-m" …>`` with six
  ``<UserAxis Name="Fx" values="g0 … g5"/>`` rows — the 6×6 matrix from the six gauge voltages
  to Fx..Tz (the ``Axis`` rows divided by their ``scale`` when a file has no UserAxis rows), or
* per-axis scale factors (N/V, N·m/V) when the six channels already are Fx..Tz, as from ATI's
  F/T controller's analog outputs (the study's FTCTL box).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.importers.base import WRENCH_CHANNELS
from hhi_ml.importers.text import split_unit, unit_factor
from hhi_ml.importers.timebase import check_stamps

FORCE_UNITS = {"n": 1.0, "lbf": 4.4482216152605, "kgf": 9.80665, "klbf": 4448.2216152605, "kn": 1000.0, "g": 0.00980665}
TORQUE_UNITS = {"n-m": 1.0, "n-mm": 1e-3, "nm": 1.0, "nmm": 1e-3, "lbf-in": 0.112984829027617,
                "lbf-ft": 1.3558179483314, "kgf-cm": 0.0980665, "kgf-m": 9.80665, "n-cm": 0.01}


@dataclass(frozen=True)
class DaqLog:
    path: Path
    time: np.ndarray | None     # (n,) s from the first sample, host stamps; None without a time column
    volts: np.ndarray           # (n, 6)
    header: list[str]           # the comment lines, without '#'
    first_line: int             # line number of the first sample (for messages)
    lines: np.ndarray           # (n,) file line of each sample


def _split(line: str, sep: str) -> list[str]:
    return [cell.strip() for cell in line.split(sep)] if sep != " " else line.split()


def read_daq_log(path: Path, channels: int = 6) -> DaqLog:
    """Parse a DAQ log; every problem is one HhiError naming the file and line."""
    path = Path(path)
    try:
        text = path.read_text(errors="strict")
    except UnicodeDecodeError:
        raise HhiError(f"{path}: not a text file; expected a DAQ log (tab- or comma-separated numbers)") from None
    except OSError as exc:
        raise HhiError(f"{path}: cannot read ({exc.strerror})") from None
    fast = _fast_table(text, channels)
    if fast is not None:
        header, data, numbers, first = fast
    else:
        header, data, numbers, first = _slow_table(path, text, channels)
    width = data.shape[1]
    lines = np.asarray(numbers)
    if not np.all(np.isfinite(data)):
        row = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise HhiError(f"{path}: line {lines[row]}: NaN or inf; expected finite numbers")
    data = data * column_scales(path, header, width, channels)  # the header's units ("Time (ms)") → s, V
    time = None
    if width == channels + 1:
        time = data[:, 0]
        check_stamps(time, str(path), lines)  # a coarse host clock repeats stamps: accepted, the clock fit times them
        time = time - time[0]
        data = data[:, 1:]
    return DaqLog(path=path, time=time, volts=data, header=header, first_line=first, lines=lines)


def _fast_table(text: str, channels: int):
    """(header, data, line numbers, first line) by pandas' C parser, or None when anything is unusual."""
    import io

    import pandas as pd

    all_lines = text.splitlines()
    header, first = [], None
    for number, raw in enumerate(all_lines, start=1):
        line = raw.strip()
        if line.startswith("#"):
            header.append(line.lstrip("#").strip())
        elif line:
            first = number
            break
    if first is None:
        return None
    line = all_lines[first - 1]
    sep = "\t" if "\t" in line else "," if "," in line else None
    if sep is None:
        return None
    numbers = [first + i for i, raw in enumerate(all_lines[first - 1:]) if raw.strip()]
    try:
        data = pd.read_csv(io.StringIO("\n".join(all_lines[first - 1:])), sep=sep, header=None, dtype=float,
                           keep_default_na=False, na_values=[""], skip_blank_lines=True, engine="c").to_numpy()
    except (ValueError, pd.errors.ParserError):
        return None
    if data.shape[1] not in (channels, channels + 1) or len(data) != len(numbers) or not np.isfinite(data).all():
        return None
    return header, data, numbers, first


def _slow_table(path: Path, text: str, channels: int):
    """The exact, line-by-line parse: it names the line of what is wrong."""
    header, rows, sep, width, first, numbers = [], [], None, None, None, []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            if rows:
                raise HhiError(f"{path}: line {number}: a '#' comment after the data began; "
                               "expected comment lines only at the top")
            header.append(line.lstrip("#").strip())
            continue
        if sep is None:
            sep = "\t" if "\t" in line else "," if "," in line else None
            if sep is None:
                cells = line.split()
                if len(cells) in (channels, channels + 1):
                    sep = " "
                else:
                    raise HhiError(f"{path}: line {number}: {line[:60]!r}; expected {channels + 1} tab- or "
                                   f"comma-separated numbers (time and {channels} channel voltages)")
            first = number
        cells = _split(line, sep)
        if width is None:
            width = len(cells)
            if width not in (channels, channels + 1):
                raise HhiError(f"{path}: line {number}: {width} columns; expected {channels + 1} "
                               f"(time and {channels} channel voltages) or {channels} (voltages only)")
        if len(cells) != width:
            raise HhiError(f"{path}: line {number}: {len(cells)} columns; expected {width} like line {first}")
        numbers.append(number)
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise HhiError(f"{path}: line {number}: {bad!r} is not a number; expected {width} numbers "
                           "(put '#' before header lines)") from None
    if not rows:
        raise HhiError(f"{path}: no samples; expected lines of {channels + 1} numbers after the '#' header")
    return header, np.asarray(rows, dtype=float), numbers, first


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_calibration(path: Path) -> tuple[np.ndarray, list[str]]:
    """The 6×6 volts → (N, N·m) matrix of an ATI ``.cal`` file, and notes on what was read."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise HhiError(f"{path}: not an ATI calibration file ({exc}); expected the sensor's .cal XML") from None
    cal = root if root.tag == "Calibration" else root.find("Calibration")
    if cal is None:
        raise HhiError(f"{path}: no <Calibration> element; expected ATI's <FTSensor><Calibration …> layout")
    force_unit = cal.get("ForceUnits", "N")
    torque_unit = cal.get("TorqueUnits", "N-m")
    kf = FORCE_UNITS.get(force_unit.strip().lower())
    kt = TORQUE_UNITS.get(torque_unit.strip().lower())
    if kf is None or kt is None:
        bad = force_unit if kf is None else torque_unit
        raise HhiError(f"{path}: unit {bad!r} not known; expected ForceUnits in {', '.join(FORCE_UNITS)} "
                       f"and TorqueUnits in {', '.join(TORQUE_UNITS)}")
    notes = []
    rows = {el.get("Name"): el for el in cal.findall("UserAxis")}
    use_axis = not rows
    if use_axis:
        rows = {el.get("Name"): el for el in cal.findall("Axis")}
        notes.append(f"{path.name}: no UserAxis rows; matrix from the Axis rows divided by their scale")
    matrix = np.zeros((6, 6))
    for i, name in enumerate(WRENCH_CHANNELS):
        el = rows.get(name)
        if el is None:
            raise HhiError(f"{path}: no <UserAxis Name=\"{name}\"> row; expected one row for each of "
                           f"{', '.join(WRENCH_CHANNELS)}")
        try:
            values = [float(v) for v in (el.get("values") or "").split()]
            scale = float(el.get("scale", "1")) if use_axis else 1.0
        except ValueError:
            values, scale = [], 1.0
        if len(values) != 6 or scale == 0:
            raise HhiError(f"{path}: {name} row values={el.get('values')!r}; expected six numbers")
        matrix[i] = np.asarray(values) / scale
    matrix[:3] *= kf
    matrix[3:] *= kt
    notes.append(f"calibration {path.name}: serial {root.get('Serial', '?')}, "
                 f"{cal.get('PartNumber', '?')}, units {force_unit}/{torque_unit} → N/N·m")
    return matrix, notes


def scale_matrix(scale: Any, where: str) -> np.ndarray:
    """A diagonal matrix from per-axis scale factors: a list of six or a mapping Fx..Tz → factor."""
    if isinstance(scale, Mapping):
        unknown = [k for k in scale if k not in WRENCH_CHANNELS]
        if unknown or len(scale) != 6:
            raise HhiError(f"{where}: expected a factor for each of {', '.join(WRENCH_CHANNELS)}, got {dict(scale)}")
        values = [scale[c] for c in WRENCH_CHANNELS]
    elif isinstance(scale, Sequence) and not isinstance(scale, str):
        values = list(scale)
    else:
        values = []
    try:
        factors = np.asarray([float(v) for v in values])
    except (TypeError, ValueError):
        factors = np.array([])
    if factors.shape != (6,) or not np.all(np.isfinite(factors)) or np.any(factors == 0):
        raise HhiError(f"{where}: {scale!r}; expected six non-zero factors (N/V for Fx Fy Fz, N·m/V for Tx Ty Tz)")
    return np.diag(factors)


def find_calibration(folder: Path, named: str | None) -> Path | None:
    """The day's .cal file: the one named (by session.yaml or config), else the folder's only one."""
    if named:
        path = Path(named) if Path(named).is_absolute() else folder / named
        if not path.is_file():
            raise HhiError(f"{path}: calibration file not found (named in session.yaml or importer.calibration)")
        return path
    found = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".cal")
    if len(found) > 1:
        raise HhiError(f"{folder}: {len(found)} .cal files ({', '.join(p.name for p in found)}); "
                       "expected one, or 'calibration: <file>' in session.yaml")
    return found[0] if found else None


def volts_to_wrench(volts: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Wrench (n, 6) from voltages (n, 6): w = M v for every sample."""
    return volts @ matrix.T


# A header line states the sample rate when it names it: "sample rate", "sampling rate",
# "sample(ing) frequency", "scan rate", "DAQ rate", "fs", or a bare "rate" labelled with a
# frequency unit ("Rate (Hz): 1000"). Any other "rate" ("Baud rate: 115200") is not the DAQ's.
RATE_LINE = re.compile(
    r"(?:\b(?:sampl(?:e|ing)\s*(?:rate|frequency|freq)|scan\s*rate|daq\s*rate|fs)\b"
    r"(?:\s*[\(\[](?P<label_unit>[^()\[\]]*)[\)\]])?"
    r"|\brate\s*[\(\[](?P<rate_unit>\s*k?(?:hz|s/s)\s*)[\)\]])"
    r"\s*[:=]?\s*(?P<value>[0-9]+(?:\.[0-9]*)?(?:e[+-]?[0-9]+)?)?\s*(?P<unit>[a-z/]+)?", re.IGNORECASE)
RATE_UNITS = {"hz": 1.0, "khz": 1e3, "s/s": 1.0, "ks/s": 1e3, "sps": 1.0, "ksps": 1e3, "samples/s": 1.0}


def header_rate(header: list[str], where: str = "DAQ log") -> float | None:
    """The sample rate (Hz) the log's header states ('# Sample rate: 1 kHz'), or None.

    Only a line naming the sample rate counts (see RATE_LINE); a value without a unit is in Hz.
    A unit other than Hz, kHz, S/s or kS/s, or two such lines that disagree, is an HhiError.
    """
    found = None
    for line in header:
        match = RATE_LINE.search(line)
        if match is None or match.group("value") is None:
            continue
        unit = match.group("unit") or match.group("label_unit") or match.group("rate_unit") or "Hz"
        factor = RATE_UNITS.get(re.sub(r"\s+", "", unit).lower())
        if factor is None:
            raise HhiError(f"{where}: header line {line.strip()!r}: sample rate unit {unit.strip()!r} not known; "
                           "expected Hz, kHz, S/s or kS/s")
        rate = float(match.group("value")) * factor
        if found is not None and abs(rate - found) > 1e-9 * found:
            raise HhiError(f"{where}: the header states two sample rates, {found:g} and {rate:g} Hz; "
                           "expected one (or give importer.daq_rate_hz=<Hz>)")
        found = rate
    return found if found is None or found > 0 else None


def column_scales(path: Path, header: list[str], width: int, channels: int = 6) -> np.ndarray:
    """Factors to s and V of the log's columns, from the header line naming them ('# Time (ms)\tai0 (mV)…').

    The names line is the last comment line that splits (at tabs, else commas) into as many
    cells as the data has columns; without one every column is taken as s and V.
    """
    scales = np.ones(width)
    for line in reversed(header):
        sep = "\t" if "\t" in line else "," if "," in line else None
        cells = [c.strip() for c in line.split(sep)] if sep else []
        if len(cells) != width:
            continue
        for j, cell in enumerate(cells):
            quantity = "time" if width == channels + 1 and j == 0 else "voltage"
            scales[j] = unit_factor(split_unit(cell)[1], quantity, f"{path}: header column {cell!r}")
        break
    return scales
