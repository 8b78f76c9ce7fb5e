//! Statistical tests against the exact LQR quantities of `girl-envs` (docs/method.md §2–§3).
//!
//! Every test simulates fewer than about 2·10⁶ steps, with fixed seeds. Tolerances come from
//! the sampling variance: `k` standard errors of a mean over independent datasets.
//!
//! - R and G are unbiased for the finite-horizon gradient `∂J^T/∂θ`: the mean over `M`
//!   datasets is within 4 pooled standard errors of the exact Jacobian.
//! - RB, GB and eNAC estimate their baselines (or regression) on the same data and carry an
//!   `O(1/N)` bias (docs/method.md §3). We use large `N` and remove the leading bias term with the
//!   split-half jackknife `θ_J = 2 θ(A ∪ B) − (θ(A) + θ(B))/2` (`A`, `B` independent halves),
//!   whose bias is `O(1/N²)`; its mean over datasets must be within 4 standard errors.

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use girl_envs::{Horizon, InitialState, Lqr};
use girl_gradient::{Estimator, estimate, jacobian};
use girl_mdp::{Dataset, DatasetBuilder};
use girl_policy::{GaussianPolicy, MeanModel};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A test case: an LQR, a policy, and the exact quantity the estimator converges to.
struct Case {
    name: String,
    lqr: Lqr,
    policy: GaussianPolicy,
}

fn diagonal_case(rng: &mut ChaCha8Rng, n: usize, horizon: usize) -> Case {
    let gains: Vec<f64> = (0..n).map(|_| rng.random_range(-1.4..-0.4)).collect();
    let std = rng.random_range(0.5..1.5);
    let initial = if n == 1 {
        InitialState::Uniform { half_width: 2.0 }
    } else {
        InitialState::Fixed((0..n).map(|_| rng.random_range(-3.0..3.0)).collect())
    };
    let gamma = rng.random_range(0.85..1.0);
    let lqr = Lqr::builder(n)
        .gamma(gamma)
        .horizon(horizon)
        .initial_state(initial)
        .build()
        .unwrap();
    let policy =
        GaussianPolicy::isotropic(MeanModel::Diagonal { dim: n }, gains.clone(), std).unwrap();
    Case {
        name: format!("{n}-D diagonal gain {gains:.3?}, std {std:.2}, gamma {gamma:.3}"),
        lqr,
        policy,
    }
}

/// `A = 0.9 I` plus random off-diagonal coupling, `B = I` plus random off-diagonal entries, a
/// full `2 × 2` linear gain `K` (θ = K row-major, `d = 4`).
fn full_gain_case(rng: &mut ChaCha8Rng, horizon: usize) -> Case {
    let n = 2;
    let mut off_diagonal = |diag: f64, half_width: f64| {
        Mat::from_fn(n, n, |i, j| {
            if i == j {
                diag
            } else {
                rng.random_range(-half_width..half_width)
            }
        })
    };
    let a = off_diagonal(0.9, 0.3);
    let b = off_diagonal(1.0, 0.5);
    let k = off_diagonal(-0.6, 0.2);
    let lqr = Lqr::builder(n)
        .a(a)
        .b(b)
        .gamma(0.9)
        .horizon(horizon)
        .initial_state(InitialState::Uniform { half_width: 2.0 })
        .build()
        .unwrap();
    let theta = (0..n * n).map(|p| k[(p / n, p % n)]).collect();
    let policy = GaussianPolicy::isotropic(
        MeanModel::Linear {
            state_dim: n,
            action_dim: n,
        },
        theta,
        0.8,
    )
    .unwrap();
    Case {
        name: "2-D coupled A, random B, full gain".into(),
        lqr,
        policy,
    }
}

