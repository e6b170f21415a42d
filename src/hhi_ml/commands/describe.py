"""``hhi-ml describe``: counts, describe() table and Pearson matrix per participant."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from omegaconf import DictConfig

from hhi_ml.dataset.io import read_manifest, read_participant, resolve_participants
from hhi_ml.describe import describe_table, pearson_matrix, sample_counts, window_signature
from hhi_ml.io_utils import write_csv_atomic
from hhi_ml.study.published import APPENDIX_A


def run(cfg: DictConfig) -> Path:
    directory = Path(cfg.dataset.dir)
    manifest = read_manifest(directory)
    participants = resolve_participants(manifest, cfg.dataset.participants, f"dataset.participants in {directory}")
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    use_window = bool(cfg.window) and manifest.labelled
    counts, signatures = {}, {}
    with pd.option_context("display.width", 160, "display.max_columns", 20, "display.precision", 3):
        for pid in participants:
            frame = read_participant(directory, pid, labelled=manifest.labelled, manifest=manifest)
            counts[pid] = sample_counts(frame)
            part = frame[frame["window"]] if use_window else frame
            table, corr = describe_table(part), pearson_matrix(part)
            scope = "2.5–6 m window" if use_window else "whole trials"
            print(f"\n== {pid}: {counts[pid]} ({scope})")
            print(table.round(3).to_string())
            print(f"-- Pearson r ({pid})")
            print(corr.round(2).to_string())
            write_csv_atomic(table, out / f"{pid}_describe.csv")
            write_csv_atomic(corr, out / f"{pid}_pearson.csv")
            if use_window:
                signatures[pid] = window_signature(part)
    if signatures:
        _print_signatures(signatures, out)
    if not manifest.labelled:
        print("\n(dataset not labelled: v and omega appear after `hhi-ml label`)")
    write_csv_atomic(pd.DataFrame(counts).T.rename_axis("participant"), out / "counts.csv")
    print(f"\nwrote {out}")
    return out


def _print_signatures(signatures: dict[str, dict[str, float]], out: Path) -> None:
    """The labels' window statistics per participant beside the study's (appendix A)."""
    study = {f"study #{name.split()[-1]}": {"v mean": row["v_mean"], "v std": row["v_std"],
                                           "ω mean": row["omega_mean"], "ω std": row["omega_std"],
                                           "ω min": row["omega_min"], "ω max": row["omega_max"]}
             for name, row in APPENDIX_A.items()}
    table = pd.DataFrame({**signatures, **study}).T.rename_axis("participant")
    print("\n== labels in the 2.5–6 m window beside the study's (appendix A, participants 3 and 6)")
    print(table.round(3).to_string())
    write_csv_atomic(table, out / "signature.csv")
