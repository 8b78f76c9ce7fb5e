"""girl.fit is the library path of `girl fit`: the same record, bit for bit (stage timings
aside), and the same errors, with the options named as keywords."""

from __future__ import annotations

import json

import numpy as np
import pytest

import girl
from conftest import demo_args, savez, write_policy

SOLVERS = {
    "pgirl": ({}, []),
    "pgirl_max_expert_value": ({"selection": "max-expert-value"},
                               ["--selection", "max-expert-value"]),
    "girl_fast": ({"solver": "girl"}, ["--solver", "girl"]),
    "girl_reestimate": ({"solver": "girl", "girl_mode": "reestimate", "max_evals": 60},
                        ["--solver", "girl", "--girl-mode", "reestimate", "--max-evals", 60]),
    "pgirl_delta": ({"delta": 0.2}, ["--delta", 0.2]),
}


def without_timing(record):
    record = dict(record)
    timing = record.pop("timing_s")
    assert set(timing) >= {"load", "policy_fit", "gradient", "solve", "preprocess", "bound"}
    assert all(v >= 0 for v in timing.values())
    return record


def same_record(ours, theirs):
    assert json.dumps(without_timing(ours), sort_keys=True) == \
        json.dumps(without_timing(theirs), sort_keys=True)


@pytest.mark.parametrize("case", sorted(SOLVERS))
def test_fit_equals_the_command_on_the_same_file(lqr2, cli, case):
    kwargs, flags = SOLVERS[case]
    record = cli.json("fit", "--demos", lqr2["csv"], "--policy", lqr2["policy_file"],
                      "--estimator", "gb", "--gamma", 0.9, *flags)
    demos = girl.read_demos(lqr2["csv"])
    policy = json.loads(lqr2["policy_file"].read_text())
    result = girl.fit(*demo_args(demos), policy, gamma=0.9, estimator="gb",
                      terminal=demos["terminal"], **kwargs)
    same_record(result.to_dict(), record)
    np.testing.assert_array_equal(result.weights, np.array(record["weights"]))
    np.testing.assert_array_equal(result.jacobian, np.array(record["jacobian"]))
    np.testing.assert_array_equal(result.stderr, np.array(record["stderr"]))
    assert result.diagnostics == record["diagnostics"]
    assert result.bound == record["error_bound"]
    assert result.policy == record["policy"]
    assert result.n_episodes == 300 and result.gamma == 0.9
    assert abs(result.weights.sum() - 1.0) < 1e-12


@pytest.mark.parametrize("estimator", ["r", "rb", "g", "enac"])
def test_fit_equals_the_command_for_every_estimator(lqr2, cli, estimator):
    record = cli.json("fit", "--demos", lqr2["csv"], "--policy", lqr2["policy_file"],
                      "--estimator", estimator, "--gamma", 0.9)
    demos = girl.read_demos(lqr2["csv"])
    result = girl.fit(*demo_args(demos), girl.Policy.load(lqr2["policy_file"]), gamma=0.9,
                      estimator=estimator)
    same_record(result.to_dict(), record)


def test_fit_with_a_fitted_policy_on_numpy_arrays_equals_the_command_on_their_npz(tmp_path, cli):
    sim = girl.simulate_lqr(3, [0.2, 0.3, 0.5], 200, 4, gamma=0.9)
    policy = {"kind": "gaussian", "basis": {"kind": "diagonal"}, "covariance": np.eye(3)}
    npz = savez(tmp_path / "demos.npz", sim)
    policy_file = write_policy(tmp_path / "p.json", girl.Policy(policy).to_dict())
    record = cli.json("fit", "--demos", npz, "--policy", policy_file, "--estimator", "gb",
                      "--gamma", 0.9)
    result = girl.fit(*demo_args(sim), policy, gamma=0.9)
    same_record(result.to_dict(), record)
    assert result.policy_fit is not None and "theta" in result.policy
    # The recovered weights are near the expert's (an independent truth, not the command).
    assert np.abs(result.weights - [0.2, 0.3, 0.5]).max() < 0.05


FIT_OPTION_ERRORS = {
    "unknown_solver": ({"solver": "lstd"}, ["--solver", "lstd"]),
    "unknown_selection": ({"selection": "densest"}, ["--selection", "densest"]),
    "unknown_girl_mode": ({"solver": "girl", "girl_mode": "slow"}, ["--solver", "girl", "--girl-mode", "slow"]),
    "reestimate_needs_girl": ({"girl_mode": "reestimate"}, ["--girl-mode", "reestimate"]),
    "max_evals_zero": ({"max_evals": 0}, ["--max-evals", 0]),
    "delta_out_of_range": ({"delta": 1.5}, ["--delta", 1.5]),
    "gamma_out_of_range": ({"gamma": 1.5}, ["--gamma", 1.5]),
}

FLAG_NAMES = {"--solver": "solver", "--selection": "selection", "--girl-mode": "girl_mode",
              "--max-evals": "max_evals", "--delta": "delta", "--gamma": "gamma"}


@pytest.mark.parametrize("case", sorted(FIT_OPTION_ERRORS))
def test_bad_options_raise_value_error_with_the_commands_message(lqr2, cli, case):
    kwargs, flags = FIT_OPTION_ERRORS[case]
    if "--gamma" not in flags:
        flags = [*flags, "--gamma", 0.9]
    expected = cli.error("fit", "--demos", lqr2["csv"], "--policy", lqr2["policy_file"],
                         "--estimator", "gb", *flags)
    if case == "reestimate_needs_girl":
        assert expected == "--girl-mode reestimate needs --solver girl"
        expected = "girl_mode='reestimate' needs solver='girl'"
    for flag, name in FLAG_NAMES.items():
        expected = expected.replace(flag, name)
    demos = girl.read_demos(lqr2["csv"])
    kwargs = dict(kwargs)
    gamma = kwargs.pop("gamma", 0.9)
    with pytest.raises(ValueError) as info:
        girl.fit(*demo_args(demos), json.loads(lqr2["policy_file"].read_text()), gamma=gamma,
                 **kwargs)
    assert str(info.value) == expected


def test_unknown_options_and_wrong_types_raise_type_error(lqr2):
    demos = girl.read_demos(lqr2["csv"])
    policy = json.loads(lqr2["policy_file"].read_text())
    with pytest.raises(TypeError, match="unexpected keyword argument 'selectoin'"):
        girl.fit(*demo_args(demos), policy, gamma=0.9, selectoin="sparsest")
    with pytest.raises(TypeError, match="max_evals must be an int"):
        girl.fit(*demo_args(demos), policy, gamma=0.9, solver="girl", max_evals=1.5)
    with pytest.raises(TypeError, match="solver must be a str"):
        girl.fit(*demo_args(demos), policy, gamma=0.9, solver=None)
    with pytest.raises(TypeError):
        girl.fit(*demo_args(demos), policy)  # gamma is required
