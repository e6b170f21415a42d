r"""Q2's follower dead time without a response family: the onset of a regularised impulse response.

**Model.** For each output y — the follower's walking speed u and turn rate r
(:func:`~hhi_ml.study.follower_signals.body_motion`) — a causal, linear(ised) multi-input FIR
response from the wrench in the follower's frame (:func:`~hhi_ml.study.follower_signals.follower_wrench`):
the forward force drives the speed; the lateral force, the yaw torque Ty and the forward force
(which the grip's lever puts into the measured Ty) drive the turn rate (``drives``),

    y(t) = Σ_j Σ_{i<L} g_ji x_j(t − d − i Δ) + v(t),

zero before the onset d (the dead time) and free for L taps after it (``taps_s``, 1.6 s: a slow
follower's tail left outside the window biases the onset late). The taps have a TC
("tuned/correlated", stable-spline) Gaussian prior, cov(g_ji, g_ji') = c λ^max(i,i') (each input
scaled to unit variance, one c and λ per output): smooth, decaying, starting at the onset — any
stable response, not a first-order lag, a dead band or a gait law. For a candidate d the taps
integrate out: y ~ N(0, σ²(I + γ Φ_d K Φ_dᵀ)), γ = c/σ², whose marginal likelihood needs only
ΦᵀΦ, Φᵀy and yᵀy (the matrix determinant lemma, one eigendecomposition of PᵀΦᵀΦP, K = PPᵀ, per
λ: every γ and d then costs a projection). σ² is profiled out, λ (a grid) and γ (a log grid) are
maximised per d. Candidates step by the recording's sample (sub-tap onsets: the cross spectra
turned by the fraction of a tap, the signals being band-limited) from ``min_delay_ms`` to
``max_delay_ms``.

**Sufficient statistics.** Each trial is low-passed (zero-phase, below the fit's Nyquist) and
decimated to ``rate_hz_fit``, its channels' ends brought to zero (a line through their start and end
levels: the sensor's bias and a standing pull would otherwise jump at the trial's zero-padded
edges), and its auto and cross spectra kept. A set of trials (the data, or a bootstrap draw) sums
them with its weights; the prefilters are real weights on the summed spectra, the same on input
and output, which leaves the impulse response as it is; an inverse FFT gives the covariance
sequences within trials (no shift crosses a trial), hence the block-Toeplitz ΦᵀΦ and the Φᵀy and
yᵀy of every onset (the correlation method: a trial's edge rows are those of its zero-padded record).

**Closed loop.** The follower's own motion moves its hand and so the force at once, so output
noise correlated over time (the step's surge in the speed at the step frequency f_s, a pelvis's
yaw at f_s/2 in the heading) is explained by the force at whatever lag matches its phase. Two
general filters, neither the simulator's law: a comb of zero-phase band-stops at f_s/2, f_s and
2 f_s (``notch_width`` relative), f_s the peak of the speeds' pooled spectrum in 1.4–2.6 Hz; and a
whitening filter A(q), an AR(``noise_order``) model of the residuals of a first fit (Yule–Walker
on their spectrum), which makes the fit a prediction-error one. What the zero-phase filters smear
of the instantaneous feedback still makes the profile fall towards the shortest onsets, so the
onset is the deepest *interior* minimum of −2 log L (a response's onset has worse fits on both
sides), refined by a parabola; an output whose profile has none is left out of the joint, which
sums the others' −2 log L (one dead time for both).

**Assumptions.** Causality, with a dead time of at least ``min_delay_ms`` (a loop without one is
not identifiable from closed-loop data); a response linear(ised) about the walk, stable within L
taps, starting at the onset; one dead time for speed and turning, constant over the participant's
trials (a varying one gives its typical value); noise independent of the wrench's past once
whitened; the step's surge and stride in narrow bands about one step frequency per participant.
A response that rises from zero (second order) is found late by 10–30 ms: the prior's largest
taps come first, so its onset is where the response has grown, not where it starts.

**Uncertainty.** A bootstrap over units (``units``: a label per trial, e.g. its block, whose trials
are drawn together; None: every trial its own unit). Every draw refits everything fitted from the
data — step frequency and notch, whitening, λ, γ and the onset — from its weighted spectra; the
interval is the draws' 2.5–97.5 %. It is the sampling uncertainty only: the late bias above is
not in it.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft
from scipy.linalg import solve_toeplitz

from hhi_ml.errors import HhiError
from hhi_ml.study.dead_time import OUTPUTS, _argmin_refined, _unit_members, source_of, trials_from_frame
from hhi_ml.study.follower_signals import lowpass

#: follower_wrench columns driving each output: the forward force the speed; the lateral force and yaw
#: torque Ty the turn rate, and the forward force too (the grip's lever puts it into the measured Ty)
DRIVES = ((0,), (0, 1, 4))
N_IN = 6  # follower_wrench's columns, then the two outputs
STEP_BAND_HZ = (1.4, 2.6)  # where the speeds' spectrum is searched for the step frequency
HARMONICS = (0.5, 1.0, 2.0)  # the stride, the step and its first harmonic
LAMBDAS = (0.6, 0.75, 0.85, 0.9, 0.94, 0.97)  # TC decay per tap
LOG_GAMMA = np.linspace(-6.0, 6.0, 49) * np.log(10.0)  # γ = c/σ², unit-variance inputs


@lru_cache(maxsize=64)
def _tc_root(lam: float, taps: int, inputs: int) -> np.ndarray:
    """P with P Pᵀ = K, K_ij = λ^max(i,j) (the TC kernel of unit scale), one block per input."""
    i = np.arange(taps)
    return np.kron(np.eye(inputs), np.linalg.cholesky(lam ** np.maximum.outer(i, i)))


def _prepare(inputs, outputs, rate_hz: float, rate_hz_fit: float, edge_s: float = 0.25):
    """Per trial the decimated channels [the six inputs, speed, turn rate], ends brought to zero."""
    q = max(int(round(rate_hz / rate_hz_fit)), 1)
    rows = []
    for x, y in zip(inputs, outputs):
        x = np.asarray(x, float)
        z = np.column_stack([x, np.zeros((len(x), N_IN - x.shape[1])), np.asarray(y, float)])
        if q > 1:  # anti-alias: a zero-phase low-pass below the fit's Nyquist
            z = lowpass(z, 0.4 * rate_hz / q, rate_hz)[::q]
        k = max(int(edge_s * rate_hz / q), 1)
        start, end = z[:k].mean(0), z[-k:].mean(0)
        ramp = np.linspace(0.0, 1.0, len(z))[:, None]
        rows.append(z - start - ramp * (end - start))
    return rows, rate_hz / q, q


def trial_spectra(trials: list[np.ndarray], max_lag: int) -> tuple[np.ndarray, int]:
    """Cross spectra S_k[f, a, b] = Z_a(f) conj(Z_b(f)) per trial, zero-padded so that no lag up to
    ``max_lag`` wraps round (a shift never crosses the trial), and the FFT length."""
    nfft = next_fast_len(max(len(z) for z in trials) + max_lag + 1)
    spectra = []
    for z in trials:
        Z = rfft(z, nfft, axis=0)
        spectra.append(Z[:, :, None] * Z[:, None, :].conj())
    return np.stack(spectra), nfft


def covariances(S: np.ndarray, nfft: int, shift: float = 0.0) -> np.ndarray:
    """r_ab(τ) = Σ_t a(t) b(t − τ − shift) for τ = 0…nfft−1 (negative lags at the end) from summed
    cross spectra (f, a, b); a fractional ``shift`` turns the spectrum (the signals are band-limited)."""
    if shift:
        S = S * np.exp(2j * np.pi * np.arange(S.shape[0]) / nfft * shift)[:, None, None]
    return irfft(S, nfft, axis=0)


def gram(r: np.ndarray, inputs, output: int, taps: int, onsets: np.ndarray):
    """ΦᵀΦ (p, p) and Φᵀy (p, onsets) of the lagged regressors x_j(t − d − i) from covariance sequences."""
    lag = np.subtract.outer(np.arange(taps), np.arange(taps))  # i − i'
    G = np.block([[r[(-lag) % len(r), a, b] for b in inputs] for a in inputs])
    c = np.concatenate([r[np.add.outer(np.arange(taps), onsets), output, a] for a in inputs])
    return G, c


def neg2_log_likelihood(G, c, yy: float, N: float, lams=LAMBDAS, log_gamma=LOG_GAMMA, inputs: int = 1):
    """−2 log p(y | d, λ, γ) + const, σ² profiled out, per (λ, γ, onset), from the Gram G (p, p),
    Φᵀy per onset c (p, D), yᵀy and the row count N: with K = P Pᵀ and PᵀGP = U diag(e) Uᵀ,
    log det(I + γΦKΦᵀ) = Σ log(1 + γe) and yᵀ(I + γΦKΦᵀ)⁻¹y = yᵀy − Σ γβ²/(1 + γe), β = UᵀPᵀc."""
    taps = G.shape[0] // inputs
    gam = np.exp(np.asarray(log_gamma))[:, None, None]
    out = np.empty((len(lams), gam.shape[0], c.shape[1]))
    for k, lam in enumerate(lams):
        P = _tc_root(float(lam), taps, inputs)
        e, U = np.linalg.eigh(P.T @ G @ P)
        e = np.maximum(e, 0.0)[None, :, None]
        beta2 = ((U.T @ (P.T @ c)) ** 2)[None]
        quad = yy - np.sum(gam * beta2 / (1 + gam * e), axis=1)
        out[k] = N * np.log(np.maximum(quad, 1e-12 * yy) / N) + np.sum(np.log1p(gam * e), axis=1)
    return out


def taps_at(G, c, lam: float, log_gamma: float, inputs: int = 1) -> np.ndarray:
    """The posterior mean of the taps (p,) at one onset (c (p,)) and hyperparameters."""
    P = _tc_root(float(lam), G.shape[0] // inputs, inputs)
    g = np.exp(log_gamma)
    return g * P @ np.linalg.solve(np.eye(len(G)) + g * P.T @ G @ P, P.T @ c)


def step_frequency(power: np.ndarray, f: np.ndarray) -> float:
    """The peak of the speeds' pooled spectrum ``power`` (at ``f``) in STEP_BAND_HZ, by a parabola
    through its top bins (smoothed over ±1 bin)."""
    band = np.flatnonzero((f >= STEP_BAND_HZ[0]) & (f <= STEP_BAND_HZ[1]))
    p = np.convolve(power, np.ones(3) / 3, mode="same")[band]
    i = int(np.argmax(p))
    if 0 < i < len(p) - 1 and p[i - 1] - 2 * p[i] + p[i + 1] < 0:
        return float(f[band[i]] + 0.5 * (p[i - 1] - p[i + 1]) / (p[i - 1] - 2 * p[i] + p[i + 1]) * (f[1] - f[0]))
    return float(f[band[i]])


def notch_comb(f: np.ndarray, step_hz: float, width: float) -> np.ndarray:
    """Zero-phase band-stops at the stride, step and its harmonic: Π(1 − exp(−½((f − h f_s)/(width h f_s))²))."""
    w = np.ones_like(f)
    for h in HARMONICS:
        w *= 1 - np.exp(-0.5 * ((f - h * step_hz) / (width * h * step_hz)) ** 2)
    return w


def band_weight(f: np.ndarray, highpass_hz: float | None, lowpass_hz: float | None) -> np.ndarray:
    """A zero-phase second-order Butterworth band's power gain (its filtfilt's gain)."""
    w = np.ones_like(f)
    if highpass_hz:
        w *= (f / highpass_hz) ** 4 / (1 + (f / highpass_hz) ** 4)
    if lowpass_hz:
        w *= 1 / (1 + (f / lowpass_hz) ** 4)
    return w


def whitener(r_ee: np.ndarray, order: int) -> np.ndarray:
    """A(q) = 1 − Σ a_k q⁻ᵏ of an AR(order) fit (Yule–Walker) to the autocovariance r_ee (lags 0…)."""
    if order == 0 or r_ee[0] <= 0:
        return np.array([1.0])
    return np.concatenate([[1.0], -solve_toeplitz(r_ee[:order], r_ee[1:order + 1])])


class _Fit:
    """The model's fixed parts (trials' spectra, taps, the onset grid) and one weighting's fit."""

    def __init__(self, S_trials, nfft, n_rows, rate_fit, sub, taps, max_onset, opts):
        self.S, self.nfft, self.n, self.rate, self.sub = S_trials, nfft, n_rows, rate_fit, sub
        self.taps, self.o = taps, opts
        self.f = np.arange(S_trials.shape[1]) * rate_fit / nfft
        self.base = band_weight(self.f, opts["highpass_hz"], opts["lowpass_hz"])
        # fine onsets, in taps: whole taps d and the sub-tap shifts s / sub
        self.whole = np.arange(max_onset + 1)
        self.fine = (self.whole[:, None] + np.arange(sub) / sub).reshape(-1)

    def output(self, S, weight, o: int):
        """−2 log L per fine onset (λ, γ maximised) for output ``o`` under the spectral ``weight``,
        and the best (onset, λ, γ) with what the taps need."""
        ins, out = list(self.o["drives"][o]), N_IN + o
        r = covariances(S * weight[:, None, None], self.nfft)
        scale = np.sqrt(np.maximum([r[0, a, a] for a in ins], 1e-300) / self.rows)
        G, _ = gram(r, ins, out, self.taps, self.whole)
        c = np.stack([gram(covariances(S * weight[:, None, None], self.nfft, s / self.sub) if s else r,
                           ins, out, self.taps, self.whole)[1] for s in range(self.sub)], axis=2)
        c = c.reshape(len(c), -1)  # (p, fine onsets), onset-major
        unit = np.repeat(1 / scale, self.taps)
        G, c = G * np.outer(unit, unit), c * unit[:, None]
        cost = neg2_log_likelihood(G, c, r[0, out, out], self.rows, self.o["lambdas"], LOG_GAMMA, len(ins))
        flat = cost.reshape(-1, cost.shape[-1])
        k = np.argmin(flat, axis=0)
        prof = flat[k, np.arange(flat.shape[1])]
        j = int(np.argmin(prof))
        li, gi = divmod(int(k[j]), len(LOG_GAMMA))
        g = taps_at(G, c[:, j], self.o["lambdas"][li], LOG_GAMMA[gi], len(ins)) * unit
        return prof, {"onset": float(self.fine[j]), "lambda": float(self.o["lambdas"][li]),
                      "log10_gamma": float(LOG_GAMMA[gi] / np.log(10)), "taps": g}

    def residual_whitener(self, S, weight, o: int, best: dict) -> np.ndarray:
        """A(q) from the residual spectrum of the best fit so far: S_ee = S_yy − 2 Re(H S_xy) + H S_xx Hᴴ."""
        ins, out = list(self.o["drives"][o]), N_IN + o
        w = 2 * np.pi * np.arange(len(self.f)) / self.nfft
        lags = best["onset"] + np.arange(self.taps)
        H = np.exp(-1j * np.outer(w, lags)) @ best["taps"].reshape(len(ins), self.taps).T  # (f, inputs)
        Sxy, Sxx = S[:, ins, out], S[:, ins][:, :, ins]
        See = S[:, out, out].real - 2 * np.real(np.sum(H * Sxy, axis=1)) \
            + np.real(np.einsum("fa,fab,fb->f", H, Sxx, H.conj()))
        return whitener(irfft(See * weight, self.nfft), self.o["noise_order"])

    def fit(self, w: np.ndarray) -> dict:
        """Everything fitted from one weighting of the trials (the data, or a draw): step frequency
        and notch, whitening, hyperparameters and onset per output; −2 log L over the fine onsets."""
        S = np.tensordot(w, self.S, axes=(0, 0))
        self.rows = float(w @ self.n)
        weight, step_hz = self.base, None
        if self.o["notch"]:
            step_hz = step_frequency(S[:, N_IN, N_IN].real * weight, self.f)
            weight = weight * notch_comb(self.f, step_hz, self.o["notch_width"])
        profiles, best = [], []
        for o in range(len(OUTPUTS)):
            prof, b = self.output(S, weight, o)
            if self.o["noise_order"]:
                A = self.residual_whitener(S, weight, o, b)
                prof, b = self.output(S, weight * np.abs(rfft(A, self.nfft)) ** 2, o)
            profiles.append(prof)
            best.append(b)
        return {"profiles": profiles, "step_hz": step_hz, "best": best}


