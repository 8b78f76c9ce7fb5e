//! Fig. 4 of the paper: mountain car, PGIRL against SCIRL, CSI, relative-entropy IRL and a
//! classifier (docs/method.md §7.5 and §8).
//!
//! For each repetition `j` (seed `cell_seed(seed, [j])`, independent ChaCha8 streams per data
//! source) the repetition's data are drawn once and shared by every budget and method:
//!
//! | stream | data |
//! |---|---|
//! | 0 | the expert stream: episodes of the `ε = 0.1` expert from `p ~ U[−1.2, −0.9]`, `v ~ U[−0.07, 0]`, ≤ 300 steps; a budget of `n` transitions is its first `n` transitions, the last episode cut and non-terminal |
//! | 1 | LSPI samples: 1000 episodes × 10 steps of uniformly random actions from the valley `p ~ U[−1.2, 0.5]`, `v ~ U[−0.07, 0.07]` |
//! | 2 | the 1000 evaluation starts (valley) |
//! | 3 | relative-entropy IRL's sampling policy: 1000 random trajectories of 300 steps from the valley |
//! | 4, 5 | the expert's and the random policy's actions in the reference evaluations |
//!
//! Each cell `(budget n, repetition j)` then runs, on the first `n` expert transitions:
//! - **PGIRL** (GPOMDP with baseline; plain GPOMDP, flagged, when the budget holds fewer than 2
//!   episodes) on the Gibbs policy fitted by penalized MLE (`λ = 1e-2`), with the 49 RBF reward
//!   features and the Jacobian-only pre-processing of §4 step 2b, once with the paper's
//!   sparsest null-space member and once with `MaxExpertValue` (§8 Decision; its GIRL fallback
//!   flagged);
//! - **SCIRL**, **CSI**, **relative-entropy IRL** (`girl_solve::baselines`, §8 parameters) and
//!   the **classifier** (behavioural cloning, evaluated directly; CSI reuses its fit).
//!
//! Every recovered reward is solved by the same LSPI (`γ = 0.9`, Q-features: the 49 RBFs and a
//! constant per action, 150) on the repetition's LSPI samples, and every policy is evaluated
//! greedily from the repetition's 1000 starts: steps = actions until termination, capped at
//! 300, a failure counting 300. Reference lines per repetition: the demonstration expert
//! (random actions included), a uniformly random policy, and LSPI on the true reward (1 at the
//! absorbing goal, 0 elsewhere).
//!
//! Reported per method and budget: the mean over repetitions of the per-repetition mean steps,
//! its standard error across repetitions, and the success rate (mean ± standard error across
//! repetitions).
//!
//! A grid cell ([`Fig4`], the [`Protocol`]) is one repetition: its data, its reference lines and
//! every budget (the budgets in parallel with rayon, collected in budget order), so Fig. 4 shards
//! and merges like the LQR experiments; nothing depends on scheduling.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use girl_envs::mountain_car::{
    MAX_EPISODE_STEPS, MOUNTAIN_CAR_GAMMA, N_ACTIONS, dynamics, is_goal,
};
use girl_envs::{
    Demonstrations, MountainCar, MountainCarExpert, RbfFeatures, StartDistribution,
    UniformRandomPolicy,
};
use girl_gradient::{Estimator, jacobian};
use girl_mdp::ActionSampler;
use girl_mdp::rng::stream;
use girl_policy::{GibbsMle, GibbsPolicy};
use girl_solve::{
    Branch, Csi, GreedyPolicy, LargeMarginClassifier, LinearStateActionReward, LinearStateReward,
    Lspi, LspiProblem, NullSpaceSelection, Pgirl, RelativeEntropyIrl, Reward, Scirl, Transitions,
    discounted_feature_counts, expert_feature_expectations,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::protocol::{Outputs, Protocol};
use crate::vocabulary::cell_seed;
use crate::{ExperimentError, Progress, Result};

/// The paper's budgets of expert transitions (docs/method.md §7.5).
pub const FIG4_BUDGETS: [usize; 6] = [10, 30, 100, 300, 1000, 3000];

/// Every setting of the experiment with docs/method.md §8's value as default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig4Parameters {
    /// Discount `γ` (0.9).
    pub gamma: f64,
    /// The expert's random-action probability (0.1).
    pub expert_epsilon: f64,
    /// Longest demonstration episode (300).
    pub max_episode_steps: usize,
    /// LSPI sample episodes (1000).
    pub lspi_episodes: usize,
    /// Steps per LSPI sample episode (10).
    pub lspi_episode_steps: usize,
    /// Evaluation starts per repetition (1000).
    pub evaluation_starts: usize,
    /// Evaluation cap in steps; a failure counts this many (300).
    pub evaluation_cap: usize,
    /// Relative-entropy IRL sampling trajectories (1000).
    pub reirl_trajectories: usize,
    /// Steps per sampling trajectory (300).
    pub reirl_trajectory_steps: usize,
}

impl Default for Fig4Parameters {
    fn default() -> Self {
        Self {
            gamma: MOUNTAIN_CAR_GAMMA,
            expert_epsilon: 0.1,
            max_episode_steps: MAX_EPISODE_STEPS,
            lspi_episodes: 1000,
            lspi_episode_steps: 10,
            evaluation_starts: 1000,
            evaluation_cap: 300,
            reirl_trajectories: 1000,
            reirl_trajectory_steps: 300,
        }
    }
}

/// The grid of Fig. 4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig4Grid {
    /// Budgets of expert transitions, increasing.
    pub budgets: Vec<usize>,
    /// Independent repetitions.
    pub repetitions: usize,
    /// Master seed.
    pub seed: u64,
    /// The experiment's parameters.
    pub parameters: Fig4Parameters,
}

impl Fig4Grid {
    /// The paper's grid: budgets {10, 30, 100, 300, 1000, 3000}, 20 repetitions, §8 parameters.
    pub fn full(seed: u64) -> Self {
        Self {
            budgets: FIG4_BUDGETS.to_vec(),
            repetitions: 20,
            seed,
            parameters: Fig4Parameters::default(),
        }
    }

    /// The CI grid: budgets {30, 300}, 2 repetitions, 200 LSPI episodes, 200 evaluation starts,
    /// 200 sampling trajectories (a few seconds).
    pub fn quick(seed: u64) -> Self {
        Self {
            budgets: vec![30, 300],
            repetitions: 2,
            seed,
            parameters: Fig4Parameters {
                lspi_episodes: 200,
                evaluation_starts: 200,
                reirl_trajectories: 200,
                ..Fig4Parameters::default()
            },
        }
    }

