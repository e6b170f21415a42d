"""The causal decoder (models/decoders/causal.py): signed low-pass admittances that cannot learn
the effect for the cause — closed forms on its own family, the sign it keeps on data of another
(where a free fit inverts it), monotone and lagging less than 90° for any data, exact streaming
and saving, and the closed loop it was made for."""

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hhi_ml.config import compose, to_primitive
from hhi_ml.dataset.schema import WRENCH
from hhi_ml.errors import HhiError
from hhi_ml.models.decoders import Decoder, build_decoder

RATE = 100.0
DT = 1.0 / RATE


def _model(**overrides) -> dict:
    model = to_primitive(compose("train", ["model=causal"]).model)
    model.update(overrides)
    return model


def _decoder(history_ms=600.0, delay_ms=0.0, **overrides):
    return build_decoder(_model(**overrides), list(WRENCH), ["v", "omega"], delay_ms, history_ms, RATE)


def _wrench(rng, n: int) -> np.ndarray:
    """(n, 6) of smooth random wrench: white noise through a 0.15 s low-pass plus some of it raw,
    so that both the slow and the fast filters have something to explain."""
    white = rng.normal(size=(n, 6))
    slow = np.zeros_like(white)
    a = np.exp(-DT / 0.15)
    for k in range(1, n):
        slow[k] = a * slow[k - 1] + (1 - a) * white[k] * 8.0
    return slow * [3, 2, 8, 0.5, 0.3, 0.2] + white * [1, 1, 2, 0.1, 0.1, 0.05] + [0, -5, 10, 0, 0, 0]


def _frame(rng, targets, trials: int = 3, n: int = 1200) -> pd.DataFrame:
    """Trials of random wrench and targets ``targets(wrench) -> (v, omega)`` computed per trial."""
    parts = []
    for trial in range(trials):
        w = _wrench(rng, n)
        v, omega = targets(w)
        part = pd.DataFrame(w, columns=list(WRENCH))
        part = part.assign(v=v, omega=omega, time=np.arange(n) * DT, block=0, trial=trial, window=True)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def _exp_filter(tau: float, history: int) -> np.ndarray:
    """Unit-gain truncated exponential taps by lag (lag 0 = the newest sample)."""
    w = np.exp(-np.arange(history) * DT / tau)
    return w / w.sum()


def _fir(x: np.ndarray, taps_by_lag: np.ndarray) -> np.ndarray:
    """y_t = Σ_j taps[j] x_{t−j} (NaN until a full window)."""
    y = np.convolve(x, taps_by_lag)[: len(x)]
    y[: len(taps_by_lag) - 1] = np.nan
    return y


def _split(frame):
    train = frame[frame.trial < frame.trial.max()].reset_index(drop=True)
    test = frame[frame.trial == frame.trial.max()].reset_index(drop=True)
    return train, test


def _fit(decoder, frame):
    frame = frame.dropna(subset=["v", "omega"]).reset_index(drop=True)
    train, test = _split(frame)
    decoder.fit(decoder.windows(train))
    return decoder, decoder.windows(test)


def _r2(y, p):
    return 1 - np.sum((y - p) ** 2) / np.sum((y - y.mean()) ** 2)


def test_data_of_its_own_family_give_back_the_gains_and_time_constants():
    """v = 0.4 + 0.03 LPF_0.05(Fz) + 0.05 LPF_0.2(Fz), ω = 0.8 LPF_0.02(Ty) + 0.02 LPF_0.1(Fx): recovered."""
    h = 61
    rng = np.random.default_rng(0)

    def targets(w):
        v = 0.4 + 0.03 * _fir(w[:, 2], _exp_filter(0.05, h)) + 0.05 * _fir(w[:, 2], _exp_filter(0.2, h))
        omega = 0.8 * _fir(w[:, 4], _exp_filter(0.02, h)) + 0.02 * _fir(w[:, 0], _exp_filter(0.1, h))
        return v, omega

    decoder, test = _fit(_decoder(alpha=0.0), _frame(rng, targets))
    params = decoder.physical_parameters()
    assert params["v"]["Fz_gain"] == pytest.approx(0.08, rel=1e-4)
    assert params["v"]["Fz_tau_s"] == pytest.approx((0.03 * 0.05 + 0.05 * 0.2) / 0.08, rel=1e-3)
    assert params["omega"]["Ty_gain"] == pytest.approx(0.8, rel=1e-4)
    assert params["omega"]["Fx_gain"] == pytest.approx(0.02, rel=1e-3)
    assert params["omega"]["Fx_tau_s"] == pytest.approx(0.1, rel=1e-3)
    pred = decoder.predict(test)
    np.testing.assert_allclose(pred, test.targets, atol=2e-5 * np.abs(test.targets).max())


