r"""The round loop of loop training (data aggregation in the loop, the DAgger family).

    round 0      the behaviour-cloned decoder: ``hhi-ml train`` on the recorded trials
    round r ≥ 1  roll the decoder of round r − 1 out behind the participant's simulated leader on
                 every recorded trial that is not held out (fresh leader seeds), mixed with the
                 expert (β_r) and perturbed; label every visited sample with the expert; add them
                 to every earlier round's and the recorded training trials; train decoder r
                 (from scratch, or warm-started from decoder r − 1)

Every round's decoder is scored offline on the held-out recorded trials (R²) and in the closed
loop behind the leaders of those same trials (:mod:`hhi_ml.looptrain.evaluate`); their trials
are never rolled out, and no label comes from anything but the expert.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace

import numpy as np
from omegaconf import DictConfig, OmegaConf

from hhi_ml.config import to_primitive
from hhi_ml.errors import HhiError
from hhi_ml.looptrain.aggregate import Aggregate, RolloutSet
from hhi_ml.looptrain.evaluate import HeldOut
from hhi_ml.looptrain.expert import Expert, ExpertOptions
from hhi_ml.looptrain.options import LoopOptions
from hhi_ml.looptrain.rollout import MixedFollower, rollout
from hhi_ml.models.decoders import build_decoder
from hhi_ml.models.trainer_options import trainer_options
from hhi_ml.playback import session
from hhi_ml.playback.followers import DecoderFollower
from hhi_ml.sim.guided import Arm, Handle, leader_tracks
from hhi_ml.training import (
    Prepared,
    log_job_inputs,
    log_job_results,
    plot_choice,
    run_identity,
    train_decoder,
)


@dataclass
class Round:
    """One round's decoder, run and what it was trained on."""

    round: int
    decoder: object
    run_id: str
    metrics: dict
    samples: int
    rollout_samples: int
    fit_seconds: float
    rollouts: dict = field(default_factory=dict)  # how the round's rollouts went (count, lost, expert share)


def round_cfg(cfg: DictConfig, r: int, final: bool) -> DictConfig:
    """The training config of round ``r``: its run name; registered only if it is the final decoder."""
    out = copy.deepcopy(cfg)
    OmegaConf.set_struct(out, False)
    out.tracking.register = bool(cfg.tracking.register) and final
    out.run_name = f"loop-{cfg.model.name}-{cfg.data.participant}-{cfg.backend.name}-r{r}"
    return out


def round_tags(r: int, cfg: DictConfig) -> dict:
    """A round's decoder has been through ``loop_rounds`` rounds of loop training on ``loop_backend``."""
    return {"loop_rounds": r, "loop_backend": str(cfg.backend.name), "role": "loop-round"}


def train_round0(cfg: DictConfig, parent: str, tags: dict):
    """(round 0, its recorded DataModule): today's decoder, behaviour-cloned on the recorded
    trials as ``hhi-ml train`` makes it."""
    result = train_decoder(cfg, parent_run_id=parent, extra_tags={**tags, **round_tags(0, cfg)})
    dm = result.datamodule
    return Round(0, result.decoder, result.run_id, result.metrics, len(dm.train) + len(dm.val), 0,
                 float(result.info.get("fit_seconds", 0.0))), dm


def collect(decoder, r: int, trials, world: dict, setup: session.Setup, expert: ExpertOptions, opts: LoopOptions,
            into: RolloutSet) -> dict:
    """Round ``r``'s rollouts of ``decoder`` on ``trials`` (recorded, never held out) into ``into``.

    The leaders are playback's (``session``: the trial's path and pace, the dataset's own paths),
    with this round's seeds for their drift and gait phases."""
    mixing = opts.mixing(r)
    keys, specs = [], []
    for j in range(opts.rollouts_per_trial):
        specs += session._specs(world, trials, replace(setup, seed=opts.leader_seed(r, j)))
        keys += [(k, j) for k in trials]
    tracks = leader_tracks(specs, setup.rate_hz, setup.integration_dt, setup.settle_s)
    arm = Arm.from_truth(world["leader"], setup.max_stretch_m)
    backend, shaper = setup.make_backend(), setup.shaper()
    lost = short = 0
    shares = []
    for ((block, trial), j), track in zip(keys, tracks):
        seed = opts.leader_seed(r, j)
        rng = np.random.default_rng([seed, block, trial, 11])  # the sensor's bias and noise, the command noise
        handle = Handle(arm, world["grip"], setup.sensor, rng, 1.0 / setup.rate_hz)
        follower = MixedFollower(DecoderFollower(decoder), Expert(track, expert), track, mixing, rng, setup.rate_hz)
        frame, run = rollout(track, handle, follower, backend, shaper, setup.rate_hz)
        lost += not run["completed"]
        shares.append(run["expert_share"])
        source = {"round": r, "block": block, "trial": trial, "seed": seed}
        if not into.add(frame, source, decoder.inputs, decoder.outputs, decoder.delay, decoder.history,
                        opts.sample_stride):
            short += 1
    return {"rollouts": len(keys), "lost": lost, "too_short": short, "beta": mixing.beta,
            "expert_share": float(np.mean(shares)) if shares else None,
            "trials": [f"{b}-{t}" for (b, t), _ in keys]}


