"""Delimited text and spreadsheet tables, with every problem named by file, line and column.

The separator is taken from the header line (tab, comma or semicolon, else runs of
whitespace); every data line must then have the header's number of fields. ``#`` lines are
comments. Empty cells (and a literal ``nan``) are missing values — allowed only in the columns
that may have gaps. A semicolon-separated file may use decimal commas (European Excel).

A unit in brackets after a column's name (``time [ms]``, ``X (mm)``, ``Fx (lbf)``) is converted
to the canonical SI unit of that column's quantity (:data:`UNITS`); a unit not known for it is
refused naming the column, never read as if it were SI. No unit means the SI one.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from hhi_ml.errors import HhiError

SEPARATORS = {"\t": "tab", ",": "comma", ";": "semicolon"}

# Units a header may give, per quantity: the name as written (lower case, without spaces, dots,
# hyphens or multiplication signs: "N·mm", "N-mm" and "Nmm" are one unit) → factor to SI. The
# first name of each is the one error messages list.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "sec": 1.0, "second": 1.0, "seconds": 1.0, "msec": 1e-3,
             "millisecond": 1e-3, "milliseconds": 1e-3, "µs": 1e-6, "μs": 1e-6},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
               "centimeters": 1e-2, "millimeters": 1e-3},
    "force": {"n": 1.0, "lbf": 4.4482216152605, "newton": 1.0, "newtons": 1.0},
    "torque": {"nm": 1.0, "nmm": 1e-3},
    "angle": {"rad": 1.0, "deg": np.pi / 180, "radians": 1.0, "degrees": np.pi / 180, "°": np.pi / 180},
    "speed": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3},
    "angular rate": {"rad/s": 1.0, "deg/s": np.pi / 180, "°/s": np.pi / 180},
    "voltage": {"v": 1.0, "mv": 1e-3},
    "number": {"-": 1.0, "1": 1.0},  # quaternion components, block and trial numbers: no unit
}
#: What a message lists as expected, per quantity.
SHOWN = {"time": "s, ms, us", "length": "m, cm, mm", "force": "N, lbf", "torque": "N·m, N·mm",
         "angle": "rad, deg", "speed": "m/s, cm/s, mm/s", "angular rate": "rad/s, deg/s", "voltage": "V, mV",
         "number": "no unit"}
#: The quantity of each canonical column the readers map to (any other column is a number).
QUANTITIES = {"time": "time", "dt": "time", "X": "length", "Y": "length", "x": "length", "y": "length",
              "z": "length", "Fx": "force", "Fy": "force", "Fz": "force", "Tx": "torque", "Ty": "torque",
              "Tz": "torque", "theta": "angle", "heading": "angle", "v": "speed", "omega": "angular rate"}


@dataclass
class Table:
    where: str  # the file (and sheet) for messages
    columns: dict[str, np.ndarray]  # canonical name → float values (NaN where empty)
    lines: np.ndarray  # the file line (or sheet row) of each data row, 1-based
    header: list[str]  # the header as written
    ignored: list[str]  # header columns not used
    converted: dict[str, str] = field(default_factory=dict)  # column → the unit it was converted from

    def __len__(self) -> int:
        return len(self.lines)


def split_unit(name: object) -> tuple[str, str | None]:
    """A header cell as (name, unit or None): "Fx (N)" → ("Fx", "N"), "time [ms]" → ("time", "ms")."""
    text = str(name if name is not None else "").strip().strip('"').strip("'")
    match = re.match(r"^(.*?)\s*[\(\[]([^()\[\]]*)[\)\]]\s*$", text)
    return (match.group(1), match.group(2).strip()) if match else (text, None)


def canonical(name: object) -> str:
    """A header cell reduced for matching: no quotes, units or spaces; lower case."""
    return re.sub(r"[\s_]+", "", split_unit(name)[0]).lower()


def unit_factor(unit: str | None, quantity: str, where: str) -> float:
    """The factor from ``unit`` (as a header writes it) to the SI unit of ``quantity``; 1 for none.

    A unit not known for the quantity is an HhiError: ``where`` names the column.
    """
    if unit is None or not unit.strip():
        return 1.0
    key = re.sub(r"[\s.·⋅*×-]+", "", unit).lower()
    known = UNITS.get(quantity, UNITS["number"])
    if key not in known:
        raise HhiError(f"{where}: unit {unit} not known for a {quantity} column; expected "
                       f"{SHOWN.get(quantity, SHOWN['number'])}")
    return known[key]


def read_text_lines(path: Path) -> list[str]:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise HhiError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if b"\x00" in data[:4096]:
        raise HhiError(f"{path}: not a text file (binary content); expected delimited text")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return text.splitlines()


def _split(line: str, sep: str | None) -> list[str]:
    return line.split() if sep is None else [cell.strip() for cell in line.split(sep)]


def _is_number(text: str) -> bool:
    try:
        float(text.replace(",", "."))
        return True
    except ValueError:
        return False


def parse_text(path: Path, names: dict[str, str], *, required: Sequence[str], may_be_empty: Iterable[str] = (),
               at_least_one_of: Sequence[str] = (), expected: str = "") -> Table:
    """A delimited text file as a Table. ``names`` maps canonical header cells to column names."""
    lines = read_text_lines(path)
    body = [(k + 1, line) for k, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")]
    if not body:
        raise HhiError(f"{path}: empty file; expected a header row ({expected}) and data rows")
    header_line, header = body[0]
    counts = {sep: header.count(sep) for sep in SEPARATORS}
    sep = max(counts, key=counts.get) if max(counts.values()) > 0 else None
    cells = _split(header, sep)
    rows = [(k, _split(line, sep)) for k, line in body[1:]]
    return parse_rows(str(path), header_line, cells, rows, names, required=required, may_be_empty=may_be_empty,
                      at_least_one_of=at_least_one_of, expected=expected,
                      separator=SEPARATORS.get(sep, "whitespace") if sep else "whitespace", decimal_comma=sep == ";")


def parse_rows(where: str, header_line: int, header: list, rows: list[tuple[int, list]], names: dict[str, str], *,
               required: Sequence[str], may_be_empty: Iterable[str] = (), at_least_one_of: Sequence[str] = (),
               expected: str = "", separator: str = "", decimal_comma: bool = False) -> Table:
    """Rows of cells (strings, numbers or None) with their line numbers as a Table."""
    what = f"line {header_line}" if separator else f"row {header_line}"
    if all(isinstance(c, (int, float)) or (isinstance(c, str) and _is_number(c)) for c in header if c not in (None, "")):
        raise HhiError(f"{where}: {what}: found numbers where the header row should be; expected a header ({expected})")
    mapped = [names.get(canonical(c)) for c in header]
    scales, converted = _unit_scales(where, what, header, mapped)
    for j, name in enumerate(mapped):
        if name is not None and name in mapped[:j]:
            raise HhiError(f"{where}: {what}: column {name} appears twice in the header")
    missing = [c for c in required if c not in mapped]
    if missing:
        sep_note = f" separated by {separator}" if separator else ""
        raise HhiError(f"{where}: {what}: no column {', '.join(missing)} in the header "
                       f"({' | '.join(str(c) for c in header)}{sep_note}); expected {expected}")
    if at_least_one_of and not any(c in mapped for c in at_least_one_of):
        raise HhiError(f"{where}: {what}: none of the columns {', '.join(at_least_one_of)} in the header; expected {expected}")
    if not rows:
        raise HhiError(f"{where}: no data rows after the header ({what}); expected at least one")
    width = len(header)
    unit = "line" if separator else "row"
    for k, cells in rows:
        if len(cells) != width:
            note = f" separated by {separator}" if separator else ""
            raise HhiError(f"{where}: {unit} {k}: {len(cells)} fields, expected {width}{note} as in the header "
                           "(a truncated file or a different separator?)")
    empty_ok = set(may_be_empty)
    columns = {}
    for j, name in enumerate(mapped):
        if name is None:
            continue
        fast = _fast_column([cells[j] for _, cells in rows], decimal_comma)
        if fast is not None and (name in empty_ok or not np.isnan(fast).any()) and not np.isinf(fast).any():
            columns[name] = fast
            continue
        values = np.empty(len(rows))
        for i, (k, cells) in enumerate(rows):
            cell = cells[j]
            if cell is None or (isinstance(cell, str) and cell.strip().lower() in ("", "nan")):
                if name not in empty_ok:
                    raise HhiError(f"{where}: {unit} {k} column {name}: empty; expected a number")
                values[i] = np.nan
                continue
            if isinstance(cell, (int, float)) and not isinstance(cell, bool):
                values[i] = float(cell)
                continue
            text = str(cell).strip()
            try:
                values[i] = float(text.replace(",", ".") if decimal_comma else text)
            except ValueError:
                raise HhiError(f"{where}: {unit} {k} column {name}: {text[:30]!r}; expected a number") from None
            if not np.isfinite(values[i]):
                raise HhiError(f"{where}: {unit} {k} column {name}: {text[:30]!r}; expected a finite number")
        columns[name] = values
    for name, scale in scales.items():
        columns[name] = columns[name] * scale
    ignored = [str(c) for c, m in zip(header, mapped) if m is None and c not in (None, "")]
    return Table(where, columns, np.array([k for k, _ in rows]), [str(c) for c in header], ignored, converted)


def _unit_scales(where: str, what: str, header: list, mapped: list) -> tuple[dict[str, float], dict[str, str]]:
    """Factors to SI of the used columns whose header gives a unit other than the SI one, and those units."""
    scales, converted = {}, {}
    for cell, name in zip(header, mapped):
        unit = split_unit(cell)[1] if name is not None else None
        if unit is None:
            continue
        factor = unit_factor(unit, QUANTITIES.get(name, "number"), f"{where}: {what} column {str(cell)!r}")
        if factor != 1.0:
            scales[name], converted[name] = factor, unit
    return scales, converted


def _fast_column(cells: list, decimal_comma: bool) -> np.ndarray | None:
    """The column as floats in one numpy call, or None when some cell needs a closer look."""
    try:
        if decimal_comma:
            cells = [c.replace(",", ".") if isinstance(c, str) else c for c in cells]
        return np.array([np.nan if c is None or (isinstance(c, str) and not c.strip()) else c for c in cells],
                        dtype=float)
    except (TypeError, ValueError):
        return None


def parse_sheets(path: Path, names: dict[str, str], **kwargs) -> list[tuple[str, Table]]:
    """Every non-empty sheet of an Excel workbook as (sheet name, Table)."""
    try:
        import openpyxl
    except ModuleNotFoundError:  # pragma: no cover - a pinned dependency
        raise HhiError(f"{path}: reading .xlsx needs openpyxl (pip install openpyxl)") from None
    try:
        book = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except Exception as exc:  # openpyxl raises zipfile, KeyError, InvalidFileException, …
        raise HhiError(f"{path}: not a readable .xlsx workbook ({type(exc).__name__}: {exc})") from None
    out = []
    try:
        for sheet in book.worksheets:
            rows = [(k, list(r)) for k, r in enumerate(sheet.iter_rows(values_only=True), start=1)]
            rows = [(k, r) for k, r in rows if any(c not in (None, "") for c in r)]
            if not rows:
                continue
            (header_row, header), data = rows[0], rows[1:]
            while header and header[-1] in (None, ""):
                header = header[:-1]
            data = [(k, (r + [None] * len(header))[:len(header)]) for k, r in data]
            out.append((sheet.title, parse_rows(f"{path} sheet {sheet.title!r}", header_row, header, data, names,
                                                **kwargs)))
    finally:
        book.close()
    if not out:
        raise HhiError(f"{path}: every sheet is empty; expected one sheet per block with a header row")
    return out
