"""Train one decoder from a composed config, tracked as one MLflow run.

Used by ``hhi-ml train`` and by the study runner, so every trained decoder — single runs,
grids, sweeps — is logged the same way: named and tagged (participant, inputs, delay_ms, model,
split, question), with the resolved config, seed, git commit, dataset hash, test metrics,
plots, and the decoder as an MLflow model. ``delay_ms`` and ``history_ms`` are the realised
values (whole samples at the dataset's rate); a request that rounds to something else is kept
beside them as ``delay_ms_requested`` / ``history_ms_requested``.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from hhi_ml.config import to_primitive
from hhi_ml.dataset.io import dataset_hash
from hhi_ml.errors import HhiError
from hhi_ml.metrics import regression_metrics
from hhi_ml.models.datamodule import TwistDataModule
from hhi_ml.models.decoders import Decoder, build_decoder
from hhi_ml.models.trainer_options import trainer_options
from hhi_ml.models.windows import inputs_tag
from hhi_ml.sim.cohort import trial_identities
from hhi_ml.sim.participant import truth_digest


@dataclass
class TrainResult:
    run_id: str | None
    metrics: dict[str, float]
    decoder: Decoder
    datamodule: TwistDataModule
    info: dict[str, Any] = field(default_factory=dict)


def participant_of(data: DictConfig):
    """``data.participant``: one id, or a list of ids to pool."""
    value = data.participant
    return [str(p) for p in value] if OmegaConf.is_list(value) else str(value)


def participant_tag(data: DictConfig) -> str:
    value = participant_of(data)
    return "+".join(value) if isinstance(value, list) else value


def datamodule_from_config(data: DictConfig) -> TwistDataModule:
    return TwistDataModule(
        dataset_dir=str(data.dir), participant=participant_of(data),
        inputs=data.inputs if isinstance(data.inputs, str) else list(data.inputs),
        outputs=list(data.outputs), delay_ms=float(data.delay_ms), history_ms=float(data.history_ms),
        window=bool(data.window), split=to_primitive(data.split), scale_inputs=bool(data.scale_inputs),
        limit_s=None if data.get("limit_s") is None else float(data.limit_s),
    )


SUBSETS = ("auto", "test", "all")


def score(decoder, dataset_dir: str, participant: str, subset: str = "auto") -> tuple[dict, int, str]:
    """(metrics, samples scored, subset used) of a decoder on one participant's labelled data."""
    if subset not in SUBSETS:
        raise HhiError(f"subset={subset!r}: expected one of {', '.join(SUBSETS)}")
    own = decoder.provenance.get("participant") == participant
    used = ("test" if own else "all") if subset == "auto" else subset
    split = decoder.provenance.get("split") if used == "test" else None
    dm = TwistDataModule(dataset_dir, participant, list(decoder.inputs), list(decoder.outputs), decoder.delay_ms,
                         decoder.history_ms, window=bool(decoder.provenance.get("window", True)),
                         split=split or {"kind": "trial"})
    dm.setup()
    if abs(dm.sample_rate_hz - decoder.sample_rate_hz) > 1e-9:
        raise HhiError(f"{dataset_dir}: sample rate {dm.sample_rate_hz:g} Hz, but the decoder was trained at "
                       f"{decoder.sample_rate_hz:g} Hz (its delay and history are in samples of that rate)")
    part = dm.test if used == "test" else dm.all
    return regression_metrics(part.targets, decoder.predict(part.inputs), decoder.outputs), len(part), used


SCHEDULE = ("optimizer", "batch_size", "max_epochs", "patience", "min_delta")
_STORED: dict[tuple[str, str], Decoder] = {}  # decoders loaded for fine-tuning, by store and runs:/ URI


