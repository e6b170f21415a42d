"""Read, validate and write canonical datasets atomically.

Every problem a reader finds is raised as one :class:`~hhi_ml.errors.HhiError` line naming the
file, the column and (where there is one) the row, with what was expected. Writers put each file
under a temporary name beside its target and rename it into place only once everything is
written, so a failed run leaves the previous dataset as it was. A command that reads, changes
and writes ``dataset.json`` (an import, ``hhi-ml label``) does so under :func:`dataset_lock`, so
two of them at once cannot lose one's update.

A trial listed in ``participants.<id>.void_trials`` (``"<block>-<trial>": cause``, e.g. one the
labeller could not label) keeps its rows in the file, but readers skip it: training, studies and
playback never see it; only ``include_void=True`` (the labeller, to try it again) does.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd

from hhi_ml.dataset import schema
from hhi_ml.dataset.validate import RATE_TOLERANCE, validate_frame  # noqa: F401  (part of this module's API)
from hhi_ml.errors import HhiError
from hhi_ml.io_utils import atomic_path
from hhi_ml.locks import StoreLock

MANIFEST = "dataset.json"
#: How long a command waits for another's import or labelling of the same dataset to finish.
LOCK_TIMEOUT_S = 600.0


@dataclass
class DatasetManifest:
    """The contents of ``dataset.json``."""

    sample_rate_hz: float
    participants: dict[str, dict[str, Any]]
    provenance: dict[str, Any] = field(default_factory=dict)
    labelled: bool = False
    labelling: dict[str, Any] = field(default_factory=dict)
    schema_version: int = schema.SCHEMA_VERSION
    units: dict[str, str] = field(default_factory=lambda: dict(schema.UNITS))
    frames: dict[str, str] = field(default_factory=lambda: dict(schema.FRAMES))

    def to_json(self) -> dict[str, Any]:
        return {
            "schema_version": self.schema_version,
            "sample_rate_hz": self.sample_rate_hz,
            "units": self.units,
            "frames": self.frames,
            "provenance": self.provenance,
            "labelled": self.labelled,
            "labelling": self.labelling,
            "participants": self.participants,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any], path: Path) -> "DatasetManifest":
        for key in ("schema_version", "sample_rate_hz", "participants"):
            if key not in data:
                raise HhiError(f"{path}: missing key '{key}' (expected a canonical dataset manifest)")
        if data["schema_version"] != schema.SCHEMA_VERSION:
            raise HhiError(
                f"{path}: schema_version {data['schema_version']!r}, expected {schema.SCHEMA_VERSION}"
            )
        rate = data["sample_rate_hz"]
        if not isinstance(rate, (int, float)) or not np.isfinite(rate) or rate <= 0:
            raise HhiError(f"{path}: sample_rate_hz {rate!r}, expected a positive number")
        if not isinstance(data["participants"], dict) or not data["participants"]:
            raise HhiError(f"{path}: 'participants' must be a non-empty mapping of id → metadata")
        return cls(
            sample_rate_hz=float(rate),
            participants=dict(data["participants"]),
            provenance=dict(data.get("provenance", {})),
            labelled=bool(data.get("labelled", False)),
            labelling=dict(data.get("labelling", {})),
            schema_version=int(data["schema_version"]),
            units=dict(data.get("units", schema.UNITS)),
            frames=dict(data.get("frames", schema.FRAMES)),
        )


def read_manifest(directory: str | os.PathLike) -> DatasetManifest:
    directory = Path(directory)
    path = directory / MANIFEST
    if not directory.is_dir():
        raise HhiError(f"{directory}: no such dataset directory (run `hhi-ml simulate` or `hhi-ml import`)")
    if not path.is_file():
        raise HhiError(f"{path}: missing manifest (expected a canonical dataset directory)")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise HhiError(f"{path}: not valid JSON ({exc})") from None
    return DatasetManifest.from_json(data, path)


def resolve_participants(manifest: DatasetManifest, requested: Iterable[str] | str | None, where: str) -> list[str]:
    """The participant ids to work on: all of them for ``None``/``"all"``, else checked ones."""
    known = list(manifest.participants)
    if requested is None or requested == "all" or requested == ["all"]:
        return known
    if isinstance(requested, str):
        requested = [requested]
    requested = [str(p) for p in requested]
    unknown = [p for p in requested if p not in manifest.participants]
    if unknown:
        raise HhiError(f"{where}: unknown participant {', '.join(unknown)} (dataset has {', '.join(known)})")
    return requested


def participant_path(directory: str | os.PathLike, participant: str) -> Path:
    return Path(directory) / f"{participant}.parquet"


def void_trials(manifest: DatasetManifest, participant: str, where: Path | str = MANIFEST) -> dict[tuple[int, int], str]:
    """(block, trial) → cause of each trial the manifest voids for ``participant``."""
    listed = manifest.participants.get(participant, {}).get("void_trials") or {}
    if not isinstance(listed, Mapping):
        raise HhiError(f"{where}: participants.{participant}.void_trials is {listed!r}; "
                       "expected a mapping '<block>-<trial>' → cause")
    out = {}
    for key, cause in listed.items():
        try:
            block, trial = (int(k) for k in str(key).split("-"))
        except ValueError:
            raise HhiError(f"{where}: participants.{participant}.void_trials: key {key!r}; "
                           "expected '<block>-<trial>' → cause") from None
        out[block, trial] = str(cause)
    return out


def void_rows(frame: pd.DataFrame, manifest: DatasetManifest, participant: str) -> np.ndarray:
    """A boolean mask of ``frame``'s rows that belong to a void trial."""
    mask = np.zeros(len(frame), dtype=bool)
    block, trial = frame["block"].to_numpy(), frame["trial"].to_numpy()
    for b, t in void_trials(manifest, participant):  # a few trials: a comparison each (NaN matches none)
        mask |= (block == b) & (trial == t)
    return mask