def _not_its_family(w):
    """v: a delayed boxcar of Fz (no exponential); ω: the sway's effect for the cause — it runs
    against the lateral pull at once (−0.4 Fx) — plus a slow turn toward the yaw torque."""
    v = 0.5 + 0.05 * pd.Series(w[:, 2]).rolling(15).mean().shift(3).to_numpy()
    omega = -0.4 * w[:, 0] + 1.5 * _fir(w[:, 4], _exp_filter(0.05, 31))
    return v, omega


def test_on_data_of_another_family_it_keeps_the_physical_sign_where_a_free_fit_inverts_it():
    rng = np.random.default_rng(1)
    frame = _frame(rng, _not_its_family)
    causal, test = _fit(_decoder(), frame)
    free, _ = _fit(build_decoder(to_primitive(compose("train", ["model=ridge"]).model), list(WRENCH), ["v", "omega"],
                                 0.0, 600.0, RATE), frame)
    params = causal.physical_parameters()
    assert params["omega"]["Fx_gain"] == 0.0  # it cannot turn away from the pull: the path is cut, not reversed
    # the sway it may not fit stays in its error; by chance correlation with Ty over three short
    # trials it moves the Ty gain (0.96 here), never its sign
    assert params["omega"]["Ty_gain"] == pytest.approx(1.5, rel=0.5)
    # a boxcar is not a mix of low-passes: its DC gain is found (to 12 % here: the mix fits
    # its shape with a longer tail) and its shape comes near
    assert params["v"]["Fz_gain"] == pytest.approx(0.05, rel=0.15)
    assert _r2(test.targets[:, 0], causal.predict(test)[:, 0]) > 0.85
    # the same pull to the left, more of it: the free fit turns right, the causal one does not turn away
    pulled = test.inputs.copy()
    pulled[:, -1, WRENCH.index("Fx")] += 5.0
    assert np.median(free.predict(pulled)[:, 1] - free.predict(test)[:, 1]) < -1.0
    np.testing.assert_array_equal(causal.predict(pulled), causal.predict(test))


@settings(max_examples=12, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**16), gains=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6),
       lag=st.integers(0, 60), channel=st.sampled_from(list(WRENCH)), noise=st.floats(0.0, 1.0))
def test_for_any_data_it_is_monotone_in_its_drives_and_deaf_to_other_channels(seed, gains, lag, channel, noise):
    """Whatever the data say (any sign, any channel), more Fz at any lag never slows it, more Ty
    or Fx never turns it right, and Fy, Tx, Tz never move it."""
    rng = np.random.default_rng(seed)

    def targets(w):
        mix = (w - w.mean(0)) @ np.asarray(gains)
        return 0.05 * mix + noise * rng.normal(size=len(w)), 0.1 * mix[::-1] + noise * rng.normal(size=len(w))

    decoder, test = _fit(_decoder(), _frame(rng, targets, trials=2, n=500))
    base = decoder.predict(test)
    bumped = test.inputs.copy()
    bumped[:, -1 - lag, WRENCH.index(channel)] += 3.0 * np.abs(test.inputs[:, :, WRENCH.index(channel)]).std() + 1.0
    delta = decoder.predict(bumped) - base
    if channel == "Fz":
        assert (delta[:, 0] >= -1e-9).all()
        np.testing.assert_array_equal(delta[:, 1], 0.0)
    elif channel in ("Ty", "Fx"):
        np.testing.assert_array_equal(delta[:, 0], 0.0)
        assert (delta[:, 1] >= -1e-9).all()
    else:
        np.testing.assert_array_equal(delta, 0.0)
    # no anti-phase: every drive's kernel lags by less than 90° at every frequency (Re H ≥ 0)
    kernel = decoder.estimator.kernel_  # (outputs, history, channels), oldest sample first
    lags = np.arange(decoder.history)[::-1] * DT
    freqs = np.linspace(0.0, RATE / 2, 301)
    response = np.einsum("ojc,fj->ofc", kernel, np.exp(-2j * np.pi * freqs[:, None] * lags[None, :]))
    signs = np.sign(kernel.sum(axis=1))[:, None, :]  # each drive's own sign (0 where unused)
    assert (signs * response.real >= -1e-12).all()


