"""Q2 — do forces from 50–300 ms earlier predict today's velocity better?

The study's quantity: test R² of an instantaneous decoder against the force shift, over seeds ×
held-out-trial folds, the best shift per participant with a bootstrap interval over the held-out
trials (:func:`hhi_ml.study.delay.best_shift`), and the % change from no shift (the study's
Tables 4.5–4.8). Shifts are realised in whole samples at the dataset's rate and reported as
realised. Beyond it, the follower's dead time from wrench to body motion (:mod:`hhi_ml.study.dead_time`,
the report's part in :mod:`hhi_ml.study.q2_dead_time`) and the earlier FIR onset on the handle's
kinematics (:mod:`hhi_ml.study.delay`), each beside the simulator's true delay with the rank
correlation across participants, and the best shift taken apart.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from hhi_ml.config import override
from hhi_ml.dataset.schema import FOLLOWER, WRENCH
from hhi_ml.errors import HhiError
from hhi_ml.orchestration.grid import realise_grid
from hhi_ml.orchestration.runner import Job
from hhi_ml.study import published, q2_dead_time
from hhi_ml.study.context import Section, StudyContext, output_label
from hhi_ml.study.dead_time import SOURCES, source_of
from hhi_ml.study.delay import STATS, best_shift, dead_time, handle_kinematics
from hhi_ml.tables import to_markdown


def grids(cfg, rate_hz: float) -> tuple[list[float], list[float]]:
    """``study.q2``'s coarse and fine grids in realised ms; refuses a grid whose points share a sample."""
    coarse = realise_grid("study.q2.coarse_ms", [float(d) for d in cfg.coarse_ms], rate_hz)
    fine = ([] if cfg.fine_step_ms in (None, 0) else realise_grid(
        f"study.q2.fine_step_ms={float(cfg.fine_step_ms):g}",
        list(np.arange(0.0, float(cfg.fine_max_ms) + 1e-9, float(cfg.fine_step_ms))), rate_hz))
    return coarse, fine


def split_of(ctx: StudyContext) -> tuple[list[str], str]:
    """Q2's folds (over trials, or over blocks for a block study) and the unit its bootstrap draws."""
    if ctx.split_kind == "thesis":
        return [], "trial"
    if ctx.split_kind.startswith("block"):
        return ["data.split.kind=block_kfold"], "block"
    return ["data.split.kind=kfold"], "trial"


def delay_jobs(ctx: StudyContext, participant: str, delays, seeds, folds: int) -> list[Job]:
    split, _ = split_of(ctx)
    jobs = []
    for d in delays:
        for s in seeds:
            for f in range(folds):
                fold = [override("data.split.folds", folds), override("data.split.fold", f)] if split else \
                    [override("data.split.seed", 1000 * int(s) + f)]
                jobs.append(Job([override("data.participant", participant), override("data.delay_ms", float(d)),
                                 override("seed", int(s)), *split, *fold, *ctx.grid_tracking()],
                                {"participant": participant, "delay_ms": float(d), "seed": int(s), "fold": f}))
    return jobs


def dead_time_source(ctx: StudyContext, source: str) -> str | None:
    """``study.q2.dead_time.source``: None for auto (each participant's data decide), else checked."""
    if source == "auto":
        return None
    if source not in SOURCES:
        raise HhiError(f"study.q2.dead_time.source={source}: expected auto, {' or '.join(SOURCES)}")
    lacking = [p for p in ctx.participants if source == "follower_body" and source_of(ctx.frame(p)) != source]
    if lacking:
        raise HhiError(f"study.q2.dead_time.source=follower_body: {', '.join(lacking)} in {ctx.dataset_dir} have no "
                       f"{', '.join(FOLLOWER)} columns; expected the follower's body (cohort.follower_tracking=true, or "
                       "an import naming importer.follower_rigid_body / follower_pose_topic), or source=auto")
    return source


def headline_grid(coarse_reps: int, fine_reps: int) -> str:
    """The grid the best shift is read from: the one with more repetitions (a tie: the finer one)."""
    return "fine" if fine_reps and fine_reps >= coarse_reps else "coarse"


def trial_records(rows: pd.DataFrame, output: str) -> pd.DataFrame:
    """One row per decoder and held-out trial: delay, seed, rep (seed, fold), trial, block and the stats."""
    records = []
    for row in rows.itertuples(index=False):
        for t in row.per_trial:
            records.append({"delay_ms": row.delay_ms, "seed": row.seed, "rep": f"{row.seed}/{row.fold}",
                            "trial": t["trial"], "block": t.get("block", t["trial"]), "n": t["n"],
                            **{k: t[output][k] for k in STATS if k != "n"}})
    return pd.DataFrame(records)


