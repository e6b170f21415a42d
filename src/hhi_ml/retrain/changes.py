"""Which participants need a decoder: new ones, and those whose data changed since their decoders.

A version *covers* a participant's current data when the content hash recorded with it equals
theirs: the version's ``data_hash`` tag (retrain writes it), else its run's
``participant_data_hash`` tag, else — a version registered by ``hhi-ml train
tracking.register=true`` — its run's whole-dataset ``dataset_hash`` equal to the participant's
dataset's hash now. A participant is

- ``new``: no version of ``decoder-<participant>`` yet;
- ``no-production``: versions, none holding ``production`` — trained and offered for promotion,
  unless a retrain already judged a version on these data and kept it (below the floor, or a
  person moved the alias meanwhile): then ``unchanged``, not a new version every hour;
- ``changed``: no version covers their data (new trials, relabelled, re-imported);
- ``unchanged``: some version covers their data — whether it was promoted or kept (a worse
  challenger on these data is not trained again every hour) — so nothing is done.

``retrain.force`` trains anyway. A version covering the data that was registered after this
retrain started means another retrain trained it meanwhile: unchanged, whatever the state.
"""

from __future__ import annotations

from dataclasses import dataclass

from hhi_ml.dataset.io import dataset_hash
from hhi_ml.retrain.sources import Participant
from hhi_ml.tracking import registry


@dataclass
class Status:
    train: bool
    state: str             # new | no-production | changed | forced | unchanged
    reason: str
    production: object | None = None   # the ModelVersion holding production, if any


def recorded_hash(cl, mv) -> tuple[str, str | None]:
    """("participant", hash) or ("dataset", hash) recorded with a version (("none", None) if neither)."""
    if mv.tags.get("data_hash"):
        return "participant", mv.tags["data_hash"]
    try:
        tags = cl.get_run(mv.run_id).data.tags if mv.run_id else {}
    except Exception:  # its run was deleted: nothing recorded
        tags = {}
    if tags.get("participant_data_hash"):
        return "participant", tags["participant_data_hash"]
    if tags.get("dataset_hash"):
        return "dataset", tags["dataset_hash"]
    return "none", None


def covers(cl, mv, participant: Participant) -> bool:
    if mv.tags.get("decision") == "failed":  # registered, but its comparison broke off: try again
        return False
    kind, value = recorded_hash(cl, mv)
    if kind == "participant":
        return value == participant.data_hash
    return kind == "dataset" and value == dataset_hash(participant.dataset_dir)


def status(cl, participant: Participant, *, force: bool = False, since_ms: int | None = None) -> Status:
    name = registry.model_name(participant.id)
    versions = registry.versions(cl, name) if registry.exists(cl, name) else []
    prod = registry.production(cl, name) if versions else None
    covering = [v for v in versions if covers(cl, v, participant)]
    fresh = [v for v in covering if since_ms is not None and int(v.creation_timestamp or 0) >= since_ms]
    if fresh:
        return Status(False, "unchanged", f"{name} v{fresh[-1].version} was trained on these data "
                      f"(data {participant.data_hash}) by another retrain meanwhile", prod)
    if force:
        return Status(True, "forced", "retrain.force", prod)
    if not versions:
        return Status(True, "new", f"no {name} yet", prod)
    judged = [v for v in covering if v.tags.get("decision") == "kept"]
    if prod is None and judged:
        return Status(False, "unchanged", f"{name} v{judged[-1].version} was trained on these data (data "
                      f"{participant.data_hash}) and kept: {judged[-1].tags.get('decision_reason', '?')}", prod)
    if prod is None:
        return Status(True, "no-production", f"{name} has {len(versions)} version(s), none is {registry.PRODUCTION}", prod)
    if covering:
        said = (f"{name}'s production version v{prod.version}" if any(str(v.version) == str(prod.version) for v in covering)
                else f"{name} v{covering[-1].version} (production is v{prod.version})")
        return Status(False, "unchanged", f"data {participant.data_hash} unchanged since {said}", prod)
    kind, before = recorded_hash(cl, prod)
    return Status(True, "changed", f"data {participant.data_hash} differ from those of every {name} version "
                  f"(production v{prod.version}: {kind} hash {before})", prod)
