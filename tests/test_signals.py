"""hhi_ml.signals: the one zero-phase Butterworth low-pass of the readers and of Q2, against closed forms.

A digital Butterworth filter designed by the bilinear transform (scipy's ``butter``) has the gain
|H(f)|² = 1 / (1 + (tan(π f / fs) / tan(π fc / fs))^(2n)); forward and back it applies |H|² with no
phase shift — so a sine at the cutoff comes out at half its amplitude, in phase.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from hhi_ml.importers.timebase import Clock, UniformSignal
from hhi_ml.study import follower_signals


@pytest.fixture()
def signals():
    # imported here, not at the top: before the helper existed, what fails is its absence, test by test
    return importlib.import_module("hhi_ml.signals")


def _through(lowpass, f_hz: float, rate_hz: float):
    """Amplitude and phase (rad) of a unit sine at ``f_hz`` after the filter, fitted away from the ends."""
    t = np.arange(int(40 * rate_hz)) / rate_hz
    y = lowpass(np.sin(2 * np.pi * f_hz * t)[:, None])[:, 0]
    middle = slice(len(t) // 4, 3 * len(t) // 4)
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)])[middle]
    (s, c), *_ = np.linalg.lstsq(basis, y[middle], rcond=None)
    return float(np.hypot(s, c)), float(np.arctan2(c, s))


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize("f_hz", [1.0, 5.0, 10.0, 20.0, 35.0])
def test_a_sine_keeps_its_phase_and_loses_the_squared_butterworth_gain(signals, order, f_hz):
    rate, cutoff = 200.0, 10.0
    gain, phase = _through(lambda x: signals.lowpass(x, rate, cutoff, order), f_hz, rate)
    ratio = np.tan(np.pi * f_hz / rate) / np.tan(np.pi * cutoff / rate)
    assert gain == pytest.approx(1 / (1 + ratio ** (2 * order)), abs=2e-3)
    if gain > 0.05:  # a phase is measurable only where something passes
        assert abs(phase) < 1e-3  # zero-phase: nothing to bias a lag or a dead time


def test_at_the_cutoff_half_the_amplitude_passes(signals):
    gain, _ = _through(lambda x: signals.lowpass(x, 1000.0, 40.0, 4), 40.0, 1000.0)
    assert gain == pytest.approx(0.5, abs=1e-3)


def test_a_dropout_stays_where_it_was_and_a_steady_signal_stays_steady(signals):
    x = np.full((400, 3), 2.5)
    x[100:110, 0] = np.nan
    x[:, 2] = np.nan  # a channel never recorded
    out = signals.lowpass(x, 100.0, 5.0, 4)
    assert np.array_equal(np.isnan(out), np.isnan(x))
    assert np.allclose(out[:, :2][~np.isnan(x[:, :2])], 2.5, atol=1e-9)  # gain 1 at 0 Hz
    assert np.isnan(x[100:110, 0]).all()  # the input is not touched


def test_nothing_to_filter_gives_the_values_back_as_a_copy(signals):
    x = np.random.default_rng(0).normal(size=(100, 2))
    for cutoff, rows in ((None, 100), (0.0, 100), (50.0, 100), (60.0, 100), (5.0, 26)):
        out = signals.lowpass(x[:rows], 100.0, cutoff, 4)
        assert np.array_equal(out, x[:rows]) and out is not x and not np.shares_memory(out, x)
    assert not np.array_equal(signals.lowpass(x[:27], 100.0, 5.0, 4), x[:27])  # 3 (2·4 + 1) rows: filtered
    assert np.array_equal(signals.lowpass(x[:40], 100.0, 5.0, 4, min_samples=41), x[:40])


def test_the_readers_and_q2_design_their_filters_through_the_one_helper(signals, monkeypatch):
    asked = []
    design = signals._design
    monkeypatch.setattr(signals, "_design", lambda *a: asked.append(a) or design(*a))
    clock = Clock(0.0, 1e-3, 2000)
    UniformSignal.prepare(clock, np.random.default_rng(1).normal(size=(2000, 6)), 100.0)  # 1 kHz → 100 Hz
    follower_signals.lowpass(np.zeros((500, 2)), 5.0, 100.0)
    follower_signals.step_frequency([np.random.default_rng(2).normal(size=1000)], 100.0)
    assert asked[0] == (4, 40.0, 1000.0, "lowpass")  # the importers' anti-alias: order 4 at 0.4 × the grid's rate
    assert (2, 5.0, 100.0, "lowpass") in asked  # Q2's prefilter: order 2
    assert (2, (1.0, 4.0), 100.0, "bandpass") in asked  # the gait's band


def test_q2_filters_from_16_samples_and_returns_shorter_ones_unfiltered():
    x = np.random.default_rng(3).normal(size=(16, 2))
    assert np.array_equal(follower_signals.lowpass(x[:15], 5.0, 100.0), x[:15])
    assert not np.array_equal(follower_signals.lowpass(x, 5.0, 100.0), x)
    assert np.array_equal(follower_signals.lowpass(x, None, 100.0), x)
