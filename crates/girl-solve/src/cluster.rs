//! IRL about multiple intentions (Ramponi et al., AISTATS 2020; docs/method.md §11.4): EM
//! clustering of agents by the reward they pursue, with each agent's Σ-GIRL loss as its
//! (negative log-) likelihood under a cluster's weights.

use faer::Mat;
use girl_gradient::{
    CovarianceEstimator, EstimateOptions, Estimator, GradientError, GradientEstimate,
    GradientSamples, JacobianCovariance,
};
use girl_mdp::Dataset;
use girl_policy::DifferentiablePolicy;

use crate::sigma::{Scratch, SigmaObjective, SpgOptions, spg};
use crate::{Result, SolveError};

/// One agent of a multiple-intention problem: its Jacobian estimate `D̂_j` (`d_j × q`; the
/// number of policy parameters may differ between agents, the reward features `q` may not) and
/// the covariance of `vec(D̂_j)`, through its Σ-GIRL loss `L_j(ω) = T_j(ω)` (docs/method.md §11.2).
#[derive(Debug, Clone)]
pub struct IntentionAgent {
    objective: SigmaObjective,
    ridged: bool,
}

impl IntentionAgent {
    /// The agent with Σ-GIRL loss from `jacobian` and `covariance` (every feature kept). When
    /// `Σ(ω)` is singular at the barycentre or a vertex, the agent uses the ridge
    /// `Σ(ω) + 1e-8·Diag(Σ(ω))` everywhere ([`IntentionAgent::is_ridged`]).
    pub fn new(jacobian: &Mat<f64>, covariance: &JacobianCovariance) -> Result<Self> {
        let q = jacobian.ncols();
        let kept: Vec<usize> = (0..q).collect();
        let objective = SigmaObjective::new(jacobian.as_ref(), covariance, &kept, 0.0)?;
        let mut probes = vec![vec![1.0 / q as f64; q]];
        for r in 0..q {
            let mut e = vec![0.0; q];
            e[r] = 1.0;
            probes.push(e);
        }
        let regular = probes.iter().all(|w| objective.value(w).is_some());
        Ok(if regular {
            Self {
                objective,
                ridged: false,
            }
        } else {
            Self {
                objective: objective.with_ridge(1e-8),
                ridged: true,
            }
        })
    }

    /// The agent from its per-episode gradient samples: `D̂ = mean`, covariance by `estimator`.
    pub fn from_samples(samples: &GradientSamples, estimator: CovarianceEstimator) -> Result<Self> {
        Self::new(&samples.mean(), &samples.covariance(estimator)?)
    }

    /// The agent of demonstrations `data` of `policy`: `D̂` by `estimator` with discount
    /// `gamma`, and the full `dq × dq` covariance of `vec(D̂)` by `covariance` (docs/method.md
    /// §11.1), from one estimator pass; then [`IntentionAgent::new`], so
    /// `L(ω) = T(ω) = (D̂ω)ᵀ Σ(ω)⁻¹ (D̂ω)` with `Σ(ω) = Σ_r Σ_s ω_r ω_s Σ_rs` (§11.2). This is
    /// what `girl cluster --agent DEMOS:POLICY` and `girl.cluster` build for each agent.
    ///
    /// Errors: [`SolveError::Gradient`] for the estimation — dimensions of the policy and the
    /// data, non-finite scores, or too few episodes for the covariance
    /// ([`GradientError::TooFewSamples`]: `N < 2`, for eNAC `N ≤ rank Ψ`); any other variant
    /// comes from [`IntentionAgent::new`] (e.g. a non-finite Jacobian).
    ///
    /// ```
    /// use girl_envs::Lqr;
    /// use girl_gradient::{CovarianceEstimator, Estimator};
    /// use girl_solve::IntentionAgent;
    ///
    /// let lqr = Lqr::paper(2)?;
    /// let policy = lqr.expert_policy(&[0.3, 0.7], 1.0)?;
    /// let data = lqr.simulate(&policy, 200, 1)?;
    /// let agent = IntentionAgent::from_demonstrations(
    ///     Estimator::GpomdpBaseline, &data, &policy, lqr.gamma(), CovarianceEstimator::Sample,
    /// )?;
    /// // T is scale invariant (§11.2): T(cω) = T(ω).
    /// let (a, b) = (agent.loss(&[0.3, 0.7]).unwrap(), agent.loss(&[0.6, 1.4]).unwrap());
    /// assert!((a - b).abs() <= 1e-9 * a.abs());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_demonstrations<P: DifferentiablePolicy + ?Sized>(
        estimator: Estimator,
        data: &Dataset,
        policy: &P,
        gamma: f64,
        covariance: CovarianceEstimator,
    ) -> Result<Self> {
        let (estimate, full) =
            estimate_with_full_covariance(estimator, data, policy, gamma, covariance)?;
        Self::new(&estimate.jacobian, &full)
    }

    /// The agent with GIRL's loss instead: every block `Σ_rs = I`, so `L(ω) = ‖D̂ω‖²` on the
    /// simplex (docs/method.md §11.2) — the "same EM with an identity covariance" baseline.
    pub fn identity(jacobian: &Mat<f64>) -> Result<Self> {
        let (d, q) = (jacobian.nrows(), jacobian.ncols());
        let m = Mat::from_fn(d * q, d * q, |i, j| if i % d == j % d { 1.0 } else { 0.0 });
        let cov = JacobianCovariance::from_matrix(m, d, q, 0, None, Vec::new())
            .map_err(SolveError::Gradient)?;
        Self::new(jacobian, &cov)
    }

    /// Number of reward features `q`.
    pub fn n_features(&self) -> usize {
        self.objective.n_features()
    }

    /// Whether this agent's `Σ(ω)` needed the ridge.
    pub fn is_ridged(&self) -> bool {
        self.ridged
    }

    /// `L(ω)`, or `None` where `Σ(ω)` is not positive definite.
    pub fn loss(&self, w: &[f64]) -> Option<f64> {
        self.objective.value(w)
    }
}