def participant_dead_time(frame: pd.DataFrame, rate_hz: float, max_lag_ms: float) -> dict:
    forces, motion, trial = [], [], []
    for i, (_, g) in enumerate(frame.groupby(["block", "trial"], sort=False)):
        forces.append(g[list(WRENCH)].to_numpy(float))
        motion.append(handle_kinematics(g["time"].to_numpy(), g["X"].to_numpy(), g["Y"].to_numpy()))
        trial.append(np.full(len(g), i))
    return dead_time(np.concatenate(forces), np.concatenate(motion), np.concatenate(trial), rate_hz, max_lag_ms)


def follower_model(truth) -> str | None:
    """A simulated participant's follower family (dataset.json ``truth.follower_model``; a cohort
    simulated before the families were is first_order), None for a recording."""
    if not truth:
        return None
    return str(truth.get("follower_model", "first_order")) if "delay_ms" in truth else None


def participant_delays(task: tuple) -> tuple[dict, dict]:
    """(FIR onset, dead time and shift lags) of one participant: ``task`` = (frame, truth, options, meta),
    ``meta`` its dataset.json entry (an imported participant's bootstrap draws blocks)."""
    from threadpoolctl import threadpool_limits

    frame, truth, o, meta = task
    with threadpool_limits(1, user_api="blas"):  # the study's workers, one per core: a second BLAS thread
        return _participant_delays(frame, truth, o, meta)  # only contends (it made the kernel's eigh 10–100× slower)


def _participant_delays(frame, truth, o: dict, meta) -> tuple[dict, dict]:
    fir = participant_dead_time(frame, o["rate_hz"], o["max_lag_ms"])
    units = q2_dead_time.resampling_units(frame, meta, o["resample"])
    dt = q2_dead_time.participant(frame, o["rate_hz"], truth, o["labeller"], source=o["source"],
                                  max_delay_ms=o["max_delay_ms"], n_boot=o["n_boot"], outputs=o["outputs"],
                                  method=o["method"], units=units, alt_n_boot=o["alt_n_boot"])
    return fir, dt


