"""Q1 — does one participant's decoder serve another?

The N×N matrix (decoder of i scored on j: on i's held-out test trials when i = j, on all of
j's trials otherwise), leave-one-participant-out pooled decoders, and adaptation: the pooled
decoder fine-tuned on the first k seconds of the new participant's training data, scored on
that participant's held-out test trials — the same trials its own decoder is scored on.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hhi_ml.config import override
from hhi_ml.study import published
from hhi_ml.study.context import Section, StudyContext, output_label
from hhi_ml.orchestration.runner import Job
from hhi_ml.tables import to_markdown
from hhi_ml.tracking.models import load_decoder
from hhi_ml.training import score

def heatmap(matrix: pd.DataFrame, title: str):
    from hhi_ml import plots

    fig, ax = plots.plt.subplots(figsize=(1.0 + 0.8 * len(matrix), 0.8 + 0.7 * len(matrix)))
    values = matrix.to_numpy(dtype=float)
    im = ax.imshow(np.clip(values, -1, 1), cmap="RdBu", vmin=-1, vmax=1)
    for (i, j), v in np.ndenumerate(values):
        ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(matrix.columns)), matrix.columns)
    ax.set_yticks(range(len(matrix.index)), matrix.index)
    ax.set(xlabel="scored on", ylabel="decoder of", title=title)
    fig.colorbar(im, ax=ax, shrink=0.8, label="R² (clipped to [−1, 1])")
    fig.tight_layout()
    return fig


def adaptation_plot(curves: pd.DataFrame, own: dict[str, float], output: str, label: str):
    from hhi_ml import plots

    fig, ax = plots.plt.subplots(figsize=(6.5, 4))
    for i, (p, part) in enumerate(curves.groupby("participant")):
        color = f"C{i}"
        part = part.sort_values("seconds")
        ax.plot(part["seconds"], part[f"test_r2_{output}"], "o-", color=color, label=p)
        ax.axhline(own[p], color=color, ls=":", lw=1)
    ax.set(xscale="symlog", xlabel="seconds of the new participant's data (0 = pooled decoder as is)",
           ylabel=f"test R² {label}", title=f"Adaptation of the leave-one-out pooled decoder ({label}); "
                                             "dotted: the participant's own decoder")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def run(ctx: StudyContext, q0_rows: list[dict]) -> Section:
    cfg = ctx.cfg.study.q1
    people = ctx.participants
    outputs = [(o, output_label(o)) for o in ctx.outputs]
    run_of = {r["participant"]: r["run_id"] for r in q0_rows}
    decoders = {p: load_decoder(f"runs:/{run_of[p]}/decoder") for p in people}
    parent = ctx.study.parent("q1")

    # -- the cross-participant matrix ---------------------------------------------------
    cells = {}
    for i in people:
        for j in people:
            cells[(i, j)] = score(decoders[i], str(ctx.dataset_dir), j, "auto")[0]
    matrices = {f"{m}_{o}": pd.DataFrame({j: {i: cells[(i, j)][f"test_{m}_{o}"] for i in people} for j in people})
                for m in ("r2", "mse") for o, _ in outputs}
    figures = []
    for o, label in outputs:
        figures.append(ctx.figure(heatmap(matrices[f"r2_{o}"], f"Cross-participant R² ({label})"), f"q1_matrix_r2_{o}.png"))
    for name, matrix in matrices.items():
        ctx.study.client.log_text(parent, matrix.to_csv(), f"matrix_{name}.csv")
    diag = {o: np.array([matrices[f"r2_{o}"].loc[p, p] for p in people]) for o, _ in outputs}
    off = {o: np.array([matrices[f"r2_{o}"].loc[i, j] for i in people for j in people if i != j]) for o, _ in outputs}

    results = {"participants": people, "matrices": {k: v.to_dict(orient="index") for k, v in matrices.items()}}
    md = ["## Q1 — does one participant's decoder serve another?", "",
          f"Decoder of the row participant (`{ctx.model_name}`, {ctx.split_kind} split) scored on the column "
          "participant: the diagonal on the participant's own held-out test trials, the rest on all trials.", ""]
    for o, label in outputs:
        md += [f"R² of {label} ([heat map](figures/q1_matrix_r2_{o}.png)):", "", to_markdown(matrices[f"r2_{o}"].rename_axis("decoder of ↓ / scored on →")),
               f"MSE of {label}:", "", to_markdown(matrices[f"mse_{o}"].rename_axis("decoder of ↓ / scored on →"))]
    md += ["The study's Table 4.4 (decoder → data): " + "; ".join(
        f"{k}: R² v {v['r2_v']:.2f}, ω {v['r2_omega']:.2f}" for k, v in published.TABLE_4_4.items()) + ".", ""]

    # medians: one badly offset pair can reach R² of −1000 and would swamp a mean
    med = {o: (float(np.median(diag[o])), float(np.median(off[o]))) for o in diag}
    worse = all(med[o][1] < med[o][0] - 0.1 for o in med)
    first = ctx.outputs[0]
    answer = (f"**Answer.** {'No' if worse else 'Partly'}: a participant's own decoder scores median R² "
              + _both(f"{med[o][0]:.2f} ({label})" for o, label in outputs)
              + " on their held-out trials; on other participants the same decoders score median "
              + _both(f"{med[o][1]:.2f} ({label}, range {off[o].min():.2f} to {off[o].max():.2f})" for o, label in outputs)
              + f"; {int((off[first] < 0).sum())} of {off[first].size} cross-participant pairs score below zero for "
              f"{output_label(first)}.")
    if cfg.lopo and len(people) >= 2:
        own = {o: {p: float(matrices[f"r2_{o}"].loc[p, p]) for p in people} for o, _ in outputs}
        lopo_results, lopo_md, lopo_figures, lopo_answer = lopo_and_adaptation(ctx, decoders, own)
        results.update(lopo_results)
        md += lopo_md
        figures += lopo_figures
        answer += lopo_answer
    md += [answer, ""]
    results.update({"diagonal_median": {o: med[o][0] for o in med}, "off_diagonal_median": {o: med[o][1] for o in med}})
    return Section("q1", results, "\n".join(md), figures)


def _both(parts) -> str:
    return " and ".join(parts)


def lopo_and_adaptation(ctx: StudyContext, decoders: dict, own: dict) -> tuple[dict, list, list, str]:
    """Leave-one-participant-out pooled decoders, and their adaptation to the left-out participant."""
    cfg, people = ctx.cfg.study.q1, ctx.participants
    outputs = [(o, output_label(o)) for o in ctx.outputs]
    lopo_jobs = [Job([override("data.participant", [q for q in people if q != p]), "data.delay_ms=0",
                      override("seed", ctx.cfg.seed), "tracking.log_model=true"], {"heldout": p}) for p in people]
    lopo_rows = ctx.study.train("q1", lopo_jobs, describe="leave-one-participant-out pooled decoders")
    # adaptation fine-tunes by gradient steps: neural decoders only
    tunable = str(ctx.cfg.model.get("kind", "neural")) == "neural"
    seconds = [None if str(k) == "all" else float(k) for k in cfg.adapt_seconds] if tunable else []
    adapt_rows, adapt_jobs, lopo = [], [], {}
    for row in lopo_rows:
        p = row["heldout"]
        pooled = load_decoder(f"runs:/{row['run_id']}/decoder")
        lopo[p] = {"run_id": row["run_id"], "all": score(pooled, str(ctx.dataset_dir), p, "all")[0]}
        # k = 0: the pooled decoder as it is, on the test trials the own decoder is scored on
        pooled.provenance = {**pooled.provenance, "participant": p, "split": decoders[p].provenance.get("split")}
        adapt_rows.append({"participant": p, "seconds": 0.0, "k": "0", **score(pooled, str(ctx.dataset_dir), p, "test")[0]})
        for k in seconds:
            adapt_jobs.append(Job([override("data.participant", p), "data.delay_ms=0", override("seed", ctx.cfg.seed),
                                   override("init_from", f"runs:/{row['run_id']}/decoder"),
                                   override("data.limit_s", k), override("model.max_epochs", int(cfg.adapt_epochs)),
                                   "model.patience=null", override("model.optimizer.lr", float(cfg.adapt_lr)),
                                   *ctx.grid_tracking()],
                                  {"participant": p, "seconds": k}))
    for row in ctx.study.train("q1", adapt_jobs, describe="adaptation (fine-tuning on k seconds)") if adapt_jobs else []:
        # k = "all": every training sample the participant has (its length differs per participant)
        secs = row["seconds"] if row["seconds"] is not None else row.get("n_train", 0) / ctx.rate_hz
        adapt_rows.append({**row, "seconds": float(secs), "k": "all" if row["seconds"] is None else f"{row['seconds']:g}"})
    curves = pd.DataFrame(adapt_rows)
    lopo_table = pd.DataFrame({p: {**{f"pooled R² {label}": lopo[p]["all"][f"test_r2_{o}"] for o, label in outputs},
                                   **{f"own R² {label}": own[o][p] for o, label in outputs}} for p in lopo}).T
    results = {"lopo": {p: dict(lopo[p]["all"]) for p in lopo},
               "adaptation": curves[["participant", "k", "seconds", *[f"test_r2_{o}" for o in ctx.outputs]]].to_dict(
                   orient="records")}
    md = ["Leave-one-participant-out: a decoder pooled over the others, scored on all of the left-out "
          "participant's trials, beside that participant's own decoder (own held-out trials):", "",
          to_markdown(lopo_table.rename_axis("left out"))]
    mean_pooled = {o: float(np.mean([lopo[p]["all"][f"test_r2_{o}"] for p in lopo])) for o, _ in outputs}
    answer = " Pooling the other participants gives mean R² " + _both(
        f"{mean_pooled[o]:.2f} ({label})" for o, label in outputs) + " on a new one"
    if not seconds:
        md += [f"Adaptation: not run (`{ctx.model_name}` is not fine-tuned by gradient steps, or "
               "study.q1.adapt_seconds is empty).", ""]
        return results, md, [], answer + "."
    figures = [ctx.figure(adaptation_plot(curves, own[o], o, label), f"q1_adaptation_{o}.png") for o, label in outputs]
    k_order = ["0", *[f"{k:g}" for k in seconds if k is not None], *(["all"] if None in seconds else [])]
    md += ["Adaptation — the pooled decoder fine-tuned on the first k seconds of the new participant's "
           f"training data ({int(cfg.adapt_epochs)} epochs, lr {float(cfg.adapt_lr):g}, no selection on unseen data), "
           "test R² by k (rows) and participant ("
           + ", ".join(f"[{label}](figures/q1_adaptation_{o}.png)" for o, label in outputs) + "):", ""]
    for o, label in outputs:
        table = curves.pivot_table(index="k", columns="participant", values=f"test_r2_{o}").reindex(k_order)
        md += [f"Test R² of {label}:", "", to_markdown(table.rename_axis("k [s]"))]
    last = curves.sort_values("seconds").groupby("participant").tail(1)
    gap = {o: float(np.mean([own[o][r["participant"]] - r[f"test_r2_{o}"] for _, r in last.iterrows()])) for o, _ in outputs}
    answer += ("; fine-tuned on the most of their training data it ends " + _both(f"{gap[o]:+.2f} ({label})" for o, label in outputs)
               + " below their own decoder on average (negative: above).")
    return results, md, figures, answer
