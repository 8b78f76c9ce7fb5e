"""An independent NumPy implementation of GB + PGIRL + the Theorem 2 bound (docs/method.md
§3.5, §3.7, §4, §6), written from the formulas and not from the Rust code, for two uses:
`test_numpy_reference.py` checks `girl.fit` against it, and `benches/numpy_gb_pgirl.py` times
it beside `girl.fit` (the "is girl faster than NumPy?" question of issue 10).

Scope: a Gaussian policy with the `diagonal` basis (mean θ ∘ s, fixed covariance Σ), episodes of
one common length (arrays reshape to `(N, T, ·)`), features that pre-processing keeps (none
zero, constant or dependent; anything else raises, since the reference does not implement the
pivoted QR of §4.2) and the Gram-plane PGIRL with a one-dimensional null space (§4.4).
Vectorized as NumPy wants it: every sum over episodes or steps is a batched `matmul`.
"""

from __future__ import annotations

import numpy as np

DELTA = 0.05  # §6.3's default confidence


def gb_estimate(obs, acts, phi, episode_starts, theta, covariance, gamma):
    """D, its standard errors and the per-column covariances Ĉ_r (q × d × d) by GB (§3.5, §3.7)."""
    n = len(episode_starts)
    steps = obs.shape[0] // n
    if not np.array_equal(episode_starts, np.arange(0, obs.shape[0], steps)) or steps * n != obs.shape[0]:
        raise NotImplementedError("episodes of different lengths: the reference needs one length")
    s = obs.reshape(n, steps, -1)
    a = acts.reshape(n, steps, -1)
    f = phi.reshape(n, steps, -1)
    # g_t = s ∘ Σ⁻¹(a − θ ∘ s), the score of log N(a; θ ∘ s, Σ) in θ (Σ symmetric).
    score = s * ((a - theta * s) @ np.linalg.inv(covariance))
    # S_t (N, T, d): a loop over the T steps beats np.cumsum along the middle axis here.
    running = score
    for t in range(1, steps):
        running[:, t] += running[:, t - 1]
    discounted = f * (gamma ** np.arange(steps))[None, :, None]  # γᵗφ_t, (N, T, q)
    squares = running**2
    # Y_t = Σ_i S_t² ⊗ γᵗφ_t (T, d, q) and Z_t = Σ_i S_t² (T, d): b_t = Y_t / Z_t.
    y = np.matmul(squares.transpose(1, 2, 0), discounted.transpose(1, 0, 2))
    z = squares.sum(axis=0)
    baseline = np.divide(y, z[:, :, None], out=np.zeros_like(y), where=z[:, :, None] != 0)
    # c_i = X_i − Σ_t S_t ∘ b_t: X_i = Σ_t S_t (γᵗφ_t)ᵀ (N, d, q); the baseline term per
    # component p is the product (N × T)·(T × q) of S_{·,·,p} and b_{·,p,·}.
    x = np.matmul(running.transpose(0, 2, 1), discounted)
    correction = np.matmul(running.transpose(2, 0, 1), baseline.transpose(1, 0, 2))  # (d, N, q)
    contrib = x - correction.transpose(1, 0, 2)
    jacobian = contrib.mean(axis=0)
    centred = contrib - jacobian
    stderr = np.sqrt((centred**2).sum(axis=0) / (n - 1) / n)
    covariances = np.matmul(centred.transpose(2, 1, 0), centred.transpose(2, 0, 1)) / (n - 1)
    return jacobian, stderr, covariances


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
    jacobian, stderr, covariances = gb_estimate(obs, acts, phi, episode_starts, theta, covariance, gamma)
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
