"""The bindings give the `girl` command's numbers, bit for bit, on the same input."""

from __future__ import annotations

import json

import numpy as np
import pytest

import girl
from conftest import demo_args, savez, write_policy

ESTIMATORS = ["r", "rb", "g", "gb", "enac"]


def assert_same_json(a, b):
    """Equal records, floats compared bit for bit (JSON round-trips every f64 exactly)."""
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_simulate_lqr_writes_what_the_command_writes(lqr2, cli):
    ours = girl.simulate_lqr(2, [0.3, 0.7], 300, 7, gamma=0.9)
    theirs = girl.read_demos(lqr2["csv"])
    for key in ("obs", "acts", "phi", "episode_starts", "terminal"):
        assert ours[key].dtype == theirs[key].dtype, key
        np.testing.assert_array_equal(ours[key], theirs[key], err_msg=key)
    assert ours["obs"].shape == (300 * 50, 2)
    assert ours["policy"] == json.loads(lqr2["policy_file"].read_text())
    assert ours["gamma"] == 0.9


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_jacobian_equals_the_command_on_the_same_file(lqr2, cli, estimator):
    record = cli.json(
        "jacobian", "--demos", lqr2["csv"], "--policy", lqr2["policy_file"],
        "--estimator", estimator, "--gamma", 0.9,
    )
    demos = girl.read_demos(lqr2["csv"])
    policy = json.loads(lqr2["policy_file"].read_text())
    result = girl.jacobian(*demo_args(demos), policy, gamma=0.9, estimator=estimator,
                           terminal=demos["terminal"])
    assert_same_json(result.to_dict(), record)
    # The arrays are the record's numbers, not a re-computation.
    np.testing.assert_array_equal(result.jacobian, np.array(record["jacobian"]))
    np.testing.assert_array_equal(result.stderr, np.array(record["stderr"]))
    assert result.n_episodes == 300 and result.estimator == estimator
    d, q = result.jacobian.shape
    assert result.covariances.shape == (q, d, d)


def test_arrays_written_by_numpy_savez_round_trip(tmp_path, cli):
    """np.savez of arrays in other dtypes and orders: the command on the file and the bindings
    on the same arrays in memory agree bit for bit, and read_demos gives the arrays back."""
    sim = girl.simulate_lqr(3, [0.2, 0.3, 0.5], 40, 11, gamma=0.95, horizon=20)
    demos = {
        "obs": np.asfortranarray(sim["obs"].astype(np.float32)),
        "acts": sim["acts"],
        "phi": sim["phi"][:, ::-1][:, ::-1],  # a non-contiguous view with the same values
        "episode_starts": sim["episode_starts"].astype(np.int32),
        "terminal": np.zeros(40, dtype=np.int64),
    }
    path = savez(tmp_path / "demos.npz", demos)
    policy_file = write_policy(tmp_path / "policy.json", sim["policy"])
    back = girl.read_demos(path)
    np.testing.assert_array_equal(back["obs"], demos["obs"].astype(np.float64))
    np.testing.assert_array_equal(back["acts"], demos["acts"])
    np.testing.assert_array_equal(back["phi"], demos["phi"])
    np.testing.assert_array_equal(back["episode_starts"], demos["episode_starts"])
    np.testing.assert_array_equal(back["terminal"], np.zeros(40, dtype=bool))
    record = cli.json(
        "jacobian", "--demos", path, "--policy", policy_file, "--estimator", "gb",
        "--gamma", 0.95,
    )
    result = girl.jacobian(*demo_args(demos), sim["policy"], gamma=0.95, estimator="gb",
                           terminal=demos["terminal"])
    assert_same_json(result.to_dict(), record)
    np.testing.assert_array_equal(
        girl.jacobian(*demo_args(back), sim["policy"], gamma=0.95, estimator="gb").jacobian,
        result.jacobian,
    )


def test_a_policy_without_theta_is_fitted_as_the_command_fits_it(lqr2, cli, tmp_path):
    policy = {"kind": "gaussian", "basis": {"kind": "linear"},
              "covariance": [[1.0, 0.0], [0.0, 1.0]]}
    policy_file = write_policy(tmp_path / "p.json", policy)
    record = cli.json(
        "fit", "--demos", lqr2["csv"], "--policy", policy_file, "--estimator", "gb",
        "--gamma", 0.9,
    )
    demos = girl.read_demos(lqr2["csv"])
    result = girl.jacobian(*demo_args(demos), policy, gamma=0.9, estimator="gb")
    assert result.policy == record["policy"]
    assert len(result.policy["theta"]) == 4 and "log_likelihood" in result.policy
    np.testing.assert_array_equal(result.jacobian, np.array(record["jacobian"]))


def test_lqr_exact_and_expert_equal_the_command(cli):
    for horizon in ["50", "inf"]:
        record = cli.json("lqr", "exact", "--dim", 2, "--gains", "-0.5,-0.7",
                          "--gamma", 0.9, "--horizon", horizon)
        ours = girl.lqr_exact(2, [-0.5, -0.7], gamma=0.9,
                              horizon=50 if horizon == "50" else "inf")
        np.testing.assert_array_equal(ours["values"], np.array(record["values"]))
        np.testing.assert_array_equal(ours["jacobian"], np.array(record["jacobian"]))
    record = cli.json("lqr", "expert", "--dim", 3, "--weights", "0.2,0.3,0.5", "--gamma", 0.9)
    np.testing.assert_array_equal(girl.lqr_expert(3, [0.2, 0.3, 0.5], gamma=0.9),
                                  np.array(record["gains"]))