/// `D̂` by `estimator` and the full covariance of `vec(D̂)` by `how`, from one estimator pass;
/// a covariance that is not defined (too few episodes) is [`GradientError::TooFewSamples`].
pub(crate) fn estimate_with_full_covariance<P: DifferentiablePolicy + ?Sized>(
    estimator: Estimator,
    data: &Dataset,
    policy: &P,
    gamma: f64,
    how: CovarianceEstimator,
) -> std::result::Result<(GradientEstimate, JacobianCovariance), GradientError> {
    let r = girl_gradient::estimate_with_options(
        estimator,
        data,
        policy,
        gamma,
        EstimateOptions {
            full_covariance: Some(how),
        },
    )?;
    let full = r.covariance.ok_or(GradientError::TooFewSamples {
        estimator: how,
        n_samples: r.estimate.n_episodes,
    })?;
    Ok((r.estimate, full))
}

/// Why the EM iteration stopped (serialized as its [`name`](Self::name)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
#[non_exhaustive]
pub enum ClusterTermination {
    /// The soft assignments changed by less than `tolerance` (max abs) in one iteration.
    Converged,
    /// `max_iterations` reached.
    IterationLimit,
}

impl ClusterTermination {
    /// `converged` or `iteration-limit`.
    pub fn name(self) -> &'static str {
        match self {
            ClusterTermination::Converged => "converged",
            ClusterTermination::IterationLimit => "iteration-limit",
        }
    }
}

/// One EM restart.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct RestartReport {
    /// The agent whose individual Σ-GIRL weights seeded the first cluster.
    pub first_agent: usize,
    /// The final loss `Σ_j min_k L_j(ω_k)`.
    pub loss: f64,
    /// EM iterations.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: ClusterTermination,
}

/// The clustering's output (the best restart: lowest loss, ties to the first). Serialized, it
/// is the record of `girl cluster --json` (docs/formats.md).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct ClusteringResult {
    /// `argmax_k z_jk` per agent. Clusters are numbered by their lowest-index agent (agent 0's
    /// cluster is 0, the next agent in a new cluster opens 1, ...); clusters with no agent come
    /// last.
    pub labels: Vec<usize>,
    /// Soft assignments `z_jk` (one row of `K` per agent, rows sum to 1).
    pub assignments: Vec<Vec<f64>>,
    /// Per-cluster weights `ω_k ∈ Δ^{q−1}` (`K` rows of `q`).
    pub weights: Vec<Vec<f64>>,
    /// `Σ_j min_k L_j(ω_k)`.
    pub loss: f64,
    /// EM iterations of the best restart.
    pub iterations: usize,
    /// How the best restart stopped.
    pub termination: ClusterTermination,
    /// Every restart, in order.
    pub restarts: Vec<RestartReport>,
    /// Notes: agents with a ridge, empty clusters.
    pub warnings: Vec<String>,
}

