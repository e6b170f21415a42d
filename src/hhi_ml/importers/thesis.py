"""``format=thesis``: the study's processed files, with its V-REP labels.

Tab-delimited text (``.txt``) or Excel (``.xlsx``, one sheet per block), columns
``time dt X Y v theta omega Fx Fy Fz Tx Ty Tz`` (header names matched without case, spaces
or units; ``block`` and ``trial`` columns used when present). One trial, one block or one
participant per file; the name gives what the columns do not: ``Part3_Block2_Trial1_robot.txt``
→ participant P03, block 2, trial 1; ``PartN_complete_robot.txt`` → participant PN; a sheet
named ``Block2`` (or ``2``) → block 2; ``_void`` anywhere in a name voids it (reported).

Without a trial column, a new trial starts where time goes back by more than
``restart_min_s`` or (in a file of several trials) jumps forward by more than ``jump_s``; any
other step that is not forward (a repeated or slightly backwards stamp) is an error naming the
line. A jump forward inside a trial is a gap: the study cut its files to the 2.5–6 m window by
X, so a path that leaves the window and comes back lacks the rows in between. The pipeline
finds it by the time stamps and treats it as motion capture's occlusions — up to
``pipeline.gaps.max_gap_s`` interpolated, a longer one splitting the trial (``gaps.long``,
``split`` for this format) with a piece shorter than ``checks.min_samples`` void — each
decision in the import report. The files are already in
the study's walking frame (rotated so walking runs along X) and aligned, so the pipeline only
puts each trial on the uniform grid; the handle heading, which the files do not carry, is the
path's direction. ``v``, ``omega`` (and ``theta``, rad) become the imported labels.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from hhi_ml.errors import HhiError
from hhi_ml.importers.base import WRENCH_CHANNELS, RawBlock
from hhi_ml.importers.text import Table, parse_sheets, parse_text
from hhi_ml.importers.timebase import check_stamps

COLUMNS = ("time", "dt", "X", "Y", "v", "theta", "omega", *WRENCH_CHANNELS, "block", "trial")
NAMES = {c.lower(): c for c in COLUMNS} | {"w": "omega", "t": "time"}
EXPECTED = "tab-separated columns time dt X Y v theta omega Fx Fy Fz Tx Ty Tz"
SUFFIXES = (".txt", ".tsv", ".xlsx")


def name_info(path: Path) -> dict:
    stem = path.stem
    parts = re.findall(r"part(\d+)", stem, flags=re.I)
    info = {"participant": f"P{int(parts[0]):02d}" if len(set(parts)) == 1 and not re.search(r"part\d+and\d+", stem, re.I)
            else None, "void": bool(re.search(r"(^|[_\-\s])void($|[_\-\s])", stem, re.I))}
    for key in ("block", "trial"):
        found = re.search(key + r"[\s_-]*(\d+)", stem, flags=re.I)
        info[key] = int(found.group(1)) if found else None
    if re.search(r"part\d+and\d+", stem, re.I):
        info["note"] = f"{path.name} names several participants: pass participant=ID"
    return info


def _files(input: Path) -> list[Path]:
    if input.is_file():
        return [input]
    if not input.is_dir():
        raise HhiError(f"{input}: no such file or folder (input=)")
    files = sorted(p for p in input.iterdir() if p.suffix.lower() in SUFFIXES and not p.name.startswith((".", "~$")))
    if not files:
        raise HhiError(f"{input}: no .txt or .xlsx files; expected the study's processed files (PartN_…_robot.txt)")
    return files


def _trials(table: Table, info: dict, options: Mapping[str, Any]) -> list[tuple[int, np.ndarray]]:
    """(trial number, row indices) of one block's table."""
    time, lines = table.columns["time"], table.lines
    restart, jump = float(options.get("restart_min_s", 0.5)), float(options.get("jump_s", 0.5))
    hint = " within a trial"
    if "trial" in table.columns:
        ids = table.columns["trial"]
        if not np.all(ids == np.round(ids)):
            k = int(np.flatnonzero(ids != np.round(ids))[0])
            raise HhiError(f"{table.where}: line {lines[k]} column trial is {ids[k]:g}; expected an integer")
        starts = np.flatnonzero(np.concatenate([[True], ids[1:] != ids[:-1]]))
        runs = [(int(ids[a]), np.arange(a, b)) for a, b in zip(starts, list(starts[1:]) + [len(ids)])]
        numbers = [r[0] for r in runs]
        if len(set(numbers)) != len(numbers):
            k = int(starts[[i for i, n in enumerate(numbers) if n in numbers[:i]][0]])
            raise HhiError(f"{table.where}: line {lines[k]}: trial {int(ids[k])} again after other trials; "
                           "expected each trial's rows together")
    else:
        step = np.diff(time)
        if info["trial"] is None:
            cut = (step < -restart) | (step > jump)
            hint += f" (a new trial where it goes back by more than {restart:g} s or jumps by more than {jump:g} s)"
        else:  # one trial per file: a jump forward is a gap in it (the path left the window), only a restart cuts
            cut = step < -restart
        edges = [0, *(np.flatnonzero(cut) + 1), len(time)]
        first = info["trial"] or 1
        runs = [(first + i, np.arange(a, b)) for i, (a, b) in enumerate(zip(edges[:-1], edges[1:]))]
        if info["trial"] is not None and len(runs) > 1:
            raise HhiError(f"{table.where}: line {lines[edges[1]]}: time restarts in a one-trial file "
                           f"(trial {info['trial']} in its name)")
    for number, rows in runs:
        # the study's processed time is its own uniform clock: a repeat is a duplicated row. A jump
        # forward inside a trial is a gap (the path left the 2.5–6 m window and came back), which
        # the pipeline's clock fit finds and its gap rules fill, split or void — never fatal here.
        check_stamps(time[rows], table.where, lines[rows], strict=True, hint=hint)
        if len(rows) < 2:
            raise HhiError(f"{table.where}: line {lines[rows[0]]}: trial {number} has a single row; expected a trial "
                           "of at least 2 rows")
    return runs


