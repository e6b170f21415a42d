"""Q2's dead time in the study: results.json keys, the report's sections, the best shift taken apart."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hhi_ml.config import compose, override
from hhi_ml.study import q2_dead_time as Q


def test_the_controller_lag_is_what_a_step_through_the_labeller_shows():
    """Kanayama with the reference's own v_r, ω_r fed forward adds no lag; a wheel-acceleration
    limit makes the robot reach a step late, and the measure says by how much."""
    free = Q.controller_lag_ms(Q.labeller_options({}), 100.0)
    assert abs(free["v"]) < 5.0 and abs(free["omega"]) < 5.0
    limited = Q.controller_lag_ms(Q.labeller_options({"wheel_accel_max": 20.0}), 100.0)
    # at 20 rad/s² on 3 cm wheels (0.6 m/s²) half of 1.2 m/s takes 1 s; the position error pulls a little sooner
    assert 800.0 < limited["v"] < 1000.0 and limited["omega"] > 50.0


def test_the_linear_shift_lag_finds_a_known_delay():
    rng = np.random.default_rng(0)
    wrench = [rng.normal(size=(600, 6)) for _ in range(3)]
    velocity = [np.column_stack([np.roll(w[:, 2], 7), np.roll(w[:, 0], 12)]) for w in wrench]  # 70 and 120 ms later
    np.testing.assert_allclose(Q.shift_lags_ms(wrench, velocity, 100.0), [70.0, 120.0], atol=0.5)


def test_agreement_with_the_truth():
    a = Q.agreement([50.0, 80.0, 120.0, None], [55.0, 70.0, 130.0, 90.0])
    assert a == {"median_abs_error_ms": 10.0, "spearman": 1.0, "n": 3}
    assert Q.agreement([50.0, 80.0, 120.0], [0.0, 0.0, 0.0])["spearman"] is None  # constant: undefined


def test_an_imported_participant_is_resampled_by_blocks_a_simulated_one_by_trials():
    """One alignment lag per block moves all of a block's trials together on imported data."""
    import pandas as pd

    frame = pd.DataFrame({"block": [1, 1, 1, 2, 2, 3], "trial": [1, 1, 2, 1, 2, 4]})
    imported = {"provenance": {"format": "motive_daq"}, "blocks": 3}
    assert Q.resampling_units(frame, imported) == [1, 1, 2, 2, 3]  # per trial, in the frame's order
    assert Q.resampling_units(frame, {"truth": {"delay_ms": 80.0}}) is None  # simulated: trials
    assert Q.resampling_units(frame, imported, "trial") is None
    assert Q.resampling_units(frame, {"truth": {}}, "block") == [1, 1, 2, 2, 3]
    with pytest.raises(Exception, match=r"study.q2.dead_time.resample=blocks: expected auto, block, trial"):
        Q.resampling_units(frame, imported, "blocks")


def test_coverage_counts_the_intervals_that_hold_the_truth():
    c = Q.coverage([50.0, 80.0, 120.0, None], [[45.0, 60.0], [81.0, 90.0], [100.0, 120.0], [0.0, 1.0]])
    assert c == {"covered": 2, "n": 3, "median_width_ms": 15.0}
    assert Q.coverage([None], [[1.0, 2.0]])["n"] == 0


def spearman(a, b) -> float:
    """Rank correlation, written out (no ties in these data): Pearson's r of the ranks."""
    ranks = [np.argsort(np.argsort(x)).astype(float) for x in (a, b)]
    return float(np.corrcoef(*ranks)[0, 1])


@pytest.fixture(scope="module")
def q2_study(tmp_path_factory):
    from hhi_ml.commands import study
    from hhi_ml.commands.label import labelling_options
    from hhi_ml.dataset.io import read_manifest, update_dataset, write_dataset
    from hhi_ml.dataset.schema import BASE, LABELS
    from hhi_ml.robot.labelling import label_frame
    from hhi_ml.sim.cohort import simulate_cohort

    root = tmp_path_factory.mktemp("q2dt")
    manifest, frames = simulate_cohort(participants=3, blocks=1, seed=7, follower_tracking=True)
    directory = write_dataset(root / "ds", manifest, frames)
    robot = compose("label").robot
    options = labelling_options(robot)
    labelled = {pid: label_frame(frame, **options)[0] for pid, frame in frames.items()}
    manifest = read_manifest(directory)
    manifest.labelled = True
    manifest.labelling = {k: (dict(v) if hasattr(v, "items") else v) for k, v in robot.items()}
    update_dataset(directory, manifest, labelled, required=BASE + LABELS)
    cfg = compose("study", [override("dataset.dir", str(directory)), override("paths.root_dir", str(root)),
                            override("tracking.uri", f"sqlite:///{root}/mlflow.db"), "model=mean", "experiment=q2",
                            "study.q2.coarse_ms=[0,100]", "study.q2.folds=2", "study.n_jobs=1",
                            "study.q2.dead_time.n_boot=30"])
    path = study.run(cfg)
    return path.read_text(), json.loads((path.parent / "results.json").read_text())["q2"], manifest, path.parent


SAMPLE_MS = 10.0  # the cohort's 100 Hz: the follower's body is seen once per 10 ms
ERROR_MS = 2 * SAMPLE_MS  # an estimate of the follower's dead time within two samples of the truth


