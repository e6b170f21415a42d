"""``make bench``: measured speed figures, printed (never asserted by unit tests).

``python -m hhi_ml.bench [name …]`` runs the named benchmarks (all by default). Each is a module
here whose ``run()`` prints its figures (its docstring says what they are and their targets);
:mod:`hhi_ml.bench.common` holds what they share.
"""

from __future__ import annotations

import importlib
import sys

# Every benchmark, in the order a bare ``make bench`` runs them: the quick ones first.
BENCHMARKS = ("cohort", "dead_time", "decoders", "thesis_full", "study", "playback", "loop_train", "loop_targets",
              "serve", "dead_time_coverage")


def main(argv: list[str] | None = None) -> None:
    names = list(sys.argv[1:] if argv is None else argv) or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:  # before any runs: a typo must not cost the benchmarks before it
        raise SystemExit(f"unknown benchmark {', '.join(unknown)} (have {', '.join(BENCHMARKS)})")
    for name in names:
        importlib.import_module(f"{__name__}.{name}").run()
