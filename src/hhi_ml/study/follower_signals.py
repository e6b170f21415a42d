"""The follower's signals for Q2's dead time (:mod:`hhi_ml.study.dead_time`): its body's speed and
turn rate, the wrench turned into its frame, and the gait model whose surge is partialled out.

**Gait.** At a constant walk ratio (step length over step frequency, nearly constant in adults
over everyday speeds) the step frequency grows with √speed, so the step's phase is
2π f₁.₂ ∫ √(u / 1.2) dt with f₁.₂ the frequency at 1.2 m/s, and the surge's size grows with the
speed; f₁.₂ is the one the speeds' 1–4 Hz oscillation fits best. Overlapping windows let the
phase and size drift (stride-to-stride variability, a mis-fitted f₁.₂).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import sosfiltfilt

from hhi_ml import signals

G_REF = 1.2  # m/s: the speed a step frequency is quoted at
ORDER = 2  # of every Butterworth filter here (the prefilter, the gait's 1–4 Hz band), as Q2 has always used


def lowpass(values: np.ndarray, hz: float | None, rate_hz: float) -> np.ndarray:
    """Q2's zero-phase low-pass (:func:`hhi_ml.signals.lowpass`; unfiltered below 16 samples)."""
    return signals.lowpass(values, rate_hz, hz, ORDER, min_samples=16)


def _gait_clock(speed: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """∫√(u/1.2) dt and the amplitude min(u/1.2, 1.3), u the speed below the step (1 Hz low-pass)."""
    u = np.maximum(lowpass(np.asarray(speed, float), 1.0, rate_hz), 0.0)
    return np.cumsum(np.sqrt(u / G_REF)) / rate_hz, np.minimum(u / G_REF, 1.3)


def gait_regressors(speed: np.ndarray, rate_hz: float, step_hz: float, segment_s: float = 3.0,
                    harmonics=(1, 2)) -> np.ndarray:
    """The step's surge as columns to partial out of the speed: at a constant walk ratio the step
    frequency grows with √speed (``step_hz`` at 1.2 m/s) and the surge with the speed; cos and sin
    of h·phase × amplitude, each under overlapping triangular windows of ``segment_s`` (so the
    phase and size may drift slowly)."""
    clock, amp = _gait_clock(speed, rate_hz)
    phase = 2 * np.pi * step_hz * clock
    t = np.arange(len(phase)) / rate_hz
    windows = [np.clip(1 - np.abs(t - c) / segment_s, 0, None) for c in np.arange(0.0, t[-1] + segment_s, segment_s)]
    base = [amp * f(h * phase) for h in harmonics for f in (np.cos, np.sin)]
    return np.column_stack([w * b for w in windows for b in base])


def step_frequency(speeds: list[np.ndarray], rate_hz: float, band=(1.4, 2.6)) -> float:
    """The step frequency at 1.2 m/s whose gait model explains most of the speeds' 1–4 Hz oscillation."""
    sos = signals.butterworth(ORDER, (1.0, min(4.0, 0.45 * rate_hz)), rate_hz, "bandpass")
    data = [(*_gait_clock(y, rate_hz), sosfiltfilt(sos, y)) for y in speeds]

    def explained(f):
        total = 0.0
        for clock, amp, narrow in data:
            q = np.stack([amp * np.cos(2 * np.pi * f * clock), amp * np.sin(2 * np.pi * f * clock)])
            qy, qq = q @ narrow, q @ q.T
            total += float(qy @ np.linalg.solve(qq + 1e-12 * np.eye(2), qy))  # power of the LS fit
        return total

    coarse = np.arange(band[0], band[1] + 1e-9, 0.02)
    f0 = coarse[int(np.argmax([explained(f) for f in coarse]))]
    fine = np.arange(f0 - 0.02, f0 + 0.02 + 1e-9, 0.002)
    return float(fine[int(np.argmax([explained(f) for f in fine]))])


def body_motion(x, y, heading, rate_hz: float) -> np.ndarray:
    """Speed along the (smoothed) heading and turn rate, (n, 2), by central differences (unfiltered)."""
    psi = np.unwrap(np.asarray(heading, float))
    dx, dy, dpsi = (np.gradient(np.asarray(a, float), 1.0 / rate_hz) for a in (x, y, psi))
    smooth = lowpass(psi, 5.0, rate_hz)
    return np.column_stack([dx * np.cos(smooth) + dy * np.sin(smooth), dpsi])


def follower_wrench(wrench, handle_heading, body_heading, rate_hz: float, frame_hz: float = 1.0) -> np.ndarray:
    """[forward, lateral, *rest]: the sensor's planar force (columns 2 = z forward, 0 = x left) turned
    into the body's frame by the heading difference (low-passed), the other columns as they are."""
    w = np.asarray(wrench, float)
    delta = lowpass(np.asarray(handle_heading, float) - np.asarray(body_heading, float), frame_hz, rate_hz)
    c, s = np.cos(delta), np.sin(delta)
    return np.column_stack([w[:, 2] * c - w[:, 0] * s, w[:, 2] * s + w[:, 0] * c, w[:, 1], w[:, 3:]])
