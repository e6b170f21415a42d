"""Device clocks and resampling against closed forms."""

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.importers.timebase import Clock, UniformSignal, check_stamps, fit_clock, grid, unwrap_nan


def test_fit_clock_recovers_the_device_rate_through_host_jitter():
    rng = np.random.default_rng(0)
    k = np.arange(20000)
    stamps = 5.0 + k / 1000.3 + rng.uniform(-0.004, 0.004, k.size)  # ±4 ms host jitter
    stamps[::997] += 0.02  # occasional late stamps
    clock = fit_clock(stamps, "log")
    assert clock.rate_hz == pytest.approx(1000.3, rel=1e-5)
    assert clock.t0 == pytest.approx(5.0, abs=2e-4)
    assert 0.001 < clock.jitter_rms_s < 0.004


def test_fit_clock_names_the_line_of_a_broken_record():
    stamps = np.arange(1000) / 100.0
    stamps[600:603] += 0.5  # three stamps far out of place, the record carrying on after them: not a gap
    with pytest.raises(HhiError, match=r"log: line 603: time stamp .* off the device's uniform clock"):
        fit_clock(stamps, "log", lines=np.arange(1000) + 3)


def test_a_jump_of_whole_periods_is_dropped_samples_not_a_broken_record():
    stamps = np.arange(1000) / 100.0
    stamps[600:] += 0.5  # 50 samples dropped: the record jumps and carries on 0.5 s later
    clock = fit_clock(stamps, "log", lines=np.arange(1000) + 3)
    assert clock.gaps == ((600, 50, 603),) and clock.n == 1050
    assert clock.times[clock.index] == pytest.approx(stamps, abs=1e-9)
    gaps = clock.describe()["gaps"]
    assert gaps == {"count": 1, "missing_samples": 50, "longest_samples": 50,
                    "at": [{"at_s": 6.0, "samples": 50, "line": 603}]}
    filled = clock.expand(np.arange(1000.0))
    assert np.isnan(filled[600:650]).all() and filled[650] == 600.0


def test_a_clock_jump_longer_than_the_record_is_refused():
    stamps = np.arange(100) / 100.0
    stamps[50:] += 3600.0  # the host clock reset by an hour: not 360000 dropped samples
    with pytest.raises(HhiError, match=r"log: sample 50: time jumps 3600.01 s, more than the whole record"):
        fit_clock(stamps, "log")


def test_check_stamps_accepts_a_coarse_clocks_repeats_and_refuses_going_back():
    t = np.floor(np.arange(100) / 1000.0 * 64) / 64  # a 1 kHz DAQ on a 64 Hz clock: each stamp ~16 times
    check_stamps(t, "f")
    with pytest.raises(HhiError, match=r"f: line 2: time 0 s repeats 0 s; expected times strictly increasing"):
        check_stamps(t, "f", lines=np.arange(100) + 1, strict=True)
    t = np.arange(10) / 10.0
    t[6] = 0.2
    with pytest.raises(HhiError, match=r"sample 6: time 0.2 s goes back from 0.5 s; expected times never going back"):
        check_stamps(t, "f")
    t[6] = np.nan
    with pytest.raises(HhiError, match=r"f: line 7: time stamp missing"):
        check_stamps(t, "f", lines=np.arange(10) + 1)


def test_going_back_within_a_coarse_clocks_tick_is_its_reading_not_a_fault():
    t = np.floor(np.arange(200) / 1000.0 * 64) / 64
    t[50] -= 0.5 / 64  # half a tick back: the order within a tick is the sample index's
    check_stamps(t, "f")
    t[50] -= 1.0 / 64  # one and a half ticks back
    with pytest.raises(HhiError, match=r"sample 50: time .* goes back from"):
        check_stamps(t, "f")


def test_no_stamps_needs_a_rate():
    assert fit_clock(None, "x", rate_hz=120.0, n=5).times == pytest.approx(np.arange(5) / 120.0)
    with pytest.raises(HhiError, match="no time stamps and no rate"):
        fit_clock(None, "x", n=5)


@pytest.mark.parametrize("rate", [50.0, 120.0, 1000.0])
def test_resampling_a_slow_sine_to_100_hz_is_exact(rate):
    clock = Clock(0.0, 1 / rate, int(20 * rate))
    f = 1.3  # Hz, far inside every band
    values = np.sin(2 * np.pi * f * clock.times)
    t = grid(1.0, 19.0, 100.0)
    out = UniformSignal.prepare(clock, values, 100.0).at(t)[:, 0]
    # linear interpolation's error bound (2πf h)²/8; the low-pass passes 1.3 Hz untouched
    bound = (2 * np.pi * f / rate) ** 2 / 8
    assert np.max(np.abs(out - np.sin(2 * np.pi * f * t))) <= bound * 1.01 + 2e-4


def test_decimation_filters_what_the_grid_cannot_carry():
    clock = Clock(0.0, 1e-3, 20000)
    tone = np.sin(2 * np.pi * 70.0 * clock.times)  # above the 50 Hz Nyquist of 100 Hz: would alias to 30 Hz
    t = grid(1.0, 19.0, 100.0)
    filtered = UniformSignal.prepare(clock, tone, 100.0).at(t)[:, 0]
    naive = np.interp(t, clock.times, tone)
    assert np.std(naive) > 0.5  # plain interpolation folds the tone into the grid
    assert np.std(filtered) < 0.02  # the anti-alias low-pass (40 Hz, 4th order, zero phase) removes it


def test_the_grid_of_the_devices_own_samples_is_read_exactly_and_nan_stays_nan():
    clock = Clock(0.0, 0.01, 50)
    values = np.arange(50.0)
    values[10:13] = np.nan
    sig = UniformSignal.prepare(clock, values, 100.0)
    out = sig.at(grid(0.0, 0.49, 100.0))[:, 0]
    assert np.array_equal(out[~np.isnan(out)], values[~np.isnan(values)])
    half = sig.at(np.array([0.095, 0.125, 0.135, 0.6]))[:, 0]
    assert np.isnan(half[0]) and np.isnan(half[1]) and half[2] == pytest.approx(13.5) and np.isnan(half[3])


def test_unwrap_keeps_nan():
    a = np.array([3.0, -3.0, np.nan, 3.1])
    out = unwrap_nan(a)
    assert np.isnan(out[2]) and out[1] == pytest.approx(-3.0 + 2 * np.pi)
