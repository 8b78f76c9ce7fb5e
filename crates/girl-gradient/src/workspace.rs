//! The estimator kernels and their reusable accumulators.
//!
//! Chunks: every estimator splits the episodes into chunks of [`EPISODES_PER_CHUNK`] consecutive
//! episodes (a constant, never the thread count). Each chunk writes its own partial sums and its
//! own per-episode outputs; the partial sums are then added in chunk order. Above
//! [`PARALLEL_MIN_WORK`] the chunks run on rayon (inside the caller's pool, so experiments that
//! already parallelize over cells do not oversubscribe); below it they run in order on the
//! calling thread. Either way every floating-point operation is the same, so results are
//! bit-identical for any thread count (a test checks 1, 2 and 4 threads).
//!
//! Finiteness: the hot loops do not test every score and reward. Non-finite values are absorbing
//! under the sums and products of every estimator (`NaN` stays `NaN`, `±∞·x` is `±∞` or `NaN`),
//! so a non-finite score or reward anywhere makes the accumulated result non-finite; only then
//! is the dataset rescanned, step by step, to name the first offending episode and step.

use std::cell::RefCell;
use std::ops::Range;
use std::thread::LocalKey;

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, MatMut, MatRef, Par};
use girl_mdp::{Dataset, Episode};
use girl_policy::DifferentiablePolicy;
use rayon::prelude::*;

use crate::buffer::HugeBuffer;
use crate::prefetch::Prefetcher;

use crate::enac::{ENAC_RELATIVE_TOLERANCE, EnacSolver};
use crate::{
    CovarianceEstimator, EstimateOptions, EstimateWithCovariance, Estimator, GradientError,
    GradientEstimate, GradientSamples, JacobianCovariance, Quantity, Result, StepRewards,
};

/// Episodes per chunk of the chunked reduction. A constant, so that the summation order, hence
/// every bit of the result, does not depend on the number of threads.
pub const EPISODES_PER_CHUNK: usize = 128;

/// Work, in `steps × (d + 1) × (q + 1)`, from which the chunks run in parallel (rayon); below
/// it the scheduling overhead exceeds the gain (`docs/performance.md`). Results do not depend
/// on it.
pub const PARALLEL_MIN_WORK: usize = 1 << 18;

/// Per-step vectors buffered before the matrix products: about 256 KiB (G: 64 to 4096 steps;
/// GB: 32 to 128 episodes, so that each product has a reasonable inner dimension).
const CHUNK_VALUES: usize = 32_768;

/// Reusable accumulators for the estimators, so that repeated calls (GIRL evaluates the
/// gradient hundreds of times on one dataset) reuse their buffers instead of allocating them
/// again once they have grown to the problem's size.
///
/// Buffers are sized per call: per chunk of [`EPISODES_PER_CHUNK`] episodes, `O(d·q)` partial
/// sums for R, RB, G, `O(T_max·d·q)` for GB's per-time-step baselines, `O((d+1)² + (d+1)·q)`
/// for eNAC; a block of buffered per-step vectors (about 256 KiB) for G and GB; and in
/// [`Workspace::estimate`] the per-episode contributions (`O(N·d·q)`) and, for GB, the running
/// scores of the traversal (`O(N·T_max·d)`); from 1 MiB on Linux these are mapped on transparent
/// huge pages (one page fault per 2 MiB on first touch). Nothing is allocated per step or per
/// episode; when the chunks run in parallel, each rayon worker keeps its own per-step buffers
/// between calls.
#[derive(Default)]
pub struct Workspace {
    /// `γᵗ`, `t < T_max`.
    gamma_pow: Vec<f64>,
    /// Per-step buffers of the calling thread.
    scratch: Scratch,
    /// Partial sums, one slot per chunk.
    partials: HugeBuffer,
    /// The partial sums added in chunk order.
    totals: Vec<f64>,
    /// The `d × q` estimate (row-major `p·q + r`) after a fast-path kernel.
    acc: Vec<f64>,
    /// Per-episode contributions `c_i` (`N × d × q`, each row-major: index `p·q + r`),
    /// [`Workspace::estimate`] only.
    contrib: HugeBuffer,
    /// Per-episode data of the traversal: `[S⁽ⁱ⁾ ; R_i]` (RB), `[ψ_i ; R_i]` (eNAC), the running
    /// scores `S_{t,p}` chunk by chunk ([`kept_strides`], GB), [`Workspace::estimate`] only.
    per_episode: HugeBuffer,
    /// Baselines of RB (`d × q`, row-major) and GB (`[p][t][r]`) for the contributions; the
    /// mean of the contributions in the statistics.
    baseline: Vec<f64>,
    enac: EnacSolver,
}

/// Most `f64` values a per-thread cached [`Workspace`] keeps between calls of the free
/// functions ([`estimate`](crate::estimate), [`jacobian`](crate::jacobian), …): 2²² (32 MiB),
/// e.g. GB `estimate` on 1000 episodes × 50 steps in 20-D keeps about 1.6·10⁶. A call that needs
/// more runs as before but releases its buffers when it returns.
pub const CACHED_WORKSPACE_MAX_VALUES: usize = 1 << 22;

thread_local! {
    static CACHED: RefCell<Workspace> = RefCell::new(Workspace::new());
    static WORKER_SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Runs `f` with this thread's cached workspace: its buffers have the size of the previous
/// call's, so a repeated call neither allocates nor zero-fills them (pages of a fresh
/// allocation are faulted in and zeroed on first touch, a measurable part of a call). When the
/// cache is in use further up this thread's stack (a rayon task started inside a call), or
/// during thread teardown, `f` gets a fresh workspace. Results never depend on which: the
/// kernels write every value before reading it.
pub(crate) fn with_cached<R>(f: impl FnOnce(&mut Workspace) -> R) -> R {
    with_thread_cache(&CACHED, Workspace::retained_values, f)
}

/// Runs `f` with this thread's cached per-step buffers (a rayon worker's, for the parallel
/// chunks), as [`with_cached`] does with the workspace: a call on rayon does not allocate (and
/// fault in) a fresh set per task.
fn with_worker_scratch<R>(f: impl FnOnce(&mut Scratch) -> R) -> R {
    with_thread_cache(&WORKER_SCRATCH, Scratch::retained_values, f)
}

/// Runs `f` with the value `cache` holds on this thread, or with a fresh one when it is
/// borrowed further up the stack or gone (thread teardown); a cached value that retains more
/// than [`CACHED_WORKSPACE_MAX_VALUES`] afterwards is replaced by a fresh one.
fn with_thread_cache<T: Default, R>(
    cache: &'static LocalKey<RefCell<T>>,
    retained_values: fn(&T) -> usize,
    f: impl FnOnce(&mut T) -> R,
) -> R {
    let mut f = Some(f);
    let cached = cache.try_with(|cell| {
        let mut value = cell.try_borrow_mut().ok()?;
        let f = f.take()?;
        let out = f(&mut value);
        if retained_values(&value) > CACHED_WORKSPACE_MAX_VALUES {
            *value = T::default();
        }
        Some(out)
    });
    match (cached, f) {
        (Ok(Some(out)), _) => out,
        (_, Some(f)) => f(&mut T::default()),
        (_, None) => unreachable!("`f` ran and returned its value"),
    }
}

/// Per-step buffers, one set per thread.
#[derive(Default)]
struct Scratch {
    /// `g_t` (length `d`).
    score: Vec<f64>,
    /// The scores of one episode's steps, `[t][p]` (`T_max × d`, GB's lane kernel).
    step_scores: Vec<f64>,
    /// `S_t` (or `Σ γᵏ g_k`, then `ψ_i`, for eNAC).
    running: Vec<f64>,
    /// Per-step rewards `φ(t)` when the source does not lend them (length `q`).
    phi: Vec<f64>,
    /// Episode return `R_i = Σ_t γᵗ φ(t)` (length `q`).
    ret: Vec<f64>,
    /// Left factors of the chunked products.
    lhs: Vec<f64>,
    /// Right factors of the chunked products.
    rhs: Vec<f64>,
    /// Centred contributions, GB baseline corrections.
    tmp: Vec<f64>,
}

impl Scratch {
    /// Values held by the buffers (their capacities).
    fn retained_values(&self) -> usize {
        let v = [
            &self.score,
            &self.step_scores,
            &self.running,
            &self.phi,
            &self.ret,
            &self.lhs,
            &self.rhs,
            &self.tmp,
        ];
        v.iter().map(|v| v.capacity()).sum()
    }

    fn size(&mut self, d: usize, q: usize) {
        zeroed(&mut self.score, d);
        zeroed(&mut self.phi, q);
        zeroed(&mut self.ret, q);
        zeroed(&mut self.running, d + 1);
    }
}

/// Clears `v` and sets it to `len` zeros, reusing its capacity.
#[inline]
fn zeroed(v: &mut Vec<f64>, len: usize) {
    v.clear();
    v.resize(len, 0.0);
}

/// `v` with at least `len` elements (contents unspecified: callers write before reading).
#[inline]
fn sized(v: &mut Vec<f64>, len: usize) -> &mut [f64] {
    if v.len() < len {
        v.resize(len, 0.0);
    }
    &mut v[..len]
}

/// Adds, for every reward column `r`, the lower triangle of `Σ_i (c_i − m)_{·r} (c_i − m)_{·r}ᵀ`
/// (d × d, column-major; the strict upper triangle is left as it is) to block `r` of `blocks`; `contrib` holds the per-episode `c_i` (row-major d × q, one after
/// another) and `m` the centre. The centred rows are transposed per episode, `[r][p]`, into
/// `tmp`, so that column `r` is `d` consecutive values for one matrix product per column.
fn add_centred_column_products(
    tmp: &mut Vec<f64>,
    contrib: &[f64],
    centre: &[f64],
    d: usize,
    q: usize,
    blocks: &mut [f64],
) {
    let dq = d * q;
    let len = contrib.len() / dq;
    let centred = sized(tmp, len * dq);
    for (x, c) in centred.chunks_exact_mut(dq).zip(contrib.chunks_exact(dq)) {
        transpose_into(c, q, Some(centre), d, q, x, d);
    }
    let a = MatRef::from_row_major_slice(centred, len, dq);
    for (r, block) in blocks.chunks_exact_mut(d * d).enumerate() {
        let a_r = a.subcols(r * d, d);
        let dst = MatMut::from_column_major_slice_mut(block, d, d);
        // The lower triangle only (half the products): the callers read nothing else.
        triangular::matmul(
            dst,
            BlockStructure::TriangularLower,
            Accum::Add,
            a_r.transpose(),
            BlockStructure::Rectangular,
            a_r,
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Score of step `t` into `score`; the step's rewards ([`step_rewards`]).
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
    step_rewards(rewards, ep, t, phi)
}

/// The rewards of step `t`, lent by the source or written into `phi`.
#[inline(always)]
fn step_rewards<'a: 'p, 'p, W: StepRewards + ?Sized>(
    rewards: &W,
    ep: &Episode<'a>,
    t: usize,
    phi: &'p mut [f64],
) -> &'p [f64] {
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

/// Problem dimensions of one call.
#[derive(Clone, Copy)]
struct Dims {
    n: usize,
    d: usize,
    q: usize,
}

/// The arguments of one call, validated.
struct Ctx<'a, P: ?Sized, W: ?Sized> {
    data: &'a Dataset<'a>,
    policy: &'a P,
    rewards: &'a W,
    dims: Dims,
    /// `γᵗ`, `t < T_max`.
    gamma_pow: &'a [f64],
}

/// How the episodes of one call are split into chunks, and whether the chunks run in parallel.
#[derive(Clone, Copy)]
struct Plan {
    n: usize,
    n_chunks: usize,
    parallel: bool,
}

impl Plan {
    fn new(data: &Dataset, dims: Dims) -> Self {
        let n_chunks = dims.n.div_ceil(EPISODES_PER_CHUNK).max(1);
        let work = data
            .total_steps()
            .saturating_mul(dims.d + 1)
            .saturating_mul(dims.q + 1);
        Self {
            n: dims.n,
            n_chunks,
            parallel: n_chunks > 1 && work >= PARALLEL_MIN_WORK,
        }
    }

    fn episodes(&self, chunk: usize) -> Range<usize> {
        chunk * EPISODES_PER_CHUNK..((chunk + 1) * EPISODES_PER_CHUNK).min(self.n)
    }
}

/// `buf` cut into `n_chunks` consecutive pieces of `per_chunk` values (the last ones shorter
/// or empty when `buf` runs out).
fn pieces(buf: &mut [f64], per_chunk: usize, n_chunks: usize) -> Vec<&mut [f64]> {
    let mut out = Vec::with_capacity(n_chunks);
    let mut rest = buf;
    for _ in 0..n_chunks {
        let take = per_chunk.min(rest.len());
        let (piece, tail) = std::mem::take(&mut rest).split_at_mut(take);
        out.push(piece);
        rest = tail;
    }
    out
}

/// One chunk's outputs: its partial-sum slot and its pieces of two per-episode buffers.
struct Job<'a> {
    chunk: usize,
    partial: &'a mut [f64],
    first: &'a mut [f64],
    second: &'a mut [f64],
}

