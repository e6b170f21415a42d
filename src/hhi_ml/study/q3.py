"""Q3 — played back on a robot, is the motion human-like, and can live force drive it?

Each participant's own decoder (Q0's) drives a robot on each backend: open loop, over whole
trials with their transients, compared with the human handle path (and with the labels' own
(v, ω), the bound); and closed loop, behind the simulated leader, beside the simulated human
follower and an admittance follower, with the next participant's decoder in the loop and the
next participant's leader guiding (the study's "new leader"). All of it is
:func:`hhi_ml.playback.participant.play_participant`, as ``hhi-ml playback`` runs it.

Profile keys (``study.q3.*``; the quick values are the defaults): ``trials`` (1 | all | test),
``backends`` ([kinematic] | [kinematic, mujoco]), ``closed_loop`` (true), ``partners`` (other
participants for the cross-decoder and new-leader cases, 1), ``transients`` (also decoders
trained on whole trials, ``data.window=false``: false | true), ``figures`` (per-trial figures
per participant, 1), ``playback`` (extra overrides of conf/playback.yaml, []); and the loop-trained
decoders and unseen paths (:mod:`hhi_ml.study.q3_loop`): ``loop_rounds`` (2; null: none),
``loop_overrides`` ([]), ``unseen_paths`` (a hook and a U-turn), ``unseen_blocks`` (1). Every key is
the profile's (conf/profile/quick.yaml); a missing one is named. Each playback is kept on Q3's run
(:meth:`StudyContext.map_keyed`): a resumed study reads it back.
"""

from __future__ import annotations

import base64

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from hhi_ml.config import compose, to_primitive
from hhi_ml.playback import figures as figs_module
from hhi_ml.playback import session
from hhi_ml.playback.participant import PUBLISHED, chosen_trials, play_participant, setup_from
from hhi_ml.errors import HhiError
from hhi_ml.study import q3_loop
from hhi_ml.study.context import Section, StudyContext
from hhi_ml.tables import to_markdown
from hhi_ml.tracking.models import load_decoder

OPEN = (("curvature_corr", "curvature r"), ("heading_agreement", "heading agreement"), ("speed_dtw", "speed DTW [m/s]"),
        ("start_speed_error", "start speed error [m/s]"), ("endpoint_error_m", "end-point error [m]"),
        ("path_rmse_m", "path RMSE [m]"), ("peak_wheel_speed", "peak wheel [rad/s]"), ("limited_fraction", "shaper limited"))
CLOSED = (("completed_fraction", "completed"), ("progress", "path walked"), ("rms_force_n", "RMS force [N]"),
          ("lateral_max_m", "max lateral [m]"), ("jerk_rms", "jerk RMS [m/s³]"), ("oscillation", "oscillation"),
          ("lag_ms", "lag [ms]"))


# Every key is read from the profile (conf/profile/quick.yaml, the one place of their defaults).
KEYS = ("trials", "backends", "closed_loop", "partners", "transients", "figures", "playback",
        "loop_rounds", "loop_overrides", "unseen_paths", "unseen_blocks")


def options(ctx: StudyContext) -> dict:
    missing = [k for k in KEYS if OmegaConf.select(ctx.cfg, f"study.q3.{k}", default="???") == "???"]
    if missing:
        raise HhiError(f"study.q3: missing {', '.join(missing)} (conf/profile/quick.yaml has every Q3 key)")
    return {k: to_primitive_value(OmegaConf.select(ctx.cfg, f"study.q3.{k}")) for k in KEYS}


def to_primitive_value(value):
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def _decoders(ctx: StudyContext, q0_rows, opts) -> tuple[dict[str, dict[str, dict[str, str]]], dict]:
    """({variant: {backend: {participant: decoder URI}}}, {backend: {participant: loop_train.json}}): Q0's
    decoders, whole-trial ones if asked, and those trained in the loop on each robot (played on their own)."""
    rows = q0_rows if q0_rows is not None else ctx.study.train("q0", ctx.per_participant_jobs(),
                                                               describe="one decoder per participant")
    backends = list(opts["backends"])

    def on_every_robot(rows):
        by_person = {r["participant"]: f"runs:/{r['run_id']}/decoder" for r in rows}
        return {backend: by_person for backend in backends}

    out = {"window": on_every_robot(rows)}
    if opts["transients"]:
        jobs = ctx.per_participant_jobs(extra=["data.window=false"], variant="transients")
        out["transients"] = on_every_robot(ctx.study.train("q3", jobs, describe="decoders trained on whole trials "
                                                                                "(with transients)"))
    loops: dict = {}
    if opts["loop_rounds"] is not None and opts["closed_loop"]:
        loops = q3_loop.train(ctx, backends, int(opts["loop_rounds"]), opts["loop_overrides"])
        out["loop"] = {backend: {p: f"runs:/{r['final_run_id']}/decoder" for p, r in by.items()}
                       for backend, by in loops.items()}
    return out, loops


