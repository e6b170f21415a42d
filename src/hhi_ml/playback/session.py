"""One participant's playback: trials chosen, robots driven, measures per trial and their medians.

Used by ``hhi-ml playback`` and by the study's Q3; knows nothing of Hydra or MLflow. Rows carry
every measure of :mod:`hhi_ml.playback.measures` plus the keys of ``playback.json``
(:data:`ROW_KEYS`; ``completed`` and ``rms_force_n`` are None in open loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from hhi_ml.errors import HhiError
from hhi_ml.playback.closed_loop import closed_loop_measures, human_run, run_follower
from hhi_ml.playback.followers import AdmittanceFollower, DecoderFollower, admittance_from_decoder
from hhi_ml.playback.measures import MeasureOptions
from hhi_ml.playback.open_loop import play_trial
from hhi_ml.robot.backends import make_backend
from hhi_ml.robot.shaper import CommandShaper, ShaperLimits
from hhi_ml.robot.unicycle import DiffDriveRobot
from hhi_ml.sim.cohort import trial_identities
from hhi_ml.sim.guided import Arm, Handle, human_followers, leader_spec, leader_tracks
from hhi_ml.sim.participant import truth_digest
from hhi_ml.sim.paths import SAMPLED, dataset_paths
from hhi_ml.sim.sensor import WrenchSensor

ROW_KEYS = ("block", "trial", "completed", "curvature_corr", "heading_agreement", "speed_dtw", "endpoint_error_m",
            "path_rmse_m", "rms_force_n", "peak_wheel_speed", "limited_fraction")


@dataclass(frozen=True)
class Setup:
    """Everything a playback needs besides decoders and data."""

    rate_hz: float
    robot: DiffDriveRobot = DiffDriveRobot()
    limits: ShaperLimits = ShaperLimits()
    backend: str = "kinematic"
    backend_options: dict = field(default_factory=dict)
    measures: MeasureOptions = MeasureOptions()
    sensor: WrenchSensor = WrenchSensor()
    seed: int = 0
    smoothing_s: float = 0.15
    integration_dt: float = 0.002
    settle_s: float = 1.0
    max_stretch_m: float = 0.8  # the leader lets go beyond this arm stretch

    def make_backend(self):
        return make_backend(self.backend, self.robot, **self.backend_options)

    def shaper(self) -> CommandShaper:
        return CommandShaper(self.robot, self.limits)


def trial_keys(frame: pd.DataFrame) -> list[tuple[int, int]]:
    return [(int(b), int(t)) for b, t in frame.groupby(["block", "trial"], sort=False).groups]


_HELD_OUT: dict = {}


def held_out_trials(decoder, dataset_dir, participant: str) -> list[tuple[int, int]]:
    """The decoder's held-out test trials if ``participant`` is its own (its split, rebuilt), else []."""
    prov = decoder.provenance
    if prov.get("participant") != participant or not prov.get("split") or prov["split"].get("kind") == "thesis":
        return []
    key = (str(dataset_dir), participant, repr(sorted(prov.items())), decoder.inputs, decoder.outputs, decoder.delay,
           decoder.history)
    if key not in _HELD_OUT:  # the split is rebuilt from the data: once per decoder and participant
        _HELD_OUT[key] = _held_out(decoder, dataset_dir, participant)
    return list(_HELD_OUT[key])


def _held_out(decoder, dataset_dir, participant: str) -> list[tuple[int, int]]:
    from hhi_ml.models.datamodule import TwistDataModule

    prov = decoder.provenance
    dm = TwistDataModule(str(dataset_dir), participant, list(decoder.inputs), list(decoder.outputs), decoder.delay_ms,
                         decoder.history_ms, window=bool(prov.get("window", True)), split=dict(prov["split"]))
    dm.setup()
    keys = trial_keys(dm.frame)
    return [keys[i] for i in sorted(set(int(t) for t in dm.test.trial))]


