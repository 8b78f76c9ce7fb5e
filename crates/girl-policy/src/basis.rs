//! State bases `ψ(s) ∈ R^k` for policies whose mean or preferences are linear in θ.
//!
//! The paper's section "Approximated Expert's Policy Parameters" and docs/method.md §7.4 fit a
//! Gaussian with mean `θᵀψ(s)` for three bases (linear, degree-3 polynomial, 5 Gaussian RBFs);
//! §8 uses `ψ(s) = [1, p, v]` (the degree-1 polynomial) for the mountain-car Gibbs policy.

use std::fmt;
use std::sync::Arc;

use girl_mdp::StateActionFeatures;

use crate::{PolicyError, Result};

/// Number of basis values policies evaluate at once on the stack when they cannot use the
/// caller's buffer: bases of any size are evaluated in blocks of this many, without allocating.
pub(crate) const BASIS_CHUNK: usize = 32;

/// A map from a state `s ∈ R^n` to `k = dim()` basis values `ψ(s)`.
///
/// Evaluation writes into a caller-provided buffer and must not allocate: policies call it once
/// per step. Implementations must be deterministic functions of the state.
pub trait StateBasis: fmt::Debug {
    /// State dimension `n` the basis expects.
    fn state_dim(&self) -> usize;
    /// Number of basis functions `k`.
    fn dim(&self) -> usize;
    /// Writes `ψ(state)` into `out` (length `dim()`).
    fn evaluate(&self, state: &[f64], out: &mut [f64]);
    /// Writes `ψ_first(state), …, ψ_{first+out.len()−1}(state)` into `out`.
    ///
    /// Policies use it to evaluate large bases in blocks of a small stack buffer. The default
    /// evaluates the whole basis into a stack buffer and copies the block out; it panics if
    /// `dim()` exceeds [`MAX_DEFAULT_RANGE_DIM`]. The bases of this module override it with
    /// direct per-component evaluation.
    fn evaluate_range(&self, state: &[f64], first: usize, out: &mut [f64]) {
        let k = self.dim();
        assert!(
            k <= MAX_DEFAULT_RANGE_DIM,
            "the default StateBasis::evaluate_range supports at most {MAX_DEFAULT_RANGE_DIM} \
             basis functions (this basis has {k}); override it"
        );
        let mut buf = [0.0f64; MAX_DEFAULT_RANGE_DIM];
        self.evaluate(state, &mut buf[..k]);
        out.copy_from_slice(&buf[first..first + out.len()]);
    }
}

/// Largest basis the default [`StateBasis::evaluate_range`] handles (it evaluates the whole
/// basis into a stack buffer of this size).
pub const MAX_DEFAULT_RANGE_DIM: usize = 1024;

/// Calls `f(first, block)` for consecutive blocks `ψ_first..ψ_{first+block.len()}` of `ψ(state)`,
/// at most [`BASIS_CHUNK`] values each, from a stack buffer.
#[inline]
pub(crate) fn for_each_block<B: StateBasis + ?Sized>(
    basis: &B,
    state: &[f64],
    mut f: impl FnMut(usize, &[f64]),
) {
    let k = basis.dim();
    let mut buf = [0.0f64; BASIS_CHUNK];
    if k <= BASIS_CHUNK {
        basis.evaluate(state, &mut buf[..k]);
        f(0, &buf[..k]);
        return;
    }
    let mut first = 0;
    while first < k {
        let len = BASIS_CHUNK.min(k - first);
        basis.evaluate_range(state, first, &mut buf[..len]);
        f(first, &buf[..len]);
        first += len;
    }
}

/// The identity basis `ψ(s) = s` (`k = n`), no constant.
///
/// docs/method.md §7.4 (a): the linear mean `θ s` of the 1-D LQR experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinearBasis {
    state_dim: usize,
}

impl LinearBasis {
    /// `ψ(s) = s` for `state_dim`-dimensional states (`state_dim > 0`).
    pub fn new(state_dim: usize) -> Result<Self> {
        if state_dim == 0 {
            return Err(PolicyError::Dimension(
                "a linear basis needs a positive state dimension".into(),
            ));
        }
        Ok(Self { state_dim })
    }
}

