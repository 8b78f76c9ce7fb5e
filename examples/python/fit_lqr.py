"""Recover the reward weights of a linear-quadratic expert from its demonstrations with
``girl.fit`` (the README's Python example, with checks). Run: python examples/python/fit_lqr.py
after ``pip install ./crates/girl-py``."""

import numpy as np

import girl

# Demonstrations: 300 episodes of 50 steps of the 2-D system s' = s + a from s = (-10, -10),
# driven by an expert a = K s + N(0, I). Each step has two reward features, negative quadratic
# costs that weigh the states and the actions differently (the paper's LQR, docs/method.md §2).
rng = np.random.default_rng(0)
gains = girl.lqr_expert(2, [0.3, 0.7], gamma=0.9)  # the expert optimal for w = (0.3, 0.7)
episodes, steps = 300, 50
q = np.array([[0.9, 0.1], [0.1, 0.9]])  # state-cost diagonals of the two features
r = np.array([[0.1, 0.9], [0.9, 0.1]])  # action-cost diagonals
obs = np.empty((episodes * steps, 2))
acts = np.empty((episodes * steps, 2))
for e in range(episodes):
    s = np.full(2, -10.0)
    for t in range(steps):
        a = gains * s + rng.standard_normal(2)
        obs[e * steps + t], acts[e * steps + t] = s, a
        s = s + a
phi = -(obs**2 @ q.T + acts**2 @ r.T)  # (T, 2): one column per reward feature
episode_starts = np.arange(0, episodes * steps, steps)  # first row of each episode

# The expert's policy model: Gaussian with mean a_j = theta_j s_j and unit covariance. Without
# "theta", theta is fitted to the demonstrations by maximum likelihood.
policy = {"kind": "gaussian", "basis": {"kind": "diagonal"}, "covariance": [[1.0, 0.0], [0.0, 1.0]]}

result = girl.fit(obs, acts, phi, episode_starts, policy, gamma=0.9, estimator="gb", solver="pgirl")
print("weights:", result.weights)  # close to (0.3, 0.7)
print("fitted theta:", result.policy["theta"], "expert gains:", gains)
print("Theorem 2 bound on ||w_E - w||_2:", result.bound["bound_l2"])
print("seconds per stage:", result.timing)

# Checks (CI runs this script): the weights are on the simplex and near the expert's.
assert abs(result.weights.sum() - 1.0) < 1e-12
assert np.abs(result.weights - [0.3, 0.7]).max() < 0.05, result.weights
assert np.abs(np.array(result.policy["theta"]) - gains).max() < 0.02
