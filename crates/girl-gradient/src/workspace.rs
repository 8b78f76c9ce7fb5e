//! The estimator kernels and their reusable accumulators.
//!
//! Finiteness: the hot loops do not test every score and reward. Non-finite values are absorbing
//! under the sums and products of every estimator (`NaN` stays `NaN`, `±∞·x` is `±∞` or `NaN`),
//! so a non-finite score or reward anywhere makes the accumulated result non-finite; only then
//! is the dataset rescanned, step by step, to name the first offending episode and step.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use girl_mdp::{Dataset, Episode};
use girl_policy::DifferentiablePolicy;

use crate::enac::{ENAC_RELATIVE_TOLERANCE, EnacSolver};
use crate::{Estimator, GradientError, GradientEstimate, Quantity, Result, StepRewards};

/// Reusable accumulators for the estimators, so that repeated calls (GIRL evaluates the
/// gradient hundreds of times on one dataset) reuse their buffers instead of allocating them
/// again once they have grown to the problem's size.
///
/// Buffers are sized per call: `O(d·q)` for R and RB; a chunk of per-step vectors (about
/// 256 KiB) for G and GB; `O(T_max·d·q)` for GB's per-time-step baselines;
/// `O((d+1)² + (d+1)·q)` for eNAC; plus the per-episode contributions (`O(N·d·q)`) in
/// [`Workspace::estimate`]. Nothing is allocated per step or per episode; the running score
/// `S_t` is updated in place.
#[derive(Default)]
pub struct Workspace {
    /// `γᵗ`, `t < T_max`.
    gamma_pow: Vec<f64>,
    /// `g_t` (length `d`).
    score: Vec<f64>,
    /// `S_t = Σ_{k≤t} g_k` for R/RB/G/GB, `Σ_{k≤t} γᵏ g_k` then `ψ_i` for eNAC (length `d`, or
    /// `d+1` for eNAC).
    running: Vec<f64>,
    /// Per-step rewards `φ(t)` when the source does not lend them (length `q`).
    phi: Vec<f64>,
    /// `γᵗ φ(t)` (length `q`).
    discounted: Vec<f64>,
    /// Episode return `R_i = Σ_t γᵗ φ(t)` (length `q`).
    ret: Vec<f64>,
    /// Main `d × q` accumulator and result (row-major, `p·q + r`); `(d+1)×(d+1)` normal matrix
    /// for eNAC.
    acc: Vec<f64>,
    /// Second accumulator: `Σ S_p² R_r` (RB), `Σ_t S_t ⊗ γᵗφ_t` column-major (G fast path),
    /// the per-time-step blocks (GB), `Σ ψ R_r` (eNAC).
    acc2: Vec<f64>,
    /// `Σ S_p²` (RB) or `Σ_i S_{t,p}²` per `t` (GB with standard errors).
    acc_sq: Vec<f64>,
    /// `Σ S_p` (RB) or `Σ_i S_{t,p}` per `t` (GB with standard errors).
    acc_lin: Vec<f64>,
    /// Left factors of the chunked products (G, GB fast paths).
    lhs: Vec<f64>,
    /// Right factors of the chunked products (G, GB fast paths).
    rhs: Vec<f64>,
    /// Per-episode contributions `c_i` (`N × d × q`), [`Workspace::estimate`] only.
    contrib: Vec<f64>,
    /// Per-episode scores `S⁽ⁱ⁾` (RB) or `ψ_i` and `R_i` (eNAC), [`Workspace::estimate`] only.
    per_episode: Vec<f64>,
    enac: EnacSolver,
}

/// Clears `v` and sets it to `len` zeros, reusing its capacity.
#[inline]
fn zeroed(v: &mut Vec<f64>, len: usize) {
    v.clear();
    v.resize(len, 0.0);
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Score of step `t` into `score`; the step's rewards, lent by the source or written into
/// `phi`.
#[inline(always)]
fn observe<'a: 'p, 'p, P, W>(
    policy: &P,
    rewards: &W,
    ep: &Episode<'a>,
    t: usize,
    score: &mut [f64],
    phi: &'p mut [f64],
) -> &'p [f64]
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    policy.score(ep.state(t), ep.action(t), score);
    match rewards.lend_rewards(ep, t) {
        Some(lent) => lent,
        None => {
            rewards.rewards(ep, t, phi);
            phi
        }
    }
}