def fine_tune_start(cfg: DictConfig, dm: TwistDataModule) -> Decoder:
    """The stored decoder ``cfg.init_from``, set to continue training on ``dm`` with ``cfg.model``'s schedule."""
    from hhi_ml.tracking.models import load_decoder
    from hhi_ml.tracking.runs import configure, resolve_model_uri

    configure(cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment)
    uri = resolve_model_uri(cfg.init_from)
    if uri.startswith("runs:/"):  # a run's model never changes: Q1 fine-tunes each pooled decoder several times
        key = (str(cfg.tracking.uri), uri)
        if key not in _STORED:
            if len(_STORED) >= 16:
                _STORED.pop(next(iter(_STORED)))
            _STORED[key] = load_decoder(uri)
        decoder = copy.deepcopy(_STORED[key])
    else:
        decoder = load_decoder(uri)
    ours = (dm.inputs, dm.outputs, dm.delay, dm.history)
    theirs = (decoder.inputs, decoder.outputs, decoder.delay, decoder.history)
    if ours != theirs:
        raise HhiError(f"init_from={cfg.init_from}: decoder takes inputs/outputs/delay/history {theirs}, "
                       f"the data here are {ours}")
    decoder.model = {**decoder.model, **{k: to_primitive(cfg.model)[k] for k in SCHEDULE if k in cfg.model}}
    decoder.seed = int(cfg.seed)
    decoder.provenance = {**decoder.provenance, "fine_tuned_from": str(cfg.init_from)}
    return decoder  # fitted with warm_start: it keeps its own scalers


def _number(value) -> int | float:
    """50.0 → 50 (so tags read ``delay_ms=50``, as users filter for), 12.5 stays."""
    value = float(value)
    return int(value) if value.is_integer() else value


def run_tags(cfg: DictConfig, data_hash: str, dm: TwistDataModule | None = None) -> dict[str, Any]:
    """Tags of a training run; with a set-up ``dm``, delay and history are the realised ms."""
    delay, history = (dm.delay_ms, dm.history_ms) if dm is not None else (cfg.data.delay_ms, cfg.data.history_ms)
    tags = {
        "participant": participant_tag(cfg.data),
        "inputs": inputs_tag(cfg.data.inputs if isinstance(cfg.data.inputs, str) else list(cfg.data.inputs)),
        "delay_ms": _number(delay),
        "history_ms": _number(history),
        "model": cfg.model.name,
        "split": cfg.data.split.kind,
        "question": cfg.question,
        "seed": cfg.seed,
        "dataset_hash": data_hash,
    }
    for key in ("delay_ms", "history_ms"):
        asked = float(cfg.data[key])
        if abs(asked - float(tags[key])) > 1e-9:
            tags[f"{key}_requested"] = _number(asked)
    return tags


# Tags (the study runner's, from its jobs' labels) that tell apart runs whose names would agree:
# a grid's folds, fine-tuning budgets and pooled decoders (``…-f1``, ``…-k5``, ``…-lopoP01``).
NAME_TAGS = (("fold", "f"), ("adapt_s", "k"), ("heldout", "lopo"))


def default_run_name(tags: dict[str, Any]) -> str:
    name = f"{tags['model']}-{tags['participant']}-{tags['inputs']}-d{tags['delay_ms']}-{tags['split']}-s{tags['seed']}"
    return name + "".join(f"-{short}{tags[key]}" for key, short in NAME_TAGS if key in tags)


@dataclass
class Prepared:
    """A job ready to fit: checked trainer options, its figures, its data (set up) and its decoder."""

    cfg: DictConfig
    options: dict[str, Any]
    figures: tuple[str, ...]
    dm: TwistDataModule
    decoder: Decoder
    warm: bool
    batch: dict[str, float] = field(default_factory=dict)  # trained in a batch: its size and fit time


def prepare_job(cfg: DictConfig) -> Prepared:
    """Everything before fitting; a bad option, bad data or a bad init_from fail here, before a run is opened."""
    options = trainer_options(to_primitive(cfg.trainer))  # an unknown or bad trainer option fails here
    figures = plot_choice(cfg.tracking)
    torch.set_num_threads(int(options["threads"]))
    dm = datamodule_from_config(cfg.data)
    dm.setup()  # bad data fail here, before a run is opened
    warm = bool(cfg.get("init_from"))
    if warm:
        decoder = fine_tune_start(cfg, dm)
    else:
        decoder = build_decoder(to_primitive(cfg.model), dm.inputs, dm.outputs, dm.delay_ms, dm.history_ms,
                                dm.sample_rate_hz, seed=int(cfg.seed), scale_inputs=dm.scale_inputs)
    decoder.check_trainer_options(options)  # before a run is opened
    decoder.provenance = {**decoder.provenance, "participant": dm.participant, "dataset_dir": str(dm.dataset_dir),
                          "window": dm.window, "split": dict(dm.split_cfg)}
    # who the participant is (a simulated one's parameters, hashed): playback on another dataset
    # of the same participant checks it (playback/participant.py)
    truth = dm.manifest.participants.get(str(dm.participant), {}).get("truth")
    digest = truth_digest(truth)
    if digest is not None:
        decoder.provenance.update(participant_truth=digest,
                                  trials_truth=trial_identities(truth, dm.manifest.provenance.get("paths")))
    return Prepared(cfg, options, figures, dm, decoder, warm)