def train_round(cfg: DictConfig, r: int, data: Aggregate, previous, warm: bool, parent: str, tags: dict) -> Round:
    """Decoder ``r`` on the aggregated data, logged as ``train_decoder`` logs a run (the parent's child)."""
    from hhi_ml.tracking.runs import epoch_logger, tracked_run

    options = trainer_options(to_primitive(cfg.trainer))
    if warm:
        decoder = copy.deepcopy(previous)  # its scalers too: fitted on round 0's training trials
    else:
        decoder = build_decoder(to_primitive(cfg.model), previous.inputs, previous.outputs, previous.delay_ms,
                                previous.history_ms, previous.sample_rate_hz, seed=int(cfg.seed),
                                scale_inputs=previous.scale_inputs)
    decoder.provenance = {**previous.provenance, "loop_rounds": r, "loop_backend": str(cfg.backend.name)}
    job = Prepared(cfg, options, plot_choice(cfg.tracking), data, decoder, warm)
    experiment_id, name, run_tags, data_hash = run_identity(job, {**tags, **round_tags(r, cfg)})
    with tracked_run(experiment_id, name, run_tags, params=to_primitive(cfg), parent_run_id=parent) as run:
        log_job_inputs(job, data_hash)
        logger = epoch_logger(cfg.tracking.uri, run.info.run_id) if decoder.kind == "neural" else None
        started = time.perf_counter()
        decoder.fit(data.train, data.val, warm_start=warm, trainer=options, logger=logger)
        fit_s = time.perf_counter() - started
        metrics, _ = log_job_results(job, fit_s, run_tags, {"rollout_samples": data.rollout_samples})
    return Round(r, decoder, run.info.run_id, metrics, len(data.train) + len(data.val), data.rollout_samples, fit_s)


def check_rollout_trials(rollouts: RolloutSet, held_out) -> None:
    """No held-out trial's leader is ever walked for training (the guarantee, checked)."""
    walked = set(rollouts.rolled_out()) & set(held_out)
    if walked:
        raise HhiError(f"loop-train: held-out trials {sorted(walked)} were rolled out")  # a bug, never data


def split_trials(dm) -> tuple[list, list]:
    """(held-out trials, the others) of the recorded split, as (block, trial) keys."""
    keys = session.trial_keys(dm.frame)
    held = sorted({keys[int(i)] for i in np.unique(dm.test.trial)})
    return held, [k for k in keys if k not in held]


def run_rounds(cfg: DictConfig, opts: LoopOptions, *, world: dict, setup: session.Setup, expert: ExpertOptions,
               parent: str, tags: dict, admittance=None, log=print, on_round=None):
    """Rounds 0 … ``opts.rounds``: their :class:`Round` records, the held-out world and the rollouts.

    ``world``: the participant's closed-loop world (``session.world_of``: their trials, leader and grip);
    ``admittance``: a callable (split → admittance follower) for the reference, or None;
    ``on_round(round, measures)`` is called after each round is measured."""
    started = time.perf_counter()
    current, recorded = train_round0(round_cfg(cfg, 0, opts.rounds == 0), parent, tags)
    held, others = split_trials(recorded)
    held_world = HeldOut.prepare(world, held, setup, admittance(recorded.split_cfg) if admittance else None)
    rounds, rollouts = [current], RolloutSet()
    measures = [held_world.measure(current.decoder)]
    if on_round:
        on_round(current, measures[-1])
    log(_line(current, measures[-1], time.perf_counter() - started))
    for r in range(1, opts.rounds + 1):
        began = time.perf_counter()
        stats = collect(current.decoder, r, others, world, setup, expert, opts, rollouts)
        check_rollout_trials(rollouts, held)
        data = Aggregate(recorded, rollouts, opts.val_share, opts.seed + r, opts.keep_recorded)
        current = train_round(round_cfg(cfg, r, r == opts.rounds), r, data, current.decoder, opts.warm_start,
                              parent, tags)
        current.rollouts = stats
        rounds.append(current)
        measures.append(held_world.measure(current.decoder))
        if on_round:
            on_round(current, measures[-1])
        log(_line(current, measures[-1], time.perf_counter() - began))
    return rounds, measures, held_world, rollouts, recorded


def _line(r: Round, m: dict, seconds: float) -> str:
    s = m["summary"]

    def f(key, fmt):
        return "n/a" if s.get(key) is None else format(s[key], fmt)

    extra = ""
    if r.rollouts:
        extra = (f", {r.rollouts['rollouts']} rollouts (β {r.rollouts['beta']:.2f}, expert share "
                 f"{r.rollouts['expert_share']:.2f}, {r.rollouts['lost']} lost)")
    r2 = {o: r.metrics.get(f"test_r2_{o}", float("nan")) for o in ("v", "omega")}
    return (f"round {r.round}: {r.samples} samples{extra}; held-out R² v {r2['v']:.3f} ω {r2['omega']:.3f}; "
            f"closed loop completed {f('completed_fraction', '.2f')}, rms force {f('rms_force_n', '.1f')} N, "
            f"lag {f('lag_ms', '.0f')} ms, curvature r {f('curvature_corr', '.2f')} "
            f"({seconds:.0f} s)")