impl StateBasis for LinearBasis {
    fn state_dim(&self) -> usize {
        self.state_dim
    }

    fn dim(&self) -> usize {
        self.state_dim
    }

    #[inline]
    fn evaluate(&self, state: &[f64], out: &mut [f64]) {
        out[..self.state_dim].copy_from_slice(&state[..self.state_dim]);
    }

    #[inline]
    fn evaluate_range(&self, state: &[f64], first: usize, out: &mut [f64]) {
        out.copy_from_slice(&state[first..first + out.len()]);
    }
}

/// Per-component polynomial of degree `D` with one constant:
/// `ψ(s) = [1, s_0, s_0², …, s_0^D, s_1, …, s_1^D, …, s_{n−1}^D]` (`k = 1 + n·D`).
///
/// No cross terms (`s_0 s_1`): each component gets its own powers, so the size grows linearly in
/// `n`. In one dimension with `D = 3` this is exactly docs/method.md §7.4 (b), `[1, s, s², s³]`; with
/// `n = 2, D = 1` it is the mountain-car basis `[1, p, v]` of docs/method.md §8.
/// Component `1 + j·D + (p − 1)` is `s_j^p`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PolynomialBasis {
    state_dim: usize,
    degree: usize,
}

impl PolynomialBasis {
    /// Degree-`degree` per-component polynomial with constant (`state_dim > 0`, `degree > 0`).
    pub fn new(state_dim: usize, degree: usize) -> Result<Self> {
        if state_dim == 0 || degree == 0 {
            return Err(PolicyError::Dimension(format!(
                "a polynomial basis needs a positive state dimension and degree \
                 (got {state_dim} and {degree})"
            )));
        }
        if state_dim
            .checked_mul(degree)
            .and_then(|k| k.checked_add(1))
            .is_none()
        {
            return Err(PolicyError::Dimension(format!(
                "a polynomial basis of degree {degree} in {state_dim} dimensions has more than \
                 2^64 components"
            )));
        }
        Ok(Self { state_dim, degree })
    }

    /// The degree `D`.
    pub fn degree(&self) -> usize {
        self.degree
    }
}

impl StateBasis for PolynomialBasis {
    fn state_dim(&self) -> usize {
        self.state_dim
    }

    fn dim(&self) -> usize {
        1 + self.state_dim * self.degree
    }

    #[inline]
    fn evaluate(&self, state: &[f64], out: &mut [f64]) {
        out[0] = 1.0;
        let d = self.degree;
        for j in 0..self.state_dim {
            let s = state[j];
            let mut power = 1.0;
            for p in 0..d {
                power *= s;
                out[1 + j * d + p] = power;
            }
        }
    }

    fn evaluate_range(&self, state: &[f64], first: usize, out: &mut [f64]) {
        let d = self.degree;
        for (i, o) in out.iter_mut().enumerate() {
            let l = first + i;
            *o = if l == 0 {
                1.0
            } else {
                let (j, p) = ((l - 1) / d, (l - 1) % d + 1);
                // Repeated multiplication, matching `evaluate` bit for bit.
                let mut power = 1.0;
                for _ in 0..p {
                    power *= state[j];
                }
                power
            };
        }
    }
}

/// Gaussian radial basis functions `ψ_j(s) = exp(−Σ_i (s_i − c_{j,i})² / b_i)`, `j = 0..k`.
///
/// `b_i` is the **width** in the sense of docs/method.md §1 (the full denominator, not σ or 2σ²); with
/// one width for all components, `ψ_j(s) = exp(−‖s − c_j‖² / b)`. No normalization and no
/// constant term (docs/method.md §7.4 (c)).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianRbfBasis {
    state_dim: usize,
    /// `k × n`, row-major: centre `j` is `centres[j·n .. (j+1)·n]`.
    centres: Vec<f64>,
    /// `1 / b_i`, length `n`.
    inv_widths: Vec<f64>,
    widths: Vec<f64>,
}