def curves_plot(curves: dict, truth: dict, label: str):
    from hhi_ml import plots

    fig, ax = plots.plt.subplots(figsize=(7, 4))
    for i, (p, c) in enumerate(curves.items()):
        color = f"C{i}"
        d = np.array(c["delays_ms"])
        ax.plot(d, c["mean_r2"], "-", color=color, label=p)
        ax.fill_between(d, c["band"][0], c["band"][1], color=color, alpha=0.15)
        if truth.get(p) is not None:
            ax.axvline(truth[p], color=color, ls=":", lw=1)
    ax.set(xlabel="force shift [ms] (force taken this much earlier)", ylabel=f"pooled test R² {label}",
           title=f"R² of {label} against the force shift\n(band: 95 % bootstrap over held-out trials; dotted: true delay)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return fig


def cell(est: dict) -> str:
    """A best shift with its interval and the n behind it."""
    lo, hi = est["interval"]
    return (f"{est['best_delay_ms']:.0f} [{lo:.0f}, {hi:.0f}] "
            f"(n = {est['n_units']} {est['unit']}s × {est['repetitions']} reps)")


def run(ctx: StudyContext) -> Section:
    cfg = ctx.cfg.study.q2
    coarse, fine = grids(cfg, ctx.rate_hz)
    folds, (_, unit) = int(cfg.folds), split_of(ctx)
    coarse_seeds, fine_seeds = [int(s) for s in cfg.seeds], [int(s) for s in cfg.fine_seeds]
    dt_cfg = cfg.get("dead_time") or {}
    dt_source = dead_time_source(ctx, str(dt_cfg.get("source", "auto")))  # checked before anything trains
    jobs = []
    for p in ctx.participants:
        jobs += delay_jobs(ctx, p, coarse, coarse_seeds, folds)
        if fine:
            jobs += delay_jobs(ctx, p, fine, fine_seeds, folds)
    rows = pd.DataFrame(ctx.study.train("q2", jobs, describe="decoders over the force shift", per_trial=True))
    rows = rows.drop_duplicates(subset=["participant", "delay_ms", "seed", "fold"])
    headline = headline_grid(len(coarse_seeds) * folds, len(fine_seeds) * folds if fine else 0)
    labeller = q2_dead_time.labeller_options(ctx.manifest.labelling)
    controller = q2_dead_time.controller_lag_ms(labeller, ctx.rate_hz)
    # each participant's dead time and FIR onset: data only, so on the workers, one participant each
    options = {"rate_hz": ctx.rate_hz, "labeller": labeller, "source": dt_source, "outputs": list(ctx.outputs),
               "max_lag_ms": float(cfg.deadtime_max_lag_ms), "max_delay_ms": float(dt_cfg.get("max_delay_ms", 300.0)),
               "n_boot": int(dt_cfg["n_boot"]), "method": str(dt_cfg["method"]), "resample": str(dt_cfg["resample"]),
               "alt_n_boot": int(dt_cfg["alt_n_boot"])}
    for key, allowed in (("method", q2_dead_time.ESTIMATORS), ("resample", q2_dead_time.RESAMPLE)):
        if options[key] not in allowed:  # before the dead times run on the workers
            raise HhiError(f"study.q2.dead_time.{key}={options[key]}: expected {', '.join(allowed)}")
    # kept on Q2's parent run, keyed by participant, options, data and code: a resumed study reads them back
    people = ctx.participants
    delays = dict(zip(people, ctx.map_keyed(
        "q2", participant_delays,
        lambda i: (ctx.frame(people[i]), ctx.truth(people[i]), options, ctx.manifest.participants.get(people[i], {})),
        [{"analysis": "participant_delays", "participant": p, "options": options} for p in people])))
    results, estimates, curves = {}, [], {o: {} for o in ctx.outputs}
    change_tables = {o: {} for o in ctx.outputs}
    for p in ctx.participants:
        mine = rows[rows["participant"] == p]
        entry, line = {}, {"participant": p}
        true_delay = ctx.truth(p).get("delay_ms")
        line["true delay [ms]"] = "–" if true_delay is None else f"{true_delay:.0f}"
        for o in ctx.outputs:
            def estimate(delays, seeds):
                part = mine[mine["delay_ms"].isin(delays) & mine["seed"].isin(seeds)]
                return best_shift(trial_records(part, o), unit=unit, seed=0)
            grid = {"coarse": estimate(coarse, coarse_seeds)}
            if fine:
                grid["fine"] = estimate(fine, fine_seeds)
            change_tables[o][p] = dict(zip(grid["coarse"]["delays_ms"], grid["coarse"]["change_from_zero_pct"] or []))
            est = grid[headline]
            curves[o][p] = est
            entry[o] = {"best_delay_ms": est["best_delay_ms"], "interval": est["interval"], "grid": headline,
                        "n_units": est["n_units"], "repetitions": est["repetitions"],
                        "grid_best_ms": est["grid_best_ms"], **grid}
            line[f"best shift {output_label(o)} [ms]"] = cell(est)
            for name in (g for g in grid if g != headline):
                line[f"{output_label(o)}, {name} grid"] = cell(grid[name])
        fir, dt = delays[p]
        lo, hi = dt["dead_time_interval"] or (None, None)
        line["dead time [ms] (95 %)"] = f"{dt['dead_time_ms']:.0f}" + ("" if lo is None else f" [{lo:.0f}, {hi:.0f}]")
        first = entry[ctx.outputs[0]]
        results[p] = {"best_delay_ms": first["best_delay_ms"], "interval": first["interval"],
                      "n_units": first["n_units"], "repetitions": first["repetitions"], "by_output": entry,
                      **dt, "fir_onset_ms": fir["dead_time_ms"], "fir_peak_ms": fir["peak_ms"],
                      "true_delay_ms": true_delay, "follower_model": follower_model(ctx.truth(p))}
        estimates.append(line)
    figures = [ctx.figure(curves_plot(curves[o], {p: results[p]["true_delay_ms"] for p in results}, output_label(o)),
                          f"q2_r2_vs_shift_{o}.png") for o in ctx.outputs]
    figures.append(ctx.figure(q2_dead_time.scatter_plot(results, ctx.participants), "q2_dead_time.png"))
    ranks = rank_correlations(ctx, results)
    truth = [results[p]["true_delay_ms"] for p in ctx.participants]
    agreement = {name: q2_dead_time.agreement(truth, [results[p].get(key) for p in ctx.participants])
                 for name, key in (("estimate", "dead_time_ms"), ("handle", "handle_dead_time_ms"),
                                   ("fir_onset", "fir_onset_ms"))}
    dead_time = {**agreement, "controller_lag_ms": controller, "method": options["method"],
                 "robustness": q2_dead_time.robustness(results, ctx.participants),
                 "sources": sorted({results[p]["dead_time_source"] for p in ctx.participants})}
    md = report(ctx, estimates, change_tables, results, ranks, headline)
    md += "\n" + "\n".join(q2_dead_time.markdown(results, ctx.participants, controller, agreement,
                                          {o: output_label(o) for o in ctx.outputs}, "q2_dead_time.png")) + "\n"
    return Section("q2", {**results, "rank_correlation": ranks, "headline_grid": headline, "dead_time": dead_time,
                          "repetitions": {"coarse": len(coarse_seeds) * folds, "fine": len(fine_seeds) * folds if fine else 0},
                          "coarse_ms": coarse, "fine_ms": fine}, md, figures)


def rank_correlations(ctx: StudyContext, results: dict) -> dict:
    truth = [results[p]["true_delay_ms"] for p in ctx.participants]
    if not (all(t is not None for t in truth) and len(truth) >= 3):
        return {}
    series = {f"best_shift_{o}": [results[p]["by_output"][o]["best_delay_ms"] for p in ctx.participants]
              for o in ctx.outputs}
    series["dead_time"] = [results[p]["dead_time_ms"] for p in ctx.participants]
    if all(results[p].get("handle_dead_time_ms") is not None for p in ctx.participants):
        series["dead_time_handle"] = [results[p]["handle_dead_time_ms"] for p in ctx.participants]
    series["fir_onset"] = [results[p]["fir_onset_ms"] for p in ctx.participants]
    ranks = {}
    for name, values in series.items():
        rho = spearmanr(truth, values).statistic if np.ptp(values) > 0 else np.nan  # constant: undefined
        ranks[name] = None if np.isnan(rho) else float(rho)
    return ranks


def report(ctx: StudyContext, estimates, change_tables, results, ranks, headline: str) -> str:
    cfg = ctx.cfg.study.q2
    folds, (_, unit) = int(cfg.folds), split_of(ctx)
    seeds, fine_seeds = len(cfg.seeds), len(cfg.fine_seeds)
    people = ctx.participants
    md = ["## Q2 — do forces from earlier predict today's velocity better?", "",
          f"`{ctx.model_name}` on the six axes with the force taken d ms before the twist (realised in whole "
          f"samples at {ctx.rate_hz:g} Hz); each point is the test R² pooled over the held-out {unit}s of "
          f"{folds} folds, averaged over {seeds} seed(s) ({seeds * folds} repetitions)"
          + (f"; the fine grid (every {float(cfg.fine_step_ms):g} ms) over {fine_seeds} seed(s) × {folds} folds"
             if cfg.fine_step_ms else "")
          + f". Best shifts come from the {headline} grid (the one with more repetitions). Intervals: 95 % "
            f"bootstrap over the held-out {unit}s, paired across shifts (the same draw at every shift), of the "
            "argmax of the curve; n = held-out " + unit + "s × repetitions beside each ("
          + ", ".join(f"[{output_label(o)}](figures/q2_r2_vs_shift_{o}.png)" for o in ctx.outputs) + ").", "",
          to_markdown(pd.DataFrame(estimates).set_index("participant"))]
    for o in ctx.outputs:
        table = pd.DataFrame(change_tables[o]).T.drop(columns=[0.0], errors="ignore")
        table.columns = [f"{c:g} ms" for c in table.columns]
        md += [f"% change of pooled R² of {output_label(o)} from no shift (coarse grid; as the study's Tables 4.5–4.8):",
               "", to_markdown(table.rename_axis("participant"), floatfmt="+.1f")]
    md += [f"The study: {published.DELAY_FINDING}", ""]
    parts = []
    for o in ctx.outputs:
        best = np.array([results[p]["by_output"][o]["best_delay_ms"] for p in people])
        improved = [p for p in people if change_tables[o][p].get(50.0, 0) > 0 or change_tables[o][p].get(100.0, 0) > 0]
        parts.append(f"For {output_label(o)} the best shift lies at {best.min():.0f}–{best.max():.0f} ms "
                     f"(median {np.median(best):.0f} ms); a 50 or 100 ms shift raises its R² over no shift for "
                     f"{len(improved)} of {len(people)} participants.")
    answer = "**Answer.** " + " ".join(parts)
    if ranks:
        answer += (" Against the simulator's true neuromotor delays, the rank correlation (Spearman) is "
                   + ", ".join(f"{k.replace('_', ' ')} {'n/a' if v is None else f'{v:+.2f}'}" for k, v in ranks.items())
                   + ". The best shift mixes the dead time with the handle's and the labelling controller's lags "
                     "(taken apart below); the FIR onset on closed-loop data is pulled toward zero because the "
                     "leader's motion moves handle and force together (see the method's limits in "
                     "`study/delay.py`); the dead time is the follower's, estimated from its own motion below.")
    md += [answer, ""]
    return "\n".join(md)
