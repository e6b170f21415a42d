"""``hhi-ml label``: add robot velocity labels to a canonical dataset, in place and atomically.

A trial the labeller cannot label (a path that never moves faster than v_min, too short, not
finite) is voided with its cause in ``dataset.json`` (``participants.<id>.void_trials``) and the
others are labelled; only a dataset with no labellable trial at all is an error.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from hhi_ml.config import to_primitive
from hhi_ml.dataset.io import dataset_lock, read_manifest, read_participant, resolve_participants, update_dataset
from hhi_ml.dataset.schema import BASE, LABELS
from hhi_ml.errors import HhiError
from hhi_ml.robot.labelling import label_participant, labelling_options  # labelling_options: also imported from here


def run(cfg: DictConfig) -> Path:
    directory = Path(cfg.dataset.dir)
    options = labelling_options(cfg.robot)
    read_manifest(directory)  # a wrong dataset.dir is named before any lock file is made beside it
    # read-modify-write of dataset.json: an import into this dataset meanwhile would be lost
    with dataset_lock(directory):
        return _label(cfg, directory, options)


def _label(cfg: DictConfig, directory: Path, options: dict) -> Path:
    manifest = read_manifest(directory)
    participants = resolve_participants(manifest, cfg.dataset.participants, f"dataset.participants in {directory}")
    started = time.perf_counter()
    labelled, voided = {}, {}
    for pid in participants:
        frame = read_participant(directory, pid, manifest=manifest, include_void=True)  # a void trial is retried
        cuts: dict[str, str] = {}  # trials whose walk turns back along X: their window cut along s
        try:
            labelled[pid], mse, void = label_participant(frame, notes=cuts, **options)
        except HhiError as exc:
            raise HhiError(f"{directory / (pid + '.parquet')}: {exc}") from None
        meta = manifest.participants[pid]
        meta["tracking_mse_m2"] = mse
        meta["window_samples"] = int(labelled[pid]["window"].sum())
        meta.pop("void_trials", None)
        meta.pop("window_by_arc", None)
        if cuts:
            meta["window_by_arc"] = cuts
        if void:
            meta["void_trials"] = {key: f"labelling: {cause}" for key, cause in void.items()}
            voided.update({f"{pid} block {k.replace('-', ' trial ')}": cause for k, cause in void.items()})
        print(_summary(pid, labelled[pid], mse, void, cfg)
              + (f"; {len(cuts)} trials turn back along X, their window cut along the arc length s "
                 f"(dataset.json window_by_arc)" if cuts else ""))
    if not any(manifest.participants[p].get("tracking_mse_m2") for p in participants):
        first = "; ".join(f"{where}: {cause}" for where, cause in list(voided.items())[:3])
        raise HhiError(f"{directory}: no trial can be labelled ({len(voided)} void: {first}"
                       f"{'; …' if len(voided) > 3 else ''}); nothing written")
    unlabelled = [p for p in manifest.participants if p not in labelled]
    if unlabelled and not manifest.labelled:
        raise HhiError(f"dataset.participants: labelling only {', '.join(participants)} would leave "
                       f"{', '.join(unlabelled)} unlabelled; label all of them (dataset.participants=all)")
    manifest.labelled = True
    manifest.labelling = to_primitive(cfg.robot)
    update_dataset(directory, manifest, labelled, required=BASE + LABELS)
    print(f"labelled {len(labelled)} participants in {time.perf_counter() - started:.1f} s → {directory}"
          + (f"; {len(voided)} trials void (listed in dataset.json, left out of training)" if voided else ""))
    return directory


def _summary(pid: str, frame, mse: dict, void: dict, cfg: DictConfig) -> str:
    """One line per participant: its trials, the void ones with their cause, the window's labels."""
    void_text = "".join(f"; block {k.replace('-', ' trial ')} void: {cause}" for k, cause in void.items())
    trials = f"{pid}: {len(mse)} trials labelled"
    if not mse:
        return f"{trials}, every trial void{void_text}"
    window = frame["window"].to_numpy()
    if not window.any():  # a short (e.g. imported) recording: say so, not "nan±nan"
        return (f"{trials}, the learning window is empty (no trial reaches robot.window.lo={cfg.robot.window.lo} m "
                f"along the walking axis); train on it with data.window=false{void_text}")
    v, w = frame.loc[window, "v"], frame.loc[window, "omega"]
    return (f"{trials}, window {int(window.sum())} samples, v {v.mean():.2f}±{v.std():.2f} m/s, "
            f"ω {w.mean():.2f}±{w.std():.2f} rad/s, tracking MSE median {np.median(list(mse.values())):.2e} m²"
            f"{void_text}")
