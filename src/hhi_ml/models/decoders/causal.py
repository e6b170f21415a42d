r"""A decoder that cannot learn the effect for the cause: signed, low-pass admittances.

Behaviour-cloned decoders learn ω from the gait sway that the recorded follower's own hand puts
into the handle: the lateral force follows the hand's sway, so a free fit learns "pull left →
turn right" (the effect for the cause) and in the closed loop turns away from the pull. This
family fixes the *sign* of every path from force to motion by physics and lets the data choose
only how much and how slowly:

    v_t = c_v + Σ_c s_c Σ_j k_{v,c}[j] F_{c, t−d−j},     k_{o,c}[j] = Σ_τ a_{o,c,τ} e^{−j dt / τ} / Z_τ,  a ≥ 0

``model.drives`` names, per output, the channels that drive it and the sign s of each (v: +Fz,
pull forward → faster, push → brake; ω: +Ty and +Fx, yaw torque and the pull to the left →
turn left; the sensor's x points left, z forward). Each kernel k is a non-negative mixture of
unit-gain exponential low-passes (a bank of mass–dampers in parallel, time constants
``model.taus_s``), fitted by non-negative least squares with a ridge penalty (``model.alpha``)
that shrinks unused filters to zero. Three things follow for any data it is fitted on:

- **monotone**: v never decreases when Fz rises at any lag, ω never decreases when Ty or Fx
  rises (every kernel tap has its drive's sign or is 0; the z-scoring only rescales by positive
  standard deviations);
- **no anti-phase**: each filter, an exponential cut off after three time constants (enforced:
  ``taus_s`` ≤ a third of the window), lags by less than 90° at every frequency, and so does a
  positive mix of them: the sway's ω, which runs against the lateral force, cannot be fitted
  from it; the fit takes the slow, path-following part and the low-passes attenuate the sway;
- **no other channel**: the vertical force (the gait's bob) and the other torques never reach v
  or ω unless ``drives`` names them.

This is the classical admittance (``model=admittance``: one filter, one gain, Ty alone for ω)
widened by the lateral pull and by more than one time constant; it stays linear in the wrench,
so streaming is one dot product per output. Its window is short (600 ms by default) because the
closed loop holds the robot at rest until a window is full, and it learns from whole trials
(``model.window: false``, data.window's default for it): the starts and stops are what pin its
gains down; the 2.5–6 m window's steady walking barely varies the speed. The phase bound is
the filters'; ``data.delay_ms`` adds its own lag.
"""

from __future__ import annotations

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.models.decoders.estimator import EstimatorDecoder
from hhi_ml.models.decoders.registry import register


class SignedLowpassBank:
    """The estimator on z-scored windows X (N, history, channels) → Y (N, outputs).

    ``drives``: output index → {channel index: sign (+1 or −1)}; ``taus``: the filters' time
    constants [s]. Fitted state: ``coef`` (outputs, channels, taus) ≥ 0, ``offset`` (outputs,),
    and ``kernel`` (outputs, history, channels), the signed FIR taps prediction uses.
    """

    def __init__(self, drives: dict[int, dict[int, float]], dt: float, taus, alpha: float):
        self.drives = {int(o): {int(c): float(s) for c, s in chans.items()} for o, chans in drives.items()}
        self.dt, self.taus, self.alpha = float(dt), np.asarray(taus, dtype=np.float64), float(alpha)

    def _filters(self, history: int) -> np.ndarray:
        """(taus, history) unit-gain exponential weights, the newest sample (last) weighing most."""
        lags = np.arange(history)[::-1] * self.dt
        weights = np.exp(-lags[None, :] / self.taus[:, None])
        return weights / weights.sum(axis=1, keepdims=True)

    def fit(self, X, Y):
        from scipy.optimize import nnls  # fitting only: a served decoder predicts with numpy alone

        n, history, channels = X.shape
        filters = self._filters(history)
        n_out, n_tau = Y.shape[1], len(self.taus)
        self.coef_ = np.zeros((n_out, channels, n_tau))
        self.offset_ = np.asarray(Y.mean(axis=0), dtype=np.float64)
        for o, chans in self.drives.items():
            order = sorted(chans)
            # the signed, filtered drives as columns: a non-negative weight keeps each drive's sign
            A = np.concatenate([chans[c] * (X[:, :, c] @ filters.T) for c in order], axis=1)
            mean_a = A.mean(axis=0)
            y = Y[:, o] - self.offset_[o]
            # ridge as extra rows: (1/N)|A w − y|² + α|w|², shrinking filters the data do not need to 0
            A_aug = np.vstack([A - mean_a, np.sqrt(self.alpha * n) * np.eye(A.shape[1])])
            w, _ = nnls(A_aug, np.concatenate([y, np.zeros(A.shape[1])]), maxiter=50 * A.shape[1])
            self.offset_[o] -= float(mean_a @ w)
            self.coef_[o, order, :] = w.reshape(len(order), n_tau)
        self._set_kernel(history, channels)
        return self

    def _set_kernel(self, history: int, channels: int) -> None:
        signs = np.zeros((self.coef_.shape[0], channels))
        for o, chans in self.drives.items():
            for c, s in chans.items():
                signs[o, c] = s
        # kernel[o, j, c] = s_{o,c} Σ_τ coef[o, c, τ] filter_τ[j]
        self.kernel_ = np.einsum("oct,tj->ojc", self.coef_, self._filters(history)) * signs[:, None, :]

    def predict(self, X):
        return X.reshape(len(X), -1) @ self.kernel_.reshape(len(self.kernel_), -1).T + self.offset_

    def state(self) -> dict:
        return {"coef": self.coef_, "offset": self.offset_, "kernel": self.kernel_, "taus": self.taus}

    def load_state(self, state: dict):
        self.coef_, self.offset_, self.kernel_ = (np.asarray(state[k], dtype=np.float64)
                                                  for k in ("coef", "offset", "kernel"))
        return self