def run_identity(job: Prepared, extra_tags: dict | None = None) -> tuple[str, str, dict[str, Any], str]:
    """(experiment id, run name, tags, dataset hash) of a job's run; records the hash in the decoder's provenance."""
    from hhi_ml.tracking.runs import configure

    cfg, dm = job.cfg, job.dm
    data_hash = dataset_hash(dm.dataset_dir)
    job.decoder.provenance["dataset_hash"] = data_hash
    tags = {**run_tags(cfg, data_hash, dm), **(extra_tags or {})}
    experiment_id = configure(cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment)
    return experiment_id, cfg.get("run_name") or default_run_name(tags), tags, data_hash


def log_job_inputs(job: Prepared, data_hash: str, config: dict | None = None) -> None:
    """Into the active run: the resolved config, the data's description and the participants' data as datasets."""
    import mlflow

    from hhi_ml.tracking.datasets import log_participant_data

    cfg, dm = job.cfg, job.dm
    mlflow.log_dict(to_primitive(cfg) if config is None else config, "config.json")
    mlflow.log_dict(dm.describe(), "data.json")
    log_participant_data(dm.dataset_dir, dm.frames, data_hash, "training", OmegaConf.select(cfg, "paths.root_dir"))


def job_results(job: Prepared, fit_seconds: float,
                extra_info: dict[str, float] | None = None) -> tuple[dict[str, float], dict[str, Any], Any]:
    """After the fit: (test and train metrics, counts and fit info, the test prediction)."""
    dm, decoder = job.dm, job.decoder
    prediction = decoder.predict(dm.test)
    metrics = regression_metrics(dm.test.targets, prediction, dm.outputs)
    metrics.update(regression_metrics(dm.train.targets, decoder.predict(dm.train), dm.outputs, "train"))
    counts = {k: v for k, v in dm.describe().items() if not k.endswith("_ms")}
    info = {"fit_seconds": fit_seconds, **{f"n_{k}": v for k, v in counts.items()}, **(extra_info or {})}
    if decoder.curves is not None:
        info.update(epochs=len(decoder.curves.val), best_epoch=decoder.curves.best_epoch + 1,
                    steps=decoder.curves.steps)
    for output, params in decoder.physical_parameters().items():
        info.update({f"admittance_{output}_{k}": v for k, v in params.items()})
    return metrics, info, prediction


def log_job_model(job: Prepared, info: dict[str, Any]) -> None:
    """Into the active run: the decoder as an MLflow model (and registered) if the job asks for it."""
    from hhi_ml.tracking.models import input_example, log_decoder

    cfg, dm, decoder = job.cfg, job.dm, job.decoder
    registered = f"decoder-{participant_tag(cfg.data)}" if cfg.tracking.register else None
    if cfg.tracking.get("log_model", True) or registered:
        info["model_uri"] = log_decoder(decoder, input_example(dm.frame, decoder), registered)


def log_job_results(job: Prepared, fit_seconds: float, tags: dict[str, Any],
                    extra_info: dict[str, float] | None = None) -> tuple[dict[str, float], dict[str, Any]]:
    """Into the active run, after the fit: test and train metrics, counts, figures, the decoder as a model."""
    import mlflow

    metrics, info, prediction = job_results(job, fit_seconds, extra_info)
    mlflow.log_metrics({**metrics, **{k: float(v) for k, v in info.items()}})
    if job.figures:
        _log_plots(job.decoder, job.dm, prediction, tags, job.figures)
    log_job_model(job, info)
    return metrics, info


