"""Write an import: a new dataset, or named participants added to (replaced in) an existing one.

Everything is staged and renamed by the dataset writers, so a failed import leaves what was
there; other participants' files are never rewritten (byte for byte as they were). Nothing
hashed (``dataset.json``, the Parquet files) holds a wall-clock time or an absolute path, so
importing the same files twice gives the same dataset hash; the import reports sit beside
them and are not part of the hash.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from hhi_ml import __version__
from hhi_ml.dataset.io import MANIFEST, DatasetManifest, dataset_lock, read_manifest, update_dataset, write_dataset
from hhi_ml.dataset.schema import BASE, LABELS
from hhi_ml.errors import HhiError
from hhi_ml.importers.assemble import Assembly
from hhi_ml.importers.report import REPORT_JSON, REPORT_MD, render_markdown

GENERATOR = f"hhi_ml.importers {__version__}"


def file_hashes(files: list[str | Path], root: Path) -> dict[str, str]:
    """Content hashes of the input files, keyed by their path relative to the input."""
    root = root if root.is_dir() else root.parent
    out = {}
    for f in sorted({Path(f) for f in files}):
        try:
            name = str(f.resolve().relative_to(root.resolve()))
        except ValueError:
            name = f.name
        digest = hashlib.sha256()
        with open(f, "rb") as handle:
            for chunk in iter(lambda: handle.read(1 << 20), b""):
                digest.update(chunk)
        out[name] = "sha256:" + digest.hexdigest()
    return out


def _existing_report(directory: Path) -> dict:
    try:
        data = json.loads((directory / REPORT_JSON).read_text())
        return data if isinstance(data, dict) and isinstance(data.get("participants"), dict) else {}
    except (OSError, json.JSONDecodeError):
        return {}


def write_import(directory: str | Path, assembly: Assembly, *, fmt: str, provenance: dict, sample_rate_hz: float,
                 labelling: dict | None, overwrite: bool = False, started: str | None = None) -> tuple[Path, bool]:
    """Write ``assembly`` into ``directory``; returns (directory, whether the dataset is new).

    The manifest is read, changed and written under the dataset's lock: an import of other
    participants into the same dataset at the same time waits, then adds to what this one wrote.
    """
    directory = Path(directory)
    with dataset_lock(directory):
        return _write_import(directory, assembly, fmt=fmt, provenance=provenance, sample_rate_hz=sample_rate_hz,
                             labelling=labelling, overwrite=overwrite, started=started)


def _write_import(directory: Path, assembly: Assembly, *, fmt: str, provenance: dict, sample_rate_hz: float,
                  labelling: dict | None, overwrite: bool, started: str | None) -> tuple[Path, bool]:
    for pid, meta in assembly.meta.items():
        meta["provenance"] = provenance
    existing = (directory / MANIFEST).is_file() and not overwrite
    if existing:
        manifest = read_manifest(directory)
        if abs(manifest.sample_rate_hz - sample_rate_hz) > 1e-9:
            raise HhiError(f"{directory / MANIFEST}: sample_rate_hz {manifest.sample_rate_hz:g}, but this import makes "
                           f"{sample_rate_hz:g} Hz; set pipeline.sample_rate_hz={manifest.sample_rate_hz:g}")
        labelled_before = manifest.labelled
        for pid, meta in assembly.meta.items():
            manifest.participants[pid] = meta
        manifest.labelled = labelled_before and assembly.labelled
        if assembly.labelled and labelled_before and labelling and manifest.labelling.get("source") != "imported":
            # our labels for the others, the recording's own for these: say which are which
            manifest.labelling.setdefault("imported_participants", [])
            manifest.labelling["imported_participants"] = sorted(
                set(manifest.labelling["imported_participants"]) | set(assembly.meta))
        if manifest.provenance.get("source") == "simulator":  # `simulate` may then no longer replace it
            manifest.provenance["source"] = "simulator+import"
    else:
        if directory.exists() and any(directory.iterdir()) and not overwrite:
            raise HhiError(f"{directory}: not empty and not a dataset (no {MANIFEST}); expected a dataset or a new folder")
        manifest = DatasetManifest(sample_rate_hz=float(sample_rate_hz), participants=dict(assembly.meta),
                                   provenance={"source": "import", "generator": GENERATOR},
                                   labelled=assembly.labelled, labelling=dict(labelling or {}) if assembly.labelled else {})
    report = {} if not existing else _existing_report(directory)
    report.setdefault("participants", {})
    for pid, entry in assembly.report.items():
        report["participants"][pid] = {**entry, "format": fmt, "provenance": provenance}
    report["participants"] = dict(sorted(report["participants"].items()))
    report["last_import"] = {"format": fmt, "participants": sorted(assembly.report), "started": started,
                             "generator": GENERATOR}
    extras = {REPORT_JSON: json.dumps(report, indent=2, default=_json) + "\n",
              REPORT_MD: render_markdown(report, manifest)}
    required = BASE + (LABELS if assembly.labelled else ())
    if existing:
        update_dataset(directory, manifest, assembly.frames, required=required, extras=extras)
    else:
        write_dataset(directory, manifest, assembly.frames, overwrite=overwrite, extras=extras)
    return directory, not existing


def _json(value):
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
