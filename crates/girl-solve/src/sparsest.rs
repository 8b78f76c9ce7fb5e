//! The sparsest member of a null space, docs/method.md §4 step 5.
//!
//! Minimize `f(ω) = (Σ_j √|ω_j|)² / ‖ω‖₁` (the squared ℓ½ quasi-norm under `‖ω‖₁ = 1`) over
//! `span(Z) ∖ {0}`, `Z` a `k × m` orthonormal null basis. `f` is concave on each orthant, so a
//! minimizer is a vertex: a member whose support `T` has `k − m + 1` entries, the 1-D null
//! space of the matrix restricted to the columns `T`.
//!
//! Implementation: with `W` (`r × k`, `r = k − m`) an orthonormal basis of the complement of
//! `span(Z)` (the right singular vectors with non-zero singular value), `ω ∈ span(Z)` with
//! support in `T` ⟺ `W_T ω_T = 0`; for `X = U_r Σ_r W` this is exactly "`X` restricted to the
//! columns `T`" (`U_r Σ_r` is injective), at the cost of an `r × (r + 1)` SVD per support.

use std::collections::HashMap;

use faer::{Mat, MatRef};
use girl_mdp::rng::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

use crate::linalg::{numerical_rank, right_svd, select_columns};
use crate::{Result, SolveError};

/// How the sparsest member was searched (docs/method.md §4 step 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum SearchMode {
    /// All `C(k, k−m+1)` supports were evaluated (at most `enumeration_limit`).
    Enumerated,
    /// Swap local search from random starts.
    LocalSearch,
}

/// Parameters of the sparsest-member search, with the spec's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SparsestOptions {
    /// Enumerate every support when their number is at most this. Default `10⁴`.
    pub enumeration_limit: u64,
    /// Number of local-search starts, drawn without replacement. Default 32.
    pub local_search_starts: usize,
    /// Seed of the `ChaCha8Rng` that draws the starts, independent of any data seed.
    /// Default `0x5A4D1F`.
    pub seed: u64,
    /// Relative tolerance under which two values of `f` are a tie (the lexicographically
    /// smallest support wins). Default `1e-12`.
    pub tie_tol: f64,
}

/// Default seed of the local search, docs/method.md §4 step 5.
pub const SPARSEST_SEED: u64 = 0x5A4D1F;

impl Default for SparsestOptions {
    fn default() -> Self {
        Self {
            enumeration_limit: 10_000,
            local_search_starts: 32,
            seed: SPARSEST_SEED,
            tie_tol: 1e-12,
        }
    }
}

impl SparsestOptions {
    pub(crate) fn check(&self) -> Result<()> {
        if self.local_search_starts == 0 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "local_search_starts",
                    "must be at least 1",
                ),
            ));
        }
        if !(self.tie_tol.is_finite() && self.tie_tol >= 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "tie_tol",
                    format!("must be finite and >= 0, got {}", self.tie_tol),
                ),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
pub(crate) struct SparsestOutcome {
    /// The vertex member (length `k`, zero outside the support), arbitrary scale and sign.
    pub omega: Vec<f64>,
    pub mode: SearchMode,
    pub supports_evaluated: usize,
    pub best_f: f64,
}

/// `f(ω) = (Σ √|ω_j|)² / ‖ω‖₁`.
pub(crate) fn sparsity_objective(omega: &[f64]) -> f64 {
    let l1: f64 = omega.iter().map(|v| v.abs()).sum();
    let h: f64 = omega.iter().map(|v| v.abs().sqrt()).sum();
    h * h / l1
}

/// `C(n, k)` if it is at most `cap`, else `None`.
fn binomial_capped(n: usize, k: usize, cap: u64) -> Option<u64> {
    let k = k.min(n - k);
    let mut c: u128 = 1;
    for i in 0..k {
        c = c * (n - i) as u128 / (i + 1) as u128;
        if c > cap as u128 {
            return None;
        }
    }
    Some(c as u64)
}

struct Evaluator<'a> {
    w: MatRef<'a, f64>,
    cache: HashMap<Vec<usize>, Option<f64>>,
}

impl Evaluator<'_> {
    /// The null vector of `W_T` (length `|T|`) if that null space is one-dimensional.
    fn member(&self, support: &[usize]) -> Result<Option<Vec<f64>>> {
        let r = self.w.nrows();
        if r == 0 {
            return Ok(Some(vec![1.0]));
        }
        let sub = select_columns(self.w, support);
        let svd = right_svd(sub.as_ref())?;
        let s = support.len();
        if numerical_rank(&svd.s, r, s, crate::linalg::RANK_EPS) != s - 1 {
            return Ok(None);
        }
        Ok(Some((0..s).map(|i| svd.v[(i, s - 1)]).collect()))
    }

    fn value(&mut self, support: &[usize]) -> Result<Option<f64>> {
        if let Some(v) = self.cache.get(support) {
            return Ok(*v);
        }
        let v = self.member(support)?.map(|m| sparsity_objective(&m));
        self.cache.insert(support.to_vec(), v);
        Ok(v)
    }
}