class _Prepared:
    """What the playbacks share, made on first use only (a resumed study that reads every playback
    back loads no decoder and integrates no leader): decoders by URI, each participant's chosen
    trials with their leaders and simulated humans, the unseen-paths dataset."""

    def __init__(self, ctx: StudyContext, opts: dict, window: dict[str, str]):
        self.ctx, self.opts, self.window = ctx, opts, window
        self._decoders: dict = {}
        self._loops = None
        self._unseen = None
        self._unseen_frames: dict = {}

    def decoder(self, uri: str):
        if uri not in self._decoders:
            self._decoders[uri] = load_decoder(uri)
        return self._decoders[uri]

    def loops(self, partners: dict[str, list[str]]) -> dict:
        """Each participant's chosen trials (the window decoder's) and, integrated at once for every
        participant and case (the walker's cost is per step, not per trial), the leaders and simulated
        humans behind their own leader, each new leader (``partners``) and on the unseen paths:
        ``{"chosen": {p: trials}, "own": {p: prepared}, "new": {p: {q: prepared}}, "unseen": {p: prepared}}``.
        Every decoder variant's playback reuses them (the human's path is what curvature r is measured on)."""
        if self._loops is None:
            ctx, people = self.ctx, self.ctx.participants
            chosen = {p: chosen_trials(self.decoder(self.window[p]), ctx.dataset_dir, ctx.frame(p), p,
                                       self.opts["trials"]) for p in people}
            worlds, where = [], []
            for p in people:
                worlds.append((session.world_of(ctx.manifest, ctx.truth(p), ctx.truth(p), ctx.truth(p)), chosen[p]))
                where.append(("own", p, None))
                for q in partners[p]:
                    worlds.append((session.world_of(ctx.manifest, ctx.truth(p), ctx.truth(q), ctx.truth(p)), chosen[p]))
                    where.append(("new", p, q))
            unseen = self.unseen()
            if unseen["dataset_dir"] is not None:
                for p in people:
                    worlds.append((session.world_of(unseen["manifest"], *[unseen["manifest"].participants[p]["truth"]] * 3),
                                   self.unseen_trials(p)))
                    where.append(("unseen", p, None))
            base = setup_from(to_primitive(compose("playback", ["model_uri=study", "data.participant=study",
                                                                f"seed={int(ctx.cfg.seed)}", *self.opts["playback"]])),
                              ctx.rate_hz, ctx.manifest.provenance)
            out: dict = {"chosen": chosen, "own": {}, "new": {p: {} for p in people}, "unseen": {}}
            for (case, p, q), made in zip(where, session.prepare(worlds, base)):
                if case == "new":
                    out["new"][p][q] = made
                else:
                    out[case][p] = made
            self._loops = out
        return self._loops

    def unseen_frame(self, p: str):
        """``p``'s samples on the unseen paths (read once; the playbacks of every variant get them)."""
        from hhi_ml.dataset.io import read_participant

        if p not in self._unseen_frames:
            unseen = self.unseen()
            self._unseen_frames[p] = read_participant(unseen["dataset_dir"], p, manifest=unseen["manifest"])
        return self._unseen_frames[p]

    def unseen_trials(self, p: str) -> list:
        """The trials of ``p`` on the unseen paths, as playback chooses them there (``trials=all``)."""
        unseen = self.unseen()
        walks = session.unseen_trials(self.decoder(self.window[p]), unseen["dataset_dir"], unseen["manifest"], p)
        return session.select_trials(self.unseen_frame(p), "all", walks)

    def unseen(self) -> dict:
        if self._unseen is None:
            directory, manifest = q3_loop.unseen_dataset(self.ctx, self.opts["unseen_paths"],
                                                         int(self.opts["unseen_blocks"]))
            self._unseen = {"dataset_dir": directory, "manifest": manifest}
        return self._unseen


