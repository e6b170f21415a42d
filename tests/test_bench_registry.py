"""``python -m hhi_ml.bench``: one module per benchmark, every one listed, an unknown name refused in one
line before anything runs — checked without running a benchmark (they take minutes)."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys

import pytest

import hhi_ml.bench as bench
from hhi_ml.orchestration.keys import source_hash

# the names `make bench ARGS=…` has always taken, in the order a bare `make bench` runs them
NAMES = ("cohort", "dead_time", "decoders", "thesis_full", "study", "playback", "loop_train", "loop_targets", "serve",
         "dead_time_coverage")


def test_every_benchmark_is_a_module_of_its_own_and_listed():
    modules = {m.name: importlib.import_module(f"hhi_ml.bench.{m.name}")
               for m in pkgutil.iter_modules(bench.__path__) if m.name != "__main__"}
    runnable = {name for name, module in modules.items() if callable(getattr(module, "run", None))}
    assert runnable == set(NAMES)  # a benchmark's module not listed would never run
    assert tuple(bench.BENCHMARKS) == NAMES
    assert "common" in modules and "common" not in runnable  # what they share is no benchmark


def test_a_named_benchmark_runs_alone(monkeypatch):
    ran = []
    for name in NAMES:
        monkeypatch.setattr(importlib.import_module(f"hhi_ml.bench.{name}"), "run", lambda n=name: ran.append(n))
    bench.main(["dead_time", "cohort"])
    assert ran == ["dead_time", "cohort"]
    bench.main([])
    assert ran[2:] == list(NAMES)


def test_an_unknown_name_is_refused_in_one_line_before_any_runs(monkeypatch):
    ran = []
    monkeypatch.setattr(importlib.import_module("hhi_ml.bench.cohort"), "run", lambda: ran.append("cohort"))
    with pytest.raises(SystemExit) as refused:
        bench.main(["cohort", "servee"])
    message = str(refused.value)
    assert ran == []
    assert "\n" not in message and message.startswith("unknown benchmark servee (have ")
    assert all(name in message for name in NAMES)


def test_the_command_line_refuses_an_unknown_name():
    done = subprocess.run([sys.executable, "-m", "hhi_ml.bench", "nope"], capture_output=True, text=True, timeout=30)
    assert done.returncode == 1
    assert done.stdout == ""
    assert done.stderr.strip() == f"unknown benchmark nope (have {', '.join(NAMES)})"


def test_an_edit_of_a_benchmark_changes_no_code_version(tmp_path):
    """The benchmarks never run inside a training job: editing one must not retrain every decoder."""
    pkg = tmp_path / "hhi_ml"
    (pkg / "bench").mkdir(parents=True)
    (pkg / "models").mkdir()
    (pkg / "models" / "net.py").write_text("WIDTH = 64\n")
    (pkg / "bench" / "serve.py").write_text("SECONDS = 60\n")
    first = source_hash(pkg)
    (pkg / "bench" / "serve.py").write_text("SECONDS = 20\n")
    assert source_hash(pkg) == first
    (pkg / "models" / "net.py").write_text("WIDTH = 32\n")
    assert source_hash(pkg) != first