    /// Checks the grid: increasing positive budgets, at least one repetition, a discount in
    /// `(0, 1)`, an expert ε in `[0, 1]` and positive sizes.
    pub fn validate(&self) -> Result<()> {
        let s = &self.parameters;
        if self.budgets.is_empty() || self.budgets.contains(&0) || self.repetitions == 0 {
            return Err(ExperimentError::Config(
                "fig4 needs at least one positive budget and one repetition".into(),
            ));
        }
        if self.budgets.windows(2).any(|w| w[0] >= w[1]) {
            return Err(ExperimentError::Config(
                "fig4 budgets must be strictly increasing".into(),
            ));
        }
        let valid = girl_mdp::Discount::new(s.gamma)
            .and_then(|g| g.below_one("LSPI"))
            .is_ok()
            && (0.0..=1.0).contains(&s.expert_epsilon);
        if !valid
            || [
                s.max_episode_steps,
                s.lspi_episodes,
                s.lspi_episode_steps,
                s.evaluation_starts,
                s.evaluation_cap,
                s.reirl_trajectories,
                s.reirl_trajectory_steps,
            ]
            .contains(&0)
        {
            return Err(ExperimentError::Config(format!(
                "invalid fig4 parameters: {s:?}"
            )));
        }
        Ok(())
    }
}

/// The IRL methods of Fig. 4, in plotting order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fig4Method {
    /// PGIRL (GB) with the paper's sparsest null-space member (§4 step 5).
    PgirlSparsest,
    /// PGIRL (GB) with the `MaxExpertValue` selection (§8 Decision).
    PgirlMaxExpertValue,
    /// SCIRL (Klein et al. 2012).
    Scirl,
    /// CSI (Klein et al. 2013).
    Csi,
    /// Relative-entropy IRL (Boularias et al. 2011).
    #[serde(rename = "reirl")]
    RelativeEntropyIrl,
    /// The large-margin classifier (behavioural cloning).
    Classifier,
}

impl Fig4Method {
    /// All methods in plotting order.
    pub const ALL: [Fig4Method; 6] = [
        Fig4Method::PgirlSparsest,
        Fig4Method::PgirlMaxExpertValue,
        Fig4Method::Scirl,
        Fig4Method::Csi,
        Fig4Method::RelativeEntropyIrl,
        Fig4Method::Classifier,
    ];

    /// Stable machine name (CSV).
    pub fn name(self) -> &'static str {
        match self {
            Fig4Method::PgirlSparsest => "pgirl-sparsest",
            Fig4Method::PgirlMaxExpertValue => "pgirl-max-expert-value",
            Fig4Method::Scirl => "scirl",
            Fig4Method::Csi => "csi",
            Fig4Method::RelativeEntropyIrl => "reirl",
            Fig4Method::Classifier => "classifier",
        }
    }

    /// Human-readable label (plots, report).
    pub fn label(self) -> &'static str {
        match self {
            Fig4Method::PgirlSparsest => "PGIRL (GB, sparsest)",
            Fig4Method::PgirlMaxExpertValue => "PGIRL (GB, max expert value)",
            Fig4Method::Scirl => "SCIRL",
            Fig4Method::Csi => "CSI",
            Fig4Method::RelativeEntropyIrl => "RE-IRL",
            Fig4Method::Classifier => "Classifier",
        }
    }

    fn is_pgirl(self) -> bool {
        matches!(
            self,
            Fig4Method::PgirlSparsest | Fig4Method::PgirlMaxExpertValue
        )
    }
}

/// Steps to goal of one policy from the evaluation starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Mean steps (failures count the cap).
    pub mean_steps: f64,
    /// Standard error of the steps over the starts (`sd_{ddof=1}/√starts`).
    pub se_steps: f64,
    /// Fraction of starts that reached the goal within the cap.
    pub success_rate: f64,
}

/// One method at one budget of one repetition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodOutcome {
    /// The method.
    pub method: Fig4Method,
    /// The greedy policy's evaluation.
    pub evaluation: Evaluation,
    /// LSPI iterations (none for the classifier).
    pub lspi_iterations: Option<usize>,
    /// LSPI hit its 120-iteration cap.
    pub lspi_hit_cap: bool,
    /// PGIRL ran plain GPOMDP because the budget holds fewer than 2 episodes (§8).
    pub gpomdp_fallback: bool,
    /// `MaxExpertValue`'s LP was infeasible and GIRL's `min ‖Dω‖²` was used (§8).
    pub lp_fallback: bool,
    /// PGIRL's selected vector had both signs and was clipped (§4 step 6).
    pub projected: bool,
    /// PGIRL only: where the recovered reward puts its weight (the largest `|ω_c|`).
    #[serde(default)]
    pub weight_mass: Option<WeightMass>,
    /// The recovered reward weights (length 49 for state rewards, 150 for CSI, θ̄ for the
    /// classifier).
    pub reward_weights: Vec<f64>,
    /// Wall-clock seconds for this method at this budget (IRL + LSPI + evaluation); a
    /// measurement, not part of the reproducible results, so it is not written to shard files
    /// or `cells.jsonl` (read back as 0).
    #[serde(skip)]
    pub seconds: f64,
}

/// The RBF feature carrying the most weight of a recovered state reward, and how much the
/// demonstrations visit it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WeightMass {
    /// Feature index `c = 7·i_p + i_v` (docs/method.md §8.5).
    pub feature: usize,
    /// Its centre `(p, v)`.
    pub centre: (f64, f64),
    /// `|ω_c| / Σ|ω|`.
    pub share: f64,
    /// Its visitation `Σ_t φ_c(s_t)` over the budget's expert transitions.
    pub visitation: f64,
    /// The largest visitation of any feature over the same transitions, for scale.
    pub max_visitation: f64,
}

impl WeightMass {
    fn of(weights: &[f64], dataset: &girl_mdp::Dataset) -> Option<WeightMass> {
        let total: f64 = weights.iter().map(|w| w.abs()).sum();
        let (feature, w) = weights
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
        if !(total > 0.0) {
            return None;
        }
        let q = dataset.feature_dim();
        let mut visits = vec![0.0; q];
        for row in dataset.features().chunks_exact(q) {
            for (v, f) in visits.iter_mut().zip(row) {
                *v += f;
            }
        }
        let grid = |lo: f64, hi: f64, i: usize| lo + (hi - lo) * i as f64 / 6.0;
        Some(WeightMass {
            feature,
            centre: (grid(-1.2, 0.6, feature / 7), grid(-0.07, 0.07, feature % 7)),
            share: w.abs() / total,
            visitation: visits.get(feature).copied().unwrap_or(0.0),
            max_visitation: visits.iter().copied().fold(0.0, f64::max),
        })
    }
}

/// One budget of one repetition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig4Cell {
    /// Expert transitions.
    pub budget: usize,
    /// Repetition index.
    pub repetition: usize,
    /// Episodes in the budget (the last one possibly cut).
    pub episodes: usize,
    /// Whether the Gibbs MLE met its gradient tolerance.
    pub mle_converged: bool,
    /// One outcome per method, in [`Fig4Method::ALL`] order.
    pub methods: Vec<MethodOutcome>,
}