/// Runs `kernel(scratch, episodes, partial, first, second)` on every chunk: `partials` gets a
/// zeroed slot of `partial_len` per chunk, `first` and `second` are cut into pieces of
/// `first_len` and `second_len` per chunk. In order on the calling thread, or on rayon when
/// the plan says so; each chunk's arithmetic is the same either way.
fn run_chunks<F>(
    plan: Plan,
    scratch: &mut Scratch,
    partials: &mut HugeBuffer,
    partial_len: usize,
    (first, first_len): (&mut [f64], usize),
    (second, second_len): (&mut [f64], usize),
    kernel: F,
) where
    F: Fn(&mut Scratch, Range<usize>, &mut [f64], &mut [f64], &mut [f64]) + Sync,
{
    partials.zeroed(plan.n_chunks * partial_len);
    let mut jobs: Vec<Job<'_>> = pieces(partials, partial_len, plan.n_chunks)
        .into_iter()
        .zip(pieces(first, first_len, plan.n_chunks))
        .zip(pieces(second, second_len, plan.n_chunks))
        .enumerate()
        .map(|(chunk, ((partial, first), second))| Job {
            chunk,
            partial,
            first,
            second,
        })
        .collect();
    let run = |s: &mut Scratch, job: &mut Job<'_>| {
        kernel(
            s,
            plan.episodes(job.chunk),
            job.partial,
            job.first,
            job.second,
        )
    };
    if plan.parallel {
        jobs.par_iter_mut()
            .for_each(|job| with_worker_scratch(|s| run(s, job)));
    } else {
        for job in &mut jobs {
            run(scratch, job);
        }
    }
}

/// `out ← Σ_c partials[c]`, added in chunk order.
fn reduce_in_order(partials: &[f64], partial_len: usize, out: &mut Vec<f64>) {
    out.clear();
    out.extend_from_slice(&partials[..partial_len]);
    for slot in partials.chunks_exact(partial_len).skip(1) {
        for (o, &v) in out.iter_mut().zip(slot) {
            *o += v;
        }
    }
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
    girl_mdp::Discount::new(gamma)?;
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
            let rewards = step_rewards(ctx.rewards, &ep, step, &mut phi);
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

/// The per-call buffers the kernels write, borrowed from a [`Workspace`] field by field.
struct Buffers<'w> {
    scratch: &'w mut Scratch,
    partials: &'w mut HugeBuffer,
    totals: &'w mut Vec<f64>,
    acc: &'w mut Vec<f64>,
    contrib: &'w mut HugeBuffer,
    per_episode: &'w mut HugeBuffer,
    baseline: &'w mut Vec<f64>,
    enac: &'w mut EnacSolver,
}

/// `v` resized to exactly `len` (contents unspecified: callers write before reading).
fn resized(v: &mut Vec<f64>, len: usize) {
    if v.len() > len {
        v.truncate(len);
    } else {
        v.resize(len, 0.0);
    }
}

/// `c[p·q + r] = a_p b_r`.
#[inline(always)]
fn set_outer(c: &mut [f64], a: &[f64], b: &[f64]) {
    for (row, &ap) in c.chunks_exact_mut(b.len()).zip(a) {
        for (x, &br) in row.iter_mut().zip(b) {
            *x = ap * br;
        }
    }
}

/// Undiscounted episode score `S⁽ⁱ⁾` into `s.running[..d]`, discounted return `R_i` into
/// `s.ret`.
#[inline(always)]
fn score_and_return<P, W>(ctx: &Ctx<'_, P, W>, i: usize, s: &mut Scratch)
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let ep = ctx.data.episode(i);
    let running = &mut s.running[..ctx.dims.d];
    running.fill(0.0);
    s.ret.fill(0.0);
    for (t, &w) in ctx.gamma_pow[..ep.len()].iter().enumerate() {
        let phi = observe(ctx.policy, ctx.rewards, &ep, t, &mut s.score, &mut s.phi);
        for (x, &g) in running.iter_mut().zip(&s.score) {
            *x += g;
        }
        for (x, &f) in s.ret.iter_mut().zip(phi) {
            *x += w * f;
        }
    }
}

impl Workspace {
    /// An empty workspace; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Values held by the buffers (their capacities), for [`with_cached`]'s limit.
    fn retained_values(&self) -> usize {
        let huge = [&self.partials, &self.contrib, &self.per_episode];
        let own = [&self.gamma_pow, &self.totals, &self.acc, &self.baseline];
        huge.iter().map(|b| b.capacity()).sum::<usize>()
            + own.iter().map(|v| v.capacity()).sum::<usize>()
            + self.scratch.retained_values()
    }

    fn prepare(&mut self, data: &Dataset, gamma: f64) {
        let t_max = data.max_episode_len();
        self.gamma_pow.clear();
        let mut g = 1.0;
        for _ in 0..t_max {
            self.gamma_pow.push(g);
            g *= gamma;
        }
    }

    /// The context of one call and the buffers, borrowed separately.
    fn split<'w, 'a, P: ?Sized, W: ?Sized>(
        &'w mut self,
        data: &'a Dataset,
        policy: &'a P,
        rewards: &'a W,
        dims: Dims,
    ) -> (Ctx<'a, P, W>, Buffers<'w>)
    where
        'w: 'a,
    {
        let ctx = Ctx {
            data,
            policy,
            rewards,
            dims,
            gamma_pow: &self.gamma_pow,
        };
        let buffers = Buffers {
            scratch: &mut self.scratch,
            partials: &mut self.partials,
            totals: &mut self.totals,
            acc: &mut self.acc,
            contrib: &mut self.contrib,
            per_episode: &mut self.per_episode,
            baseline: &mut self.baseline,
            enac: &mut self.enac,
        };
        (ctx, buffers)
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
        self.prepare(data, gamma);
        let (ctx, mut b) = self.split(data, policy, rewards, dims);
        let plan = Plan::new(data, dims);
        match estimator {
            Estimator::Reinforce => reinforce_jacobian(&ctx, plan, &mut b)?,
            Estimator::ReinforceBaseline => reinforce_baseline(&ctx, plan, &mut b, false)?,
            Estimator::Gpomdp => gpomdp_jacobian(&ctx, plan, &mut b)?,
            Estimator::GpomdpBaseline => gpomdp_baseline_jacobian(&ctx, plan, &mut b)?,
            Estimator::Enac => {
                enac_pass(&ctx, plan, &mut b, false)?;
                enac_solve(&mut b, dims)?;
            }
        }
        // After a fast-path kernel `acc` holds the d × q estimate, row-major.
        let (d, q) = (dims.d, dims.q);
        for p in 0..d {
            for r in 0..q {
                out[(p, r)] = b.acc[p * q + r];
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
    /// [`estimate_with_rewards`](crate::estimate_with_rewards) for the formulas. One traversal
    /// of the data: the per-episode contributions are formed during it (R, G), or from the
    /// per-episode quantities it kept once the baselines are known (RB: `S⁽ⁱ⁾`, `R_i`; GB: the
    /// running scores `S_t`), never by calling the policy again.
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
        let options = EstimateOptions::default();
        Ok(self
            .estimate_with(estimator, data, policy, gamma, rewards, options)?
            .estimate)
    }

    /// [`Workspace::estimate`] plus, when `options.full_covariance` asks for it, the full
    /// `dq × dq` covariance of `vec(D̂)` ([`JacobianCovariance`]; not computed otherwise).
    ///
    /// R, RB, G, GB: [`GradientSamples::covariance`] of the per-episode contributions
    /// (baselines at their full-sample values) by the chosen [`CovarianceEstimator`].
    /// eNAC: the least-squares covariance, block `(r, s)` = `σ̂_rs (ΨᵀΨ)⁺` restricted to the
    /// first `d` coordinates with `σ̂_rs = Σ_i e_{i,r} e_{i,s} / (N − rank Ψ)` (residuals
    /// `e`), whatever estimator is asked for (a warning says so unless it is `Sample`); `None`
    /// when `N ≤ rank Ψ`. `None` also for `N = 1`.
    pub fn estimate_with<P, W>(
        &mut self,
        estimator: Estimator,
        data: &Dataset,
        policy: &P,
        gamma: f64,
        rewards: &W,
        options: EstimateOptions,
    ) -> Result<EstimateWithCovariance>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let dims = validate(estimator, data, policy, gamma, rewards)?;
        self.prepare(data, gamma);
        let (ctx, mut b) = self.split(data, policy, rewards, dims);
        let plan = Plan::new(data, dims);
        if estimator == Estimator::Enac {
            return enac_estimate(&ctx, plan, &mut b, options.full_covariance);
        }
        let estimate = if estimator == Estimator::GpomdpBaseline {
            // The baseline correction and the statistics in one pass (docs/method.md §3.7).
            gpomdp_baseline_contributions(&ctx, plan, &mut b, true)?;
            gb_summary(&ctx, &b)?
        } else {
            contributions(&ctx, plan, &mut b, estimator)?;
            summarize_contributions(&ctx, plan, &mut b, estimator)?
        };
        let covariance = match options.full_covariance {
            Some(how) if dims.n >= 2 => Some(samples_of(&b, dims)?.covariance(how)?),
            _ => None,
        };
        Ok(EstimateWithCovariance {
            estimate,
            covariance,
        })
    }

    /// The per-episode contributions `c_i` of R, RB, G or GB (baselines at their full-sample
    /// values, `docs/method.md` §3.7), whose mean is the estimate; see
    /// [`gradient_samples`](crate::gradient_samples).
    pub fn gradient_samples<P, W>(
        &mut self,
        estimator: Estimator,
        data: &Dataset,
        policy: &P,
        gamma: f64,
        rewards: &W,
    ) -> Result<GradientSamples>
    where
        P: DifferentiablePolicy + ?Sized,
        W: StepRewards + ?Sized,
    {
        let dims = validate(estimator, data, policy, gamma, rewards)?;
        if estimator == Estimator::Enac {
            return Err(GradientError::NoGradientSamples(estimator));
        }
        self.prepare(data, gamma);
        let (ctx, mut b) = self.split(data, policy, rewards, dims);
        let plan = Plan::new(data, dims);
        contributions(&ctx, plan, &mut b, estimator)?;
        if !all_finite(b.contrib) {
            return Err(locate_non_finite(&ctx));
        }
        samples_of(&b, dims)
    }
}

/// The per-episode contributions of R, RB, G or GB into `contrib`.
fn contributions<P, W>(
    ctx: &Ctx<'_, P, W>,
    plan: Plan,
    b: &mut Buffers<'_>,
    estimator: Estimator,
) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    match estimator {
        Estimator::Reinforce => reinforce_contributions(ctx, plan, b),
        Estimator::ReinforceBaseline => reinforce_baseline(ctx, plan, b, true)?,
        Estimator::Gpomdp => gpomdp_contributions(ctx, plan, b),
        Estimator::GpomdpBaseline => gpomdp_baseline_contributions(ctx, plan, b, false)?,
        Estimator::Enac => return Err(GradientError::NoGradientSamples(estimator)),
    }
    Ok(())
}