def train_decoder(cfg: DictConfig, *, parent_run_id: str | None = None, extra_tags: dict | None = None,
                  track: bool = True, callbacks: list | None = None) -> TrainResult:
    """Fit ``cfg.model`` on ``cfg.data``; score it on the held-out test set; log it all.

    ``callbacks`` are extra Lightning callbacks for neural decoders (an Optuna pruner, say).
    """
    job = prepare_job(cfg)
    dm, decoder, warm, options = job.dm, job.decoder, job.warm, job.options
    if not track:
        started = time.perf_counter()
        decoder.fit(dm, warm_start=warm, trainer=options, callbacks=callbacks)
        metrics = regression_metrics(dm.test.targets, decoder.predict(dm.test), dm.outputs)
        return TrainResult(None, metrics, decoder, dm, {"fit_seconds": time.perf_counter() - started})

    from hhi_ml.tracking.runs import epoch_logger, tracked_run

    experiment_id, name, tags, data_hash = run_identity(job, extra_tags)
    with tracked_run(experiment_id, name, tags, params=to_primitive(cfg), parent_run_id=parent_run_id) as run:
        run_id = run.info.run_id
        log_job_inputs(job, data_hash)
        logger = epoch_logger(cfg.tracking.uri, run_id) if decoder.kind == "neural" else None
        started = time.perf_counter()
        decoder.fit(dm, logger=logger, warm_start=warm, trainer=options, callbacks=callbacks)
        metrics, info = log_job_results(job, time.perf_counter() - started, tags)
    return TrainResult(run_id, metrics, decoder, dm, info)


PLOTS = ("predicted_vs_actual", "residuals_heldout_trial", "loss_curves")


def plot_choice(tracking: DictConfig) -> tuple[str, ...]:
    """The figures a run logs: ``tracking.plots`` (of :data:`PLOTS`), none without ``tracking.log_plots``."""
    if not tracking.get("log_plots", True):
        return ()
    chosen = tuple(str(p) for p in tracking.get("plots", PLOTS))
    unknown = [p for p in chosen if p not in PLOTS]
    if unknown:
        raise HhiError(f"tracking.plots: unknown {', '.join(unknown)} (expected any of {', '.join(PLOTS)})")
    return chosen


def plot_figures(decoder: Decoder, dm: TwistDataModule, prediction, tags, chosen=PLOTS) -> dict[str, Any]:
    """``{filename: figure}``: predicted vs actual, residuals over one held-out trial, loss curves (of ``chosen``).

    Predicted vs actual and the loss curves are this thread's kept figures, drawn again for every
    run (:mod:`hhi_ml.plots`): save them before the next call."""
    from hhi_ml import plots

    title = f"{tags['model']} · {tags['participant']} · {tags['inputs']} · delay {tags['delay_ms']} ms · {tags['split']} split"
    figures = {}
    if "predicted_vs_actual" in chosen:
        figures["predicted_vs_actual.png"] = plots.predicted_vs_actual(dm.test.targets, prediction, dm.outputs, title,
                                                                      reuse=True)
    if "residuals_heldout_trial" in chosen:
        first = dm.test.trial == dm.test.trial[0]
        figures["residuals_heldout_trial.png"] = plots.residuals_over_time(
            dm.test.time[first], dm.test.targets[first], prediction[first], dm.outputs, f"held-out trial · {title}")
    if "loss_curves" in chosen and decoder.curves is not None:
        figures["loss_curves.png"] = plots.loss_curves(decoder.curves.train, decoder.curves.val,
                                                       decoder.curves.best_epoch, title, reuse=True)
    return figures


def _log_plots(decoder: Decoder, dm: TwistDataModule, prediction, tags, chosen=PLOTS) -> None:
    """Predicted vs actual, residuals over one held-out trial, and loss curves (of ``chosen``), as run artefacts."""
    import mlflow

    from hhi_ml import plots

    for filename, fig in plot_figures(decoder, dm, prediction, tags, chosen).items():
        mlflow.log_figure(fig, f"plots/{filename}")
        plots.plt.close(fig)