/// `target[p·q + r] += a_p b_r`.
#[inline(always)]
fn add_outer(target: &mut [f64], a: &[f64], b: &[f64]) {
    let q = b.len();
    for (row, &ap) in target.chunks_exact_mut(q).zip(a) {
        for (x, &br) in row.iter_mut().zip(b) {
            *x += ap * br;
        }
    }
}

/// `dst (a × b, column-major) += U Vᵀ` with `U` the first `k` columns of `lhs` (`a × k`,
/// column-major) and `V` those of `rhs` (`b × k`).
fn add_products(dst: &mut [f64], lhs: &[f64], rhs: &[f64], a: usize, b: usize, k: usize) {
    if k == 0 {
        return;
    }
    let u = MatRef::from_column_major_slice(&lhs[..k * a], a, k);
    let v = MatRef::from_column_major_slice(&rhs[..k * b], b, k);
    let dst = MatMut::from_column_major_slice_mut(&mut dst[..a * b], a, b);
    matmul(dst, Accum::Add, u, v.transpose(), 1.0, Par::Seq);
}

/// Per-step vectors buffered before the matrix products: about 256 KiB (G: 64 to 4096 steps;
/// GB: 32 to 256 episodes, so that each product has a reasonable inner dimension).
const CHUNK_VALUES: usize = 32_768;

/// Problem dimensions of one call.
#[derive(Clone, Copy)]
struct Dims {
    n: usize,
    d: usize,
    q: usize,
}

/// The arguments of one call, validated.
struct Ctx<'a, P: ?Sized, W: ?Sized> {
    data: &'a Dataset,
    policy: &'a P,
    rewards: &'a W,
    dims: Dims,
}

/// Checks the arguments shared by every entry point and returns the dimensions.
fn validate<P, W>(
    estimator: Estimator,
    data: &Dataset,
    policy: &P,
    gamma: f64,
    rewards: &W,
) -> Result<Dims>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    if !(gamma > 0.0 && gamma <= 1.0) {
        return Err(GradientError::InvalidDiscount(gamma));
    }
    if policy.state_dim() != data.state_dim() {
        return Err(GradientError::DimensionMismatch {
            what: "policy state dimension",
            expected: data.state_dim(),
            found: policy.state_dim(),
        });
    }
    if policy.action_dim() != data.action_dim() {
        return Err(GradientError::DimensionMismatch {
            what: "policy action dimension",
            expected: data.action_dim(),
            found: policy.action_dim(),
        });
    }
    rewards.check_dataset(data)?;
    let n = data.n_episodes();
    if estimator.uses_baseline() && n < 2 {
        return Err(GradientError::TooFewEpisodes {
            estimator,
            n_episodes: n,
        });
    }
    Ok(Dims {
        n,
        d: policy.n_params(),
        q: rewards.dim(),
    })
}

/// Rescans every step for the first non-finite score or reward (called only when a result is
/// not finite); [`GradientError::Overflow`] if every input is finite.
#[cold]
#[inline(never)]
fn locate_non_finite<P, W>(ctx: &Ctx<'_, P, W>) -> GradientError
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let mut score = vec![0.0; ctx.dims.d];
    let mut phi = vec![0.0; ctx.dims.q];
    for (episode, ep) in ctx.data.episodes().enumerate() {
        for step in 0..ep.len() {
            ctx.policy
                .score(ep.state(step), ep.action(step), &mut score);
            let rewards = match ctx.rewards.lend_rewards(&ep, step) {
                Some(lent) => lent,
                None => {
                    ctx.rewards.rewards(&ep, step, &mut phi);
                    &phi[..]
                }
            };
            for (quantity, values) in [(Quantity::Score, &score[..]), (Quantity::Reward, rewards)] {
                if let Some(component) = values.iter().position(|v| !v.is_finite()) {
                    return GradientError::NonFinite {
                        quantity,
                        episode,
                        step,
                        component,
                        value: values[component],
                    };
                }
            }
        }
    }
    GradientError::Overflow
}

/// `Ok` if every slice is finite, else the located non-finite input.
fn ensure_finite<P, W>(ctx: &Ctx<'_, P, W>, results: &[&[f64]]) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    if results.iter().all(|v| all_finite(v)) {
        Ok(())
    } else {
        Err(locate_non_finite(ctx))
    }
}

