"""Per-participant summaries: the study's describe() table and the Pearson matrix (Q0)."""

from __future__ import annotations

import pandas as pd

from hhi_ml.dataset.schema import TWIST, WRENCH

SIGNALS = (*TWIST, *WRENCH)


def sample_counts(frame: pd.DataFrame) -> dict[str, int]:
    counts = {"samples": int(len(frame)),
              "trials": int(frame.groupby(["block", "trial"]).ngroups),
              "blocks": int(frame["block"].nunique())}
    if "window" in frame:
        counts["window_samples"] = int(frame["window"].sum())
    return counts


def describe_table(frame: pd.DataFrame, columns=SIGNALS) -> pd.DataFrame:
    """count/mean/std/min/quartiles/max per signal, as pandas' (and the study's) describe()."""
    return frame[[c for c in columns if c in frame]].describe()


def pearson_matrix(frame: pd.DataFrame, columns=SIGNALS) -> pd.DataFrame:
    return frame[[c for c in columns if c in frame]].corr(method="pearson")
