import numpy as np

from hhi_ml.models.baselines import Admittance, LaggedRidge, MeanBaseline


def _first_order(force, M, D, dt):
    """Exact discretisation of M v' + D v = F with the force held over each step."""
    a = np.exp(-D / M * dt)
    v = np.zeros_like(force)
    for k in range(1, len(force)):
        v[k] = a * v[k - 1] + (1 - a) * force[k] / D
    return v


def test_admittance_recovers_a_known_mass_damper():
    rng = np.random.default_rng(0)
    dt, M, D = 0.01, 6.0, 20.0  # T = M / D = 0.3 s
    force = np.repeat(rng.normal(10, 5, 400), 10)  # piecewise-constant pushes
    v = _first_order(force, M, D, dt)
    h = 150
    X = np.lib.stride_tricks.sliding_window_view(force, h)[:, :, None]
    Y = v[h - 1:, None]
    model = Admittance({0: 0}, dt=dt, taus=np.geomspace(0.05, 1.0, 200)).fit(X, Y)
    params = model.physical(x_std=np.array([1.0]), y_std=np.array([1.0]))[0]
    assert abs(params["tau_s"] - 0.3) < 0.01
    assert abs(params["damping"] - D) / D < 0.02
    assert abs(params["inertia"] - M) / M < 0.05
    restored = Admittance({0: 0}, dt=dt).load_state(model.state())
    np.testing.assert_array_equal(restored.predict(X), model.predict(X))


def test_ridge_recovers_lag_weights_and_mean_predicts_the_mean():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(2000, 3, 2))
    w = np.array([[0.5, -1.0], [0.0, 2.0], [1.5, 0.25]])
    Y = (X * w).sum(axis=(1, 2))[:, None] + 0.3
    ridge = LaggedRidge(alpha=1e-6).fit(X, Y)
    np.testing.assert_allclose(ridge.coef_.reshape(3, 2), w, atol=1e-4)
    np.testing.assert_allclose(ridge.intercept_, 0.3, atol=1e-4)
    mean = MeanBaseline().fit(X, Y)
    np.testing.assert_allclose(mean.predict(X[:5]), np.full((5, 1), Y.mean()))
