"""Markdown tables for reports (no extra dependency)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def _cell(value, floatfmt: str) -> str:
    if isinstance(value, (float, np.floating)):
        return "–" if np.isnan(value) else format(value, floatfmt)
    return str(value)


def to_markdown(frame: pd.DataFrame, floatfmt: str = ".3f", index: bool = True) -> str:
    frame = frame.reset_index() if index and not isinstance(frame.index, pd.RangeIndex) else frame
    header = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(_cell(v, floatfmt) for v in row) + " |")
    return "\n".join(lines) + "\n"
