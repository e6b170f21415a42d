r"""Q2's follower dead time: from the wrench to the follower's own body motion, in closed loop.

**Model.** For each output y — the follower's walking speed u (along its heading) and turn
rate r = ψ̇, from the follower's body pose (a second rigid body on the trunk) — a delayed
Hammerstein response whose linear block G is of first or of second order:

    y(t) = c_k + [G Σ_j b_j h_j(x)](t − τ) + n(t),     G = 1 / (T s + 1)  or  ω² / (s² + 2ζωs + ω²)   (trial k)

x is the wrench in the follower's frame: the handle's planar force (sensor z forward, x left)
turned by the heading difference θ_H − ψ (low-passed at 1 Hz, so the heading's capture noise
does not enter input and output alike), the other channels as measured. The h_j are the driving
channel — forward force for u, lateral force for r — through hinges max(x − k, 0), min(x + k, 0)
at knots of a few newtons (a dead band, saturation and a push/pull asymmetry are sums of
hinges), and every other channel linearly (the grip's rotation and lever mix the channels; the
yaw torque steers). G is discretised for inputs linear between samples (exact for them, and no
half-sample lag as T → 0), started at rest in the steady state of the first sample. Given (τ, G)
the b_j are least squares, with an offset c_k per trial; G is profiled out — per family a coarse
grid (on every second shift: it only places the fine one), then a fine one about its best (T ±30 %
with a parabola in log T; ω ±25 % × ζ ±25 %, parabolas in log ω, then log ζ), since τ and the
block's time scale trade off along a ridge and τ needs it to a few per cent — and τ runs over
whole-sample shifts of the input within each trial (no shift crosses a trial). Per output and
shift the better family is taken, by BIC (the second order has one more parameter: ln n / n in
log σ̂²): a second-order follower's response rises from zero slope, which a first-order lag can
fit only with a later onset (by 40–100 ms on the simulator's second-order followers). ζ stays at
or below 1: two real poles are a dead time and a lag by Padé's e^(−τs) ≈ 1/(τs + 1), so an
overdamped block would take the dead time into itself (it did, by ~50 ms, on first-order
followers). The shared τ minimises Σ_outputs log σ̂²_y(τ), the profile likelihood of both
outputs, refined by a parabola between samples. Regressors are filtered by G before the shift:
an output-error fit, in which lagged (noisy) outputs never enter.

**Noise in a closed loop.** The trunk's speed carries the step's surge (~2 Hz), and the surge
moves the follower's hand and so the force at once, through the arm: a direct fit then explains
part of the surge with the force at whatever lag matches its phase, and τ is pulled there (by
tens of ms on the simulated cohort). So the surge is modelled (:mod:`~hhi_ml.study.follower_signals`:
its phase from the walk ratio, step frequency fitted) and its columns are partialled out of the
speed's fit per trial (Frisch–Waugh: out of the output *and* the regressors; out of the output
alone would leave the bias). The turn rate gets the same treatment at the stride (half the step
frequency: a pelvis yaws with the stepping leg, and the recorded heading is the trunk's) and at
the step; without it an underdamped second-order block fitted the trunk's yaw and put the turn
rate's τ tens of ms off. Then output, regressors and surge columns go through one zero-phase
low-pass (``prefilter_hz``; derivatives are central differences of the pose) and one whitening
filter A(q), an AR(``noise_order``) model of the residuals of a first fit (Yule–Walker, pooled
over trials): one linear filter on both sides leaves the model as it is and makes least squares
a prediction-error fit with that noise model. Motion-capture gaps arrive interpolated.

**Uncertainty.** A bootstrap over units (``units``: one label per trial, e.g. its block — on imported
data one alignment lag per block shifts all its trials — else each trial its own): units drawn with
replacement, each trial weighted by its unit's count, every (τ, block) on both families' fine grids
refitted from the same per-trial sums — so each draw picks its own family and block — and the
argmin taken per draw. The noise model, knots, step frequency and the fine grids' centres are
held at the full data's (refitting them costs a whole fit, ~3 s, per draw). The percentile
interval of the draws (``sampling_interval``) is the sampling error of the model; the reported
``interval`` adds, from the data, two errors it cannot show (:func:`_scale_factor`, :func:`_widened`):
the two outputs' disagreement beyond their sampling error (the Birge ratio S of speed's and
turning's own τ stretches the bootstrap's sides: one dead time seen through two models, which
would agree to their sampling error if both were right) and the argmin's quantisation (half a
sample, uniform: Δ²/12 in quadrature). A model error both outputs share is still not in it.

**Assumptions and limits.** One dead time for speed and turning, constant within a participant;
first- or underdamped second-order dynamics after a static nonlinearity of the driving channel
(higher-order or adaptive responses are approximated by the nearer); the follower answers the
wrench alone (not sound or the leader's body); the trunk's heading is the follower's frame, its gait
yaw and sway locked to the steps; one step frequency law per participant. Dead time and time
constant trade off when the excitation is slow, so trials need brisk changes (starts, stops, turns,
the leader's gait); a response with no lag at all (T → 0) and a smooth input leave the split of a
few ms between them undetermined. On handle-only data (``source="handle"``: the handle's own pose as
the output) the same fit runs, but the handle moves mostly with the leader's hand, which moves force
and handle together at lag 0: that τ (≈ 0 on the simulated cohort, whatever the truth) is not the
follower's — the delay is not identifiable from those channels.
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import expm, solve_toeplitz
from scipy.signal import lfilter, lfilter_zi

from hhi_ml.dataset.schema import FOLLOWER, WRENCH
from hhi_ml.errors import HhiError
from hhi_ml.study.follower_signals import body_motion, follower_wrench, gait_regressors, lowpass, step_frequency

SOURCES = ("follower_body", "handle")
OUTPUTS = ("speed", "turn_rate")
FORWARD_KNOTS = (-4.0, -2.0, -1.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)  # N
LATERAL_KNOTS = (-8.0, -4.0, -2.0, -1.0, -0.5, 0.5, 1.0, 2.0, 4.0, 8.0)  # N
TIME_CONSTANTS_S = tuple(np.geomspace(0.002, 1.5, 12).round(5))  # s, coarse; from "no lag" (a fifth of a sample at 100 Hz)
# the gait's harmonics partialled out of each output, in steps: the speed surges with every step
# (1) and its harmonic; the trunk yaws with the stride (½: the pelvis turns with the stepping leg)
# and sways with every step (1), and the recorded heading is the trunk's
GAIT_HARMONICS = ((1, 2), (0.5, 1))
# the coarse grids (and the noise model's first fit) only place the fine grids: shifts 2 samples
# apart find the ridge's best time scale as well, at half the cost
COARSE_EVERY = 2
# the second-order block's coarse grid: ζ from an overshoot of 37 % to 0.2 %, 1/ω from 15 ms to 0.5 s.
# No overdamped block (ζ > 1): two real poles 1/((T₁s + 1)(T₂s + 1)) are a dead time and a lag
# by the first-order Padé e^(−τs) ≈ 1/(τs + 1), so they would take the dead time into the block
DAMPING_RATIOS = (0.3, 0.5, 0.7, 0.9)
MAX_DAMPING = 1.0
NATURAL_PERIODS_S = tuple(np.geomspace(0.015, 0.5, 6).round(5))  # 1/ω [s]


def features(x: np.ndarray, output: int, knots: np.ndarray) -> np.ndarray:
    """Hinges of the driving channel (0 forward for speed, 1 lateral for turning) and the rest linear."""
    drive = x[:, output]
    cols = [drive] + [np.maximum(drive - k, 0.0) if k > 0 else np.minimum(drive - k, 0.0) for k in knots]
    return np.column_stack(cols + [x[:, j] for j in range(x.shape[1]) if j != output])


def _usable_knots(drive: np.ndarray, knots) -> np.ndarray:
    """Knots with at least 1 % of the samples beyond them (others would give empty columns)."""
    return np.array([k for k in knots if np.mean(drive > k if k > 0 else drive < k) >= 0.01])


def _lag(x: np.ndarray, T: float, rate_hz: float) -> np.ndarray:
    """First-order lag 1/(Ts + 1), exact for an input linear between samples (first-order hold:
    no half-sample lag as T → 0, unlike the bilinear rule), starting at rest at the first sample."""
    a = np.exp(-1.0 / (rate_hz * T))
    k = T * rate_hz * (1 - a)
    b, den = np.array([1 - k, k - a]), np.array([1.0, -a])
    return lfilter(b, den, x, axis=0, zi=k * x[:1])[0]  # the state of a steady input x₀: (b₁ + a) x₀


def _second_order(x: np.ndarray, zeta: float, omega: float, rate_hz: float) -> np.ndarray:
    """ω² / (s² + 2ζωs + ω²), exact for an input linear between samples (first-order hold, like
    :func:`_lag`), starting at rest at the first sample (the steady state of a constant x₀)."""
    b, a, zi = _second_order_filter(float(zeta), float(omega), float(rate_hz))
    return lfilter(b, a, x, axis=0, zi=np.multiply.outer(zi, x[0]))[0]


@functools.lru_cache(maxsize=256)
def _second_order_filter(zeta: float, omega: float, rate_hz: float):
    """(b, a, the state of a unit steady input) of the second-order block, discretised exactly for
    an input linear between samples: the state [x, ẋ] with the input and its slope appended evolves
    by one matrix exponential per block (scipy's cont2discrete does the same at ~500× the cost)."""
    h = 1.0 / rate_hz
    m = np.zeros((4, 4))
    m[:2, :2] = [[0.0, 1.0], [-omega * omega, -2 * zeta * omega]]
    m[1, 2], m[2, 3] = omega * omega, 1.0 / h  # input u enters ẍ; u grows by its next step over h
    e = expm(m * h)
    phi, g1, g2 = e[:2, :2], e[:2, 2], e[:2, 3]  # x' = Φx + Γ₁u_k + Γ₂(u_{k+1} − u_k)
    bt = phi @ g2 + g1 - g2  # in the state ξ = x − Γ₂u_k: ξ' = Φξ + b̃u_k, y = ξ₀ + Γ₂[0]·u_k
    a = np.array([1.0, -np.trace(phi), np.linalg.det(phi)])
    impulse = np.array([g2[0], bt[0], (phi @ bt)[0]])
    b = np.convolve(a, impulse)[:3]
    return b, a, lfilter_zi(b, a)


def response(x: np.ndarray, block: tuple, rate_hz: float) -> np.ndarray:
    """The linear block ``block`` applied to x (along axis 0): ``(T,)`` the first-order lag,
    ``(ζ, ω)`` the second-order response."""
    return _lag(x, block[0], rate_hz) if len(block) == 1 else _second_order(x, block[0], block[1], rate_hz)


def _whitener(residuals: list[np.ndarray], order: int) -> np.ndarray:
    """A(q) = 1 − Σ a_k q⁻ᵏ, the AR(order) whitening filter of pooled residuals (Yule–Walker)."""
    r = np.zeros(order + 1)
    for e in residuals:
        e = e - e.mean()
        r += [e[k:] @ e[:len(e) - k] for k in range(order + 1)]
    if order == 0 or r[0] <= 0:
        return np.array([1.0])
    return np.concatenate([[1.0], -solve_toeplitz(r[:order], r[1:])])


def _targets(y: np.ndarray, nuisance: np.ndarray, start: int):
    """What the fit needs of one trial's output, whatever T: [y, Q] on the target rows start…n−1
    (Q: the trial's own offset and its ``nuisance`` columns), (QᵀQ)⁺, Qᵀy and the y² left by Q."""
    q = np.column_stack([np.ones(len(y) - start), nuisance[start:]])
    yq = np.column_stack([y[start:], q])
    w = np.linalg.pinv(q.T @ q)
    qy = q.T @ yq[:, 0]
    return yq, w, qy, float(yq[:, 0] @ yq[:, 0] - qy @ w @ qy)


def _trial_sums(z: np.ndarray, targets, start: int, shifts: int, every: int = 1):
    """Per shift s (0, every, 2·every, … ≤ shifts): Σzzᵀ, Σzy over the target rows with z shifted
    by s (and Σy²), after partialling out the trial's offset and nuisance columns Q (Frisch–Waugh):
    G = ZᵀZ − ZᵀQ(QᵀQ)⁺QᵀZ, …"""
    yq, w, qy, yy = targets
    n, p = z.shape

    def edge(rows):  # cumulative Σ zzᵀ over rows entering (or leaving) the window as s grows
        return np.concatenate([np.zeros((1, p, p)), np.cumsum(rows[:, :, None] * rows[:, None, :], axis=0)])

    body = z[start:n]
    szz = body.T @ body + (edge(z[start - shifts:start][::-1]) - edge(z[n - shifts:n][::-1]))[::every]
    # window j of z[start − S …] holds rows start − S + j …: shift s is window S − s
    windows = np.lib.stride_tricks.sliding_window_view(z[start - shifts:n], n - start, axis=0)[::-1][::every]  # (S+1, p, m)
    zyq = windows @ yq  # (S+1, p, 1 + r)
    zy, zq = zyq[:, :, 0], zyq[:, :, 1:]
    zqw = zq @ w
    return szz - np.einsum("spr,sqr->spq", zqw, zq), zy - zqw @ qy, yy, n - start


def _solve(G, c, yy, n):
    """σ̂² = (yy − cᵀG⁻¹c)/n for stacked sums (…, p, p), (…, p); the coefficients too."""
    p = G.shape[-1]
    scale = np.trace(G, axis1=-2, axis2=-1)[..., None, None] / p
    beta = np.linalg.solve(G + 1e-9 * scale * np.eye(p), c[..., None])[..., 0]
    return np.maximum(yy - np.einsum("...i,...i->...", beta, c), 1e-300) / n, beta


class _Output:
    """One output's data, filters and per-trial sums over the (T, shift) grid."""

    def __init__(self, feats, ys, nuisance, rate_hz, shifts, prefilter_hz, order):
        # the low-pass commutes with the lag: filter the features once, not once per time constant
        self.feats = [lowpass(x, prefilter_hz, rate_hz) for x in feats]
        self.rate, self.S = rate_hz, shifts
        self.ys = [lowpass(y, prefilter_hz, rate_hz) for y in ys]
        self.nuisance = [lowpass(q, prefilter_hz, rate_hz) if q.shape[1] else q for q in nuisance]
        self.start = shifts + order + 1
        self.set_noise(np.array([1.0]))

    def _white(self, values):
        """The FIR whitening filter A(q), causal, from rest (its first len(A) − 1 rows are never targets)."""
        if len(self.A) == 1 or not values.size:
            return values
        out = self.A[0] * values
        for k, a in enumerate(self.A[1:], start=1):
            out[k:] += a * values[:-k]
        return out

    def regressors(self, k: int, block: tuple) -> np.ndarray:
        return self._white(response(self.feats[k], block, self.rate))

    def set_noise(self, A: np.ndarray) -> None:
        self.A = A
        self.targets = [_targets(self._white(y), self._white(q), self.start) for y, q in zip(self.ys, self.nuisance)]

    def sums(self, block: tuple, every: int = 1):
        parts = [_trial_sums(self.regressors(k, block), t, self.start, self.S, every) for k, t in enumerate(self.targets)]
        G, c = (np.stack([q[i] for q in parts], axis=1) for i in (0, 1))
        yy, m = (np.array([q[i] for q in parts]) for i in (2, 3))
        return G, c, yy, m  # (S+1, trials, p, p), (S+1, trials, p), (trials,), (trials,)

    def fit_noise(self, blocks, order: int, every: int = 1) -> None:
        """Whitening filter from the residuals of an unwhitened fit over a few linear blocks (and
        shifts ``every`` samples apart)."""
        best = (np.inf, None)
        for T in blocks:
            G, c, yy, m = self.sums(T, every)
            cost, beta = _solve(G.sum(1), c.sum(1), yy.sum(), m.sum())
            j = int(np.argmin(cost))
            if cost[j] < best[0]:
                best = (cost[j], (T, j * every, beta[j]))
        T, s, beta = best[1]
        res = []
        for k, y in enumerate(self.ys):
            e = y[self.start:] - self.regressors(k, T)[self.start - s:len(y) - s] @ beta
            q = np.column_stack([np.ones(len(e)), self.nuisance[k][self.start:]])
            res.append(e - q @ (np.linalg.pinv(q.T @ q) @ (q.T @ e)))
        self.set_noise(_whitener(res, order))


def _profile_T(cost: np.ndarray, log_T: np.ndarray):
    """Min over the T axis (−2; log T evenly spaced, per shift in ``log_T`` (K, S+1)) with a parabola
    in log T through the best point and its neighbours; (log σ̂², T) at the minimum, per shift."""
    K = cost.shape[-2]
    i = np.argmin(cost, axis=-2)
    pick = lambda j: np.log(np.take_along_axis(cost, j[..., None, :], axis=-2)[..., 0, :])
    y0, y1, y2 = pick(np.clip(i - 1, 0, K - 1)), pick(i), pick(np.clip(i + 1, 0, K - 1))
    h = float(np.mean(np.diff(log_T, axis=0)))
    curv, slope = (y0 - 2 * y1 + y2) / h ** 2, (y2 - y0) / (2 * h)
    inside = (i > 0) & (i < K - 1) & (curv > 0)
    safe = np.where(inside, curv, 1.0)
    at = np.take_along_axis(np.broadcast_to(log_T, cost.shape), i[..., None, :], axis=-2)[..., 0, :]
    return np.where(inside, y1 - slope ** 2 / (2 * safe), y1), np.exp(at + np.where(inside, -slope / safe, 0.0))


def _costs(out: "_Output", blocks: list[tuple], weights: np.ndarray, every: int = 1) -> np.ndarray:
    """σ̂² per (draw, block, shift) for the linear ``blocks`` (row 0 of ``weights``: the data), at
    shifts ``every`` samples apart."""
    cost = np.empty((len(weights), len(blocks), out.S // every + 1))
    for i, block in enumerate(blocks):
        G, c, yy, m = out.sums(block, every)
        # every draw sums the same per-trial sums with its own trial counts
        Gw = np.einsum("bk,skij->bsij", weights, G, optimize=True)
        cw = np.einsum("bk,ski->bsi", weights, c, optimize=True)
        cost[:, i], _ = _solve(Gw, cw, (weights @ yy)[:, None], (weights @ m)[:, None])
    return cost


def _output_costs(out: "_Output", grid: tuple, weights: np.ndarray, every: int = 1):
    """log σ̂² and the linear block's parameters per (draw, shift), the block profiled out over
    ``grid``: ``(Ts,)`` a first-order grid (a parabola in log T), ``(ζs, ωs)`` a second-order
    one (a parabola in log ω per ζ, then in log ζ; ω read at the nearest ζ of the grid)."""
    axes = [np.asarray(a, float) for a in grid]
    blocks = [tuple(b) for b in np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))]
    cost = _costs(out, blocks, weights, every).reshape(len(weights), *map(len, axes), -1)
    if len(axes) == 1:
        log_cost, T = _profile_T(cost, np.log(axes[0])[:, None])
        return log_cost, T[..., None]
    per_zeta, omega = _profile_T(cost, np.log(axes[1])[:, None])  # (draws, ζ, shift)
    log_cost, zeta = _profile_T(np.exp(per_zeta), np.log(axes[0])[:, None])
    nearest = np.argmin(np.abs(np.log(axes[0])[None, :, None] - np.log(zeta)[:, None, :]), axis=1)
    return log_cost, np.stack([zeta, np.take_along_axis(omega, nearest[:, None, :], axis=1)[:, 0]], axis=-1)


def _local_grids(out: "_Output", Ts: np.ndarray, points: int = 7, ratio: float = 1.1) -> list[tuple]:
    """Fine grids of both linear-block families about each one's best fit of the data on its
    coarse grid: dead time and the block's time scale trade off along a ridge, so the profile over
    the dead time needs them to a few per cent. First order: ``points`` T's ``ratio`` apart about
    the parabola's best on ``Ts``; second order: 5 ω's 1.12 apart × 3 ζ's 1.25 apart about the
    best of :data:`DAMPING_RATIOS` × :data:`NATURAL_PERIODS_S`."""
    one = np.ones((1, len(out.ys)))
    log_first, t_best = _output_costs(out, (Ts,), one, COARSE_EVERY)
    centre = float(t_best[0, int(np.argmin(log_first[0])), 0])
    second = [(z, 1.0 / p) for z in DAMPING_RATIOS for p in NATURAL_PERIODS_S]
    zeta, omega = second[int(np.argmin(_costs(out, second, one, COARSE_EVERY)[0].min(axis=1)))]
    return [(centre * ratio ** (np.arange(points) - points // 2),),
            (np.minimum(zeta * 1.25 ** np.arange(-1, 2), MAX_DAMPING), omega * 1.12 ** np.arange(-2, 3))]


def _union(out: "_Output", grids: list[tuple], weights: np.ndarray):
    """log σ̂² per (draw, shift), the better of the families on their ``grids`` (by BIC: ln n / n
    in log σ̂² per extra parameter, n the target rows; the second order has one more), and the
    linear block chosen per (draw, shift): so each bootstrap draw picks its own family."""
    n = sum(len(y) - out.start for y in out.ys)
    fits = [_output_costs(out, g, weights) for g in grids]
    penalised = np.stack([lc + (len(g) - 1) * np.log(n) / n for (lc, _), g in zip(fits, grids)])
    family = np.argmin(penalised, axis=0)
    blocks = np.full(family.shape + (max(len(g) for g in grids),), np.nan)
    for f, (_, params) in enumerate(fits):
        blocks[family == f, :params.shape[-1]] = params[family == f]
    return np.take_along_axis(penalised, family[None], axis=0)[0], blocks


def _block_summary(params: np.ndarray) -> dict:
    """The fitted linear block (its parameters, NaN-padded), and its time constant: T, or for a
    second order 2ζ/ω, the centroid of its impulse response (the T of the first order with the same mean lag)."""
    params = params[np.isfinite(params)]
    if len(params) == 1:
        return {"order": 1, "time_constant_s": float(params[0])}
    zeta, omega = map(float, params)
    return {"order": 2, "damping_ratio": zeta, "natural_frequency_rad_s": omega, "time_constant_s": 2 * zeta / omega}


def _argmin_refined(j: np.ndarray) -> float:
    i = int(np.argmin(j))
    if i == 0 or i == len(j) - 1:
        return float(i)
    y0, y1, y2 = j[i - 1:i + 2]
    den = y0 - 2 * y1 + y2
    return float(i) if den <= 0 else float(i + np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))


def fit_dead_time(inputs: list[np.ndarray], outputs: list[np.ndarray], rate_hz: float, *,
                  max_delay_ms: float = 300.0, prefilter_hz: float = 5.0, noise_order: int = 10,
                  time_constants_s=TIME_CONSTANTS_S, gait: bool = True, n_boot: int = 200,
                  seed: int = 0, units=None) -> dict:
    """Dead time [ms] from per-trial inputs (n_k, 6) (:func:`follower_wrench`) to outputs (n_k, 2)
    (:func:`body_motion`, unfiltered), with a bootstrap interval over ``units`` (one label per
    trial, e.g. its block, whose trials are drawn together; None: each trial its own unit).
    ``interval`` is the bootstrap's ``sampling_interval`` widened by the outputs' ``scale_factor``
    and the quantisation (module docstring); ``linear_blocks`` the block fitted to each output
    (``time_constants_s`` its T, or 2ζ/ω for a second order)."""
    shifts = int(round(max_delay_ms * rate_hz / 1000.0))
    need = shifts + noise_order + 20
    pairs = [(np.asarray(x, float), np.asarray(y, float)) for x, y in zip(inputs, outputs) if len(x) > need]
    if len(pairs) < 2:
        raise HhiError(f"dead time: {len(pairs)} trial(s) longer than {need} samples; expected at least 2")
    if any(not (np.isfinite(x).all() and np.isfinite(y).all()) for x, y in pairs):
        raise HhiError("dead time: inputs or outputs have NaN/inf values; expected finite numbers")
    Ts = np.asarray(time_constants_s, float)
    rng = np.random.default_rng(seed)
    n = len(pairs)
    member = _unit_members(units, inputs, need)
    n_units = n if member is None else int(member.max()) + 1
    counts = rng.multinomial(n_units, np.full(n_units, 1.0 / n_units), n_boot)
    # a trial weighs what its unit was drawn (with units=None each trial is its unit: the same draws as ever)
    weights = np.vstack([np.ones(n), counts if member is None else counts[:, member]])  # row 0: the data
    log_cost, t_best = [], []
    step_hz = step_frequency([lowpass(y[:, 0], prefilter_hz, rate_hz) for _, y in pairs], rate_hz) if gait else None
    for o in range(len(OUTPUTS)):
        knots = _usable_knots(np.concatenate([x[:, o] for x, _ in pairs]), FORWARD_KNOTS if o == 0 else LATERAL_KNOTS)
        nuisance = [gait_regressors(lowpass(y[:, 0], prefilter_hz, rate_hz), rate_hz, step_hz, harmonics=GAIT_HARMONICS[o])
                    if gait else np.zeros((len(y), 0)) for _, y in pairs]
        out = _Output([features(x, o, knots) for x, _ in pairs], [y[:, o] for _, y in pairs], nuisance, rate_hz,
                      shifts, prefilter_hz, noise_order)
        if noise_order:
            out.fit_noise([(T,) for T in Ts[1::4]], noise_order, COARSE_EVERY)
        lc, tb = _union(out, _local_grids(out, Ts), weights)
        log_cost.append(lc)
        t_best.append(tb)
    joint = log_cost[0] + log_cost[1]
    step_ms = 1000.0 / rate_hz
    def argmins(costs):  # per draw, ms
        return np.array([_argmin_refined(j) for j in costs]) * step_ms

    def interval(values):
        return [float(np.percentile(values[1:], 2.5)), float(np.percentile(values[1:], 97.5))] if n_boot else None

    draws = argmins(joint)
    by_output = {name: argmins(lc) for name, lc in zip(OUTPUTS, log_cost)}
    best = int(round(draws[0] / step_ms))
    sampling = interval(draws)
    scale = _scale_factor(by_output, step_ms) if n_boot else None
    blocks = {name: _block_summary(tb[0, best]) for name, tb in zip(OUTPUTS, t_best)}
    return {
        "dead_time_ms": float(draws[0]), "interval": _widened(draws[0], sampling, scale, step_ms),
        "sampling_interval": sampling, "scale_factor": scale,
        "by_output": {name: float(v[0]) for name, v in by_output.items()},
        "by_output_interval": {name: interval(v) for name, v in by_output.items()},
        "time_constants_s": {name: block["time_constant_s"] for name, block in blocks.items()},
        "linear_blocks": blocks,
        "at_limit": bool(draws[0] <= 0.0 or draws[0] >= shifts * step_ms),
        "profile": {"lag_ms": (np.arange(shifts + 1) * step_ms).tolist(), "log_likelihood": (-joint[0]).tolist()},
        "step_hz": step_hz, "n_trials": n, "n_boot": int(n_boot), "n_units": n_units,
        "unit": "trial" if member is None else "block",
    }


def _scale_factor(by_output: dict[str, np.ndarray], step_ms: float) -> float:
    """How far the two outputs disagree beyond their sampling error: the Birge ratio (the
    particle-data group's scale factor) S = max(1, |τ_u − τ_r| / √(v_u + v_r)), v the bootstrap
    variances of each output's own dead time (row 0 the data, the rest the draws), each floored by
    the quantisation's Δ²/12 (:func:`_widened`). Speed and turning see one dead time, each through
    a model of its own; if both models were right they would differ by their sampling error alone
    (S ≈ 1), so S > 1 is a model error the bootstrap cannot show, and the joint's sampling
    interval is stretched by it (one degree of freedom: two outputs)."""
    q = step_ms ** 2 / 12.0
    (tau_u, tau_r), (v_u, v_r) = ([d[0] for d in by_output.values()],
                                  [float(np.var(d[1:])) + q for d in by_output.values()])
    return float(max(1.0, abs(tau_u - tau_r) / np.sqrt(v_u + v_r)))


def _widened(tau: float, sampling: list | None, scale: float, step_ms: float, z: float = 1.959964) -> list | None:
    """The 95 % interval: each side of the bootstrap's percentile interval about τ̂ stretched by
    the scale factor (:func:`_scale_factor`), and the quantisation added in quadrature — the argmin
    is a whole-sample shift refined by a parabola, whose error between samples every draw shares:
    up to half a sample, taken as uniform over ±Δ/2 (variance Δ²/12). It always holds the bootstrap's."""
    if sampling is None:
        return None
    lo, hi = sampling
    q = (z * step_ms) ** 2 / 12.0
    return [float(min(lo, tau - np.sqrt((scale * max(tau - lo, 0.0)) ** 2 + q))),
            float(max(hi, tau + np.sqrt((scale * max(hi - tau, 0.0)) ** 2 + q)))]


def _unit_members(units, inputs, need: int) -> np.ndarray | None:
    """Each kept trial's (longer than ``need`` samples) unit as an index 0…, None without ``units``."""
    if units is None:
        return None
    units = list(units)
    if len(units) != len(inputs):
        raise HhiError(f"dead time: {len(units)} unit labels for {len(inputs)} trials; expected one per trial")
    kept = [u for u, x in zip(units, inputs) if len(x) > need]
    names = list(dict.fromkeys(kept))
    return np.array([names.index(u) for u in kept])


def trials_from_frame(frame, rate_hz: float, source: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per trial: inputs (the wrench in the follower's frame, or as measured for ``handle``) and the
    outputs (the follower's body or the handle's speed and turn rate)."""
    if source not in SOURCES:
        raise HhiError(f"dead time source {source!r}: expected one of {', '.join(SOURCES)}")
    pose = FOLLOWER if source == "follower_body" else ("X", "Y", "heading")
    missing = [c for c in ("Fx", "Fz", *pose, "heading") if c not in frame.columns]
    if missing:
        raise HhiError(f"dead time ({source}): no column {', '.join(dict.fromkeys(missing))} in the data; expected "
                       "the planar force (Fx, Fz) and the pose")
    # a recording without some channels (torques, say) is fitted on those it has
    channels = ["Fx", *(c for c in ("Fy",) if c in frame.columns), "Fz", *(c for c in WRENCH[3:] if c in frame.columns)]
    inputs, outputs = [], []
    for _, g in frame.groupby(["block", "trial"], sort=False):
        x, y, psi = (g[c].to_numpy(float) for c in pose)
        body = psi if source == "follower_body" else g["heading"].to_numpy(float)
        w = g[channels].to_numpy(float)
        if "Fy" not in channels:  # keep Fz in column 2, where follower_wrench reads the forward force
            w = np.column_stack([w[:, :1], np.zeros(len(w)), w[:, 1:]])
        inputs.append(follower_wrench(w, g["heading"].to_numpy(float), body, rate_hz))
        outputs.append(body_motion(x, y, psi, rate_hz))
    return inputs, outputs


def source_of(frame) -> str:
    """``follower_body`` when the frame has the follower's body columns, else ``handle``."""
    return "follower_body" if all(c in frame.columns for c in FOLLOWER) else "handle"


def participant_dead_time(frame, rate_hz: float, source: str | None = None, units=None, **options) -> dict:
    """:func:`fit_dead_time` on one participant's canonical frame; ``source`` defaults to :func:`source_of`,
    ``units`` one label per trial in ``groupby(["block", "trial"])`` order (None: trials)."""
    source = source or source_of(frame)
    inputs, outputs = trials_from_frame(frame, rate_hz, source)
    return {**fit_dead_time(inputs, outputs, rate_hz, units=units, **options), "source": source}