def read_participant(
    directory: str | os.PathLike,
    participant: str,
    *,
    labelled: bool = False,
    manifest: DatasetManifest | None = None,
    include_void: bool = False,
) -> pd.DataFrame:
    """One participant's samples, validated against the schema (and the labels if asked).

    Void trials (:func:`void_trials`) are left out unless ``include_void``.
    """
    manifest = manifest or read_manifest(directory)
    resolve_participants(manifest, [participant], str(Path(directory) / MANIFEST))
    path = participant_path(directory, participant)
    if not path.is_file():
        raise HhiError(f"{path}: missing participant file listed in {MANIFEST}")
    try:
        frame = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a corrupt file
        raise HhiError(f"{path}: not a readable Parquet file ({type(exc).__name__}: {exc})") from None
    required = participant_columns(manifest, participant, labelled, Path(directory) / MANIFEST)
    if labelled and not manifest.labelled:
        raise HhiError(f"{Path(directory) / MANIFEST}: dataset is not labelled (run `hhi-ml label dataset.dir={directory}`)")
    void = void_rows(frame, manifest, participant) if "block" in frame and "trial" in frame else None
    if void is not None and void.any() and not include_void:
        if void.all():
            causes = "; ".join(f"block {b} trial {t}: {c}" for (b, t), c in void_trials(manifest, participant).items())
            raise HhiError(f"{path}: every trial of {participant} is void in {MANIFEST} ({causes}); "
                           "expected at least one usable trial")
        frame = frame.loc[~void].reset_index(drop=True)
    validate_frame(frame, path, required, participant, manifest.sample_rate_hz)
    return frame


def participant_columns(manifest: DatasetManifest, participant: str, labelled: bool = False,
                        where: Path | str = MANIFEST) -> tuple[str, ...]:
    """The columns ``participant``'s file must have: BASE less its ``channels_missing`` (+ LABELS)."""
    lacking = manifest.participants.get(participant, {}).get("channels_missing", ())
    try:
        return schema.required_columns(lacking, labelled)
    except (TypeError, ValueError) as exc:
        raise HhiError(f"{where}: participants.{participant}.channels_missing: {exc}") from None


def _validate_written(frame: pd.DataFrame, where: Path | str, required: Iterable[str], manifest: DatasetManifest,
                      participant: str) -> None:
    """Check a frame about to be written: every row's recording; the labels of the trials not void."""
    required = list(required)
    void = void_rows(frame, manifest, participant)
    if not void.any():
        validate_frame(frame, where, required, participant, manifest.sample_rate_hz)
        return
    validate_frame(frame, where, [c for c in required if c not in schema.LABELS], participant, manifest.sample_rate_hz)
    if not void.all():
        validate_frame(frame.loc[~void], where, required, participant, manifest.sample_rate_hz)


def dataset_lock_path(directory: str | os.PathLike) -> Path:
    """The lock file of a dataset: beside its folder, so it also guards a dataset not yet created."""
    directory = Path(directory).resolve()
    return directory.with_name(f".{directory.name}.lock")


class _DatasetLock(StoreLock):
    """hhi_ml.locks' flock (released by the kernel if its holder dies), on a dataset's lock file."""

    def __init__(self, directory: str | os.PathLike):
        directory = Path(directory).resolve()
        super().__init__(str(directory), "dataset", directory.parent)
        self.path = dataset_lock_path(directory)


