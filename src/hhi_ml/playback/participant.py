"""A participant's whole playback — what ``hhi-ml playback`` writes and the study's Q3 reads.

``play_participant`` returns the content of ``playback.json`` (plain, JSON-safe) and the
figures; it takes decoders, data and a :class:`~hhi_ml.playback.session.Setup` (made from plain
config dicts by :func:`setup_from`), and knows nothing of Hydra or MLflow.
"""

from __future__ import annotations

from typing import Any

from hhi_ml.errors import HhiError
from hhi_ml.playback import figures as figs
from hhi_ml.playback import session
from hhi_ml.playback.measures import MeasureOptions
from hhi_ml.robot.shaper import ShaperLimits
from hhi_ml.robot.unicycle import DiffDriveRobot
from hhi_ml.sim.participant import RANGES
from hhi_ml.sim.sensor import WrenchSensor

MODES = ("open_loop", "closed_loop")
REFERENCES = ("human", "admittance")
# For scale in reports, labelled as published figures (not ours).
PUBLISHED = {
    "partnered_stepping_force_n": [10.0, 30.0],
    "robot_follower_of_dancers_lag_ms": {"mean": 224.0, "sd": 194.0},
}
SUMMARY_KEYS = ("completed_fraction", "progress", "rms_force_n", "lateral_mean_m", "jerk_rms", "oscillation", "lag_ms",
                "curvature_corr", "heading_agreement", "speed_dtw")


def setup_from(cfg: dict, rate_hz: float, provenance: dict) -> session.Setup:
    """A Setup from plain config sections (robot, shaper, backend, measures, closed_loop, seed)."""
    r, b = cfg["robot"], dict(cfg["backend"])
    name = b.pop("name")
    try:
        robot = DiffDriveRobot.from_config(r)
        measures = MeasureOptions(**{k: float(v) if k != "arc_points" else int(v) for k, v in cfg["measures"].items()})
    except TypeError as exc:
        raise HhiError(f"measures: {exc}") from None
    sensor = WrenchSensor(**{k: tuple(v) if isinstance(v, list) else v for k, v in provenance.get("sensor", {}).items()})
    return session.Setup(rate_hz=float(rate_hz), robot=robot, limits=ShaperLimits.from_config(dict(cfg["shaper"])),
                         backend=str(name), backend_options=b, measures=measures, sensor=sensor, seed=int(cfg["seed"]),
                         smoothing_s=float(r.get("smoothing_s", 0.15)),
                         integration_dt=float(provenance.get("integration_dt_s", 0.002)),
                         settle_s=float(cfg["closed_loop"]["settle_s"]),
                         max_stretch_m=float(cfg["closed_loop"]["max_stretch_m"]))


def truth_of(manifest, participant: str) -> dict:
    truth = manifest.participants.get(participant, {}).get("truth") or {}
    missing = [k for k in RANGES if k not in truth]
    if missing:
        raise HhiError(f"mode=closed_loop: dataset.json participants.{participant}.truth lacks {', '.join(missing[:4])}"
                       f"{' …' if len(missing) > 4 else ''}; the closed loop needs a simulated participant's leader, "
                       f"arm and grip (hhi-ml simulate)")
    return truth


def chosen_trials(decoder, dataset_dir, frame, participant: str, trials) -> list[tuple[int, int]]:
    """The trials ``trials`` selects (held-out ones first) for this decoder on this participant."""
    return session.select_trials(frame, trials, session.held_out_trials(decoder, dataset_dir, participant))


def describe_decoder(decoder, uri: str | None = None) -> dict:
    return {"uri": uri, "participant": decoder.provenance.get("participant"), "model": decoder.model.get("name"),
            "kind": decoder.kind, "inputs": list(decoder.inputs), "delay_ms": decoder.delay_ms,
            "history_ms": decoder.history_ms}