impl GaussianRbfBasis {
    /// RBFs with centres `centres` (`k × state_dim`, row-major) and one width `b > 0` for every
    /// component: `ψ_j(s) = exp(−‖s − c_j‖²/b)`.
    pub fn new(state_dim: usize, centres: Vec<f64>, width: f64) -> Result<Self> {
        Self::with_widths(state_dim, centres, vec![width; state_dim])
    }

    /// RBFs with one width `b_i > 0` per state component:
    /// `ψ_j(s) = exp(−Σ_i (s_i − c_{j,i})²/b_i)`.
    pub fn with_widths(state_dim: usize, centres: Vec<f64>, widths: Vec<f64>) -> Result<Self> {
        if state_dim == 0 {
            return Err(PolicyError::Dimension(
                "an RBF basis needs a positive state dimension".into(),
            ));
        }
        if centres.is_empty() || !centres.len().is_multiple_of(state_dim) {
            return Err(PolicyError::Dimension(format!(
                "{} centre coordinates is not a positive multiple of the state dimension {state_dim}",
                centres.len()
            )));
        }
        if widths.len() != state_dim {
            return Err(PolicyError::Dimension(format!(
                "{} widths for a {state_dim}-dimensional state",
                widths.len()
            )));
        }
        if let Some(c) = centres.iter().find(|c| !c.is_finite()) {
            return Err(PolicyError::InvalidBasis(format!(
                "RBF centre coordinate {c} is not finite"
            )));
        }
        if let Some(b) = widths.iter().find(|b| !(b.is_finite() && **b > 0.0)) {
            return Err(PolicyError::InvalidBasis(format!(
                "RBF width {b} is not a finite positive number"
            )));
        }
        Ok(Self {
            state_dim,
            inv_widths: widths.iter().map(|b| 1.0 / b).collect(),
            centres,
            widths,
        })
    }

    /// A tensor grid of RBFs with the generator of the authors' ReLe toolbox
    /// (`GaussianRbf::generate(numb_centers, range)`, used for the paper's Fig. 3).
    ///
    /// For state component `i` with range `[lo_i, hi_i]` and `k_i` centres:
    /// - margin `m_i = (hi_i − lo_i)/k_i`; centres `linspace(lo_i − m_i/10, hi_i + m_i/10, k_i)`
    ///   (the midpoint `(lo_i + hi_i)/2` when `k_i = 1`);
    /// - width `b_i = (hi_i − lo_i)² / k_i³`.
    ///
    /// With `k = 5` on `[−4, 4]`: `m = 1.6`, centres `linspace(−4.16, 4.16, 5) =
    /// {−4.16, −2.08, 0, 2.08, 4.16}` and `b = 64/125 = 0.512`, exactly docs/method.md §7.4 (c)
    /// ([`paper_rbf_1d`](Self::paper_rbf_1d)). The paper's "overlapping factor of 0.25" is not a
    /// parameter of this generator; these formulas are what produced the published numbers.
    ///
    /// The grid is ordered with the first component slowest: centre index
    /// `j = ((i_0·k_1 + i_1)·k_2 + i_2)…`.
    pub fn uniform_grid(counts: &[usize], ranges: &[(f64, f64)]) -> Result<Self> {
        if counts.is_empty() || counts.len() != ranges.len() {
            return Err(PolicyError::Dimension(format!(
                "{} centre counts for {} ranges (need one positive count per state component)",
                counts.len(),
                ranges.len()
            )));
        }
        if counts.contains(&0) {
            return Err(PolicyError::Dimension(
                "every state component needs at least one RBF centre".into(),
            ));
        }
        for &(lo, hi) in ranges {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(PolicyError::InvalidBasis(format!(
                    "RBF range [{lo}, {hi}] is not a finite non-empty interval"
                )));
            }
        }
        let n = counts.len();
        let axes: Vec<Vec<f64>> = counts
            .iter()
            .zip(ranges)
            .map(|(&k, &(lo, hi))| {
                if k == 1 {
                    return vec![(lo + hi) / 2.0];
                }
                let margin = (hi - lo) / k as f64 * 0.1;
                let (a, b) = (lo - margin, hi + margin);
                let last = (k - 1) as f64;
                // (a·(k−1−i) + b·i)/(k−1): symmetric ranges give an exact 0 at the middle.
                (0..k)
                    .map(|i| (a * (last - i as f64) + b * i as f64) / last)
                    .collect()
            })
            .collect();
        let widths: Vec<f64> = counts
            .iter()
            .zip(ranges)
            .map(|(&k, &(lo, hi))| (hi - lo) * (hi - lo) / (k * k * k) as f64)
            .collect();
        let total: usize = counts.iter().product();
        let mut centres = Vec::with_capacity(total * n);
        for j in 0..total {
            let mut rest = j;
            let mut idx = vec![0usize; n];
            for i in (0..n).rev() {
                idx[i] = rest % counts[i];
                rest /= counts[i];
            }
            centres.extend((0..n).map(|i| axes[i][idx[i]]));
        }
        Self::with_widths(n, centres, widths)
    }

    /// The paper's 5 RBFs on `[−4, 4]` (docs/method.md §7.4 (c)): centres
    /// `{−4.16, −2.08, 0, 2.08, 4.16}`, width `b = 0.512`; `uniform_grid(&[5], &[(−4, 4)])`.
    pub fn paper_rbf_1d() -> Self {
        Self::uniform_grid(&[5], &[(-4.0, 4.0)]).expect("valid constant arguments")
    }

    /// The centres, `k × n` row-major.
    pub fn centres(&self) -> &[f64] {
        &self.centres
    }

    /// The widths `b_i`, one per state component.
    pub fn widths(&self) -> &[f64] {
        &self.widths
    }

    #[inline]
    fn value(&self, state: &[f64], j: usize) -> f64 {
        let n = self.state_dim;
        let c = &self.centres[j * n..(j + 1) * n];
        let mut e = 0.0;
        for i in 0..n {
            let d = state[i] - c[i];
            e += d * d * self.inv_widths[i];
        }
        (-e).exp()
    }
}