@register
class CausalDecoder(EstimatorDecoder):
    kind = "causal"

    def _drives(self) -> dict[int, dict[int, float]]:
        drives: dict[int, dict[int, float]] = {}
        for output, channels in dict(self.model.get("drives") or {}).items():
            if output not in self.outputs:
                continue
            if not isinstance(channels, dict) or not channels:
                raise HhiError(f"model.drives.{output}={channels}: expected a mapping of channel → sign (+1 or -1)")
            for channel, sign in channels.items():
                if channel not in self.inputs:
                    raise HhiError(f"model.drives.{output}: {channel} is not among data.inputs ({', '.join(self.inputs)})")
                if sign not in (1, -1):
                    raise HhiError(f"model.drives.{output}.{channel}={sign}: expected +1 or -1 (the physical sign)")
            drives[self.outputs.index(output)] = {self.inputs.index(c): float(s) for c, s in channels.items()}
        if not drives:
            raise HhiError(f"model.drives names none of data.outputs ({', '.join(self.outputs)})")
        return drives

    def _estimator(self):
        taus = [float(t) for t in self.model.get("taus_s") or ()]
        if not taus or min(taus) <= 0:
            raise HhiError(f"model.taus_s={self.model.get('taus_s')}: expected a list of time constants > 0 s")
        span_s = (self.history - 1) / self.sample_rate_hz
        if self.history > 1 and max(taus) > span_s / 3 + 1e-9:
            # a longer filter, cut off by the window, can lag by more than 90° (and so invert the sway)
            raise HhiError(f"model.taus_s: {max(taus):g} s is longer than a third of the {self.history_ms:g} ms window; "
                           f"shorten it or lengthen history_ms to at least {3000 * max(taus):g}")
        alpha = float(self.model.get("alpha", 1e-3))
        if not alpha >= 0:
            raise HhiError(f"model.alpha={alpha}: expected a ridge penalty ≥ 0")
        return SignedLowpassBank(self._drives(), 1.0 / self.sample_rate_hz, taus, alpha)

    def physical_parameters(self) -> dict[str, dict[str, float]]:
        """Per output and drive: the DC gain (output per input unit; its sign is the drive's) and
        the gain-weighted time constant [s] — the admittance's 1/D and M/D."""
        if self.estimator is None:
            return {}
        est, out = self.estimator, {}
        sd_x, sd_y = self.input_scaler.std, self.output_scaler.std
        for o, chans in self._drives().items():
            params = {}
            for c, sign in chans.items():
                coef = est.coef_[o, c]
                params[f"{self.inputs[c]}_gain"] = float(sign * coef.sum() * sd_y[o] / sd_x[c])
                params[f"{self.inputs[c]}_tau_s"] = float(coef @ est.taus / coef.sum()) if coef.sum() > 0 else 0.0
            out[self.outputs[o]] = params
        return out
