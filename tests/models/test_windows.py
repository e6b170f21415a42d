import numpy as np
import pandas as pd
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.models.windows import make_windows, ms_to_samples, resolve_inputs


def _frame(lengths=(50, 60), rate=100.0):
    parts = []
    for trial, n in enumerate(lengths, start=1):
        k = np.arange(n, dtype=float)
        parts.append(pd.DataFrame({"block": 1, "trial": trial, "time": k / rate, "Fx": 1000 * trial + k,
                                   "Fz": -(1000 * trial + k), "v": 1000 * trial + k, "window": True}))
    return pd.concat(parts, ignore_index=True)


def test_known_delay_and_history_line_up_exactly():
    frame = _frame()
    w = make_windows(frame, ("Fx", "Fz"), ("v",), delay=7, history=4)
    # target v at sample t is 1000·trial + t; its window holds Fx at t-7-3 … t-7
    np.testing.assert_array_equal(w.inputs[:, -1, 0], w.targets[:, 0] - 7)
    np.testing.assert_array_equal(w.inputs[:, 0, 0], w.targets[:, 0] - 10)
    np.testing.assert_array_equal(w.inputs[:, :, 1], -w.inputs[:, :, 0])
    assert len(w) == (50 - 10) + (60 - 10)


def test_windows_never_cross_a_trial_boundary():
    w = make_windows(_frame(), ("Fx",), ("v",), delay=5, history=20)
    trial_of_input = w.inputs[:, :, 0] // 1000
    trial_of_target = w.targets[:, 0] // 1000
    assert (trial_of_input == trial_of_target[:, None]).all()


def test_learning_window_selects_targets_only():
    frame = _frame()
    frame.loc[frame["time"] < 0.3, "window"] = False
    w = make_windows(frame, ("Fx",), ("v",), delay=0, history=1)
    assert (w.time >= 0.3 - 1e-9).all()
    everything = make_windows(frame, ("Fx",), ("v",), delay=0, history=1, learning_window=False)
    assert len(everything) == len(frame)


def test_errors_name_what_is_wrong():
    frame = _frame()
    with pytest.raises(HhiError, match="no column Tq in the dataset"):
        make_windows(frame, ("Fx", "Tq"), ("v",), 0, 1)
    with pytest.raises(HhiError, match="longer than block 1 trial 1 \\(50 samples\\)"):
        make_windows(frame, ("Fx",), ("v",), delay=45, history=6)
    with pytest.raises(HhiError, match="expected a subset"):
        resolve_inputs("diagonal")
    assert resolve_inputs("planar") == ("Fx", "Fz", "Ty")


def test_delay_in_samples_follows_the_sample_rate():
    assert ms_to_samples(100, 100.0) == 10
    assert ms_to_samples(100, 120.0) == 12
    assert ms_to_samples(0, 120.0) == 0