impl StateBasis for GaussianRbfBasis {
    fn state_dim(&self) -> usize {
        self.state_dim
    }

    fn dim(&self) -> usize {
        self.centres.len() / self.state_dim
    }

    #[inline]
    fn evaluate(&self, state: &[f64], out: &mut [f64]) {
        for (j, o) in out[..self.dim()].iter_mut().enumerate() {
            *o = self.value(state, j);
        }
    }

    #[inline]
    fn evaluate_range(&self, state: &[f64], first: usize, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.value(state, first + i);
        }
    }
}

/// A user-defined basis shared between policies: `Arc<dyn StateBasis + Send + Sync>`.
///
/// Two `SharedBasis` values are equal when they point to the same basis object
/// ([`Arc::ptr_eq`]): an arbitrary basis has no structural equality.
#[derive(Debug, Clone)]
pub struct SharedBasis(pub Arc<dyn StateBasis + Send + Sync>);

impl PartialEq for SharedBasis {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// The state bases a policy can hold: the built-in ones (cheap to compare, no virtual calls)
/// or a user-defined [`SharedBasis`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum StateBasisKind {
    /// `ψ(s) = s`.
    Linear(LinearBasis),
    /// `[1, s_j^1..s_j^D for each j]`.
    Polynomial(PolynomialBasis),
    /// `exp(−Σ_i (s_i − c_{j,i})²/b_i)`.
    GaussianRbf(GaussianRbfBasis),
    /// Any other basis.
    Custom(SharedBasis),
}

impl From<LinearBasis> for StateBasisKind {
    fn from(b: LinearBasis) -> Self {
        StateBasisKind::Linear(b)
    }
}

impl From<PolynomialBasis> for StateBasisKind {
    fn from(b: PolynomialBasis) -> Self {
        StateBasisKind::Polynomial(b)
    }
}

impl From<GaussianRbfBasis> for StateBasisKind {
    fn from(b: GaussianRbfBasis) -> Self {
        StateBasisKind::GaussianRbf(b)
    }
}

impl From<Arc<dyn StateBasis + Send + Sync>> for StateBasisKind {
    fn from(b: Arc<dyn StateBasis + Send + Sync>) -> Self {
        StateBasisKind::Custom(SharedBasis(b))
    }
}

