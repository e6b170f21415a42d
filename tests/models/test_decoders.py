"""The decoder protocol: one family per module, scalers owned by the decoder, saved without
pickles, and a streaming predictor that gives exactly what ``predict_frame`` gives."""

import copy
import json

import numpy as np
import pytest
import torch

from hhi_ml.config import compose, to_primitive
from hhi_ml.errors import HhiError
from hhi_ml.models.datamodule import TwistDataModule
from hhi_ml.models.decoders import FAMILIES, Decoder, build_decoder
from hhi_ml.models.decoders.neural import NeuralDecoder

# model → history_ms (short, so that one epoch on the tiny cohort is quick)
MODELS = {"mlp": 0, "lagged_mlp": 50, "tcn": 100, "gru": 100, "ridge": 200, "admittance": 300, "causal": 600,
          "mean": 0}
DELAY_MS = 30


def _model(name: str) -> dict:
    model = to_primitive(compose("train", [f"model={name}"]).model)
    if model["kind"] == "neural":
        model.update(max_epochs=1, patience=None)
    return model


def _datamodule(dataset, history_ms, **kw) -> TwistDataModule:
    dm = TwistDataModule(str(dataset), "P01", delay_ms=DELAY_MS, history_ms=history_ms, **kw)
    dm.setup()
    return dm


def _decoder(name, dm, **kw) -> Decoder:
    return build_decoder(_model(name), dm.inputs, dm.outputs, dm.delay_ms, dm.history_ms, dm.sample_rate_hz, **kw)


@pytest.fixture(scope="module")
def fitted(labelled_dataset):
    """Every family fitted once on P01 (neural ones for one epoch)."""
    torch.set_num_threads(1)
    out = {}
    for name, history in MODELS.items():
        dm = _datamodule(labelled_dataset, history)
        out[name] = (_decoder(name, dm).fit(dm), dm)
    return out


def test_each_kind_has_its_family_and_an_unknown_kind_is_refused():
    assert set(FAMILIES) == {"neural", "ridge", "admittance", "causal", "mean"}
    for kind, cls in FAMILIES.items():
        assert issubclass(cls, Decoder) and cls.kind == kind
        assert cls.__module__ == f"hhi_ml.models.decoders.{kind}"  # one module per family
    with pytest.raises(HhiError, match="model.kind='svm': expected one of"):
        build_decoder({"kind": "svm"}, ["Fx"], ["v"], 0, 0, 100.0)


def test_the_decoder_owns_its_scalers_fitted_on_training_windows_only(labelled_dataset):
    dm = _datamodule(labelled_dataset, 200)
    assert not hasattr(dm, "input_scaler")  # the data serve windows; scaling is the decoder's
    ridge = _decoder("ridge", dm).fit(dm.train, dm.val)
    flat = dm.train.inputs.reshape(-1, 6).astype(np.float64)
    np.testing.assert_allclose(ridge.input_scaler.mean, flat.mean(0), rtol=1e-6)
    np.testing.assert_allclose(ridge.output_scaler.std, dm.train.targets.std(0), rtol=1e-5)
    assert not np.allclose(ridge.input_scaler.mean, dm.test.inputs.reshape(-1, 6).mean(0), rtol=1e-3)
    # fitting on the DataModule is fitting on its training windows
    via_dm = _decoder("ridge", dm).fit(dm)
    np.testing.assert_array_equal(via_dm.predict(dm.test), ridge.predict(dm.test.inputs))
    # the training input statistics, documented for an out-of-distribution guard — also unscaled
    raw = _decoder("ridge", dm, scale_inputs=False).fit(dm)
    assert raw.input_scaler.mean.tolist() == [0.0] * 6
    stats = raw.input_statistics
    assert list(stats.index) == list(dm.inputs) and list(stats.columns) == ["mean", "std"]
    np.testing.assert_allclose(stats["mean"], flat.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats["std"], flat.std(0), rtol=1e-5)


def test_fine_tuning_keeps_the_stored_scalers(fitted, tmp_path):
    base, dm = fitted["mlp"]
    tuned = Decoder.load(base.save(tmp_path / "mlp"))
    other = dm.test.subset(np.arange(200))  # data with other statistics
    tuned.fit(other, warm_start=True)
    np.testing.assert_array_equal(tuned.input_scaler.mean, base.input_scaler.mean)
    np.testing.assert_array_equal(tuned.output_scaler.std, base.output_scaler.std)
    assert not np.array_equal(tuned.predict(dm.test), base.predict(dm.test))  # it trained
    ridge, ridge_dm = fitted["ridge"]
    with pytest.raises(HhiError, match="fine-tuning needs a trained neural decoder"):
        ridge.fit(ridge_dm.test, warm_start=True)
    with pytest.raises(HhiError, match="fine-tuning needs a fitted decoder"):
        _decoder("mlp", dm).fit(other, warm_start=True)


