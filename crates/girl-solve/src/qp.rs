//! The simplex-constrained least-squares QP of linear GIRL (docs/method.md §5, `x = y = 2`):
//! `min ½‖Dω‖² s.t. ω ≥ 0, Σω = 1`, by an exact primal active-set method.
//!
//! Stage 1 solves the strictly convex regularized problem `½‖Dω‖² + ½δ‖ω‖²`,
//! `δ = 1e-12·tr(G)/k` (`G = DᵀD`, `k` kept features), whose unique solution is the
//! minimum-`‖ω‖₂` minimizer up to `O(δ)`. Each face problem (bounds of the working set fixed at
//! 0, `1ᵀω = 1`) is a least-squares problem on `[D_F; √δ I]` solved by SVD, so the error is
//! `eps·cond(D)` rather than `eps·cond(G)`. Stage 2 ("polish") re-solves the face found in stage
//! 1 with `δ = 0`; if that face minimizer is unique, feasible and satisfies the KKT conditions it
//! is returned (exact, no regularization bias; if the face minimizer is not unique, its
//! minimum-norm member); otherwise the regularized minimum-norm solution is kept. Uniqueness is
//! decided separately, on the free and weakly active columns.

use faer::MatRef;

use crate::Result;
use crate::linalg::{face_least_squares, mat_t_vec, mat_vec, select_columns};

#[derive(Debug, Clone)]
pub(crate) struct QpOutcome {
    pub w: Vec<f64>,
    pub iterations: usize,
    /// The active-set loop reached optimality (as opposed to the iteration cap).
    pub converged: bool,
    /// The unregularized face minimizer was feasible and optimal (stage 2 accepted).
    pub polished: bool,
    /// The minimizer is unique (full column rank on the free and weakly active columns).
    pub unique: bool,
    /// The regularization actually used in stage 1.
    pub delta: f64,
}

fn gradient(d: MatRef<'_, f64>, w: &[f64], delta: f64) -> Vec<f64> {
    let r = mat_vec(d, w);
    let mut g = mat_t_vec(d, &r);
    for (gi, wi) in g.iter_mut().zip(w) {
        *gi += delta * wi;
    }
    g
}

