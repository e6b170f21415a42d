import numpy as np
from sklearn.metrics import mean_absolute_error, mean_squared_error, r2_score

from hhi_ml.metrics import r2, regression_metrics


def test_metrics_match_closed_forms_and_sklearn():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(200, 2))
    p = y + rng.normal(scale=0.5, size=y.shape)
    m = regression_metrics(y, p, ("v", "omega"))
    assert np.isclose(m["test_r2_v"], r2_score(y[:, 0], p[:, 0]))
    assert np.isclose(m["test_mse_omega"], mean_squared_error(y[:, 1], p[:, 1]))
    assert np.isclose(m["test_mae_v"], mean_absolute_error(y[:, 0], p[:, 0]))
    # the mean predictor scores exactly 0; a perfect one exactly 1; an anti-correlated one < 0
    np.testing.assert_allclose(r2(y, np.tile(y.mean(0), (200, 1))), 0.0, atol=1e-12)
    np.testing.assert_allclose(r2(y, y), 1.0)
    assert (r2(y, -y) < 0).all()