macro_rules! dispatch {
    ($self:expr, $b:ident => $e:expr) => {
        match $self {
            StateBasisKind::Linear($b) => $e,
            StateBasisKind::Polynomial($b) => $e,
            StateBasisKind::GaussianRbf($b) => $e,
            StateBasisKind::Custom(SharedBasis($b)) => $e,
        }
    };
}

impl StateBasis for StateBasisKind {
    #[inline]
    fn state_dim(&self) -> usize {
        dispatch!(self, b => b.state_dim())
    }

    #[inline]
    fn dim(&self) -> usize {
        dispatch!(self, b => b.dim())
    }

    #[inline]
    fn evaluate(&self, state: &[f64], out: &mut [f64]) {
        dispatch!(self, b => b.evaluate(state, out))
    }

    #[inline]
    fn evaluate_range(&self, state: &[f64], first: usize, out: &mut [f64]) {
        dispatch!(self, b => b.evaluate_range(state, first, out))
    }
}

/// State-action features for `A` discrete actions built from a state basis by blocks:
/// `φ(s, a)` is `ψ(s)` in the block of action `a` and zero elsewhere.
///
/// With `reference = Some(r)` action `r` has no block (its features are all zero, so a linear
/// preference `θᵀφ(s, r) = 0`), and the blocks are those of the other actions in increasing
/// order: `dim = (A − 1)·k`, block of `b` at `(b − [b > r])·k`. This is the Gibbs preference
/// parametrization of docs/method.md §8 (`θ = [θ_0(1, p, v), θ_1(1, p, v)]`, action 2 the reference).
/// With `reference = None` every action has a block (`dim = A·k`), as in LSPI's Q-features.
///
/// Actions are integral `f64` in a one-dimensional action; [`evaluate`](StateActionFeatures::evaluate)
/// panics on an action that is not one of `0..A` (validate datasets first, e.g. with
/// [`GibbsPolicy::check_dataset`](crate::GibbsPolicy::check_dataset)).
#[derive(Debug, Clone, PartialEq)]
pub struct ActionBlockBasis {
    basis: StateBasisKind,
    n_actions: usize,
    reference: Option<usize>,
}

impl ActionBlockBasis {
    /// Blocks of `basis` for `n_actions ≥ 1` actions (≥ 2 with a reference), `reference < n_actions`.
    pub fn new(
        basis: impl Into<StateBasisKind>,
        n_actions: usize,
        reference: Option<usize>,
    ) -> Result<Self> {
        let basis = basis.into();
        let min_actions = if reference.is_some() { 2 } else { 1 };
        if n_actions < min_actions {
            return Err(PolicyError::Dimension(format!(
                "{n_actions} actions: need at least {min_actions}"
            )));
        }
        if let Some(r) = reference.filter(|&r| r >= n_actions) {
            return Err(PolicyError::Dimension(format!(
                "reference action {r} is not one of 0..{n_actions}"
            )));
        }
        if basis.dim() == 0 || basis.state_dim() == 0 {
            return Err(PolicyError::Dimension(
                "the state basis has no functions or no state components".into(),
            ));
        }
        Ok(Self {
            basis,
            n_actions,
            reference,
        })
    }

    /// The state basis `ψ`.
    pub fn basis(&self) -> &StateBasisKind {
        &self.basis
    }

    /// Number of actions `A`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// The reference action, if any.
    pub fn reference(&self) -> Option<usize> {
        self.reference
    }

    /// Number of blocks (`A − 1` with a reference, `A` without).
    pub fn n_blocks(&self) -> usize {
        self.n_actions - usize::from(self.reference.is_some())
    }

    /// The block index of action `b`, `None` for the reference action.
    #[inline]
    pub fn block_of(&self, b: usize) -> Option<usize> {
        match self.reference {
            Some(r) if b == r => None,
            Some(r) if b > r => Some(b - 1),
            _ => Some(b),
        }
    }
}

impl StateActionFeatures for ActionBlockBasis {
    fn dim(&self) -> usize {
        self.n_blocks() * self.basis.dim()
    }