/// `contrib` (`[i][p][r]`, C order) as [`GradientSamples`].
fn samples_of(b: &Buffers<'_>, dims: Dims) -> Result<GradientSamples> {
    GradientSamples::from_ndq(dims.n, dims.d, dims.q, b.contrib.to_vec())
}

/// R fast path: chunk partials `Σ_i S⁽ⁱ⁾ R_iᵀ` (row-major), then `acc = Σ / N`.
fn reinforce_jacobian<P, W>(ctx: &Ctx<'_, P, W>, plan: Plan, b: &mut Buffers<'_>) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        dq,
        (&mut [], 0),
        (&mut [], 0),
        |s, episodes, partial, _, _| {
            s.size(d, q);
            for i in episodes {
                score_and_return(ctx, i, s);
                add_outer(partial, &s.running[..d], &s.ret);
            }
        },
    );
    reduce_in_order(b.partials, dq, b.acc);
    scale(b.acc, 1.0 / n as f64);
    ensure_finite(ctx, &[b.acc])
}

/// R: `contrib[i] = c_i = S⁽ⁱ⁾ R_iᵀ`, formed during the traversal.
fn reinforce_contributions<P, W>(ctx: &Ctx<'_, P, W>, plan: Plan, b: &mut Buffers<'_>)
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    b.contrib.resize(n * dq);
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        0,
        (b.contrib, EPISODES_PER_CHUNK * dq),
        (&mut [], 0),
        |s, episodes, _, contrib, _| {
            s.size(d, q);
            for (c, i) in contrib.chunks_exact_mut(dq).zip(episodes) {
                score_and_return(ctx, i, s);
                set_outer(c, &s.running[..d], &s.ret);
            }
        },
    );
}

/// RB: chunk partials `[Σ S_p R_r ; Σ S_p² R_r ; Σ S_p² ; Σ S_p]`, then
/// `b_{p,r} = Σ S_p² R_r / Σ S_p²` and either `ĝ_{p,r} = (Σ S_p R_r − b_{p,r} Σ S_p) / N`
/// (fast path) or, from the kept `[S⁽ⁱ⁾ ; R_i]`, `c_{i,p,r} = S_p⁽ⁱ⁾ (R_{i,r} − b_{p,r})`.
fn reinforce_baseline<P, W>(
    ctx: &Ctx<'_, P, W>,
    plan: Plan,
    b: &mut Buffers<'_>,
    store: bool,
) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    let len = 2 * dq + 2 * d;
    let kept = if store { d + q } else { 0 };
    b.per_episode.resize(n * kept);
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        len,
        (b.per_episode, EPISODES_PER_CHUNK * kept),
        (&mut [], 0),
        |s, episodes, partial, per_episode, _| {
            s.size(d, q);
            let (sr, rest) = partial.split_at_mut(dq);
            let (s2r, rest) = rest.split_at_mut(dq);
            let (sq, lin) = rest.split_at_mut(d);
            for (k, i) in episodes.enumerate() {
                score_and_return(ctx, i, s);
                for (p, &sp) in s.running[..d].iter().enumerate() {
                    let s2 = sp * sp;
                    sq[p] += s2;
                    lin[p] += sp;
                    let rows = sr[p * q..(p + 1) * q]
                        .iter_mut()
                        .zip(&mut s2r[p * q..(p + 1) * q]);
                    for ((x, y), &r) in rows.zip(&s.ret) {
                        *x += sp * r;
                        *y += s2 * r;
                    }
                }
                if store {
                    let slot = &mut per_episode[k * kept..(k + 1) * kept];
                    slot[..d].copy_from_slice(&s.running[..d]);
                    slot[d..].copy_from_slice(&s.ret);
                }
            }
        },
    );
    reduce_in_order(b.partials, len, b.totals);
    ensure_finite(ctx, &[b.totals])?;
    let (sr, rest) = b.totals.split_at(dq);
    let (s2r, rest) = rest.split_at(dq);
    let (sq, lin) = rest.split_at(d);
    resized(b.baseline, dq);
    for p in 0..d {
        for r in 0..q {
            b.baseline[p * q + r] = if sq[p] > 0.0 {
                s2r[p * q + r] / sq[p]
            } else {
                0.0
            };
        }
    }
    if !store {
        let inv_n = 1.0 / n as f64;
        resized(b.acc, dq);
        for p in 0..d {
            for r in 0..q {
                let k = p * q + r;
                b.acc[k] = (sr[k] - b.baseline[k] * lin[p]) * inv_n;
            }
        }
        return ensure_finite(ctx, &[b.acc]);
    }
    b.contrib.resize(n * dq);
    let baseline = &*b.baseline;
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        0,
        (b.per_episode, EPISODES_PER_CHUNK * kept),
        (b.contrib, EPISODES_PER_CHUNK * dq),
        |_, _, _, per_episode, contrib| {
            for (slot, c) in per_episode
                .chunks_exact(kept)
                .zip(contrib.chunks_exact_mut(dq))
            {
                let (scores, ret) = slot.split_at(d);
                for (p, row) in c.chunks_exact_mut(q).enumerate() {
                    for (r, x) in row.iter_mut().enumerate() {
                        *x = scores[p] * (ret[r] - baseline[p * q + r]);
                    }
                }
            }
        },
    );
    Ok(())
}

/// G fast path: chunk partials `X = Σ_i Σ_t S_t (γᵗφ_t)ᵀ` (column-major) as blocked matrix
/// products `X += U Vᵀ`, the columns of `U` (`d × k`) and `V` (`q × k`) being `S_t` and `γᵗφ_t`
/// of consecutive steps (across the chunk's episodes); then `ĝ = X / N`.
fn gpomdp_jacobian<P, W>(ctx: &Ctx<'_, P, W>, plan: Plan, b: &mut Buffers<'_>) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    let block = (CHUNK_VALUES / (d + q).max(1)).clamp(64, 4096);
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        dq,
        (&mut [], 0),
        (&mut [], 0),
        |s, episodes, partial, _, _| {
            s.size(d, q);
            let lhs = sized(&mut s.lhs, block * d);
            let rhs = sized(&mut s.rhs, block * q);
            let running = &mut s.running[..d];
            let mut filled = 0;
            let prefetcher = Prefetcher::new(ctx.data);
            for i in episodes.clone() {
                let ep = ctx.data.episode(i);
                let next = prefetcher.next(ctx.data, i, &episodes);
                running.fill(0.0);
                for (t, &w) in ctx.gamma_pow[..ep.len()].iter().enumerate() {
                    prefetcher.row(next.as_ref(), t);
                    let phi = observe(ctx.policy, ctx.rewards, &ep, t, &mut s.score, &mut s.phi);
                    let u = &mut lhs[filled * d..(filled + 1) * d];
                    for ((x, us), &g) in running.iter_mut().zip(u).zip(&s.score) {
                        *x += g;
                        *us = *x;
                    }
                    for (v, &f) in rhs[filled * q..(filled + 1) * q].iter_mut().zip(phi) {
                        *v = w * f;
                    }
                    filled += 1;
                    if filled == block {
                        add_products(partial, lhs, rhs, d, q, filled);
                        filled = 0;
                    }
                }
            }
            add_products(partial, lhs, rhs, d, q, filled);
        },
    );
    reduce_in_order(b.partials, dq, b.totals);
    // Column-major d × q → row-major, divided by N.
    resized(b.acc, dq);
    let inv_n = 1.0 / n as f64;
    for p in 0..d {
        for r in 0..q {
            b.acc[p * q + r] = b.totals[r * d + p] * inv_n;
        }
    }
    ensure_finite(ctx, &[b.acc])
}

/// G: `contrib[i] = c_i = Σ_t S_t (γᵗφ_t)ᵀ`, one `d × T_i × q` product per episode.
fn gpomdp_contributions<P, W>(ctx: &Ctx<'_, P, W>, plan: Plan, b: &mut Buffers<'_>)
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    let t_max = ctx.gamma_pow.len();
    b.contrib.resize(n * dq);
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        0,
        (b.contrib, EPISODES_PER_CHUNK * dq),
        (&mut [], 0),
        |s, episodes, _, contrib, _| {
            s.size(d, q);
            let lhs = sized(&mut s.lhs, t_max * d);
            let rhs = sized(&mut s.rhs, t_max * q);
            let running = &mut s.running[..d];
            let prefetcher = Prefetcher::new(ctx.data);
            for (c, i) in contrib.chunks_exact_mut(dq).zip(episodes.clone()) {
                let ep = ctx.data.episode(i);
                let next = prefetcher.next(ctx.data, i, &episodes);
                running.fill(0.0);
                for (t, &w) in ctx.gamma_pow[..ep.len()].iter().enumerate() {
                    prefetcher.row(next.as_ref(), t);
                    let phi = observe(ctx.policy, ctx.rewards, &ep, t, &mut s.score, &mut s.phi);
                    let u = &mut lhs[t * d..(t + 1) * d];
                    for ((x, us), &g) in running.iter_mut().zip(u).zip(&s.score) {
                        *x += g;
                        *us = *x;
                    }
                    for (v, &f) in rhs[t * q..(t + 1) * q].iter_mut().zip(phi) {
                        *v = w * f;
                    }
                }
                let steps = ep.len();
                let u = MatRef::from_column_major_slice(&lhs[..steps * d], d, steps);
                let v = MatRef::from_column_major_slice(&rhs[..steps * q], q, steps);
                let c = MatMut::from_row_major_slice_mut(c, d, q);
                matmul(c, Accum::Replace, u, v.transpose(), 1.0, Par::Seq);
            }
        },
    );
}

