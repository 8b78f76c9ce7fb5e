"""The LQR helpers and the estimators through the bindings, against independent truths: finite
differences of the exact values, the expert's optimality, the exact gradient within the
estimator's own standard errors."""

from __future__ import annotations

import numpy as np

import girl
from conftest import demo_args


def test_exact_jacobian_is_the_derivative_of_the_exact_values():
    gains = np.array([-0.4, -0.8, -0.6])
    for horizon in (50, "inf"):
        exact = girl.lqr_exact(3, gains, gamma=0.9, horizon=horizon)
        h = 1e-6
        fd = np.empty((3, 3))
        for p in range(3):
            e = np.zeros(3)
            e[p] = h
            up = girl.lqr_exact(3, gains + e, gamma=0.9, horizon=horizon)["values"]
            down = girl.lqr_exact(3, gains - e, gamma=0.9, horizon=horizon)["values"]
            fd[p] = (up - down) / (2 * h)
        np.testing.assert_allclose(exact["jacobian"], fd, rtol=1e-6, atol=1e-6)


def test_the_expert_zeroes_the_infinite_horizon_gradient_of_its_weights():
    w = np.array([0.2, 0.3, 0.5])
    gains = girl.lqr_expert(3, w, gamma=0.9)
    d = girl.lqr_exact(3, gains, gamma=0.9, horizon="inf")["jacobian"]
    assert np.linalg.norm(d @ w) < 1e-9 * np.linalg.norm(d)
    # ... and not the gradient of other weights.
    assert np.linalg.norm(d @ np.array([0.6, 0.2, 0.2])) > 1e-3 * np.linalg.norm(d)


def test_estimated_jacobian_agrees_with_the_exact_one_within_its_stderr():
    w = [0.3, 0.7]
    demos = girl.simulate_lqr(2, w, 2000, 3, gamma=0.9)
    gains = np.array(demos["policy"]["theta"])
    exact = girl.lqr_exact(2, gains, gamma=0.9, horizon=50)["jacobian"]
    for estimator in ("g", "gb", "rb"):
        est = girl.jacobian(*demo_args(demos), demos["policy"], gamma=0.9, estimator=estimator)
        z = np.abs(est.jacobian - exact) / est.stderr
        # Four entries, each within 4.5 standard errors (two-sided p ~ 7e-6 each).
        assert z.max() < 4.5, (estimator, z)
