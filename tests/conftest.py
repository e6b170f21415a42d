"""Shared fixtures: tiny simulated cohorts, written once per session."""

from __future__ import annotations

import pytest

from hhi_ml.dataset.io import write_dataset
from hhi_ml.sim.cohort import simulate_cohort


@pytest.fixture(scope="session")
def tiny_cohort():
    """(manifest, frames) of 2 participants × 1 block, seed 7."""
    return simulate_cohort(participants=2, blocks=1, seed=7)


@pytest.fixture()
def tiny_dataset(tiny_cohort, tmp_path):
    """A fresh on-disk copy of the tiny cohort (unlabelled), safe to modify."""
    manifest, frames = tiny_cohort
    return write_dataset(tmp_path / "ds", manifest, {k: v.copy() for k, v in frames.items()})