/// The reference lines of one repetition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig4Reference {
    /// Repetition index.
    pub repetition: usize,
    /// The demonstration expert (random actions included).
    pub expert: Evaluation,
    /// The uniformly random policy.
    pub random: Evaluation,
    /// LSPI on the true reward (1 at the absorbing goal).
    pub true_reward: Evaluation,
    /// LSPI iterations on the true reward.
    pub true_reward_lspi_iterations: usize,
}

/// Mean ± standard error across repetitions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanSe {
    /// Mean.
    pub mean: f64,
    /// Standard error `sd_{ddof=1}/√n` (0 for one value).
    pub se: f64,
}

fn mean_se(values: &[f64]) -> MeanSe {
    crate::stats::summarize(values).map_or(
        MeanSe {
            mean: f64::NAN,
            se: 0.0,
        },
        |s| MeanSe {
            mean: s.mean,
            se: s.se,
        },
    )
}

/// One line of the summary: a method (or reference) at a budget, over repetitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig4Row {
    /// Method name ([`Fig4Method::name`]) or `expert` / `random` / `lspi-true-reward`.
    pub method: String,
    /// Budget (`None` for the reference lines).
    pub budget: Option<usize>,
    /// Repetitions.
    pub repetitions: usize,
    /// Steps to goal.
    pub steps: MeanSe,
    /// Success rate.
    pub success: MeanSe,
    /// Repetitions with the GPOMDP fallback (PGIRL).
    pub gpomdp_fallbacks: usize,
    /// Repetitions with the LP fallback (PGIRL max expert value).
    pub lp_fallbacks: usize,
    /// Repetitions where LSPI hit its cap.
    pub lspi_caps: usize,
    /// Mean wall-clock seconds per cell.
    pub mean_seconds: f64,
}

/// Everything Fig. 4 computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig4Results {
    /// The grid that ran.
    pub grid: Fig4Grid,
    /// The (budget, repetition) results in order: budget-major, then repetition.
    pub cells: Vec<Fig4Cell>,
    /// Reference lines, one per repetition.
    pub references: Vec<Fig4Reference>,
    /// The summary rows: every method at every budget, then the references.
    pub summary: Vec<Fig4Row>,
}

/// Fig. 4 as a [`Protocol`]: one cell per repetition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fig4;

/// A Fig. 4 cell: the repetition index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fig4Key {
    /// Repetition index.
    pub repetition: usize,
}

/// The output of one Fig. 4 cell: a repetition's reference lines and every budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig4Repetition {
    /// The reference lines.
    pub reference: Fig4Reference,
    /// One result per budget, in [`Fig4Grid::budgets`] order.
    pub budgets: Vec<Fig4Cell>,
}

impl Protocol for Fig4 {
    const NAME: &'static str = "fig4";
    type Config = Fig4Grid;
    type Key = Fig4Key;
    type Cell = Fig4Repetition;

    fn config(seed: u64, quick: bool) -> Fig4Grid {
        if quick {
            Fig4Grid::quick(seed)
        } else {
            Fig4Grid::full(seed)
        }
    }

    fn validate(grid: &Fig4Grid) -> Result<()> {
        grid.validate()
    }

    fn cells(grid: &Fig4Grid) -> Vec<Fig4Key> {
        (0..grid.repetitions)
            .map(|repetition| Fig4Key { repetition })
            .collect()
    }

    /// The repetition's seed comes from the grid's own seed ([`Fig4Grid::seed`], the master
    /// seed when built by [`Protocol::config`]).
    fn run_cell(grid: &Fig4Grid, _master: u64, key: &Fig4Key) -> Result<Fig4Repetition> {
        run_repetition(grid, key.repetition)
    }

    fn write_outputs(
        grid: &Fig4Grid,
        cells: &[(&Fig4Key, &Fig4Repetition)],
        out: &Path,
    ) -> Result<Outputs> {
        let repetitions: Vec<&Fig4Repetition> = cells.iter().map(|(_, c)| *c).collect();
        let results = results(grid, &repetitions)?;
        Ok(Outputs {
            files: write_outputs(&results, out)?,
            section: report_section(&results),
        })
    }

    fn strip_timings(cell: &mut Fig4Repetition) {
        for b in &mut cell.budgets {
            for m in &mut b.methods {
                m.seconds = 0.0;
            }
        }
    }
}

/// The data of one repetition shared by all of its cells.
struct RepetitionData {
    expert_stream: Demonstrations,
    lspi: LspiProblem<RbfFeatures>,
    starts: Vec<(f64, f64)>,
    reirl_counts: Vec<f64>,
}

/// Evaluates the deterministic or stochastic `policy` from `starts`.
fn evaluate(
    starts: &[(f64, f64)],
    cap: usize,
    mut policy: impl FnMut([f64; 2]) -> usize,
) -> Evaluation {
    let mut steps = Vec::with_capacity(starts.len());
    let mut successes = 0usize;
    for &(p0, v0) in starts {
        let mut s = [p0, v0];
        let mut taken = cap;
        let mut reached = false;
        for t in 0..cap {
            let a = policy(s);
            let (p, v, done) = dynamics(s[0], s[1], a);
            s = [p, v];
            if done {
                taken = t + 1;
                reached = true;
                break;
            }
        }
        successes += usize::from(reached);
        steps.push(taken as f64);
    }
    let ms = mean_se(&steps);
    Evaluation {
        mean_steps: ms.mean,
        se_steps: ms.se,
        success_rate: successes as f64 / starts.len() as f64,
    }
}

fn evaluate_greedy(
    starts: &[(f64, f64)],
    cap: usize,
    pi: &GreedyPolicy<RbfFeatures>,
) -> Evaluation {
    let mut psi = vec![0.0; girl_policy::StateBasis::dim(pi.basis())];
    evaluate(starts, cap, |s| pi.action_with(&s, &mut psi))
}

fn sampler_policy<'a, P: ActionSampler>(
    policy: &'a P,
    rng: &'a mut girl_mdp::rng::ChaCha8Rng,
) -> impl FnMut([f64; 2]) -> usize + 'a {
    let mut a = [0.0];
    move |s| {
        policy.sample_action(&s, rng, &mut a);
        a[0] as usize
    }
}

fn q_basis() -> RbfFeatures {
    RbfFeatures::paper().with_constant()
}

