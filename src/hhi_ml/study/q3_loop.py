"""Q3's decoders trained in the loop, and the paths none of Q3's decoders trained on.

Each participant's decoder of the study's model is trained in the loop on each of Q3's robots,
as ``hhi-ml loop-train`` trains it (:func:`hhi_ml.looptrain.train.train_in_loop`, conf/loop_train.yaml
with the study's model, data and seed): round 0 behaviour-cloned on the recorded trials, then
``study.q3.loop_rounds`` rounds of rollouts behind the participant's simulated leader on the
training trials, labelled by the dataset's own labeller. Every round is measured on the held-out
trials (offline R², and closed-loop completion, force, lag, curvature); the report shows how they
moved, round by round (:func:`round_table`, :func:`round_figure`).

Resumable as the study's decoders are: a loop training is keyed by its resolved config, the
data's hash and the code of the loop (``orchestration.keys.loop_code_version``); a finished one of
this study is read back (its ``loop_train.json`` on the parent run), an unfinished one is deleted
with its rounds and run again.

The unseen paths: the same participants (the same seed: a participant's parameters depend on the
seed alone) walking ``study.q3.unseen_paths``, simulated into ``OUT/unseen_paths``. Only for a
simulated cohort: a recording has no one to walk them again.
"""

from __future__ import annotations

import numpy as np
from omegaconf import OmegaConf

from hhi_ml.config import compose, override, to_primitive
from hhi_ml.errors import HhiError
from hhi_ml.looptrain.evaluate import MEASURES
from hhi_ml.looptrain.record import RESULT
from hhi_ml.looptrain.train import PARENT_ROLE, train_in_loop
from hhi_ml.orchestration.keys import job_key, loop_code_version
from hhi_ml.study.context import StudyContext
from hhi_ml.tables import to_markdown

ROUND_COLUMNS = (("completed_fraction", "completed"), ("rms_force_n", "RMS force [N]"), ("lag_ms", "lag [ms]"),
                 ("curvature_corr", "curvature r"), ("r2_v", "offline R² v"), ("r2_omega", "offline R² ω"))


def configs(ctx: StudyContext, backends, rounds: int, extra=()) -> list[tuple[str, str, dict, str]]:
    """(participant, backend, resolved loop_train config, key) of every loop training Q3 asks for."""
    out = []
    for backend in backends:
        for p in ctx.participants:
            cfg = to_primitive(compose("loop_train", [
                *ctx.common, override("dataset.dir", str(ctx.dataset_dir)), override("data.participant", p),
                f"backend={backend}", f"loop.rounds={int(rounds)}", "question=q3",
                override("playback_seed", ctx.cfg.seed), override("out", str(ctx.out / "loop" / f"{p}-{backend}")),
                *extra]))
            keyed = {k: v for k, v in cfg.items() if k != "out"}  # where it writes cannot change what it learns
            out.append((p, backend, cfg, job_key(keyed, ctx.data_hash, loop_code_version())))
    return out


def train(ctx: StudyContext, backends, rounds: int, extra=()) -> dict[str, dict[str, dict]]:
    """{backend: {participant: loop_train.json content}}: finished ones read back, the rest trained
    (in the study's worker processes, one loop training each)."""
    import mlflow

    jobs = configs(ctx, backends, rounds, extra)
    client, name = ctx.study.client, ctx.study.name
    runs = ctx.study._search(f"tags.study = '{name}' and tags.role = '{PARENT_ROLE}'")
    finished, stale = {}, []
    for run in runs:
        key = run.data.tags.get("loop_key")
        if run.info.status == "FINISHED" and key not in finished:
            try:
                finished[key] = mlflow.artifacts.load_dict(f"{run.info.artifact_uri}/{RESULT}")
                continue
            except Exception:  # killed between the end of its rounds and this artefact: train it again
                pass
        stale.append(run.info.run_id)
    if stale:  # a loop training cut short, with its rounds: it runs again below
        rounds_of = [r.info.run_id for parent in stale for r in ctx.study._search(
            f"tags.mlflow.parentRunId = '{parent}'")]
        ctx.study._delete(rounds_of + stale)
    todo = [(cfg, {"study": name, "loop_key": key, "code_version": loop_code_version()})
            for _, _, cfg, key in jobs if key not in finished]
    ctx.log(f"[q3] loop training ({int(rounds)} rounds, {', '.join(backends)}): {len(jobs)} participants × robots, "
            f"{len(jobs) - len(todo)} already done, training {len(todo)}")
    costs = [2.0 if cfg["backend"]["name"] == "mujoco" else 1.0 for cfg, _ in todo]
    for result in ctx.map(_train_one, todo, costs):
        finished[result["key"]] = result
        ctx.log(f"[q3] loop-trained {result['participant']} on {result['backend']}: " + _last(result))
    out: dict = {}
    for p, backend, _, key in jobs:
        out.setdefault(backend, {})[p] = finished[key]
    return out