def test_results_hold_each_participant_s_dead_time_interval_and_source(q2_study):
    """Against the simulator's truth (dataset.json), not against the estimator's own numbers.

    Measured (seed 7): truths 136, 66, 92 ms; estimates off by 0.4, 2.5, 1.3 ms; 95 % intervals at
    most 22 ms wide, each within 0.3 ms of the truth. The bounds are looser so that another
    estimator (issue 22) is held to the truth, not to these figures."""
    _, results, manifest, _ = q2_study
    errors = []
    for p, meta in manifest.participants.items():
        r, truth = results[p], meta["truth"]["delay_ms"]
        assert r["true_delay_ms"] == truth
        lo, hi = r["dead_time_interval"]
        assert abs(r["dead_time_ms"] - truth) <= ERROR_MS, (p, r["dead_time_ms"], truth)
        assert lo - SAMPLE_MS <= truth <= hi + SAMPLE_MS and hi - lo <= 5 * SAMPLE_MS, (p, lo, hi, truth)
        errors.append(abs(r["dead_time_ms"] - truth))
        assert r["dead_time_source"] == "follower_body"
        assert r["handle_dead_time_ms"] is not None and r["fir_onset_ms"] is not None
        assert set(r["shift_lags_ms"]) == {"v", "omega"}
        assert {"labels", "handle", "follower", "true_response"} <= set(r["shift_lags_ms"]["omega"])
    summary = results["dead_time"]
    assert summary["sources"] == ["follower_body"] and summary["estimate"]["n"] == 3
    estimate = summary["estimate"]
    assert estimate["median_abs_error_ms"] == pytest.approx(float(np.median(errors)))  # of the errors above
    assert estimate["median_abs_error_ms"] <= SAMPLE_MS
    truths = [m["truth"]["delay_ms"] for m in manifest.participants.values()]
    estimates = [results[p]["dead_time_ms"] for p in manifest.participants]
    # the truths are 26 ms and more apart: estimates within a sample or two keep their order (n = 3: ρ = 1)
    assert estimate["spearman"] == pytest.approx(spearman(truths, estimates)) and estimate["spearman"] > 0.99
    assert set(summary["controller_lag_ms"]) == {"v", "omega"}
    assert results["rank_correlation"]["dead_time"] == summary["estimate"]["spearman"]


def test_the_report_shows_the_estimate_the_handle_only_scatter_and_the_decomposition(q2_study):
    report, results, _, out = q2_study
    assert "### The follower's dead time" in report and "### What the best shift is made of" in report
    e = results["dead_time"]["estimate"]
    assert f"off by a median {e['median_abs_error_ms']:.1f} ms, Spearman ρ {e['spearman']:+.2f} (n = 3)" in report
    assert "from the handle the delay is not identifiable" in report
    r = results["P01"]
    lo, hi = r["dead_time_interval"]
    alt = r["dead_time_alt"]  # the quick profile: the other estimator's estimate, no interval
    assert r["dead_time_method"] == "hammerstein" and alt["method"] == "kernel" and alt["dead_time_interval"] is None
    assert (f"| P01 | {round(r['true_delay_ms'])} | {round(r['dead_time_ms'])} [{round(lo)}, {round(hi)}] | "
            f"{round(alt['dead_time_ms'])} | follower_body |") in report
    assert "**Headline: `hammerstein`**" in report
    # the robustness table of a simulated cohort: each estimator against the truth, with its coverage
    rob = results["dead_time"]["robustness"]
    assert list(rob) == ["hammerstein", "kernel"] and rob["hammerstein"]["n"] == 3
    covered = sum(lo <= results[p]["true_delay_ms"] <= hi for p in ("P01", "P02", "P03")
                  for lo, hi in [results[p]["dead_time_interval"]])
    assert rob["hammerstein"]["covered"] == covered and rob["kernel"]["covered"] is None  # no kernel intervals
    assert (f"| hammerstein (headline) | {round(rob['hammerstein']['median_abs_error_ms'])} | "
            f"{rob['hammerstein']['spearman']:+.2f} | {covered} of 3 |") in report
    assert "on this cohort's follower family (`first_order`" in report
    assert (out / "figures" / "q2_dead_time.png").is_file()


@pytest.mark.parametrize("source, message", [
    ("follower_body", r"study.q2.dead_time.source=follower_body: P01, P02 in .* have no follower_X, follower_Y, "
                      r"follower_heading columns; expected the follower's body"),
    ("trunk", r"study.q2.dead_time.source=trunk: expected auto, follower_body or handle"),
])
def test_a_source_the_data_cannot_give_is_refused_before_anything_trains(labelled_dataset, tmp_path, source, message):
    from hhi_ml.commands import study
    from hhi_ml.errors import HhiError

    cfg = compose("study", [override("dataset.dir", str(labelled_dataset)), override("paths.root_dir", str(tmp_path)),
                            override("tracking.uri", f"sqlite:///{tmp_path}/mlflow.db"), "model=mean",
                            "experiment=q2", f"study.q2.dead_time.source={source}"])
    with pytest.raises(HhiError, match=message):
        study.run(cfg)
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    experiments = [e.experiment_id for e in client.search_experiments()]
    assert not client.search_runs(experiments, "tags.role = 'child'")  # no decoder was trained