fn repetition_data(grid: &Fig4Grid, rep: usize) -> Result<(RepetitionData, Fig4Reference)> {
    let s = &grid.parameters;
    let seed = cell_seed(grid.seed, &[rep as u64]);
    let demo_car = MountainCar::paper();
    let valley = MountainCar::paper().with_start(StartDistribution::VALLEY);
    let expert = MountainCarExpert::new(s.expert_epsilon)?;
    let max_budget = *grid
        .budgets
        .last()
        .ok_or_else(|| ExperimentError::Config("fig4: no budgets".into()))?;
    let expert_stream = demo_car.expert_demonstrations(
        &expert,
        max_budget,
        s.max_episode_steps,
        &mut stream(seed, 0),
    )?;
    let lspi_data = valley.rollouts(
        &UniformRandomPolicy,
        s.lspi_episodes,
        s.lspi_episode_steps,
        &mut stream(seed, 1),
    )?;
    let samples = Transitions::from_episodes(&lspi_data.dataset, &lspi_data.final_states)?;
    let lspi = Lspi::new(s.gamma).prepare(&samples, &q_basis(), N_ACTIONS)?;
    let mut rng = stream(seed, 2);
    let starts: Vec<(f64, f64)> = (0..s.evaluation_starts)
        .map(|_| StartDistribution::VALLEY.sample(&mut rng))
        .collect();
    // Sampling trajectories one at a time (same stream as one call), keeping only the counts.
    let mut rng = stream(seed, 3);
    let mut reirl_counts = Vec::with_capacity(s.reirl_trajectories * 49);
    girl_solve::clear_simd_upper_state();
    for _ in 0..s.reirl_trajectories {
        let d = valley.rollouts(&UniformRandomPolicy, 1, s.reirl_trajectory_steps, &mut rng)?;
        reirl_counts.extend(discounted_feature_counts(&d.dataset, s.gamma)?);
    }
    let cap = s.evaluation_cap;
    let mut rng = stream(seed, 4);
    let expert_eval = evaluate(&starts, cap, sampler_policy(&expert, &mut rng));
    let mut rng = stream(seed, 5);
    let random_eval = evaluate(&starts, cap, sampler_policy(&UniformRandomPolicy, &mut rng));
    let truth = |st: &[f64], _a: usize| if is_goal(st[0], st[1]) { 1.0 } else { 0.0 };
    let out = lspi.solve(&truth)?;
    let true_iterations = out.iterations;
    let pi = lspi.greedy_policy(out.weights)?;
    let true_eval = evaluate_greedy(&starts, cap, &pi);
    Ok((
        RepetitionData {
            expert_stream,
            lspi,
            starts,
            reirl_counts,
        },
        Fig4Reference {
            repetition: rep,
            expert: expert_eval,
            random: random_eval,
            true_reward: true_eval,
            true_reward_lspi_iterations: true_iterations,
        },
    ))
}

fn outcome(method: Fig4Method) -> MethodOutcome {
    MethodOutcome {
        method,
        evaluation: Evaluation {
            mean_steps: f64::NAN,
            se_steps: f64::NAN,
            success_rate: f64::NAN,
        },
        lspi_iterations: None,
        lspi_hit_cap: false,
        gpomdp_fallback: false,
        lp_fallback: false,
        projected: false,
        weight_mass: None,
        reward_weights: Vec::new(),
        seconds: 0.0,
    }
}

/// LSPI on `reward`, then the greedy evaluation, into `out`.
fn solve_and_evaluate<R: Reward + ?Sized>(
    data: &RepetitionData,
    cap: usize,
    reward: &R,
    out: &mut MethodOutcome,
) -> Result<()> {
    let lspi = data.lspi.solve(reward)?;
    out.lspi_iterations = Some(lspi.iterations);
    out.lspi_hit_cap = lspi.hit_cap();
    let pi = data.lspi.greedy_policy(lspi.weights)?;
    out.evaluation = evaluate_greedy(&data.starts, cap, &pi);
    Ok(())
}

fn run_budget(
    grid: &Fig4Grid,
    data: &RepetitionData,
    budget: usize,
    rep: usize,
) -> Result<Fig4Cell> {
    let s = &grid.parameters;
    let cap = s.evaluation_cap;
    girl_solve::clear_simd_upper_state();
    let demos = data.expert_stream.first_transitions(budget)?;
    let dataset = &demos.dataset;
    let transitions = Transitions::from_episodes(dataset, &demos.final_states)?;
    let reward_basis = RbfFeatures::paper();
    let mut methods = Vec::with_capacity(Fig4Method::ALL.len());

    // PGIRL: Gibbs MLE, GB (G with fewer than 2 episodes), both selections.
    let t0 = Instant::now();
    let gibbs = GibbsMle::default().fit(&GibbsPolicy::mountain_car(vec![0.0; 6])?, dataset)?;
    let mle_converged = gibbs.converged;
    let gpomdp_fallback = dataset.n_episodes() < 2;
    let estimator = if gpomdp_fallback {
        Estimator::Gpomdp
    } else {
        Estimator::GpomdpBaseline
    };
    let d = jacobian(estimator, dataset, &gibbs.policy, s.gamma)?;
    let mu = expert_feature_expectations(dataset, s.gamma)?;
    let shared_seconds = t0.elapsed().as_secs_f64();
    for (method, selection) in [
        (Fig4Method::PgirlSparsest, NullSpaceSelection::Sparsest),
        (
            Fig4Method::PgirlMaxExpertValue,
            NullSpaceSelection::MaxExpertValue { mu: mu.clone() },
        ),
    ] {
        let t = Instant::now();
        let mut out = outcome(method);
        let r = Pgirl::new().selection(selection).solve(&d)?;
        out.gpomdp_fallback = gpomdp_fallback;
        out.lp_fallback = matches!(r.diagnostics.branch, Branch::MaxExpertValueFallback { .. });
        out.projected = r.diagnostics.projected;
        out.weight_mass = WeightMass::of(&r.weights, dataset);
        let reward = LinearStateReward::new(reward_basis.clone(), r.weights.clone())?;
        solve_and_evaluate(data, cap, &reward, &mut out)?;
        out.reward_weights = r.weights;
        out.seconds = t.elapsed().as_secs_f64() + shared_seconds;
        methods.push(out);
    }

    // SCIRL.
    let t = Instant::now();
    let mut out = outcome(Fig4Method::Scirl);
    let fit = Scirl::new(s.gamma).fit(&transitions, &q_basis(), &reward_basis, N_ACTIONS)?;
    let reward = LinearStateReward::new(reward_basis.clone(), fit.reward_weights.clone())?;
    solve_and_evaluate(data, cap, &reward, &mut out)?;
    out.reward_weights = fit.reward_weights;
    out.seconds = t.elapsed().as_secs_f64();
    methods.push(out);

    // The classifier (shared with CSI).
    let t = Instant::now();
    let classifier =
        LargeMarginClassifier::new().fit_transitions(&transitions, &q_basis(), N_ACTIONS)?;
    let classifier_seconds = t.elapsed().as_secs_f64();

    // CSI.
    let t = Instant::now();
    let mut out = outcome(Fig4Method::Csi);
    let fit = Csi::new(s.gamma).fit_with_classifier(
        &transitions,
        &q_basis(),
        N_ACTIONS,
        classifier.clone(),
    )?;
    let reward = LinearStateActionReward::new(q_basis(), N_ACTIONS, fit.reward_weights.clone())?;
    solve_and_evaluate(data, cap, &reward, &mut out)?;
    out.reward_weights = fit.reward_weights;
    out.seconds = t.elapsed().as_secs_f64() + classifier_seconds;
    methods.push(out);

    // Relative-entropy IRL.
    let t = Instant::now();
    let mut out = outcome(Fig4Method::RelativeEntropyIrl);
    let fit = RelativeEntropyIrl::new().fit(&mu, &data.reirl_counts)?;
    let reward = LinearStateReward::new(reward_basis.clone(), fit.reward_weights.clone())?;
    solve_and_evaluate(data, cap, &reward, &mut out)?;
    out.reward_weights = fit.reward_weights;
    out.seconds = t.elapsed().as_secs_f64();
    methods.push(out);

    // The classifier's own policy.
    let t = Instant::now();
    let mut out = outcome(Fig4Method::Classifier);
    let pi = GreedyPolicy::new(q_basis(), N_ACTIONS, classifier.theta.clone())?;
    out.evaluation = evaluate_greedy(&data.starts, cap, &pi);
    out.reward_weights = classifier.theta;
    out.seconds = t.elapsed().as_secs_f64() + classifier_seconds;
    methods.push(out);

    Ok(Fig4Cell {
        budget,
        repetition: rep,
        episodes: dataset.n_episodes(),
        mle_converged,
        methods,
    })
}

