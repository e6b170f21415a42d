"""What every question of a study shares: the config, the data, the runner and the output folder."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import pandas as pd
from omegaconf import DictConfig

from hhi_ml.config import override, train_overrides
from hhi_ml.dataset.io import DatasetManifest, dataset_hash, read_manifest, read_participant, resolve_participants
from hhi_ml.errors import HhiError
from hhi_ml.orchestration.runner import Job, Study


OUTPUT_LABELS = {"omega": "ω", "v": "v", "wheel_left": "left wheel", "wheel_right": "right wheel"}

# study.log_models: which child runs log their decoder as an MLflow model. ``reused``: those the
# study loads again (each participant's own decoder, Q1's pooled ones); ``all``: every one.
LOG_MODELS = ("reused", "all")
# A grid run's figures: the two a researcher clicks on (≈ 0.2 s of CPU each at the default dpi).
GRID_PLOTS = "[predicted_vs_actual,loss_curves]"
CACHE = "cache"  # a question parent run's folder of kept analysis results (StudyContext.map_keyed)


def output_label(output: str) -> str:
    """How the report names an output column (omega → ω)."""
    return OUTPUT_LABELS.get(output, output)


@dataclass
class Section:
    """One question's outcome: machine-readable results, report markdown, figures written."""

    question: str
    results: dict[str, Any]
    markdown: str
    figures: list[Path] = field(default_factory=list)