/// Episodes per block of GB's buffered per-step vectors, for `width` values per step.
fn gb_block(t_max: usize, width: usize) -> usize {
    (CHUNK_VALUES / (t_max * width).max(1)).clamp(32, EPISODES_PER_CHUNK)
}

/// Length of one chunk's partial sums in GB's traversal: `T_max` blocks of `wu × (q+1)`
/// (`wu = 2d` on the fast path, `d` with `KEEP`), then with `KEEP` the `T_max × d` sums
/// `W_t` and the `d × q` sum `Σ_i X_i`.
fn gb_partial_len<const KEEP: bool>(dims: Dims, t_max: usize) -> usize {
    let Dims { d, q, .. } = dims;
    if KEEP {
        t_max * d * (q + 1) + t_max * d + d * q
    } else {
        t_max * 2 * d * (q + 1)
    }
}

/// GB's traversal of one chunk of episodes, shared by the fast path (`KEEP = false`) and
/// [`Workspace::estimate`] (`KEEP = true`); the two differ only in what is kept of the
/// running scores `S_t`. Up to 8 lanes ([`gb_lanes`]) both run register-width kernels
/// ([`gb_traverse_lanes`], [`gb_keep_lanes`]); above, `KEEP` runs [`gb_keep_blocked`] and the
/// fast path the blocked products below.
///
/// - Fast path: blocks of episodes buffer, per step `t`, a left column `u = [S_t ; S_t²]`
///   (`2d`) and the right column `v = [γᵗφ_t ; 1]` (zero columns for episodes shorter than
///   `t + 1`); then one faer product per `t` adds `U_t V_tᵀ` to the chunk's block `t`
///   (column-major `2d × (q+1)`): `[X_t ; Y_t]` in its first `q` columns
///   (`X_t = Σ_i S_t ⊗ γᵗφ_t`, `Y_t = Σ_i S_t² ⊗ γᵗφ_t`, componentwise squares) and
///   `[W_t ; Z_t]` in the last (`W_t = Σ_i S_t`, `Z_t = Σ_i S_t²`).
/// - `KEEP`: block `t` is `[Y_t | Z_t]` (`d × (q+1)`). The running scores go to `scores` as
///   rows of `T_max` laid out as [`kept_strides`] says (zero beyond an
///   episode's end), `W_t` to the `T_max × d` values after the blocks, each episode's
///   `X_i = Σ_t S_t (γᵗφ_t)ᵀ` to `contrib[i]` (row-major `d × q`) and `Σ_i X_i` to the last
///   `d·q` values of `partial`.
fn gb_traverse<const KEEP: bool, P, W>(
    ctx: &Ctx<'_, P, W>,
    s: &mut Scratch,
    episodes: Range<usize>,
    partial: &mut [f64],
    contrib: &mut [f64],
    scores: &mut [f64],
) where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { d, q, .. } = ctx.dims;
    if KEEP && d == q {
        // d = q ≤ 8: the kernel with both lengths known at compile time (loops over `d` and
        // `q` unrolled, no run-time-length copies into the lanes).
        match d {
            1 => return keep_lanes::<2, 2, 1, _, _>(ctx, s, episodes, partial, contrib, scores),
            2 => return keep_lanes::<2, 2, 2, _, _>(ctx, s, episodes, partial, contrib, scores),
            3 => return keep_lanes::<4, 2, 3, _, _>(ctx, s, episodes, partial, contrib, scores),
            4 => return keep_lanes::<4, 2, 4, _, _>(ctx, s, episodes, partial, contrib, scores),
            5 => return keep_lanes::<6, 3, 5, _, _>(ctx, s, episodes, partial, contrib, scores),
            6 => return keep_lanes::<6, 3, 6, _, _>(ctx, s, episodes, partial, contrib, scores),
            7 => return keep_lanes::<8, 4, 7, _, _>(ctx, s, episodes, partial, contrib, scores),
            8 => return keep_lanes::<8, 4, 8, _, _>(ctx, s, episodes, partial, contrib, scores),
            _ => {}
        }
    }
    match (KEEP, gb_lanes(ctx.dims)) {
        (true, None) => return keep_blocked(ctx, s, episodes, partial, contrib, scores),
        (true, Some(2)) => {
            return keep_lanes::<2, 2, 0, _, _>(ctx, s, episodes, partial, contrib, scores);
        }
        (true, Some(4)) => {
            return keep_lanes::<4, 2, 0, _, _>(ctx, s, episodes, partial, contrib, scores);
        }
        (true, Some(6)) => {
            return keep_lanes::<6, 3, 0, _, _>(ctx, s, episodes, partial, contrib, scores);
        }
        (true, Some(_)) => {
            return keep_lanes::<8, 4, 0, _, _>(ctx, s, episodes, partial, contrib, scores);
        }
        (false, Some(2)) => return gb_traverse_lanes::<2, _, _>(ctx, s, episodes, partial),
        (false, Some(4)) => return gb_traverse_lanes::<4, _, _>(ctx, s, episodes, partial),
        (false, Some(6)) => return gb_traverse_lanes::<6, _, _>(ctx, s, episodes, partial),
        (false, Some(_)) => return gb_traverse_lanes::<8, _, _>(ctx, s, episodes, partial),
        (_, None) => {}
    }
    // The fast path above 8 lanes (every `KEEP` case has returned).
    let t_max = ctx.gamma_pow.len();
    let (wu, wv) = (2 * d, q + 1);
    let block = wu * wv;
    let per_block = gb_block(t_max, wu + wv);
    s.size(d, q);
    let lhs = sized(&mut s.lhs, t_max * per_block * wu);
    let rhs = sized(&mut s.rhs, t_max * per_block * wv);
    let running = &mut s.running[..d];
    let prefetcher = Prefetcher::new(ctx.data);
    for first in episodes.clone().step_by(per_block) {
        let len = per_block.min(episodes.end - first);
        for e in 0..len {
            let ep = ctx.data.episode(first + e);
            let next = prefetcher.next(ctx.data, first + e, &episodes);
            running.fill(0.0);
            for (t, &w) in ctx.gamma_pow.iter().enumerate() {
                let at = t * per_block + e;
                let u = &mut lhs[at * wu..(at + 1) * wu];
                let v = &mut rhs[at * wv..(at + 1) * wv];
                if t >= ep.len() {
                    u.fill(0.0);
                    v.fill(0.0);
                    continue;
                }
                prefetcher.row(next.as_ref(), t);
                let phi = observe(ctx.policy, ctx.rewards, &ep, t, &mut s.score, &mut s.phi);
                let (u_s, u_s2) = u.split_at_mut(d);
                let per_component = running.iter_mut().zip(u_s).zip(u_s2);
                for (((x, us), us2), &g) in per_component.zip(&s.score) {
                    *x += g;
                    *us = *x;
                    *us2 = *x * *x;
                }
                for (c, &f) in v.iter_mut().zip(phi) {
                    *c = w * f;
                }
                v[q] = 1.0;
            }
        }
        for t in 0..t_max {
            add_products(
                &mut partial[t * block..(t + 1) * block],
                &lhs[t * per_block * wu..(t + 1) * per_block * wu],
                &rhs[t * per_block * wv..(t + 1) * per_block * wv],
                wu,
                wv,
                len,
            );
        }
    }
}

/// Lanes of GB's register-width traversal ([`gb_traverse_lanes`], [`gb_keep_lanes`]): the smallest of 2, 4, 6, 8
/// that holds `max(d, q)`, or `None` (blocked matrix products) above 8, where the products'
/// fixed cost is small against their arithmetic.
fn gb_lanes(dims: Dims) -> Option<usize> {
    let widest = dims.d.max(dims.q);
    (widest <= 8).then(|| widest.div_ceil(2).max(1) * 2)
}

/// Where GB's `KEEP` kernels put the running scores `S_{t,p}` of one chunk, in rows of
/// `T_max` (zero beyond an episode's end): row `(p, episode k)` at
/// `p · p_stride + k · row_stride`, returned as `(p_stride, row_stride)`. Up to 8 lanes
/// `[p][episode][t]`; above, `[episode][p][t]`, so that each episode's `d` rows are written
/// as one contiguous run rather than `d` runs `EPISODES_PER_CHUNK · T_max` values apart.
fn kept_strides(dims: Dims, t_max: usize) -> (usize, usize) {
    if gb_lanes(dims).is_some() {
        (EPISODES_PER_CHUNK * t_max, t_max)
    } else {
        (t_max, dims.d * t_max)
    }
}

/// The running scores of episode `k` of the chunk (`steps` rows of `run`, one `S_t` per
/// step, `run_stride` apart, of which the first `d` components are kept) into `scores`, in
/// rows of `T_max` where [`kept_strides`] puts them, zero beyond the episode's end.
#[inline(always)]
fn keep_running_scores(
    scores: &mut [f64],
    (p_stride, row_stride): (usize, usize),
    k: usize,
    t_max: usize,
    d: usize,
    (run, run_stride, steps): (&[f64], usize, usize),
) {
    let at = k * row_stride;
    transpose_into(run, run_stride, None, steps, d, &mut scores[at..], p_stride);
    for p in 0..d {
        scores[at + p * p_stride + steps..at + p * p_stride + t_max].fill(0.0);
    }
}

/// `dst[j·dst_stride + i] = src[i·src_stride + j] − centre[i·src_stride + j]` (no subtraction
/// without a centre) for `i < rows`, `j < cols`: a transposing copy by tiles of 4 × 4, each
/// read as four rows and written as four columns of four consecutive values, instead of a
/// store to a new cache line for every value. The values and the one subtraction
/// per value are the same whatever the tiling, so results do not depend on it.
#[inline(always)]
fn transpose_into(
    src: &[f64],
    src_stride: usize,
    centre: Option<&[f64]>,
    rows: usize,
    cols: usize,
    dst: &mut [f64],
    dst_stride: usize,
) {
    const TILE: usize = 4;
    let value = |i: usize, j: usize| {
        let at = i * src_stride + j;
        centre.map_or(src[at], |c| src[at] - c[at])
    };
    let (full_rows, full_cols) = (rows - rows % TILE, cols - cols % TILE);
    for i0 in (0..full_rows).step_by(TILE) {
        for j0 in (0..full_cols).step_by(TILE) {
            let tile: [[f64; TILE]; TILE] = std::array::from_fn(|i| {
                let at = (i0 + i) * src_stride + j0;
                let row: [f64; TILE] = src[at..at + TILE].try_into().expect("a tile row");
                match centre {
                    Some(c) => {
                        let c_row: [f64; TILE] = c[at..at + TILE].try_into().expect("a tile row");
                        std::array::from_fn(|j| row[j] - c_row[j])
                    }
                    None => row,
                }
            });
            for j in 0..TILE {
                let at = (j0 + j) * dst_stride + i0;
                let column: &mut [f64; TILE] =
                    (&mut dst[at..at + TILE]).try_into().expect("a tile column");
                *column = std::array::from_fn(|i| tile[i][j]);
            }
        }
        for j in full_cols..cols {
            for i in i0..i0 + TILE {
                dst[j * dst_stride + i] = value(i, j);
            }
        }
    }
    for i in full_rows..rows {
        for j in 0..cols {
            dst[j * dst_stride + i] = value(i, j);
        }
    }
}

