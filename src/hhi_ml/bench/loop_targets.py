"""``make bench ARGS=loop_targets``.

Issue 20's targets on held-out trials of a cohort of another seed: per backend, model and participant,
``hhi-ml loop-train`` (its round 0 is the behaviour-cloned decoder), then ``hhi-ml playback … trials=test``
of both decoders behind their own leader, the next participant's (``closed_loop.new_leader``) and on the
same participants' walks of unseen paths (a 120° hook, a U-turn), beside the admittance and the simulated
human; a table per backend and a verdict per target. Options by environment: ``HHI_ML_BENCH_TARGETS_SEED``
(5), ``_PARTICIPANTS`` (all of the cohort), ``_BACKENDS`` (kinematic,mujoco), ``_MODELS`` (gru; causal too),
``_DIR`` (a bench directory to keep, and to resume in: datasets and finished loop-trains are reused)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from hhi_ml.bench.common import fmt

# the table's cases, in its order ("new leader (P02)" sorts with "new leader")
CASES = ("own leader", "new leader", "unseen paths")


def run() -> None:
    import os

    from hhi_ml.cli import startup
    from hhi_ml.config import compose, override, to_primitive
    from hhi_ml.dataset.io import read_manifest

    def option(key, default):
        return [v for v in os.environ.get(f"HHI_ML_BENCH_TARGETS_{key}", default).split(",") if v]

    startup()
    started = time.perf_counter()
    seed = int(option("SEED", "5")[0])
    root = Path(os.environ.get("HHI_ML_BENCH_TARGETS_DIR") or tempfile.mkdtemp(prefix="hhi-bench-targets-"))
    # the paths no decoder trained on: the study's Q3's (conf/profile/quick.yaml: a 120° hook, a U-turn)
    unseen = override("cohort.paths", to_primitive(compose("study").study.q3.unseen_paths))
    datasets = {"own": _labelled_cohort(root / f"seed{seed}", seed),
                "unseen": _labelled_cohort(root / f"seed{seed}-unseen", seed, unseen)}
    cohort = sorted(read_manifest(datasets["own"]).participants)
    participants = option("PARTICIPANTS", ",".join(cohort))
    print(f"loop_targets: cohort seed {seed} ({len(cohort)} participants) in {root}; datasets ready after "
          f"{time.perf_counter() - started:.0f} s")
    verdicts: dict = {}
    for backend in option("BACKENDS", "kinematic,mujoco"):
        rows = []
        for model in option("MODELS", "gru"):
            for p in participants:
                leader = cohort[(cohort.index(p) + 1) % len(cohort)]  # the next participant's leader
                first = p not in {r["participant"] for r in rows}  # the references once per participant
                rows += _loop_and_play(root, datasets, p, leader, model, backend, references=first)
        for target, status in _print_targets(backend, rows).items():
            verdicts.setdefault(target, {})[backend] = status
    for target, by in verdicts.items():  # "on both robots": every backend run must pass
        status = "FAIL" if "FAIL" in by.values() else " / ".join(dict.fromkeys(by.values()))
        print(f"target {target} on {' and '.join(by)}: {status}")
    print(f"loop_targets: wall time {time.perf_counter() - started:.0f} s on {os.cpu_count()} cores "
          f"(load {os.getloadavg()[0]:.1f})")


def _labelled_cohort(directory: Path, seed: int, *overrides: str) -> Path:
    """A simulated cohort, labelled, in ``directory`` (reused if it is already there and labelled)."""
    from hhi_ml.commands import label, simulate
    from hhi_ml.config import compose
    from hhi_ml.dataset.io import read_manifest

    if not ((directory / "dataset.json").is_file() and read_manifest(directory).labelled):
        simulate.run(compose("simulate", [f"dataset.dir={directory}", f"seed={seed}", *overrides]))
        label.run(compose("label", [f"dataset.dir={directory}"]))
    return directory


def _loop_and_play(root: Path, datasets: dict, participant: str, leader: str, model: str, backend: str,
                   references: bool) -> list[dict]:
    """One participant's rows: the behaviour-cloned (round 0) and loop-trained decoders in every case, and the
    admittance and human references in the same loops (behind the new leader too)."""
    import json

    from hhi_ml.commands import loop_train, playback
    from hhi_ml.config import compose

    store = [f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifacts={root}/artifacts"]
    common = [f"data.participant={participant}", f"backend={backend}", *store]
    out = root / "loop" / f"{participant}-{model}-{backend}"
    started = time.perf_counter()
    if not (out / "loop_train.json").is_file():  # a resumed bench keeps the loop-trains it finished
        loop_train.run(compose("loop_train", [f"dataset.dir={datasets['own']}", f"model={model}", *common, f"out={out}"]))
    loop = json.loads((out / "loop_train.json").read_text())
    trained_s = time.perf_counter() - started
    rows = []
    for follower, r in (("bc", loop["rounds"][0]), ("loop", loop["rounds"][-1])):
        # the references once (the same loop for both decoders); the human always: curvature r is measured against it
        refs = references and follower == "loop"
        offline = {"r2_v": r["r2_v"], "r2_omega": r["r2_omega"]}
        for name, extra in (("own", [f"closed_loop.new_leader=[{leader}]"]), ("unseen", [])):
            o = root / "play" / f"{participant}-{model}-{backend}-{follower}-{name}"
            playback.run(compose("playback", [
                f"model_uri=runs:/{r['run_id']}/decoder", f"dataset.dir={datasets[name]}", *common,
                "mode=closed_loop", "trials=test", "seed=0", "figures=0", f"out={o}", *extra,
                f"closed_loop.references={'[human, admittance]' if refs else '[human]'}"]))
            result = json.loads((o / "playback.json").read_text())
            case = "own leader" if name == "own" else "unseen paths"
            rows.append({**result["summary"], **offline, "participant": participant, "follower": f"{model} {follower}",
                         "case": case})
            for ref, summary in (result["summary"]["references"].items() if refs else ()):
                rows.append({**summary, "participant": participant, "follower": ref, "case": case})
            if name == "own":
                behind = result["cases"]["new_leader"][leader]["summary"]
                case = f"new leader ({leader})"
                rows.append({**behind, **offline, "participant": participant, "follower": f"{model} {follower}",
                             "case": case})
                for ref, summary in (behind["references"].items() if refs else ()):
                    rows.append({**summary, "participant": participant, "follower": ref, "case": case})
    print(f"loop_targets {participant} {model} {backend}: loop-train {loop.get('seconds', trained_s):.0f} s "
          f"({len(loop['rounds']) - 1} rounds), playbacks {time.perf_counter() - started - trained_s:.0f} s")
    return rows


def _print_targets(backend: str, rows: list[dict]) -> dict:
    """The table of one backend (markdown) and issue 20's verdicts for its loop-trained decoders
    ({target: PASS | FAIL | not measured})."""
    print(f"\nloop_targets, {backend}: held-out trials (trials=test), medians over trials; R² offline on the "
          f"held-out recorded trials\n")
    print("| participant | follower | case | completed | RMS force N | lag ms | curvature r | R² v | R² ω |")
    print("|---|---|---|---|---|---|---|---|---|")
    order = list(dict.fromkeys(r["participant"] for r in rows))
    rank = {"bc": 0, "loop": 1, "admittance": 2, "human": 3}  # "gru bc", "gru loop", then the references

    def place(r):
        case = next(i for i, c in enumerate(CASES) if r["case"].startswith(c))
        return order.index(r["participant"]), case, rank[r["follower"].split()[-1]], r["follower"]

    rows = sorted(rows, key=place)
    for r in rows:
        done = f"{r.get('completed', 0)}/{r['trials']} ({fmt(r.get('completed_fraction'), '.2f')})"
        print(f"| {r['participant']} | {r['follower']} | {r['case']} | {done} | {fmt(r.get('rms_force_n'), '.1f')} | "
              f"{fmt(r.get('lag_ms'), '.0f')} | {fmt(r.get('curvature_corr'), '.2f')} | "
              f"{fmt(r.get('r2_v'), '.3f')} | {fmt(r.get('r2_omega'), '.3f')} |")
    ref = {(r["participant"], r["case"], r["follower"]): r for r in rows}
    looped = [r for r in rows if r["follower"].endswith(" loop")]

    statuses = {}

    def verdict(target, checks):  # checks: (where, shown value, met? — None: not measured there)
        missed = [f"{w} {v}" for w, v, ok in checks if ok is False]
        unmeasured = [w for w, _, ok in checks if ok is None]
        if missed:
            status = "FAIL"
        elif len(unmeasured) == len(checks):
            status = "not measured"
        else:
            status = "PASS where measured" if unmeasured else "PASS"
        statuses[target] = status
        notes = ([f"missed: {'; '.join(missed)}"] if missed else []) + ([f"not measured: {'; '.join(unmeasured)}"]
                                                                      if unmeasured else [])
        print(f"target {target} ({backend}): {status}" + (f" ({' | '.join(notes)})" if notes else ""))

    def met(value, test):
        return None if value is None else bool(test(value))

    def where(r):
        return f"{r['participant']} {r['follower']} {r['case']}"

    print()
    for case, floor in (("own leader", 0.95), ("new leader", 0.90), ("unseen paths", 0.90)):
        verdict(f"{case} completed ≥ {floor:.0%}",
                [(where(r), fmt(r.get("completed_fraction"), ".2f"), met(r.get("completed_fraction"), lambda v: v >= floor))
                 for r in looped if r["case"].startswith(case)])
    force = []
    for r in looped:
        human = ref.get((r["participant"], r["case"], "human"), {}).get("rms_force_n")
        adm = ref.get((r["participant"], r["case"], "admittance"), {}).get("rms_force_n")
        f = r.get("rms_force_n")
        ok = None if None in (f, human, adm) else f <= 1.25 * human and f < adm
        force.append((where(r), f"{fmt(f, '.1f')} N vs human {fmt(human, '.1f')}, admittance {fmt(adm, '.1f')}", ok))
    verdict("median RMS force ≤ 1.25 × human's and < admittance's (every case)", force)
    verdict("lag ≤ 300 ms (every case)",
            [(where(r), fmt(r.get("lag_ms"), ".0f"), met(r.get("lag_ms"), lambda v: v <= 300)) for r in looped])
    verdict("curvature r ≥ 0.8 (every case)",
            [(where(r), fmt(r.get("curvature_corr"), ".2f"), met(r.get("curvature_corr"), lambda v: v >= 0.8))
             for r in looped])
    return statuses
