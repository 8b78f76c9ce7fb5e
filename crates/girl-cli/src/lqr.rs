//! `girl lqr exact` and `girl lqr expert`: closed-form quantities of the multi-objective LQR.

use clap::{Args, Subcommand, ValueEnum};
use faer::Mat;
use girl_envs::{Horizon, InitialState, Lqr};
use girl_policy::{GaussianPolicy, MeanModel};
use serde_json::json;

use crate::common::{
    CliResult, check_gamma, check_simplex, format_row, matrix_rows, print_json_line, print_out,
};

/// Which reward features (objectives) the LQR has (docs/method.md §2.1).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Objectives {
    /// `q = n`: `φ_i = −(sᵀQ_i s + aᵀR_i a)` with the paper's `ε = 0.1` matrices.
    Paper,
    /// `q = 2`: `φ_1 = −sᵀs`, `φ_2 = −aᵀa` (`Q_1 = I, R_1 = 0`; `Q_2 = 0, R_2 = I`); at
    /// `--dim 1` the two-objective LQR of the paper's Fig. 3 (docs/method.md §7.4).
    StateAction,
}

impl Objectives {
    /// The number of objectives `q` at state dimension `dim`.
    pub(crate) fn count(self, dim: usize) -> usize {
        match self {
            Objectives::Paper => dim,
            Objectives::StateAction => 2,
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Objectives::Paper => "paper",
            Objectives::StateAction => "state-action",
        }
    }

    /// The explicit choice, or from the number of weights: `state-action` when there are 2
    /// weights and `dim ≠ 2`, else `paper`.
    pub(crate) fn resolve(choice: Option<Objectives>, dim: usize, weights: usize) -> Objectives {
        choice.unwrap_or(if weights == 2 && dim != 2 {
            Objectives::StateAction
        } else {
            Objectives::Paper
        })
    }

    /// Checks that `weights` has one entry per objective and lies on the simplex.
    pub(crate) fn check_weights(self, weights: &[f64], dim: usize) -> CliResult<()> {
        match self {
            Objectives::Paper => check_simplex(weights, dim),
            Objectives::StateAction if weights.len() != 2 => Err(format!(
                "--weights has {} entries but --objectives state-action has 2 objectives \
                 (state cost, action cost)",
                weights.len()
            )
            .into()),
            Objectives::StateAction => check_simplex(weights, 2),
        }
    }
}

#[derive(Args, Debug)]
pub(crate) struct LqrArgs {
    /// State (= action) dimension n; with the paper's objectives also their number q.
    #[arg(long)]
    pub(crate) dim: usize,
    /// Reward features: `paper` (q = n) or `state-action` (q = 2: −sᵀs and −aᵀa; with --dim 1
    /// the LQR of the paper's Fig. 3). Default: `state-action` when --weights has 2 entries
    /// and --dim is not 2, else `paper`.
    #[arg(long, value_enum)]
    pub(crate) objectives: Option<Objectives>,
    /// Discount factor γ.
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    pub(crate) gamma: f64,
    /// Every component of the initial state is fixed at this value.
    #[arg(long, default_value_t = -10.0, allow_hyphen_values = true)]
    pub(crate) s0: f64,
    /// Standard deviation of the Gaussian policy (covariance std² I).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub(crate) std: f64,
}

#[derive(Subcommand, Debug)]
pub(crate) enum LqrCommand {
    /// Exact values J_1..J_q and Jacobian dJ/dθ of a diagonal Gaussian policy.
    Exact(LqrExactArgs),
    /// The expert's gains: the discounted-Riccati optimal diagonal gain for --weights.
    Expert(LqrExpertArgs),
}