def _medians(summaries: list[dict], keys) -> dict:
    """Medians over participants; completion pooled over all their trials (k of n)."""
    out = {}
    for key, _ in keys:
        if key == "completed_fraction":
            done = [(s["completed"], s["trials"]) for s in summaries if s.get("completed") is not None]
            out[key] = sum(c for c, _ in done) / sum(n for _, n in done) if done else None
            out["completed"], out["trials"] = sum(c for c, _ in done), sum(n for _, n in done)
            continue
        values = [s.get(key) for s in summaries if s.get(key) is not None]
        out[key] = float(np.median(values)) if values else None
    return out


def _table(rows: dict[str, dict], keys) -> str:
    rows = {name: r for name, r in rows.items() if any(r.get(key) is not None for key, _ in keys)}
    frame = pd.DataFrame({name: {label: r.get(key) for key, label in keys} for name, r in rows.items()}).T
    return to_markdown(frame.rename_axis("follower / case"))


def run(ctx: StudyContext, q0_rows: list[dict] | None = None) -> Section:
    missing = [o for o in ("v", "omega") if o not in ctx.outputs]
    if missing:  # a robot needs both: a decoder of v alone cannot be played back
        md = ["## Q3 — played back on a robot, is the motion human-like; can live force drive it?", "",
              f"Not asked: the robot needs a decoder of (v, ω), and this study's decoders predict "
              f"{', '.join(ctx.outputs)} (data.outputs), without {', '.join(missing)}.", ""]
        return Section("q3", {"skipped": f"outputs {list(ctx.outputs)} lack {missing}"}, "\n".join(md))
    import torch

    torch.set_num_threads(1)
    opts = options(ctx)
    uris, loops = _decoders(ctx, q0_rows, opts)
    people = ctx.participants
    results: dict = {"options": opts, "participants": {}, "published": PUBLISHED}
    figures, collected = [], {}
    skipped = q3_loop.unseen_skipped(ctx, opts["unseen_paths"]) if opts["closed_loop"] else "no closed loop"
    results["unseen_paths"] = ({"skipped": skipped} if skipped else
                               {"dataset_dir": str(q3_loop.unseen_dir(ctx)), "paths": opts["unseen_paths"]})
    shared = _Prepared(ctx, opts, uris["window"][opts["backends"][0]])
    # the next participant(s): their decoder in the loop, and their leader guiding (the study's "new leader")
    partners_of = {p: [q for q in (people[(i + j) % len(people)] for j in range(1, 1 + int(opts["partners"])))
                       if q != p] for i, p in enumerate(people)}
    specs, parts = [], []
    for variant, by_backend in uris.items():
        for backend, by_person in by_backend.items():
            cfg = to_primitive(compose("playback", ["model_uri=study", "data.participant=study", f"backend={backend}",
                                                    f"seed={int(ctx.cfg.seed)}", *opts["playback"]]))
            for p in people:
                partners = partners_of[p]
                specs.append((variant, backend, p, partners, cfg))
                # what decides this playback: the decoders (their runs are keyed), the options, the config
                parts.append({"analysis": "q3_play", "variant": variant, "backend": backend, "participant": p,
                              "decoder": by_person[p], "others": {q: by_person[q] for q in partners},
                              "seed": int(ctx.cfg.seed), "playback": cfg, "unseen": not skipped,
                              "options": {k: opts[k] for k in ("trials", "closed_loop", "figures", "playback",
                                                               "unseen_paths", "unseen_blocks")}})

    def task(n: int) -> tuple:
        variant, backend, p, partners, cfg = specs[n]
        by_person = uris[variant][backend]
        setup = setup_from(cfg, ctx.rate_hz, ctx.manifest.provenance)
        common = dict(dataset_dir=ctx.dataset_dir, manifest=ctx.manifest, frame=ctx.frame(p), participant=p,
                      trials=opts["trials"], setup=setup, n_figures=int(opts["figures"]), summary_figure=False)
        closed = None
        if opts["closed_loop"]:
            made = shared.loops(partners_of)
            closed = dict(others={q: shared.decoder(by_person[q]) for q in partners}, new_leaders=partners,
                          admittance=cfg["admittance"], chosen=made["chosen"][p], prepared=made["own"][p],
                          prepared_new_leaders=made["new"][p],
                          unseen=None if skipped else {**shared.unseen(), "frame": shared.unseen_frame(p)},
                          prepared_unseen=made["unseen"].get(p))
        return f"q3_{variant}_{backend}_", shared.decoder(by_person[p]), common, closed

    # each (variant, backend, participant) on a worker: the playbacks are independent; the physics
    # engine's take about twice the kinematic robot's (its 2 ms steps), so they start first
    costs = [2.0 if backend == "mujoco" else 1.0 for _, backend, *_ in specs]
    for (variant, backend, p, *_), (entry, pngs) in zip(specs, ctx.map_keyed("q3", play, task, parts, costs)):
        figures += [ctx.figure_png(base64.b64decode(png), name) for name, png in pngs.items()]
        results["participants"].setdefault(p, {}).setdefault(variant, {})[backend] = entry
        collected.setdefault((variant, backend), []).append(entry)
        ctx.log(f"[q3] {variant} decoder of {p} on {backend}: open loop"
                + (", closed loop" if opts["closed_loop"] else ""))
    overall = {}
    for (variant, backend), entries in collected.items():
        o = {"open_loop": _medians([e["open_loop"] for e in entries], OPEN),
             "labels": _medians([e["open_loop"]["references"].get("labels", {}) for e in entries], OPEN)}
        if opts["closed_loop"]:
            o.update(_closed_medians(entries))
        overall[f"{variant}/{backend}"] = o
        if opts["closed_loop"]:
            summaries = {k: o[k] for k in ("decoder", "human", "admittance", "other participant's decoder", "new leader",
                                           "unseen paths") if k in o}
            figures.append(ctx.figure(figs_module.summary_figure(
                f"Q3 closed loop ({variant} decoders, {backend}): medians over participants", summaries,
                tuple(k for k, _ in CLOSED)), f"q3_{variant}_{backend}_closed_loop_summary.png"))
    results["overall"] = overall
    rounds = {}
    for backend, by in loops.items():
        per_round, refs = q3_loop.per_round(by), q3_loop.references(by)
        rounds[backend] = {"rounds": per_round, "references": refs,
                           "participants": {p: {"final_run_id": r["final_run_id"], "rounds": r["rounds"],
                                                "seconds": r["seconds"]} for p, r in by.items()}}
        figures.append(ctx.figure(q3_loop.round_figure(
            f"Q3 loop training on the {backend} robot, round by round (held-out trials)", by, per_round, refs),
            f"q3_loop_{backend}_rounds.png"))
    results["loop_training"] = rounds
    return Section("q3", results, _markdown(ctx, opts, overall, collected, rounds), figures)