/// Computes repetition `rep` (one grid cell): its data and reference lines, then every budget
/// (in parallel, collected in budget order).
pub fn run_repetition(grid: &Fig4Grid, rep: usize) -> Result<Fig4Repetition> {
    grid.validate()?;
    let (data, reference) = repetition_data(grid, rep)?;
    let budgets = grid
        .budgets
        .par_iter()
        .map(|&budget| run_budget(grid, &data, budget, rep))
        .collect::<Result<Vec<_>>>()?;
    Ok(Fig4Repetition { reference, budgets })
}

/// The results from every repetition (in repetition order): the (budget, repetition) results
/// budget-major, the reference lines and the summary.
pub fn results(grid: &Fig4Grid, repetitions: &[&Fig4Repetition]) -> Result<Fig4Results> {
    if let Some(r) = repetitions
        .iter()
        .find(|r| r.budgets.len() != grid.budgets.len())
    {
        return Err(ExperimentError::Config(format!(
            "fig4: repetition {} has {} budgets, the grid {}",
            r.reference.repetition,
            r.budgets.len(),
            grid.budgets.len()
        )));
    }
    let cells: Vec<Fig4Cell> = (0..grid.budgets.len())
        .flat_map(|b| repetitions.iter().map(move |r| r.budgets[b].clone()))
        .collect();
    let references: Vec<Fig4Reference> = repetitions.iter().map(|r| r.reference.clone()).collect();
    let summary = summarize(grid, &cells, &references);
    Ok(Fig4Results {
        grid: grid.clone(),
        cells,
        references,
        summary,
    })
}

/// Runs the whole grid on this machine (the repetitions in parallel, collected in order) and
/// aggregates it; `cargo xtask reproduce` runs the same cells through the grid instead.
pub fn run(grid: &Fig4Grid, progress: &dyn Progress) -> Result<Fig4Results> {
    grid.validate()?;
    progress.start(grid.repetitions as u64);
    let repetitions = (0..grid.repetitions)
        .into_par_iter()
        .map(|rep| {
            let r = run_repetition(grid, rep);
            progress.tick();
            r
        })
        .collect::<Result<Vec<_>>>()?;
    progress.finish();
    results(grid, &repetitions.iter().collect::<Vec<_>>())
}

fn summarize(grid: &Fig4Grid, cells: &[Fig4Cell], refs: &[Fig4Reference]) -> Vec<Fig4Row> {
    let mut rows = Vec::new();
    for method in Fig4Method::ALL {
        for &budget in &grid.budgets {
            let outs: Vec<&MethodOutcome> = cells
                .iter()
                .filter(|c| c.budget == budget)
                .flat_map(|c| c.methods.iter().filter(|m| m.method == method))
                .collect();
            let steps: Vec<f64> = outs.iter().map(|o| o.evaluation.mean_steps).collect();
            let success: Vec<f64> = outs.iter().map(|o| o.evaluation.success_rate).collect();
            rows.push(Fig4Row {
                method: method.name().into(),
                budget: Some(budget),
                repetitions: outs.len(),
                steps: mean_se(&steps),
                success: mean_se(&success),
                gpomdp_fallbacks: outs.iter().filter(|o| o.gpomdp_fallback).count(),
                lp_fallbacks: outs.iter().filter(|o| o.lp_fallback).count(),
                lspi_caps: outs.iter().filter(|o| o.lspi_hit_cap).count(),
                mean_seconds: outs.iter().map(|o| o.seconds).sum::<f64>() / outs.len() as f64,
            });
        }
    }
    let reference = |name: &str, f: &dyn Fn(&Fig4Reference) -> Evaluation| {
        let evals: Vec<Evaluation> = refs.iter().map(f).collect();
        Fig4Row {
            method: name.into(),
            budget: None,
            repetitions: evals.len(),
            steps: mean_se(&evals.iter().map(|e| e.mean_steps).collect::<Vec<_>>()),
            success: mean_se(&evals.iter().map(|e| e.success_rate).collect::<Vec<_>>()),
            gpomdp_fallbacks: 0,
            lp_fallbacks: 0,
            lspi_caps: 0,
            mean_seconds: 0.0,
        }
    };
    rows.push(reference("expert", &|r| r.expert));
    rows.push(reference("random", &|r| r.random));
    rows.push(reference("lspi-true-reward", &|r| r.true_reward));
    rows
}

impl Fig4Results {
    /// The summary row of `method` (a [`Fig4Method::name`] or a reference name) at `budget`.
    pub fn row(&self, method: &str, budget: Option<usize>) -> Option<&Fig4Row> {
        self.summary
            .iter()
            .find(|r| r.method == method && r.budget == budget)
    }
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6}")
    } else {
        String::new()
    }
}

/// The summary as CSV: `method,budget,repetitions,mean_steps,se_steps,success_rate,se_success,
/// gpomdp_fallbacks,lp_fallbacks,lspi_caps` (reference lines with an empty budget).
pub fn summary_csv(results: &Fig4Results) -> String {
    let mut s = String::from(
        "method,budget,repetitions,mean_steps,se_steps,success_rate,se_success,gpomdp_fallbacks,lp_fallbacks,lspi_caps\n",
    );
    for r in &results.summary {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{}",
            r.method,
            r.budget.map(|b| b.to_string()).unwrap_or_default(),
            r.repetitions,
            num(r.steps.mean),
            num(r.steps.se),
            num(r.success.mean),
            num(r.success.se),
            r.gpomdp_fallbacks,
            r.lp_fallbacks,
            r.lspi_caps
        );
    }
    s
}