#[derive(Args, Debug)]
pub(crate) struct LqrExactArgs {
    #[command(flatten)]
    pub(crate) lqr: LqrArgs,
    /// Diagonal gains k_1..k_n (a_j = k_j s_j), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub(crate) gains: Vec<f64>,
    /// Horizon: a number of steps or `inf`.
    #[arg(long, default_value = "50")]
    pub(crate) horizon: String,
    /// Print JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Args, Debug)]
pub(crate) struct LqrExpertArgs {
    /// State (= action) dimension n.
    #[arg(long)]
    pub(crate) dim: usize,
    /// Reward features, as for `girl simulate lqr`.
    #[arg(long, value_enum)]
    pub(crate) objectives: Option<Objectives>,
    /// Weights on the simplex, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub(crate) weights: Vec<f64>,
    /// Discount factor γ.
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    pub(crate) gamma: f64,
    /// Print JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

/// `--dim` is at least 1 (checked before anything that counts entries against it).
pub(crate) fn check_dim(dim: usize) -> CliResult<()> {
    if dim == 0 {
        return Err("--dim must be at least 1, got 0".into());
    }
    Ok(())
}

impl LqrArgs {
    /// Checks each option on its own, naming it: `--dim ≥ 1`, `--gamma` in `(0, 1]`, `--std`
    /// positive with a representable variance `std²`, `--s0` finite and small enough that the
    /// reward features `−(sᵀQ_i s + aᵀR_i a)` of the first state do not overflow.
    pub(crate) fn check(&self) -> CliResult<()> {
        check_dim(self.dim)?;
        check_gamma(self.gamma)?;
        check_std(self.std)?;
        check_initial_scale("--s0", self.s0, self.dim)
    }
}

/// `--std` > 0 with `std²` a normal positive number (about `1.5e-154 < std < 1.3e154`): the
/// covariance `std² I` must be positive definite and finite.
pub(crate) fn check_std(std: f64) -> CliResult<()> {
    if !(std > 0.0 && std.is_finite()) {
        return Err(
            format!("--std must be a positive, finite standard deviation, got {std:?}").into(),
        );
    }
    if !(std * std).is_normal() {
        return Err(format!(
            "--std {std:?} is out of range: the variance std² = {:e} is not a positive finite \
             number (keep std between about 1e-150 and 1e150)",
            std * std
        )
        .into());
    }
    Ok(())
}

/// An initial-state scale (`--s0`, `--s0-uniform`) is finite and small enough that the first
/// step's features, at most `(n·|s0|)²` in magnitude for cost matrices with entries in `[-1, 1]`,
/// stay finite with a margin of 2⁴ for the growth along an episode.
pub(crate) fn check_initial_scale(flag: &str, value: f64, dim: usize) -> CliResult<()> {
    if !value.is_finite() {
        return Err(format!("{flag} must be finite, got {value:?}").into());
    }
    let bound = (value.abs() * dim as f64).powi(2) * 16.0;
    if !bound.is_finite() {
        return Err(format!(
            "{flag} {value:?} is too large: the reward features −(sᵀQs + aᵀRa) would overflow f64 \
             (keep |{}| below about {:.0e} at --dim {dim})",
            flag.trim_start_matches('-'),
            1e153 / dim as f64
        )
        .into());
    }
    Ok(())
}

pub(crate) fn build_lqr(
    s: &LqrArgs,
    objectives: Objectives,
    horizon: usize,
    initial: InitialState,
) -> CliResult<Lqr> {
    s.check()?;
    // The LQR holds its q cost matrices Q_i (n x n) and R_i (m x m), twice (as given and in the
    // cache the features are computed from), plus a few n x n work matrices: refuse a --dim
    // whose matrices would not fit before any is allocated.
    let q = objectives.count(s.dim);
    let n = s.dim;
    crate::common::size_limit()
        .check(
            || format!("--dim {n} ({q} objectives, each with two {n}x{n} cost matrices)"),
            &[q.saturating_mul(4).saturating_add(8), n, n],
            8,
        )
        .map_err(|e| e.to_string())?;
    let mut builder = Lqr::builder(s.dim)
        .gamma(s.gamma)
        .horizon(horizon)
        .initial_state(initial);
    if objectives == Objectives::StateAction {
        let n = s.dim;
        let eye = Mat::<f64>::identity(n, n);
        let zero = Mat::<f64>::zeros(n, n);
        builder = builder.objectives(vec![eye.clone(), zero.clone()], vec![zero, eye]);
    }
    builder.build().map_err(|e| e.to_string().into())
}

pub(crate) fn parse_horizon(text: &str) -> CliResult<Horizon> {
    match text {
        "inf" | "infinite" => Ok(Horizon::Infinite),
        t => t
            .parse::<usize>()
            .ok()
            .filter(|&h| h > 0)
            .map(Horizon::Finite)
            .ok_or_else(|| {
                format!("--horizon must be a positive number of steps or 'inf', got '{t}'").into()
            }),
    }
}

pub(crate) fn lqr_exact(a: &LqrExactArgs) -> CliResult<()> {
    a.lqr.check()?;
    let horizon = parse_horizon(&a.horizon)?;
    if a.gains.len() != a.lqr.dim {
        return Err(format!(
            "--gains has {} entries but --dim is {}",
            a.gains.len(),
            a.lqr.dim
        )
        .into());
    }
    let steps = match horizon {
        Horizon::Finite(t) => t,
        Horizon::Infinite => 50,
    };
    let objectives = a.lqr.objectives.unwrap_or(Objectives::Paper);
    let lqr = build_lqr(
        &a.lqr,
        objectives,
        steps,
        InitialState::Fixed(vec![a.lqr.s0; a.lqr.dim]),
    )?;
    let policy = GaussianPolicy::isotropic(
        MeanModel::Diagonal { dim: a.lqr.dim },
        a.gains.clone(),
        a.lqr.std,
    )
    .map_err(|e| e.to_string())?;
    let values = lqr
        .exact_values(&policy, horizon)
        .map_err(|e| e.to_string())?;
    let jac = lqr
        .exact_jacobian(&policy, horizon)
        .map_err(|e| e.to_string())?;
    if a.json {
        return print_json_line(&json!({"values": values, "jacobian": matrix_rows(&jac)}));
    }
    let mut o = format!(
        "values J_1..J_q:\n{}\njacobian (rows = parameters k_j, columns = objectives):\n",
        format_row(&values)
    );
    for row in matrix_rows(&jac) {
        o.push_str(&format_row(&row));
        o.push('\n');
    }
    print_out(&o)
}

pub(crate) fn lqr_expert(a: &LqrExpertArgs) -> CliResult<()> {
    check_dim(a.dim)?;
    let objectives = Objectives::resolve(a.objectives, a.dim, a.weights.len());
    objectives.check_weights(&a.weights, a.dim)?;
    let lqr_options = LqrArgs {
        dim: a.dim,
        objectives: Some(objectives),
        gamma: a.gamma,
        s0: -10.0,
        std: 1.0,
    };
    girl_mdp::Discount::new(a.gamma)
        .and_then(|g| g.below_one("the (infinite-horizon) Riccati expert"))
        .map_err(|e| e.renamed("--gamma").to_string())?;
    let lqr = build_lqr(
        &lqr_options,
        objectives,
        50,
        InitialState::Fixed(vec![-10.0; a.dim]),
    )?;
    let k = lqr.optimal_gain(&a.weights).map_err(|e| e.to_string())?;
    let gains: Vec<f64> = (0..a.dim).map(|j| k[(j, j)]).collect();
    if a.json {
        print_json_line(&json!({ "gains": gains }))
    } else {
        print_out(&format!("gains k_1..k_n:\n{}\n", format_row(&gains)))
    }
}
