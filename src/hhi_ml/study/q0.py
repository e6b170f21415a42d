"""Q0 — do forces carry the velocities? describe(), Pearson, pair plots, and each participant's decoder."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hhi_ml.dataset.schema import WRENCH
from hhi_ml.describe import describe_table, pearson_matrix
from hhi_ml.io_utils import write_csv_atomic
from hhi_ml.study import thesis
from hhi_ml.study.context import Section, StudyContext
from hhi_ml.tables import to_markdown


def pair_plot(frame: pd.DataFrame, participant: str, points: int, seed: int = 0):
    """The study's marginal-distribution plots: v and ω against each wrench axis, with Pearson r."""
    import seaborn as sns

    sample = frame.sample(n=min(points, len(frame)), random_state=seed)
    grid = sns.pairplot(sample, x_vars=["v", "omega"], y_vars=list(WRENCH), kind="scatter",
                        plot_kws={"s": 4, "alpha": 0.35, "edgecolor": "none"}, height=1.5, aspect=1.4)
    r = frame[["v", "omega", *WRENCH]].corr()
    for i, force in enumerate(WRENCH):
        for j, out in enumerate(("v", "omega")):
            grid.axes[i, j].set_title(f"r = {r.loc[out, force]:.2f}", fontsize=8)
    grid.figure.suptitle(f"{participant}: wrench against the robot's twist (2.5–6 m window)", y=1.01)
    return grid.figure


def _verdict(median_v: float, median_w: float) -> str:
    good = [name for name, m in (("v", median_v), ("ω", median_w)) if m >= 0.3]
    if len(good) == 2:
        return "Yes: the wrench carries both velocities."
    if good:
        return f"Partly: the wrench carries {good[0]} (median R² ≥ 0.3) but not the other output as well."
    return "Barely: neither output reaches a median R² of 0.3 from the instantaneous wrench."


def run(ctx: StudyContext) -> Section:
    out = ctx.out / "q0"
    rows = ctx.study.train("q0", ctx.per_participant_jobs(), describe="one decoder per participant")
    figures, results, pearson_rows = [], {}, []
    for row in rows:
        p = row["participant"]
        frame = ctx.frame(p)
        window = frame[frame["window"]] if ctx.cfg.data.window else frame
        table, corr = describe_table(window), pearson_matrix(window)
        write_csv_atomic(table, out / f"{p}_describe.csv")
        write_csv_atomic(corr, out / f"{p}_pearson.csv")
        figures.append(ctx.figure(pair_plot(window, p, int(ctx.cfg.study.pairplot_points)), f"q0_pairs_{p}.png"))
        results[p] = {
            "samples": int(len(window)), "run_id": row["run_id"],
            **{k: row[f"test_{k}"] for k in ("r2_v", "r2_omega", "mse_v", "mse_omega")},
            "v_mean": float(window["v"].mean()), "v_std": float(window["v"].std()),
            "omega_mean": float(window["omega"].mean()), "omega_std": float(window["omega"].std()),
            "pearson_v": {f: float(corr.loc["v", f]) for f in WRENCH},
            "pearson_omega": {f: float(corr.loc["omega", f]) for f in WRENCH},
        }
        pearson_rows.append({"participant": p, **{f"r(v,{f})": corr.loc["v", f] for f in WRENCH},
                             **{f"r(ω,{f})": corr.loc["omega", f] for f in WRENCH}})
    scores = pd.DataFrame({p: {"R² v": r["r2_v"], "R² ω": r["r2_omega"], "MSE v": r["mse_v"], "MSE ω": r["mse_omega"],
                               "v mean±std": f"{r['v_mean']:.2f}±{r['v_std']:.2f}",
                               "ω mean±std": f"{r['omega_mean']:.2f}±{r['omega_std']:.2f}", "samples": r["samples"]}
                           for p, r in results.items()}).T.rename_axis("participant")
    reference = pd.DataFrame(thesis.TABLE_4_2).T.rename_axis("the study").rename(columns={"r2_v": "R² v", "r2_omega": "R² ω",
                                                                 "mse_v": "MSE v", "mse_omega": "MSE ω"})
    strongest = {}
    for out_name, key in (("v", "pearson_v"), ("ω", "pearson_omega")):
        best = [max(r[key].items(), key=lambda kv: abs(kv[1])) for r in results.values()]
        strongest[out_name] = best
    r2v = np.array([r["r2_v"] for r in results.values()])
    r2w = np.array([r["r2_omega"] for r in results.values()])
    carries = (r2v > 0.1).sum(), (r2w > 0.1).sum()
    n = len(results)
    md = [
        "## Q0 — do forces carry the velocities?",
        "",
        f"Decoder: `{ctx.model_name}`, {ctx.split_kind} split, all six axes, no delay. "
        "Test R² and MSE per participant (window statistics beside them):",
        "",
        to_markdown(scores),
        "The study's Table 4.2 (its protocol: random sample split; its participants 3 and 6):",
        "",
        to_markdown(reference),
        "Pearson r of each output with each wrench axis (learning window):",
        "",
        to_markdown(pd.DataFrame(pearson_rows).set_index("participant")),
        f"Pair plots: {', '.join(f'[{p}](figures/q0_pairs_{p}.png)' for p in results)}.",
        "",
        "**Answer.** " + _verdict(np.median(r2v), np.median(r2w)) + (
            f" On held-out trials the decoder explains R² {r2v.min():.2f}–{r2v.max():.2f} of v (median {np.median(r2v):.2f}) "
            f"and {r2w.min():.2f}–{r2w.max():.2f} of ω (median {np.median(r2w):.2f}); "
            f"R² exceeds 0.1 for v in {carries[0]} of {n} participants and for ω in {carries[1]} of {n}. "
            f"The largest single-axis correlation with v is |r| = {max(abs(b[1]) for b in strongest['v']):.2f} and with ω "
            f"|r| = {max(abs(b[1]) for b in strongest['ω']):.2f}, on axes that differ between participants "
            f"({', '.join(sorted({b[0] for b in strongest['v']}))} for v)."
        ),
        "",
    ]
    return Section("q0", results, "\n".join(md), figures)
