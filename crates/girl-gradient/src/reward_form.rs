//! Each estimator as a fixed linear form in the per-step scalar rewards, evaluated in
//! double-double arithmetic (docs/method.md §5.3, "The objective's arithmetic").
//!
//! Every estimator is linear in the reward, baselines included, so for one scalar reward `r`
//! (for instance `R(s, a; ω)` of a reward parameter `ω`)
//!
//! ```text
//! ĝ(r) = Σ_i Σ_t γᵗ κ_{i,t} r_{i,t},      κ_{i,t} ∈ R^d fixed by the data and the policy:
//!   R     κ_{i,t} = S⁽ⁱ⁾ / N
//!   RB    κ_{i,t,p} = (S_p⁽ⁱ⁾ − (S_p⁽ⁱ⁾)² Σ_k S_p⁽ᵏ⁾ / Σ_k (S_p⁽ᵏ⁾)²) / N
//!   G     κ_{i,t} = S_t⁽ⁱ⁾ / N
//!   GB    κ_{i,t,p} = (S_{t,p}⁽ⁱ⁾ − (S_{t,p}⁽ⁱ⁾)² Σ_k S_{t,p}⁽ᵏ⁾ / Σ_k (S_{t,p}⁽ᵏ⁾)²) / N
//!   eNAC  κ_{i,t} = (G ψ_i)_{1..d},  ψ_i = [Σ_t γᵗ g_t ; 1],  G = (Σ_k ψ_k ψ_kᵀ)⁺
//! ```
//!
//! (the sums over `k` in GB run over the episodes that have a step `t`; a baseline whose
//! denominator is 0 is 0, as in the estimators' own passes). A search that evaluates `ĝ` for
//! thousands of rewards computes `κ` once; each evaluation is then one pass over the steps in
//! which every reward-dependent operation is done with an error-free transformation (Knuth's
//! two-sum, Dekker's two-product), so the rounding of `ĝ(r)` no longer depends on
//! `r` at the level of `10⁻¹⁶·Σ|terms|` but of `10⁻³²·Σ|terms|`. The rounding of `κ` itself is
//! fixed (the same for every `r`), so it perturbs the estimator, not its differences between
//! nearby rewards.

use faer::Mat;
use girl_mdp::{Dataset, Episode};
use girl_policy::DifferentiablePolicy;

use crate::enac::EnacSolver;
use crate::{Estimator, GradientError, Result};

/// `(s, e)` with `s = fl(a + b)` and `s + e = a + b` exactly (Knuth's two-sum).
#[inline(always)]
pub fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `(hi, lo)` with `hi + lo = a` exactly and `hi` holding the leading 26 bits (Veltkamp's split).
#[inline(always)]
fn split(a: f64) -> (f64, f64) {
    const SPLITTER: f64 = 134_217_729.0; // 2^27 + 1
    let c = SPLITTER * a;
    let hi = c - (c - a);
    (hi, a - hi)
}

/// `(p, e)` with `p = fl(a·b)` and `p + e = a·b` exactly (Dekker's two-product, exact for
/// `|a|, |b| < 2^995` without underflow). Written without `f64::mul_add`, which compiles to a
/// library call on targets built without FMA (the default x86-64 target).
#[inline(always)]
pub fn two_product(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    (p, ((ah * bh - p) + ah * bl + al * bh) + al * bl)
}

/// A double-double number `hi + lo` (`|lo| ≤ ulp(hi)/2`), about 32 significant digits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DoubleDouble {
    /// The leading part, `fl(hi + lo)`.
    pub hi: f64,
    /// The trailing part.
    pub lo: f64,
}

impl DoubleDouble {
    /// Zero.
    pub const ZERO: Self = Self { hi: 0.0, lo: 0.0 };

    /// `x` exactly.
    #[inline(always)]
    pub fn from_f64(x: f64) -> Self {
        Self { hi: x, lo: 0.0 }
    }

    #[inline(always)]
    fn renormalized(hi: f64, lo: f64) -> Self {
        let (hi, lo) = two_sum(hi, lo);
        Self { hi, lo }
    }