def play_participant(decoder, *, dataset_dir, manifest, frame, participant: str, mode: str, trials,
                     setup: session.Setup, references=REFERENCES, others: dict | None = None,
                     new_leaders=(), admittance: dict | None = None, n_figures: int = 4, summary_figure: bool = True,
                     uri: str | None = None, prepared=None, prepared_new_leaders: dict | None = None,
                     log=lambda message: None) -> tuple[dict[str, Any], dict]:
    """(playback.json content, {filename: figure}) of one decoder on one participant.

    ``prepared``: the leaders and simulated humans of this participant's chosen trials
    (``session.prepare``), when a caller batches several participants' into one integration;
    ``prepared_new_leaders``: {leader: the same} behind each new leader."""
    if mode not in MODES:
        raise HhiError(f"mode={mode!r}: expected one of {', '.join(MODES)}")
    if abs(decoder.sample_rate_hz - setup.rate_hz) > 1e-9:
        raise HhiError(f"{dataset_dir}: sample rate {setup.rate_hz:g} Hz, but the decoder runs at "
                       f"{decoder.sample_rate_hz:g} Hz (its delay and history are samples of that rate)")
    unknown = [r for r in references if r not in REFERENCES]
    if unknown:
        raise HhiError(f"closed_loop.references: unknown {', '.join(unknown)} (expected {', '.join(REFERENCES)})")
    # another dataset of the decoder's own participant: "test" = every trial it never saw (asked once:
    # it hashes the truth and may read the decoder's training manifest)
    unseen = session.unseen_trials(decoder, dataset_dir, manifest, participant)
    chosen = session.select_trials(frame, trials, unseen) if unseen is not None else \
        chosen_trials(decoder, dataset_dir, frame, participant, trials)
    result = {"participant": participant, "mode": mode, "backend": setup.backend, "decoder": describe_decoder(decoder, uri),
              "trials_played": [f"{b}-{t}" for b, t in chosen], "unseen_dataset": unseen is not None}
    figures = {}
    if mode == "open_loop":
        out = session.open_loop(decoder, frame, chosen, setup)
        result.update(trials=out["trials"], references=out["references"])
        result["summary"] = {**session.summarize(out["trials"]),
                             "references": {k: session.summarize(v) for k, v in out["references"].items()}}
        for b, t in chosen[:n_figures]:
            runs = out["runs"][(b, t)]
            figures[f"open_loop_{participant}_b{b}t{t}.png"] = figs.open_loop_figure(
                f"{participant} block {b} trial {t}: decoded (v, ω) played back on the {setup.backend} robot",
                runs["human"], {k: v for k, v in runs.items() if k != "human"}, setup.rate_hz)
        log(f"open loop: {len(chosen)} trials of {participant}")
        return session.json_safe(result), figures

    truth = truth_of(manifest, participant)
    followers: dict = {"decoder": session.decoder_follower(decoder)}
    params = None
    if "admittance" in references:
        split = decoder.provenance.get("split") if decoder.provenance.get("participant") == participant else None
        # on another dataset of the decoder's participant every trial played is unseen: the
        # admittance is fitted where the decoder was, on its training trials, not on these
        fitted_on = decoder.provenance["dataset_dir"] if result["unseen_dataset"] else dataset_dir
        followers["admittance"], params = session.fit_admittance(fitted_on, participant, split, admittance["model"],
                                                                 admittance, setup)
    world = session.world_of(manifest, truth, truth, truth)
    out = session.closed_loop(followers, world, chosen, setup, human="human" in references,
                              prepared=prepared if "human" in references else None)
    rows = out["rows"]
    result["trials"] = rows.pop("decoder")
    result["references"] = rows
    result["admittance"] = None if params is None else params.as_dict()
    result["summary"] = {**session.summarize(result["trials"]),
                         "references": {k: session.summarize(v) for k, v in rows.items()}}
    cases: dict = {"decoders": {}, "new_leader": {}}
    for label, other in (others or {}).items():
        o = session.closed_loop({"decoder": session.decoder_follower(other)}, world, chosen, setup, human=False,
                                tracks=out["tracks"])
        cases["decoders"][label] = {"decoder": describe_decoder(other), "trials": o["rows"]["decoder"],
                                    "summary": session.summarize(o["rows"]["decoder"])}
    for leader_id in new_leaders:
        if leader_id == participant:
            raise HhiError(f"closed_loop.new_leader: {leader_id} is this participant; a new leader is someone else")
        lead = truth_of(manifest, leader_id)
        # the references behind the new leader too (the simulated human and the admittance the
        # decoder's own leader had): a force or curvature target is measured against the same loop
        o = session.closed_loop({"decoder": session.decoder_follower(decoder),
                                 **({"admittance": followers["admittance"]} if "admittance" in followers else {})},
                                session.world_of(manifest, truth, lead, truth), chosen, setup,
                                human="human" in references, prepared=(prepared_new_leaders or {}).get(leader_id))
        rows_new = o["rows"]
        trials_new = rows_new.pop("decoder")
        cases["new_leader"][leader_id] = {"trials": trials_new, "summary": {
            **session.summarize(trials_new), "references": {k: session.summarize(v) for k, v in rows_new.items()}}}
    result["cases"] = cases
    result["published"] = PUBLISHED
    for b, t in chosen[:n_figures]:
        runs = out["runs"][(b, t)]
        figures[f"closed_loop_{participant}_b{b}t{t}.png"] = figs.closed_loop_figure(
            f"{participant} block {b} trial {t}: followers behind the leader ({setup.backend} robot)",
            runs["track"], {k: v for k, v in runs.items() if k != "track"}, setup.rate_hz)
    summaries = {"decoder": result["summary"], **result["summary"]["references"],
                 **{f"decoder {k}": v["summary"] for k, v in cases["decoders"].items()},
                 **{f"leader {k}": v["summary"] for k, v in cases["new_leader"].items()}}
    if summary_figure:
        figures[f"closed_loop_{participant}_summary.png"] = figs.summary_figure(
            f"{participant}: medians over {len(chosen)} trials ({setup.backend})", summaries, SUMMARY_KEYS)
    log(f"closed loop: {len(chosen)} trials of {participant}, {len(followers)} followers, "
        f"{len(cases['decoders'])} other decoders, {len(cases['new_leader'])} new leaders")
    return session.json_safe(result), figures