@contextmanager
def dataset_lock(directory: str | os.PathLike, timeout_s: float | None = None, poll_s: float = 0.1):
    """Hold the dataset's exclusive lock for a read-modify-write of its manifest (and files).

    Another import or labelling of the same dataset waits (up to ``timeout_s``, default
    :data:`LOCK_TIMEOUT_S`) instead of overwriting what this one writes; past it, the waiting
    command stops with a one-line error. Not re-entrant: a holder must not take it again.
    """
    timeout_s = LOCK_TIMEOUT_S if timeout_s is None else timeout_s
    lock = _DatasetLock(directory)
    if not lock.acquire(timeout_s, poll_s):
        raise HhiError(f"{directory}: another import or labelling is writing this dataset ({lock.owner()}, "
                       f"lock {lock.path}); waited {timeout_s:g} s — run again when it has finished")
    try:
        yield lock
    finally:
        lock.release()


def _write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _stage_parquet(frame: pd.DataFrame, target: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        frame.to_parquet(tmp, index=False)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def write_dataset(
    directory: str | os.PathLike,
    manifest: DatasetManifest,
    frames: Mapping[str, pd.DataFrame],
    *,
    overwrite: bool = False,
    extras: Mapping[str, str] | None = None,
) -> Path:
    """Write a whole new dataset: staged in a sibling directory, then swapped in.

    An existing dataset is replaced only if ``overwrite`` is true; until the swap the old one is
    untouched, so a failure at any point leaves it intact. ``extras`` are text files (name →
    content, e.g. an import report) staged with the dataset.
    """
    directory = Path(directory).resolve()
    if directory.exists() and any(directory.iterdir()) and not overwrite:
        raise HhiError(f"{directory}: already holds a dataset; pass dataset.overwrite=true to replace it")
    directory.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".tmp", dir=directory.parent))
    try:
        for participant, frame in frames.items():
            _validate_written(frame, f"{participant} (being written)", participant_columns(manifest, participant),
                              manifest, participant)
            frame.to_parquet(participant_path(staging, participant), index=False)
        for name, text in (extras or {}).items():
            (staging / name).write_text(text)
        _write_json_atomic(staging / MANIFEST, manifest.to_json())
        if directory.exists():
            retired = directory.with_name(f".{directory.name}.old")
            shutil.rmtree(retired, ignore_errors=True)
            os.replace(directory, retired)
            os.replace(staging, directory)
            shutil.rmtree(retired, ignore_errors=True)
        else:
            os.replace(staging, directory)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return directory


def update_dataset(
    directory: str | os.PathLike,
    manifest: DatasetManifest,
    frames: Mapping[str, pd.DataFrame],
    required: Iterable[str] = schema.BASE,
    *,
    extras: Mapping[str, str] | None = None,
) -> None:
    """Replace (or add) some participants' files and the manifest in place.

    All new files are staged first; only when every one is written are they renamed over the
    old ones, and the manifest last, so readers never see a manifest promising what is not there.
    Files of participants not in ``frames`` are not touched. ``required`` is checked less each
    participant's ``channels_missing``; ``extras`` are text files staged and renamed likewise.
    """
    directory = Path(directory)
    required = tuple(required)
    staged: list[tuple[Path, Path]] = []
    try:
        for participant, frame in frames.items():
            target = participant_path(directory, participant)
            lacking = set(manifest.participants.get(participant, {}).get("channels_missing", ()))
            _validate_written(frame, f"{target} (being written)", [c for c in required if c not in lacking],
                              manifest, participant)
            staged.append((_stage_parquet(frame, target), target))
        for name, text in (extras or {}).items():
            with atomic_path(directory / (name + ".staged")) as tmp:
                tmp.write_text(text)
            staged.append((directory / (name + ".staged"), directory / name))
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, target in staged:
        os.replace(tmp, target)
    _write_json_atomic(directory / MANIFEST, manifest.to_json())


def dataset_hash(directory: str | os.PathLike) -> str:
    """A content hash of a dataset's files (manifest and Parquet), for run provenance."""
    directory = Path(directory).resolve()
    files = sorted(directory.glob("*.parquet")) + [directory / MANIFEST]
    # a grid hashes the same files for every job: reuse the hash while no file has changed
    stamp = tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in files)
    return _hash_files(str(directory), stamp)


@functools.lru_cache(maxsize=8)
def _hash_files(directory: str, stamp: tuple) -> str:
    import hashlib

    directory = Path(directory)
    digest = hashlib.sha256()
    for path in sorted(directory.glob("*.parquet")) + [directory / MANIFEST]:
        digest.update(path.name.encode())
        with open(path, "rb") as handle:
            for chunk in iter(lambda: handle.read(1 << 20), b""):
                digest.update(chunk)
    return digest.hexdigest()[:16]