/// A strongly coupled `A` with a diagonal gain, where the eNAC target `x*` differs markedly from
/// `F_γ⁻¹∇J` (docs/method.md §3: "with general A and a diagonal gain it is neither").
fn strongly_coupled_diagonal_gain_case() -> Case {
    let a = Mat::from_fn(2, 2, |i, j| match (i, j) {
        (0, 1) => 0.5,
        (1, 0) => -0.25,
        _ => 0.9,
    });
    let lqr = Lqr::builder(2)
        .a(a)
        .gamma(0.9)
        .horizon(20)
        .initial_state(InitialState::Fixed(vec![-3.0, 3.0]))
        .build()
        .unwrap();
    let policy =
        GaussianPolicy::isotropic(MeanModel::Diagonal { dim: 2 }, vec![-0.7, -0.5], 1.0).unwrap();
    Case {
        name: "2-D strongly coupled A, diagonal gain".into(),
        lqr,
        policy,
    }
}

/// The episodes of `a` followed by those of `b`.
fn concat(a: &Dataset, b: &Dataset) -> Dataset<'static> {
    let mut builder = DatasetBuilder::new(a.state_dim(), a.action_dim(), a.feature_dim());
    builder.reserve(a.total_steps() + b.total_steps());
    for data in [a, b] {
        for e in data.episodes() {
            for t in 0..e.len() {
                builder
                    .push_step(e.state(t), e.action(t), e.features(t))
                    .unwrap();
            }
            builder.end_episode(e.is_terminal()).unwrap();
        }
    }
    builder.build().unwrap()
}

/// Entrywise mean and standard error of the mean of `samples`.
fn mean_and_se(samples: &[Mat<f64>]) -> (Mat<f64>, Mat<f64>) {
    let m = samples.len() as f64;
    let (r, c) = (samples[0].nrows(), samples[0].ncols());
    let mean = Mat::from_fn(r, c, |i, j| {
        samples.iter().map(|s| s[(i, j)]).sum::<f64>() / m
    });
    let se = Mat::from_fn(r, c, |i, j| {
        let var = samples
            .iter()
            .map(|s| (s[(i, j)] - mean[(i, j)]).powi(2))
            .sum::<f64>()
            / (m - 1.0);
        (var / m).sqrt()
    });
    (mean, se)
}

/// `|mean − exact| ≤ k·se + slack` entrywise.
fn assert_within(
    what: &str,
    mean: &Mat<f64>,
    se: &Mat<f64>,
    exact: &Mat<f64>,
    k: f64,
    slack: Option<&Mat<f64>>,
) {
    for i in 0..exact.nrows() {
        for j in 0..exact.ncols() {
            let err = (mean[(i, j)] - exact[(i, j)]).abs();
            let extra = slack.map_or(0.0, |s| s[(i, j)].abs());
            assert!(
                err <= k * se[(i, j)] + extra,
                "{what}: entry ({i}, {j}) estimate {} vs exact {} is {:.2} standard errors off \
                 (se {:e}, slack {extra:e})\nmean {mean:?}\nexact {exact:?}\nse {se:?}",
                mean[(i, j)],
                exact[(i, j)],
                err / se[(i, j)],
                se[(i, j)],
            );
        }
    }
}

fn exact_jacobian(case: &Case) -> Mat<f64> {
    case.lqr
        .exact_jacobian(&case.policy, Horizon::Finite(case.lqr.horizon()))
        .unwrap()
}

/// Squares of a matrix's entries.
fn squared(m: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)].powi(2))
}

/// `√pooled / M`: the standard error of a mean over `M` datasets from the sum of the
/// per-dataset squared standard errors.
fn pooled_se(pooled_var: &Mat<f64>, m: usize) -> Mat<f64> {
    Mat::from_fn(pooled_var.nrows(), pooled_var.ncols(), |i, j| {
        pooled_var[(i, j)].sqrt() / m as f64
    })
}

