"""girl.cluster is `girl cluster`: the same record bit for bit on the same agents (gradient
arrays or demonstrations with their policy), the same errors; and it recovers a planted
partition (an independent truth)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import girl
from conftest import write_policy

INTENTIONS = np.array([[0.7, 0.2, 0.1], [0.1, 0.1, 0.8], [0.2, 0.6, 0.2]])


def planted_samples(w, d, n, noise, rng):
    """`n` per-episode samples of a random `d x q` Jacobian `D` with `D w = 0` exactly (each
    row projected off `w`), plus independent N(0, noise^2) entries."""
    rows = rng.uniform(-1.0, 1.0, size=(d, len(w)))
    jac = rows - np.outer(rows @ w, w) / (w @ w)
    return jac[None, :, :] + noise * rng.standard_normal((n, d, len(w)))


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    """Nine agents, three per intention, interleaved (agent j pursues intention j mod 3),
    written with np.save."""
    rng = np.random.default_rng(2026)
    out = tmp_path_factory.mktemp("planted")
    arrays, files = [], []
    for j in range(9):
        g = planted_samples(INTENTIONS[j % 3], 6, 200, 0.5, rng)
        path = out / f"agent{j}.npy"
        np.save(path, g)
        arrays.append(g)
        files.append(str(path))
    return {"arrays": arrays, "files": files, "truth": [j % 3 for j in range(9)]}


def assert_same_json(a, b):
    """Equal records, floats compared bit for bit (JSON round-trips every f64 exactly)."""
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


@pytest.mark.parametrize("covariance", ["ledoit-wolf", "sample", "diagonal"])
def test_cluster_of_gradient_arrays_equals_the_command(planted, cli, covariance):
    record = cli.json("cluster", "--clusters", 3, "--covariance", covariance,
                      "--gradients", *planted["files"])
    result = girl.cluster(planted["arrays"], 3, names=planted["files"], covariance=covariance)
    assert_same_json(result.to_dict(), record)
    np.testing.assert_array_equal(result.weights, np.array(record["weights"]))
    np.testing.assert_array_equal(result.assignments, np.array(record["assignments"]))
    assert result.labels.tolist() == record["labels"] and result.loss == record["loss"]
    assert result.agents == planted["files"]
    # Independent truth: the planted partition (clusters numbered by their first agent, so
    # agents 0, 1, 2 open clusters 0, 1, 2) and weights near the planted intentions.
    assert result.labels.tolist() == planted["truth"]
    assert result.converged
    assert np.abs(result.weights - INTENTIONS).max() < 0.05, result.weights


def test_options_equal_the_commands(planted, cli):
    flags = ["--seed", 2, "--restarts", 3, "--temperature", 0.5, "--max-iterations", 4,
             "--tolerance", 1e-3]
    record = cli.json("cluster", "--clusters", 2, *flags, "--gradients", *planted["files"][:5])
    result = girl.cluster(planted["arrays"][:5], 2, names=planted["files"][:5], seed=2,
                          restarts=3, temperature=0.5, max_iterations=4, tolerance=1e-3)
    assert_same_json(result.to_dict(), record)
    assert len(result.restarts) == len(record["restarts"])


LAYOUTS = {
    "float32": lambda g: g.astype(np.float32),
    "fortran": np.asfortranarray,
    "strided": lambda g: np.repeat(g, 2, axis=2)[:, :, ::2],
    "list": lambda g: g.tolist(),
}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_every_array_layout_equals_the_command_on_its_npy(planted, cli, tmp_path, layout):
    """The command reads np.save's file of the converted array (float32 stays float32 there),
    the bindings the array in memory: one record."""
    arrays = [LAYOUTS[layout](g) for g in planted["arrays"][:6]]
    files = []
    for j, a in enumerate(arrays):
        path = tmp_path / f"a{j}.npy"
        np.save(path, np.asarray(a))
        files.append(str(path))
    record = cli.json("cluster", "--clusters", 3, "--gradients", *files)
    assert_same_json(girl.cluster(arrays, 3, names=files).to_dict(), record)


@pytest.fixture(scope="module")
def lqr_agents(tmp_path_factory, cli):
    """Four LQR experts, two per intention, written by `girl simulate lqr`."""
    out = tmp_path_factory.mktemp("agents")
    agents = []
    for j, (w, seed) in enumerate([("0.2,0.8", 1), ("0.8,0.2", 2), ("0.2,0.8", 3),
                                   ("0.8,0.2", 4)]):
        d = out / f"agent{j}"
        p = cli.run("simulate", "lqr", "--dim", 2, "--weights", w, "--episodes", 60,
                    "--seed", seed, "--gamma", 0.9, "--horizon", 30, "--out", d)
        assert p.returncode == 0, p.stderr
        agents.append({"csv": d / "demos.csv", "policy": d / "policy.json",
                       "spec": f"{d / 'demos.csv'}:{d / 'policy.json'}"})
    return agents


@pytest.mark.parametrize("estimator", ["gb", "g", "enac"])
def test_cluster_of_demonstrations_equals_the_command(lqr_agents, cli, estimator):
    specs = [a["spec"] for a in lqr_agents]
    record = cli.json("cluster", "--clusters", 2, "--estimator", estimator, "--gamma", 0.9,
                      *[x for s in specs for x in ("--agent", s)])
    agents = [(girl.read_demos(a["csv"]), json.loads(a["policy"].read_text()))
              for a in lqr_agents]
    result = girl.cluster(agents, 2, names=specs, gamma=0.9, estimator=estimator)
    assert_same_json(result.to_dict(), record)
    if estimator != "g":  # G has no baseline: too noisy at 60 episodes to separate them
        assert result.labels.tolist() == [0, 1, 0, 1]


def test_demonstration_dicts_carry_their_policy_and_discount(lqr_agents):
    """simulate_lqr's dict is an agent as it is (its policy and gamma inside), and equals the
    same demonstrations given as a (demos, policy) pair."""
    sims = [girl.simulate_lqr(2, w, 60, seed, gamma=0.9, horizon=30)
            for w, seed in [([0.2, 0.8], 1), ([0.8, 0.2], 2), ([0.2, 0.8], 3), ([0.8, 0.2], 4)]]
    by_dict = girl.cluster(sims, 2)
    by_pair = girl.cluster([({k: v for k, v in s.items() if k not in ("policy", "gamma")},
                             s["policy"]) for s in sims], 2, gamma=0.9)
    assert_same_json(by_dict.to_dict(), by_pair.to_dict())
    assert by_dict.agents == ["agent 0", "agent 1", "agent 2", "agent 3"]
    assert by_dict.labels.tolist() == [0, 1, 0, 1]
    # The intentions, from the demonstrations alone (an independent truth: the experts'
    # weights), within the sampling error of 60 episodes.
    assert np.abs(by_dict.weights - [[0.2, 0.8], [0.8, 0.2]]).max() < 0.1, by_dict.weights


def test_gradient_arrays_and_demonstrations_mix(planted):
    """Unlike the command (one kind per call), a list may mix both kinds of agent."""
    rng = np.random.default_rng(5)
    g = [planted_samples(np.array(w), 2, 300, 0.3, rng) for w in ([0.2, 0.8], [0.8, 0.2])]
    sims = [girl.simulate_lqr(2, w, 60, seed, gamma=0.9, horizon=30)
            for w, seed in [([0.2, 0.8], 1), ([0.8, 0.2], 2)]]
    result = girl.cluster([g[0], sims[0], g[1], sims[1]], 2)
    assert result.labels.tolist() == [0, 0, 1, 1]


ERRORS = {
    "unknown_covariance": ({"covariance": "shrunk"}, ["--covariance", "shrunk"]),
    "too_many_clusters": ({"clusters": 4}, []),
    "zero_clusters": ({"clusters": 0}, []),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_bad_options_raise_value_error_with_the_commands_message(planted, cli, case):
    kwargs, flags = ERRORS[case]
    kwargs = dict(kwargs)
    clusters = kwargs.pop("clusters", 2)
    files = planted["files"][:3]
    expected = cli.error("cluster", "--clusters", clusters, *flags, "--gradients", *files)
    expected = expected.replace("--covariance", "covariance").replace("--clusters", "clusters")
    with pytest.raises(ValueError) as info:
        girl.cluster(planted["arrays"][:3], clusters, names=files, **kwargs)
    assert str(info.value) == expected


def test_bad_agents_raise_the_commands_messages(planted, cli, tmp_path):
    good = planted["files"][0]
    cases = {
        "flat": np.ones((4, 3)),
        "other_q": np.ones((10, 6, 2)),
        "nan": np.where(np.arange(60).reshape(2, 6, 5) == 7, np.nan, 1.0),
        "empty": np.ones((0, 6, 3)),
    }
    for name, array in cases.items():
        path = tmp_path / f"{name}.npy"
        np.save(path, array)
        expected = cli.error("cluster", "--clusters", 1, "--gradients", good, path)
        with pytest.raises(ValueError) as info:
            girl.cluster([planted["arrays"][0], array], 1, names=[good, str(path)])
        assert str(info.value) == expected, name
    # Demonstrations with a broken policy: the policy's own message.
    sim = girl.simulate_lqr(2, [0.5, 0.5], 10, 1, gamma=0.9, horizon=5)
    with pytest.raises(ValueError, match="policy"):
        girl.cluster([(sim, {"kind": "gaussian"})], 1)


def test_wrong_types_and_missing_discounts(planted):
    with pytest.raises(TypeError, match="agents must be a list"):
        girl.cluster(planted["arrays"][0], 1)
    with pytest.raises(TypeError, match="clusters must be an int"):
        girl.cluster(planted["arrays"][:2], 1.5)
    with pytest.raises(TypeError, match="names must be a list of str"):
        girl.cluster(planted["arrays"][:2], 1, names=[1, 2])
    with pytest.raises(ValueError, match="names has 1 entries for 2 agents"):
        girl.cluster(planted["arrays"][:2], 1, names=["a"])
    with pytest.raises(TypeError, match="needs a 'policy' entry"):
        girl.cluster([{"obs": 1}], 1)
    sim = girl.simulate_lqr(2, [0.5, 0.5], 10, 1, gamma=0.9, horizon=5)
    demos = {k: sim[k] for k in ("obs", "acts", "phi", "episode_starts")}
    with pytest.raises(ValueError, match=r"agents\[0\]: no discount"):
        girl.cluster([(demos, sim["policy"])], 1)
    with pytest.raises(ValueError, match="gamma applies to demonstration agents"):
        girl.cluster(planted["arrays"][:2], 1, gamma=0.9)
    with pytest.raises(TypeError, match="must be an array of real numbers"):
        girl.cluster([np.array(["a"])], 1)