    /// `self · x`.
    #[inline(always)]
    pub fn mul_f64(self, x: f64) -> Self {
        let (p, e) = two_product(self.hi, x);
        Self::renormalized(p, self.lo * x + e)
    }

    /// `Σ_j a_j b_j` as accurate as if computed in twice the working precision (Ogita, Rump and
    /// Oishi's Dot2: every product and sum error-free, the errors summed in `lo`).
    #[inline]
    pub fn dot(a: &[f64], b: &[f64]) -> Self {
        let (mut hi, mut lo) = (0.0, 0.0);
        for (&x, &y) in a.iter().zip(b) {
            let (p, pe) = two_product(x, y);
            let (s, se) = two_sum(hi, p);
            hi = s;
            lo += pe + se;
        }
        Self { hi, lo }
    }

    /// `self += a·b` for a double-double `a` and an `f64` `b`, Sum2-style: the leading parts
    /// error-free, every error term gathered in `lo` (renormalize with
    /// [`normalized`](Self::normalized) at the end).
    #[inline(always)]
    pub fn accumulate_product(&mut self, a: Self, b: f64) {
        let (p, pe) = two_product(a.hi, b);
        let (s, se) = two_sum(self.hi, p);
        self.hi = s;
        self.lo += se + (a.lo * b + pe);
    }

    /// The same number with `|lo| ≤ ulp(hi)/2`.
    #[inline(always)]
    pub fn normalized(self) -> Self {
        Self::renormalized(self.hi, self.lo)
    }

    /// The nearest `f64`.
    #[inline(always)]
    pub fn to_f64(self) -> f64 {
        self.hi + self.lo
    }
}

impl std::ops::Add for DoubleDouble {
    type Output = Self;

    /// `self + other` (sum of the parts with one two-sum, then renormalized).
    #[inline(always)]
    fn add(self, other: Self) -> Self {
        let (s, e) = two_sum(self.hi, other.hi);
        Self::renormalized(s, e + self.lo + other.lo)
    }
}

impl std::ops::Mul for DoubleDouble {
    type Output = Self;

    /// `self · other` (two-product of the leading parts plus the cross terms).
    #[inline(always)]
    fn mul(self, other: Self) -> Self {
        let (p, e) = two_product(self.hi, other.hi);
        Self::renormalized(p, e + self.hi * other.lo + self.lo * other.hi)
    }
}

/// An estimator as the linear form `r ↦ ĝ(r) = Σ_{i,t} γᵗ κ_{i,t} r_{i,t}` (module docs) of one
/// dataset and policy, for evaluating `ĝ` of many scalar rewards in double-double arithmetic.
#[derive(Debug, Clone)]
pub struct RewardLinearForm {
    d: usize,
    /// `κ` per episode (`N × d`: R, RB, eNAC) or per global step (`total_steps × d`: G, GB).
    kappa: Vec<f64>,
    per_step: bool,
    gamma_pow: Vec<f64>,
}

