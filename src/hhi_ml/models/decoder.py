"""One decoder interface over neural (Lightning) and baseline (scikit-learn style) models.

A :class:`Decoder` knows everything needed to turn a wrench stream into a twist: its input and
output columns, delay and history (in ms and at its sample rate), the scalers fitted on its
training set, and the fitted model. ``fit`` / ``predict`` take and return numpy arrays in
physical units; ``save`` / ``load`` use JSON plus ``weights.pt`` (a state dict, loaded with
``weights_only=True``) or ``estimator.npz`` — never pickles.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from hhi_ml.errors import HhiError
from hhi_ml.models.baselines import Admittance, LaggedRidge, MeanBaseline
from hhi_ml.models.scaler import ZScore
from hhi_ml.models.windows import Windows, make_windows, ms_to_samples

FORMAT_VERSION = 1
KINDS = ("neural", "mean", "ridge", "admittance")


class Decoder:
    def __init__(self, model: dict[str, Any], inputs, outputs, delay_ms: float, history_ms: float,
                 sample_rate_hz: float, seed: int = 0, scale_inputs: bool = True):
        if model.get("kind") not in KINDS:
            raise HhiError(f"model.kind={model.get('kind')!r}: expected one of {', '.join(KINDS)}")
        if float(delay_ms) < 0 or float(history_ms) < 0:
            raise HhiError(f"data.delay_ms={delay_ms}, data.history_ms={history_ms}: expected values ≥ 0")
        self.model = dict(model)
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)
        self.delay_ms, self.history_ms = float(delay_ms), float(history_ms)
        self.sample_rate_hz, self.seed, self.scale_inputs = float(sample_rate_hz), int(seed), bool(scale_inputs)
        self.delay = ms_to_samples(delay_ms, sample_rate_hz)
        self.history = 1 + ms_to_samples(history_ms, sample_rate_hz)
        self.input_scaler: ZScore | None = None
        self.output_scaler: ZScore | None = None
        self.estimator = None
        self.curves = None
        self.provenance: dict[str, Any] = {}  # what it was trained on: participant, split, dataset hash

    @property
    def kind(self) -> str:
        return self.model["kind"]

    # -- data ---------------------------------------------------------------------------
    def windows(self, frame: pd.DataFrame, *, learning_window: bool = True, targets: bool = True,
                where: str = "data") -> Windows:
        return make_windows(frame, self.inputs, self.outputs if targets else (), self.delay, self.history,
                            learning_window=learning_window, where=where)

    # -- fitting ------------------------------------------------------------------------
    def _build(self):
        m = self.model
        if self.kind == "neural":
            from hhi_ml.models.lightning import DecoderModule

            return DecoderModule(net=dict(m["net"]), n_inputs=len(self.inputs), history=self.history,
                                 n_outputs=len(self.outputs), optimizer=dict(m["optimizer"]),
                                 batch_size=int(m["batch_size"]), seed=self.seed)
        if self.kind == "mean":
            return MeanBaseline()
        if self.kind == "ridge":
            return LaggedRidge(alpha=float(m.get("alpha", 1.0)))
        drives = {}
        for output, channel in dict(m["drives"]).items():
            if output not in self.outputs:
                continue
            if channel not in self.inputs:
                raise HhiError(f"model.drives: the admittance drives {output} from {channel}, which is not among "
                               f"data.inputs ({', '.join(self.inputs)})")
            drives[self.outputs.index(output)] = self.inputs.index(channel)
        if not drives:
            raise HhiError(f"model.drives names none of data.outputs ({', '.join(self.outputs)})")
        return Admittance(drives, dt=1.0 / self.sample_rate_hz)

    def fit(self, datamodule, *, logger=None, progress: bool = False, warm_start: bool = False,
            callbacks: list | None = None) -> "Decoder":
        """Fit on a set-up :class:`~hhi_ml.models.datamodule.TwistDataModule` (its scalers come along).

        ``warm_start`` continues from the current network (fine-tuning) with this decoder's
        training schedule; the DataModule must then serve data with this decoder's scalers.
        """
        dm = datamodule
        if warm_start:
            if self.kind != "neural" or self.estimator is None:
                raise HhiError(f"fine-tuning needs a trained neural decoder (this one is {self.kind!r})")
            self.estimator.train()  # a loaded decoder is in eval mode
            self.estimator.hparams.optimizer = dict(self.model["optimizer"])
            self.estimator.hparams.batch_size = int(self.model["batch_size"])
        else:
            # Statistics of the training set only (fitted by the DataModule): the test set is never seen.
            self.input_scaler, self.output_scaler = dm.input_scaler, dm.output_scaler
            torch.manual_seed(self.seed)  # the network's initial weights
            self.estimator = self._build()
        if self.kind == "neural":
            from hhi_ml.models.lightning import fit_module

            patience = self.model.get("patience")
            self.curves = fit_module(
                self.estimator, dm, max_epochs=int(self.model["max_epochs"]),
                patience=None if patience is None else int(patience),
                min_delta=float(self.model.get("min_delta", 0.0)), logger=logger, progress=progress,
                callbacks=callbacks, restore_best=bool(self.model.get("restore_best", True)))
            self.estimator.eval()
        else:
            x, y = dm.scaled(dm.train)
            self.estimator.fit(x.astype(np.float64), y.astype(np.float64))
        return self

    def physical_parameters(self) -> dict[str, dict[str, float]]:
        """The admittance's fitted M, D (J, D_θ) per output; empty for other kinds."""
        if self.kind != "admittance" or self.estimator is None:
            return {}
        raw = self.estimator.physical(self.input_scaler.std, self.output_scaler.std)
        return {self.outputs[o]: p for o, p in raw.items()}

    # -- prediction ---------------------------------------------------------------------
    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """Twist (N, outputs) for input windows (N, history, channels) in physical units."""
        if self.estimator is None:
            raise HhiError("decoder is not fitted")
        inputs = np.asarray(inputs, dtype=np.float32)
        if inputs.ndim != 3 or inputs.shape[1:] != (self.history, len(self.inputs)):
            raise HhiError(f"decoder input has shape {inputs.shape}, expected (N, {self.history}, {len(self.inputs)}) "
                           f"windows of {', '.join(self.inputs)}")
        x = self.input_scaler.transform(inputs)
        if self.kind == "neural":
            with torch.inference_mode():
                y = self._network(x)(torch.from_numpy(x)).numpy()
        else:
            y = self.estimator.predict(x.astype(np.float64))
        return self.output_scaler.inverse(y)

    def _network(self, example: np.ndarray):
        """The network for inference: traced and frozen by TorchScript on first use (a third of
        the eager per-call overhead at batch 1), the eager module if it cannot be traced."""
        if getattr(self, "_frozen_for", None) is not self.estimator:
            net = self.estimator.net.eval()
            try:
                with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                    # the GRU's batch-size check is traced as a constant; its output is unaffected (tested)
                    warnings.simplefilter("ignore", torch.jit.TracerWarning)
                    self._frozen = torch.jit.freeze(torch.jit.trace(net, torch.from_numpy(example[:1]).clone()))
            except Exception:  # an architecture TorchScript cannot trace still predicts, more slowly
                self._frozen = net
            self._frozen_for = self.estimator
        return self._frozen

    def predict_frame(self, frame: pd.DataFrame, *, learning_window: bool = False) -> pd.DataFrame:
        """Predictions aligned to the frame's rows (NaN where no full window exists yet)."""
        w = self.windows(frame, learning_window=learning_window, targets=False, where="predict")
        out = pd.DataFrame(np.nan, index=frame.index, columns=[f"{c}_pred" for c in self.outputs])
        if len(w):
            out.iloc[w.row, :] = self.predict(w.inputs)
        return out

    # -- persistence --------------------------------------------------------------------
    def meta(self) -> dict[str, Any]:
        return {
            "format_version": FORMAT_VERSION, "model": self.model, "inputs": list(self.inputs),
            "outputs": list(self.outputs), "delay_ms": self.delay_ms, "history_ms": self.history_ms,
            "sample_rate_hz": self.sample_rate_hz, "seed": self.seed, "scale_inputs": self.scale_inputs,
            "delay_samples": self.delay, "history_samples": self.history,
            "input_scaler": self.input_scaler.to_dict(), "output_scaler": self.output_scaler.to_dict(),
            "provenance": self.provenance,
        }

    def save(self, directory: str | os.PathLike) -> Path:
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        if self.kind == "neural":
            torch.save(self.estimator.state_dict(), directory / "weights.pt")
        else:
            np.savez(directory / "estimator.npz", **self.estimator.state())
        (directory / "decoder.json").write_text(json.dumps(self.meta(), indent=2))
        return directory

    @classmethod
    def load(cls, directory: str | os.PathLike) -> "Decoder":
        directory = Path(directory)
        try:
            meta = json.loads((directory / "decoder.json").read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise HhiError(f"{directory}: not a saved decoder ({exc})") from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise HhiError(f"{directory}/decoder.json: format_version {meta.get('format_version')}, expected {FORMAT_VERSION}")
        dec = cls(meta["model"], meta["inputs"], meta["outputs"], meta["delay_ms"], meta["history_ms"],
                  meta["sample_rate_hz"], meta["seed"], meta["scale_inputs"])
        dec.provenance = dict(meta.get("provenance", {}))
        dec.input_scaler = ZScore.from_dict(meta["input_scaler"])
        dec.output_scaler = ZScore.from_dict(meta["output_scaler"])
        dec.estimator = dec._build()
        if dec.kind == "neural":
            dec.estimator.load_state_dict(torch.load(directory / "weights.pt", weights_only=True))
            dec.estimator.eval()
        else:
            with np.load(directory / "estimator.npz") as state:
                dec.estimator.load_state({k: state[k] for k in state.files})
        return dec