#: the options of :func:`fit_kernel_dead_time` (measured on simulated cohorts, issue 22)
DEFAULTS = {
    "rate_hz_fit": 50.0,  # Hz: decimated to; 25 Hz was half the cost and ~2× the error (its anti-alias smears more)
    "taps_s": 1.6,  # s: the response's window after the onset (0.6–0.8 s left a slow tail out: onsets 30–50 ms late)
    "highpass_hz": 0.1,  # Hz: below it the walk's start and stop through the dead band, not the response
    "lowpass_hz": None,  # Hz: none beyond the anti-alias (a narrower band colours the noise the whitening must undo)
    "notch": True,  # the band-stop comb at the stride, step and its harmonic
    "notch_width": 0.08,  # each band-stop's standard deviation over its centre (0.15, 0.25 measured no better)
    "noise_order": 8,  # the whitening AR's order (at 50 Hz: 160 ms of memory); 0 doubled the error
    "lambdas": LAMBDAS,
    "drives": DRIVES,
    "min_delay_ms": 20.0,  # ms: the shortest onset considered (module docstring, "Assumptions")
}


def fit_kernel_dead_time(inputs: list[np.ndarray], outputs: list[np.ndarray], rate_hz: float, *,
                         units=None, max_delay_ms: float = 300.0, n_boot: int = 200, seed: int = 0,
                         **options) -> dict:
    """Dead time [ms] from per-trial inputs (n_k, 6) (:func:`follower_wrench`) to outputs (n_k, 2)
    (:func:`body_motion`), with a bootstrap interval over ``units`` (module docstring)."""
    unknown = set(options) - set(DEFAULTS)
    if unknown:
        raise HhiError(f"kernel dead time: unknown option {', '.join(sorted(unknown))}; expected {', '.join(DEFAULTS)}")
    o = {**DEFAULTS, **options}
    sub = max(int(round(rate_hz / o["rate_hz_fit"])), 1)
    rate_fit = rate_hz / sub
    taps = int(round(o["taps_s"] * rate_fit))
    max_onset = int(np.ceil(max_delay_ms / 1000.0 * rate_fit))
    need = (max_onset + taps + 10) * sub
    keep = [k for k, x in enumerate(inputs) if len(x) > need]
    if len(keep) < 2:
        raise HhiError(f"kernel dead time: {len(keep)} trial(s) longer than {need} samples; expected at least 2")
    if any(not (np.isfinite(inputs[k]).all() and np.isfinite(outputs[k]).all()) for k in keep):
        raise HhiError("kernel dead time: inputs or outputs have NaN/inf values; expected finite numbers")
    trials, _, _ = _prepare([inputs[k] for k in keep], [outputs[k] for k in keep], rate_hz, rate_fit)
    member = _unit_members(units, inputs, need)
    member = np.arange(len(keep)) if member is None else member
    n_units = int(member.max()) + 1
    S, nfft = trial_spectra(trials, max_onset + taps + 1)
    model = _Fit(S, nfft, np.array([len(z) for z in trials], float), rate_fit, sub, taps, max_onset, o)
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(n_units, np.full(n_units, 1.0 / n_units), n_boot)
    weights = np.vstack([np.ones(len(trials)), counts[:, member]])  # row 0: the data; a unit's trials together
    step_ms = 1000.0 / (rate_fit * sub)
    first, last = int(np.ceil(o["min_delay_ms"] / step_ms - 1e-9)), int(np.floor(max_delay_ms / step_ms + 1e-9))
    joint, by_output, steps, used = [], {k: [] for k in OUTPUTS}, [], []
    for w in weights:
        fit = model.fit(w)
        steps.append(fit["step_hz"])
        # an output whose profile has no interior minimum (it falls to the shortest onsets: the feedback,
        # or a motion of its own like a pelvis's yaw, not the response) says nothing of the onset
        usable = [p for p in fit["profiles"] if _interior_minima(p[first:last + 1]).size] or fit["profiles"]
        used.append(len(usable))
        joint.append(_onset_ms(sum(usable), first, last, step_ms))
        for name, p in zip(OUTPUTS, fit["profiles"]):
            by_output[name].append(_onset_ms(p, first, last, step_ms))
    joint = np.array(joint)

    def interval(v):
        return [float(np.percentile(v[1:], 2.5)), float(np.percentile(v[1:], 97.5))] if n_boot else None

    return {
        "dead_time_ms": float(joint[0]), "interval": interval(joint),
        "by_output": {k: float(v[0]) for k, v in by_output.items()},
        "by_output_interval": {k: interval(np.array(v)) for k, v in by_output.items()},
        "n_trials": len(trials), "n_units": n_units, "unit": "trial" if units is None else "block",
        "n_boot": int(n_boot), "method": "kernel", "at_limit": bool(joint[0] <= first * step_ms or joint[0] >= last * step_ms),
        "step_hz": steps[0], "taps": taps, "rate_hz_fit": rate_fit, "outputs_used": used[0],
    }


