"""Decoders: one protocol (:class:`Decoder`), one module per family, a registry by ``model.kind``.

``build_decoder(model, inputs, outputs, delay_ms, history_ms, sample_rate_hz, seed, scale_inputs)``
makes an unfitted decoder; ``Decoder.load(directory)`` reads a saved one of any family;
``decoder.stream()`` serves it one wrench sample at a time. Importing this package needs
torch, numpy and pandas only — never Lightning or Hydra (the logged pyfunc relies on it).
"""

from hhi_ml.models.decoders import admittance, causal, mean, neural, ridge  # noqa: F401  (each registers its family)
from hhi_ml.models.decoders.base import FORMAT_VERSION, Decoder
from hhi_ml.models.decoders.registry import FAMILIES, build_decoder, decoder_class, register
from hhi_ml.models.decoders.stream import StreamPredictor, predict_stream

__all__ = ["FAMILIES", "FORMAT_VERSION", "Decoder", "StreamPredictor", "build_decoder", "decoder_class",
           "predict_stream", "register"]