#[test]
fn reinforce_and_gpomdp_are_unbiased_on_random_lqrs() {
    // 4 cases × 40 datasets × 600 episodes × 10 steps = 9.6e5 steps; R and G share datasets.
    let (m, n_episodes, horizon) = (40, 600, 10);
    let estimators = [Estimator::Reinforce, Estimator::Gpomdp];
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0001);
    let mut cases: Vec<Case> = (1..4)
        .map(|n| diagonal_case(&mut rng, n, horizon))
        .collect();
    cases.push(full_gain_case(&mut rng, horizon));
    for (c, case) in cases.iter().enumerate() {
        let exact = exact_jacobian(case);
        let mut samples = vec![Vec::new(); estimators.len()];
        let mut pooled_var = vec![Mat::<f64>::zeros(exact.nrows(), exact.ncols()); 2];
        for k in 0..m as u64 {
            let data = case
                .lqr
                .simulate(&case.policy, n_episodes, 1000 * c as u64 + k)
                .unwrap();
            for (e, &estimator) in estimators.iter().enumerate() {
                let est = estimate(estimator, &data, &case.policy, case.lqr.gamma()).unwrap();
                pooled_var[e] += squared(est.stderr.as_ref().unwrap());
                samples[e].push(est.jacobian);
            }
        }
        for (e, &estimator) in estimators.iter().enumerate() {
            let (mean, between_se) = mean_and_se(&samples[e]);
            // Standard error of the mean over M datasets from the estimator's own stderr.
            let pooled_se = pooled_se(&pooled_var[e], m);
            let what = format!("{estimator} on {}", case.name);
            assert_within(&what, &mean, &pooled_se, &exact, 4.0, None);
            // The reported stderr matches the spread across datasets (39 degrees of freedom:
            // the ratio's relative sd is about 11 %).
            for i in 0..exact.nrows() {
                for j in 0..exact.ncols() {
                    let ratio = between_se[(i, j)] / pooled_se[(i, j)];
                    assert!((0.6..1.5).contains(&ratio), "{what}: stderr ratio {ratio}");
                }
            }
        }
    }
}

/// Split-half jackknife of each estimator on `m` datasets of `2·half` episodes (the halves
/// simulated independently, shared by the estimators): per estimator, the mean of the
/// bias-corrected estimates and its standard error.
fn jackknifed(
    case: &Case,
    estimators: &[Estimator],
    m: usize,
    half: usize,
    seed: u64,
) -> Vec<(Mat<f64>, Mat<f64>)> {
    let gamma = case.lqr.gamma();
    let mut corrected = vec![Vec::new(); estimators.len()];
    let mut pooled_var: Vec<Option<Mat<f64>>> = vec![None; estimators.len()];
    for k in 0..m as u64 {
        let a = case.lqr.simulate(&case.policy, half, seed + 2 * k).unwrap();
        let b = case
            .lqr
            .simulate(&case.policy, half, seed + 2 * k + 1)
            .unwrap();
        let both = concat(&a, &b);
        for (e, &estimator) in estimators.iter().enumerate() {
            let full = estimate(estimator, &both, &case.policy, gamma).unwrap();
            let ja = jacobian(estimator, &a, &case.policy, gamma).unwrap();
            let jb = jacobian(estimator, &b, &case.policy, gamma).unwrap();
            corrected[e].push(2.0 * &full.jacobian - 0.5 * (&ja + &jb));
            let v = squared(full.stderr.as_ref().unwrap());
            pooled_var[e] = Some(match pooled_var[e].take() {
                None => v,
                Some(p) => p + v,
            });
        }
    }
    corrected
        .iter()
        .zip(pooled_var)
        .map(|(samples, pooled)| {
            let (mean, between_se) = mean_and_se(samples);
            let pooled_se = pooled_se(&pooled.unwrap(), m);
            // The jackknife adds O(1/N) to the variance and M is small: use the larger of the
            // pooled (per-episode) and between-dataset standard errors.
            let se = Mat::from_fn(mean.nrows(), mean.ncols(), |i, j| {
                pooled_se[(i, j)].max(between_se[(i, j)])
            });
            (mean, se)
        })
        .collect()
}

