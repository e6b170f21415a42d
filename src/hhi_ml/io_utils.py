"""Atomic writes for outputs: a temporary name beside the target, renamed once complete."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pandas as pd


@contextmanager
def atomic_path(target: str | os.PathLike):
    """Yield a temporary path beside ``target``; rename it over ``target`` only on success."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    finally:
        Path(tmp).unlink(missing_ok=True)


def write_csv_atomic(frame: pd.DataFrame, target: str | os.PathLike) -> None:
    with atomic_path(target) as tmp:
        frame.to_csv(tmp)


def write_text_atomic(text: str, target: str | os.PathLike) -> None:
    with atomic_path(target) as tmp:
        Path(tmp).write_text(text)