/// EM for multiple intentions (docs/method.md §11.4), as in Ramponi et al. (2020):
///
/// - E-step: `z_jk = exp(−L_j(ω_k)/λ) / Σ_l exp(−L_j(ω_l)/λ)` (temperature `λ`; the authors'
///   code multiplies by its `lamb`, i.e. `lamb = 1/λ`);
/// - M-step: `ω_k = argmin_{ω ∈ Δ} Σ_j z_jk L_j(ω)` by the projected-gradient method of Σ-GIRL
///   from two starts (the previous `ω_k` and the `z`-weighted mean of the agents' individual
///   Σ-GIRL weights), agents with `z_jk < 1e-12` skipped;
/// - stop when `max |Δz| < tolerance` or after `max_iterations`.
///
/// Restarts are deterministic (no random numbers): restart `ρ` seeds cluster 0 with the
/// individual Σ-GIRL weights of agent `(seed + ρ) mod M`, then each further cluster with those
/// of the agent worst explained so far (largest `min_k L_j(ω_k)`, ties to the lowest index); a
/// restart whose seeding repeats an earlier one is skipped (it would repeat its EM path).
#[derive(Debug, Clone, PartialEq)]
pub struct IntentionClustering {
    clusters: usize,
    temperature: f64,
    tolerance: f64,
    max_iterations: usize,
    restarts: usize,
    seed: u64,
    spg: SpgOptions,
}

impl IntentionClustering {
    /// `K = clusters`; defaults `λ = 1`, tolerance `1e-7`, 100 iterations, 5 restarts, seed 0.
    pub fn new(clusters: usize) -> Self {
        Self {
            clusters,
            temperature: 1.0,
            tolerance: 1e-7,
            max_iterations: 100,
            restarts: 5,
            seed: 0,
            spg: SpgOptions {
                max_iterations: 500,
                gradient_tolerance: 1e-8,
                objective_tolerance: 1e-12,
            },
        }
    }

    /// Temperature `λ > 0` of the soft assignments.
    pub fn temperature(mut self, temperature: f64) -> Self {
        self.temperature = temperature;
        self
    }

