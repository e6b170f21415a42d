"""The floor: a decoder no better than the training mean (or below retrain.min_r2) is registered, never promoted."""

from __future__ import annotations

import numpy as np
import pytest

from hhi_ml.config import compose, to_primitive
from hhi_ml.errors import HhiError
from hhi_ml.models.baselines import LaggedRidge
from hhi_ml.tracking import registry

from retrain_helpers import FAST, retrain, take


def _client(store):
    return registry.client(store[0].split("=", 1)[1])


def _mirrored(monkeypatch, outputs=slice(None)):
    """Ridge fits, then its weights are negated for ``outputs``: a decoder that turns left when it
    should turn right (as with a sensor mounted the other way round), with R² near −3 there."""
    fit = LaggedRidge.fit

    def mirrored_fit(self, X, Y):
        fit(self, X, Y)
        self.coef_[outputs], self.intercept_[outputs] = -self.coef_[outputs], -self.intercept_[outputs]
        return self

    monkeypatch.setattr(LaggedRidge, "fit", mirrored_fit)


def test_a_first_decoder_worse_than_the_mean_is_kept_and_a_good_one_promoted(cohort, store, tmp_path, monkeypatch):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    with monkeypatch.context() as patch:
        _mirrored(patch)
        summary, _ = retrain(ds, store, *FAST)
    assert summary.lists() == {"trained": ["P01"], "promoted": [], "kept": ["P01"], "failed": [], "unchanged": []}
    outcome = summary.outcomes[0]
    details = outcome.details
    assert details["test_r2_v"] < -2 and details["test_r2_omega"] < -2  # measured: −3.17 and −2.58
    assert details["baseline_r2_v"] > details["test_r2_v"] and details["baseline_r2_omega"] > details["test_r2_omega"]
    assert "below the floor" in outcome.reason and "≤ the training mean's" in outcome.reason
    cl = _client(store)
    assert registry.production(cl, "decoder-P01") is None  # nothing to drive with: `serve participant=P01` refuses
    assert cl.get_model_version("decoder-P01", "1").tags["decision"] == "kept"

    again, _ = retrain(ds, store, *FAST)  # the same data: judged already, not a new version every hour
    assert again.lists()["unchanged"] == ["P01"] and "kept" in again.outcomes[0].reason
    fixed, _ = retrain(ds, store, *FAST, "retrain.force=[P01]")  # the recipe fixed: a good first decoder
    assert fixed.lists()["promoted"] == ["P01"] and "above the floor" in fixed.outcomes[0].reason
    good = fixed.outcomes[0].details
    assert good["test_r2_v"] > max(0.5, good["baseline_r2_v"]) and good["test_r2_omega"] > max(0.5, good["baseline_r2_omega"])
    assert str(registry.production(cl, "decoder-P01").version) == "2"


def test_retrain_min_r2_holds_back_a_decoder_that_only_beats_the_mean(cohort, store, tmp_path):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    summary, _ = retrain(ds, store, *FAST, "retrain.min_r2=0.95")  # ridge on P01: v 0.67, ω 0.85 held out
    assert summary.lists()["kept"] == ["P01"] and registry.production(_client(store), "decoder-P01") is None
    assert "v R² 0.67" in summary.outcomes[0].reason and "< retrain.min_r2=0.95" in summary.outcomes[0].reason


def test_every_output_must_clear_the_floor(cohort, tmp_path, monkeypatch):
    """v well decoded does not rescue an ω worse than the mean: each output drives the robot."""
    from hhi_ml.retrain.champion import judge, mean_baseline
    from hhi_ml.training import train_decoder

    _mirrored(monkeypatch, outputs=slice(1, 2))  # ω mirrored, v left as fitted
    cfg = compose("train", [f"dataset.dir={cohort}", "data.participant=P01", "model=ridge", "tracking.log_plots=false"])
    result = train_decoder(cfg, track=False)
    baseline = mean_baseline(result.decoder, result.datamodule.train)
    verdict = judge(result.decoder, str(cohort), "P01", to_primitive(cfg.data.split), baseline_decoder=baseline,
                    min_r2=0.2)
    assert result.metrics["test_r2_v"] > 0.5 and result.metrics["test_r2_omega"] < verdict.baseline["omega"]
    assert not verdict.promote and "omega R²" in verdict.reason and "v R²" not in verdict.reason
    # the baseline predicts the mean of the training targets, scored on the challenger's own test samples
    test, train = result.datamodule.test, result.datamodule.train
    assert verdict.tags["heldout_samples"] == len(test)
    np.testing.assert_allclose(baseline.predict(test.inputs), np.broadcast_to(train.targets.mean(axis=0), test.targets.shape),
                               rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("value", ["abc", "1.5", ".nan"])
def test_a_bad_min_r2_names_the_key(cohort, store, tmp_path, value):
    ds = take(cohort, tmp_path / "ds", ["P01"])
    with pytest.raises(HhiError, match=r"retrain\.min_r2=.*expected a held-out R² ≤ 1"):
        retrain(ds, store, *FAST, f"retrain.min_r2={value}")