def _train_one(task) -> dict:
    """One loop training on a worker: (resolved config, tags of its runs) → loop_train.json content."""
    cfg, tags = task
    result = train_in_loop(OmegaConf.create(cfg), extra_tags=tags, log=lambda message: None)
    return {**result, "key": tags["loop_key"]}


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def _last(result: dict) -> str:
    first, last = result["rounds"][0], result["rounds"][-1]
    return (f"held-out trials completed {_pct(first.get('completed_fraction'))} (round 0) → "
            f"{_pct(last.get('completed_fraction'))} (round {last['round']}), in {result['seconds']:.0f} s")


def per_round(results: dict[str, dict]) -> list[dict]:
    """Medians over participants of each round's measures (completion pooled: k of n held-out trials)."""
    n = min(len(r["rounds"]) for r in results.values())
    out = []
    for i in range(n):
        rows = [r["rounds"][i] for r in results.values()]
        done = [(row["closed_loop"].get("completed"), row["closed_loop"].get("trials")) for row in rows]
        done = [(c, t) for c, t in done if c is not None and t]
        entry = {"round": i, "completed": sum(c for c, _ in done), "trials": sum(t for _, t in done)}
        entry["completed_fraction"] = entry["completed"] / entry["trials"] if entry["trials"] else None
        for key in ("rms_force_n", "lag_ms", "curvature_corr", "r2_v", "r2_omega"):
            values = [row.get(key) for row in rows if row.get(key) is not None]
            entry[key] = float(np.median(values)) if values else None
        out.append(entry)
    return out


def references(results: dict[str, dict]) -> dict[str, dict]:
    """The human's and the admittance's medians over participants on the same held-out trials."""
    out = {}
    for ref in ("human", "admittance"):
        values = [r["references"].get(ref) or {} for r in results.values()]
        out[ref] = {k: (float(np.median(v)) if (v := [x.get(k) for x in values if x.get(k) is not None]) else None)
                    for k in MEASURES}
    return out


def round_table(rounds: list[dict], refs: dict[str, dict]) -> str:
    import pandas as pd

    rows = {f"round {r['round']}" + (" (behaviour cloning)" if r["round"] == 0 else ""):
            {label: r.get(key) for key, label in ROUND_COLUMNS} for r in rounds}
    for ref, values in refs.items():
        rows[ref] = {label: values.get(key) for key, label in ROUND_COLUMNS}
    return to_markdown(pd.DataFrame(rows).T.rename_axis("decoder"))


