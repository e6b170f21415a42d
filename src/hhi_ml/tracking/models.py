"""Decoders as MLflow models (pyfunc): logged with a signature and input example, registrable.

The logged model holds the saved decoder (``decoder.json`` + weights), so ``mlflow.pyfunc`` can
serve it to anything that speaks MLflow, and :func:`load_decoder` recovers the exact
:class:`~hhi_ml.models.decoder.Decoder`.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from hhi_ml.errors import HhiError
from hhi_ml.models.decoder import Decoder

try:
    import mlflow.pyfunc

    _PythonModel = mlflow.pyfunc.PythonModel
except ImportError:  # pragma: no cover - mlflow is a dependency
    _PythonModel = object

ARTIFACT = "decoder"


class DecoderModel(_PythonModel):
    """pyfunc: a DataFrame of one wrench stream (the decoder's input columns, in time order,
    optionally with ``block``/``trial`` to separate trials) → a DataFrame of ``<output>_pred``,
    NaN until a full window (delay + history) has been seen."""

    def load_context(self, context):
        self.decoder = Decoder.load(context.artifacts[ARTIFACT])

    def predict(self, context, model_input: pd.DataFrame, params=None) -> pd.DataFrame:
        return predict_stream(self.decoder, model_input)


def predict_stream(decoder: Decoder, frame: pd.DataFrame) -> pd.DataFrame:
    frame = pd.DataFrame(frame).reset_index(drop=True)
    if "block" not in frame or "trial" not in frame:
        frame = frame.assign(block=0, trial=0)
    if "time" not in frame:
        frame = frame.assign(time=frame.groupby(["block", "trial"]).cumcount() / decoder.sample_rate_hz)
    return decoder.predict_frame(frame, learning_window=False)


def log_decoder(decoder: Decoder, example: pd.DataFrame, registered_name: str | None = None) -> str:
    """Log ``decoder`` into the active run as model ``decoder``; returns its model URI."""
    import mlflow
    from mlflow.models import infer_signature

    example = example[list(decoder.inputs)].reset_index(drop=True)
    prediction = predict_stream(decoder, example)
    with tempfile.TemporaryDirectory() as tmp:
        path = decoder.save(Path(tmp) / ARTIFACT)
        info = mlflow.pyfunc.log_model(
            name=ARTIFACT, python_model=str(Path(__file__).with_name("pyfunc_model.py")),
            artifacts={ARTIFACT: str(path)},
            signature=infer_signature(example, prediction), input_example=example,
            pip_requirements=["torch==2.13.0", "mlflow==3.18.0", "numpy", "pandas", "scikit-learn"],
            registered_model_name=registered_name,
        )
    return info.model_uri


def load_decoder(uri: str) -> Decoder:
    """The :class:`Decoder` behind a run id / ``runs:/`` / ``models:/`` URI or a saved directory."""
    import mlflow

    if Path(uri).is_dir() and (Path(uri) / "decoder.json").is_file():
        return Decoder.load(uri)
    try:
        model = mlflow.pyfunc.load_model(uri)
    except Exception as exc:
        raise HhiError(f"model={uri}: cannot load it from the tracking store ({type(exc).__name__}: "
                       f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    return model.unwrap_python_model().decoder


def input_example(frame: pd.DataFrame, decoder: Decoder) -> pd.DataFrame:
    """The first few samples of a trial: enough for one full window and a few predictions."""
    first = frame.groupby(["block", "trial"], sort=False).head(decoder.delay + decoder.history + 4)
    first = first[(first["block"] == first["block"].iloc[0]) & (first["trial"] == first["trial"].iloc[0])]
    return first[list(decoder.inputs)].astype(np.float64).reset_index(drop=True)
