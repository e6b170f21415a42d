"""Canonical dataset: schema, validation, atomic reading and writing."""

from hhi_ml.dataset.io import (
    DatasetManifest,
    read_manifest,
    read_participant,
    resolve_participants,
    write_dataset,
    update_dataset,
)
from hhi_ml.dataset.schema import BASE, LABELS, TWIST, WRENCH

__all__ = [
    "BASE",
    "LABELS",
    "TWIST",
    "WRENCH",
    "DatasetManifest",
    "read_manifest",
    "read_participant",
    "resolve_participants",
    "update_dataset",
    "write_dataset",
]