    /// Convergence tolerance on `max |Δz|`.
    pub fn tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }

    /// EM iteration cap.
    pub fn max_iterations(mut self, n: usize) -> Self {
        self.max_iterations = n;
        self
    }

    /// Number of deterministic restarts (at most the number of agents are distinct).
    pub fn restarts(mut self, n: usize) -> Self {
        self.restarts = n;
        self
    }

    /// Rotates which agents seed the restarts.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    fn check(&self, agents: &[IntentionAgent]) -> Result<usize> {
        let bad = |name, reason: String| {
            Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(name, reason),
            ))
        };
        if agents.is_empty() {
            return bad("agents", "at least one agent is needed".into());
        }
        if self.clusters == 0 || self.clusters > agents.len() {
            return bad(
                "clusters",
                format!(
                    "must be between 1 and the number of agents {}",
                    agents.len()
                ),
            );
        }
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return bad(
                "temperature",
                format!("must be > 0, got {}", self.temperature),
            );
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return bad("tolerance", format!("must be >= 0, got {}", self.tolerance));
        }
        if self.max_iterations == 0 || self.restarts == 0 {
            return bad(
                "max_iterations",
                "max_iterations and restarts must be at least 1".into(),
            );
        }
        let q = agents[0].n_features();
        for (j, a) in agents.iter().enumerate() {
            if a.n_features() != q {
                return Err(SolveError::FeatureCountMismatch {
                    what: if j == 0 { "agent 0" } else { "an agent" },
                    expected: q,
                    found: a.n_features(),
                });
            }
        }
        Ok(q)
    }

    /// Minimizes `Σ_j c_j L_j(ω)` over the simplex from `starts`; the best end point.
    fn minimize(
        &self,
        agents: &[IntentionAgent],
        coef: &[f64],
        starts: &[Vec<f64>],
        scratch: &mut Scratch,
    ) -> Option<(Vec<f64>, f64)> {
        let q = agents[0].n_features();
        let mut g = vec![0.0; q];
        let mut best: Option<(Vec<f64>, f64)> = None;
        for s in starts {
            let run = spg(
                |w, grad| {
                    grad.iter_mut().for_each(|v| *v = 0.0);
                    let mut f = 0.0;
                    for (a, &c) in agents.iter().zip(coef) {
                        if c < 1e-12 {
                            continue;
                        }
                        f += c * a.objective.eval(w, Some(&mut g), scratch)?;
                        for (x, y) in grad.iter_mut().zip(&g) {
                            *x += c * y;
                        }
                    }
                    Some(f)
                },
                s,
                &self.spg,
            );
            if let Some(run) = run
                && best.as_ref().is_none_or(|b| run.f < b.1)
            {
                best = Some((run.w, run.f));
            }
        }
        best
    }

    /// Each agent's own Σ-GIRL weights (from the barycentre: they only seed the restarts and
    /// the first M-step).
    fn individual_weights(
        &self,
        agents: &[IntentionAgent],
        scratch: &mut Scratch,
    ) -> Result<Vec<Vec<f64>>> {
        let q = agents[0].n_features();
        let starts = vec![vec![1.0 / q as f64; q]];
        let m = agents.len();
        (0..m)
            .map(|j| {
                let mut coef = vec![0.0; m];
                coef[j] = 1.0;
                self.minimize(agents, &coef, &starts, scratch)
                    .map(|(w, _)| w)
                    .ok_or_else(|| {
                        SolveError::Decomposition(format!(
                            "agent {j}: Σ(ω) is not positive definite at any start"
                        ))
                    })
            })
            .collect()
    }

    /// Runs the EM clustering on `agents` (docs/method.md §11.4).
    ///
    /// Errors: no agent, `K = 0` or `K > M`, a non-positive temperature, agents with different
    /// `q` ([`SolveError::FeatureCountMismatch`]), an agent whose `Σ(ω)` is singular everywhere
    /// ([`SolveError::Decomposition`]).
    pub fn fit(&self, agents: &[IntentionAgent]) -> Result<ClusteringResult> {
        let q = self.check(agents)?;
        let (m, kk) = (agents.len(), self.clusters);
        let mut scratch = Scratch::default();
        let individual = self.individual_weights(agents, &mut scratch)?;
        let loss_of = |w: &[f64], a: &IntentionAgent| a.loss(w).unwrap_or(f64::INFINITY);
        let mut warnings: Vec<String> = agents
            .iter()
            .enumerate()
            .filter(|(_, a)| a.is_ridged())
            .map(|(j, _)| format!("agent {j}: Σ(ω) singular, ridge 1e-8 added"))
            .collect();

        let mut reports = Vec::new();
        let mut best: Option<EmState> = None;
        let restarts = self.restarts.min(m);
        let mut seeded: Vec<Vec<Vec<f64>>> = Vec::new();
        for rho in 0..restarts {
            let first = ((self.seed % m as u64) as usize + rho) % m;
            // Farthest-point seeding in loss.
            let mut omega = vec![individual[first].clone()];
            while omega.len() < kk {
                let mut worst = (0, f64::NEG_INFINITY);
                for (j, a) in agents.iter().enumerate() {
                    let l = omega
                        .iter()
                        .map(|w| loss_of(w, a))
                        .fold(f64::INFINITY, f64::min);
                    if l > worst.1 {
                        worst = (j, l);
                    }
                }
                omega.push(individual[worst.0].clone());
            }
            if seeded.contains(&omega) {
                continue; // the same seeding as an earlier restart: the same EM path
            }
            seeded.push(omega.clone());
            let mut z = vec![vec![0.0; kk]; m];
            let mut termination = ClusterTermination::IterationLimit;
            let mut iterations = 0;
            for it in 0..self.max_iterations {
                iterations = it + 1;
                // E-step.
                let mut change = 0.0f64;
                for (j, a) in agents.iter().enumerate() {
                    let l: Vec<f64> = omega.iter().map(|w| loss_of(w, a)).collect();
                    let lmin = l.iter().copied().fold(f64::INFINITY, f64::min);
                    let e: Vec<f64> = l
                        .iter()
                        .map(|&v| (-(v - lmin) / self.temperature).exp())
                        .collect();
                    let s: f64 = e.iter().sum();
                    for k in 0..kk {
                        let v = if s > 0.0 && s.is_finite() {
                            e[k] / s
                        } else {
                            1.0 / kk as f64
                        };
                        change = change.max((v - z[j][k]).abs());
                        z[j][k] = v;
                    }
                }
                if it > 0 && change < self.tolerance {
                    termination = ClusterTermination::Converged;
                    break;
                }
                // M-step.
                for k in 0..kk {
                    let coef: Vec<f64> = z.iter().map(|row| row[k]).collect();
                    let total: f64 = coef.iter().sum();
                    if total < 1e-12 {
                        continue;
                    }
                    let mut mean = vec![0.0; q];
                    for (j, c) in coef.iter().enumerate() {
                        for r in 0..q {
                            mean[r] += c * individual[j][r] / total;
                        }
                    }
                    // The z-weighted mean of individual weights only in the first M-step; later
                    // the previous ω_k is a warm start.
                    let starts = if it == 0 {
                        vec![omega[k].clone(), mean]
                    } else {
                        vec![omega[k].clone()]
                    };
                    if let Some((w, _)) = self.minimize(agents, &coef, &starts, &mut scratch) {
                        omega[k] = w;
                    }
                }
            }
            let loss: f64 = agents
                .iter()
                .map(|a| {
                    omega
                        .iter()
                        .map(|w| loss_of(w, a))
                        .fold(f64::INFINITY, f64::min)
                })
                .sum();
            reports.push(RestartReport {
                first_agent: first,
                loss,
                iterations,
                termination,
            });
            if best.as_ref().is_none_or(|b| loss < b.0) {
                best = Some((loss, z, omega, iterations, termination));
            }
        }
        let (loss, z, omega, iterations, termination) = best.expect("at least one restart");

        // Canonical cluster order: by lowest-index agent.
        let raw_labels: Vec<usize> = z
            .iter()
            .map(|row| (0..kk).fold(0, |b, k| if row[k] > row[b] { k } else { b }))
            .collect();
        let mut order: Vec<usize> = Vec::with_capacity(kk);
        for &l in &raw_labels {
            if !order.contains(&l) {
                order.push(l);
            }
        }
        for k in 0..kk {
            if !order.contains(&k) {
                warnings.push(format!("cluster {} has no agent", order.len()));
                order.push(k);
            }
        }
        let rank = |k: usize| {
            order
                .iter()
                .position(|&o| o == k)
                .expect("every cluster ordered")
        };
        Ok(ClusteringResult {
            labels: raw_labels.iter().map(|&l| rank(l)).collect(),
            assignments: z
                .iter()
                .map(|row| order.iter().map(|&k| row[k]).collect())
                .collect(),
            weights: order.iter().map(|&k| omega[k].clone()).collect(),
            loss,
            iterations,
            termination,
            restarts: reports,
            warnings,
        })
    }
}