def _closed_medians(entries: list[dict]) -> dict:
    """Medians over participants of every closed-loop case of one (variant, backend)."""
    o = {"decoder": _medians([e["closed_loop"] for e in entries], CLOSED)}
    for ref in ("human", "admittance"):
        o[ref] = _medians([e["closed_loop"]["references"].get(ref, {}) for e in entries], CLOSED)
    o["other participant's decoder"] = _medians([s for e in entries for s in e["cross"].values()], CLOSED)
    o["new leader"] = _medians([s for e in entries for s in e["new_leader"].values()], CLOSED)
    for ref in ("human", "admittance"):  # the same loops behind the new leader
        o[f"new leader: {ref}"] = _medians([s.get("references", {}).get(ref, {}) for e in entries
                                            for s in e["new_leader"].values()], CLOSED)
    if any(e.get("unseen") for e in entries):
        o["unseen paths"] = _medians([e["unseen"] for e in entries if e.get("unseen")], CLOSED)
        for ref in ("human", "admittance"):
            o[f"unseen paths: {ref}"] = _medians([e["unseen"].get("references", {}).get(ref, {}) for e in entries
                                                  if e.get("unseen")], CLOSED)
    return o


def play(task: tuple) -> tuple[dict, dict[str, bytes]]:
    """One participant's decoder on one backend, open loop and (``closed``) closed loop: (its
    results entry, {figure name: PNG in base64}: JSON, as the study keeps it). ``task`` = (figure prefix, decoder, play_participant's
    common arguments, closed-loop arguments or None)."""
    import torch

    from hhi_ml.study.context import png_bytes

    torch.set_num_threads(1)
    prefix, decoder, common, closed = task
    opened, figs = play_participant(decoder, mode="open_loop", **common)
    entry = {"open_loop": opened["summary"], "open_loop_trials": opened["trials"]}
    pngs = {f"{prefix}{name}": png_bytes(f) for name, f in figs.items()}
    if closed is not None:
        # the prepared leaders and humans are of the window decoder's chosen trials: another
        # decoder (whole trials) may choose others, and then integrates its own
        same = chosen_trials(decoder, common["dataset_dir"], common["frame"], common["participant"],
                             common["trials"]) == closed["chosen"]
        out, figs = play_participant(decoder, mode="closed_loop", others=closed["others"],
                                     new_leaders=closed["new_leaders"], admittance=closed["admittance"],
                                     prepared=closed["prepared"] if same else None,
                                     prepared_new_leaders=closed["prepared_new_leaders"] if same else None, **common)
        entry.update(closed_loop=out["summary"], closed_loop_trials=out["trials"], admittance=out["admittance"],
                     cross={q: c["summary"] for q, c in out["cases"]["decoders"].items()},
                     new_leader={q: c["summary"] for q, c in out["cases"]["new_leader"].items()})
        pngs.update({f"{prefix}{name}": png_bytes(f) for name, f in figs.items()})
        unseen = closed.get("unseen")
        if unseen is not None:  # every walk there is one the decoder never trained on
            walked, _ = play_participant(decoder, mode="closed_loop", admittance=closed["admittance"],
                                         prepared=closed["prepared_unseen"],
                                         **{**common, **unseen, "trials": "all", "n_figures": 0})
            entry.update(unseen={**walked["summary"], "trials_played": walked["trials_played"]},
                         unseen_trials=walked["trials"])
    return entry, {name: base64.b64encode(png).decode("ascii") for name, png in pngs.items()}


