"""An independent NumPy implementation of the five estimators, PGIRL and the Theorem 2 bound
(docs/method.md §3, §4, §6), written from the formulas and not from the Rust code, for two uses:
`test_numpy_reference.py` checks `girl.fit` and `girl.jacobian` against it, and
`benches/numpy_gb_pgirl.py` times its GB + PGIRL + bound beside `girl.fit` (the "is girl faster
than NumPy?" question of issue 10).

Scope: a Gaussian policy with the `diagonal` basis (mean θ ∘ s, fixed covariance Σ), episodes of
one common length (arrays reshape to `(N, T, ·)`), features that pre-processing keeps (none
zero, constant or dependent; anything else raises, since the reference does not implement the
pivoted QR of §4.2), a full-rank eNAC design, and the Gram-plane PGIRL with a one-dimensional
null space (§4.4).
Vectorized as NumPy wants it: every sum over episodes or steps is a batched `matmul`.
"""

from __future__ import annotations

import numpy as np

DELTA = 0.05  # §6.3's default confidence


def _reshaped(obs, acts, phi, episode_starts):
    """The arrays as (N, T, ·), after checking that every episode has the same length."""
    n = len(episode_starts)
    steps = obs.shape[0] // n
    if steps * n != obs.shape[0] or not np.array_equal(episode_starts, np.arange(0, obs.shape[0], steps)):
        raise NotImplementedError("episodes of different lengths: the reference needs one length")
    return (x.reshape(n, steps, -1) for x in (obs, acts, phi))


def _statistics(contrib):
    """§3.7 for a mean of per-episode contributions c_i (N, d, q): D, stderr, Ĉ_r (q, d, d)."""
    n = contrib.shape[0]
    jacobian = contrib.mean(axis=0)
    centred = contrib - jacobian
    stderr = np.sqrt((centred**2).sum(axis=0) / (n - 1) / n)
    covariances = np.matmul(centred.transpose(2, 1, 0), centred.transpose(2, 0, 1)) / (n - 1)
    return jacobian, stderr, covariances


def estimate(obs, acts, phi, episode_starts, theta, covariance, gamma, estimator="gb"):
    """D, its standard errors and the per-column covariances Ĉ_r (q × d × d) by one of the five
    estimators of §3.2–3.7 ("r", "rb", "g", "gb", "enac")."""
    s, a, f = _reshaped(obs, acts, phi, episode_starts)
    n, steps, _ = s.shape
    # g_t = s ∘ Σ⁻¹(a − θ ∘ s), the score of log N(a; θ ∘ s, Σ) in θ (Σ symmetric).
    score = s * ((a - theta * s) @ np.linalg.inv(covariance))
    discounted = f * (gamma ** np.arange(steps))[None, :, None]  # γᵗφ_t, (N, T, q)
    returns = discounted.sum(axis=1)  # R_i (N, q)
    if estimator == "enac":
        return _enac(score, returns, gamma)
    if estimator in ("r", "rb"):
        total = score.sum(axis=1)  # S⁽ⁱ⁾ (N, d)
        if estimator == "r":
            return _statistics(total[:, :, None] * returns[:, None, :])
        # b_{p,r} = Σ_i S_p² R_r / Σ_i S_p²; c_i = S_p (R_r − b_{p,r}).
        squares = (total**2).sum(axis=0)
        baseline = np.divide(total.T**2 @ returns, squares[:, None],
                             out=np.zeros((s.shape[2], f.shape[2])), where=squares[:, None] != 0)
        return _statistics(total[:, :, None] * (returns[:, None, :] - baseline[None]))
    # S_t (N, T, d): a loop over the T steps beats np.cumsum along the middle axis here.
    running = score
    for t in range(1, steps):
        running[:, t] += running[:, t - 1]
    x = np.matmul(running.transpose(0, 2, 1), discounted)  # X_i = Σ_t S_t (γᵗφ_t)ᵀ (N, d, q)
    if estimator == "g":
        return _statistics(x)
    if estimator != "gb":
        raise ValueError(f"unknown estimator {estimator!r}")
    squares = running**2
    # Y_t = Σ_i S_t² ⊗ γᵗφ_t (T, d, q) and Z_t = Σ_i S_t² (T, d): b_t = Y_t / Z_t.
    y = np.matmul(squares.transpose(1, 2, 0), discounted.transpose(1, 0, 2))
    z = squares.sum(axis=0)
    baseline = np.divide(y, z[:, :, None], out=np.zeros_like(y), where=z[:, :, None] != 0)
    # c_i = X_i − Σ_t S_t ∘ b_t; the baseline term per component p is the product
    # (N × T)·(T × q) of S_{·,·,p} and b_{·,p,·}.
    correction = np.matmul(running.transpose(2, 0, 1), baseline.transpose(1, 0, 2))  # (d, N, q)
    return _statistics(x - correction.transpose(1, 0, 2))


