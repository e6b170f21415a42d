"""Input at any rate to the decoder's rate: pass-through, the low-pass's known response, gaps."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hhi_ml.errors import HhiError
from hhi_ml.live.resample import Resampler


def _push_all(rs, x, gaps=None, chunk=7):
    outs, idx = [], []
    gaps = np.zeros(len(x), np.int64) if gaps is None else gaps
    for i in range(0, len(x), chunk):  # in uneven batches, as datagrams arrive
        y, j, _ = rs.push(x[i:i + chunk], gaps[i:i + chunk])
        outs.append(y)
        idx.append(j + i)
    return np.concatenate(outs), np.concatenate(idx)


def test_same_rate_passes_samples_through_untouched():
    x = np.random.default_rng(0).normal(size=(50, 6))
    rs = Resampler(100, 100)
    y, idx = _push_all(rs, x)
    assert rs.passthrough and rs.delay_s == 0.0
    np.testing.assert_array_equal(y, x)
    np.testing.assert_array_equal(idx, np.arange(50))


def test_decimation_counts_and_phase_for_integer_and_fractional_ratios():
    for rate_in, n, expected in ((1000, 1000, 100), (7000, 7000, 100), (1000, 999, 100), (120, 1200, 1000)):
        rs = Resampler(rate_in, 100, cutoff_hz=25 if rate_in > 120 else 20)
        y, idx = _push_all(rs, np.ones((n, 6)), chunk=13)
        assert len(y) == expected, (rate_in, n, len(y))
        if rate_in == 1000:
            np.testing.assert_array_equal(idx, np.arange(0, 1000, 10))  # the first sample at once, then every 10th


def test_low_pass_matches_the_butterworth_it_documents():
    fs, t = 1000.0, np.arange(4000) / 1000.0
    slow, fast = np.sin(2 * np.pi * 1.0 * t), np.sin(2 * np.pi * 210.0 * t)  # 210 Hz would alias to 10 Hz at 100 Hz
    x = np.column_stack([slow + fast] * 6)
    rs = Resampler(fs, 100)
    y, idx = _push_all(rs, x)
    sos = signal.butter(4, 25.0, fs=fs, output="sos")
    expected = signal.sosfilt(sos, x, axis=0, zi=signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :])[0]
    np.testing.assert_allclose(y, expected[idx], atol=1e-12)  # causal: exactly the filter, sampled
    steady = slice(100, None)
    residual = y[steady, 0] - np.sin(2 * np.pi * (t[idx][steady] - rs.delay_s))
    assert np.abs(residual).max() < 0.01  # the 1 Hz wrench passes (delayed by the stated group delay)
    assert rs.delay_s == pytest.approx(2.613 / (2 * np.pi * 25), rel=0.02)  # a 4th-order Butterworth's DC group delay


def test_lost_samples_are_held_so_time_stays_true():
    x = np.arange(100, dtype=float)[:, None].repeat(6, axis=1)
    keep = np.ones(100, bool)
    keep[[10, 11, 12, 50]] = False  # four records lost
    gaps = np.zeros(100, np.int64)
    gaps[13], gaps[51] = 3, 1
    rs = Resampler(100, 100, max_fill=5)
    y, idx, restart = rs.push(x[keep], gaps[keep])
    assert len(y) == 100 and restart is None  # one output per sample period, lost ones included
    expected = np.arange(100, dtype=float)
    expected[[10, 11, 12]], expected[50] = 9, 49  # the last value held over the loss
    np.testing.assert_array_equal(y[:, 0], expected)


def test_a_long_gap_restarts_the_filter_and_says_where():
    rs = Resampler(1000, 100, max_fill=20)
    x = np.ones((200, 6))
    gaps = np.zeros(200, np.int64)
    gaps[120] = 500  # half a second lost
    y, idx, restart = rs.push(x * 3.0, gaps)
    assert restart is not None and idx[restart] >= 120
    assert np.allclose(y, 3.0)  # started at rest on the new value, no step from a stale state


def test_input_slower_than_the_decoder_is_refused():
    with pytest.raises(HhiError, match="slower than the decoder"):
        Resampler(50, 100)
    with pytest.raises(HhiError, match="cutoff_hz"):
        Resampler(1000, 100, cutoff_hz=60)


def test_a_restart_marked_in_the_gaps_starts_the_filter_afresh_on_that_sample():
    from hhi_ml.live import batch

    restart_gap = getattr(batch, "RESTART", -1)  # a gap < 0: the sensor began a new stream there
    for rate_in in (1000, 100):  # filtered, and passed through
        rs = Resampler(rate_in, 100, max_fill=20)
        x = np.vstack([np.full((120, 6), 1.0), np.full((80, 6), 5.0)])
        gaps = np.zeros(200, np.int64)
        gaps[120] = restart_gap
        y, idx, restart = rs.push(x, gaps)
        assert restart is not None and idx[restart] == 120, rate_in  # the new stream's first sample, reported
        assert len(idx) == len(set(idx.tolist())) and (np.diff(idx) > 0).all()  # nothing repeated to fill a "gap"
        np.testing.assert_allclose(y[restart:], 5.0, rtol=1e-12)  # at rest on the new stream: no step through the old state
        np.testing.assert_allclose(y[:restart], 1.0)
