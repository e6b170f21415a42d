"""``hhi-ml import``: raw recordings into the canonical dataset, with an import report.

(The module is ``import_`` because ``import`` is a Python keyword; cli.py maps the verb.)
Reading is the format's reader (``importers/<format>.py``), processing the shared pipeline
(``importers/pipeline.py``), writing ``importers/store.py``; this only wires config to them.
"""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hhi_ml.config import to_primitive
from hhi_ml.errors import HhiError
from hhi_ml.importers import get_reader
from hhi_ml.importers.assemble import assemble
from hhi_ml.importers.options import pipeline_options
from hhi_ml.importers.report import REPORT_MD
from hhi_ml.importers.store import file_hashes, write_import
from hhi_ml.robot.labelling import labelling_options


def _required(cfg: DictConfig, key: str, what: str) -> str:
    value = OmegaConf.select(cfg, key, default=None, throw_on_missing=False)
    if value is None or OmegaConf.is_missing(cfg, key):
        raise HhiError(f"{key}= is required: {what}")
    return str(value)


def source_paths(input: Path, sources: list[str]) -> list[Path]:
    """The files the blocks came from (readers name them relative to the input, or by name)."""
    root = input if input.is_dir() else input.parent
    found = []
    for name in sources:
        path = Path(name)
        for candidate in (path, root / path, input):
            if candidate.is_file() and (candidate == path or candidate.name == path.name or candidate == root / path):
                found.append(candidate)
                break
        else:
            found.extend(p for p in root.rglob(path.name) if p.is_file())
    return found


def run(cfg: DictConfig) -> Path:
    fmt = str(cfg.format)
    input = Path(_required(cfg, "input", "the recording's file or folder"))
    directory = Path(_required(cfg, "dataset.dir", "the dataset folder to create or add to"))
    if not input.exists():
        raise HhiError(f"{input}: no such file or folder (input=)")
    opts = pipeline_options(to_primitive(cfg.pipeline))
    robot = labelling_options(cfg.robot)
    options = to_primitive(cfg.importer) if cfg.get("importer") is not None else {}
    started = time.perf_counter()
    blocks = get_reader(fmt).read(input, options)
    assembly = assemble(blocks, opts, participant=cfg.participant,
                        label_options={k: robot[k] for k in ("robot", "window", "window_by")})
    files = source_paths(input, sorted({s for b in blocks for s in b.source}))
    provenance = {"format": fmt, "input": input.name, "files": file_hashes(files, input),
                  "options": {"importer": options, "pipeline": to_primitive(cfg.pipeline)}}
    labelling = {"source": "imported", "format": fmt, **to_primitive(cfg.robot)}
    path, new = write_import(directory, assembly, fmt=fmt, provenance=provenance, sample_rate_hz=opts.sample_rate_hz,
                             labelling=labelling, overwrite=bool(cfg.dataset.overwrite),
                             started=_dt.datetime.now().isoformat(timespec="seconds"))
    for pid, meta in assembly.meta.items():
        counts = meta["import"]
        lags = [b["alignment"]["lag_s"] for b in assembly.report[pid]["blocks"] if "alignment" in b]
        lag_text = f", lags {', '.join(f'{x:+.2f}' for x in lags)} s" if lags else ""
        print(f"{pid}: {meta['trials']} trials ({counts['flagged_trials']} flagged), {counts['void_trials']} void, "
              f"{meta['samples']} samples{lag_text}"
              + (f", channels missing {', '.join(meta['channels_missing'])}" if meta["channels_missing"] else ""))
    for pid, entry in assembly.report.items():
        if entry.get("dropped"):
            print(f"{pid}: not written — {entry['dropped']}")
    print(f"imported {len(assembly.frames)} participants ({fmt}) in {time.perf_counter() - started:.1f} s → {path}"
          f"{'' if new else ' (added to the existing dataset)'}; report {path / REPORT_MD}")
    if not assembly.labelled:
        print(f"next: hhi-ml label dataset.dir={path}")
    return path
