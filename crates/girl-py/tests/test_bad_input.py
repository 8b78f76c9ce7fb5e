"""Every class of bad input the `girl` command rejects raises the right exception here, with the
command's message ("demonstrations" and "policy" standing where the command names its files)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import girl
from conftest import demo_args, savez, write_policy

POLICY_1D = {"kind": "gaussian", "basis": {"kind": "diagonal"}, "theta": [-0.5],
             "covariance": [[1.0]]}


def small_demos():
    """Three episodes (lengths 2, 3, 1) with 1-D states and actions and two reward features."""
    obs = np.array([0.5, 1.5, 0.0, 1e-3, 7.0, 2.0])
    return {
        "obs": obs,
        "acts": np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6]),
        "phi": -np.arange(12, dtype=np.float64).reshape(6, 2),
        "episode_starts": np.array([0, 2, 5]),
        "terminal": np.array([False, False, True]),
    }


def call_jacobian(demos, policy=POLICY_1D, **kw):
    kw.setdefault("gamma", 0.9)
    kw.setdefault("estimator", "g")
    return girl.jacobian(*demo_args(demos), policy, terminal=demos.get("terminal"), **kw)


def same_message_as_cli(cli, tmp_path: Path, demos, policy=POLICY_1D, estimator="g",
                        gamma=0.9, **overrides):
    """Writes the (bad) input to files, runs `girl jacobian` on them and the bindings on the
    arrays, and checks both fail with one message; returns it."""
    npz = savez(tmp_path / "demos.npz", demos, **overrides)
    policy_file = tmp_path / "policy.json"
    if isinstance(policy, dict):
        write_policy(policy_file, policy)
    else:
        policy_file.write_text(policy)
    expected = cli.error("jacobian", "--demos", npz, "--policy", policy_file,
                         "--estimator", estimator, "--gamma", gamma)
    expected = expected.replace(str(npz), "demonstrations").replace(str(policy_file), "policy")
    arrays = dict(demos)
    arrays.update(overrides)
    with pytest.raises(ValueError) as info:
        call_jacobian(arrays, policy if isinstance(policy, dict) else json.loads(policy),
                      estimator=estimator, gamma=gamma)
    assert str(info.value) == expected
    return expected


BAD_ARRAYS = {
    "rows": ({"acts": np.array([0.1, -0.2, 0.3, 0.4, -0.5])}, "has 5 rows but 'obs' has 6"),
    "starts_not_at_zero": ({"episode_starts": np.array([1, 2, 5])}, "must start with 0"),
    "empty_episode": ({"episode_starts": np.array([0, 5, 2])}, "episode 1 is empty"),
    "start_past_the_end": ({"episode_starts": np.array([0, 9])}, "not a row index"),
    "fractional_start": ({"episode_starts": np.array([0.0, 2.5])}, "not a row index"),
    "nan": ({"obs": np.array([0.5, 1.5, 0.0, np.nan, 7.0, 2.0])}, "not finite"),
    "inf_feature": ({"phi": np.array([[0.0, 1.0]] * 5 + [[np.inf, 0.0]])}, "not finite"),
    "terminal_length": ({"terminal": np.array([False, True])}, "has 2 entries for 3 episodes"),
    "terminal_values": ({"terminal": np.array([0, 2, 1])}, "entries must be 0/1"),
    "three_dimensional": ({"phi": np.zeros((6, 2, 1))}, "expected a 1-D or 2-D array"),
    "no_rows": ({"obs": np.zeros((0, 1)), "acts": np.zeros(0), "phi": np.zeros((0, 2)),
                 "episode_starts": np.array([0]), "terminal": None}, "'obs' has no rows"),
}


@pytest.mark.parametrize("case", sorted(BAD_ARRAYS))
def test_bad_arrays_raise_value_error_with_the_commands_message(cli, tmp_path, case):
    overrides, fragment = BAD_ARRAYS[case]
    message = same_message_as_cli(cli, tmp_path, small_demos(), **overrides)
    assert fragment in message


BAD_POLICIES = {
    "schema": ({"kind": "gaussian", "basis": {"kind": "diag"}}, "unknown variant `diag`"),
    "unknown_field": (dict(POLICY_1D, mean=0), "unknown field `mean`"),
    "covariance_size": ({"kind": "gaussian", "basis": {"kind": "diagonal"}, "theta": [-0.5, -0.5],
                         "covariance": [[1, 0], [0, 1]]}, "covariance is 2x2"),
    "theta_length": (dict(POLICY_1D, theta=[1.0, 2.0]), "theta has 2 entries"),
    "not_positive_definite": (dict(POLICY_1D, covariance=[[-1.0]]), "not symmetric positive definite"),
    "gibbs_continuous_actions": ({"kind": "gibbs", "basis": {"kind": "linear"}, "n_actions": 2,
                                  "temperature": 1.0}, "not an integer"),
    # Found by the estimator's pass, then named by the policy's step check.
    "theta_too_large": (dict(POLICY_1D, theta=[-1e300]), "at episode 0, step 0"),
    "covariance_too_small": (dict(POLICY_1D, covariance=[[1e-320]]), "too large (or too small)"),
}


@pytest.mark.parametrize("case", sorted(BAD_POLICIES))
def test_bad_policies_raise_value_error_with_the_commands_message(cli, tmp_path, case):
    policy, fragment = BAD_POLICIES[case]
    message = same_message_as_cli(cli, tmp_path, small_demos(), policy=policy)
    # Actions a Gibbs policy cannot read are the demonstrations' fault, everything else the
    # policy's.
    blamed = "demonstrations: " if case == "gibbs_continuous_actions" else "policy: "
    assert fragment in message and message.startswith(blamed)
    if case.endswith("too_large"):
        demos = small_demos()
        with pytest.raises(ValueError) as info:
            girl.fit(*demo_args(demos), policy, terminal=demos["terminal"], gamma=0.9,
                     estimator="g")
        assert str(info.value) == message


def test_too_few_episodes_for_a_baseline(cli, tmp_path):
    demos = small_demos()
    demos["episode_starts"] = np.array([0])
    demos["terminal"] = None
    message = same_message_as_cli(cli, tmp_path, demos, estimator="gb")
    assert message.startswith("demonstrations: ")


def test_unknown_estimator(cli, tmp_path):
    message = same_message_as_cli(cli, tmp_path, small_demos(), estimator="gpomdp2")
    assert message == "unknown estimator 'gpomdp2' (expected one of r, rb, g, gb, enac)"


@pytest.mark.parametrize("gamma", [0.0, 1.5, -0.3, float("nan")])
def test_gamma_out_of_range(cli, tmp_path, gamma):
    npz = savez(tmp_path / "demos.npz", small_demos())
    policy = write_policy(tmp_path / "p.json", POLICY_1D)
    cli_message = cli.error("jacobian", "--demos", npz, "--policy", policy, "--estimator", "g",
                            "--gamma", gamma)
    with pytest.raises(ValueError) as info:
        call_jacobian(small_demos(), gamma=gamma)
    assert str(info.value) == cli_message.replace("--gamma", "gamma")


def test_read_demos_reports_what_the_command_reports(cli, tmp_path):
    policy = write_policy(tmp_path / "p.json", POLICY_1D)
    header = "episode,step,s0,a0,phi0,phi1\n"
    cases = {
        "missing.csv": "episode,step,s0,a0\n0,0,1,2\n",
        "text.csv": header + "0,0,1,abc,-1,-1\n",
        "nan.csv": header + "0,0,1,0.5,-1,-1\n0,1,NaN,0.5,-1,-1\n",
        "ragged.csv": header + "0,0,1,0.5,-1\n",
        "order.csv": header + "0,0,1,0.5,-1,-1\n0,2,1,0.5,-1,-1\n",
        "empty.csv": "",
        "not_a_zip.npz": "plain text",
    }
    for name, contents in cases.items():
        path = tmp_path / name
        path.write_text(contents)
        expected = cli.error("jacobian", "--demos", path, "--policy", policy, "--estimator", "g",
                             "--gamma", 0.9)
        with pytest.raises(ValueError) as info:
            girl.read_demos(path)
        assert str(info.value) == expected, name
    missing = tmp_path / "nowhere" / "d.csv"
    expected = cli.error("jacobian", "--demos", missing, "--policy", policy, "--estimator", "g",
                         "--gamma", 0.9)
    with pytest.raises(FileNotFoundError) as info:
        girl.read_demos(missing)
    assert str(info.value) == expected


def test_wrong_types_raise_type_error():
    demos = small_demos()
    with pytest.raises(TypeError, match="obs must be an array of numbers"):
        call_jacobian(dict(demos, obs="0.5, 1.5"))
    with pytest.raises(TypeError, match="acts must be an array of real numbers"):
        call_jacobian(dict(demos, acts=demos["acts"].astype(complex)))
    with pytest.raises(TypeError, match="phi must be an array of"):
        call_jacobian(dict(demos, phi=[{"a": 1}] * 6))
    with pytest.raises(TypeError, match="episode_starts"):
        call_jacobian(dict(demos, episode_starts=None))
    with pytest.raises(TypeError, match="policy must be a dict"):
        call_jacobian(demos, policy=json.dumps(POLICY_1D))
    with pytest.raises(TypeError, match="policy"):
        call_jacobian(demos, policy=dict(POLICY_1D, theta={-0.5}))
    with pytest.raises(TypeError, match="gamma must be a number"):
        call_jacobian(demos, gamma="0.9")
    with pytest.raises(TypeError, match="estimator must be a str"):
        call_jacobian(demos, estimator=3)
    with pytest.raises(TypeError, match="path must be a str"):
        girl.read_demos(3)


def test_lqr_helpers_reject_bad_numbers_as_the_command_does(cli, tmp_path):
    with pytest.raises(ValueError, match="sum to 1.1"):
        girl.simulate_lqr(2, [0.5, 0.6], 3, 1)
    with pytest.raises(ValueError, match="stabiliz"):
        girl.lqr_exact(1, [0.5], horizon="inf")
    with pytest.raises(ValueError, match="gamma"):
        girl.lqr_exact(1, [-0.5], gamma=1.0, horizon="inf")
    with pytest.raises(ValueError):
        girl.lqr_exact(3, [-0.5, -0.7])
    with pytest.raises(ValueError, match="horizon"):
        girl.lqr_exact(1, [-0.5], horizon=0)
    with pytest.raises(TypeError):
        girl.lqr_exact(1, [-0.5], horizon="forever")
    with pytest.raises(ValueError):
        girl.simulate_lqr(2, [0.5, 0.5], 0, 1)
