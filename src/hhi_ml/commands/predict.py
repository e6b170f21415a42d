"""``hhi-ml predict model=<uri>``: a stored decoder's twist for every sample of a dataset."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from omegaconf import DictConfig

from hhi_ml.dataset.io import read_manifest, read_participant, resolve_participants
from hhi_ml.io_utils import atomic_path
from hhi_ml.tracking.models import load_decoder
from hhi_ml.tracking.runs import configure, resolve_model_uri


def run(cfg: DictConfig) -> Path:
    configure(cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment)
    decoder = load_decoder(resolve_model_uri(cfg.model_uri))
    directory = Path(cfg.dataset.dir)
    manifest = read_manifest(directory)
    parts = []
    for pid in resolve_participants(manifest, cfg.dataset.participants, f"dataset.participants in {directory}"):
        frame = read_participant(directory, pid, labelled=manifest.labelled, manifest=manifest)
        keep = ["participant", "block", "trial", "time", *[c for c in decoder.outputs if c in frame]]
        if "window" in frame:
            keep.append("window")
        predictions = decoder.predict_frame(frame, learning_window=bool(cfg.window))
        parts.append(pd.concat([frame[keep], predictions], axis=1).dropna(subset=list(predictions.columns)))
    out = Path(cfg.out)
    with atomic_path(out) as tmp:
        pd.concat(parts, ignore_index=True).to_parquet(tmp, index=False)
    print(f"wrote {sum(len(p) for p in parts)} predictions of {', '.join(decoder.outputs)} → {out}")
    return out
