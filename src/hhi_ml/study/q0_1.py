"""Q0-1 — which axes? All six against the planar subset, each axis left out and each alone."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hhi_ml.config import override
from hhi_ml.dataset.schema import INPUT_SUBSETS, WRENCH
from hhi_ml.errors import HhiError
from hhi_ml.study import published
from hhi_ml.study.context import Section, StudyContext, output_label
from hhi_ml.orchestration.runner import Job
from hhi_ml.tables import to_markdown


def subset_columns(name: str) -> tuple[str, ...]:
    """``all``, ``planar`` (any named subset), ``minus_<axis>`` or ``only_<axis>``."""
    if name in INPUT_SUBSETS:
        return tuple(INPUT_SUBSETS[name])
    kind, _, axis = name.partition("_")
    if axis in WRENCH and kind in ("minus", "only"):
        return tuple(a for a in WRENCH if a != axis) if kind == "minus" else (axis,)
    raise HhiError(f"study.q0_1.subsets: {name!r} is not a subset (named, minus_<axis> or only_<axis>)")


def run(ctx: StudyContext) -> Section:
    subsets = list(ctx.cfg.study.q0_1.subsets)
    if "all" not in subsets:
        subsets.insert(0, "all")
    jobs = []
    for name in subsets:
        for job in ctx.per_participant_jobs():
            cols = subset_columns(name)
            # "all" is Q0's own decoder (same overrides): trained once, shared
            extra = [] if name == "all" else [override("data.inputs", list(cols)), *ctx.grid_tracking()]
            jobs.append(Job(job.overrides + extra, {**job.labels, "subset": name}))
    rows = pd.DataFrame(ctx.study.train("q0_1", jobs, describe=f"{len(subsets)} input subsets"))
    table = {}
    for out in ctx.outputs:
        wide = rows.pivot(index="subset", columns="participant", values=f"test_r2_{out}").reindex(subsets)
        base = wide.loc["all"]
        change = 100.0 * (wide - base) / base.abs()
        table[out] = {"r2": wide, "change_pct": change}
    records = [{"subset": s, "participant": p, **{f"r2_{o}": float(table[o]["r2"].loc[s, p]) for o in table},
                **{f"change_pct_{o}": float(table[o]["change_pct"].loc[s, p]) for o in table}}
               for s in subsets for p in table[ctx.outputs[0]]["r2"].columns]
    results = {"table": records, "subsets": {s: list(subset_columns(s)) for s in subsets},
               **{f"r2_{o}": table[o]["r2"].to_dict(orient="index") for o in table},
               **{f"change_pct_{o}": table[o]["change_pct"].to_dict(orient="index") for o in table}}
    md = ["## Q0-1 — do the planar axes (Fx, Fz, Ty) suffice?", ""]
    for out in ctx.outputs:
        label = output_label(out)
        combined = table[out]["r2"].copy()
        combined["mean R²"] = table[out]["r2"].mean(axis=1)
        combined["mean % change vs all six"] = table[out]["change_pct"].mean(axis=1)
        md += [f"Test R² of {label} by input subset (columns: participants):", "", to_markdown(combined)]
    lines = []
    if "planar" in subsets:
        drop = {o: -table[o]["change_pct"].loc["planar"] for o in table}
        lo = min(d.min() for d in drop.values())
        hi = max(d.max() for d in drop.values())
        verdict = "No" if lo > 10 else ("Not for everyone" if hi > 10 else "Yes")
        lines.append(
            f"**Answer.** {verdict}: with the planar axes only, R² changes by "
            + " and ".join(f"{-d.max():+.0f} % to {-d.min():+.0f} % for {output_label(o)}" for o, d in drop.items())
            + " against all six axes "
            f"(the study reported drops of {published.PLANAR_R2_DROP_PCT[0]}–{published.PLANAR_R2_DROP_PCT[1]} %: "
            + ", ".join(f"{k} R² v {v['r2_v']:.3f}, ω {v['r2_omega']:.3f}" for k, v in published.TABLE_4_3.items())
            + ").")
    singles = [s for s in subsets if s.startswith("only_")]
    if singles:
        mean_alone = {s.removeprefix("only_"): float(np.mean([table[o]["r2"].loc[s].mean() for o in table])) for s in singles}
        best = max(mean_alone, key=mean_alone.get)
        lines.append(f"The most informative single axis (mean R² over outputs and participants) is {best} "
                     f"({mean_alone[best]:.2f}).")
    leaves = [s for s in subsets if s.startswith("minus_")]
    if leaves:
        loss = {s.removeprefix("minus_"): float(-np.mean([table[o]["change_pct"].loc[s].mean() for o in table]))
                for s in leaves}
        worst = max(loss, key=loss.get)
        lines.append(f"Leaving out {worst} costs the most: {loss[worst]:.0f} % of R² on average.")
    md += [" ".join(lines), ""]
    return Section("q0_1", results, "\n".join(md))