    fn evaluate(&self, state: &[f64], action: &[f64], out: &mut [f64]) {
        let a = action[0];
        assert!(
            a >= 0.0 && a.fract() == 0.0 && (a as usize) < self.n_actions,
            "action {a} is not one of 0..{}",
            self.n_actions
        );
        let k = self.basis.dim();
        out.fill(0.0);
        if let Some(block) = self.block_of(a as usize) {
            self.basis
                .evaluate(state, &mut out[block * k..(block + 1) * k]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_ranges_match(basis: &dyn StateBasis, state: &[f64]) {
        let k = basis.dim();
        let mut full = vec![0.0; k];
        basis.evaluate(state, &mut full);
        for first in 0..k {
            for len in 1..=(k - first) {
                let mut part = vec![0.0; len];
                basis.evaluate_range(state, first, &mut part);
                assert_eq!(part, full[first..first + len], "first {first}, len {len}");
            }
        }
    }

    #[test]
    fn polynomial_layout_is_constant_then_powers_per_component() {
        let p = PolynomialBasis::new(1, 3).unwrap();
        let mut out = [0.0; 4];
        p.evaluate(&[2.0], &mut out);
        assert_eq!(out, [1.0, 2.0, 4.0, 8.0]);
        let p = PolynomialBasis::new(2, 2).unwrap();
        assert_eq!(p.dim(), 5);
        let mut out = [0.0; 5];
        p.evaluate(&[3.0, -2.0], &mut out);
        assert_eq!(out, [1.0, 3.0, 9.0, -2.0, 4.0]);
        all_ranges_match(&p, &[3.0, -2.0]);
        let mc = PolynomialBasis::new(2, 1).unwrap();
        let mut out = [0.0; 3];
        mc.evaluate(&[-0.5, 0.01], &mut out);
        assert_eq!(out, [1.0, -0.5, 0.01]);
    }

    #[test]
    fn paper_rbfs_have_the_published_centres_and_width() {
        let b = GaussianRbfBasis::paper_rbf_1d();
        let expected = [-4.16, -2.08, 0.0, 2.08, 4.16];
        assert_eq!(b.dim(), 5);
        for (c, e) in b.centres().iter().zip(expected) {
            assert!((c - e).abs() <= 1e-15 * 4.16, "{c} vs {e}");
        }
        assert_eq!(b.centres()[2], 0.0);
        assert_eq!(b.widths(), &[0.512]);
        let mut out = [0.0; 5];
        b.evaluate(&[1.0], &mut out);
        for j in 0..5 {
            let e = (-(1.0 - expected[j]).powi(2) / 0.512).exp();
            assert!((out[j] - e).abs() < 1e-14);
        }
        all_ranges_match(&b, &[0.3]);
    }

    #[test]
    fn rbf_grid_is_first_component_major_with_rele_widths() {
        let b = GaussianRbfBasis::uniform_grid(&[2, 3], &[(0.0, 1.0), (-1.0, 1.0)]).unwrap();
        assert_eq!(b.dim(), 6);
        assert_eq!(b.widths(), &[1.0 / 8.0, 4.0 / 27.0]);
        let c = b.centres();
        // Component 0: linspace(-0.05, 1.05, 2); component 1: linspace(-1 - 2/30, 1 + 2/30, 3).
        let m1 = 2.0 / 3.0 * 0.1;
        let expected = [
            [-0.05, -1.0 - m1],
            [-0.05, 0.0],
            [-0.05, 1.0 + m1],
            [1.05, -1.0 - m1],
            [1.05, 0.0],
            [1.05, 1.0 + m1],
        ];
        for j in 0..6 {
            for i in 0..2 {
                assert!((c[j * 2 + i] - expected[j][i]).abs() < 1e-15, "{c:?}");
            }
        }
        let mut out = [0.0; 6];
        let s = [0.2, 0.4];
        b.evaluate(&s, &mut out);
        for j in 0..6 {
            let e = (-(s[0] - c[2 * j]).powi(2) * 8.0 - (s[1] - c[2 * j + 1]).powi(2) * 27.0 / 4.0)
                .exp();
            assert!((out[j] - e).abs() < 1e-14);
        }
        all_ranges_match(&b, &s);
        let single = GaussianRbfBasis::uniform_grid(&[1], &[(2.0, 4.0)]).unwrap();
        assert_eq!(single.centres(), &[3.0]);
        assert_eq!(single.widths(), &[4.0]);
    }

    #[test]
    fn bad_bases_are_typed_errors() {
        assert!(matches!(
            LinearBasis::new(0),
            Err(PolicyError::Dimension(_))
        ));
        assert!(matches!(
            PolynomialBasis::new(1, 0),
            Err(PolicyError::Dimension(_))
        ));
        assert!(matches!(
            GaussianRbfBasis::new(2, vec![0.0; 3], 1.0),
            Err(PolicyError::Dimension(_))
        ));
        assert!(matches!(
            GaussianRbfBasis::new(1, vec![0.0], 0.0),
            Err(PolicyError::InvalidBasis(_))
        ));
        assert!(matches!(
            GaussianRbfBasis::uniform_grid(&[3], &[(1.0, 1.0)]),
            Err(PolicyError::InvalidBasis(_))
        ));
        assert!(matches!(
            ActionBlockBasis::new(LinearBasis::new(1).unwrap(), 3, Some(3)),
            Err(PolicyError::Dimension(_))
        ));
    }

    #[derive(Debug)]
    struct Squares(usize);
    impl StateBasis for Squares {
        fn state_dim(&self) -> usize {
            1
        }
        fn dim(&self) -> usize {
            self.0
        }
        fn evaluate(&self, state: &[f64], out: &mut [f64]) {
            for (j, o) in out.iter_mut().enumerate() {
                *o = state[0] * j as f64;
            }
        }
    }

    #[test]
    fn blocks_large_bases_and_custom_bases_evaluate_consistently() {
        // 70 RBFs: more than one stack block.
        let centres: Vec<f64> = (0..70).map(|j| j as f64 * 0.1).collect();
        let rbf = GaussianRbfBasis::new(1, centres, 0.3).unwrap();
        let mut full = vec![0.0; 70];
        rbf.evaluate(&[2.0], &mut full);
        let mut blocks = vec![0.0; 70];
        for_each_block(&rbf, &[2.0], |first, b| {
            blocks[first..first + b.len()].copy_from_slice(b)
        });
        assert_eq!(full, blocks);
        let custom =
            StateBasisKind::from(Arc::new(Squares(40)) as Arc<dyn StateBasis + Send + Sync>);
        all_ranges_match(&custom, &[1.5]);
        assert_eq!(custom, custom.clone());
        let other =
            StateBasisKind::from(Arc::new(Squares(40)) as Arc<dyn StateBasis + Send + Sync>);
        assert_ne!(custom, other);
    }

    #[test]
    fn action_blocks_put_psi_in_the_block_of_the_action() {
        let f = ActionBlockBasis::new(PolynomialBasis::new(2, 1).unwrap(), 3, Some(2)).unwrap();
        assert_eq!(StateActionFeatures::dim(&f), 6);
        let mut out = [9.0; 6];
        f.evaluate(&[0.5, -0.1], &[1.0], &mut out);
        assert_eq!(out, [0.0, 0.0, 0.0, 1.0, 0.5, -0.1]);
        f.evaluate(&[0.5, -0.1], &[2.0], &mut out);
        assert_eq!(out, [0.0; 6]);
        let g = ActionBlockBasis::new(LinearBasis::new(1).unwrap(), 3, Some(0)).unwrap();
        let mut out = [9.0; 2];
        g.evaluate(&[4.0], &[2.0], &mut out);
        assert_eq!(out, [0.0, 4.0]);
        let h = ActionBlockBasis::new(LinearBasis::new(1).unwrap(), 2, None).unwrap();
        assert_eq!(StateActionFeatures::dim(&h), 2);
        let mut out = [9.0; 2];
        h.evaluate(&[4.0], &[0.0], &mut out);
        assert_eq!(out, [4.0, 0.0]);
    }
}
