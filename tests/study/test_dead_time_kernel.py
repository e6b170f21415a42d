"""The kernel dead time (study/dead_time_kernel.py): its closed forms against direct computations,
open-loop responses of families other than first order (made by scipy), the bootstrap's units."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter, lfilter_zi

from hhi_ml.errors import HhiError
from hhi_ml.study import dead_time_kernel as K

RATE = 100.0


def _lagged(z: np.ndarray, a: int, lag: int, rows: int) -> np.ndarray:
    """Column a of z delayed by ``lag`` samples, zero before the trial and after it (``rows`` long)."""
    out = np.zeros(rows)
    out[lag:lag + len(z)] = z[:max(rows - lag, 0), a]
    return out


def test_the_covariance_gram_equals_the_lagged_regressors():
    """ΦᵀΦ and Φᵀy from summed per-trial spectra equal those of the zero-padded lagged regressors,
    trial by trial (no shift crosses a trial), at whole and fractional (spectrally shifted) onsets."""
    rng = np.random.default_rng(0)
    taps, onsets, ins, out = 5, 4, [0, 2], 3
    trials = [rng.normal(size=(60 - 7 * k, 5)) for k in range(3)]
    S, nfft = K.trial_spectra(trials, onsets + taps + 1)
    r = K.covariances(S.sum(0), nfft)
    G, c = K.gram(r, ins, out, taps, np.arange(onsets + 1))
    G_direct, c_direct = 0.0, np.zeros_like(c)
    for z in trials:
        rows = len(z) + taps + onsets + 2
        y = _lagged(z, out, 0, rows)
        phi = np.column_stack([_lagged(z, a, i, rows) for a in ins for i in range(taps)])
        G_direct = G_direct + phi.T @ phi
        for d in range(onsets + 1):
            c_direct[:, d] += np.column_stack([_lagged(z, a, d + i, rows) for a in ins for i in range(taps)]).T @ y
    np.testing.assert_allclose(G, G_direct, atol=1e-10)
    np.testing.assert_allclose(c, c_direct, atol=1e-10)
    shifted = K.gram(K.covariances(S.sum(0), nfft, shift=1.0), ins, out, taps, np.arange(onsets))[1]
    np.testing.assert_allclose(shifted, c[:, 1:], atol=1e-10)  # a whole-sample turn is the next onset


def test_the_marginal_likelihood_is_the_dense_gaussian_one():
    """N log(yᵀΣ⁻¹y / N) + log det Σ, Σ = I + γΦKΦᵀ with the TC kernel per input, computed densely."""
    rng = np.random.default_rng(1)
    n, taps, inputs = 80, 6, 2
    phi = rng.normal(size=(n, taps * inputs))
    y = phi @ rng.normal(size=taps * inputs) * 0.3 + rng.normal(size=n)
    G, c = phi.T @ phi, (phi.T @ y)[:, None]
    lams, log_gamma = (0.6, 0.9), np.log([0.01, 1.0, 30.0])
    fast = K.neg2_log_likelihood(G, c, float(y @ y), float(n), lams, log_gamma, inputs)
    i = np.arange(taps)
    for k, lam in enumerate(lams):
        kern = np.kron(np.eye(inputs), lam ** np.maximum.outer(i, i))
        for g, lg in enumerate(log_gamma):
            sigma = np.eye(n) + np.exp(lg) * phi @ kern @ phi.T
            dense = n * np.log(y @ np.linalg.solve(sigma, y) / n) + np.linalg.slogdet(sigma)[1]
            assert fast[k, g, 0] == pytest.approx(dense, rel=1e-9)
        mean = K.taps_at(G, c[:, 0], lam, log_gamma[1], inputs)
        np.testing.assert_allclose(mean, kern @ phi.T @ np.linalg.solve(np.eye(n) + phi @ kern @ phi.T, y), atol=1e-9)


def _response(x: np.ndarray, num, den) -> np.ndarray:
    """A continuous response num/den by scipy (first-order hold), from rest at x[0]."""
    b, a, _ = cont2discrete((num, den), 1 / RATE, method="foh")
    b = np.ravel(b)
    return lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])[0]


def _open_loop(tau_ms: float, speed, turn, trials: int = 8, seed: int = 0, n: int = 1100):
    """Inputs (n, 6) a broadband wrench; outputs the speed and turn rate, ``speed`` and ``turn``
    responses τ after it (of the forward force; of the lateral force and yaw torque), plus noise."""
    rng = np.random.default_rng(seed)
    d = int(round(tau_ms * RATE / 1000))
    X, Y = [], []
    for _ in range(trials):
        w = lfilter([0.2], [1, -0.8], rng.normal(size=(n + d, 6)), axis=0) * np.array([3, 5, 1, 0.1, 0.3, 0.1])
        early, w = w[:n], w[d:]  # the wrench τ before each sample
        u = _response(0.1 * early[:, 0], *speed) + 0.01 * rng.normal(size=n)
        r = _response(0.08 * early[:, 1] + 0.6 * early[:, 4], *turn) + 0.02 * rng.normal(size=n)
        X.append(w)
        Y.append(np.column_stack([u, r]))
    return X, Y


SECOND_ORDER = ([100.0], [1.0, 10.0, 100.0])  # ω_n 10 rad/s, ζ 0.5: overshoots by 16 %
SLOW_SECOND_ORDER = ([36.0], [1.0, 6.0, 36.0])  # ω_n 6 rad/s, ζ 0.5


@pytest.mark.parametrize("tau_ms", [50.0, 120.0])
def test_an_open_loop_second_order_response_gives_its_onset(tau_ms):
    """A second-order response rises from zero at its onset (no jump, unlike a first-order lag): the
    kernel's onset comes out 10–20 ms late on it (measured: +16 ms at both delays), within 20 ms."""
    X, Y = _open_loop(tau_ms, SECOND_ORDER, SLOW_SECOND_ORDER)
    est = K.fit_kernel_dead_time(X, Y, RATE, n_boot=0)
    assert est["method"] == "kernel" and est["interval"] is None and est["n_trials"] == 8
    assert abs(est["dead_time_ms"] - tau_ms) <= 20.0, est
    assert not est["at_limit"]