/// Every cell as CSV: `budget,repetition,episodes,method,mean_steps,se_steps_over_starts,
/// success_rate,lspi_iterations,lspi_hit_cap,gpomdp_fallback,lp_fallback,projected,
/// mle_converged`, then the reference lines per repetition (empty budget and flags).
pub fn cells_csv(results: &Fig4Results) -> String {
    let mut s = String::from(
        "budget,repetition,episodes,method,mean_steps,se_steps_over_starts,success_rate,lspi_iterations,lspi_hit_cap,gpomdp_fallback,lp_fallback,projected,mle_converged\n",
    );
    for c in &results.cells {
        for m in &c.methods {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                c.budget,
                c.repetition,
                c.episodes,
                m.method.name(),
                num(m.evaluation.mean_steps),
                num(m.evaluation.se_steps),
                num(m.evaluation.success_rate),
                m.lspi_iterations.map(|i| i.to_string()).unwrap_or_default(),
                m.lspi_hit_cap,
                m.gpomdp_fallback,
                m.lp_fallback,
                m.projected,
                c.mle_converged
            );
        }
    }
    for r in &results.references {
        for (name, e, it) in [
            ("expert", r.expert, None),
            ("random", r.random, None),
            (
                "lspi-true-reward",
                r.true_reward,
                Some(r.true_reward_lspi_iterations),
            ),
        ] {
            let _ = writeln!(
                s,
                ",{},,{name},{},{},{},{},,,,,",
                r.repetition,
                num(e.mean_steps),
                num(e.se_steps),
                num(e.success_rate),
                it.map(|i| i.to_string()).unwrap_or_default()
            );
        }
    }
    s
}

/// Writes `fig4.csv` (summary), `fig4_cells.csv` and the figure `fig4.svg` / `fig4.png` into
/// `out_dir`; returns the paths.
pub fn write_outputs(results: &Fig4Results, out_dir: &Path) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    let summary = out_dir.join("fig4.csv");
    crate::write_file(&summary, &summary_csv(results))?;
    paths.push(summary);
    let cells = out_dir.join("fig4_cells.csv");
    crate::write_file(&cells, &cells_csv(results))?;
    paths.push(cells);
    paths.extend(plot(results, &out_dir.join("fig4"))?);
    Ok(paths)
}

/// Where each PGIRL reward puts its weight, per budget: the feature most often carrying the
/// largest `|ω_c|` across repetitions, its centre, mean share and mean visitation against the
/// most visited feature's.
fn weight_mass_section(results: &Fig4Results) -> String {
    let mut s = String::from(
        "\n**Where the PGIRL rewards put their weight** (per budget: the RBF carrying the largest \
         |ω_c| in most repetitions, its centre (p, v), the mean share |ω_c|/Σ|ω| and the mean \
         visitation Σ_t φ_c(s_t) over the budget's expert transitions, against the most visited \
         RBF's):\n\n",
    );
    for m in [Fig4Method::PgirlSparsest, Fig4Method::PgirlMaxExpertValue] {
        let mut parts = Vec::new();
        for &b in &results.grid.budgets {
            let masses: Vec<WeightMass> = results
                .cells
                .iter()
                .filter(|c| c.budget == b)
                .flat_map(|c| c.methods.iter().filter(|o| o.method == m))
                .filter_map(|o| o.weight_mass)
                .collect();
            let mut counts = std::collections::BTreeMap::new();
            for w in &masses {
                *counts.entry(w.feature).or_insert(0usize) += 1;
            }
            let Some((&feature, &count)) =
                counts.iter().max_by_key(|(f, c)| (**c, usize::MAX - **f))
            else {
                continue;
            };
            let of: Vec<&WeightMass> = masses.iter().filter(|w| w.feature == feature).collect();
            let mean = |f: &dyn Fn(&WeightMass) -> f64| {
                of.iter().map(|w| f(w)).sum::<f64>() / of.len() as f64
            };
            let (p, v) = of[0].centre;
            parts.push(format!(
                "n = {b}: RBF {feature} at (p, v) = ({p:.1}, {v:.3}) in {count}/{}, share {:.0} %, \
                 visitation {:.2} (most visited {:.1})",
                masses.len(),
                100.0 * mean(&|w| w.share),
                mean(&|w| w.visitation),
                mean(&|w| w.max_visitation),
            ));
        }
        if !parts.is_empty() {
            let _ = writeln!(s, "- {}: {}.", m.label(), parts.join("; "));
        }
    }
    s.push_str(
        "\nReading: a weight on an RBF the demonstrations never visit (visitation ≈ 0) is not \
         learned from them: such a column of D is ≈ 0, so a reward concentrated there has zero \
         policy gradient trivially, and both the sparsest member and GIRL's `min ‖Dω‖²` (the \
         fallback at n ≤ 30) end on it. Which unvisited RBF wins is decided by the tiny norms \
         of those near-zero columns, not by the expert. At (0.6, 0.07) the RBF sits in the goal \
         region (p ≥ 0.5 with v ≥ 0 ends the episode), so LSPI on it drives to the goal and \
         the cell scores well by coincidence; at (0.6, −0.07) it sits where the car cannot be \
         without having reached the goal first, so LSPI chases an unreachable state and the \
         policy does worse than random (which reaches the goal by chance). This is why the \
         sparsest member collapses at every n ≥ 30, and why our n = 10 max-expert-value cell \
         (the GIRL fallback on plain GPOMDP) differs from the prototype's 249 steps: with one \
         partial episode of 10 transitions the fallback's choice among unvisited RBFs is \
         arbitrary with respect to the demonstrations (ours lands on the goal-region RBF in \
         most repetitions), so neither number measures the method.\n",
    );
    s
}

/// The budgets that count as "very few samples" in the verdict: one partial expert episode.
pub const VERY_FEW_SAMPLES: usize = 30;

/// ` [G k/R, GIRL k/R]` for a PGIRL row that ran a fallback, else empty.
fn fallback_marker(r: &Fig4Row) -> String {
    let mut parts = Vec::new();
    if r.gpomdp_fallbacks > 0 {
        parts.push(format!("G {}/{}", r.gpomdp_fallbacks, r.repetitions));
    }
    if r.lp_fallbacks > 0 {
        parts.push(format!("GIRL {}/{}", r.lp_fallbacks, r.repetitions));
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!(" [{}]", parts.join(", "))
    }
}