#[test]
fn baseline_estimators_are_unbiased_up_to_their_one_over_n_bias() {
    // 3 cases × 12 datasets × 4000 episodes × 10 steps = 1.44e6 steps; RB and GB share data.
    let (m, half, horizon) = (12, 2000, 10);
    let estimators = [Estimator::ReinforceBaseline, Estimator::GpomdpBaseline];
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0002);
    let cases = [
        diagonal_case(&mut rng, 1, horizon),
        diagonal_case(&mut rng, 2, horizon),
        full_gain_case(&mut rng, horizon),
    ];
    for (c, case) in cases.iter().enumerate() {
        let exact = exact_jacobian(case);
        let seed = 10_000 * (c as u64 + 1);
        let results = jackknifed(case, &estimators, m, half, seed);
        for (estimator, (mean, se)) in estimators.iter().zip(&results) {
            let what = format!("jackknifed {estimator} on {}", case.name);
            assert_within(&what, mean, se, &exact, 4.0, None);
        }
    }
}

#[test]
fn enac_converges_to_the_population_least_squares_slope() {
    // 10 datasets × 4000 episodes × (10 + 20 + 10) steps = 1.6e6 steps.
    let (m, half, horizon) = (10, 2000, 10);
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0003);
    let cases = [
        diagonal_case(&mut rng, 2, horizon),
        // General A with a diagonal gain: x* is neither F⁻¹∇J nor anything simpler (§3).
        strongly_coupled_diagonal_gain_case(),
        full_gain_case(&mut rng, horizon),
    ];
    for (c, case) in cases.iter().enumerate() {
        let target = case.lqr.enac_target(&case.policy).unwrap();
        let seed = 20_000 * (c as u64 + 1);
        let (mean, se) = jackknifed(case, &[Estimator::Enac], m, half, seed).remove(0);
        assert_within(
            &format!("jackknifed eNAC on {}", case.name),
            &mean,
            &se,
            &target,
            4.0,
            None,
        );
        if c == 1 {
            // The test has the power to tell x* from F_γ⁻¹∇J where they differ (docs/method.md §3).
            let fisher = case.lqr.discounted_fisher(&case.policy).unwrap();
            let natural = fisher.llt(Side::Lower).unwrap().solve(exact_jacobian(case));
            let z = (0..natural.nrows())
                .flat_map(|i| (0..natural.ncols()).map(move |j| (i, j)))
                .map(|(i, j)| (mean[(i, j)] - natural[(i, j)]).abs() / se[(i, j)])
                .fold(0.0, f64::max);
            assert!(z > 8.0, "eNAC is only {z:.1} standard errors from F⁻¹∇J");
        }
    }
}

#[test]
fn enac_on_the_paper_lqr_estimates_the_natural_gradient() {
    // 2-D paper LQR (A = B = I, γ = 0.9, T = 50, s0 = −10), expert for ω = (0.3, 0.7):
    // eNAC → F_γ⁻¹ ∇J^T up to O(γ^T). 8 datasets × 2000 episodes × 50 steps = 8e5 steps.
    let lqr = Lqr::paper(2).unwrap();
    let policy = lqr.expert_policy(&[0.3, 0.7], 1.0).unwrap();
    let fisher = lqr.discounted_fisher(&policy).unwrap();
    let grad = lqr
        .exact_jacobian(&policy, Horizon::Finite(lqr.horizon()))
        .unwrap();
    let natural = fisher.llt(Side::Lower).unwrap().solve(&grad);
    let target = lqr.enac_target(&policy).unwrap();
    // The O(γ^T) gap between x* and F_γ⁻¹∇J is small at T = 50.
    let gap = &target - &natural;
    for i in 0..2 {
        for j in 0..2 {
            assert!(
                gap[(i, j)].abs() <= 1e-2 * natural[(i, j)].abs(),
                "x* − F⁻¹∇J = {gap:?} vs {natural:?}"
            );
        }
    }
    let case = Case {
        name: "2-D paper LQR".into(),
        lqr,
        policy,
    };
    let (mean, se) = jackknifed(&case, &[Estimator::Enac], 8, 1000, 777).remove(0);
    assert_within(
        "jackknifed eNAC vs F_γ⁻¹∇J",
        &mean,
        &se,
        &natural,
        4.0,
        Some(&gap),
    );
}