def test_saved_as_arrays_reloaded_exactly_and_streamed_as_predict_frame(tmp_path):
    rng = np.random.default_rng(2)
    frame = _frame(rng, _not_its_family).dropna().reset_index(drop=True)
    train, test = _split(frame)
    decoder = _decoder(delay_ms=30.0).fit(_decoder(delay_ms=30.0).windows(train))
    path = decoder.save(tmp_path / "causal")
    assert {p.name for p in path.iterdir()} == {"decoder.json", "estimator.npz"}
    assert json.loads((path / "decoder.json").read_text())["kind"] == "causal"
    loaded = Decoder.load(path)
    expected = decoder.predict_frame(test)
    np.testing.assert_array_equal(loaded.predict_frame(test).to_numpy(), expected.to_numpy())
    stream = loaded.stream()
    pushed = np.stack([stream.push(sample) for sample in test[list(WRENCH)].to_numpy()])
    assert np.isnan(pushed[: decoder.delay + decoder.history - 1]).all()
    np.testing.assert_array_equal(pushed, expected.to_numpy())


@pytest.mark.parametrize("overrides, message", [
    ({"drives": {"v": {"Fz": 0.5}}}, r"model.drives.v.Fz=0.5: expected \+1 or -1"),
    ({"drives": {"v": {"Gz": 1}}}, r"model.drives.v: Gz is not among data.inputs"),
    ({"drives": {"speed": {"Fz": 1}}}, r"model.drives names none of data.outputs"),
    ({"taus_s": [0.05, 0.5]}, r"model.taus_s: 0.5 s is longer than a third of the 600 ms window"),
    ({"taus_s": [0.0]}, r"model.taus_s=\[0.0\]: expected a list of time constants > 0 s"),
])
def test_a_bad_model_config_is_one_line_naming_the_key(overrides, message):
    rng = np.random.default_rng(3)
    decoder = _decoder(**overrides)
    windows = decoder.windows(_frame(rng, _not_its_family, trials=1, n=300).dropna().reset_index(drop=True))
    with pytest.raises(HhiError, match=message):
        decoder.fit(windows)


def test_in_the_closed_loop_it_follows_the_leader_with_less_force_than_the_admittance(labelled_dataset):
    """Trained on the tiny cohort's P01 (whole trials, its default), behind P01's leader on the
    kinematic robot: every trial completed, with less arm force than the fitted admittance."""
    from hhi_ml.dataset.io import read_manifest
    from hhi_ml.models.datamodule import TwistDataModule
    from hhi_ml.playback import session

    model = _model()
    dm = TwistDataModule(str(labelled_dataset), "P01", history_ms=model["history_ms"], window=model["window"])
    dm.setup()
    decoder = build_decoder(model, dm.inputs, dm.outputs, dm.delay_ms, dm.history_ms, dm.sample_rate_hz).fit(dm)
    truth = read_manifest(labelled_dataset).participants["P01"]["truth"]
    setup = session.Setup(rate_hz=dm.sample_rate_hz)
    admittance_cfg = to_primitive(compose("playback", ["model_uri=x", "data.participant=P01"]))["admittance"]
    admittance, _ = session.fit_admittance(labelled_dataset, "P01", {"kind": "trial"}, admittance_cfg["model"],
                                           admittance_cfg, setup)
    keys = session.trial_keys(dm.frame)
    trials = [keys[i] for i in sorted(set(int(t) for t in dm.test.trial))]
    out = session.closed_loop({"causal": session.decoder_follower(decoder), "admittance": admittance},
                              {"paths": truth, "leader": truth, "grip": truth}, trials, setup, human=False)
    causal, adm = (session.summarize(out["rows"][k]) for k in ("causal", "admittance"))
    assert causal["completed_fraction"] == 1.0
    assert causal["rms_force_n"] < adm["rms_force_n"]
