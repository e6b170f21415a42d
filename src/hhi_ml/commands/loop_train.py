"""``hhi-ml loop-train dataset.dir=D data.participant=P model=… loop.rounds=K backend=…``: a decoder
trained in the loop behind the participant's simulated leader (:mod:`hhi_ml.looptrain`).

Writes ``OUT/loop_train.json`` and a loop-train parent run whose children are the rounds; the
last line is ``run_id=<the final round's run>``, whose ``decoder`` is a model like any other.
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


def run(cfg: DictConfig) -> str:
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
            "question": cfg.question}
    parent = record.open_parent(client, experiment_id, f"loop-train-{cfg.model.name}-{participant}-{setup.backend}",
                                {**tags, "loop_rounds": opts.rounds})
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
                                           tags=tags, admittance=admittance, on_round=on_round)
        result = record.result(participant, str(cfg.model.name), setup.backend, rows, rounds[-1].run_id,
                               {k: held.references.get(k) for k in references}, held.trials, asdict(opts),
                               time.perf_counter() - started, parent)
        client.set_tag(rounds[-1].run_id, "loop_final", "true")
        path = record.write_result(Path(cfg.out), result)
        client.log_text(parent, path.read_text(), "loop_train.json")
        client.set_tag(parent, "final_run_id", rounds[-1].run_id)
    except BaseException:
        client.set_terminated(parent, status="FAILED")
        raise
    client.set_terminated(parent, status="FINISHED")
    print(f"wrote {path}; parent run {parent}; {len(rounds) - 1} rounds in {result['seconds']:.0f} s")
    print(f"run_id={rounds[-1].run_id}")
    return rounds[-1].run_id
