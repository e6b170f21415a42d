"""One config tree, the checkout's top-level conf/, and a built wheel that carries all of it.

The wheel is built from a copy of the source files (a checkout's stale build/ cannot leak into it),
installed with ``pip install --target`` and run from a folder outside the checkout with that
target first on ``PYTHONPATH``, so its hhi_ml, not the editable one, is what runs.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hhi_ml import config

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "README.md", "src", "conf")  # what a wheel is built from


def _yamls(tree: Path) -> set[str]:
    return {p.relative_to(tree).as_posix() for p in tree.rglob("*.yaml")}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    tree = tmp / "tree"
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, tree / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        elif (ROOT / name).is_file():
            tree.mkdir(exist_ok=True)
            shutil.copy2(ROOT / name, tree / name)
    pip = [sys.executable, "-m", "pip", "-q"]
    built = subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp / "dist"), str(tree)],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = (tmp / "dist").glob("hhi_ml-*.whl")
    target = tmp / "site"
    done = subprocess.run([*pip, "install", "--no-deps", "--target", str(target), str(wheel)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return target


def _python(target: Path, workdir: Path, code: str, *args: str) -> subprocess.CompletedProcess:
    """``code`` run by an interpreter whose hhi_ml is the installed wheel's (asserted), in ``workdir``."""
    env = {**os.environ, "PYTHONPATH": str(target)}
    env.pop("HHI_ML_ROOT", None)  # the workspace is the working directory
    check = ("import sys, hhi_ml; assert hhi_ml.__file__.startswith(sys.argv[1]), hhi_ml.__file__; "
             "from hhi_ml.config import CONF_DIR; assert str(CONF_DIR).startswith(sys.argv[1]), CONF_DIR\n")
    workdir.mkdir(parents=True, exist_ok=True)
    return subprocess.run([sys.executable, "-c", check + code, str(target), *args], cwd=workdir, env=env,
                          capture_output=True, text=True, timeout=300)


def test_conf_is_the_one_config_tree():
    """The top-level conf/ is what the checkout composes from; no second tree is kept in the package."""
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "src/hhi_ml", "conf"], capture_output=True,
                             text=True, check=True).stdout.splitlines()
    in_package = [p for p in tracked if p.startswith("src/hhi_ml/") and p.endswith(".yaml")]
    assert in_package == [], in_package  # a YAML inside the package would be a second tree
    assert "conf/train.yaml" in tracked and "conf/study/experiment/q3.yaml" in tracked
    assert config.CONF_DIR == ROOT / "conf"  # an editable install (or PYTHONPATH=src) finds it beside src/


def test_the_wheel_carries_every_config_file(installed):
    shipped = installed / "hhi_ml" / "conf"
    assert _yamls(ROOT / "conf"), "no top-level conf/ in the checkout"
    assert _yamls(shipped) == _yamls(ROOT / "conf")
    assert (installed / "hhi_ml" / "robot" / "assets" / "dr12.xml").is_file()
    assert not (installed / "conf").exists()  # inside the package, not a top-level folder of site-packages


# In one interpreter, as the console script runs them (a new one per command would cost seconds of
# imports each): the tiny cohort simulated and labelled in the working directory, every verb's
# --cfg job (Hydra prints the composed config, no work; import once per format, serve once per
# source), the study's selector, and train's refusal of it.
COMMANDS = """
import contextlib, io, json
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf
from hhi_ml.cli import VERBS, main
from hhi_ml.config import CONF_DIR

def run(*args):
    out, err, code = io.StringIO(), io.StringIO(), 0
    GlobalHydra.instance().clear()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
        except SystemExit as exc:
            code = exc.code or 0
    return code, out.getvalue(), err.getvalue()[-300:]

said = {"cfg": {}}
for args in (["simulate", "cohort=tiny", "dataset.dir=data/tiny"], ["label", "dataset.dir=data/tiny"]):
    said[args[0]] = list(run(*args))[::2]
jobs = [[verb] for verb in VERBS if verb != "import"]
jobs += [["import", f"format={p.stem}"] for p in sorted((CONF_DIR / "format").glob("*.yaml"))]
jobs += [["serve", f"source={p.stem}"] for p in sorted((CONF_DIR / "source").glob("*.yaml"))]
for job in jobs:
    code, out, err = run(*job, "--cfg", "job")
    said["cfg"][" ".join(job)] = [code, sorted(OmegaConf.create(out)) if out.strip() else [], err]
code, out, err = run("study", "experiment=q3", "--cfg", "job")
said["study experiment=q3"] = [code, list(OmegaConf.create(out).study.questions) if code == 0 else [], err]
said["train experiment=q2"] = list(run("train", "experiment=q2"))
print(json.dumps(said))
"""


@pytest.mark.slow
def test_an_installed_wheel_runs_from_outside_the_checkout(installed, tmp_path):
    from hhi_ml.cli import VERBS

    work = tmp_path / "workspace"
    proc = _python(installed, work, COMMANDS)
    assert proc.returncode == 0, proc.stderr[-2000:]
    said = json.loads(proc.stdout.strip().splitlines()[-1])
    assert said["simulate"][0] == said["label"][0] == 0, said
    manifest = json.loads((work / "data" / "tiny" / "dataset.json").read_text())
    assert manifest["labelled"] is True and set(manifest["participants"]) == {"P01", "P02"}
    composed = said["cfg"]
    assert {job.split()[0] for job in composed} == set(VERBS)
    assert {"import format=thesis", "serve source=netft", "serve source=replay"} <= set(composed)
    for job, (code, keys, err) in composed.items():
        assert code == 0 and "paths" in keys, f"{job} --cfg job: exit {code}, {keys} {err}"
    assert said["study experiment=q3"][:2] == [0, ["q3"]], said["study experiment=q3"]
    code, _, err = said["train experiment=q2"]  # the study's selectors are the study's alone
    assert code == 2 and "experiment/q2" in err, said["train experiment=q2"]