def unseen_trials(decoder, dataset_dir, manifest, participant: str) -> list[tuple[int, int]] | None:
    """On another dataset of the decoder's own (simulated) participant, the trials it never saw:
    those whose walk (``sim.cohort.trial_identities``) is not one of its training dataset's. None
    on its own dataset (the held-out trials apply), for another participant's decoder and for a
    real recording (no truth to tell). Refuses a dataset whose participant of that id is another
    person (other parameters: another seed), and one it cannot tell apart from the decoder's."""
    prov = decoder.provenance
    truth = manifest.participants.get(participant, {}).get("truth") or {}
    here = truth_digest(truth)
    if prov.get("participant") != participant or here is None:
        return None
    trained_dir = prov.get("dataset_dir")
    same_dir = trained_dir is not None and Path(trained_dir).resolve() == Path(dataset_dir).resolve()
    person, walks = prov.get("participant_truth"), prov.get("trials_truth")
    if person is None:  # a decoder from before truths were recorded: its dataset's, if it is still there
        if same_dir:
            return None
        person, walks = _training_truth(trained_dir, participant)
        if person is None:
            raise HhiError(f"{dataset_dir}: cannot check that {participant} here is the participant the decoder was "
                           f"trained on (it records no truth digest and its dataset {trained_dir} has none); "
                           f"play it on its own dataset, or retrain it")
    if person != here:
        raise HhiError(f"{dataset_dir}: {participant} here is not the participant the decoder was trained on (truth "
                       f"{here}, its training data's {person}, {trained_dir}): another person under the same id; a "
                       f"decoder plays another dataset of its own participant only (simulated with the same seed)")
    mine = trial_identities(truth, manifest.provenance.get("paths"))
    if sorted(mine) == sorted(walks or []):
        return None  # the same walks (a copy, or the dataset relabelled): its own split holds
    keys = [(int(t["block"]), int(t["trial"])) for t in truth.get("trials", [])]
    return [k for k, walk in zip(keys, mine) if walk not in set(walks or [])]


def _training_truth(dataset_dir, participant: str):
    """(truth digest, trial identities) of ``participant`` in a decoder's training dataset, or (None, None)."""
    from hhi_ml.dataset.io import read_manifest

    try:
        manifest = read_manifest(Path(dataset_dir))
    except (HhiError, OSError, TypeError, ValueError):
        return None, None
    truth = manifest.participants.get(participant, {}).get("truth") or {}
    return truth_digest(truth), trial_identities(truth, manifest.provenance.get("paths"))


