"""One participant's loop training from its config, as ``hhi-ml loop-train`` and the study's Q3 run it.

:func:`train_in_loop` opens the loop-train parent run, runs the rounds (:mod:`hhi_ml.looptrain.rounds`),
logs each round's closed-loop numbers and writes ``OUT/loop_train.json``; a failure marks the
parent FAILED and is raised. ``extra_tags`` go on the parent and every round's run (the study's
name and job key, so a resumed study finds a finished loop training instead of repeating it).
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace
from pathlib import Path

from omegaconf import DictConfig

from hhi_ml.config import to_primitive
from hhi_ml.dataset.io import read_manifest, resolve_participants
from hhi_ml.errors import HhiError
from hhi_ml.looptrain import record
from hhi_ml.looptrain.expert import expert_options
from hhi_ml.looptrain.options import loop_options
from hhi_ml.looptrain.rounds import run_rounds
from hhi_ml.playback import session
from hhi_ml.playback.participant import REFERENCES, setup_from, truth_of
from hhi_ml.tracking.runs import configure

PARENT_ROLE = "loop-train-parent"


def train_in_loop(cfg: DictConfig, extra_tags: dict | None = None, log=print) -> dict:
    """``loop_train.json``'s content (with ``path``: where it was written) of ``cfg`` (conf/loop_train.yaml)."""
    import mlflow

    opts = loop_options(cfg.loop)  # a bad loop key is named before anything is trained
    if cfg.get("init_from"):
        raise HhiError("init_from: loop-train's round 0 trains afresh on the recorded trials "
                       "(fine-tune with hhi-ml train)")
    if opts.warm_start and cfg.model.kind != "neural":  # fitted in closed form: a refit is exact, no weights to continue
        opts = replace(opts, warm_start=False)
    plain = to_primitive(cfg)
    references = [str(r) for r in plain["closed_loop"]["references"]]
    unknown = [r for r in references if r not in REFERENCES]
    if unknown:
        raise HhiError(f"closed_loop.references: unknown {', '.join(unknown)} (expected {', '.join(REFERENCES)})")
    directory = Path(cfg.dataset.dir)
    manifest = read_manifest(directory)
    participant = resolve_participants(manifest, [str(cfg.data.participant)], f"data.participant in {directory}")[0]
    truth = truth_of(manifest, participant)  # a recorded (not simulated) participant has no leader to follow
    setup = setup_from({**plain, "seed": plain["playback_seed"]}, manifest.sample_rate_hz, manifest.provenance)
    expert = expert_options(manifest.labelling, plain["robot"])
    experiment_id = configure(cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment)
    client = mlflow.MlflowClient(cfg.tracking.uri)
    tags = {"participant": participant, "model": cfg.model.name, "loop_backend": setup.backend,
            "question": cfg.question, **(extra_tags or {})}
    parent = record.open_parent(client, experiment_id, f"loop-train-{cfg.model.name}-{participant}-{setup.backend}",
                                {**tags, "loop_rounds": opts.rounds}, role=PARENT_ROLE)
    admittance = None
    if "admittance" in references:
        def admittance(split):
            return session.fit_admittance(directory, participant, split, plain["admittance"]["model"],
                                          plain["admittance"], setup)[0]
    rows, started = [], time.perf_counter()

    def on_round(r, measured):
        rows.append(record.round_row(r, measured["summary"]))
        record.log_round(client, parent, rows[-1], measured["summary"])

    try:
        world = session.world_of(manifest, truth, truth, truth)  # the participant's trials, leader and grip
        rounds, _, held, _, _ = run_rounds(cfg, opts, world=world, setup=setup, expert=expert, parent=parent,
                                           tags=tags, admittance=admittance, log=log, on_round=on_round)
        result = record.result(participant, str(cfg.model.name), setup.backend, rows, rounds[-1].run_id,
                               {k: held.references.get(k) for k in references}, held.trials, asdict(opts),
                               time.perf_counter() - started, parent)
        client.set_tag(rounds[-1].run_id, "loop_final", "true")
        path = record.write_result(Path(cfg.out), result)
        client.log_text(parent, path.read_text(), record.RESULT)
        client.set_tag(parent, "final_run_id", rounds[-1].run_id)
    except BaseException:
        client.set_terminated(parent, status="FAILED")
        raise
    client.set_terminated(parent, status="FINISHED")
    return {**result, "path": str(path)}
