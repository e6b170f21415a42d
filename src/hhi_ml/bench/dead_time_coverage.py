"""``make bench ARGS=dead_time_coverage``: Q2's dead time on followers of every family.

Over simulated cohorts of every follower family (``cohort.follower.model``), both estimators — the
first-order Hammerstein fit (study/dead_time.py) and the regularised impulse response's onset
(study/dead_time_kernel.py) — with the interval each reports (a bootstrap over trials; simulated
data carry no per-block alignment lag). Per family and estimator: median |error| against the truth
(dataset.json ``truth.delay_ms``; a varying delay's mean) pooled over every participant, Spearman ρ
within each cohort (the median over cohorts) and pooled, the share of 95 % intervals that contain
the truth (coverage) and their median width. Targets (issue 22), for the headline estimator:
median |error| ≤ 20 ms and ρ ≥ 0.8 on every family, ≤ 15 ms / ≥ 0.9 on first_order; coverage
90–98 % with median width ≤ 60 ms.

Options (environment): ``HHI_ML_BENCH_COVERAGE_COHORTS`` (50), ``…_PARTICIPANTS`` per cohort (6,
the default cohort's; each of 6 blocks × 4 trials), ``…_FAMILIES`` (comma-separated; all),
``…_N_BOOT`` (200; ``…_KERNEL_N_BOOT`` for the kernel's alone), ``…_SEED`` (the first cohort's seed; 1000), ``…_WORKERS`` (2), ``…_OUT`` (a JSON file for every participant's figures).
"""

from __future__ import annotations

import os
import time

PREFIX = "HHI_ML_BENCH_COVERAGE_"
ESTIMATORS = ("hammerstein", "kernel")


def _option(key: str, default: str) -> str:
    return os.environ.get(PREFIX + key, default)


def _cohort(task: tuple) -> list[dict]:
    """Simulate one cohort of ``family`` and estimate every participant's dead time both ways, on one
    BLAS thread: two workers on two cores (a forked worker keeps its parent's BLAS pool, so the
    environment variables would come too late; several threads each made ``eigh`` 10–100× slower)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return _estimates(*task)


def _estimates(family: str, seed: int, participants: int, n_boot: dict) -> list[dict]:
    from hhi_ml.sim.cohort import simulate_cohort
    from hhi_ml.study.dead_time import participant_dead_time
    from hhi_ml.study.dead_time_kernel import participant_kernel_dead_time

    manifest, frames = simulate_cohort(participants=participants, blocks=6, seed=seed, follower_tracking=True,
                                       follower_model=family)
    rate, rows = manifest.sample_rate_hz, []
    for pid, frame in frames.items():
        truth = manifest.participants[pid]["truth"]["delay_ms"]
        for name, fit in (("hammerstein", participant_dead_time), ("kernel", participant_kernel_dead_time)):
            started = time.perf_counter()
            est = fit(frame, rate, "follower_body", n_boot=n_boot[name], seed=seed)
            rows.append({"family": family, "cohort": seed, "participant": pid, "estimator": name, "truth_ms": truth,
                         "estimate_ms": est["dead_time_ms"], "interval": est["interval"],
                         "seconds": time.perf_counter() - started})
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Per family and estimator: error, ρ (within cohorts and pooled), coverage and width."""
    import numpy as np
    import pandas as pd
    from scipy.stats import spearmanr

    frame = pd.DataFrame(rows)
    out = []
    for (family, name), g in frame.groupby(["family", "estimator"], sort=False):
        error = (g["estimate_ms"] - g["truth_ms"]).abs()
        lo, hi = np.array([i[0] for i in g["interval"]]), np.array([i[1] for i in g["interval"]])
        inside = (lo <= g["truth_ms"].to_numpy()) & (g["truth_ms"].to_numpy() <= hi)
        within = [spearmanr(c["truth_ms"], c["estimate_ms"]).statistic for _, c in g.groupby("cohort")
                  if len(c) >= 3 and np.ptp(c["truth_ms"]) > 0 and np.ptp(c["estimate_ms"]) > 0]
        out.append({"family": family, "estimator": name, "participants": len(g), "cohorts": g["cohort"].nunique(),
                    "median_abs_error_ms": float(error.median()), "p95_abs_error_ms": float(error.quantile(0.95)),
                    "mean_error_ms": float((g["estimate_ms"] - g["truth_ms"]).mean()),
                    "error_range_ms": [float((g["estimate_ms"] - g["truth_ms"]).min()),
                                       float((g["estimate_ms"] - g["truth_ms"]).max())],
                    "spearman_within": float(np.median(within)) if within else None,
                    "spearman_pooled": float(spearmanr(g["truth_ms"], g["estimate_ms"]).statistic),
                    "coverage": float(inside.mean()), "median_width_ms": float(np.median(hi - lo)),
                    "seconds_per_fit": float(g["seconds"].median())})
    return out


