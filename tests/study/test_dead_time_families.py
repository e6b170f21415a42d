"""Q2's two dead-time estimators on followers of every family, simulated by the walker (sim/walker.py,
sim/followers.py) — data the estimators' own functions never made.

One participant of the default size (6 blocks × 4 trials, seed 11, a seed the benchmark did not use)
per family. The bounds on its signed error (estimate − truth) are the range measured over many
participants of that family, widened to the next 5 ms: a participant outside it is an estimator that
got worse than it was measured to be. ``kernel``'s: the coverage benchmark's 100 participants (`make
bench ARGS=dead_time_coverage`, seeds 1000–1049); its wide bounds are its measured spread, not a
tolerance chosen to pass. ``hammerstein``'s (first- or second-order block): its 100 participants per
family (50 cohorts × 2, seeds 1000–1049; docs/q2.md "Robustness, measured", "Now"). Its second-order
bound was +40…+105 ms (late) before the second-order block; a first-order-only fit is outside the
bound it has now.
"""

from __future__ import annotations

import pytest

from hhi_ml.sim.cohort import simulate_cohort
from hhi_ml.study.dead_time import participant_dead_time
from hhi_ml.study.dead_time_kernel import participant_kernel_dead_time

SEED = 11
#: family: {estimator: (lowest, highest) error [ms] allowed, estimate − truth}
BOUNDS = {
    "first_order": {"hammerstein": (-15, 10), "kernel": (-75, 55)},
    "second_order": {"hammerstein": (-15, 30), "kernel": (-110, 65)},
    "gait_yaw": {"hammerstein": (-15, 15), "kernel": (-140, 65)},
    "varying_delay": {"hammerstein": (-25, 10), "kernel": (-125, 55)},
    "directional": {"hammerstein": (-15, 15), "kernel": (-10, 60)},
}


@pytest.fixture(scope="module", params=list(BOUNDS))
def participant(request):
    manifest, frames = simulate_cohort(participants=1, blocks=6, seed=SEED, follower_tracking=True,
                                       follower_model=request.param)
    (pid, frame), = frames.items()
    return request.param, frame, manifest.participants[pid]["truth"]["delay_ms"], manifest.sample_rate_hz


def test_each_estimator_holds_its_measured_error_on_every_family(participant):
    family, frame, truth, rate = participant
    estimates = {"hammerstein": participant_dead_time(frame, rate, "follower_body", n_boot=0),
                 "kernel": participant_kernel_dead_time(frame, rate, "follower_body", n_boot=0)}
    for name, est in estimates.items():
        lo, hi = BOUNDS[family][name]
        error = est["dead_time_ms"] - truth
        assert lo <= error <= hi, (family, name, truth, est["dead_time_ms"])