def _interior_minima(j: np.ndarray) -> np.ndarray:
    """Indices of the interior local minima of a profile."""
    return np.flatnonzero((j[1:-1] < j[:-2]) & (j[1:-1] <= j[2:])) + 1


def _onset_ms(cost: np.ndarray, first: int, last: int, step_ms: float) -> float:
    """The deepest interior minimum of −2 log L over the fine onsets ``first``…``last``, refined by a
    parabola, in ms; the range's end only when there is no interior minimum. In a closed loop the
    follower's motion moves the force at once, and what the zero-phase filters smear of that to
    small lags makes the profile fall towards the shortest onsets; a response's onset is a minimum
    with worse fits on both sides (sharply for later onsets, which miss the response's start)."""
    j = cost[first:last + 1]
    inner = _interior_minima(j)
    if not inner.size:
        return (first + _argmin_refined(j)) * step_ms
    i = int(inner[np.argmin(j[inner])])
    return (first + i - 1 + _argmin_refined(j[i - 1:i + 2])) * step_ms


def participant_kernel_dead_time(frame, rate_hz: float, source: str | None = None, units=None, **options) -> dict:
    """:func:`fit_kernel_dead_time` on one participant's canonical frame; ``source`` defaults to
    :func:`~hhi_ml.study.dead_time.source_of`, ``units`` one label per (block, trial) in frame order."""
    source = source or source_of(frame)
    inputs, outputs = trials_from_frame(frame, rate_hz, source)
    return {**fit_kernel_dead_time(inputs, outputs, rate_hz, units=units, **options), "source": source}
