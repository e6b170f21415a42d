"""Generate a simulated cohort in the canonical format, with its ground truth.

Participants × blocks × trials; each block walks every path once, in a shuffled order (the
study's four by default, or ``paths``: ``cohort.paths``, recorded in dataset.json's
``provenance.paths``). Everything is drawn from one seed through ``numpy.random.SeedSequence``:
participant ``i``'s parameters and trials depend only on ``(seed, i)``, so a cohort of 3 is the
first 3 of a cohort of 6. The parameters are the first draws of that stream, before any trial:
they depend on the seed alone, not on the paths, so a cohort that walks other paths has the same
participants (the same truth) as the default one.

``follower_tracking`` also records the follower's body (a second rigid body on the trunk) as
``follower_X``, ``follower_Y``, ``follower_heading``, through the same motion-capture model as
the handle (noise, occlusions, gap filling). Its noise comes from a stream of its own, seeded by
``(seed, participant, FOLLOWER_STREAM)``, so every other column is the same with or without it.

``follower_model`` picks the followers' family (``sim/followers.py``). A family's own parameters
come from ``(seed, participant, followers.FAMILY_STREAM)``: the participant's stream draws what it
always drew, so a first-order cohort is unchanged and every family walks the same trials.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from hhi_ml import __version__
from hhi_ml.dataset.gaps import fill_gaps
from hhi_ml.dataset.io import DatasetManifest
from hhi_ml.dataset.schema import FOLLOWER
from hhi_ml.sim.paths import sampled_paths
from hhi_ml.sim.followers import FAMILY_RANGES, check_model, draw_trial, family_rng
from hhi_ml.sim.participant import RANGES, Participant, draw_follower
from hhi_ml.sim.sensor import MotionCapture, WrenchSensor
from hhi_ml.sim.walker import TrialSpec, simulate_trials

TRIALS_PER_BLOCK = 4  # the study's four paths (a cohort of its own paths walks each of them once a block)
FOLLOWER_STREAM = 0x666F6C6C  # "foll": the follower body's motion-capture noise has its own generator


def participant_id(index: int) -> str:
    return f"P{index + 1:02d}"


@dataclass
class CleanCohort:
    """The cohort before any measurement: participants, trial specs and the walker's output.

    ``runs[k]`` is trial ``k`` at the integration step (``walker.simulate_trials``), owned by
    participant ``owners[k]`` as ``keys[k] = (block, trial)``. ``rng_states`` are the
    participants' generator states after the draws, where :func:`simulate_cohort` continues
    (sensor noise), so raw-file writers can start from the same trials without touching them.
    """

    people: list[Participant]
    specs: list[TrialSpec]
    owners: list[int]
    keys: list[tuple[int, int]]
    runs: list[dict]
    rng_states: list[dict]
    dt: float
    blocks: int
    seed: int
    paths: dict | None = None  # the cohort's own paths (configuration form), None: the study's four
    follower_model: str = "first_order"  # the followers' family (sim/followers.py)
    families: list[dict] | None = None  # per participant: the family's parameters ({} for the first order)
    trial_families: list[dict] | None = None  # per trial: the family's draws for that walk (a varying delay's phases)

    def trials_of(self, index: int):
        """(block, trial, spec, run) of participant ``index``, in recording order."""
        return [(b, t, s, r) for r, s, o, (b, t) in zip(self.runs, self.specs, self.owners, self.keys) if o == index]


def simulate_clean(participants: int = 6, blocks: int = 6, seed: int = 0, dt: float = 0.002,
                   paths: dict | None = None, follower_model: str = "first_order") -> CleanCohort:
    """Draw the participants and integrate every trial (no sensor, no motion capture).

    ``paths``: name → segments in configuration form (``sim.paths.parse_paths``); None: the study's four.
    ``follower_model``: the followers' family (``sim/followers.py``); its own parameters come from
    a stream of their own, ``(seed, participant, FAMILY_STREAM)``.
    """
    if participants < 1 or blocks < 1:
        raise ValueError("need at least one participant and one block")
    check_model(follower_model)  # an unknown family is named before anything is drawn
    routes = sampled_paths(paths)  # a bad path is named before anything is drawn
    roots = np.random.SeedSequence(seed).spawn(participants)
    people, rngs, specs, owners, keys, families, trial_families = [], [], [], [], [], [], []
    for i, root in enumerate(roots):
        rng = np.random.default_rng(root)
        extra_rng = family_rng(seed, i)
        # first: the participant does not depend on the paths
        person, family = draw_follower(rng, dt, follower_model, extra_rng)
        people.append(person)
        families.append(family)
        rngs.append(rng)
        for block in range(1, blocks + 1):
            for trial, path in enumerate(rng.permutation(list(routes)), start=1):
                specs.append(TrialSpec(
                    path=str(path),
                    cruise_speed=person.cruise_speed * float(1 + 0.04 * rng.standard_normal()),
                    drift_phase=float(rng.uniform(0, 2 * np.pi)),
                    gait_phase=float(rng.uniform(0, 2 * np.pi)),
                    leader_phase=float(rng.uniform(0, 2 * np.pi)),
                    route=None if paths is None else routes[str(path)],
                ))
                owners.append(i)
                keys.append((block, trial))
                trial_families.append(draw_trial(follower_model, extra_rng))
    params = {name: np.array([getattr(people[o], name) for o in owners]) for name in RANGES}
    # the family's parameters per trial beside the participant's (every trial of a family has the same keys)
    extra = [families[o] | trial_families[k] for k, o in enumerate(owners)]
    params.update({name: np.array([e[name] for e in extra]) for name in extra[0]})
    runs = simulate_trials(specs, params, dt=dt, follower_model=follower_model)
    return CleanCohort(people=people, specs=specs, owners=owners, keys=keys, runs=runs,
                       rng_states=[copy.deepcopy(r.bit_generator.state) for r in rngs],
                       dt=dt, blocks=blocks, seed=seed, paths=None if paths is None else plain_paths(paths),
                       follower_model=follower_model, families=families, trial_families=trial_families)


def plain_paths(paths: dict) -> dict[str, list[list]]:
    """A configuration mapping of paths as plain JSON lists (for dataset.json)."""
    return {str(name): [[str(seg[0]), *(float(v) for v in seg[1:])] for seg in segments]
            for name, segments in paths.items()}


def simulate_cohort(
    participants: int = 6,
    blocks: int = 6,
    seed: int = 0,
    sample_rate_hz: float = 100.0,
    dt: float = 0.002,
    max_gap_samples: int = 20,
    sensor: WrenchSensor = WrenchSensor(),
    mocap: MotionCapture = MotionCapture(),
    clean: CleanCohort | None = None,
    follower_tracking: bool = False,
    paths: dict | None = None,
    follower_model: str | None = None,
) -> tuple[DatasetManifest, dict[str, pd.DataFrame]]:
    """Simulate the cohort; return its manifest (with ground truth) and one frame per participant.

    ``clean`` (from :func:`simulate_clean` with the same arguments) skips the integration.
    ``follower_tracking`` adds the follower's body pose columns (see the module docstring).
    ``paths``: the cohort's own paths (configuration form), None: the study's four.
    ``follower_model``: the followers' family (``sim/followers.py``), recorded in each truth;
    None: ``clean``'s, or the first order.
    """
    if participants < 1 or blocks < 1:
        raise ValueError("need at least one participant and one block")
    decimation = round(1.0 / (sample_rate_hz * dt))
    if decimation < 1 or abs(decimation * dt * sample_rate_hz - 1.0) > 1e-9:
        raise ValueError(f"sample_rate_hz {sample_rate_hz} is not a whole fraction of 1/dt = {1 / dt:g} Hz")
    if clean is None:
        clean = simulate_clean(participants, blocks, seed, dt, paths, follower_model or "first_order")
    elif (len(clean.people), clean.blocks, clean.seed, clean.dt) != (participants, blocks, seed, dt):
        raise ValueError("clean cohort was simulated with other participants, blocks, seed or dt")
    elif paths is not None and clean.paths != plain_paths(paths):
        raise ValueError("clean cohort was simulated with other paths")
    elif follower_model is not None and clean.follower_model != follower_model:
        raise ValueError(f"clean cohort was simulated with follower model {clean.follower_model}, not {follower_model}")
    families = clean.families or [{} for _ in clean.people]
    trial_families = clean.trial_families or [{} for _ in clean.specs]
    people, specs, owners, keys, runs = clean.people, clean.specs, clean.owners, clean.keys, clean.runs
    rngs = []
    for state in clean.rng_states:
        rng = np.random.default_rng()
        rng.bit_generator.state = copy.deepcopy(state)
        rngs.append(rng)

    frames, meta = {}, {}
    for i, person in enumerate(people):
        pid = participant_id(i)
        rng = rngs[i]
        body_rng = np.random.default_rng(np.random.SeedSequence([int(seed), i, FOLLOWER_STREAM]))
        parts, trials_meta, bias = [], [], None
        for run, spec, owner, (block, trial), drawn in zip(runs, specs, owners, keys, trial_families):
            if owner != i:
                continue
            if trial == 1:
                bias = sensor.block_bias(rng)
            sl = slice(0, None, decimation)
            wrench, clipped = sensor.measure(run["wrench"][sl], bias, rng)
            x, y, heading, dropouts = mocap.capture(run["X"][sl], run["Y"][sl], run["heading"][sl], sample_rate_hz, rng)
            where = f"simulated {pid} block {block} trial {trial}"
            x, y, heading = (fill_gaps(a, max_gap_samples, where) for a in (x, y, heading))
            n = len(x)
            frame = pd.DataFrame({
                "participant": pid, "block": block, "trial": trial,
                "time": np.arange(n) / sample_rate_hz, "X": x, "Y": y, "heading": heading,
                **{c: wrench[:, j] for j, c in enumerate(("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"))},
                "path": spec.path,
            })
            extra = {}
            if follower_tracking:
                body, extra["follower_dropouts"] = _follower_body(run, sl, mocap, sample_rate_hz, body_rng,
                                                                  max_gap_samples, where + " follower")
                frame = frame.assign(**body)
            parts.append(frame)
            trials_meta.append({"block": block, "trial": trial, "path": spec.path,
                                "cruise_speed": round(spec.cruise_speed, 4), "samples": n,
                                "mocap_dropouts": dropouts, "clipped_samples": clipped,
                                "completed": run["completed"], **extra,
                                **{k: round(v, 6) for k, v in drawn.items()}})
        frames[pid] = pd.concat(parts, ignore_index=True)
        meta[pid] = {
            "file": f"{pid}.parquet",
            "samples": int(len(frames[pid])),
            "blocks": blocks,
            "trials": len(trials_meta),
            "truth": {**person.to_dict(), **_family_truth(clean.follower_model, families[i]),
                      "phase_margins_deg": {k: round(v, 2) for k, v in
                                            person.phase_margins(clean.follower_model, families[i]).items()},
                      "trials": trials_meta},
        }
    manifest = DatasetManifest(
        sample_rate_hz=float(sample_rate_hz),
        participants=meta,
        provenance={
            "source": "simulator",
            "generator": f"hhi_ml.sim {__version__}",
            "seed": int(seed),
            "participants": participants,
            "blocks": blocks,
            "integration_dt_s": dt,
            "sensor": asdict(sensor),
            "motion_capture": asdict(mocap),
            # only when on: a cohort without the follower's body keeps its manifest as it was
            **({"follower_tracking": True} if follower_tracking else {}),
            # only when given: the default cohort keeps its manifest as it was (the study's four)
            **({"paths": clean.paths} if clean.paths is not None else {}),
            # only another family than the first order: the default cohort keeps its manifest as it was
            **({"follower_model": clean.follower_model} if clean.follower_model != "first_order" else {}),
            "parameter_ranges": {k: {"low": lo, "high": hi, "unit": unit, "meaning": doc}
                                 for k, (lo, hi, unit, doc) in (RANGES | FAMILY_RANGES[clean.follower_model]).items()},
        },
    )
    return manifest, frames


def _family_truth(model: str, family: dict) -> dict:
    """truth.follower_model, and truth.follower (the family's parameters) but for the first order."""
    return {"follower_model": model, **({"follower": {k: round(v, 6) for k, v in family.items()}} if family else {})}


def _follower_body(run: dict, sl: slice, mocap: MotionCapture, rate_hz: float, rng: np.random.Generator,
                   max_gap_samples: int, where: str) -> tuple[dict[str, np.ndarray], int]:
    """The follower's trunk as motion capture sees it: noisy, occluded, short gaps filled."""
    x, y, heading, dropouts = mocap.capture(run["follower_X"][sl], run["follower_Y"][sl],
                                            run["follower_heading"][sl], rate_hz, rng)
    columns = {c: fill_gaps(a, max_gap_samples, where) for c, a in zip(FOLLOWER, (x, y, heading))}
    return columns, dropouts


def trial_identities(truth: dict | None, paths: dict | None) -> list[str]:
    """A short hash per simulated trial of a participant (dataset.json ``truth.trials``): its block,
    number, path (with its segments when the cohort has its own, ``provenance.paths``), cruise
    speed and length. Equal hashes, the same walk: playback tells a decoder's training trials
    from a dataset's others by them. [] for a participant without truth (a real recording)."""
    import hashlib
    import json

    out = []
    for t in (truth or {}).get("trials", []):
        path = t.get("path")
        key = [t.get("block"), t.get("trial"), path, (paths or {}).get(path), t.get("cruise_speed"), t.get("samples")]
        out.append(hashlib.sha256(json.dumps(key).encode()).hexdigest()[:12])
    return out