fn plot(results: &Fig4Results, stem: &Path) -> Result<Vec<PathBuf>> {
    use crate::plot::{LogPanel, PALETTE, Point, Series, write_log_panels};
    let budgets = &results.grid.budgets;
    let (lo, hi) = (budgets[0] as f64, *budgets.last().unwrap() as f64);
    let mut series = Vec::new();
    for (i, method) in Fig4Method::ALL.iter().enumerate() {
        let rows: Vec<&Fig4Row> = budgets
            .iter()
            .filter_map(|&b| results.row(method.name(), Some(b)))
            .collect();
        let point = |r: &&Fig4Row| Point {
            x: r.budget.unwrap_or(0) as f64,
            y: r.steps.mean,
            err: r.steps.se,
        };
        let fallback = |r: &&Fig4Row| r.gpomdp_fallbacks + r.lp_fallbacks > 0;
        // Cells that ran a fallback are their own dashed series, named by what ran.
        let fell: Vec<&Fig4Row> = rows.iter().copied().filter(|r| fallback(r)).collect();
        if !fell.is_empty() {
            let what = if fell.iter().any(|r| r.lp_fallbacks > 0) {
                "G, GIRL fallback"
            } else {
                "G fallback"
            };
            series.push(Series {
                label: format!("{} [{what}]", method.label()),
                color: PALETTE[i],
                dashed: true,
                points: fell.iter().map(point).collect(),
            });
        }
        series.push(Series {
            label: method.label().into(),
            color: PALETTE[i],
            dashed: false,
            points: rows.iter().filter(|r| !fallback(r)).map(point).collect(),
        });
    }
    for (name, label, color) in [
        ("expert", "Expert", PALETTE[6]),
        ("random", "Random policy", PALETTE[7]),
        (
            "lspi-true-reward",
            "LSPI on the true reward",
            plotters::style::RGBColor(0, 150, 160),
        ),
    ] {
        if let Some(r) = results.row(name, None) {
            series.push(Series {
                label: label.into(),
                color,
                dashed: true,
                points: vec![
                    Point {
                        x: lo,
                        y: r.steps.mean,
                        err: 0.0,
                    },
                    Point {
                        x: hi,
                        y: r.steps.mean,
                        err: 0.0,
                    },
                ],
            });
        }
    }
    let panel = LogPanel {
        title: "Mountain car: steps to goal of LSPI on the recovered reward".into(),
        x_label: "expert transitions".into(),
        y_label: "average steps to goal (cap 300)".into(),
        series,
    };
    write_log_panels(
        stem,
        &format!(
            "Fig. 4 (mean ± s.e. over {} repetitions, {} valley starts each)",
            results.grid.repetitions, results.grid.parameters.evaluation_starts
        ),
        &[panel],
    )
}

