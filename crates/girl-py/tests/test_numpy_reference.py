"""`girl.fit` (GB, PGIRL, Theorem 2 bound) and `girl.jacobian` (all five estimators) against an
independent NumPy implementation of the same formulas (numpy_reference.py, written from
docs/method.md §3, §4 and §6)."""

from __future__ import annotations

import numpy as np
import pytest

import girl
import numpy_reference as ref

# Relative agreement: both sides sum the same products in different orders (girl by chunks of
# episodes and steps, NumPy by BLAS blocks), so they differ at rounding level, ~1e-15 here.
RTOL = 1e-12


def close(ours, theirs, rtol=RTOL):
    ours, theirs = np.asarray(ours, dtype=float), np.asarray(theirs, dtype=float)
    assert ours.shape == theirs.shape
    scale = np.abs(theirs).max()
    assert np.abs(ours - theirs).max() <= rtol * scale, np.abs(ours - theirs).max() / scale


def dense_covariance(dim):
    """A fixed, non-diagonal SPD covariance, so that Σ⁻¹ in the score is exercised."""
    rng = np.random.default_rng(dim)
    m = rng.standard_normal((dim, dim))
    return (m @ m.T / dim + np.eye(dim)).tolist()


CASES = {
    "2-D, identity covariance": (2, [0.3, 0.7], None, 400),
    "5-D, Table 1 weights": (5, [0.0188, 0.2683, 0.0816, 0.5197, 0.1116], None, 300),
    "5-D, dense covariance": (5, [0.2] * 5, dense_covariance(5), 300),
    "20-D, uniform weights": (20, [0.05] * 20, None, 150),
}


def simulated(case):
    """A case's demonstrations, its policy spec (the case's covariance if it has one) and the
    reference's `fit` on them."""
    dim, weights, covariance, n = case
    sim = girl.simulate_lqr(dim, weights, n, 11, gamma=0.9, horizon=50)
    spec = dict(sim["policy"], covariance=covariance or sim["policy"]["covariance"])
    args = (sim["obs"], sim["acts"], sim["phi"], sim["episode_starts"])
    expected = ref.fit(*args, np.array(spec["theta"]), np.array(spec["covariance"]), 0.9)
    return args, spec, expected


@pytest.mark.parametrize("case", CASES.values(), ids=CASES.keys())
def test_fit_matches_the_numpy_reference(case):
    args, spec, expected = simulated(case)
    result = girl.fit(*args, girl.Policy(spec), gamma=0.9, estimator="gb", solver="pgirl")
    estimate = girl.jacobian(*args, spec, gamma=0.9, estimator="gb")
    close(result.jacobian, expected["jacobian"])
    close(result.stderr, expected["stderr"])
    close(estimate.covariances, expected["covariances"])
    close(result.weights, expected["weights"])
    assert result.diagnostics["projected"] == expected["projected"]
    bound = result.to_dict()["error_bound"]
    close(bound["epsilons"], expected["epsilons"])
    close(bound["inradius"], expected["inradius"])
    close(bound["bound_l2"], expected["bound_l2"])
    assert bound["informative"] == (expected["bound_l2"] < np.sqrt(2.0))
    dim = case[0]
    assert result.kept == list(range(dim)) and result.dropped == []


def test_the_cases_cover_an_informative_and_a_trivial_bound():
    """So that the comparison above checks both branches of §6.1, not one of them twice."""
    informative = [simulated(case)[2]["bound_l2"] < np.sqrt(2.0) for case in CASES.values()]
    assert any(informative) and not all(informative)


@pytest.mark.parametrize("estimator", ["r", "rb", "g", "gb", "enac"])
@pytest.mark.parametrize("dim", [2, 5])
def test_jacobian_matches_the_numpy_reference_for_every_estimator(estimator, dim):
    """D, standard errors and per-column covariances of §3.2–3.7, with a dense covariance so
    that Σ⁻¹ in the score matters."""
    sim = girl.simulate_lqr(dim, [1 / dim] * dim, 200, 5, gamma=0.9, horizon=40)
    spec = dict(sim["policy"], covariance=dense_covariance(dim))
    args = (sim["obs"], sim["acts"], sim["phi"], sim["episode_starts"])
    result = girl.jacobian(*args, spec, gamma=0.9, estimator=estimator)
    jacobian, stderr, covariances = ref.estimate(
        *args, np.array(spec["theta"]), np.array(spec["covariance"]), 0.9, estimator
    )
    close(result.jacobian, jacobian)
    close(result.stderr, stderr)
    close(result.covariances, covariances)
