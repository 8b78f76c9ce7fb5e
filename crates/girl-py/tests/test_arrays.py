"""Arrays of any real dtype, memory order and container give the float64 result bit for bit;
inputs are never modified; threads run fits concurrently with identical results."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import girl
from conftest import demo_args


@pytest.fixture(scope="module")
def demos():
    return girl.simulate_lqr(2, [0.4, 0.6], 60, 5, gamma=0.9, horizon=30)


def reference(demos):
    return girl.jacobian(*demo_args(demos), demos["policy"], gamma=0.9, estimator="gb")


VARIANTS = {
    "fortran": lambda a: np.asfortranarray(a),
    "strided": lambda a: np.repeat(a, 2, axis=0)[::2],
    "reversed_view": lambda a: a[::-1][::-1],
    "big_endian": lambda a: a.astype(">f8"),
    "longdouble": lambda a: a.astype(np.longdouble),
    "list": lambda a: a.tolist(),
    "readonly": lambda a: np.require(a, requirements="C").copy().setflags(write=False) or a,
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_layout_gives_the_float64_result(demos, variant):
    ref = reference(demos)
    convert = VARIANTS[variant]
    args = [convert(demos["obs"]), convert(demos["acts"]), convert(demos["phi"]),
            demos["episode_starts"]]
    result = girl.jacobian(*args, demos["policy"], gamma=0.9, estimator="gb")
    np.testing.assert_array_equal(result.jacobian, ref.jacobian)
    np.testing.assert_array_equal(result.stderr, ref.stderr)


def test_float32_and_integer_arrays_are_converted_exactly(demos):
    obs32 = demos["obs"].astype(np.float32)
    ref = girl.jacobian(obs32.astype(np.float64), demos["acts"], demos["phi"],
                        demos["episode_starts"], demos["policy"], gamma=0.9)
    result = girl.jacobian(obs32, demos["acts"], demos["phi"], demos["episode_starts"],
                           demos["policy"], gamma=0.9)
    np.testing.assert_array_equal(result.jacobian, ref.jacobian)
    for dtype in (np.int16, np.int32, np.uint16, np.uint64, np.float32):
        starts = demos["episode_starts"].astype(dtype)
        r = girl.jacobian(*demo_args(dict(demos, episode_starts=starts)), demos["policy"],
                          gamma=0.9)
        np.testing.assert_array_equal(r.jacobian, reference(demos).jacobian)
    half = demos["phi"].astype(np.float16)
    r = girl.jacobian(demos["obs"], demos["acts"], half, demos["episode_starts"],
                      demos["policy"], gamma=0.9)
    r64 = girl.jacobian(demos["obs"], demos["acts"], half.astype(np.float64),
                        demos["episode_starts"], demos["policy"], gamma=0.9)
    np.testing.assert_array_equal(r.jacobian, r64.jacobian)
    flags = np.array([False] * 59 + [True])
    for terminal in (flags, flags.astype(np.int64), flags.tolist()):
        r = girl.jacobian(*demo_args(demos), demos["policy"], gamma=0.9, terminal=terminal)
        assert r.n_episodes == 60


def test_inputs_are_not_modified(demos):
    copies = {k: demos[k].copy() for k in ("obs", "acts", "phi", "episode_starts")}
    girl.jacobian(*demo_args(demos), demos["policy"], gamma=0.9)
    for k, v in copies.items():
        np.testing.assert_array_equal(demos[k], v)


def test_a_policy_object_and_its_dict_are_interchangeable(demos, tmp_path):
    policy = girl.Policy(demos["policy"])
    assert policy.kind == "gaussian" and not policy.needs_fit
    np.testing.assert_array_equal(policy.theta, demos["policy"]["theta"])
    by_dict = girl.jacobian(*demo_args(demos), demos["policy"], gamma=0.9)
    by_object = girl.jacobian(*demo_args(demos), policy, gamma=0.9)
    np.testing.assert_array_equal(by_dict.jacobian, by_object.jacobian)
    built = girl.Policy.gaussian("diagonal", np.eye(2), theta=np.array(demos["policy"]["theta"]))
    assert built == policy
    path = tmp_path / "p.json"
    path.write_text(policy.to_json())
    assert girl.Policy.load(path) == policy
    fit_me = girl.Policy.gaussian("diagonal", [[1.0, 0.0], [0.0, 1.0]])
    assert fit_me.needs_fit and fit_me.theta is None
    with pytest.raises(ValueError, match="policy: invalid policy file"):
        girl.Policy({"kind": "gaussian"})


def test_threads_run_fits_concurrently_with_identical_results(demos):
    big = girl.simulate_lqr(3, [0.2, 0.3, 0.5], 400, 9, gamma=0.9)
    ref = girl.jacobian(*demo_args(big), big["policy"], gamma=0.9)
    results = [None] * 4

    def work(i):
        results[i] = girl.jacobian(*demo_args(big), big["policy"], gamma=0.9)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        np.testing.assert_array_equal(r.jacobian, ref.jacobian)
        np.testing.assert_array_equal(r.covariances, ref.covariances)


def test_policies_carry_every_float_exactly():
    """A policy's numbers survive the trip into the library and back to the last bit (Python's
    float repr is the shortest text that round-trips): the parser is correctly rounded, as the
    `girl` command's, whichever crates the extension was built with."""
    rng = np.random.default_rng(3)
    # Random doubles over many binades, plus the value that a one-ulp parser got wrong.
    theta = np.concatenate([rng.standard_normal(500) * 10.0 ** rng.integers(-12, 12, 500),
                            [-0.48795424430893597, 5e-324, 1.7976931348623157e308]])
    spec = {"kind": "gaussian", "basis": {"kind": "linear"},
            "covariance": [[1.0]], "theta": theta.tolist()}
    back = girl.Policy(spec).to_dict()["theta"]
    assert np.array(back).tobytes() == theta.tobytes()
