"""A study-sized tiny cohort: 2 participants × 3 blocks (a block split needs three), labelled, in a
folder whose name has a space and a comma (every override a study builds must quote it)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def blocks_dataset(tmp_path_factory):
    from cohorts import write_labelled
    from hhi_ml.sim.cohort import simulate_cohort

    manifest, frames = simulate_cohort(participants=2, blocks=3, seed=7)
    return write_labelled(tmp_path_factory.mktemp("blocks") / "my data, v2" / "ds", manifest, frames)
