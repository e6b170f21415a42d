r"""A closed-loop rollout that records what the robot visited, labelled by the expert.

The follower in the loop is a mix of the current decoder and the expert (β-DAgger), perturbed
(DART), with the expert taking over while the arm is stretched far (so a decoder that would lose
the leader in 1.5 s still yields a whole trial, recoveries included):

    (v_d, ω_d)  = decoder(wrench_k)                     its stream always sees every sample
    (v_e, ω_e)  = expert(robot pose_k, k)               the label of this sample, whatever drives
    u_k         = β (v_e, ω_e) + (1 − β) (v_d, ω_d) + n_k    n: low-pass Gaussian noise (σ, τ)
    u_k         = (v_e, ω_e)   while the stretch is beyond ``takeover_m`` (until below ``release_m``)

Every sample the loop commands is kept: the measured wrench (bias and noise of the dataset's
sensor, as the closed loop reads it) and the expert's (v, ω) — a new "trial" at the dataset rate
that goes through the same windows, delay and history as a recorded one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hhi_ml.dataset.schema import WRENCH
from hhi_ml.looptrain.expert import Expert
from hhi_ml.playback.closed_loop import run_follower


@dataclass(frozen=True)
class Mixing:
    """How a round's rollouts are driven (see the module docstring)."""

    beta: float = 0.0  # share of the expert in the executed command
    noise_v: float = 0.0  # m/s: σ of the command noise on v
    noise_omega: float = 0.0  # rad/s: σ on ω
    noise_tau_s: float = 0.5  # s: its correlation time (white noise at 100 Hz the shaper would filter away)
    takeover_m: float = math.inf  # m of arm stretch beyond which the expert drives alone
    release_m: float = 0.0  # m below which the decoder's share comes back


class MixedFollower:
    """A follower for :func:`~hhi_ml.playback.closed_loop.run_follower` that records the samples."""

    name = "mixed"
    ready = True  # the expert drives while the decoder's window fills

    def __init__(self, decoder_follower, expert: Expert, track: dict, mixing: Mixing, rng: np.random.Generator,
                 rate_hz: float):
        self.decoder, self.expert, self.track, self.mix, self.rng = decoder_follower, expert, track, mixing, rng
        self.dt = 1.0 / float(rate_hz)
        # the command noise's constants, once (an Ornstein–Uhlenbeck step with stationary σ, every sample)
        self._sigma = np.array([mixing.noise_v, mixing.noise_omega])
        self._noisy = bool(self._sigma.any())
        self._a = math.exp(-self.dt / mixing.noise_tau_s) if self._noisy else 0.0
        self._b = math.sqrt(1.0 - self._a * self._a)
        self.reset()

    def reset(self) -> None:
        self.decoder.reset()
        self.noise = np.zeros(2)
        self.taken_over = False
        self.wrench, self.labels, self.expert_share = [], [], []

    def command(self, wrench: np.ndarray, state, k: int) -> tuple[float, float]:
        label = self.expert.label(state.pose, k)
        self.wrench.append(np.array(wrench, float))
        self.labels.append(label)
        decoded = self.decoder.command(wrench, state, k)
        beta = 1.0 if not self.decoder.ready else self.mix.beta
        if self._stretched(state, k):
            beta = 1.0
        self.expert_share.append(beta)
        v = beta * label[0] + (1.0 - beta) * decoded[0]
        w = beta * label[1] + (1.0 - beta) * decoded[1]
        n = self._noise()
        return v + n[0], w + n[1]

    def _stretched(self, state, k: int) -> bool:
        """Hysteresis on the arm's stretch (leader's hand to the robot's mount)."""
        stretch = math.hypot(self.track["x"][k] - state.x, self.track["y"][k] - state.y)
        if stretch > self.mix.takeover_m:
            self.taken_over = True
        elif stretch < self.mix.release_m:
            self.taken_over = False
        return self.taken_over

    def _noise(self) -> np.ndarray:
        if self._noisy:
            self.noise = self._a * self.noise + self._b * self._sigma * self.rng.standard_normal(2)
        return self.noise


def rollout(track: dict, handle, follower: MixedFollower, backend, shaper, rate_hz: float) -> tuple[pd.DataFrame, dict]:
    """(the rollout as a trial frame: time, Fx…Tz, v, omega, window; the run) of one leader."""
    run = run_follower(track, handle, follower, backend, shaper, rate_hz)
    n = len(follower.labels)
    frame = pd.DataFrame(np.asarray(follower.wrench, float).reshape(n, len(WRENCH)), columns=list(WRENCH))
    labels = np.asarray(follower.labels, float).reshape(n, 2)
    frame.insert(0, "time", np.arange(n) / float(rate_hz))
    frame["v"], frame["omega"] = labels[:, 0], labels[:, 1]
    frame["window"] = True  # the whole rollout: the states the loop visits are the point
    run["expert_share"] = float(np.mean(follower.expert_share)) if n else 1.0
    return frame, run
