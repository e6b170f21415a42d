"""The simulator's calibration (issue 12): the labels' window statistics sit in the study's ranges."""

from __future__ import annotations

import pytest

from hhi_ml.describe import window_signature
from hhi_ml.robot.labelling import label_frame
from hhi_ml.sim.cohort import simulate_cohort
from hhi_ml.study.published import APPENDIX_A


def _study_range(key: str) -> tuple[float, float]:
    values = [row[key] for row in APPENDIX_A.values()]
    return min(values), max(values)


@pytest.fixture(scope="module")
def signatures():
    """Two participants × two blocks of the default seed, labelled as `hhi-ml label` does."""
    _, frames = simulate_cohort(participants=2, blocks=2, seed=0)
    return {pid: window_signature(label_frame(frame)[0]) for pid, frame in frames.items()}


@pytest.mark.parametrize("name, key", [("v mean", "v_mean"), ("v std", "v_std"), ("ω std", "omega_std")])
def test_each_participant_sits_in_the_study_range(signatures, name, key):
    # before the calibration ω's std was 0.93–1.06 rad/s against the study's 1.36–2.47
    lo, hi = _study_range(key)
    for pid, sig in signatures.items():
        assert lo <= sig[name] <= hi, (pid, name, sig[name], (lo, hi))


def test_omega_mean_is_the_studys_within_the_sampling_noise_of_eight_trials(signatures):
    # The study's two participants give 0.15 and 0.16; a participant's mean over 8 trials varies
    # by about ±0.025 rad/s (the gait's heading swing where a trial enters and leaves the window).
    # Before the calibration the paths' turns put it at 0.05–0.07.
    lo, hi = _study_range("omega_mean")
    for pid, sig in signatures.items():
        assert lo - 0.05 <= sig["ω mean"] <= hi + 0.05, (pid, sig["ω mean"])