/// `factor · v` in `L` lanes, zero beyond `v`'s length (`v.len() ≤ L`). Element by element,
/// never a `memcpy` (what a plain copy loop becomes): a vector load right after the copy's
/// narrower stores would stall on store forwarding.
#[inline(always)]
fn lanes<const L: usize>(v: &[f64], factor: f64) -> [f64; L] {
    std::array::from_fn(|l| v.get(l).map_or(0.0, |&x| factor * x))
}

/// `acc[l] += a[l] · b` for every lane.
#[inline(always)]
fn axpy<const L: usize>(acc: &mut [f64; L], a: &[f64; L], b: f64) {
    for l in 0..L {
        acc[l] += a[l] * b;
    }
}

/// [`gb_traverse`]'s fast path (`KEEP = false`) for `max(d, q) ≤ L ≤ 8`: the same partial
/// sums, accumulated at every step in episode order, in rows of `L` lanes (components `p`;
/// lanes beyond `d` stay 0) that the compiler keeps in vector registers: no buffered per-step
/// vectors and no matrix product calls, whose fixed cost exceeds their arithmetic at these
/// sizes. The scores of an episode come from one
/// [`score_steps`](DifferentiablePolicy::score_steps) call. Per time step the rows are
/// `[X_t,r (q) ; Y_t,r (q) ; W_t ; Z_t]`, copied into the
/// partial's layout at the end of the chunk.
fn gb_traverse_lanes<const L: usize, P, W>(
    ctx: &Ctx<'_, P, W>,
    s: &mut Scratch,
    episodes: Range<usize>,
    partial: &mut [f64],
) where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { d, q, .. } = ctx.dims;
    let t_max = ctx.gamma_pow.len();
    let rows = 2 * q + 2;
    s.size(d, q);
    let acc = sized(&mut s.tmp, t_max * rows * L);
    acc.fill(0.0);
    let (acc, _) = acc.as_chunks_mut::<L>();
    // The episode's scores by one `score_steps` call, rows of `dz` values (as in
    // `gb_keep_lanes`: with d = 0 one zero per step).
    let dz = d.max(1);
    let step_scores = sized(&mut s.step_scores, t_max * dz);
    if d == 0 {
        step_scores.fill(0.0);
    }
    for i in episodes {
        let ep = ctx.data.episode(i);
        let steps = ep.len();
        let mut running = [0.0; L];
        ctx.policy
            .score_steps(ep.states(), ep.actions(), &mut step_scores[..steps * d]);
        let per_step = ctx.gamma_pow[..steps]
            .iter()
            .zip(step_scores.chunks_exact(dz));
        for (t, (&w, g_t)) in per_step.enumerate() {
            let phi = step_rewards(ctx.rewards, &ep, t, &mut s.phi);
            let f = lanes::<L>(phi, w);
            let g = lanes::<L>(g_t, 1.0);
            let mut sq = [0.0; L];
            for l in 0..L {
                running[l] += g[l];
                sq[l] = running[l] * running[l];
            }
            let at = &mut acc[t * rows..(t + 1) * rows];
            let (xs, rest) = at.split_at_mut(q);
            let (ys, rest) = rest.split_at_mut(q);
            for ((x, y), &fr) in xs.iter_mut().zip(ys.iter_mut()).zip(&f) {
                axpy(x, &running, fr);
                axpy(y, &sq, fr);
            }
            axpy(&mut rest[0], &running, 1.0);
            axpy(&mut rest[1], &sq, 1.0);
        }
    }
    // Into the partial's layout (gb_partial_len): T_max column-major blocks `2d × (q+1)`.
    let wu = 2 * d;
    let block = wu * (q + 1);
    for (t, block_t) in partial[..t_max * block].chunks_exact_mut(block).enumerate() {
        let at = &acc[t * rows..(t + 1) * rows];
        for (col, r) in block_t.chunks_exact_mut(wu).zip(0..) {
            if r < q {
                col[..d].copy_from_slice(&at[r][..d]);
                col[d..].copy_from_slice(&at[q + r][..d]);
            } else {
                col[..d].copy_from_slice(&at[2 * q][..d]);
                col[d..].copy_from_slice(&at[2 * q + 1][..d]);
            }
        }
    }
}

/// Runs [`KeepLanes`] under pulp's run-time dispatch.
#[allow(clippy::too_many_arguments)]
fn keep_lanes<const L: usize, const R: usize, const DQ: usize, P, W>(
    ctx: &Ctx<'_, P, W>,
    s: &mut Scratch,
    episodes: Range<usize>,
    partial: &mut [f64],
    contrib: &mut [f64],
    scores: &mut [f64],
) where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    debug_assert!(DQ == 0 || (ctx.dims.d == DQ && ctx.dims.q == DQ));
    let kernel = KeepLanes::<L, R, DQ, _, _>(ctx, s, episodes, partial, contrib, scores);
    pulp::Arch::new().dispatch(kernel);
}

/// [`gb_keep_lanes`] for pulp's run-time dispatch (the SIMD dispatch faer uses): compiled for
/// the widest instruction set the CPU has (AVX2 where available, else the default x86-64
/// target), `#[inline(always)]` down to the loops so that they are compiled inside the
/// dispatched function. The operations and their order are the same either way (Rust never
/// fuses a multiply and an add, and the lane kernels have no horizontal sums), so are the
/// results, to the bit.
struct KeepLanes<'k, 'c, const L: usize, const R: usize, const DQ: usize, P: ?Sized, W: ?Sized>(
    &'k Ctx<'c, P, W>,
    &'k mut Scratch,
    Range<usize>,
    &'k mut [f64],
    &'k mut [f64],
    &'k mut [f64],
);

impl<const L: usize, const R: usize, const DQ: usize, P, W> pulp::WithSimd
    for KeepLanes<'_, '_, L, R, DQ, P, W>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Self(ctx, s, episodes, partial, contrib, scores) = self;
        gb_keep_lanes::<L, R, DQ, _, _>(ctx, s, episodes, partial, contrib, scores);
    }
}

/// [`gb_traverse`] with `KEEP` for `max(d, q) ≤ L ≤ 8`: the same outputs and the same
/// additions in the same order as the blocked route's definition (every sum in episode order,
/// then time order within an episode), episode by episode in three tight passes over
/// contiguous `[t][L]` buffers instead of one loop that interleaves the score with every sum:
/// 1. the score pass: the episode's scores `g_t` by one
///    [`score_steps`](DifferentiablePolicy::score_steps) call, then `S_t` (running sums of
///    the scores) and `f_t = γᵗφ_t` into `run` and `fw`
///    (lanes beyond `d` or `q` are 0), then `S_{t,p}` copied to `scores` as `[p][episode][t]`
///    (zero beyond the episode's end) for the baseline correction;
/// 2. the per-time-step sums, rows `[Y_t,r (q) ; Z_t ; W_t]` of `L` lanes (components `p`);
/// 3. `X_i = Σ_t S_t f_tᵀ` in register blocks of `R` components `p` (`R` divides `L`, so a
///    block never leaves the lanes; `R·L ≤ 32` values stay in vector registers), written to
///    `contrib[i]` (row-major `d × q`).
///
/// `DQ > 0` says that `d = q = DQ`: the same kernel with both lengths compile-time constants.
#[inline(always)]
fn gb_keep_lanes<const L: usize, const R: usize, const DQ: usize, P, W>(
    ctx: &Ctx<'_, P, W>,
    s: &mut Scratch,
    episodes: Range<usize>,
    partial: &mut [f64],
    contrib: &mut [f64],
    scores: &mut [f64],
) where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let (d, q) = if DQ > 0 {
        (DQ, DQ)
    } else {
        (ctx.dims.d, ctx.dims.q)
    };
    let dq = d * q;
    let t_max = ctx.gamma_pow.len();
    let strides = kept_strides(ctx.dims, t_max);
    let rows = q + 2;
    let n_episodes = episodes.len();
    s.size(d, q);
    let acc = sized(&mut s.tmp, t_max * rows * L);
    acc.fill(0.0);
    let (acc, _) = acc.as_chunks_mut::<L>();
    let steps_buf = sized(&mut s.lhs, 2 * t_max * L);
    let (steps_buf, _) = steps_buf.as_chunks_mut::<L>();
    let (run_buf, fw_buf) = steps_buf.split_at_mut(t_max);
    // Rows of `dz` values: with d = 0 one zero per step, so that the rows still count the steps.
    let dz = d.max(1);
    let step_scores = sized(&mut s.step_scores, t_max * dz);
    if d == 0 {
        step_scores.fill(0.0);
    }
    for (k, i) in episodes.enumerate() {
        let ep = ctx.data.episode(i);
        let steps = ep.len();
        let mut running = [0.0; L];
        let gammas = &ctx.gamma_pow[..steps];
        let g_ep = &mut step_scores[..steps * dz];
        ctx.policy
            .score_steps(ep.states(), ep.actions(), &mut g_ep[..steps * d]);
        let per_step = gammas
            .iter()
            .zip(&mut *run_buf)
            .zip(&mut *fw_buf)
            .zip(g_ep.chunks_exact(dz));
        for (t, (((&w, run_t), fw_t), g_t)) in per_step.enumerate() {
            let phi = step_rewards(ctx.rewards, &ep, t, &mut s.phi);
            // Element by element (`lanes`): a wide load must not wait for narrower stores.
            let g = lanes::<L>(g_t, 1.0);
            for l in 0..L {
                running[l] += g[l];
            }
            *run_t = running;
            *fw_t = lanes::<L>(phi, w);
        }
        let (run, fw) = (&run_buf[..steps], &fw_buf[..steps]);
        keep_running_scores(scores, strides, k, t_max, d, (run.as_flattened(), L, steps));
        for ((at, s_t), f) in acc.chunks_exact_mut(rows).zip(run).zip(fw) {
            let s_t = *s_t;
            let sq: [f64; L] = std::array::from_fn(|l| s_t[l] * s_t[l]);
            let (ys, rest) = at.split_at_mut(q);
            for (y, &fr) in ys.iter_mut().zip(f) {
                axpy(y, &sq, fr);
            }
            axpy(&mut rest[0], &sq, 1.0);
            axpy(&mut rest[1], &s_t, 1.0);
        }
        let c_i = &mut contrib[k * dq..(k + 1) * dq];
        for p0 in (0..d).step_by(R) {
            let block = p0 / R;
            let mut x = [[0.0; L]; R];
            for (s_t, f) in run.iter().zip(fw) {
                let s_block = &s_t.as_chunks::<R>().0[block];
                for (x_j, &s_p) in x.iter_mut().zip(s_block) {
                    axpy(x_j, f, s_p);
                }
            }
            for (c_row, x_row) in c_i[p0 * q..].chunks_exact_mut(q).zip(&x) {
                c_row.copy_from_slice(&x_row[..q]);
            }
        }
    }
    // Into the partial's layout (gb_partial_len): T_max column-major blocks `d × (q+1)`
    // (columns Y_t,r, then Z_t), W_t (T_max × d), and Σ_i X_i, added here in episode order.
    let block = d * (q + 1);
    let (blocks, rest) = partial.split_at_mut(t_max * block);
    for (block_t, at) in blocks.chunks_exact_mut(block).zip(acc.chunks_exact(rows)) {
        for (col, row) in block_t.chunks_exact_mut(d).zip(at) {
            col.copy_from_slice(&row[..d]);
        }
    }
    let (w_sums, x_sum) = rest.split_at_mut(t_max * d);
    for (w_t, at) in w_sums.chunks_exact_mut(d).zip(acc.chunks_exact(rows)) {
        w_t.copy_from_slice(&at[q + 1][..d]);
    }
    for c_i in contrib[..n_episodes * dq].chunks_exact(dq) {
        for (x, &c) in x_sum.iter_mut().zip(c_i) {
            *x += c;
        }
    }
}