def verdict(row: dict) -> str:
    """PASS/FAIL of one family's figures against the issue's targets."""
    err, rho = (15.0, 0.9) if row["family"] == "first_order" else (20.0, 0.8)
    rho_value = row["spearman_within"] if row["spearman_within"] is not None else row["spearman_pooled"]
    ok = (row["median_abs_error_ms"] <= err and rho_value >= rho and 0.90 <= row["coverage"] <= 0.98
          and row["median_width_ms"] <= 60.0)
    return "PASS" if ok else "FAIL"


def run() -> None:
    from concurrent.futures import ProcessPoolExecutor

    from hhi_ml.sim.followers import FOLLOWER_MODELS as MODELS

    cohorts, participants = int(_option("COHORTS", "50")), int(_option("PARTICIPANTS", "6"))
    families = [f for f in _option("FAMILIES", ",".join(MODELS)).split(",") if f]
    first, workers = int(_option("SEED", "1000")), int(_option("WORKERS", "2"))
    n_boot = {"hammerstein": int(_option("N_BOOT", "200"))}
    n_boot["kernel"] = int(_option("KERNEL_N_BOOT", str(n_boot["hammerstein"])))
    unknown = [f for f in families if f not in MODELS]
    if unknown:
        raise SystemExit(f"{PREFIX}FAMILIES: unknown {', '.join(unknown)} (have {', '.join(MODELS)})")
    tasks = [(family, first + c, participants, n_boot) for family in families for c in range(cohorts)]
    started, rows = time.perf_counter(), []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for i, part in enumerate(pool.map(_cohort, tasks), start=1):
            rows += part
            if i % max(1, len(tasks) // 10) == 0:
                print(f"dead time coverage: {i} of {len(tasks)} cohorts, {time.perf_counter() - started:.0f} s", flush=True)
    print(f"dead time coverage: {cohorts} cohorts × {participants} participants (6 blocks × 4 trials each) per family, "
          f"bootstrap draws {n_boot}, seeds {first}…{first + cohorts - 1}; {time.perf_counter() - started:.0f} s")
    out = _option("OUT", "")
    if out:  # every participant's figures, for tolerances and tables (written whole, then renamed)
        import json

        from hhi_ml.io_utils import write_text_atomic
        write_text_atomic(json.dumps(rows, indent=1), out)
    print("| family | estimator | n | median abs error [ms] | 95th pct abs error | mean error (min, max) | "
          "Spearman ρ within cohorts (pooled) | coverage of 95 % | median width [ms] | s per fit | targets |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row in summarise(rows):
        within = "n/a" if row["spearman_within"] is None else f"{row['spearman_within']:.2f}"
        lo, hi = row["error_range_ms"]
        print(f"| {row['family']} | {row['estimator']} | {row['participants']} | {row['median_abs_error_ms']:.1f} | "
              f"{row['p95_abs_error_ms']:.1f} | {row['mean_error_ms']:+.1f} ({lo:+.0f}, {hi:+.0f}) | "
              f"{within} ({row['spearman_pooled']:.2f}) | {100 * row['coverage']:.0f} % | {row['median_width_ms']:.0f} | "
              f"{row['seconds_per_fit']:.1f} | {verdict(row)} |")
