"""``hhi-ml eval model=<uri> data.participant=P…``: score a stored decoder on a participant's data.

On the decoder's own participant (``subset=auto``) it is scored on the held-out test trials of
its own split, rebuilt from its provenance; on anyone else's data, on all their trials.
"""

from __future__ import annotations

from pathlib import Path

import mlflow
from omegaconf import DictConfig

from hhi_ml.config import to_primitive
from hhi_ml.dataset.io import dataset_hash, read_manifest, resolve_participants
from hhi_ml.errors import HhiError
from hhi_ml.metrics import regression_metrics
from hhi_ml.models.datamodule import TwistDataModule
from hhi_ml.tracking.models import load_decoder
from hhi_ml.tracking.runs import configure, resolve_model_uri, tracked_run

SUBSETS = ("auto", "test", "all")


def score(decoder, dataset_dir: str, participant: str, subset: str = "auto") -> tuple[dict, int, str]:
    """(metrics, samples scored, subset used) of a decoder on one participant's labelled data."""
    if subset not in SUBSETS:
        raise HhiError(f"subset={subset!r}: expected one of {', '.join(SUBSETS)}")
    own = decoder.provenance.get("participant") == participant
    used = ("test" if own else "all") if subset == "auto" else subset
    split = decoder.provenance.get("split") if used == "test" else None
    dm = TwistDataModule(dataset_dir, participant, list(decoder.inputs), list(decoder.outputs), decoder.delay_ms,
                         decoder.history_ms, window=bool(decoder.provenance.get("window", True)),
                         split=split or {"kind": "trial"}, scale_inputs=decoder.scale_inputs)
    dm.setup()
    if abs(dm.sample_rate_hz - decoder.sample_rate_hz) > 1e-9:
        raise HhiError(f"{dataset_dir}: sample rate {dm.sample_rate_hz:g} Hz, but the decoder was trained at "
                       f"{decoder.sample_rate_hz:g} Hz (its delay and history are in samples of that rate)")
    part = dm.test if used == "test" else dm.all
    return regression_metrics(part.targets, decoder.predict(part.inputs), decoder.outputs), len(part), used


def run(cfg: DictConfig) -> str:
    uri = resolve_model_uri(cfg.model_uri)
    experiment_id = configure(cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment)
    decoder = load_decoder(uri)
    directory = Path(cfg.dataset.dir)
    participant = resolve_participants(read_manifest(directory), [str(cfg.data.participant)], f"data.participant in {directory}")[0]
    metrics, n, used = score(decoder, str(directory), participant, str(cfg.subset))
    trained_on = decoder.provenance.get("participant", "unknown")
    tags = {"participant": participant, "trained_on": trained_on, "model": decoder.model.get("name"),
            "inputs": "+".join(decoder.inputs), "delay_ms": decoder.delay_ms, "question": cfg.question,
            "split": used, "model_uri": uri, "dataset_hash": dataset_hash(directory)}
    with tracked_run(experiment_id, f"eval-{trained_on}-on-{participant}", tags, params=to_primitive(cfg)) as run:
        mlflow.log_metrics({**metrics, "n_scored": n})
    print(f"{decoder.model.get('name')} trained on {trained_on}, scored on {participant} ({used}, {n} samples): "
          + "  ".join(f"{k.removeprefix('test_')}={v:.3f}" for k, v in metrics.items()))
    print(f"run_id={run.info.run_id}")
    return run.info.run_id