class StudyContext:
    def __init__(self, cfg: DictConfig, log=print):
        self.cfg, self.log = cfg, log
        self.log_models = str(cfg.study.get("log_models", "reused"))
        if self.log_models not in LOG_MODELS:
            raise HhiError(f"study.log_models={self.log_models}: expected one of {', '.join(LOG_MODELS)}")
        self.dataset_dir = Path(cfg.dataset.dir)
        self.manifest: DatasetManifest = read_manifest(self.dataset_dir)
        self.participants = resolve_participants(self.manifest, cfg.study.participants,
                                                 f"study.participants in {self.dataset_dir}")
        self.data_hash = dataset_hash(self.dataset_dir)
        self.outputs = [str(o) for o in cfg.data.outputs]
        # The study's own model, data, … settings (with every override the user gave them), so
        # each job composes conf/train.yaml into the decoder this study is about.
        self.common = [*train_overrides(cfg), override("tracking.uri", cfg.tracking.uri),
                       override("tracking.artifacts", cfg.tracking.artifacts),
                       override("tracking.experiment", cfg.tracking.experiment), "trainer.threads=1"]
        # first the study's lock (a second live study of this name stops here), then its folder
        self.study = Study(str(cfg.study.name), cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment,
                           self.common, self.data_hash, cfg.study.n_jobs, log=log, lock_dir=cfg.paths.experiments_dir)
        self.out = Path(cfg.out)
        self.figures = self.out / "figures"
        self.figures.mkdir(parents=True, exist_ok=True)
        self.started = time.perf_counter()
        self._frames: dict[str, pd.DataFrame] = {}

    def close(self) -> None:
        self.study.close()

    @property
    def rate_hz(self) -> float:
        return float(self.manifest.sample_rate_hz)

    @property
    def model_name(self) -> str:
        return str(self.cfg.model.name)

    @property
    def split_kind(self) -> str:
        return str(self.cfg.data.split.kind)

    def frame(self, participant: str) -> pd.DataFrame:
        if participant not in self._frames:
            self._frames[participant] = read_participant(self.dataset_dir, participant, labelled=True,
                                                         manifest=self.manifest)
        return self._frames[participant]

    def truth(self, participant: str) -> dict[str, Any]:
        return self.manifest.participants[participant].get("truth", {})

    def per_participant_jobs(self, extra: Sequence[str] = (), **labels) -> list[Job]:
        """The default decoder of each participant (Q0's; reused by Q0-1 and Q1), plus ``extra`` overrides."""
        return [Job([override("data.participant", p), "data.delay_ms=0", override("seed", self.cfg.seed),
                     "tracking.log_model=true", *extra], {"participant": p, **labels})
                for p in self.participants]

    def grid_tracking(self) -> list[str]:
        """Tracking overrides of a job whose decoder the study does not load again."""
        return [f"tracking.log_model={str(self.log_models == 'all').lower()}", "tracking.log_plots=true",
                f"tracking.plots={GRID_PLOTS}"]

    def map(self, fn, items: Sequence, costs: Sequence[float] | None = None) -> list:
        """``[fn(item) for item in items]`` on the study's worker processes, in order.

        The analyses between grids (Q2's dead time, Q3's playback) are per participant and
        independent; here they used one core while the workers that train sat idle. ``fn`` must be
        a module-level function of picklable arguments. The pool is the grid's (same size, so
        joblib reuses its processes rather than starting others); one item, or one worker, runs here.
        ``costs``: a relative cost per item; the costliest are started first (so the map does not
        end on one worker with a heavy item while the other idles), the results still in order.
        """
        items = list(items)
        workers = int(self.study.n_jobs)
        if workers <= 1 or len(items) <= 1:
            return [fn(item) for item in items]
        from joblib import Parallel, delayed

        order = list(range(len(items)))
        if costs is not None:
            order.sort(key=lambda i: -float(costs[i]))  # stable: equal costs keep their order
        done = Parallel(n_jobs=workers, backend="loky")(delayed(fn)(items[i]) for i in order)
        out: list = [None] * len(items)
        for i, result in zip(order, done):
            out[i] = result
        return out

    def map_keyed(self, question: str, fn, items, parts: Sequence, costs: Sequence[float] | None = None) -> list:
        """:meth:`map`, with every result kept: item i's is stored on the question's parent run as
        ``cache/<key>.json`` (key: ``parts[i]`` — what determines it, e.g. the decoders' run ids and the
        options —, the data's hash and the analysis code, ``orchestration.keys.analysis_key``) and a
        resumed study reads it back instead of computing it again, as it does a finished decoder.

        ``items``: a sequence, or a callable ``i → item`` so that nothing is prepared for a result
        that is read back. Results must be JSON; fresh ones come back as read-back ones do (through JSON).
        """
        import json

        import mlflow

        from hhi_ml.orchestration.keys import analysis_key

        keys = [analysis_key(part, self.data_hash) for part in parts]
        client, parent = self.study.client, self.study.parent(question)
        stored = {Path(a.path).name for a in client.list_artifacts(parent, CACHE)}
        root = client.get_run(parent).info.artifact_uri
        out: list = [None] * len(keys)
        todo = []
        for i, key in enumerate(keys):
            try:
                if f"{key}.json" not in stored:
                    raise FileNotFoundError(key)
                out[i] = mlflow.artifacts.load_dict(f"{root}/{CACHE}/{key}.json")
            except Exception:  # not stored, or cut short while it was written: computed again
                todo.append(i)
        item = items if callable(items) else items.__getitem__
        fresh = self.map(fn, [item(i) for i in todo], None if costs is None else [costs[i] for i in todo])
        for i, result in zip(todo, fresh):
            out[i] = json.loads(json.dumps(_to_json(result)))  # NaN kept (Python's JSON reads it back)
            client.log_dict(parent, out[i], f"{CACHE}/{keys[i]}.json")
        if keys:
            self.log(f"[{question}] {len(keys)} analyses: {len(keys) - len(todo)} read back, {len(todo)} computed")
        return out

    def figure_png(self, png: bytes, name: str) -> Path:
        """A figure a worker rendered (:func:`png_bytes`), written as :meth:`figure` writes one."""
        from hhi_ml.io_utils import atomic_path

        path = self.figures / name
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(png)
        return path

    def figure(self, fig, name: str) -> Path:
        """``fig`` written (atomically) as ``figures/<name>``, and closed."""
        return self.figure_png(png_bytes(fig), name)


def _to_json(value):
    """numpy scalars and arrays → Python, tuples → lists; NaN stays NaN (what an analysis meant by it)."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return _to_json(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


FIGURE_DPI = 110  # the report's figures


def png_bytes(fig) -> bytes:
    """A report figure as PNG bytes (closed): what a worker sends back for :meth:`StudyContext.figure_png`."""
    import io

    from hhi_ml import plots

    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=FIGURE_DPI, format="png")
    plots.plt.close(fig)
    return buffer.getvalue()