/// [`gb_traverse`] with `KEEP` for `max(d, q) > 8`: the same outputs, episode by episode in
/// blocks of [`gb_block`] episodes, with the per-step work in loops over contiguous rows (the
/// compiler vectorizes them; pulp's dispatch compiles them for AVX2 where the CPU has it) and
/// the arithmetic in faer products:
/// 1. per episode, its scores `g_t` by one [`score_steps`](DifferentiablePolicy::score_steps)
///    call; then per step `S_t = S_{t−1} + g_t` into `run` (`[t][p]`), `S_t²` into `squares`
///    and `f_t = γᵗφ_t` into `fw` (both `[episode in block][t][·]`, zero beyond the episode's
///    end), `Z_t += S_t²` and `W_t += S_t` straight into the partial; `S_{t,p}` copied to
///    `scores` as `[episode in chunk][p][t]` for the baseline correction, and
///    `X_i = Σ_t S_t f_tᵀ` by one `d × T_i × q` product of the contiguous `run` and `fw`;
/// 2. per block and time step, `Y_t += Σ_e S_t² f_tᵀ` by one product over the block's episodes
///    (strided views of `squares` and `fw`).
#[inline(always)]
fn gb_keep_blocked<S: pulp::Simd, P, W>(
    simd: S,
    ctx: &Ctx<'_, P, W>,
    s: &mut Scratch,
    episodes: Range<usize>,
    partial: &mut [f64],
    contrib: &mut [f64],
    scores: &mut [f64],
) where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { d, q, .. } = ctx.dims;
    let dq = d * q;
    let t_max = ctx.gamma_pow.len();
    let block = d * (q + 1);
    let per_block = gb_block(t_max, 2 * d + q);
    let strides = kept_strides(ctx.dims, t_max);
    let (blocks, rest) = partial.split_at_mut(t_max * block);
    let (w_sums, x_sum) = rest.split_at_mut(t_max * d);
    s.size(d, q);
    let squares = sized(&mut s.lhs, per_block * t_max * d);
    let fw = sized(&mut s.rhs, per_block * t_max * q);
    let run = sized(&mut s.tmp, t_max * d);
    let step_scores = sized(&mut s.step_scores, t_max * d);
    let prefetcher = Prefetcher::new(ctx.data);
    for first in episodes.clone().step_by(per_block) {
        let len = per_block.min(episodes.end - first);
        for e in 0..len {
            let k = first - episodes.start + e;
            let ep = ctx.data.episode(first + e);
            let next = prefetcher.next(ctx.data, first + e, &episodes);
            let steps = ep.len();
            let g = &mut step_scores[..steps * d];
            ctx.policy.score_steps(ep.states(), ep.actions(), g);
            let sq_e = &mut squares[e * t_max * d..(e + 1) * t_max * d];
            let fw_e = &mut fw[e * t_max * q..(e + 1) * t_max * q];
            let gammas = &ctx.gamma_pow[..steps];
            let running = &mut s.running[..d];
            running.fill(0.0);
            for (t, &w) in gammas.iter().enumerate() {
                let at = t * d..(t + 1) * d;
                let z_t = &mut blocks[t * block + dq..(t + 1) * block];
                step_sums(
                    simd,
                    running,
                    &g[at.clone()],
                    &mut run[at.clone()],
                    &mut sq_e[at.clone()],
                    z_t,
                    &mut w_sums[at],
                );
                prefetcher.row(next.as_ref(), t);
                let phi = step_rewards(ctx.rewards, &ep, t, &mut s.phi);
                for (f, &r) in fw_e[t * q..(t + 1) * q].iter_mut().zip(phi) {
                    *f = w * r;
                }
            }
            sq_e[steps * d..].fill(0.0);
            fw_e[steps * q..].fill(0.0);
            keep_running_scores(scores, strides, k, t_max, d, (run, d, steps));
            let c_i = &mut contrib[k * dq..(k + 1) * dq];
            if steps == 0 {
                c_i.fill(0.0);
                continue;
            }
            matmul(
                MatMut::from_row_major_slice_mut(c_i, d, q),
                Accum::Replace,
                MatRef::from_column_major_slice(&run[..steps * d], d, steps),
                MatRef::from_row_major_slice(&fw_e[..steps * q], steps, q),
                1.0,
                Par::Seq,
            );
            for (x, &c) in x_sum.iter_mut().zip(&*c_i) {
                *x += c;
            }
        }
        for t in 0..t_max {
            let u =
                MatRef::from_column_major_slice_with_stride(&squares[t * d..], d, len, t_max * d);
            let v = MatRef::from_column_major_slice_with_stride(&fw[t * q..], q, len, t_max * q);
            let y_t =
                MatMut::from_column_major_slice_mut(&mut blocks[t * block..t * block + dq], d, q);
            matmul(y_t, Accum::Add, u, v.transpose(), 1.0, Par::Seq);
        }
    }
}

/// One step of [`gb_keep_blocked`], componentwise over slices of one length: `x += g`, then
/// `s = x`, `s2 = x²`, `z += x²`, `w += x`. In explicit vectors (the compiler does not
/// vectorize six unrelated slices by itself); the tail and pulp's scalar fallback do the same
/// operations one value at a time.
#[inline(always)]
fn step_sums<S: pulp::Simd>(
    simd: S,
    x: &mut [f64],
    g: &[f64],
    s: &mut [f64],
    s2: &mut [f64],
    z: &mut [f64],
    w: &mut [f64],
) {
    let (x_v, x_r) = S::as_mut_simd_f64s(x);
    let (g_v, g_r) = S::as_simd_f64s(g);
    let (s_v, s_r) = S::as_mut_simd_f64s(s);
    let (s2_v, s2_r) = S::as_mut_simd_f64s(s2);
    let (z_v, z_r) = S::as_mut_simd_f64s(z);
    let (w_v, w_r) = S::as_mut_simd_f64s(w);
    let vectors = x_v.iter_mut().zip(g_v).zip(s_v.iter_mut().zip(s2_v));
    for (((x, &g), (s, s2)), (z, w)) in vectors.zip(z_v.iter_mut().zip(w_v)) {
        let v = simd.add_f64s(*x, g);
        let v2 = simd.mul_f64s(v, v);
        (*x, *s, *s2) = (v, v, v2);
        *z = simd.add_f64s(*z, v2);
        *w = simd.add_f64s(*w, v);
    }
    let rest = x_r.iter_mut().zip(g_r).zip(s_r.iter_mut().zip(s2_r));
    for (((x, &g), (s, s2)), (z, w)) in rest.zip(z_r.iter_mut().zip(w_r)) {
        let v = *x + g;
        (*x, *s, *s2) = (v, v, v * v);
        *z += v * v;
        *w += v;
    }
}

/// Runs [`KeepBlocked`] under pulp's run-time dispatch.
fn keep_blocked<P, W>(
    ctx: &Ctx<'_, P, W>,
    s: &mut Scratch,
    episodes: Range<usize>,
    partial: &mut [f64],
    contrib: &mut [f64],
    scores: &mut [f64],
) where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    pulp::Arch::new().dispatch(KeepBlocked(ctx, s, episodes, partial, contrib, scores));
}

/// [`gb_keep_blocked`] for pulp's run-time dispatch, as [`KeepLanes`]: its loops have no
/// multiply-add to fuse and no horizontal sums, and faer's products dispatch on their own, so
/// the results are the same to the bit whichever instruction set runs.
struct KeepBlocked<'k, 'c, P: ?Sized, W: ?Sized>(
    &'k Ctx<'c, P, W>,
    &'k mut Scratch,
    Range<usize>,
    &'k mut [f64],
    &'k mut [f64],
    &'k mut [f64],
);

impl<P, W> pulp::WithSimd for KeepBlocked<'_, '_, P, W>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let Self(ctx, s, episodes, partial, contrib, scores) = self;
        gb_keep_blocked(simd, ctx, s, episodes, partial, contrib, scores);
    }
}

/// GB fast path: the chunks of [`gb_traverse`] (`[X_t ; Y_t | W_t ; Z_t]` per `t`), added in
/// order, then `ĝ_{p,r} = (1/N) Σ_t (X_t − (Y_t / Z_t) W_t)_{p,r}` (the baseline term 0 where
/// `Z_t = 0`).
fn gpomdp_baseline_jacobian<P, W>(
    ctx: &Ctx<'_, P, W>,
    plan: Plan,
    b: &mut Buffers<'_>,
) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let (wu, wv, t_max) = (2 * d, q + 1, ctx.gamma_pow.len());
    let block = wu * wv;
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        gb_partial_len::<false>(ctx.dims, t_max),
        (&mut [], 0),
        (&mut [], 0),
        |s, episodes, partial, _, _| {
            gb_traverse::<false, _, _>(ctx, s, episodes, partial, &mut [], &mut [])
        },
    );
    reduce_in_order(b.partials, t_max * block, b.totals);
    resized(b.acc, d * q);
    b.acc.fill(0.0);
    for block_t in b.totals.chunks_exact(block) {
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
                b.acc[p * q + r] += x[p] - baseline_term;
            }
        }
    }
    scale(b.acc, 1.0 / n as f64);
    ensure_finite(ctx, &[b.acc, b.totals])
}