def test_block_units_keep_a_block_s_trials_together(monkeypatch):
    """Every draw weights a block's trials alike; the draws refit (one fit per draw and the data's)."""
    seen = []
    real = K._Fit.fit

    def spy(self, w):
        seen.append(np.array(w))
        return real(self, w)

    monkeypatch.setattr(K._Fit, "fit", spy)
    X, Y = _open_loop(80.0, SECOND_ORDER, SECOND_ORDER, trials=6, n=500)
    est = K.fit_kernel_dead_time(X, Y, RATE, units=["a", "a", "b", "b", "c", "c"], n_boot=8, rate_hz_fit=25.0, taps_s=0.8)
    assert est["unit"] == "block" and est["n_units"] == 3 and len(seen) == 9
    np.testing.assert_array_equal(seen[0], 1.0)
    draws = np.array(seen[1:]).reshape(8, 3, 2)
    assert (draws[:, :, 0] == draws[:, :, 1]).all() and (draws.sum(axis=(1, 2)) == 6).all()
    assert (draws[:, :, 0] != 1).any()  # resampled, not the data again
    lo, hi = est["interval"]
    assert lo <= est["dead_time_ms"] <= hi


def test_bad_inputs_are_one_line_errors():
    X, Y = _open_loop(80.0, SECOND_ORDER, SECOND_ORDER, trials=3)
    with pytest.raises(HhiError, match="dead time: 2 unit labels for 3 trials; expected one per trial"):
        K.fit_kernel_dead_time(X, Y, RATE, units=[1, 2], n_boot=0)
    with pytest.raises(HhiError, match=r"kernel dead time: 1 trial\(s\) longer than \d+ samples; expected at least 2"):
        K.fit_kernel_dead_time([X[0], X[1][:100]], [Y[0], Y[1][:100]], RATE, n_boot=0)
    X[1][5, 0] = np.nan
    with pytest.raises(HhiError, match="NaN/inf"):
        K.fit_kernel_dead_time(X, Y, RATE, n_boot=0)
    with pytest.raises(HhiError, match="unknown option taps"):
        K.fit_kernel_dead_time(X, Y, RATE, n_boot=0, taps=3)