def _verdict_open(o: dict) -> str:
    d, bound = o["open_loop"], o["labels"]
    corr, agree = d.get("curvature_corr"), d.get("heading_agreement")
    if corr is None or agree is None:
        return "No playback could be compared (every path too short)."
    like = corr >= 0.5 and agree >= 0.6
    text = (("Yes, in shape" if like else "Not clearly") + f": the decoded playback's curvature correlates with the "
            f"handle path's at median r = {corr:.2f} and {100 * agree:.0f} % of its segments turn the same way "
            f"(the labels' own (v, ω) through the same shaper: r = {bound.get('curvature_corr') or float('nan'):.2f}, "
            f"{100 * (bound.get('heading_agreement') or float('nan')):.0f} %); its speed profile is "
            f"{d.get('speed_dtw') or float('nan'):.2f} m/s from the human's after re-timing (DTW), while the end point "
            f"is {d.get('endpoint_error_m') or float('nan'):.2f} m off — drift, which the study did not score.")
    start = d.get("start_speed_error")
    if start is not None and start > 0.2:
        text += (f" In the first second the robot runs {start:.2f} m/s faster than the human, who starts from rest: "
                 "the decoder never learned a start.")
    return text


def _verdict_closed(o: dict) -> str:
    d, h, a = o["decoder"], o["human"], o["admittance"]

    def pct(x):
        return "n/a" if x is None else f"{100 * x:.0f} %"

    def num(x, unit, digits=1):
        return "n/a" if x is None else f"{x:.{digits}f} {unit}"

    done, human_done = d.get("completed_fraction") or 0.0, h.get("completed_fraction") or 0.0
    verdict = "Yes" if done >= 0.8 * max(human_done, 1e-9) and done > 0 else "Partly" if done > 0 else "No"
    text = (verdict + f" ({d.get('completed', 0)} of {d.get('trials', 0)} trials): behind the simulated leader the decoder completed {pct(d.get('completed_fraction'))} "
            f"of the trials (median {pct(d.get('progress'))} of the path walked), the simulated human follower "
            f"{pct(h.get('completed_fraction'))} and the admittance follower {pct(a.get('completed_fraction'))} "
            f"({pct(a.get('progress'))} walked). Median RMS handle force: decoder {num(d.get('rms_force_n'), 'N')}, "
            f"human {num(h.get('rms_force_n'), 'N')}, admittance {num(a.get('rms_force_n'), 'N')} "
            f"(published, for scale: partnered human stepping 10–30 N); lag behind the leader's speed changes: "
            f"decoder {num(d.get('lag_ms'), 'ms', 0)}, human {num(h.get('lag_ms'), 'ms', 0)} (published: a robot "
            f"follower of dancers lagged 224 ± 194 ms).")
    cross, new = o.get("other participant's decoder", {}), o.get("new leader", {})
    if cross.get("completed_fraction") is not None or new.get("completed_fraction") is not None:
        text += (f" Another participant's decoder in the loop completed {pct(cross.get('completed_fraction'))}; "
                 f"with a new leader, the participant's own decoder completed {pct(new.get('completed_fraction'))}.")
    unseen = o.get("unseen paths", {})
    if unseen.get("completed_fraction") is not None:
        text += (f" On paths it never trained on it completed {pct(unseen.get('completed_fraction'))} "
                 f"({unseen.get('completed', 0)} of {unseen.get('trials', 0)}; the simulated human "
                 f"{pct(o.get('unseen paths: human', {}).get('completed_fraction'))}).")
    return text


