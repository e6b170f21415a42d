"""The study's other end-to-end runs: a grid refused before training, a killed study resumed, a study of
other outputs, and how the analyses between grids use the workers."""

import json
import os
import signal
import time

import pytest

from hhi_ml.config import compose, override
from hhi_ml.errors import HhiError
from study_runs import SMALL, _children, _study


@pytest.mark.parametrize("grid, named", [
    ("study.q2.coarse_ms=[0,10,12]", "study.q2.coarse_ms: 10 and 12 ms realise as the same 1 sample .10 ms."),
    ("study.q2.fine_step_ms=5", "study.q2.fine_step_ms=5: 5 and 10 ms realise as the same 1 sample .10 ms.; "
                                "15 and 20 ms realise as the same 2 samples .20 ms.")])
def test_a_grid_whose_points_share_a_sample_is_refused_before_training(labelled_dataset, tmp_path, grid, named):
    from hhi_ml.commands import study

    cfg = compose("study", [override("dataset.dir", str(labelled_dataset)), override("paths.root_dir", str(tmp_path)),
                            override("tracking.uri", f"sqlite:///{tmp_path}/mlflow.db"), "experiment=all", grid])
    with pytest.raises(HhiError, match=named):
        study.run(cfg)
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "experiments").exists()  # nothing touched


def test_a_killed_study_resumes_without_retraining_or_duplicates(labelled_dataset, tmp_path):
    proc = _study(labelled_dataset, tmp_path, tmp_path / "out", "experiment=q2", popen=True)
    seen, deadline = [], time.time() + 240
    for line in proc.stdout:
        seen.append(line)
        if "[q2] 3/" in line or time.time() > deadline:
            break
    os.killpg(proc.pid, signal.SIGKILL)  # mid-grid, as a crash or a pulled plug would
    proc.wait()
    assert any("[q2] 3/" in line for line in seen), "".join(seen)
    _, runs = _children(tmp_path)
    done_before = sum(r.info.status == "FINISHED" and r.data.tags.get("role") == "child" for r in runs)
    assert done_before >= 3
    resumed = _study(labelled_dataset, tmp_path, tmp_path / "out", "experiment=q2")
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert f"{done_before} already done" in resumed.stdout
    _, runs = _children(tmp_path)
    children = [r for r in runs if r.data.tags.get("role") == "child"]
    keys = [c.data.tags["job_key"] for c in children]
    assert len(keys) == len(set(keys)) == 8  # 2 participants × 2 delays × 2 folds, each once
    assert all(c.info.status == "FINISHED" for c in children)


def test_a_study_of_other_outputs_answers_for_those(labelled_dataset, tmp_path):
    """data.outputs=[v]: every question reports v only (the study's own reference figures aside);
    a one-block cohort gets no block split in Q0, said so; a mean decoder is not fine-tuned."""
    import shutil

    from hhi_ml.commands import study

    spaced = tmp_path / "one block, v" / "ds"
    shutil.copytree(labelled_dataset, spaced)
    cfg = compose("study", [override("dataset.dir", str(spaced)), override("paths.root_dir", str(tmp_path)),
                            override("tracking.uri", f"sqlite:///{tmp_path}/store, 2/mlflow.db"), "model=mean",
                            "data.outputs=[v]", "experiment=all", *[o for o in SMALL if not o.startswith("model.")]])
    path = study.run(cfg)
    report, results = path.read_text(), json.loads((path.parent / "results.json").read_text())
    assert set(results["q2"]["P01"]["by_output"]) == {"v"}
    assert set(results["q1"]["matrices"]) == {"r2_v", "mse_v"}
    assert {k for k in results["q0_1"] if k.startswith("r2_")} == {"r2_v"}
    assert "pearson_v" in results["q0"]["P01"] and "pearson_omega" not in results["q0"]["P01"]
    assert set(results["q0"]["P01"]["by_split"]) == {"trial"}
    assert "block split for P01, P02: fewer than 3 blocks" in report
    assert "Adaptation: not run (`mean`" in report
    assert sorted(p.name for p in (path.parent / "figures").glob("q2_*")) == ["q2_dead_time.png", "q2_r2_vs_shift_v.png"]
    assert path.parent.name == "quick-mean-trial"


def _whose(item: int) -> tuple[int, int]:
    import os

    return item * item, os.getpid()


def test_the_analyses_between_grids_run_on_the_workers_in_order():
    """``StudyContext.map``: results in the items' order, computed in the worker processes when the
    study has more than one (one worker: here, in this process)."""
    import os
    from types import SimpleNamespace

    from hhi_ml.study.context import StudyContext

    items = list(range(8))
    two = StudyContext.map(SimpleNamespace(study=SimpleNamespace(n_jobs=2)), _whose, items)
    assert [r for r, _ in two] == [i * i for i in items]
    assert os.getpid() not in {pid for _, pid in two}
    one = StudyContext.map(SimpleNamespace(study=SimpleNamespace(n_jobs=1)), _whose, items)
    assert [r for r, _ in one] == [i * i for i in items] and {pid for _, pid in one} == {os.getpid()}


def _timed(item: float) -> tuple[float, float, float]:
    import time

    start = time.monotonic()
    time.sleep(item)
    return item, start, time.monotonic()


def test_the_costliest_analysis_starts_first():
    """``costs``: the costly item, last in the list, starts before any cheap one has ended (in list
    order it would wait for three of them on two workers); the results keep the items' order."""
    from types import SimpleNamespace

    from hhi_ml.study.context import StudyContext

    items = [0.1] * 7 + [0.3]
    done = StudyContext.map(SimpleNamespace(study=SimpleNamespace(n_jobs=2)), _timed, items, costs=items)
    assert [r for r, _, _ in done] == items
    costly_start = done[-1][1]
    assert costly_start < min(end for _, _, end in done[:-1])
