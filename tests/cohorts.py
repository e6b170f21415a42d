"""A simulated cohort written as a labelled dataset, for the fixtures that need one on disk."""

from __future__ import annotations


def write_labelled(directory, manifest, frames):
    """``frames`` written at ``directory`` and labelled with the default robot (as ``hhi-ml label``)."""
    from hhi_ml.config import compose
    from hhi_ml.dataset.io import read_manifest, update_dataset, write_dataset
    from hhi_ml.dataset.schema import BASE, LABELS
    from hhi_ml.robot.labelling import label_frame, labelling_options

    directory = write_dataset(directory, manifest, frames)
    options = labelling_options(compose("label").robot)
    labelled = {pid: label_frame(frame, **options)[0] for pid, frame in frames.items()}
    manifest = read_manifest(directory)
    manifest.labelled = True
    update_dataset(directory, manifest, labelled, required=BASE + LABELS)
    return directory