VARIANTS = {"window": "behaviour-cloned", "transients": "behaviour-cloned, whole trials", "loop": "loop-trained"}
CASES = (("decoder", "own leader"), ("other participant's decoder", "another participant's decoder"),
         ("new leader", "new leader"), ("unseen paths", "unseen paths"))


def _closed_table(overall: dict, backend: str) -> str:
    """One backend's closed loop: every decoder variant and the references, in every case."""
    rows, refs = {}, None
    for key, o in overall.items():
        variant, on = key.split("/")
        if on != backend or "decoder" not in o:
            continue
        for case, label in CASES:
            if case in o:
                rows[f"{VARIANTS.get(variant, variant)} · {label}"] = o[case]
        refs = refs or o
    for ref in ("human", "admittance"):
        for case, label in (("", "own leader"), ("new leader: ", "new leader"), ("unseen paths: ", "unseen paths")):
            if refs and f"{case}{ref}" in refs:
                rows[f"{ref} · {label}"] = refs[f"{case}{ref}"]
    return _table(rows, CLOSED)


def _markdown(ctx, opts, overall, collected, rounds) -> str:
    backends = list(dict.fromkeys(key.split("/")[1] for key in overall))
    md = ["## Q3 — played back on a robot, is the motion human-like, and can live force drive it?", "",
          f"Decoder: `{ctx.model_name}` (each participant's own, Q0's"
          + (", one trained on whole trials" if opts["transients"] else "")
          + (f", and one trained in the loop ({opts['loop_rounds']} rounds, on each robot)" if rounds else "")
          + f"); trials per participant: {opts['trials']}; backends: {', '.join(opts['backends'])}. Open loop: the "
          "decoder's (v, ω) over whole trials (with their transients), through the command shaper, drive the robot "
          "from rest; the labels' own (v, ω) through the same shaper are the bound. Closed loop: the simulated leader "
          "walks the same paths holding the handle and the robot follows; the wrench comes from the leader's arm and "
          "the robot's motion, sensed with the participant's sensor and grip, at the dataset rate (docs/playback.md). "
          "A new leader is the next participant's arm and pace; the unseen paths are the same participants (the "
          "same seed) walking paths no decoder trained on"
          + (f" ({', '.join(opts['unseen_paths'])})" if opts.get("unseen_paths") else "") + ".", ""]
    for key, o in overall.items():
        md += [f"**{key}** — open loop, medians over participants:", "",
               _table({"decoder": o["open_loop"], "labels (bound)": o["labels"]}, OPEN)]
    for backend in backends:
        if any("decoder" in o for key, o in overall.items() if key.endswith(f"/{backend}")):
            md += [f"**{backend}** — closed loop, medians over participants (completion pooled over their trials):", "",
                   _closed_table(overall, backend)]
    md += ["Published figures, for scale (not ours): partnered human stepping runs at 10–30 N of interaction force; "
           "a robot follower of dancers lagged 224 ± 194 ms.", ""]
    for key, o in overall.items():
        md += [f"**Answer (playback, {key}).** " + _verdict_open(o), ""]
        if "decoder" in o:
            md += [f"**Answer (in the loop, {key}).** " + _verdict_closed(o), ""]
    for backend, r in rounds.items():
        md += [f"**Loop training, round by round ({backend})** — medians over participants on their held-out trials "
               f"(figure `q3_loop_{backend}_rounds.png`):", "", q3_loop.round_table(r["rounds"], r["references"]),
               f"**Answer (loop training, {backend}).** " + q3_loop.round_answer(backend, r["rounds"], r["references"]),
               ""]
    return "\n".join(md)
