"""Q0 — do forces carry the velocities? describe(), Pearson, pair plots, and each participant's decoder."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hhi_ml.config import override
from hhi_ml.dataset.schema import WRENCH
from hhi_ml.describe import describe_table, pearson_matrix
from hhi_ml.io_utils import write_csv_atomic
from hhi_ml.study import published
from hhi_ml.study.context import Section, StudyContext, output_label
from hhi_ml.tables import to_markdown


def pair_plot(frame: pd.DataFrame, participant: str, outputs, points: int, seed: int = 0):
    """The study's marginal-distribution plots: each output against each wrench axis, with Pearson r."""
    import seaborn as sns

    sample = frame.sample(n=min(points, len(frame)), random_state=seed)
    grid = sns.pairplot(sample, x_vars=list(outputs), y_vars=list(WRENCH), kind="scatter",
                        plot_kws={"s": 4, "alpha": 0.35, "edgecolor": "none"}, height=1.5, aspect=1.4)
    r = frame[[*outputs, *WRENCH]].corr()
    for i, force in enumerate(WRENCH):
        for j, out in enumerate(outputs):
            grid.axes[i, j].set_title(f"r = {r.loc[out, force]:.2f}", fontsize=8)
    grid.figure.suptitle(f"{participant}: wrench against the robot's twist (2.5–6 m window)", y=1.01)
    return grid.figure


def pair_png(task: tuple) -> bytes:
    """:func:`pair_plot` of ``task`` = (frame, participant, outputs, points) as PNG bytes (on a worker)."""
    from hhi_ml.study.context import png_bytes

    return png_bytes(pair_plot(*task))


def _verdict(medians: dict[str, float]) -> str:
    good = [output_label(o) for o, m in medians.items() if m >= 0.3]
    if len(good) == len(medians):
        return f"Yes: the wrench carries {'both velocities' if len(good) == 2 else ', '.join(good)}."
    if good:
        return f"Partly: the wrench carries {', '.join(good)} (median R² ≥ 0.3) but not the other output(s) as well."
    return "Barely: no output reaches a median R² of 0.3 from the instantaneous wrench."


def split_kinds(ctx: StudyContext) -> list[str]:
    """The study's own split first, then the others of ``study.q0.splits`` (trial and block by default)."""
    extra = [str(k) for k in (ctx.cfg.study.get("q0") or {}).get("splits", [])]
    return list(dict.fromkeys([ctx.split_kind, *extra]))


def _blocks_needed(kind: str) -> bool:
    return kind.startswith("block")


def train_splits(ctx: StudyContext, rows: list[dict]) -> tuple[dict[str, list[dict]], dict[str, str]]:
    """Q0's decoders: ``rows`` (the study's split), then one per participant and other split kind;
    a block split needs 3 blocks (else noted)."""
    kinds = split_kinds(ctx)
    by_kind = {kinds[0]: rows}
    skipped = {}
    for kind in kinds[1:]:
        able = [p for p in ctx.participants
                if not _blocks_needed(kind) or ctx.frame(p)["block"].nunique() >= 3]
        for p in set(ctx.participants) - set(able):
            skipped.setdefault(kind, []).append(p)
        jobs = [j for j in ctx.per_participant_jobs([override("data.split.kind", kind), *ctx.grid_tracking()],
                                                    split=kind)
                if j.labels["participant"] in able]
        by_kind[kind] = ctx.study.train("q0", jobs, describe=f"one decoder per participant, {kind} split") if jobs else []
    notes = {k: f"{', '.join(sorted(v))}: fewer than 3 blocks" for k, v in skipped.items()}
    return by_kind, notes