def _enac(score, returns, gamma):
    """§3.6–3.7: the returns regressed on ψ_i = [Σ_t γᵗ g_t ; 1] (full-rank design only)."""
    n, steps, d = score.shape
    psi = np.concatenate([(score * (gamma ** np.arange(steps))[None, :, None]).sum(axis=1),
                          np.ones((n, 1))], axis=1)  # (N, d + 1)
    if np.linalg.matrix_rank(psi) < d + 1:
        raise NotImplementedError("a singular eNAC design: the reference has no pseudo-inverse rule")
    gram_inv = np.linalg.inv(psi.T @ psi)
    coef = gram_inv @ (psi.T @ returns)  # (d + 1, q)
    residuals = returns - psi @ coef
    variance = (residuals**2).sum(axis=0) / (n - (d + 1))  # σ̂_r²
    block = gram_inv[:d, :d]
    stderr = np.sqrt(variance[None, :] * np.diag(block)[:, None])
    covariances = n * variance[:, None, None] * block[None]
    return coef[:d], stderr, covariances


def check_features(phi):
    """§4.2 step 2a on full-rank features: raises if any would be dropped."""
    columns = np.ascontiguousarray(phi.T)  # NumPy reduces rows far faster than columns
    high, low = columns.max(axis=1), columns.min(axis=1)
    peak = np.maximum(high, -low)
    if np.any(peak == 0):
        raise NotImplementedError("a zero feature: the reference does not drop features")
    if np.any(np.maximum(high - phi[0], phi[0] - low) <= 1e-12 * peak):
        raise NotImplementedError("a constant feature: the reference does not drop features")
    gram = phi.T @ phi
    scale = 1.0 / np.sqrt(np.diag(gram))
    if np.linalg.eigvalsh(gram * scale[:, None] * scale[None, :])[0] <= 1e-6:
        raise NotImplementedError("nearly dependent features: the reference has no pivoted QR")


def pgirl_weights(jacobian):
    """§4.3–4.6: the normal of the plane through the rows of G = DᵀD, on the simplex."""
    gram = jacobian.T @ jacobian
    plane = gram[:-1] - gram[-1]
    _, sv, vt = np.linalg.svd(plane, full_matrices=True)
    rank = int((sv > max(plane.shape) * sv[0] * 2.220446049250313e-16).sum())
    if plane.shape[1] - rank != 1:
        raise NotImplementedError("a null space of dimension > 1: no ℓ½ selection here")
    w = vt[-1]
    w = np.where(np.abs(w) <= 1e-12 * np.abs(w).sum(), 0.0, w)
    pos, neg = w[w > 0].sum(), -w[w < 0].sum()
    first = w[np.flatnonzero(w)[0]]
    if neg > pos or (neg == pos and first < 0):
        w = -w
    projected = bool(np.any(w < 0))
    w = np.clip(w, 0.0, None)
    return w / w.sum(), projected


def inradius(jacobian):
    """§6.2: ρ̄ = 1 / Σ_i 1/h_i, with 1/h_i the norms of the rows of E⁺ (and of their sum)."""
    edges = jacobian[:, 1:] - jacobian[:, :1]
    u, sv, vt = np.linalg.svd(edges, full_matrices=False)
    if sv[-1] <= 1e-12 * sv[0]:
        return 0.0
    pinv = (vt.T / sv) @ u.T  # E⁺, (q − 1) × d
    inverse_heights = np.linalg.norm(pinv, axis=1).sum() + np.linalg.norm(pinv.sum(axis=0))
    return 1.0 / inverse_heights


def theorem2_bound(jacobian, covariances, n_episodes, delta=DELTA):
    """§6.1 and §6.3: (bound on ‖ω_E − ω_A‖₂, ε_i, ρ̄)."""
    q = jacobian.shape[1]
    trace = np.trace(covariances, axis1=1, axis2=2)
    eps = np.sqrt(q * trace / (n_episodes * delta))
    rho = inradius(jacobian)
    x = eps.max() / rho if rho > 0 else np.inf
    bound = np.sqrt(2 * x * x / (1 + np.sqrt(1 - x * x))) if x < 1 else np.sqrt(2.0)
    return bound, eps, rho


def fit(obs, acts, phi, episode_starts, theta, covariance, gamma):
    """Everything `girl.fit(..., estimator="gb", solver="pgirl")` computes, as a dict."""
    check_features(phi)
    jacobian, stderr, covariances = estimate(obs, acts, phi, episode_starts, theta, covariance, gamma, "gb")
    weights, projected = pgirl_weights(jacobian)
    bound, eps, rho = theorem2_bound(jacobian, covariances, len(episode_starts))
    return {
        "weights": weights,
        "projected": projected,
        "jacobian": jacobian,
        "stderr": stderr,
        "covariances": covariances,
        "bound_l2": bound,
        "epsilons": eps,
        "inradius": rho,
    }