/// The final state of one restart: loss, assignments, weights, iterations, termination.
type EmState = (f64, Vec<Vec<f64>>, Vec<Vec<f64>>, usize, ClusterTermination);

/// One row of [`select_clusters`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterCount {
    /// `K`.
    pub clusters: usize,
    /// The clustering with `K` clusters.
    pub result: ClusteringResult,
    /// `IC(K) = loss(K) + K (q − 1) ln(Σ_j d_j)`.
    pub criterion: f64,
}

/// Chooses `K` by an information criterion of our own (not in the paper; docs/method.md §11.4):
/// `IC(K) = Σ_j min_k L_j(ω_k) + K (q − 1) ln n`, `n = Σ_j d_j` the number of gradient
/// components (each loss is a χ² statistic, i.e. −2 log-likelihood up to terms that do not depend
/// on the clustering; `K(q−1)` free weights; the BIC penalty). Fits `K = 1..=k_max` (capped at
/// the number of agents) with `base`'s options; returns every row and the index of the minimal
/// criterion (ties to the smaller `K`).
pub fn select_clusters(
    agents: &[IntentionAgent],
    k_max: usize,
    base: &IntentionClustering,
) -> Result<(Vec<ClusterCount>, usize)> {
    if k_max == 0 {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::without_value("k_max", "must be at least 1"),
        ));
    }
    let n: usize = agents.iter().map(|a| a.objective.n_params()).sum();
    let q = agents.first().map_or(1, |a| a.n_features());
    let mut rows = Vec::new();
    for k in 1..=k_max.min(agents.len().max(1)) {
        let mut c = base.clone();
        c.clusters = k;
        let result = c.fit(agents)?;
        let criterion = result.loss + (k * (q - 1)) as f64 * (n.max(1) as f64).ln();
        rows.push(ClusterCount {
            clusters: k,
            result,
            criterion,
        });
    }
    let best = (0..rows.len()).fold(0, |b, i| {
        if rows[i].criterion < rows[b].criterion {
            i
        } else {
            b
        }
    });
    Ok((rows, best))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Synthetic agents: for intention `c` a random `D` with `D ω_c = 0`, per-episode samples
    /// `D + noise` (independent N(0, noise²) entries).
    fn planted(
        intentions: &[[f64; 3]],
        per_intention: usize,
        d: usize,
        n: usize,
        noise: f64,
        seed: u64,
    ) -> (Vec<IntentionAgent>, Vec<usize>) {
        let mut rng = girl_mdp::rng::ChaCha8Rng::seed_from_u64(seed);
        let mut agents = Vec::new();
        let mut truth = Vec::new();
        let q = 3;
        for _ in 0..per_intention {
            for (c, w) in intentions.iter().enumerate() {
                let mut dm = Mat::from_fn(d, q, |_, _| rng.random_range(-1.0..1.0));
                let ww: f64 = w.iter().map(|x| x * x).sum();
                for p in 0..d {
                    let dw: f64 = (0..q).map(|r| dm[(p, r)] * w[r]).sum();
                    for r in 0..q {
                        dm[(p, r)] -= dw * w[r] / ww;
                    }
                }
                let mut v = Vec::with_capacity(n * d * q);
                for _ in 0..n {
                    for p in 0..d {
                        for r in 0..q {
                            // Sum of 12 uniforms − 6: approximately standard normal.
                            let e: f64 =
                                (0..12).map(|_| rng.random_range(0.0..1.0)).sum::<f64>() - 6.0;
                            v.push(dm[(p, r)] + noise * e);
                        }
                    }
                }
                let s = GradientSamples::from_ndq(n, d, q, v).unwrap();
                agents.push(IntentionAgent::from_samples(&s, CovarianceEstimator::Sample).unwrap());
                truth.push(c);
            }
        }
        (agents, truth)
    }

    fn same_partition(a: &[usize], b: &[usize]) -> bool {
        (0..a.len()).all(|i| (0..a.len()).all(|j| (a[i] == a[j]) == (b[i] == b[j])))
    }

    #[test]
    fn recovers_a_planted_partition_and_its_weights() {
        let intentions = [[0.7, 0.2, 0.1], [0.1, 0.1, 0.8], [0.2, 0.6, 0.2]];
        let (agents, truth) = planted(&intentions, 4, 6, 200, 0.5, 1);
        let result = IntentionClustering::new(3).fit(&agents).unwrap();
        assert!(
            same_partition(&result.labels, &truth),
            "{:?} vs {truth:?}",
            result.labels
        );
        // Clusters are numbered by first agent: agents 0, 1, 2 have intentions 0, 1, 2.
        assert_eq!(&result.labels[..3], &[0, 1, 2]);
        for (k, w) in intentions.iter().enumerate() {
            for r in 0..3 {
                assert!(
                    (result.weights[k][r] - w[r]).abs() < 0.05,
                    "cluster {k}: {:?} vs {w:?}",
                    result.weights[k]
                );
            }
        }
        for row in &result.assignments {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        assert_eq!(result.termination, ClusterTermination::Converged);
        assert!(!result.restarts.is_empty() && result.restarts.len() <= 5);

        // The information criterion picks K = 3.
        let (rows, best) = select_clusters(&agents, 5, &IntentionClustering::new(1)).unwrap();
        assert_eq!(
            rows[best].clusters,
            3,
            "{:?}",
            rows.iter().map(|r| r.criterion).collect::<Vec<_>>()
        );
    }

    #[test]
    fn one_cluster_equals_the_pooled_sigma_girl_minimum() {
        let intentions = [[0.3, 0.3, 0.4]];
        let (agents, _) = planted(&intentions, 3, 5, 100, 0.3, 2);
        let result = IntentionClustering::new(1).fit(&agents).unwrap();
        let pooled = |w: &[f64]| agents.iter().map(|a| a.loss(w).unwrap()).sum::<f64>();
        assert!((result.loss - pooled(&result.weights[0])).abs() < 1e-9 * result.loss);
        // No grid point of the simplex does better.
        let steps = 40;
        for i in 0..=steps {
            for j in 0..=steps - i {
                let w = [i as f64, j as f64, (steps - i - j) as f64].map(|v| v / steps as f64);
                assert!(pooled(&w) >= result.loss - 1e-9 * result.loss);
            }
        }
    }

    #[test]
    fn bad_parameters_are_errors() {
        let (agents, _) = planted(&[[0.5, 0.25, 0.25]], 2, 4, 50, 0.3, 3);
        assert!(IntentionClustering::new(0).fit(&agents).is_err());
        assert!(IntentionClustering::new(3).fit(&agents).is_err());
        assert!(
            IntentionClustering::new(1)
                .temperature(0.0)
                .fit(&agents)
                .is_err()
        );
        assert!(IntentionClustering::new(1).fit(&[]).is_err());
    }
}
