"""``make bench ARGS=dead_time``.

Q2's dead-time estimator (study/dead_time.py) against the truth on the default cohort with
the follower's body tracked: per participant, median abs error, Spearman; targets ≤ 15 ms, ≥ 0.9."""

from __future__ import annotations

import time


def run() -> None:
    import numpy as np

    from hhi_ml.sim.cohort import simulate_cohort
    from hhi_ml.study.dead_time import participant_dead_time
    from hhi_ml.study.q2_dead_time import agreement

    manifest, frames = simulate_cohort(participants=6, blocks=6, seed=0, follower_tracking=True)
    rate = manifest.sample_rate_hz
    for source in ("follower_body", "handle"):
        truth, estimates, seconds = [], [], []
        for pid, frame in frames.items():
            started = time.perf_counter()
            est = participant_dead_time(frame, rate, source)
            seconds.append(time.perf_counter() - started)
            truth.append(manifest.participants[pid]["truth"]["delay_ms"])
            estimates.append(est["dead_time_ms"])
            lo, hi = est["interval"]
            print(f"dead time ({source}) {pid}: true {truth[-1]:.0f} ms, estimate {est['dead_time_ms']:.1f} ms "
                  f"[{lo:.1f}, {hi:.1f}] ({est['n_trials']} trials, {seconds[-1]:.2f} s)")
        a = agreement(truth, estimates)
        rho = "n/a" if a["spearman"] is None else f"{a['spearman']:.3f}"
        print(f"dead time ({source}): median abs error {a['median_abs_error_ms']:.1f} ms, Spearman {rho} "
              f"(n = {a['n']}; targets ≤ 15 ms, ≥ 0.9 from the follower's body); "
              f"{np.median(seconds):.2f} s per participant")
