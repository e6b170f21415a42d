"""Neural decoders (MLP, TCN, GRU): a plain ``nn.Module`` trained with Lightning.

Only fitting needs Lightning (imported there); loading and predicting need torch alone, so a
decoder served for inference does not pull in the training stack.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hhi_ml.errors import HhiError
from hhi_ml.models.decoders.base import Decoder
from hhi_ml.models.decoders.registry import register
from hhi_ml.models.networks import build_network
from hhi_ml.models.trainer_options import trainer_options


@register
class NeuralDecoder(Decoder):
    kind = "neural"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.net: torch.nn.Module | None = None
        self._frozen, self._frozen_for = None, None

    def __getstate__(self) -> dict:
        # the frozen inference network (TorchScript) does not pickle; a copy freezes its own
        state = dict(self.__dict__)
        state["_frozen"], state["_frozen_for"] = None, None
        return state

    @property
    def fitted(self) -> bool:
        return self.net is not None

    def check_trainer_options(self, trainer: dict | None) -> None:
        trainer_options(trainer)

    def _new_net(self) -> torch.nn.Module:
        try:
            return build_network(dict(self.model["net"]), len(self.inputs), self.history, len(self.outputs))
        except (ValueError, TypeError, KeyError) as exc:
            raise HhiError(f"model.net={self.model.get('net')}: {exc}") from None

    def _fit(self, x, y, x_val, y_val, *, warm_start: bool, trainer=None, logger=None, progress: bool = False,
             callbacks=None, **_) -> None:
        from hhi_ml.models.lightning import fit_network

        m = self.model
        if not warm_start:
            torch.manual_seed(self.seed)  # the network's initial weights
            self.net = self._new_net()
        self.net.train()  # a loaded decoder is in eval mode
        options = {**(trainer or {}), **({"progress": True} if progress else {})}
        patience = m.get("patience")
        self.curves = fit_network(
            self.net, (torch.from_numpy(x), torch.from_numpy(y)), (torch.from_numpy(x_val), torch.from_numpy(y_val)),
            optimizer=dict(m["optimizer"]), batch_size=int(m["batch_size"]), max_epochs=int(m["max_epochs"]),
            patience=None if patience is None else int(patience), min_delta=float(m.get("min_delta", 0.0)),
            restore_best=bool(m.get("restore_best", True)), seed=self.seed, logger=logger, callbacks=callbacks,
            trainer=options)
        self.net.eval()
        self._frozen_for = None  # the weights changed

    def adopt(self, net: torch.nn.Module, curves, trace: bool = True) -> None:
        """Take a network trained elsewhere (:mod:`hhi_ml.batched`, many decoders at once) as this fit.

        ``trace=False`` predicts with the eager float64 copy (the traced one's outputs exactly,
        without the tracing cost: for a decoder scored a few times and then logged).
        """
        self.net, self.curves = net.eval(), curves
        self._frozen_for = None  # the weights changed
        if not trace:
            with torch.no_grad():
                self._frozen, self._frozen_for = copy.deepcopy(net).double().eval(), self.net

    def _predict(self, x: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.inference_network()(torch.from_numpy(x)).numpy()

    def inference_network(self):
        """A float64 copy of the network, traced and frozen by TorchScript on first use (a third
        of the eager per-call overhead at batch 1); the eager copy if it cannot be traced."""
        if self._frozen_for is not self.net:
            # outside inference mode: tensors made inside it cannot be traced
            with torch.inference_mode(False), torch.no_grad():
                net = copy.deepcopy(self.net).double().eval()
                example = torch.zeros((1, self.history, len(self.inputs)), dtype=torch.float64)
                try:
                    with warnings.catch_warnings():
                        # the GRU's batch-size check is traced as a constant; its output is unaffected (tested)
                        warnings.simplefilter("ignore", torch.jit.TracerWarning)
                        self._frozen = torch.jit.freeze(torch.jit.trace(net, example))
                except Exception:  # an architecture TorchScript cannot trace still predicts, more slowly
                    self._frozen = net
            self._frozen_for = self.net
        return self._frozen

    def _save_state(self, directory: Path) -> None:
        torch.save(self.net.state_dict(), directory / "weights.pt")

    def _load_state(self, directory: Path, meta: dict[str, Any]) -> None:
        state = torch.load(directory / "weights.pt", weights_only=True)
        if meta.get("format_version") == 1:  # the weights of the LightningModule that wrapped the net
            state = {k.removeprefix("net."): v for k, v in state.items()}
        self.net = self._new_net()
        self.net.load_state_dict(state)
        self.net.eval()
