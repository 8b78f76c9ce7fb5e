//! The unit simplex `Δ^{q−1} = {ω ≥ 0, Σω = 1}`: the sign and normalization rule of docs/method.md §4
//! step 6, and the exact Euclidean projection used by the paper-faithful GIRL search (§5).

/// Relative threshold of docs/method.md §4 step 6: entries with `|ω_j| ≤ 1e-12·‖ω‖₁` count as 0.
pub const SIGN_ZERO_TOL: f64 = 1e-12;

/// Outcome of [`normalize_to_simplex`].
#[derive(Debug, Clone, PartialEq)]
pub struct SignNormalized {
    /// The weights on the simplex.
    pub weights: Vec<f64>,
    /// The input, oriented by the rule and scaled to `‖·‖₁ = 1`, before thresholding and
    /// clipping.
    pub raw: Vec<f64>,
    /// Whether entries of both signs were present, so negatives were clipped.
    pub projected: bool,
}

/// docs/method.md §4 step 6 (a Decision). Entries with `|ω_j| ≤ zero_tol·‖ω‖₁` are treated as 0.
/// If all non-zero entries share a sign the result is `ω/Σω`. Otherwise `ω` is oriented so that
/// its positive part has the larger ℓ1 mass (ties: the first non-zero entry is made positive),
/// negatives are clipped to 0, the rest renormalized, and `projected = true`.
///
/// Returns `None` for the zero vector (or non-finite input).
pub fn normalize_to_simplex(omega: &[f64], zero_tol: f64) -> Option<SignNormalized> {
    let l1: f64 = omega.iter().map(|v| v.abs()).sum();
    if !(l1 > 0.0 && l1.is_finite()) {
        return None;
    }
    let thr = zero_tol * l1;
    let clean: Vec<f64> = omega
        .iter()
        .map(|&v| if v.abs() <= thr { 0.0 } else { v })
        .collect();
    let pos: f64 = clean.iter().filter(|v| **v > 0.0).sum();
    let neg: f64 = -clean.iter().filter(|v| **v < 0.0).sum::<f64>();
    let flip = if pos == neg {
        clean.iter().find(|v| **v != 0.0).is_some_and(|v| *v < 0.0)
    } else {
        neg > pos
    };
    let sign = if flip { -1.0 } else { 1.0 };
    let raw: Vec<f64> = omega.iter().map(|v| sign * v / l1).collect();
    let projected = pos > 0.0 && neg > 0.0;
    let kept: Vec<f64> = clean.iter().map(|v| (sign * v).max(0.0)).collect();
    let s: f64 = kept.iter().sum();
    Some(SignNormalized {
        weights: kept.iter().map(|v| v / s).collect(),
        raw,
        projected,
    })
}

/// Exact Euclidean projection onto the unit simplex,
/// `Π_Δ(z) = argmin_{ω ∈ Δ} ‖ω − z‖₂ = max(z − τ, 0)` with `τ` from the sorted-prefix rule
/// (Held, Wolfe & Crowder 1974; Duchi et al. 2008). Used by the Nelder–Mead search of
/// docs/method.md §5 (`ω = Π_Δ(z)`).
pub fn project_onto_simplex(z: &[f64]) -> Vec<f64> {
    let mut u: Vec<f64> = z.to_vec();
    u.sort_by(|a, b| b.total_cmp(a));
    let mut cumsum = 0.0;
    let mut tau = 0.0;
    for (i, &ui) in u.iter().enumerate() {
        cumsum += ui;
        let t = (cumsum - 1.0) / (i + 1) as f64;
        if ui - t > 0.0 {
            tau = t;
        }
    }
    z.iter().map(|&v| (v - tau).max(0.0)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sign_rule_cases() {
        let r = normalize_to_simplex(&[-1.0, -3.0], SIGN_ZERO_TOL).unwrap();
        assert_eq!(r.weights, vec![0.25, 0.75]);
        assert!(!r.projected);
        // Mixed: the positive part (after orientation) is the heavier one.
        let r = normalize_to_simplex(&[1.0, -3.0, -1.0], SIGN_ZERO_TOL).unwrap();
        assert!(r.projected);
        assert_eq!(r.weights, vec![0.0, 0.75, 0.25]);
        assert_eq!(r.raw, vec![-0.2, 0.6, 0.2]);
        // Tie: first non-zero entry positive.
        let r = normalize_to_simplex(&[0.0, -1.0, 1.0], SIGN_ZERO_TOL).unwrap();
        assert_eq!(r.weights, vec![0.0, 1.0, 0.0]);
        // Tiny entries of the other sign are zeros, not a projection.
        let r = normalize_to_simplex(&[1.0, -1e-15, 1.0], SIGN_ZERO_TOL).unwrap();
        assert!(!r.projected);
        assert_eq!(r.weights, vec![0.5, 0.0, 0.5]);
        assert!(normalize_to_simplex(&[0.0, 0.0], SIGN_ZERO_TOL).is_none());
    }

    #[test]
    fn projection_onto_simplex() {
        assert_eq!(project_onto_simplex(&[0.5, 0.5]), vec![0.5, 0.5]);
        assert_eq!(project_onto_simplex(&[2.0, 0.0]), vec![1.0, 0.0]);
        let p = project_onto_simplex(&[0.3, 0.3, 0.3]);
        assert!(p.iter().all(|v| (v - 1.0 / 3.0).abs() < 1e-15));
        let p = project_onto_simplex(&[1.0, 0.5, -2.0]);
        assert!((p[0] - 0.75).abs() < 1e-15 && (p[1] - 0.25).abs() < 1e-15 && p[2] == 0.0);
    }
}