def _blocks(table: Table, info: dict, sheet_block: int | None) -> list[tuple[int, np.ndarray]]:
    if "block" in table.columns:
        ids = table.columns["block"]
        if not np.all(ids == np.round(ids)):
            k = int(np.flatnonzero(ids != np.round(ids))[0])
            raise HhiError(f"{table.where}: line {table.lines[k]} column block is {ids[k]:g}; expected an integer")
        return [(int(b), np.flatnonzero(ids == b)) for b in dict.fromkeys(ids.tolist())]
    return [(sheet_block or info["block"] or 1, np.arange(len(table)))]


class ThesisReader:
    def read(self, input: Path, options: Mapping[str, Any]) -> list[RawBlock]:
        pieces: dict[tuple, list] = {}
        for path in _files(Path(input)):
            info = name_info(path)
            if path.suffix.lower() == ".xlsx":
                sheets = [(_sheet_block(name, i), t) for i, (name, t) in enumerate(parse_sheets(
                    path, NAMES, required=("time", "X", "Y"), may_be_empty=_gappy(), at_least_one_of=WRENCH_CHANNELS,
                    expected=EXPECTED))]
            else:
                sheets = [(None, parse_text(path, NAMES, required=("time", "X", "Y"), may_be_empty=_gappy(),
                                            at_least_one_of=WRENCH_CHANNELS, expected=EXPECTED))]
            for sheet_block, table in sheets:
                for block, rows in _blocks(table, info, sheet_block):
                    sub = _subset(table, rows)
                    for trial, trial_rows in _trials(sub, info, options):
                        pieces.setdefault((info["participant"], block), []).append((path, info, sub, trial, trial_rows))
        return [self._block(pid, block, items) for (pid, block), items in sorted(pieces.items(), key=_order)]

    @staticmethod
    def _block(pid, block, items) -> RawBlock:
        channels = [c for c in WRENCH_CHANNELS if all(c in sub.columns for _, _, sub, _, _ in items)]
        labelled = all({"v", "omega"} <= set(sub.columns) for _, _, sub, _, _ in items)
        numbers = [trial for *_, trial, _ in items]
        if len(set(numbers)) != len(numbers):
            dup = next(n for i, n in enumerate(numbers) if n in numbers[:i])
            sources = [p.name for p, *_, n, _ in items if n == dup]
            raise HhiError(f"{pid or 'participant'} block {block} trial {dup} comes from {' and '.join(sources)}; "
                           "expected each trial once")
        cols: dict[str, list] = {k: [] for k in ("time", "X", "Y", *channels, "v", "omega", "theta", "line")}
        trial_rows, voids, notes, at = [], [], [], 0
        for path, info, sub, trial, rows in sorted(items, key=lambda it: it[3]):
            n = len(rows)
            for k in ("time", "X", "Y", *channels):
                cols[k].append(sub.columns[k][rows])
            for k in ("v", "omega", "theta"):
                cols[k].append(sub.columns[k][rows] if k in sub.columns else np.full(n, np.nan))
            cols["line"].append(sub.lines[rows])
            trial_rows.append((trial, at, at + n))
            at += n
            if info["void"]:
                voids.append(trial)
            if info.get("note") and info["note"] not in notes:
                notes.append(info["note"])
        merged = {k: np.concatenate(v) for k, v in cols.items()}
        if any(sub.ignored for _, _, sub, _, _ in items):
            notes.append("columns not used: " + ", ".join(sorted({c for *_, sub, _, _ in items for c in sub.ignored})))
        if not labelled:
            notes.append("no v/omega columns: imported unlabelled (run `hhi-ml label`)")
        n = at
        wrench = np.full((n, 6), np.nan)
        for c in channels:
            wrench[:, WRENCH_CHANNELS.index(c)] = merged[c]
        labels = None
        if labelled:
            labels = pd.DataFrame({"v": merged["v"], "omega": merged["omega"]})
            if np.isfinite(merged["theta"]).any():
                labels["robot_theta"] = merged["theta"]
        return RawBlock(participant=pid, block=int(block), source=sorted({p.name for p, *_ in items}),
                        wrench_time=merged["time"], wrench=wrench, channels=tuple(channels), pose_time=merged["time"],
                        position=np.column_stack([merged["X"], merged["Y"], np.zeros(n)]),
                        orientation=np.full((n, 4), np.nan), walking_frame=True, trial_rows=trial_rows,
                        void_trials=tuple(voids), labels=labels, notes=notes, bias="none",
                        wrench_lines=merged["line"], pose_lines=merged["line"])


def _gappy() -> tuple[str, ...]:
    # occluded pose and the study's empty force cells after shifting; labels may be blank there too
    return ("dt", "X", "Y", "v", "theta", "omega", *WRENCH_CHANNELS)


def _sheet_block(name: str, index: int) -> int:
    found = re.search(r"block[\s_-]*(\d+)", name, re.I) or re.fullmatch(r"\s*(\d+)\s*", name)
    return int(found.group(1)) if found else index + 1


def _subset(table: Table, rows: np.ndarray) -> Table:
    return Table(table.where, {k: v[rows] for k, v in table.columns.items()}, table.lines[rows], table.header,
                 table.ignored)


def _order(item):
    (pid, block), _ = item
    return (pid or "", block)


READER = ThesisReader()