/// The REPORT.md section: the table of steps and success per method and budget, the reference
/// lines, the paper's claim checked against our numbers, and the §8 prototype's measured
/// numbers as a separate reference.
pub fn report_section(results: &Fig4Results) -> String {
    let g = &results.grid;
    let mut s = String::new();
    let _ = writeln!(s, "## Fig. 4: mountain car\n");
    let _ = writeln!(
        s,
        "Average steps to the goal (greedy policy of LSPI on each recovered reward; the classifier \
         is evaluated directly) from {} valley starts per repetition, capped at {} (a failure \
         counts {}), mean ± standard error over {} repetitions; success rate in parentheses. \
         Budgets are expert transitions. Seed {}.\n",
        g.parameters.evaluation_starts,
        g.parameters.evaluation_cap,
        g.parameters.evaluation_cap,
        g.repetitions,
        g.seed
    );
    let _ = write!(s, "| method |");
    for b in &g.budgets {
        let _ = write!(s, " n = {b} |");
    }
    let _ = write!(s, "\n|---|");
    for _ in &g.budgets {
        let _ = write!(s, "---|");
    }
    s.push('\n');
    for m in Fig4Method::ALL {
        let _ = write!(s, "| {} |", m.label());
        for &b in &g.budgets {
            match results.row(m.name(), Some(b)) {
                Some(r) => {
                    let _ = write!(
                        s,
                        " {:.1} ± {:.1} ({:.0} %){} |",
                        r.steps.mean,
                        r.steps.se,
                        100.0 * r.success.mean,
                        fallback_marker(r)
                    );
                }
                None => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "\nA PGIRL cell reports what actually ran: **[G k/R]** = plain GPOMDP instead of GB in k \
         of R repetitions (the budget holds fewer than 2 episodes, where GB's baseline is \
         degenerate, docs/method.md §8.3); **[GIRL k/R]** = max expert value's LP was infeasible \
         and GIRL's `min ‖Dω‖²` on the simplex chose the reward instead (§8.6). Unmarked PGIRL \
         cells are GB with the named selection in every repetition. In the figure those cells \
         are drawn as their own dashed series with a separate legend entry.\n"
    );
    for (name, label) in [
        ("expert", "Expert (demonstrator, ε = 0.1)"),
        ("random", "Uniformly random policy"),
        (
            "lspi-true-reward",
            "LSPI on the true reward (1 at the absorbing goal)",
        ),
    ] {
        if let Some(r) = results.row(name, None) {
            let _ = writeln!(
                s,
                "- {label}: {:.1} ± {:.1} steps, {:.0} % success.",
                r.steps.mean,
                r.steps.se,
                100.0 * r.success.mean
            );
        }
    }
    let flags: Vec<String> = results
        .summary
        .iter()
        .filter(|r| r.gpomdp_fallbacks + r.lp_fallbacks + r.lspi_caps > 0)
        .map(|r| {
            format!(
                "{} at n = {}: GPOMDP fallback {}, LP fallback {}, LSPI cap {} (of {})",
                r.method,
                r.budget.unwrap_or(0),
                r.gpomdp_fallbacks,
                r.lp_fallbacks,
                r.lspi_caps,
                r.repetitions
            )
        })
        .collect();
    if !flags.is_empty() {
        let _ = writeln!(s, "\nFlags (repetitions affected):\n");
        for f in flags {
            let _ = writeln!(s, "- {f}");
        }
    }

    // The paper's claim, checked on our numbers.
    let _ = writeln!(
        s,
        "\n**The paper's claim** (section \"Mountain Car\"): PGIRL (GB) outperforms the other \
         algorithms with very few samples and attains an intermediate value with more.\n"
    );
    let small: Vec<usize> = g
        .budgets
        .iter()
        .copied()
        .filter(|&b| b <= VERY_FEW_SAMPLES)
        .collect();
    let large: Vec<usize> = g.budgets.iter().copied().filter(|&b| b >= 100).collect();
    let list = |bs: &[usize]| {
        bs.iter()
            .map(|b| format!("n = {b}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(
        s,
        "\"Very few samples\" is read as the budgets of at most {VERY_FEW_SAMPLES} transitions \
         ({}: one partial expert episode), \"more\" as those of 100 or more ({}). A rank won \
         in a cell that ran a fallback (marked above) is the fallback's, not the method's, and \
         does not count as the method's win.\n",
        if small.is_empty() {
            "none in this grid".to_string()
        } else {
            list(&small)
        },
        if large.is_empty() {
            "none in this grid".to_string()
        } else {
            list(&large)
        },
    );
    let rank = |b: usize, m: Fig4Method| -> Option<(usize, usize)> {
        let mine = results.row(m.name(), Some(b))?.steps.mean;
        let others: Vec<f64> = Fig4Method::ALL
            .iter()
            .filter(|o| !o.is_pgirl())
            .filter_map(|o| results.row(o.name(), Some(b)).map(|r| r.steps.mean))
            .collect();
        Some((
            others.iter().filter(|&&x| x < mine).count() + 1,
            others.len() + 1,
        ))
    };
    let fell_back = |b: usize, m: Fig4Method| {
        results
            .row(m.name(), Some(b))
            .is_some_and(|r| r.gpomdp_fallbacks + r.lp_fallbacks > 0)
    };
    for m in [Fig4Method::PgirlMaxExpertValue, Fig4Method::PgirlSparsest] {
        let describe = |bs: &[usize]| -> String {
            bs.iter()
                .filter_map(|&b| {
                    rank(b, m).map(|(r, n)| {
                        let row = results.row(m.name(), Some(b));
                        format!(
                            "n = {b}: rank {r} of {n}{}",
                            if fell_back(b, m) {
                                format!(
                                    " (through a fallback{}: not counted)",
                                    row.map(fallback_marker).unwrap_or_default()
                                )
                            } else {
                                String::new()
                            }
                        )
                    })
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        let best_small = small
            .iter()
            .all(|&b| !fell_back(b, m) && rank(b, m).is_some_and(|(r, _)| r == 1));
        let intermediate = large
            .iter()
            .all(|&b| !fell_back(b, m) && rank(b, m).is_some_and(|(r, n)| r > 1 && r < n));
        let _ = writeln!(
            s,
            "- {} (fewest steps = rank 1 among it and the four baselines): {}{}. \
             Best with very few samples: **{}**; intermediate with more: **{}**.",
            m.label(),
            describe(&small),
            if large.is_empty() {
                String::new()
            } else {
                format!("; {}", describe(&large))
            },
            if small.is_empty() {
                "not tested"
            } else if best_small {
                "yes"
            } else {
                "no"
            },
            if large.is_empty() {
                "not tested"
            } else if intermediate {
                "yes"
            } else {
                "no"
            },
        );
    }
    s.push_str(&weight_mass_section(results));
    let _ = writeln!(
        s,
        "\n**Reference: the docs/method.md §8 prototype (measured before this implementation, 20 \
         repetitions; not our numbers).** Expert 56.5 ± 1.1 steps (100 %), random 243.8 ± 3.5 \
         (21 %), LSPI on the true reward 87.1 ± 2.1 (85 %); PGIRL with `MaxExpertValue`: \
         249/222/159/96/102/80 steps at n = 10/30/100/300/1000/3000 (success 19/31/57/85/83/94 %); \
         the sparsest member ≈ 273 steps (9 %) at every budget; `MaxExpertValue`'s LP \
         infeasible in 16/20 repetitions at n = 30, never at n ≥ 100. Its ± for the references \
         is the standard error over the 1000 starts, ours is across repetitions (the per-start \
         standard errors are in `fig4_cells.csv`)."
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NoProgress;

    #[test]
    fn quick_grid_runs_and_is_reproducible() {
        let grid = Fig4Grid {
            budgets: vec![10, 100],
            repetitions: 2,
            seed: 3,
            parameters: Fig4Parameters {
                lspi_episodes: 100,
                evaluation_starts: 50,
                reirl_trajectories: 50,
                reirl_trajectory_steps: 100,
                ..Fig4Parameters::default()
            },
        };
        let a = run(&grid, &NoProgress).unwrap();
        assert_eq!(a.cells.len(), 4);
        assert_eq!(
            a.cells
                .iter()
                .map(|c| (c.budget, c.repetition))
                .collect::<Vec<_>>(),
            vec![(10, 0), (10, 1), (100, 0), (100, 1)]
        );
        for c in &a.cells {
            assert_eq!(c.methods.len(), 6);
            for m in &c.methods {
                let e = m.evaluation;
                assert!((1.0..=300.0).contains(&e.mean_steps), "{m:?}");
                assert!((0.0..=1.0).contains(&e.success_rate));
            }
            // One (cut) episode at n = 10: PGIRL falls back to GPOMDP.
            assert_eq!(c.methods[0].gpomdp_fallback, c.budget == 10);
            assert_eq!(c.episodes == 1, c.budget == 10);
        }
        let expert = a.row("expert", None).unwrap();
        assert!(
            expert.success.mean > 0.95 && expert.steps.mean < 80.0,
            "{expert:?}"
        );
        let random = a.row("random", None).unwrap();
        assert!(random.steps.mean > 150.0, "{random:?}");
        let b = run(&grid, &NoProgress).unwrap();
        assert_eq!(summary_csv(&a), summary_csv(&b));
        assert_eq!(cells_csv(&a), cells_csv(&b));
        let report = report_section(&a);
        assert!(report.contains("## Fig. 4") && report.contains("PGIRL"));
        // What ran is in the table: n = 10 is plain GPOMDP in both repetitions, so both PGIRL
        // rows carry the marker there and its rank is not counted as a win.
        assert!(report.contains("[G 2/2"), "{report}");
        assert!(
            report.contains("\"Very few samples\" is read as"),
            "{report}"
        );
        assert!(
            !report.contains("Best with very few samples: **yes**"),
            "{report}"
        );
        assert!(report.contains("Where the PGIRL rewards put their weight"));
        // The weight record points at the largest |ω_c| with the visitation it claims.
        for c in &a.cells {
            let m = &c.methods[0];
            let w = m.weight_mass.expect("PGIRL records its weight mass");
            let top = m.reward_weights.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert_eq!(m.reward_weights[w.feature].abs(), top);
            assert!(w.visitation >= 0.0 && w.visitation <= w.max_visitation);
            assert!(w.share > 0.0 && w.share <= 1.0);
        }
        assert_eq!(summary_csv(&a).lines().count(), 1 + 6 * 2 + 3);
        let dir = std::env::temp_dir().join(format!("girl-fig4-test-{}", std::process::id()));
        let paths = write_outputs(&a, &dir).unwrap();
        assert_eq!(paths.len(), 4);
        for p in &paths {
            assert!(std::fs::metadata(p).unwrap().len() > 0, "{p:?}");
        }
        let svg = std::fs::read_to_string(dir.join("fig4.svg")).unwrap();
        assert!(
            svg.contains("LSPI on the true reward"),
            "legend lacks the LSPI line"
        );
        assert!(svg.contains("[G fallback]") || svg.contains("[G, GIRL fallback]"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_grids_are_rejected() {
        let mut g = Fig4Grid::quick(1);
        g.budgets = vec![30, 10];
        assert!(run(&g, &NoProgress).is_err());
        g.budgets = vec![];
        assert!(run(&g, &NoProgress).is_err());
        let mut g = Fig4Grid::quick(1);
        g.parameters.gamma = 1.0;
        assert!(run(&g, &NoProgress).is_err());
    }
}