@pytest.mark.parametrize("name", MODELS)
def test_saved_without_pickles_and_reloaded_exactly(fitted, tmp_path, name):
    decoder, dm = fitted[name]
    path = decoder.save(tmp_path / name)
    files = {p.name for p in path.iterdir()}
    assert files == {"decoder.json", "weights.pt" if decoder.kind == "neural" else "estimator.npz"}
    meta = json.loads((path / "decoder.json").read_text())
    assert meta["format_version"] == 2 and meta["kind"] == decoder.kind
    assert meta["delay_ms"] == DELAY_MS and meta["delay_samples"] == 3
    loaded = Decoder.load(path)
    assert type(loaded) is type(decoder) and (loaded.delay, loaded.history) == (decoder.delay, decoder.history)
    np.testing.assert_array_equal(loaded.predict(dm.test), decoder.predict(dm.test))
    np.testing.assert_array_equal(loaded.input_statistics.to_numpy(), decoder.input_statistics.to_numpy())


def test_format_1_still_loads(fitted, tmp_path):
    decoder, dm = fitted["lagged_mlp"]
    path = decoder.save(tmp_path / "v1")
    # as format 1 wrote it: the LightningModule's weights, no kind, no input statistics
    meta = json.loads((path / "decoder.json").read_text())
    meta = {k: v for k, v in meta.items() if k not in ("kind", "input_statistics")} | {"format_version": 1}
    (path / "decoder.json").write_text(json.dumps(meta))
    state = torch.load(path / "weights.pt", weights_only=True)
    torch.save({f"net.{k}": v for k, v in state.items()}, path / "weights.pt")
    loaded = Decoder.load(path)
    np.testing.assert_array_equal(loaded.predict(dm.test), decoder.predict(dm.test))


@pytest.mark.parametrize("name", MODELS)
def test_stream_gives_exactly_the_outputs_of_predict_frame(fitted, name):
    decoder, dm = fitted[name]
    stream = decoder.stream()
    assert (stream.delay, stream.history) == (decoder.delay, decoder.history) == (3, 1 + MODELS[name] // 10)
    assert stream.inputs == decoder.inputs and stream.outputs == ("v", "omega") and stream.sample_rate_hz == 100.0
    frame = dm.frame
    trials = list(frame.groupby(["block", "trial"], sort=False).groups.values())[:2]
    for rows in trials:  # a second trial after reset(): windows never cross trials
        trial = frame.loc[rows].reset_index(drop=True).iloc[:400]
        expected = decoder.predict_frame(trial).to_numpy()
        stream.reset()
        pushed = np.stack([stream.push(sample) for sample in trial[list(decoder.inputs)].to_numpy()])
        first = decoder.delay + decoder.history - 1
        assert np.isnan(pushed[:first]).all() and not np.isnan(pushed[first:]).any()
        np.testing.assert_array_equal(pushed, expected)


def test_stream_exposes_training_statistics_and_refuses_a_wrong_sample(fitted):
    decoder, _ = fitted["gru"]
    stream = decoder.stream()
    np.testing.assert_array_equal(stream.input_mean, decoder.input_statistics["mean"].to_numpy())
    np.testing.assert_array_equal(stream.input_std, decoder.input_statistics["std"].to_numpy())
    with pytest.raises(HhiError, match=r"stream.push: a wrench sample of shape \(3,\), expected \(6,\)"):
        stream.push(np.zeros(3))
    assert not stream.ready
    with pytest.raises(HhiError, match="not fitted"):
        NeuralDecoder(_model("mlp"), ["Fx"], ["v"], 0, 0, 100.0).stream()


@pytest.mark.parametrize("name", ["mlp", "lagged_mlp", "tcn", "gru"])
def test_the_frozen_inference_network_computes_what_the_network_does(fitted, name):
    decoder, dm = fitted[name]
    x = decoder.scaled(dm.test)[0][:64].astype(np.float64)
    with torch.no_grad():
        eager = copy.deepcopy(decoder.net).double()(torch.from_numpy(x)).numpy()
    assert isinstance(decoder.inference_network(), torch.jit.ScriptModule)  # traced, not the eager fallback
    np.testing.assert_allclose(decoder._predict(x), eager, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["mlp", "tcn"])
def test_a_decoder_that_has_predicted_pickles_to_a_worker_and_predicts_the_same(fitted, name):
    """The study sends decoders to its workers (Q3's playback): the frozen TorchScript network
    cannot be pickled, so it is left behind and the copy freezes its own."""
    import pickle

    decoder, dm = fitted[name]
    expected = decoder.predict(dm.test)  # freezes the inference network
    assert decoder._frozen is not None
    copy_ = pickle.loads(pickle.dumps(decoder))
    assert copy_._frozen is None and decoder._frozen is not None  # the original keeps its own
    np.testing.assert_allclose(copy_.predict(dm.test), expected, rtol=1e-12, atol=1e-12)
