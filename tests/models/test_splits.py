import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.models.splits import split_indices

TRIALS = np.repeat(np.arange(20), 50)


def test_trial_split_keeps_trials_apart_and_covers_everything():
    s = split_indices(TRIALS, "trial", test=0.2, val=0.2, seed=1)
    sets = [set(TRIALS[i]) for i in (s.train, s.val, s.test)]
    assert sets[0].isdisjoint(sets[1]) and sets[0].isdisjoint(sets[2]) and sets[1].isdisjoint(sets[2])
    assert len(sets[2]) == 4 and len(sets[1]) == 3 and len(sets[0]) == 13
    assert sorted(np.concatenate([s.train, s.val, s.test])) == list(range(len(TRIALS)))
    again = split_indices(TRIALS, "trial", seed=1)
    np.testing.assert_array_equal(again.test, s.test)


def test_kfold_tests_every_trial_exactly_once():
    tested = np.concatenate([TRIALS[split_indices(TRIALS, "kfold", folds=5, fold=k).test] for k in range(5)])
    assert sorted(set(tested)) == list(range(20)) and len(tested) == len(TRIALS)


def test_thesis_split_mixes_samples_of_a_trial_across_sets():
    s = split_indices(TRIALS, "thesis", test=0.2, val=0.2, seed=0)
    assert len(s.test) == 200 and len(s.val) == 160
    assert set(TRIALS[s.test]) & set(TRIALS[s.train])  # the leak this protocol has


def test_too_few_trials_is_an_empty_split_error():
    with pytest.raises(HhiError, match="the val set is empty"):
        split_indices(np.repeat([0, 1], 10), "trial")
    with pytest.raises(HhiError, match="expected one of trial, kfold, thesis"):
        split_indices(TRIALS, "random")