/// Whether `(fa, a)` is better than `(fb, b)`: smaller `f` beyond the tie tolerance, or a tie
/// and a lexicographically smaller support.
fn better(fa: f64, a: &[usize], fb: f64, b: &[usize], tie_tol: f64) -> bool {
    let tie = (fa - fb).abs() <= tie_tol * fa.abs().max(fb.abs());
    if tie { a < b } else { fa < fb }
}

/// Searches the sparsest member of the null space whose orthogonal complement has the
/// orthonormal row basis `w` (`r × k`). The support size is `r + 1`.
pub(crate) fn sparsest_member(
    w: MatRef<'_, f64>,
    options: &SparsestOptions,
) -> Result<SparsestOutcome> {
    let k = w.ncols();
    let s = w.nrows() + 1;
    debug_assert!(s <= k);
    let mut ev = Evaluator {
        w,
        cache: HashMap::new(),
    };
    let mut best: Option<(f64, Vec<usize>)> = None;
    let consider = |best: &mut Option<(f64, Vec<usize>)>, f: f64, t: &[usize]| {
        let replace = match best {
            None => true,
            Some((bf, bt)) => better(f, t, *bf, bt, options.tie_tol),
        };
        if replace {
            *best = Some((f, t.to_vec()));
        }
    };
    let mode;
    if binomial_capped(k, s, options.enumeration_limit).is_some() {
        mode = SearchMode::Enumerated;
        let mut t: Vec<usize> = (0..s).collect();
        loop {
            if let Some(f) = ev.value(&t)? {
                consider(&mut best, f, &t);
            }
            // Next combination in lexicographic order.
            let Some(i) = (0..s).rev().find(|&i| t[i] < k - s + i) else {
                break;
            };
            t[i] += 1;
            for j in i + 1..s {
                t[j] = t[j - 1] + 1;
            }
        }
    } else {
        mode = SearchMode::LocalSearch;
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        let mut starts: Vec<Vec<usize>> = Vec::new();
        let mut attempts = 0;
        while starts.len() < options.local_search_starts
            && attempts < 100 * options.local_search_starts
        {
            attempts += 1;
            let mut idx: Vec<usize> = (0..k).collect();
            for i in 0..s {
                let j = rng.random_range(i..k);
                idx.swap(i, j);
            }
            let mut t = idx[..s].to_vec();
            t.sort_unstable();
            if !starts.contains(&t) {
                starts.push(t);
            }
        }
        for start in starts {
            let mut t = start;
            let mut f = ev.value(&t)?;
            loop {
                let mut step: Option<(f64, Vec<usize>)> = None;
                for pos in 0..s {
                    for j in 0..k {
                        if t.binary_search(&j).is_ok() {
                            continue;
                        }
                        let mut cand = t.clone();
                        cand[pos] = j;
                        cand.sort_unstable();
                        let Some(fc) = ev.value(&cand)? else {
                            continue;
                        };
                        let improving = match f {
                            None => true,
                            Some(f0) => f0 - fc > options.tie_tol * f0.abs().max(fc.abs()),
                        };
                        if improving {
                            let replace = match &step {
                                None => true,
                                Some((bf, bt)) => better(fc, &cand, *bf, bt, options.tie_tol),
                            };
                            if replace {
                                step = Some((fc, cand));
                            }
                        }
                    }
                }
                match step {
                    Some((fc, cand)) => {
                        t = cand;
                        f = Some(fc);
                    }
                    None => break,
                }
            }
            if let Some(f) = f {
                consider(&mut best, f, &t);
            }
        }
    }
    let Some((best_f, support)) = best else {
        return Err(SolveError::NoValidSupport);
    };
    let member = ev.member(&support)?.ok_or(SolveError::NoValidSupport)?;
    let mut omega = vec![0.0; k];
    for (a, &j) in support.iter().enumerate() {
        omega[j] = member[a];
    }
    Ok(SparsestOutcome {
        omega,
        mode,
        supports_evaluated: ev.cache.len(),
        best_f,
    })
}

/// The rows `0..rank` of `Vᵀ`: an orthonormal basis of the complement of the null space
/// spanned by the last columns of `V`.
pub(crate) fn complement_rows(v: MatRef<'_, f64>, rank: usize) -> Mat<f64> {
    Mat::from_fn(rank, v.nrows(), |i, j| v[(j, i)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binomials() {
        assert_eq!(binomial_capped(5, 2, 100), Some(10));
        assert_eq!(binomial_capped(49, 7, 10_000), None);
        assert_eq!(binomial_capped(20, 10, 200_000), Some(184_756));
    }

    #[test]
    fn objective_is_one_on_vertices_and_scale_free() {
        assert!((sparsity_objective(&[0.0, 3.0, 0.0]) - 1.0).abs() < 1e-15);
        assert!((sparsity_objective(&[1.0, 1.0]) - 2.0).abs() < 1e-15);
        assert!((sparsity_objective(&[-2.0, 2.0]) - 2.0).abs() < 1e-15);
    }
}