def round_figure(title: str, results: dict[str, dict], rounds: list[dict], refs: dict[str, dict]):
    """Per round: completion, RMS force, lag (closed loop, held-out trials) and offline R² — each
    participant thin, the median thick; the human and the admittance as dashed lines."""
    from hhi_ml import plots

    panels = (("completed_fraction", "completed (held-out trials)"), ("rms_force_n", "RMS handle force [N]"),
              ("lag_ms", "lag behind the leader [ms]"), ("r2", "offline R² (held-out recorded trials)"))
    fig, axes = plots.plt.subplots(1, len(panels), figsize=(3.3 * len(panels), 3.4))
    x = [r["round"] for r in rounds]
    for ax, (key, label) in zip(axes, panels):
        series = [("r2_v", "v", "tab:blue"), ("r2_omega", "ω", "tab:orange")] if key == "r2" else [(key, "median", "k")]
        for k, name, color in series:
            for result in results.values():
                ax.plot(x, [_nan(row.get(k)) for row in result["rounds"][:len(x)]], color=color, alpha=0.25, lw=0.8)
            ax.plot(x, [_nan(r.get(k)) for r in rounds], color=color, lw=2.2, marker="o", label=name)
        if key != "r2":
            for ref, style in (("human", ("tab:green", "--")), ("admittance", ("tab:purple", ":"))):
                value = refs.get(ref, {}).get(key)
                if value is not None:
                    ax.axhline(value, color=style[0], ls=style[1], lw=1.2, label=ref)
        ax.set_xticks(x)
        ax.set_xlabel("round")
        ax.set_title(label, fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _nan(value):
    return np.nan if value is None else value


def round_answer(backend: str, rounds: list[dict], refs: dict[str, dict]) -> str:
    """The round-by-round answer, written from this study's numbers."""
    def num(x, digits=1):
        return "n/a" if x is None else f"{x:.{digits}f}"

    steps = "; ".join(f"round {r['round']}: {r['completed']} of {r['trials']} completed, {num(r['rms_force_n'])} N, "
                      f"lag {num(r['lag_ms'], 0)} ms, R² v {num(r['r2_v'], 2)} / ω {num(r['r2_omega'], 2)}"
                      for r in rounds)
    first, last = rounds[0], rounds[-1]
    moved = []
    if None not in (first["completed_fraction"], last["completed_fraction"]):
        moved.append(f"completion went from {_pct(first['completed_fraction'])} to {_pct(last['completed_fraction'])}")
    if None not in (first["rms_force_n"], last["rms_force_n"]):
        moved.append(f"the handle force from {num(first['rms_force_n'])} to {num(last['rms_force_n'])} N "
                     f"(the simulated human {num(refs['human'].get('rms_force_n'))} N, the admittance "
                     f"{num(refs['admittance'].get('rms_force_n'))} N)")
    r2 = [(first.get(k), last.get(k)) for k in ("r2_v", "r2_omega")]
    if all(None not in pair for pair in r2):
        change = max(abs(b - a) for a, b in r2)
        moved.append("while offline R² " + ("barely moved" if change < 0.05 else "changed") +
                     f" (v {num(r2[0][0], 2)} → {num(r2[0][1], 2)}, ω {num(r2[1][0], 2)} → {num(r2[1][1], 2)})")
    return (f"On the {backend} robot, behind each participant's own simulated leader on their held-out trials, "
            + ", ".join(moved) + f". Round by round (medians over participants): {steps}. Offline R² is scored on "
            "the recorded follower's labels, which the loop-trained decoder is no longer trained to copy: it does "
            "not see what the loop measures.")


def unseen_skipped(ctx: StudyContext, paths) -> str | None:
    """Why the unseen paths cannot be walked here, or None."""
    if not paths:
        return "not asked (study.q3.unseen_paths is empty)"
    if ctx.manifest.provenance.get("source") != "simulator":
        return "the dataset is a recording: nobody can walk other paths in it again"
    return None


def unseen_dir(ctx: StudyContext):
    return ctx.out / "unseen_paths"


def unseen_dataset(ctx: StudyContext, paths, blocks: int):
    """(directory, manifest) of the cohort's participants walking ``paths`` (a mapping name → segments),
    simulated with the dataset's seed, rate and sensor into ``OUT/unseen_paths``; or (None, why not)."""
    from hhi_ml.dataset.io import read_manifest, write_dataset
    from hhi_ml.sim.cohort import simulate_clean, simulate_cohort
    from hhi_ml.sim.sensor import WrenchSensor

    why = unseen_skipped(ctx, paths)
    if why:
        return None, why
    prov = ctx.manifest.provenance
    sensor = WrenchSensor(**{k: tuple(v) if isinstance(v, list) else v for k, v in prov.get("sensor", {}).items()})
    dt = float(prov.get("integration_dt_s", 0.002))
    try:
        # the same people: the same seed and follower family (dataset.json names a family other than first_order)
        family = str(prov.get("follower_model", "first_order"))
        clean = simulate_clean(int(prov["participants"]), int(blocks), int(prov["seed"]), dt, paths, family)
        manifest, frames = simulate_cohort(participants=int(prov["participants"]), blocks=int(blocks),
                                           seed=int(prov["seed"]), sample_rate_hz=ctx.rate_hz, dt=dt, sensor=sensor,
                                           clean=clean, follower_tracking=bool(prov.get("follower_tracking")),
                                           paths=paths, follower_model=family)
    except (KeyError, ValueError) as exc:
        raise HhiError(f"study.q3.unseen_paths: {exc}") from None
    target = unseen_dir(ctx)
    write_dataset(target, manifest, frames, overwrite=True)  # the seed recreates it: nothing is lost
    return target, read_manifest(target)