def run(ctx: StudyContext, rows: list[dict]) -> Section:
    """``rows``: each participant's decoder on the study's split (trained for Q0 and Q1 alike)."""
    out = ctx.out / "q0"
    outputs, labels = ctx.outputs, {o: output_label(o) for o in ctx.outputs}
    by_kind, notes = train_splits(ctx, rows)
    kinds = list(by_kind)
    scored = {kind: {r["participant"]: r for r in rows} for kind, rows in by_kind.items()}
    figures, results, pearson_rows, pairs = [], {}, [], []
    for row in by_kind[kinds[0]]:
        p = row["participant"]
        frame = ctx.frame(p)
        window = frame[frame["window"]] if ctx.cfg.data.window else frame
        columns = (*outputs, *WRENCH)
        table, corr = describe_table(window, columns), pearson_matrix(window, columns)
        write_csv_atomic(table, out / f"{p}_describe.csv")
        write_csv_atomic(corr, out / f"{p}_pearson.csv")
        pairs.append((window, p, list(outputs), int(ctx.cfg.study.pairplot_points)))
        metrics = {f"{m}_{o}": row[f"test_{m}_{o}"] for m in ("r2", "mse") for o in outputs}
        results[p] = {
            "samples": int(len(window)), "run_id": row["run_id"], **metrics,
            "by_split": {kind: {f"{m}_{o}": scored[kind][p][f"test_{m}_{o}"] for m in ("r2", "mse") for o in outputs}
                         | {"run_id": scored[kind][p]["run_id"]} for kind in kinds if p in scored[kind]},
            **{f"{o}_{s}": float(getattr(window[o], s)()) for o in outputs for s in ("mean", "std")},
            **{f"pearson_{o}": {f: float(corr.loc[o, f]) for f in WRENCH} for o in outputs},
        }
        pearson_rows.append({"participant": p, **{f"r({labels[o]},{f})": corr.loc[o, f] for o in outputs for f in WRENCH}})
    # the pair plots (≈ 1 s each) on the workers, which wait between grids
    figures += [ctx.figure_png(png, f"q0_pairs_{task[1]}.png") for task, png in zip(pairs, ctx.map(pair_png, pairs))]
    scores = pd.DataFrame({p: {
        **{f"{m} {labels[o]} ({kind})": r["by_split"].get(kind, {}).get(f"{key}_{o}", np.nan)
           for m, key in (("R²", "r2"), ("MSE", "mse")) for o in outputs for kind in kinds},
        **{f"{labels[o]} mean±std": f"{r[f'{o}_mean']:.2f}±{r[f'{o}_std']:.2f}" for o in outputs},
        "samples": r["samples"]} for p, r in results.items()}).T.rename_axis("participant")
    reference = pd.DataFrame(published.TABLE_4_2).T.rename_axis("the study").rename(columns={"r2_v": "R² v", "r2_omega": "R² ω",
                                                                 "mse_v": "MSE v", "mse_omega": "MSE ω"})
    strongest = {o: [max(r[f"pearson_{o}"].items(), key=lambda kv: abs(kv[1])) for r in results.values()]
                 for o in outputs}
    r2 = {o: np.array([r[f"r2_{o}"] for r in results.values()]) for o in outputs}
    n = len(results)
    held = {"trial": "held-out trials", "block": "held-out blocks", "thesis": "the study's random test samples"}
    split_note = "; ".join(f"{k}: {held.get(k, k)}" for k in kinds)
    answer = " ".join(
        f"On {held.get(kinds[0], kinds[0])} the decoder explains R² {r2[o].min():.2f}–{r2[o].max():.2f} of {labels[o]} "
        f"(median {np.median(r2[o]):.2f}; above 0.1 in {(r2[o] > 0.1).sum()} of {n} participants); the largest "
        f"single-axis correlation with {labels[o]} is |r| = {max(abs(b[1]) for b in strongest[o]):.2f} "
        f"({', '.join(sorted({b[0] for b in strongest[o]}))})." for o in outputs)
    for kind in kinds[1:]:
        got = [p for p in results if kind in results[p]["by_split"]]
        if got:
            gaps = ", ".join(f"{labels[o]} {np.median([results[p]['by_split'][kind][f'r2_{o}'] - results[p][f'r2_{o}'] for p in got]):+.2f}"
                             for o in outputs)
            answer += f" With the {kind} split the median R² changes by {gaps} against {kinds[0]}."
    md = [
        "## Q0 — do forces carry the velocities?",
        "",
        f"Decoder: `{ctx.model_name}`, all six axes, no delay, one per participant and split ({split_note}). "
        "Test R² and MSE per participant (window statistics beside them):",
        "",
        to_markdown(scores),
        *([f"Not trained: {'; '.join(f'{k} split for {v}' for k, v in notes.items())}.", ""] if notes else []),
        "The study's Table 4.2 (its protocol: random sample split; its participants 3 and 6):",
        "",
        to_markdown(reference),
        "Pearson r of each output with each wrench axis (learning window):",
        "",
        to_markdown(pd.DataFrame(pearson_rows).set_index("participant")),
        f"Pair plots: {', '.join(f'[{p}](figures/q0_pairs_{p}.png)' for p in results)}.",
        "",
        "**Answer.** " + _verdict({o: float(np.median(r2[o])) for o in outputs}) + " " + answer,
        "",
    ]
    return Section("q0", results, "\n".join(md), figures)