/// GB with per-episode contributions `c_i = X_i − Σ_t S_t ∘ b_t`, in one traversal
/// ([`gb_traverse`] with `KEEP`) and one pass over the kept running scores.
///
/// After the traversal's partials are added in order: `b_t = Y_t / Z_t` (0 where `Z_t = 0`)
/// into `baseline` as `[p][t][r]`, and the mean `m' = (Σ_i X_i − Σ_t W_t ∘ b_t) / N` into
/// `acc`, known before any `c_i`. Then per chunk: per component `p` one product
/// `(episodes × T_max)·(T_max × q)` gives `Σ_t S_{t,p} b_{t,p,·}`, subtracted from `contrib`;
/// with `summarize`, the same pass adds to the chunk's partial `[Σ_i c_i (d·q) ;
/// A_r = Σ_i (c_{i,·,r} − m'_r)(c_{i,·,r} − m'_r)ᵀ (q blocks d × d)]`, added in order into
/// `totals` for [`gb_summary`].
fn gpomdp_baseline_contributions<P, W>(
    ctx: &Ctx<'_, P, W>,
    plan: Plan,
    b: &mut Buffers<'_>,
    summarize: bool,
) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    let dd = d * d;
    let (wv, t_max) = (q + 1, ctx.gamma_pow.len());
    let block = d * wv;
    // Running scores of one chunk, rows of `T_max` ([`kept_strides`]).
    let kept = EPISODES_PER_CHUNK * d * t_max;
    let (p_stride, row_stride) = kept_strides(ctx.dims, t_max);
    b.contrib.resize(n * dq);
    b.per_episode.resize(plan.n_chunks * kept);
    let partial_len = gb_partial_len::<true>(ctx.dims, t_max);
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        partial_len,
        (b.contrib, EPISODES_PER_CHUNK * dq),
        (b.per_episode, kept),
        |s, episodes, partial, contrib, scores| {
            gb_traverse::<true, _, _>(ctx, s, episodes, partial, contrib, scores)
        },
    );
    reduce_in_order(b.partials, partial_len, b.totals);
    ensure_finite(ctx, &[b.totals])?;
    let (blocks, rest) = b.totals.split_at(t_max * block);
    let (w_sums, x_sum) = rest.split_at(t_max * d);
    // b_{t,p,r} into `baseline` as `[p][t][r]`.
    resized(b.baseline, d * t_max * q);
    for (t, block_t) in blocks.chunks_exact(block).enumerate() {
        let z = &block_t[q * d..];
        for p in 0..d {
            for r in 0..q {
                b.baseline[(p * t_max + t) * q + r] = if z[p] > 0.0 {
                    block_t[r * d + p] / z[p]
                } else {
                    0.0
                };
            }
        }
    }
    // m' = (Σ_i X_i − Σ_t W_t ∘ b_t) / N, row-major, the centre of the covariance sums.
    resized(b.acc, dq);
    b.acc.copy_from_slice(x_sum);
    for p in 0..d {
        for t in 0..t_max {
            let w = w_sums[t * d + p];
            let b_pt = &b.baseline[(p * t_max + t) * q..(p * t_max + t + 1) * q];
            for (m, &bv) in b.acc[p * q..(p + 1) * q].iter_mut().zip(b_pt) {
                *m -= w * bv;
            }
        }
    }
    scale(b.acc, 1.0 / n as f64);
    let baseline = &*b.baseline;
    let centre = &*b.acc;
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        if summarize { dq + q * dd } else { 0 },
        (b.contrib, EPISODES_PER_CHUNK * dq),
        (b.per_episode, kept),
        |s, episodes, partial, contrib, scores| {
            let len = episodes.len();
            for p in 0..d {
                let s_p = MatRef::from_row_major_slice_with_stride(
                    &scores[p * p_stride..],
                    len,
                    t_max,
                    row_stride,
                );
                let b_p = MatRef::from_row_major_slice(
                    &baseline[p * t_max * q..(p + 1) * t_max * q],
                    t_max,
                    q,
                );
                // Rows `c_{i,p,·}` of the chunk's contributions, `d·q` apart: the transpose of
                // a column-major view (faer 0.24's `from_row_major_slice_with_stride_mut`
                // builds a column-major view instead).
                let c_p = MatMut::from_column_major_slice_with_stride_mut(
                    &mut contrib[p * q..],
                    q,
                    len,
                    dq,
                )
                .transpose_mut();
                matmul(c_p, Accum::Add, s_p, b_p, -1.0, Par::Seq);
            }
            if !summarize {
                return;
            }
            let (sum, blocks) = partial.split_at_mut(dq);
            // Σ_i c_i in episode order, then the products of the rows centred on m'.
            for c in contrib[..len * dq].chunks_exact(dq) {
                for (m, &v) in sum.iter_mut().zip(c) {
                    *m += v;
                }
            }
            add_centred_column_products(&mut s.tmp, &contrib[..len * dq], centre, d, q, blocks);
        },
    );
    if summarize {
        reduce_in_order(b.partials, dq + q * dd, b.totals);
    }
    Ok(())
}

/// GB's estimate from the sums of [`gpomdp_baseline_contributions`] with `summarize` (in
/// `totals`, the centre `m'` in `acc`): `D = m = (1/N) Σ_i c_i` and, with `δ = m − m'`,
/// `Σ_i (c_i − m)(c_i − m)ᵀ = A_r − N δ_r δ_rᵀ` (exact for any centre; `m'` equals `m` up to
/// rounding, so nothing cancels), divided by `N − 1`.
fn gb_summary<P, W>(ctx: &Ctx<'_, P, W>, b: &Buffers<'_>) -> Result<GradientEstimate>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    let dd = d * d;
    let nf = n as f64;
    let (sum, blocks) = b.totals.split_at(dq);
    let mean: Vec<f64> = sum.iter().map(|&v| v * (1.0 / nf)).collect();
    ensure_finite(ctx, &[&mean, blocks])?;
    let jacobian = Mat::from_fn(d, q, |p, r| mean[p * q + r]);
    let delta: Vec<f64> = mean.iter().zip(&*b.acc).map(|(m, c)| m - c).collect();
    let denom = nf - 1.0;
    // Symmetric by construction up to rounding; the lower triangle is used for both halves.
    let covariance: Vec<Mat<f64>> = blocks
        .chunks_exact(dd)
        .enumerate()
        .map(|(r, block)| {
            Mat::from_fn(d, d, |a, c| {
                let (hi, lo) = (a.max(c), a.min(c));
                (block[hi + lo * d] - nf * delta[hi * q + r] * delta[lo * q + r]) / denom
            })
        })
        .collect();
    let stderr = Mat::from_fn(d, q, |p, r| (covariance[r][(p, p)] / nf).sqrt());
    Ok(GradientEstimate {
        jacobian,
        stderr: Some(stderr),
        covariance: Some(covariance),
        n_episodes: n,
        estimator: Estimator::GpomdpBaseline,
        warnings: Vec::new(),
    })
}

/// eNAC pass: chunk partials `[Σ ψψᵀ ((d+1)², row-major) ; Σ ψ R_iᵀ ((d+1) × q)]`, added in
/// order into `totals`; with `store`, `per_episode[i] = [ψ_i ; R_i]`.
fn enac_pass<P, W>(ctx: &Ctx<'_, P, W>, plan: Plan, b: &mut Buffers<'_>, store: bool) -> Result<()>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let k = d + 1;
    let len = k * k + k * q;
    let kept = if store { k + q } else { 0 };
    b.per_episode.resize(n * kept);
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        len,
        (b.per_episode, EPISODES_PER_CHUNK * kept),
        (&mut [], 0),
        |s, episodes, partial, per_episode, _| {
            s.size(d, q);
            let (normal, rhs) = partial.split_at_mut(k * k);
            for (slot, i) in episodes.enumerate() {
                let ep = ctx.data.episode(i);
                let psi = &mut s.running[..k];
                psi.fill(0.0);
                s.ret.fill(0.0);
                for (t, &w) in ctx.gamma_pow[..ep.len()].iter().enumerate() {
                    let phi = observe(ctx.policy, ctx.rewards, &ep, t, &mut s.score, &mut s.phi);
                    for (x, &g) in psi.iter_mut().zip(&s.score) {
                        *x += w * g;
                    }
                    for (x, &f) in s.ret.iter_mut().zip(phi) {
                        *x += w * f;
                    }
                }
                psi[d] = 1.0;
                add_outer(normal, psi, psi);
                add_outer(rhs, psi, &s.ret);
                if store {
                    let out = &mut per_episode[slot * kept..(slot + 1) * kept];
                    out[..k].copy_from_slice(psi);
                    out[k..].copy_from_slice(&s.ret);
                }
            }
        },
    );
    reduce_in_order(b.partials, len, b.totals);
    // Before the SVD, which must never see a non-finite matrix.
    ensure_finite(ctx, &[b.totals])
}

/// Solves the eNAC normal equations: `baseline ← x = G · Σψ Rᵀ` (`(d+1) × q`, row-major) and
/// `acc` ← its first `d` rows (the estimate). Returns the numerical rank of `Σ ψψᵀ`.
fn enac_solve(b: &mut Buffers<'_>, dims: Dims) -> Result<usize> {
    let (d, q) = (dims.d, dims.q);
    let k = d + 1;
    let (normal, rhs) = b.totals.split_at(k * k);
    let rank = b.enac.factor(normal, k)?;
    zeroed(b.baseline, k * q);
    let g = &b.enac.ginv;
    for a in 0..k {
        let x_row = &mut b.baseline[a * q..(a + 1) * q];
        for c in 0..k {
            let gac = g[a * k + c];
            for (x, &y) in x_row.iter_mut().zip(&rhs[c * q..(c + 1) * q]) {
                *x += gac * y;
            }
        }
    }
    b.acc.clear();
    b.acc.extend_from_slice(&b.baseline[..d * q]);
    if !all_finite(b.acc) {
        return Err(GradientError::Overflow);
    }
    Ok(rank)
}

fn enac_estimate<P, W>(
    ctx: &Ctx<'_, P, W>,
    plan: Plan,
    b: &mut Buffers<'_>,
    full_covariance: Option<CovarianceEstimator>,
) -> Result<EstimateWithCovariance>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let k = d + 1;
    enac_pass(ctx, plan, b, true)?;
    let rank = enac_solve(b, ctx.dims)?;
    let jacobian = Mat::from_fn(d, q, |p, r| b.acc[p * q + r]);
    let mut warnings = Vec::new();
    if rank < k {
        warnings.push(format!(
            "eNAC: the normal equations Σψψᵀ are singular (numerical rank {rank} of {k}, \
             relative tolerance {ENAC_RELATIVE_TOLERANCE:e} after equilibration); a \
             pseudo-inverse was used"
        ));
    }
    let mut full = None;
    let (stderr, covariance) = if n <= rank {
        warnings.push(format!(
            "eNAC: {n} episode(s) for a design of rank {rank}: the residual variance and the \
             standard errors are undefined"
        ));
        (None, None)
    } else {
        // Residual cross-products Σ_i e_{i,r} e_{i,s} from the kept ψ_i and R_i; the diagonal
        // is RSS_r, and σ̂_rs = (·) / (N − rank).
        let x = &*b.baseline;
        let mut cross = vec![0.0; q * q];
        let mut e = vec![0.0; q];
        for slot in b.per_episode.chunks_exact(k + q) {
            let (psi, ret) = slot.split_at(k);
            for r in 0..q {
                let fit: f64 = (0..k).map(|a| psi[a] * x[a * q + r]).sum();
                e[r] = ret[r] - fit;
            }
            add_outer(&mut cross, &e, &e);
        }
        let rss: Vec<f64> = (0..q).map(|r| cross[r * q + r]).collect();
        let dof = (n - rank) as f64;
        let g = &b.enac.ginv;
        if let Some(how) = full_covariance {
            let dq = d * q;
            let matrix = Mat::from_fn(dq, dq, |i, j| {
                let (r, a, s, c) = (i / d, i % d, j / d, j % d);
                cross[r * q + s] / dof * g[a * k + c]
            });
            let mut notes = Vec::new();
            if how != CovarianceEstimator::Sample {
                notes.push(format!(
                    "eNAC: the least-squares covariance is used; the {} estimator applies to \
                     per-episode samples, which eNAC does not have",
                    how.name()
                ));
            }
            full = Some(JacobianCovariance::from_matrix(
                matrix, d, q, n, None, notes,
            )?);
        }
        let stderr = Mat::from_fn(d, q, |p, r| (rss[r] / dof * g[p * k + p]).max(0.0).sqrt());
        let covariance = (0..q)
            .map(|r| {
                let s2 = rss[r] / dof;
                Mat::from_fn(d, d, |a, c| n as f64 * s2 * g[a * k + c])
            })
            .collect();
        (Some(stderr), Some(covariance))
    };
    Ok(EstimateWithCovariance {
        estimate: GradientEstimate {
            jacobian,
            stderr,
            covariance,
            n_episodes: n,
            estimator: Estimator::Enac,
            warnings,
        },
        covariance: full,
    })
}