impl RewardLinearForm {
    /// Computes `κ` of `estimator` on `data` under `policy` (one pass over the scores).
    ///
    /// Errors: [`GradientError::Overflow`] when a score or `κ` is not finite (the estimators'
    /// own passes name the step: run one of them for the location).
    pub fn new<P>(estimator: Estimator, data: &Dataset, policy: &P, gamma: f64) -> Result<Self>
    where
        P: DifferentiablePolicy + ?Sized,
    {
        let d = policy.n_params();
        let n = data.n_episodes();
        let t_max = data.max_episode_len();
        let mut gamma_pow = Vec::with_capacity(t_max);
        let mut g = 1.0;
        for _ in 0..t_max {
            gamma_pow.push(g);
            g *= gamma;
        }
        let inv_n = 1.0 / n as f64;
        let per_step = matches!(estimator, Estimator::Gpomdp | Estimator::GpomdpBaseline);
        let mut score = vec![0.0; d];
        let mut running = vec![0.0; d];
        let kappa = if per_step {
            // Running scores S_t of every step.
            let mut kappa = vec![0.0; data.total_steps() * d];
            for (i, ep) in data.episodes().enumerate() {
                let start = data.offsets()[i];
                running.fill(0.0);
                for t in 0..ep.len() {
                    policy.score(ep.state(t), ep.action(t), &mut score);
                    for (x, &s) in running.iter_mut().zip(&score) {
                        *x += s;
                    }
                    kappa[(start + t) * d..(start + t + 1) * d].copy_from_slice(&running);
                }
            }
            if estimator == Estimator::GpomdpBaseline {
                // Σ_k S_{t,p} and Σ_k S_{t,p}² over the episodes with a step t.
                let mut lin = vec![0.0; t_max * d];
                let mut sq = vec![0.0; t_max * d];
                for (i, ep) in data.episodes().enumerate() {
                    let start = data.offsets()[i];
                    for t in 0..ep.len() {
                        let s = &kappa[(start + t) * d..(start + t + 1) * d];
                        for p in 0..d {
                            lin[t * d + p] += s[p];
                            sq[t * d + p] += s[p] * s[p];
                        }
                    }
                }
                for (i, ep) in data.episodes().enumerate() {
                    let start = data.offsets()[i];
                    for t in 0..ep.len() {
                        let s = &mut kappa[(start + t) * d..(start + t + 1) * d];
                        for p in 0..d {
                            let z = sq[t * d + p];
                            if z > 0.0 {
                                s[p] -= s[p] * s[p] * lin[t * d + p] / z;
                            }
                        }
                    }
                }
            }
            for x in &mut kappa {
                *x *= inv_n;
            }
            kappa
        } else {
            let discounted = estimator == Estimator::Enac;
            let mut kappa = vec![0.0; n * d];
            for (i, ep) in data.episodes().enumerate() {
                running.fill(0.0);
                for t in 0..ep.len() {
                    policy.score(ep.state(t), ep.action(t), &mut score);
                    let w = if discounted { gamma_pow[t] } else { 1.0 };
                    for (x, &s) in running.iter_mut().zip(&score) {
                        *x += w * s;
                    }
                }
                kappa[i * d..(i + 1) * d].copy_from_slice(&running);
            }
            match estimator {
                Estimator::Reinforce => {
                    for x in &mut kappa {
                        *x *= inv_n;
                    }
                }
                Estimator::ReinforceBaseline => {
                    let mut lin = vec![0.0; d];
                    let mut sq = vec![0.0; d];
                    for s in kappa.chunks_exact(d) {
                        for p in 0..d {
                            lin[p] += s[p];
                            sq[p] += s[p] * s[p];
                        }
                    }
                    for s in kappa.chunks_exact_mut(d) {
                        for p in 0..d {
                            if sq[p] > 0.0 {
                                s[p] -= s[p] * s[p] * lin[p] / sq[p];
                            }
                            s[p] *= inv_n;
                        }
                    }
                }
                Estimator::Enac => {
                    let k = d + 1;
                    let mut normal = vec![0.0; k * k];
                    let mut psi = vec![0.0; k];
                    for s in kappa.chunks_exact(d) {
                        psi[..d].copy_from_slice(s);
                        psi[d] = 1.0;
                        for a in 0..k {
                            for b in 0..k {
                                normal[a * k + b] += psi[a] * psi[b];
                            }
                        }
                    }
                    if !normal.iter().all(|x| x.is_finite()) {
                        return Err(GradientError::Overflow);
                    }
                    let mut solver = EnacSolver::default();
                    solver.factor(&normal, k)?;
                    let ginv = &solver.ginv;
                    for s in kappa.chunks_exact_mut(d) {
                        psi[..d].copy_from_slice(s);
                        psi[d] = 1.0;
                        for (p, x) in s.iter_mut().enumerate() {
                            *x = (0..k).map(|c| ginv[p * k + c] * psi[c]).sum();
                        }
                    }
                }
                Estimator::Gpomdp | Estimator::GpomdpBaseline => unreachable!("per-step above"),
            }
            kappa
        };
        if !kappa.iter().all(|x| x.is_finite()) {
            return Err(GradientError::Overflow);
        }
        Ok(Self {
            d,
            kappa,
            per_step,
            gamma_pow,
        })
    }