def select_trials(frame: pd.DataFrame, which, held_out: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """``all``, ``test`` (held-out trials), a count (held-out trials first), or ["block-trial", …]."""
    keys = trial_keys(frame)
    ordered = [k for k in held_out if k in keys] + [k for k in keys if k not in held_out]
    if which in (None, "all"):
        return ordered
    if which == "test":
        if not held_out:
            raise HhiError("trials=test: the decoder has no held-out trials of this participant (it was trained on "
                           "another participant, or on the thesis's sample split); use trials=all or a count")
        return [k for k in ordered if k in held_out]
    if isinstance(which, (int, np.integer)) and not isinstance(which, bool):
        if which < 1:
            raise HhiError(f"trials={which}: expected a positive count, all, test or a list of block-trial")
        return ordered[: int(which)]
    chosen = []
    for item in which:
        try:
            block, trial = (int(x) for x in str(item).split("-"))
        except ValueError:
            raise HhiError(f"trials: {item!r} is not block-trial (e.g. 2-3)") from None
        if (block, trial) not in keys:
            raise HhiError(f"trials: block {block} trial {trial} is not in the data ({len(keys)} trials)")
        chosen.append((block, trial))
    return chosen


def _row(block: int, trial: int, path, measures: dict) -> dict:
    row = {"block": int(block), "trial": int(trial), "path": path}
    row.update({k: measures.get(k) for k in ROW_KEYS if k not in row})
    row.update({k: v for k, v in measures.items() if k not in row})
    return row


def open_loop(decoder, frame: pd.DataFrame, trials, setup: Setup, labels: bool = True):
    """Rows of the decoder's playback (and of the labels' own (v, ω), the bound) and the runs."""
    backend, shaper = setup.make_backend(), setup.shaper()
    rows, label_rows, runs = [], [], {}
    groups = frame.groupby(["block", "trial"], sort=False)
    for block, trial in trials:
        part = groups.get_group((block, trial)).reset_index(drop=True)
        pred = decoder.predict_frame(part, learning_window=False)
        path = part["path"].iloc[0] if "path" in part else None
        m, run, human = play_trial(part, pred["v_pred"], pred["omega_pred"], backend, shaper, setup.rate_hz,
                                   setup.measures, setup.smoothing_s)
        rows.append(_row(block, trial, path, m))
        runs[(block, trial)] = {"human": human, "decoder": run}
        if labels and "v" in part:
            m, run, _ = play_trial(part, part["v"], part["omega"], backend, shaper, setup.rate_hz, setup.measures,
                                   setup.smoothing_s)
            label_rows.append(_row(block, trial, path, m))
            runs[(block, trial)]["labels"] = run
    return {"trials": rows, "references": {"labels": label_rows} if labels else {}, "runs": runs}


def trial_truth(truth: dict, trials) -> dict:
    meta = {(int(t["block"]), int(t["trial"])): t for t in truth.get("trials", [])}
    missing = [f"{b}-{t}" for b, t in trials if (b, t) not in meta]
    if missing:
        raise HhiError(f"closed loop: dataset.json has no truth for trials {', '.join(missing)}")
    return meta


def _specs(world: dict, trials, setup: Setup) -> list:
    """The leaders of ``trials``; ``world["routes"]``: the dataset's paths by name (``sim.paths.dataset_paths``),
    when it walks others than the study's four."""
    paths, leader = world["paths"], world["leader"]
    meta = trial_truth(paths, trials)
    new_leader = leader is not paths
    routes = world.get("routes") or SAMPLED
    unknown = sorted({meta[k]["path"] for k in trials} - set(routes))
    if unknown:
        raise HhiError(f"closed loop: trials walk {', '.join(map(repr, unknown))}, a path dataset.json does not define "
                       f"(provenance.paths; known: {', '.join(routes)})")
    return [leader_spec(meta[k]["path"], leader["cruise_speed"] if new_leader else meta[k]["cruise_speed"],
                        setup.seed, *k, route=routes[meta[k]["path"]]) for k in trials]


def world_of(manifest, paths: dict, leader: dict, grip: dict) -> dict:
    """A closed loop's world: whose trials (``paths``: truth), whose leader and grip, on the dataset's paths."""
    return {"paths": paths, "leader": leader, "grip": grip, "routes": dataset_paths(manifest.provenance)}


def prepare(worlds: list[tuple[dict, list]], setup: Setup) -> list[tuple[list, list]]:
    """(tracks, humans) for each (world, trials) — leaders and simulated humans of every world
    in one integration (the walker's cost is per step, not per trial)."""
    specs, truths, sizes = [], [], []
    for world, trials in worlds:
        batch = _specs(world, trials, setup)
        specs += batch
        truths += [world["leader"]] * len(batch)
        sizes.append(len(batch))
    tracks, humans = human_followers(specs, truths, setup.rate_hz, setup.integration_dt, setup.settle_s)
    out, start = [], 0
    for n in sizes:
        out.append((tracks[start:start + n], humans[start:start + n]))
        start += n
    return out


def closed_loop(followers: dict, world: dict, trials, setup: Setup, human: bool = True, tracks=None,
                prepared=None):
    """Rows per follower (and the simulated human behind the same leaders) and the runs.

    ``world``: ``paths`` (the participant whose trials are walked: their truth), ``leader``
    (whose arm and pace guide: truth), ``grip`` (whose sensor mount the robot carries: truth).
    ``followers``: name → a follower, or a callable ``track → follower`` (the oracle).
    ``tracks``: the leaders of an earlier call with the same world and trials (no human then);
    ``prepared``: (tracks, humans) from :func:`prepare` for this world and these trials.
    """
    leader, grip = world["leader"], world["grip"]
    if human:  # the leader and the human behind it, in one integration unless prepared
        tracks, humans = prepared if prepared is not None else prepare([(world, trials)], setup)[0]
    else:
        humans = [None] * len(trials)
        if tracks is None:
            tracks = leader_tracks(_specs(world, trials, setup), setup.rate_hz, setup.integration_dt, setup.settle_s)
    arm, backend, shaper = Arm.from_truth(leader, setup.max_stretch_m), setup.make_backend(), setup.shaper()
    rows = {name: [] for name in followers}
    if human:
        rows["human"] = []
    runs = {}
    for k, track, person in zip(trials, tracks, humans):
        runs[k] = {"track": track}
        human_path = None
        if person is not None:
            hr = human_run(track, person, arm, setup.rate_hz)
            rows["human"].append(_row(*k, track["path"], closed_loop_measures(hr, track, None, setup.rate_hz,
                                                                                 setup.measures)))
            runs[k]["human"] = human_path = hr
        for name, follower in followers.items():
            follower = follower if hasattr(follower, "command") else follower(track)
            # the same sensor bias and noise for every follower of this trial (common random numbers)
            handle = Handle(arm, grip, setup.sensor, np.random.default_rng([setup.seed, *k, 7]), 1.0 / setup.rate_hz)
            run = run_follower(track, handle, follower, backend, shaper, setup.rate_hz)
            rows[name].append(_row(*k, track["path"], closed_loop_measures(run, track, human_path, setup.rate_hz,
                                                                            setup.measures)))
            runs[k][name] = run
    return {"rows": rows, "runs": runs, "tracks": tracks}


def decoder_follower(decoder, name: str = "decoder") -> DecoderFollower:
    return DecoderFollower(decoder, name)


def fit_admittance(dataset_dir, participant: str, split: dict | None, model: dict, options: dict, setup: Setup):
    """The admittance follower of ``participant``: M, D (J, D_θ) fitted by the ``admittance``
    decoder family on the training trials of ``split``, over whole trials (with transients)."""
    from hhi_ml.models.datamodule import TwistDataModule
    from hhi_ml.models.decoders import build_decoder

    drives = dict(model.get("drives") or {})
    if drives.get("v") != "Fz" or drives.get("omega") != "Ty":
        raise HhiError(f"admittance.model.drives={drives}: the admittance follower drives v from Fz and omega from Ty")
    dm = TwistDataModule(str(dataset_dir), participant, ["Fz", "Ty"], ["v", "omega"], 0.0, float(model["history_ms"]),
                         window=False, split=dict(split or {"kind": "trial"}))
    dm.setup()
    decoder = build_decoder(dict(model), dm.inputs, dm.outputs, dm.delay_ms, dm.history_ms, dm.sample_rate_hz)
    decoder.fit(dm.train, dm.val)
    params = admittance_from_decoder(decoder, deadband_n=float(options["deadband_n"]),
                                     deadband_nm=float(options["deadband_nm"]), lowpass_hz=float(options["lowpass_hz"]))
    return AdmittanceFollower(params, setup.rate_hz), params


def summarize(rows: list[dict]) -> dict:
    """Medians of every numeric measure over trials; ``completed_fraction`` where completion applies."""
    out: dict = {"trials": len(rows)}
    if not rows:
        return out
    completed = [r["completed"] for r in rows if r.get("completed") is not None]
    if completed:
        out["completed"] = int(sum(completed))
        out["completed_fraction"] = float(np.mean(completed))
    for key in rows[0]:
        if key in ("block", "trial", "completed") or not all(_number(r.get(key)) for r in rows):
            continue
        values = np.array([r[key] for r in rows], float)
        out[key] = float(np.nanmedian(values)) if np.any(np.isfinite(values)) else None
    return out


def _number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def json_safe(value):
    """NaN/inf → None, numpy scalars → Python, tuples → lists (playback.json is strict JSON)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.bool_):
        return bool(value)
    return value