/// Most negative multiplier `μ_j = ∇_j − ν` over the bounds `j ∉ F` (`ν` = mean of `∇` on `F`).
fn most_negative_multiplier(grad: &[f64], free: &[bool]) -> Option<(usize, f64)> {
    let nf = free.iter().filter(|&&f| f).count() as f64;
    let nu = grad
        .iter()
        .zip(free)
        .filter(|(_, f)| **f)
        .map(|(g, _)| *g)
        .sum::<f64>()
        / nf;
    grad.iter()
        .zip(free)
        .enumerate()
        .filter(|(_, (_, f))| !**f)
        .map(|(j, (g, _))| (j, g - nu))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Solves `min ½‖Dω‖²` on the simplex; see the module docs. `delta_rel` is the relative
/// regularization (`1e-12` in docs/method.md §5): `δ = delta_rel·tr(G)/k`.
pub(crate) fn simplex_least_squares(
    d: MatRef<'_, f64>,
    delta_rel: f64,
    max_iter: usize,
) -> Result<QpOutcome> {
    let k = d.ncols();
    let trace: f64 = (0..k)
        .map(|j| (0..d.nrows()).map(|i| d[(i, j)] * d[(i, j)]).sum::<f64>())
        .sum();
    let delta = delta_rel * trace / k as f64;
    if k == 1 {
        return Ok(QpOutcome {
            w: vec![1.0],
            iterations: 0,
            converged: true,
            polished: true,
            unique: true,
            delta,
        });
    }
    let max_diag = (0..k)
        .map(|j| (0..d.nrows()).map(|i| d[(i, j)] * d[(i, j)]).sum::<f64>())
        .fold(0.0f64, f64::max);
    let mu_tol = 1e-13 * max_diag.max(f64::MIN_POSITIVE);

    let mut w = vec![1.0 / k as f64; k];
    let mut free = vec![true; k];
    let mut iterations = 0;
    let mut converged = false;
    let mut just_added: Option<usize> = None;
    while iterations < max_iter {
        iterations += 1;
        let f_idx: Vec<usize> = (0..k).filter(|&j| free[j]).collect();
        let x_f = face_least_squares(select_columns(d, &f_idx).as_ref(), delta)?.x;
        if x_f.iter().all(|&v| v >= 0.0) {
            w = vec![0.0; k];
            for (a, &j) in f_idx.iter().enumerate() {
                w[j] = x_f[a];
            }
            let grad = gradient(d, &w, delta);
            match most_negative_multiplier(&grad, &free) {
                Some((j, mu)) if mu < -mu_tol => {
                    free[j] = true;
                    just_added = Some(j);
                }
                _ => {
                    converged = true;
                    break;
                }
            }
        } else {
            // Step from w towards x until the first free coordinate hits 0.
            let mut alpha = f64::INFINITY;
            let mut block = None;
            for (a, &j) in f_idx.iter().enumerate() {
                if x_f[a] < 0.0 {
                    let t = w[j] / (w[j] - x_f[a]);
                    if t < alpha {
                        alpha = t;
                        block = Some(j);
                    }
                }
            }
            let block = block.expect("some coordinate is negative");
            if alpha <= 0.0 && just_added == Some(block) {
                // The coordinate just released cannot move: optimal to rounding.
                free[block] = false;
                w[block] = 0.0;
                converged = true;
                break;
            }
            for (a, &j) in f_idx.iter().enumerate() {
                w[j] += alpha * (x_f[a] - w[j]);
            }
            for &j in &f_idx {
                if j == block || w[j] <= 0.0 {
                    w[j] = 0.0;
                    free[j] = false;
                }
            }
            let s: f64 = w.iter().sum();
            w.iter_mut().for_each(|v| *v /= s);
            just_added = None;
        }
    }

    // Stage 2: polish on the final face without regularization. The face minimizer (the
    // minimum-norm one on the face's affine hull if not unique) is accepted when it is
    // feasible and satisfies the KKT conditions: it is then a global minimizer on the face that
    // the regularized (minimum-norm) problem selected.
    let f_idx: Vec<usize> = (0..k).filter(|&j| free[j]).collect();
    let face = face_least_squares(select_columns(d, &f_idx).as_ref(), 0.0)?;
    let mut polished = false;
    if face.x.iter().all(|&v| v >= -1e-13) {
        let mut cand = vec![0.0; k];
        for (a, &j) in f_idx.iter().enumerate() {
            cand[j] = face.x[a].max(0.0);
        }
        let s: f64 = cand.iter().sum();
        cand.iter_mut().for_each(|v| *v /= s);
        let grad = gradient(d, &cand, 0.0);
        let kkt = match most_negative_multiplier(&grad, &free) {
            Some((_, mu)) => mu >= -mu_tol,
            None => true,
        };
        if kkt {
            w = cand;
            polished = true;
        }
    }
    // Uniqueness: no direction v ≠ 0 with Dv = 0, 1ᵀv = 0 supported on the free set plus the
    // weakly active bounds (multiplier ≈ 0), i.e. D restricted to those columns has full column
    // rank on {1ᵀv = 0}. (Conservative: a direction that must leave a weak bound negatively
    // would not count in exact arithmetic.)
    let grad = gradient(d, &w, 0.0);
    let on_face: Vec<bool> = (0..k).map(|j| w[j] > 0.0).collect();
    let nu = {
        let (s, n) = (0..k)
            .filter(|&j| on_face[j])
            .fold((0.0, 0usize), |(s, n), j| (s + grad[j], n + 1));
        s / n.max(1) as f64
    };
    let weak: Vec<usize> = (0..k)
        .filter(|&j| on_face[j] || grad[j] - nu <= 1e-10 * max_diag.max(f64::MIN_POSITIVE))
        .collect();
    let unique = face_least_squares(select_columns(d, &weak).as_ref(), 0.0)?.unique;
    Ok(QpOutcome {
        w,
        iterations,
        converged,
        polished,
        unique,
        delta,
    })
}