impl Workspace {
    /// An empty workspace; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    fn prepare(&mut self, data: &Dataset, gamma: f64, dims: Dims) {
        let t_max = data.max_episode_len();
        self.gamma_pow.clear();
        let mut g = 1.0;
        for _ in 0..t_max {
            self.gamma_pow.push(g);
            g *= gamma;
        }
        zeroed(&mut self.score, dims.d);
        zeroed(&mut self.phi, dims.q);
        zeroed(&mut self.discounted, dims.q);
        zeroed(&mut self.ret, dims.q);
    }

    /// Writes the `d × q` Jacobian estimate into `out` (shape `d × q`, `d = policy.n_params()`,
    /// `q = rewards.dim()`). The workspace's own buffers are allocated only when they must grow
    /// (eNAC's first call at a given `d` also sets up its SVD storage); nothing is allocated per
    /// step or per episode.
    ///
    /// Same estimate as [`jacobian_with_rewards`](crate::jacobian_with_rewards), same errors,
    /// plus [`GradientError::DimensionMismatch`] when `out` has the wrong shape.
    pub fn jacobian_into<P, W>(
        &mut self,
        estimator: Estimator,
        data: &Dataset,
        policy: &P,
        gamma: f64,
        rewards: &W,
        mut out: MatMut<'_, f64>,
    ) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let dims = validate(estimator, data, policy, gamma, rewards)?;
        if out.nrows() != dims.d {
            return Err(GradientError::DimensionMismatch {
                what: "output rows",
                expected: dims.d,
                found: out.nrows(),
            });
        }
        if out.ncols() != dims.q {
            return Err(GradientError::DimensionMismatch {
                what: "output columns",
                expected: dims.q,
                found: out.ncols(),
            });
        }
        self.prepare(data, gamma, dims);
        let ctx = Ctx {
            data,
            policy,
            rewards,
            dims,
        };
        match estimator {
            Estimator::Reinforce => self.reinforce(&ctx, false)?,
            Estimator::ReinforceBaseline => self.reinforce_baseline(&ctx, false)?,
            Estimator::Gpomdp => self.gpomdp_fast(&ctx)?,
            Estimator::GpomdpBaseline => self.gpomdp_baseline_fast(&ctx)?,
            Estimator::Enac => {
                self.enac_pass(&ctx, false)?;
                self.enac_solve(dims)?;
            }
        }
        // After a fast-path kernel `acc` holds the d × q estimate, row-major.
        let (d, q) = (dims.d, dims.q);
        for p in 0..d {
            for r in 0..q {
                out[(p, r)] = self.acc[p * q + r];
            }
        }
        Ok(())
    }

    /// The `d × q` Jacobian estimate as a new matrix; see [`Workspace::jacobian_into`].
    pub fn jacobian<P, W>(
        &mut self,
        estimator: Estimator,
        data: &Dataset,
        policy: &P,
        gamma: f64,
        rewards: &W,
    ) -> Result<Mat<f64>>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let mut out = Mat::zeros(policy.n_params(), rewards.dim());
        self.jacobian_into(estimator, data, policy, gamma, rewards, out.as_mut())?;
        Ok(out)
    }

    /// The Jacobian estimate with standard errors and per-column covariances; see
    /// [`estimate_with_rewards`](crate::estimate_with_rewards) for the formulas.
    pub fn estimate<P, W>(
        &mut self,
        estimator: Estimator,
        data: &Dataset,
        policy: &P,
        gamma: f64,
        rewards: &W,
    ) -> Result<GradientEstimate>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let dims = validate(estimator, data, policy, gamma, rewards)?;
        self.prepare(data, gamma, dims);
        let ctx = Ctx {
            data,
            policy,
            rewards,
            dims,
        };
        match estimator {
            Estimator::Reinforce => self.reinforce(&ctx, true)?,
            Estimator::ReinforceBaseline => self.reinforce_baseline(&ctx, true)?,
            Estimator::Gpomdp => self.gpomdp_contributions(&ctx)?,
            Estimator::GpomdpBaseline => self.gpomdp_baseline_contributions(&ctx)?,
            Estimator::Enac => return self.enac_estimate(&ctx),
        }
        Ok(self.summarize_contributions(estimator, dims))
    }

    /// Undiscounted episode score `S⁽ⁱ⁾` into `running` and discounted return `R_i` into `ret`.
    #[inline(always)]
    fn episode_score_and_return<P, W>(&mut self, ctx: &Ctx<'_, P, W>, i: usize)
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let ep = ctx.data.episode(i);
        self.running.fill(0.0);
        self.ret.fill(0.0);
        for (t, &w) in self.gamma_pow[..ep.len()].iter().enumerate() {
            let phi = observe(
                ctx.policy,
                ctx.rewards,
                &ep,
                t,
                &mut self.score,
                &mut self.phi,
            );
            for (s, &g) in self.running.iter_mut().zip(&self.score) {
                *s += g;
            }
            for (x, &f) in self.ret.iter_mut().zip(phi) {
                *x += w * f;
            }
        }
    }

    /// R: `c_i = S⁽ⁱ⁾ R_iᵀ`. Fast path: `acc = (1/N) Σ_i c_i`; `store`: `contrib[i] = c_i`.
    fn reinforce<P, W>(&mut self, ctx: &Ctx<'_, P, W>, store: bool) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let dq = d * q;
        zeroed(&mut self.acc, dq);
        zeroed(&mut self.running, d);
        if store {
            zeroed(&mut self.contrib, n * dq);
        }
        for i in 0..n {
            self.episode_score_and_return(ctx, i);
            let target = if store {
                &mut self.contrib[i * dq..(i + 1) * dq]
            } else {
                &mut self.acc[..]
            };
            add_outer(target, &self.running, &self.ret);
        }
        scale(&mut self.acc, 1.0 / n as f64);
        ensure_finite(
            ctx,
            &[&self.acc, &self.contrib[..if store { n * dq } else { 0 }]],
        )
    }

    /// RB: accumulates `Σ S_p R_r`, `Σ S_p² R_r`, `Σ S_p²`, `Σ S_p`, then
    /// `ĝ_{p,r} = (Σ S_p R_r − b_{p,r} Σ S_p) / N`.
    fn reinforce_baseline<P, W>(&mut self, ctx: &Ctx<'_, P, W>, store: bool) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let dq = d * q;
        zeroed(&mut self.acc, dq);
        zeroed(&mut self.acc2, dq);
        zeroed(&mut self.acc_sq, d);
        zeroed(&mut self.acc_lin, d);
        zeroed(&mut self.running, d);
        if store {
            zeroed(&mut self.contrib, n * dq);
            zeroed(&mut self.per_episode, n * d);
        }
        for i in 0..n {
            self.episode_score_and_return(ctx, i);
            for (p, &s) in self.running.iter().enumerate() {
                let s2 = s * s;
                self.acc_sq[p] += s2;
                self.acc_lin[p] += s;
                let sr = &mut self.acc[p * q..(p + 1) * q];
                let s2r = &mut self.acc2[p * q..(p + 1) * q];
                for ((x, y), &r) in sr.iter_mut().zip(s2r.iter_mut()).zip(&self.ret) {
                    *x += s * r;
                    *y += s2 * r;
                }
            }
            if store {
                add_outer(
                    &mut self.contrib[i * dq..(i + 1) * dq],
                    &self.running,
                    &self.ret,
                );
                self.per_episode[i * d..(i + 1) * d].copy_from_slice(&self.running);
            }
        }
        ensure_finite(ctx, &[&self.acc, &self.acc_sq])?;
        // acc2 ← b_{p,r}.
        for p in 0..d {
            let denom = self.acc_sq[p];
            for b in &mut self.acc2[p * q..(p + 1) * q] {
                *b = if denom > 0.0 { *b / denom } else { 0.0 };
            }
        }
        if store {
            for i in 0..n {
                let scores = &self.per_episode[i * d..(i + 1) * d];
                let c = &mut self.contrib[i * dq..(i + 1) * dq];
                for p in 0..d {
                    for r in 0..q {
                        c[p * q + r] -= scores[p] * self.acc2[p * q + r];
                    }
                }
            }
            ensure_finite(ctx, &[&self.contrib])
        } else {
            let inv_n = 1.0 / n as f64;
            for p in 0..d {
                for r in 0..q {
                    let k = p * q + r;
                    self.acc[k] = (self.acc[k] - self.acc2[k] * self.acc_lin[p]) * inv_n;
                }
            }
            ensure_finite(ctx, &[&self.acc])
        }
    }

    /// G fast path: `X = Σ_i Σ_t S_t (γᵗφ_t)ᵀ` as chunked matrix products `X += U Vᵀ`, the
    /// columns of `U` (`d × chunk`) and `V` (`q × chunk`) being `S_t` and `γᵗφ_t` of
    /// consecutive steps (across episodes); then `ĝ = X / N`.
    fn gpomdp_fast<P, W>(&mut self, ctx: &Ctx<'_, P, W>) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let chunk = (CHUNK_VALUES / (d + q).max(1)).clamp(64, 4096);
        zeroed(&mut self.acc2, d * q);
        zeroed(&mut self.lhs, chunk * d);
        zeroed(&mut self.rhs, chunk * q);
        zeroed(&mut self.running, d);
        let mut filled = 0;
        for i in 0..n {
            let ep = ctx.data.episode(i);
            self.running.fill(0.0);
            for (t, &w) in self.gamma_pow[..ep.len()].iter().enumerate() {
                let phi = observe(
                    ctx.policy,
                    ctx.rewards,
                    &ep,
                    t,
                    &mut self.score,
                    &mut self.phi,
                );
                let u = &mut self.lhs[filled * d..(filled + 1) * d];
                for ((s, us), &g) in self.running.iter_mut().zip(u).zip(&self.score) {
                    *s += g;
                    *us = *s;
                }
                for (v, &f) in self.rhs[filled * q..(filled + 1) * q].iter_mut().zip(phi) {
                    *v = w * f;
                }
                filled += 1;
                if filled == chunk {
                    add_products(&mut self.acc2, &self.lhs, &self.rhs, d, q, filled);
                    filled = 0;
                }
            }
        }
        add_products(&mut self.acc2, &self.lhs, &self.rhs, d, q, filled);
        // acc2 (column-major d × q) → acc (row-major), divided by N.
        zeroed(&mut self.acc, d * q);
        let inv_n = 1.0 / n as f64;
        for p in 0..d {
            for r in 0..q {
                self.acc[p * q + r] = self.acc2[r * d + p] * inv_n;
            }
        }
        ensure_finite(ctx, &[&self.acc])
    }

    /// G with per-episode contributions: `contrib[i] = Σ_t S_t (γᵗφ_t)ᵀ`.
    fn gpomdp_contributions<P, W>(&mut self, ctx: &Ctx<'_, P, W>) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let dq = d * q;
        zeroed(&mut self.running, d);
        zeroed(&mut self.contrib, n * dq);
        for i in 0..n {
            let ep = ctx.data.episode(i);
            self.running.fill(0.0);
            let target = &mut self.contrib[i * dq..(i + 1) * dq];
            for (t, &w) in self.gamma_pow[..ep.len()].iter().enumerate() {
                let phi = observe(
                    ctx.policy,
                    ctx.rewards,
                    &ep,
                    t,
                    &mut self.score,
                    &mut self.phi,
                );
                for (s, &g) in self.running.iter_mut().zip(&self.score) {
                    *s += g;
                }
                for (x, &f) in self.discounted.iter_mut().zip(phi) {
                    *x = w * f;
                }
                add_outer(target, &self.running, &self.discounted);
            }
        }
        ensure_finite(ctx, &[&self.contrib])
    }

    /// GB fast path, as small matrix products. Per time step `t` a `2d × (q+1)` block
    /// (column-major) `block_t = Σ_i [S_t ; S_t²] [γᵗφ_t ; 1]ᵀ` holds, column `r < q`,
    /// `[X_t[·,r] ; Y_t[·,r]]` with `X_t = Σ_i S_t ⊗ γᵗφ_t` and `Y_t = Σ_i S_t² ⊗ γᵗφ_t`
    /// (componentwise squares), and, column `q`, `[W_t ; Z_t]` with `W_t = Σ_i S_t`,
    /// `Z_t = Σ_i S_t²`. Episodes are processed in chunks: the per-step vectors of a chunk are
    /// written to two buffers, then `block_t += U_t V_tᵀ` by one faer product per `t`
    /// (`U_t`: `2d × chunk`, `V_t`: `(q+1) × chunk`, zero columns for episodes shorter than
    /// `t + 1`). Finally `ĝ_{p,r} = (1/N) Σ_t (X_t − (Y_t / Z_t) W_t)_{p,r}`.
    fn gpomdp_baseline_fast<P, W>(&mut self, ctx: &Ctx<'_, P, W>) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let (wu, wv, t_max) = (2 * d, q + 1, self.gamma_pow.len());
        let chunk = (CHUNK_VALUES / (t_max * (wu + wv)).max(1))
            .clamp(32, 256)
            .min(n);
        let block = wu * wv;
        zeroed(&mut self.acc2, t_max * block);
        zeroed(&mut self.lhs, t_max * chunk * wu);
        zeroed(&mut self.rhs, t_max * chunk * wv);
        zeroed(&mut self.running, d);
        for first in (0..n).step_by(chunk) {
            let len = chunk.min(n - first);
            for b in 0..len {
                let ep = ctx.data.episode(first + b);
                self.running.fill(0.0);
                for (t, &w) in self.gamma_pow.iter().enumerate() {
                    let at = t * chunk + b;
                    let u = &mut self.lhs[at * wu..(at + 1) * wu];
                    let v = &mut self.rhs[at * wv..(at + 1) * wv];
                    if t >= ep.len() {
                        u.fill(0.0);
                        v.fill(0.0);
                        continue;
                    }
                    let phi = observe(
                        ctx.policy,
                        ctx.rewards,
                        &ep,
                        t,
                        &mut self.score,
                        &mut self.phi,
                    );
                    let (u_s, u_s2) = u.split_at_mut(d);
                    let per_component = self.running.iter_mut().zip(u_s).zip(u_s2);
                    for (((s, us), us2), &g) in per_component.zip(&self.score) {
                        *s += g;
                        *us = *s;
                        *us2 = *s * *s;
                    }
                    for (c, &f) in v.iter_mut().zip(phi) {
                        *c = w * f;
                    }
                    v[q] = 1.0;
                }
            }
            for t in 0..t_max {
                add_products(
                    &mut self.acc2[t * block..(t + 1) * block],
                    &self.lhs[t * chunk * wu..(t + 1) * chunk * wu],
                    &self.rhs[t * chunk * wv..(t + 1) * chunk * wv],
                    wu,
                    wv,
                    len,
                );
            }
        }
        zeroed(&mut self.acc, d * q);
        for block_t in self.acc2.chunks_exact(block) {
            let (cols, last) = block_t.split_at(q * wu);
            let (lin, sq) = last.split_at(d);
            for (r, col) in cols.chunks_exact(wu).enumerate() {
                let (x, y) = col.split_at(d);
                for p in 0..d {
                    let baseline_term = if sq[p] > 0.0 {
                        y[p] / sq[p] * lin[p]
                    } else {
                        0.0
                    };
                    self.acc[p * q + r] += x[p] - baseline_term;
                }
            }
        }
        scale(&mut self.acc, 1.0 / n as f64);
        ensure_finite(ctx, &[&self.acc, &self.acc2])
    }

    /// GB with per-episode contributions. First pass: per step `c_i += S_t ⊗ γᵗφ_t`,
    /// `Y_t += S_t² ⊗ γᵗφ_t`, `Z_t += S_t²`; then `b_t = Y_t / Z_t` and a second pass
    /// (running scores recomputed) `c_i −= Σ_t S_t ∘ b_t`.
    fn gpomdp_baseline_contributions<P, W>(&mut self, ctx: &Ctx<'_, P, W>) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let dq = d * q;
        let t_max = self.gamma_pow.len();
        zeroed(&mut self.acc2, t_max * dq);
        zeroed(&mut self.acc_sq, t_max * d);
        zeroed(&mut self.running, d);
        zeroed(&mut self.contrib, n * dq);
        for i in 0..n {
            let ep = ctx.data.episode(i);
            self.running.fill(0.0);
            let x = &mut self.contrib[i * dq..(i + 1) * dq];
            let per_step = self
                .gamma_pow
                .iter()
                .zip(self.acc2.chunks_exact_mut(dq))
                .zip(self.acc_sq.chunks_exact_mut(d))
                .take(ep.len());
            for (t, ((&w, y), z)) in per_step.enumerate() {
                let phi = observe(
                    ctx.policy,
                    ctx.rewards,
                    &ep,
                    t,
                    &mut self.score,
                    &mut self.phi,
                );
                for (s, &g) in self.running.iter_mut().zip(&self.score) {
                    *s += g;
                }
                for (v, &f) in self.discounted.iter_mut().zip(phi) {
                    *v = w * f;
                }
                let rows = x
                    .chunks_exact_mut(q)
                    .zip(y.chunks_exact_mut(q))
                    .zip(z.iter_mut())
                    .zip(&self.running);
                for (((x_row, y_row), z), &s) in rows {
                    let s2 = s * s;
                    *z += s2;
                    let pairs = x_row.iter_mut().zip(y_row.iter_mut());
                    for ((xv, yv), &f) in pairs.zip(&self.discounted) {
                        *xv += s * f;
                        *yv += s2 * f;
                    }
                }
            }
        }
        ensure_finite(ctx, &[&self.contrib, &self.acc_sq])?;
        // acc2 ← b_{t,p,r}.
        for (b_t, z_t) in self
            .acc2
            .chunks_exact_mut(dq)
            .zip(self.acc_sq.chunks_exact(d))
        {
            for (b_row, &z) in b_t.chunks_exact_mut(q).zip(z_t) {
                for b in b_row {
                    *b = if z > 0.0 { *b / z } else { 0.0 };
                }
            }
        }
        for i in 0..n {
            let ep = ctx.data.episode(i);
            self.running.fill(0.0);
            let c = &mut self.contrib[i * dq..(i + 1) * dq];
            for (t, b_t) in self.acc2.chunks_exact(dq).take(ep.len()).enumerate() {
                ctx.policy.score(ep.state(t), ep.action(t), &mut self.score);
                for (s, &g) in self.running.iter_mut().zip(&self.score) {
                    *s += g;
                }
                let rows = c
                    .chunks_exact_mut(q)
                    .zip(b_t.chunks_exact(q))
                    .zip(&self.running);
                for ((c_row, b_row), &s) in rows {
                    for (cv, &b) in c_row.iter_mut().zip(b_row) {
                        *cv -= s * b;
                    }
                }
            }
        }
        ensure_finite(ctx, &[&self.contrib])
    }

    /// eNAC pass: `acc = Σ ψψᵀ` (`(d+1)²`), `acc2 = Σ ψ R_iᵀ` (`(d+1) × q`); with `store`,
    /// `per_episode[i] = [ψ_i ; R_i]`.
    fn enac_pass<P, W>(&mut self, ctx: &Ctx<'_, P, W>, store: bool) -> Result<()>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let k = d + 1;
        zeroed(&mut self.acc, k * k);
        zeroed(&mut self.acc2, k * q);
        zeroed(&mut self.running, k);
        if store {
            zeroed(&mut self.per_episode, n * (k + q));
        }
        for i in 0..n {
            let ep = ctx.data.episode(i);
            self.running.fill(0.0);
            self.ret.fill(0.0);
            for (t, &w) in self.gamma_pow[..ep.len()].iter().enumerate() {
                let phi = observe(
                    ctx.policy,
                    ctx.rewards,
                    &ep,
                    t,
                    &mut self.score,
                    &mut self.phi,
                );
                for (s, &g) in self.running.iter_mut().zip(&self.score) {
                    *s += w * g;
                }
                for (x, &f) in self.ret.iter_mut().zip(phi) {
                    *x += w * f;
                }
            }
            self.running[d] = 1.0;
            add_outer(&mut self.acc, &self.running, &self.running);
            add_outer(&mut self.acc2, &self.running, &self.ret);
            if store {
                let slot = &mut self.per_episode[i * (k + q)..(i + 1) * (k + q)];
                slot[..k].copy_from_slice(&self.running);
                slot[k..].copy_from_slice(&self.ret);
            }
        }
        // Before the SVD, which must never see a non-finite matrix.
        ensure_finite(ctx, &[&self.acc, &self.acc2])
    }

    /// Solves the eNAC normal equations: `acc2 ← x = G · acc2` (`(d+1) × q`) and `acc` ← its
    /// first `d` rows (the estimate). Returns the numerical rank of `Σ ψψᵀ`.
    fn enac_solve(&mut self, dims: Dims) -> Result<usize> {
        let (d, q) = (dims.d, dims.q);
        let k = d + 1;
        let rank = self.enac.factor(&self.acc, k)?;
        // x = G B, written into acc (k × q), then copied back into acc2.
        zeroed(&mut self.acc, k * q);
        let g = &self.enac.ginv;
        for a in 0..k {
            let x_row = &mut self.acc[a * q..(a + 1) * q];
            for b in 0..k {
                let gab = g[a * k + b];
                for (x, &rhs) in x_row.iter_mut().zip(&self.acc2[b * q..(b + 1) * q]) {
                    *x += gab * rhs;
                }
            }
        }
        self.acc2.clear();
        self.acc2.extend_from_slice(&self.acc);
        self.acc.truncate(d * q);
        if !all_finite(&self.acc) {
            return Err(GradientError::Overflow);
        }
        Ok(rank)
    }

    fn enac_estimate<P, W>(&mut self, ctx: &Ctx<'_, P, W>) -> Result<GradientEstimate>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let Dims { n, d, q } = ctx.dims;
        let k = d + 1;
        self.enac_pass(ctx, true)?;
        let rank = self.enac_solve(ctx.dims)?;
        let jacobian = Mat::from_fn(d, q, |p, r| self.acc[p * q + r]);
        let mut warnings = Vec::new();
        if rank < k {
            warnings.push(format!(
                "eNAC: the normal equations Σψψᵀ are singular (numerical rank {rank} of {k}, \
                 relative tolerance {ENAC_RELATIVE_TOLERANCE:e} after equilibration); a \
                 pseudo-inverse was used"
            ));
        }
        let (stderr, covariance) = if n <= rank {
            warnings.push(format!(
                "eNAC: {n} episode(s) for a design of rank {rank}: the residual variance and the \
                 standard errors are undefined"
            ));
            (None, None)
        } else {
            // σ̂_r² = RSS_r / (N − rank), residuals from the stored ψ_i and R_i.
            let mut rss = vec![0.0; q];
            for slot in self.per_episode.chunks_exact(k + q) {
                let (psi, ret) = slot.split_at(k);
                for r in 0..q {
                    let fit: f64 = (0..k).map(|a| psi[a] * self.acc2[a * q + r]).sum();
                    let e = ret[r] - fit;
                    rss[r] += e * e;
                }
            }
            let dof = (n - rank) as f64;
            let g = &self.enac.ginv;
            let stderr = Mat::from_fn(d, q, |p, r| (rss[r] / dof * g[p * k + p]).max(0.0).sqrt());
            let covariance = (0..q)
                .map(|r| {
                    let s2 = rss[r] / dof;
                    Mat::from_fn(d, d, |a, b| n as f64 * s2 * g[a * k + b])
                })
                .collect();
            (Some(stderr), Some(covariance))
        };
        Ok(GradientEstimate {
            jacobian,
            stderr,
            covariance,
            n_episodes: n,
            estimator: Estimator::Enac,
            warnings,
        })
    }

    /// Mean, standard errors and column covariances of the stored contributions `c_i`.
    fn summarize_contributions(&self, estimator: Estimator, dims: Dims) -> GradientEstimate {
        let Dims { n, d, q } = dims;
        let dq = d * q;
        let nf = n as f64;
        let mut mean = vec![0.0; dq];
        for c in self.contrib.chunks_exact(dq) {
            for (m, &v) in mean.iter_mut().zip(c) {
                *m += v;
            }
        }
        for m in &mut mean {
            *m /= nf;
        }
        let jacobian = Mat::from_fn(d, q, |p, r| mean[p * q + r]);
        if n < 2 {
            return GradientEstimate {
                jacobian,
                stderr: None,
                covariance: None,
                n_episodes: n,
                estimator,
                warnings: vec![
                    "one episode: standard errors and covariances are undefined".to_string(),
                ],
            };
        }
        // C_r[a][b] = Σ_i (c_{i,a,r} − m_{a,r})(c_{i,b,r} − m_{b,r}) / (N − 1).
        let mut cov = vec![0.0; q * d * d];
        let mut centered = vec![0.0; dq];
        for c in self.contrib.chunks_exact(dq) {
            for ((x, &v), &m) in centered.iter_mut().zip(c).zip(&mean) {
                *x = v - m;
            }
            for r in 0..q {
                let block = &mut cov[r * d * d..(r + 1) * d * d];
                for a in 0..d {
                    let xa = centered[a * q + r];
                    for b in 0..d {
                        block[a * d + b] += xa * centered[b * q + r];
                    }
                }
            }
        }
        let denom = nf - 1.0;
        let covariance: Vec<Mat<f64>> = (0..q)
            .map(|r| Mat::from_fn(d, d, |a, b| cov[r * d * d + a * d + b] / denom))
            .collect();
        let stderr = Mat::from_fn(d, q, |p, r| (covariance[r][(p, p)] / nf).sqrt());
        GradientEstimate {
            jacobian,
            stderr: Some(stderr),
            covariance: Some(covariance),
            n_episodes: n,
            estimator,
            warnings: Vec::new(),
        }
    }
}

fn scale(v: &mut [f64], factor: f64) {
    for x in v {
        *x *= factor;
    }
}