/// Mean, standard errors and column covariances of the contributions `c_i` in `contrib`:
/// chunk partial sums added in order give the mean `m`; then per chunk the centred rows
/// `c_i − m` and, per column `r`, one product `Aᵀ A` (`A`: episodes × `d`) give
/// `Σ_i (c_{i,·,r} − m_{·,r})(c_{i,·,r} − m_{·,r})ᵀ`, again added in chunk order.
fn summarize_contributions<P, W>(
    ctx: &Ctx<'_, P, W>,
    plan: Plan,
    b: &mut Buffers<'_>,
    estimator: Estimator,
) -> Result<GradientEstimate>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    let Dims { n, d, q } = ctx.dims;
    let dq = d * q;
    let nf = n as f64;
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        dq,
        (b.contrib, EPISODES_PER_CHUNK * dq),
        (&mut [], 0),
        |_, _, partial, contrib, _| {
            for c in contrib.chunks_exact(dq) {
                for (m, &v) in partial.iter_mut().zip(c) {
                    *m += v;
                }
            }
        },
    );
    reduce_in_order(b.partials, dq, b.baseline);
    scale(b.baseline, 1.0 / nf);
    let mean = &*b.baseline;
    ensure_finite(ctx, &[mean])?;
    let jacobian = Mat::from_fn(d, q, |p, r| mean[p * q + r]);
    if n < 2 {
        return Ok(GradientEstimate {
            jacobian,
            stderr: None,
            covariance: None,
            n_episodes: n,
            estimator,
            warnings: vec![
                "one episode: standard errors and covariances are undefined".to_string(),
            ],
        });
    }
    let dd = d * d;
    run_chunks(
        plan,
        b.scratch,
        b.partials,
        q * dd,
        (b.contrib, EPISODES_PER_CHUNK * dq),
        (&mut [], 0),
        |s, episodes, partial, contrib, _| {
            let len = episodes.len();
            add_centred_column_products(&mut s.tmp, &contrib[..len * dq], mean, d, q, partial);
        },
    );
    reduce_in_order(b.partials, q * dd, b.totals);
    ensure_finite(ctx, &[b.totals])?;
    let denom = nf - 1.0;
    // Symmetric by construction up to rounding; the lower triangle is used for both halves.
    let covariance: Vec<Mat<f64>> = b
        .totals
        .chunks_exact(dd)
        .map(|block| Mat::from_fn(d, d, |a, c| block[a.max(c) + a.min(c) * d] / denom))
        .collect();
    let stderr = Mat::from_fn(d, q, |p, r| (covariance[r][(p, p)] / nf).sqrt());
    Ok(GradientEstimate {
        jacobian,
        stderr: Some(stderr),
        covariance: Some(covariance),
        n_episodes: n,
        estimator,
        warnings: Vec::new(),
    })
}

fn scale(v: &mut [f64], factor: f64) {
    for x in v {
        *x *= factor;
    }
}

#[cfg(test)]
mod tests {
    use pulp::Simd;

    use super::*;
    use crate::DatasetFeatures;

    /// The tiled transposing copy against its definition, element by element, for shapes with
    /// and without full 4 × 4 tiles, strides wider than the rows, with and without a centre;
    /// values outside the destination's rows stay untouched.
    #[test]
    fn transpose_into_matches_its_definition() {
        for (rows, cols) in [(0, 3), (1, 1), (3, 5), (4, 4), (7, 9), (8, 12), (13, 6)] {
            let (src_stride, dst_stride) = (cols + 2, rows + 3);
            let src: Vec<f64> = (0..rows * src_stride).map(|i| (i as f64).sin()).collect();
            let centre: Vec<f64> = (0..rows * src_stride).map(|i| 0.5 * i as f64).collect();
            for with_centre in [false, true] {
                let c = with_centre.then_some(&centre[..]);
                let mut dst = vec![f64::NAN; cols * dst_stride];
                transpose_into(&src, src_stride, c, rows, cols, &mut dst, dst_stride);
                for j in 0..cols {
                    for i in 0..dst_stride {
                        let got = dst[j * dst_stride + i];
                        if i >= rows {
                            assert!(
                                got.is_nan(),
                                "({rows}, {cols}): wrote outside at ({i}, {j})"
                            );
                            continue;
                        }
                        let at = i * src_stride + j;
                        let want = if with_centre {
                            src[at] - centre[at]
                        } else {
                            src[at]
                        };
                        assert_eq!(
                            got.to_bits(),
                            want.to_bits(),
                            "({rows}, {cols}) at ({i}, {j})"
                        );
                    }
                }
            }
        }
    }

    /// Runs `f` on GB's context for the paper LQR's expert in `dim` dimensions (equal weights)
    /// on `n` episodes simulated with `seed`.
    fn with_lqr_context(
        dim: usize,
        n: usize,
        seed: u64,
        f: impl FnOnce(&Ctx<'_, girl_policy::GaussianPolicy, DatasetFeatures>),
    ) {
        let lqr = girl_envs::Lqr::paper(dim).unwrap();
        let weights = vec![1.0 / dim as f64; dim];
        let policy = lqr.expert_policy(&weights, 1.0).unwrap();
        let data = lqr.simulate(&policy, n, seed).unwrap();
        let rewards = DatasetFeatures::of(&data);
        let gamma = lqr.gamma();
        let dims = validate(Estimator::GpomdpBaseline, &data, &policy, gamma, &rewards).unwrap();
        let mut ws = Workspace::new();
        ws.prepare(&data, gamma);
        f(&Ctx {
            data: &data,
            policy: &policy,
            rewards: &rewards,
            dims,
            gamma_pow: &ws.gamma_pow,
        });
    }

    /// GB's `KEEP` lane kernel compiled for the CPU's widest SIMD (pulp's dispatch: AVX2 where
    /// available) and for the default target (pulp's scalar fallback, what a CPU without AVX2
    /// runs) writes the same bits: the claim behind [`KeepLanes`].
    #[test]
    fn keep_lanes_are_bit_identical_with_and_without_simd() {
        let n = 100;
        with_lqr_context(5, n, 7, |ctx| {
            let dims = ctx.dims;
            let t_max = ctx.gamma_pow.len();
            let run = |simd: bool| {
                let mut s = Scratch::default();
                let mut partial = vec![0.0; gb_partial_len::<true>(dims, t_max)];
                let mut contrib = vec![0.0; n * dims.d * dims.q];
                let mut scores = vec![0.0; dims.d * EPISODES_PER_CHUNK * t_max];
                let kernel = KeepLanes::<6, 3, 5, _, _>(
                    ctx,
                    &mut s,
                    0..n,
                    &mut partial,
                    &mut contrib,
                    &mut scores,
                );
                if simd {
                    pulp::Arch::new().dispatch(kernel);
                } else {
                    pulp::Scalar::new().vectorize(kernel);
                }
                assert!(partial.iter().all(|v| v.is_finite()) && partial.iter().any(|&v| v != 0.0));
                [partial, contrib, scores]
                    .map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            };
            assert!(run(true) == run(false));
        });
    }

    /// GB's blocked `KEEP` kernel (`max(d, q) > 8`) dispatched and on pulp's scalar fallback
    /// writes the same bits: the claim behind [`KeepBlocked`].
    #[test]
    fn keep_blocked_is_bit_identical_with_and_without_simd() {
        let n = 70;
        with_lqr_context(12, n, 5, |ctx| {
            let dims = ctx.dims;
            assert!(gb_lanes(dims).is_none());
            let t_max = ctx.gamma_pow.len();
            let run = |simd: bool| {
                let mut s = Scratch::default();
                let mut partial = vec![0.0; gb_partial_len::<true>(dims, t_max)];
                let mut contrib = vec![0.0; n * dims.d * dims.q];
                let mut scores = vec![0.0; dims.d * EPISODES_PER_CHUNK * t_max];
                let kernel =
                    KeepBlocked(ctx, &mut s, 0..n, &mut partial, &mut contrib, &mut scores);
                if simd {
                    pulp::Arch::new().dispatch(kernel);
                } else {
                    pulp::Scalar::new().vectorize(kernel);
                }
                assert!(partial.iter().all(|v| v.is_finite()) && partial.iter().any(|&v| v != 0.0));
                assert!(contrib.iter().any(|&v| v != 0.0));
                [partial, contrib, scores]
                    .map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            };
            assert!(run(true) == run(false));
        });
    }

    /// The `KEEP` kernel with `d = q` known at compile time (what [`gb_traverse`] runs for
    /// `d = q ≤ 8`) writes the same bits as the one with run-time lengths, for every width.
    #[test]
    fn keep_lanes_with_compile_time_dims_are_bit_identical() {
        for dim in 1..=8 {
            let n = 100;
            with_lqr_context(dim, n, 11, |ctx| {
                let dims = ctx.dims;
                assert_eq!((dims.d, dims.q), (dim, dim));
                let t_max = ctx.gamma_pow.len();
                let run = |exact: bool| {
                    let mut s = Scratch::default();
                    let mut partial = vec![0.0; gb_partial_len::<true>(dims, t_max)];
                    let mut contrib = vec![0.0; n * dim * dim];
                    let mut scores = vec![0.0; dim * EPISODES_PER_CHUNK * t_max];
                    let out = (&mut partial[..], &mut contrib[..], &mut scores[..]);
                    if exact {
                        gb_traverse::<true, _, _>(ctx, &mut s, 0..n, out.0, out.1, out.2);
                    } else {
                        match gb_lanes(dims) {
                            Some(2) => {
                                keep_lanes::<2, 2, 0, _, _>(ctx, &mut s, 0..n, out.0, out.1, out.2)
                            }
                            Some(4) => {
                                keep_lanes::<4, 2, 0, _, _>(ctx, &mut s, 0..n, out.0, out.1, out.2)
                            }
                            Some(6) => {
                                keep_lanes::<6, 3, 0, _, _>(ctx, &mut s, 0..n, out.0, out.1, out.2)
                            }
                            _ => {
                                keep_lanes::<8, 4, 0, _, _>(ctx, &mut s, 0..n, out.0, out.1, out.2)
                            }
                        }
                    }
                    assert!(partial.iter().all(|v| v.is_finite()));
                    assert!(contrib.iter().any(|&v| v != 0.0));
                    [partial, contrib, scores]
                        .map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                };
                assert!(run(true) == run(false), "dimension {dim}");
            });
        }
    }
}