    /// The number of policy parameters `d`.
    pub fn n_params(&self) -> usize {
        self.d
    }

    /// `ĝ(r) = Σ_{i,t} γᵗ κ_{i,t} r_{i,t}` in double-double arithmetic, with `r_{i,t} =
    /// reward(episode i, t)` given as a double-double (a reward computed in plain `f64` passes
    /// `DoubleDouble::from_f64`). Writes `ĝ` into `out` (length `d`) and returns the GIRL
    /// objective `½‖ĝ‖²` computed from the unrounded `ĝ`. `data` must be the dataset the form was
    /// built on.
    pub fn evaluate<F>(&self, data: &Dataset, reward: F, out: &mut [DoubleDouble]) -> f64
    where
        F: Fn(&Episode<'_>, usize) -> DoubleDouble,
    {
        let d = self.d;
        let out = &mut out[..d];
        out.fill(DoubleDouble::ZERO);
        for (i, ep) in data.episodes().enumerate() {
            if self.per_step {
                let start = data.offsets()[i];
                let kappa = &self.kappa[start * d..(start + ep.len()) * d];
                for (t, k_t) in kappa.chunks_exact(d).enumerate() {
                    let mut r = DoubleDouble::ZERO;
                    r.accumulate_product(reward(&ep, t), self.gamma_pow[t]);
                    for (g, &k) in out.iter_mut().zip(k_t) {
                        g.accumulate_product(r, k);
                    }
                }
            } else {
                let mut ret = DoubleDouble::ZERO;
                for t in 0..ep.len() {
                    ret.accumulate_product(reward(&ep, t), self.gamma_pow[t]);
                }
                let kappa = &self.kappa[i * d..(i + 1) * d];
                for (g, &k) in out.iter_mut().zip(kappa) {
                    g.accumulate_product(ret, k);
                }
            }
        }
        for g in out.iter_mut() {
            *g = g.normalized();
        }
        let mut c = DoubleDouble::ZERO;
        for g in &out[..d] {
            c = c + *g * *g;
        }
        0.5 * c.to_f64()
    }

    /// `D` column by column through the form (`q` evaluations with the rewards `φ_r`), each
    /// entry rounded once: an independent computation of the estimators' Jacobian.
    pub fn jacobian(&self, data: &Dataset) -> Mat<f64> {
        let mut d_mat = Mat::zeros(self.d, data.feature_dim());
        let mut g = vec![DoubleDouble::ZERO; self.d];
        for r in 0..data.feature_dim() {
            self.evaluate(
                data,
                |ep, t| DoubleDouble::from_f64(ep.features(t)[r]),
                &mut g,
            );
            for (p, x) in g.iter().enumerate() {
                d_mat[(p, r)] = x.to_f64();
            }
        }
        d_mat
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_sum_and_two_product_are_exact() {
        let (s, e) = two_sum(1e16, 1.0);
        assert_eq!((s, e), (1e16, 1.0));
        let a = 1.0 + f64::EPSILON;
        let (p, e) = two_product(a, a);
        // (1 + ε)² = 1 + 2ε + ε²: the ε² is the error term.
        assert_eq!(
            (p, e),
            (1.0 + 2.0 * f64::EPSILON, f64::EPSILON * f64::EPSILON)
        );
    }

    #[test]
    fn dot_keeps_what_plain_summation_cancels() {
        let a = [1e16, 1.0, -1e16, 0.5];
        let b = [1.0, 1.0, 1.0, 3.0];
        let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert_eq!(plain, 1.5); // the 1.0 is lost against 1e16
        assert_eq!(DoubleDouble::dot(&a, &b).to_f64(), 2.5);
        let x = DoubleDouble::from_f64(3.0) * DoubleDouble::from_f64(1.0 / 3.0);
        assert_eq!(x.hi + x.lo, 3.0 * (1.0 / 3.0));
    }
}
