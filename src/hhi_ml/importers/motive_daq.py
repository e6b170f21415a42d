"""``format=motive_daq``: a recording day — per block one Motive CSV and one DAQ log.

``input`` is a day folder, or a folder of day folders (each read in name order). In a day
folder, files are paired by ``block<N>`` in their names (``P03_block2.csv`` with
``P03_block2.txt``; case, ``_``/``-``/space and extensions do not matter — the study saved its
logs without one): the file whose first line starts ``Format Version`` is the Motive export,
the other the DAQ log. ``session.yaml`` may pair them explicitly (``blocks.N.motive`` and
``.daq``) and give participants, voids, lags, angles, trial times, bias, rigid-body names and
the calibration file (see :mod:`hhi_ml.importers.session`). The day's ``.cal`` is its only
``*.cal`` file unless one is named.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.importers.base import WRENCH_CHANNELS, RawBlock, options_get
from hhi_ml.importers.daq import (find_calibration, header_rate, read_calibration, read_daq_log,
                                  scale_matrix, volts_to_wrench)
from hhi_ml.importers.motive import is_motive_csv, read_motive_csv
from hhi_ml.importers.naming import block_from_name, participant_from_name
from hhi_ml.importers.session import SESSION_FILE, Session, apply_session, load_session

IGNORED_SUFFIXES = {".cal", ".yaml", ".yml", ".md", ".json", ".pdf", ".doc", ".docx", ".png", ".jpg", ".tak"}


def _candidates(folder: Path) -> dict[int, list[Path]]:
    """Files with 'block<N>' in their name, by block number."""
    out: dict[int, list[Path]] = {}
    for path in sorted(folder.iterdir()):
        if not path.is_file() or path.name.startswith(".") or path.suffix.lower() in IGNORED_SUFFIXES:
            continue
        number = block_from_name(path.name)
        if number is not None:
            out.setdefault(number, []).append(path)
    return out


def _pairs(folder: Path, session: Session) -> dict[int, tuple[Path, Path]]:
    found = _candidates(folder)
    numbers = sorted(set(found) | set(session.blocks))
    pairs = {}
    for n in numbers:
        bs = session.block(n)
        if bs.void:
            continue  # not read at all: a void block's files may be missing or broken
        files = found.get(n, [])
        motive = [p for p in files if is_motive_csv(p)]
        daq = [p for p in files if p not in motive]
        if bs.motive:
            motive = [folder / bs.motive]
        if bs.daq:
            daq = [folder / bs.daq]
        for kind, paths in (("Motive CSV", motive), ("DAQ log", daq)):
            if len(paths) != 1:
                listed = ", ".join(p.name for p in paths) or "none"
                raise HhiError(f"{folder}: block {n} has {len(paths)} {kind} files ({listed}); expected one Motive "
                               f"CSV and one DAQ log per block, paired by 'block{n}' in their names "
                               f"(or blocks.{n}.motive / .daq in {SESSION_FILE})")
            if not paths[0].is_file():
                raise HhiError(f"{paths[0]}: no such file (named for block {n} in {SESSION_FILE})")
        pairs[n] = (motive[0], daq[0])
    return pairs


def _calibration(folder: Path, session: Session, options: Mapping[str, Any]) -> tuple[np.ndarray, list[str]]:
    named = session.calibration or options_get(options, "calibration")
    scale = options_get(options, "scale")
    if named or scale is None:
        path = find_calibration(folder, named)
        if path is not None:
            return read_calibration(path)
    if scale is not None:
        return scale_matrix(scale, "importer.scale"), [f"per-axis scale factors {list(np.diag(scale_matrix(scale, 'importer.scale')))}"]
    raise HhiError(f"{folder}: no .cal file; expected the sensor's ATI calibration file in the day folder, "
                   f"'calibration: <file>' in {SESSION_FILE}, or importer.scale=[…] (six factors, N/V and N·m/V)")


def read_block(folder: Path, number: int, motive_path: Path, daq_path: Path, session: Session,
               matrix: np.ndarray, cal_notes: list[str], options: Mapping[str, Any]) -> RawBlock:
    bs = session.block(number)
    handle = session.rigid_body or options_get(options, "rigid_body")
    follower = session.follower_rigid_body or options_get(options, "follower_rigid_body")
    max_err_mm = options_get(options, "max_marker_error_mm")
    take = read_motive_csv(motive_path, [handle] + ([follower] if follower else []),
                           None if max_err_mm is None else float(max_err_mm) / 1000.0)
    log = read_daq_log(daq_path)
    wrench = volts_to_wrench(log.volts, matrix)
    rate = options_get(options, "daq_rate_hz") or header_rate(log.header, str(daq_path))
    if log.time is None and rate is None:
        raise HhiError(f"{daq_path}: no time column and no sample rate; expected a time column, a "
                       "'# Sample rate: <Hz>' header line, or importer.daq_rate_hz=<Hz>")
    force_s = (log.time[-1] if log.time is not None else (len(wrench) - 1) / float(rate))
    pose_s = float(take.time[-1] - take.time[0])
    mismatch = float(options_get(options, "max_length_mismatch_s", 10.0))
    if abs(force_s - pose_s) > mismatch:
        short, other = (motive_path, daq_path) if pose_s < force_s else (daq_path, motive_path)
        raise HhiError(f"{short}: {min(pose_s, force_s):.1f} s of data, but {other.name} of the same block has "
                       f"{max(pose_s, force_s):.1f} s; expected recordings of one whole block differing by at most "
                       f"importer.max_length_mismatch_s={mismatch:g} s (a crashed or truncated recording?)")
    names = list(take.bodies)
    body = take.bodies[names[0]]
    occluded = int(np.isnan(body.position[:, 0]).sum())
    notes = [f"block {number}: Motive {motive_path.name} (format {take.info.get('Format Version', '?')}, "
             f"{take.rate_hz or '?'} Hz, rotation {take.info.get('Rotation Type', 'Quaternion')}, "
             f"units {take.info.get('Length Units', 'Meters')}), rigid body {names[0]!r}, {occluded} occluded frames"
             + (f", median mean marker error {np.nanmedian(body.marker_error) * 1000:.2f} mm"
                if body.marker_error is not None and np.isfinite(body.marker_error).any() else ""),
             f"block {number}: DAQ {daq_path.name}: {len(wrench)} samples over {force_s:.2f} s"
             + (f", host stamps (median step {np.median(np.diff(log.time)) * 1000:.2f} ms)" if log.time is not None
                and len(log.time) > 1 else "" if log.time is not None else f", no time column ({rate:g} Hz)"),
             *cal_notes]
    block = RawBlock(
        participant=session.participant_of(number) or participant_from_name(motive_path.name)
        or participant_from_name(folder.name),
        block=number, source=[str(motive_path), str(daq_path)],
        wrench_time=log.time, wrench=wrench, channels=WRENCH_CHANNELS,
        pose_time=take.time - take.time[0], position=body.position, orientation=body.orientation,
        up_axis="y", wrench_rate_hz=None if rate is None else float(rate), pose_rate_hz=take.rate_hz,
        notes=notes, wrench_lines=log.lines, pose_lines=take.lines,
    )
    if follower:
        block.follower_position = take.bodies[follower].position
        block.follower_orientation = take.bodies[follower].orientation
    apply_session(block, bs)
    return block


def read_day(folder: Path, options: Mapping[str, Any]) -> list[RawBlock]:
    session = load_session(folder)
    pairs = _pairs(folder, session)
    if not pairs:
        return []
    matrix, cal_notes = _calibration(folder, session, options)
    blocks = [read_block(folder, number, motive_path, daq_path, session, matrix, cal_notes, options)
              for number, (motive_path, daq_path) in pairs.items()]
    voids = [f"block {n} void in {SESSION_FILE}" + (f" ({bs.note})" if bs.note else "") + ", not imported"
             for n, bs in sorted(session.blocks.items()) if bs.void]
    if blocks and voids:
        blocks[0].notes.extend(voids)  # a void block is not returned; its day's report says so
    return blocks


class MotiveDaqReader:
    """The ``motive_daq`` format (see the module docstring)."""

    def read(self, input: Path, options: Mapping[str, Any]) -> list[RawBlock]:
        folder = Path(input)
        if not folder.is_dir():
            raise HhiError(f"{folder}: not a folder; expected a recording-day folder of Motive CSVs and DAQ logs "
                           "(or a folder of such day folders)")
        days = [folder] if _candidates(folder) or (folder / SESSION_FILE).is_file() else \
            sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
        blocks = [b for day in days for b in read_day(day, options)]
        if not blocks:
            raise HhiError(f"{folder}: no blocks found; expected per block a Motive CSV and a DAQ log with "
                           f"'block<N>' in their names (or listed in {SESSION_FILE})")
        return blocks


READER = MotiveDaqReader()
