//! Estimators against a textbook implementation, linearity in the reward, error cases.

use faer::Mat;
use faer::linalg::solvers::{DenseSolveCore, SolveLstsq};
use girl_gradient::{
    DatasetFeatures, DoubleDouble, Estimator, GradientError, Quantity, RewardLinearForm,
    StepRewards, Workspace, estimate, estimate_with_rewards, jacobian, jacobian_with_rewards,
};
use girl_mdp::{ActionSampler, Dataset, DatasetBuilder, Episode};
use girl_policy::{DifferentiablePolicy, GaussianPolicy, MeanModel};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random Gaussian policy and a dataset of `n_episodes` episodes of random lengths in
/// `1..=max_len`, actions drawn from the policy, states and features uniform.
fn random_problem(
    seed: u64,
    n: usize,
    m: usize,
    q: usize,
    n_episodes: usize,
    max_len: usize,
    diagonal: bool,
) -> (Dataset<'static>, GaussianPolicy) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let policy = if diagonal {
        assert_eq!(n, m);
        let theta = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        GaussianPolicy::isotropic(MeanModel::Diagonal { dim: n }, theta, 0.7).unwrap()
    } else {
        let theta = (0..n * m).map(|_| rng.random_range(-1.0..1.0)).collect();
        // Σ = B Bᵀ + 0.3 I.
        let b: Vec<f64> = (0..m * m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut cov = vec![0.0; m * m];
        for i in 0..m {
            for j in 0..m {
                cov[i * m + j] = (0..m).map(|k| b[i * m + k] * b[j * m + k]).sum();
            }
            cov[i * m + i] += 0.3;
        }
        GaussianPolicy::new(
            MeanModel::Linear {
                state_dim: n,
                action_dim: m,
            },
            theta,
            cov,
        )
        .unwrap()
    };
    let mut builder = DatasetBuilder::new(n, m, q);
    let (mut s, mut a, mut f) = (vec![0.0; n], vec![0.0; m], vec![0.0; q]);
    for _ in 0..n_episodes {
        let len = rng.random_range(1..=max_len);
        for _ in 0..len {
            s.iter_mut().for_each(|x| *x = rng.random_range(-2.0..2.0));
            policy.sample_action(&s, &mut rng, &mut a);
            f.iter_mut().for_each(|x| *x = rng.random_range(-3.0..3.0));
            builder.push_step(&s, &a, &f).unwrap();
        }
        builder.end_episode(false).unwrap();
    }
    (builder.build().unwrap(), policy)
}

// ---------------------------------------------------------------------------------------------
// Textbook implementation: every quantity recomputed from scratch, per episode, with `powi`.
// ---------------------------------------------------------------------------------------------

/// Per step of one episode: scores `g_t` and features `φ(t)`.
type EpisodeSteps = (Vec<Vec<f64>>, Vec<Vec<f64>>);

/// Scores `g_t` and features `φ(t)` of every step of every episode.
fn steps(data: &Dataset, policy: &GaussianPolicy) -> Vec<EpisodeSteps> {
    (0..data.n_episodes())
        .map(|i| {
            let e = data.episode(i);
            let g = (0..e.len())
                .map(|t| {
                    let mut g = vec![0.0; policy.n_params()];
                    policy.score(e.state(t), e.action(t), &mut g);
                    g
                })
                .collect();
            let phi = (0..e.len()).map(|t| e.features(t).to_vec()).collect();
            (g, phi)
        })
        .collect()
}

/// `S_t = Σ_{k≤t} g_k`, summed afresh.
fn running_score(g: &[Vec<f64>], t: usize) -> Vec<f64> {
    (0..g[0].len())
        .map(|p| (0..=t).map(|k| g[k][p]).sum())
        .collect()
}

/// Per-episode contributions `c_i` (`d × q` nested vectors) of R, RB, G, GB (docs/method.md §3).
fn textbook_contributions(
    estimator: Estimator,
    data: &Dataset,
    policy: &GaussianPolicy,
    gamma: f64,
) -> Vec<Vec<Vec<f64>>> {
    let eps = steps(data, policy);
    let (d, q) = (policy.n_params(), data.feature_dim());
    let ret = |phi: &[Vec<f64>], r: usize| -> f64 {
        (0..phi.len())
            .map(|t| gamma.powi(t as i32) * phi[t][r])
            .sum()
    };
    match estimator {
        Estimator::Reinforce | Estimator::ReinforceBaseline => {
            let mut b = vec![vec![0.0; q]; d];
            if estimator == Estimator::ReinforceBaseline {
                for p in 0..d {
                    for r in 0..q {
                        let num: f64 = eps
                            .iter()
                            .map(|(g, phi)| running_score(g, g.len() - 1)[p].powi(2) * ret(phi, r))
                            .sum();
                        let den: f64 = eps
                            .iter()
                            .map(|(g, _)| running_score(g, g.len() - 1)[p].powi(2))
                            .sum();
                        b[p][r] = if den == 0.0 { 0.0 } else { num / den };
                    }
                }
            }
            eps.iter()
                .map(|(g, phi)| {
                    let s = running_score(g, g.len() - 1);
                    (0..d)
                        .map(|p| (0..q).map(|r| s[p] * (ret(phi, r) - b[p][r])).collect())
                        .collect()
                })
                .collect()
        }
        Estimator::Gpomdp | Estimator::GpomdpBaseline => {
            let t_max = eps.iter().map(|(g, _)| g.len()).max().unwrap();
            let mut b = vec![vec![vec![0.0; q]; d]; t_max];
            if estimator == Estimator::GpomdpBaseline {
                for t in 0..t_max {
                    let reach: Vec<_> = eps.iter().filter(|(g, _)| g.len() > t).collect();
                    for p in 0..d {
                        for r in 0..q {
                            let num: f64 = reach
                                .iter()
                                .map(|(g, phi)| {
                                    running_score(g, t)[p].powi(2)
                                        * gamma.powi(t as i32)
                                        * phi[t][r]
                                })
                                .sum();
                            let den: f64 = reach
                                .iter()
                                .map(|(g, _)| running_score(g, t)[p].powi(2))
                                .sum();
                            b[t][p][r] = if den == 0.0 { 0.0 } else { num / den };
                        }
                    }
                }
            }
            eps.iter()
                .map(|(g, phi)| {
                    (0..d)
                        .map(|p| {
                            (0..q)
                                .map(|r| {
                                    (0..g.len())
                                        .map(|t| {
                                            running_score(g, t)[p]
                                                * (gamma.powi(t as i32) * phi[t][r] - b[t][p][r])
                                        })
                                        .sum()
                                })
                                .collect()
                        })
                        .collect()
                })
                .collect()
        }
        Estimator::Enac => unreachable!("eNAC has no per-episode contributions"),
    }
}

/// The eNAC design `Ψ` (`N × (d+1)`) and targets `R` (`N × q`).
fn enac_design(data: &Dataset, policy: &GaussianPolicy, gamma: f64) -> (Mat<f64>, Mat<f64>) {
    let eps = steps(data, policy);
    let (n, d, q) = (eps.len(), policy.n_params(), data.feature_dim());
    let psi = Mat::from_fn(n, d + 1, |i, p| {
        if p == d {
            1.0
        } else {
            let g = &eps[i].0;
            (0..g.len()).map(|t| gamma.powi(t as i32) * g[t][p]).sum()
        }
    });
    let ret = Mat::from_fn(n, q, |i, r| {
        let phi = &eps[i].1;
        (0..phi.len())
            .map(|t| gamma.powi(t as i32) * phi[t][r])
            .sum()
    });
    (psi, ret)
}

/// Textbook D: mean of contributions, or eNAC by QR least squares on Ψ.
fn textbook_jacobian(
    estimator: Estimator,
    data: &Dataset,
    policy: &GaussianPolicy,
    gamma: f64,
) -> Mat<f64> {
    let (d, q) = (policy.n_params(), data.feature_dim());
    if estimator == Estimator::Enac {
        let (psi, ret) = enac_design(data, policy, gamma);
        let x = psi.qr().solve_lstsq(&ret);
        return Mat::from_fn(d, q, |p, r| x[(p, r)]);
    }
    let c = textbook_contributions(estimator, data, policy, gamma);
    let n = c.len() as f64;
    Mat::from_fn(d, q, |p, r| c.iter().map(|ci| ci[p][r]).sum::<f64>() / n)
}

fn max_abs(m: &Mat<f64>) -> f64 {
    let mut x = 0.0f64;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            x = x.max(m[(i, j)].abs());
        }
    }
    x
}

/// `‖a − b‖_max ≤ tol · max(‖b‖_max, floor)`.
fn assert_close(a: &Mat<f64>, b: &Mat<f64>, tol: f64, floor: f64, what: &str) {
    assert_eq!(
        (a.nrows(), a.ncols()),
        (b.nrows(), b.ncols()),
        "{what}: shapes"
    );
    let diff = max_abs(&(a - b));
    let scale = max_abs(b).max(floor);
    assert!(
        diff <= tol * scale,
        "{what}: max difference {diff:e} > {tol:e} × {scale:e}\n{a:?}\nvs\n{b:?}"
    );
}

fn config(seed: u64, cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        ..ProptestConfig::default()
    }
}

/// Linear combination `Σ_r w_r φ_r(t)` of the dataset's features, as a 1-D reward.
struct Combined<'a>(&'a [f64]);

impl StepRewards for Combined<'_> {
    fn dim(&self) -> usize {
        1
    }
    fn rewards(&self, episode: &Episode<'_>, t: usize, out: &mut [f64]) {
        out[0] = episode
            .features(t)
            .iter()
            .zip(self.0)
            .map(|(f, w)| f * w)
            .sum();
    }
}

proptest! {
    #![proptest_config(config(0x6172_6c31, 24))]

    /// All five estimators match the textbook per-episode implementation on variable-length
    /// episodes, for full and diagonal gains; `estimate` matches `jacobian`.
    #[test]
    fn estimators_match_textbook_on_variable_length_episodes(
        seed in any::<u64>(),
        n in 1usize..4,
        m in 1usize..3,
        q in 1usize..4,
        n_episodes in 2usize..16,
        max_len in 1usize..9,
        diagonal in any::<bool>(),
        gamma in prop_oneof![Just(1.0), 0.5f64..1.0],
    ) {
        let m = if diagonal { n } else { m };
        let (data, policy) = random_problem(seed, n, m, q, n_episodes, max_len, diagonal);
        let mut ws = Workspace::new();
        for estimator in Estimator::ALL {
            // The textbook eNAC (QR least squares) needs a full-rank design: N > d + 1.
            if estimator == Estimator::Enac && n_episodes <= policy.n_params() + 1 {
                continue;
            }
            let expected = textbook_jacobian(estimator, &data, &policy, gamma);
            let fast = jacobian(estimator, &data, &policy, gamma).unwrap();
            let reused = ws.jacobian(estimator, &data, &policy, gamma, &DatasetFeatures::of(&data)).unwrap();
            let full = estimate(estimator, &data, &policy, gamma).unwrap();
            // eNAC goes through the normal equations (conditioning squared) vs QR here.
            let tol = if estimator == Estimator::Enac { 1e-8 } else { 1e-12 };
            assert_close(&fast, &expected, tol, 1e-12, estimator.long_name());
            assert_close(&reused, &fast, 0.0, 1.0, "workspace reuse");
            assert_close(&full.jacobian, &fast, 1e-12, 1e-12, "estimate vs jacobian");
            // The estimator as a linear form in the rewards (built from its formula, not from
            // the pass) gives the same D.
            let form = RewardLinearForm::new(estimator, &data, &policy, gamma).unwrap();
            assert_close(&form.jacobian(&data), &expected, tol, 1e-12, "linear form");
            prop_assert_eq!(full.n_episodes, n_episodes);
            prop_assert_eq!(full.estimator, estimator);
        }
    }

    /// The estimate for the reward `Σ_r w_r φ_r` equals `D w`.
    #[test]
    fn estimates_are_linear_in_the_reward(
        seed in any::<u64>(),
        n in 1usize..4,
        q in 1usize..5,
        n_episodes in 2usize..15,
        w in proptest::collection::vec(-2.0f64..2.0, 4),
    ) {
        let (data, policy) = random_problem(seed, n, n, q, n_episodes, 6, true);
        let w = &w[..q];
        for estimator in Estimator::ALL {
            let d = jacobian(estimator, &data, &policy, 0.9).unwrap();
            let dw = &d * Mat::from_fn(q, 1, |r, _| w[r]);
            let direct = jacobian_with_rewards(estimator, &data, &policy, 0.9, &Combined(w)).unwrap();
            // Scale: the size of the terms being combined.
            let scale: f64 = (0..q).map(|r| w[r].abs() * (0..d.nrows()).map(|p| d[(p, r)].abs()).fold(0.0, f64::max)).sum();
            let diff = max_abs(&(&direct - &dw));
            prop_assert!(diff <= 1e-12 * scale.max(1e-300) + 1e-14, "{}: {diff:e} vs scale {scale:e}", estimator);
        }
    }
}

/// `estimate`'s D, standard errors and covariances against the textbook contributions.
fn check_estimate_against_textbook(
    estimator: Estimator,
    data: &Dataset,
    policy: &GaussianPolicy,
    gamma: f64,
) {
    let c = textbook_contributions(estimator, data, policy, gamma);
    let (n, d, q) = (c.len(), policy.n_params(), data.feature_dim());
    let nf = n as f64;
    let mean = |p: usize, r: usize| c.iter().map(|ci| ci[p][r]).sum::<f64>() / nf;
    let est = estimate(estimator, data, policy, gamma).unwrap();
    let expected_d = Mat::from_fn(d, q, &mean);
    assert_close(&est.jacobian, &expected_d, 1e-11, 1e-12, "estimate's D");
    let stderr = est.stderr.as_ref().expect("N ≥ 2");
    let cov = est.covariance.as_ref().expect("N ≥ 2");
    assert_eq!(cov.len(), q);
    for r in 0..q {
        let expected_cov = Mat::from_fn(d, d, |a, b| {
            let (ma, mb) = (mean(a, r), mean(b, r));
            c.iter()
                .map(|ci| (ci[a][r] - ma) * (ci[b][r] - mb))
                .sum::<f64>()
                / (nf - 1.0)
        });
        assert_close(&cov[r], &expected_cov, 1e-11, 1e-12, "covariance");
        for p in 0..d {
            let se = (expected_cov[(p, p)] / nf).sqrt();
            assert!((stderr[(p, r)] - se).abs() <= 1e-11 * se.max(1e-12));
        }
    }
}

#[test]
fn wide_problems_take_gb_blocked_products_and_match_the_textbook() {
    // max(d, q) > 8: GB's traversal uses blocked matrix products instead of register lanes
    // (d = 12 with q = 3; d = 2 with q = 10), on variable-length episodes.
    for (n, m, q) in [(3, 4, 3), (2, 1, 10)] {
        let (data, policy) = random_problem(17, n, m, q, 40, 9, false);
        assert!(policy.n_params().max(q) > 8);
        let gamma = 0.95;
        for estimator in [Estimator::Gpomdp, Estimator::GpomdpBaseline] {
            let expected = textbook_jacobian(estimator, &data, &policy, gamma);
            let fast = jacobian(estimator, &data, &policy, gamma).unwrap();
            assert_close(&fast, &expected, 1e-11, 1e-12, estimator.long_name());
            check_estimate_against_textbook(estimator, &data, &policy, gamma);
        }
    }
}

/// The linear form evaluates the reward `Σ_r w_r φ_r` error-free up to double-double rounding:
/// it equals `Σ_r w_r ĝ(φ_r)` (each `ĝ(φ_r)` unrounded) to ~1e-28 of the entries, where the
/// estimators' plain passes agree only to ~1e-16.
#[test]
fn linear_form_evaluates_combined_rewards_in_double_double() {
    let (data, policy) = random_problem(11, 3, 3, 4, 40, 30, true);
    let w = [0.37, -1.21, 0.055, 2.3];
    let d = policy.n_params();
    for estimator in Estimator::ALL {
        let form = RewardLinearForm::new(estimator, &data, &policy, 0.95).unwrap();
        let mut combined = vec![DoubleDouble::ZERO; d];
        let mut column = vec![DoubleDouble::ZERO; d];
        let mut scale = 0.0f64;
        for (r, &wr) in w.iter().enumerate() {
            form.evaluate(
                &data,
                |ep, t| DoubleDouble::from_f64(ep.features(t)[r]),
                &mut column,
            );
            for (c, g) in combined.iter_mut().zip(&column) {
                *c = *c + g.mul_f64(wr);
                scale = scale.max((g.to_f64() * wr).abs());
            }
        }
        let mut direct = vec![DoubleDouble::ZERO; d];
        let c = form.evaluate(
            &data,
            |ep, t| DoubleDouble::dot(ep.features(t), &w),
            &mut direct,
        );
        for (a, b) in direct.iter().zip(&combined) {
            let diff = (*a + b.mul_f64(-1.0)).to_f64().abs();
            assert!(
                diff <= 1e-26 * scale,
                "{estimator:?}: {diff:e} vs scale {scale:e}"
            );
        }
        let half_norm: f64 = 0.5 * direct.iter().map(|g| g.to_f64().powi(2)).sum::<f64>();
        assert!(
            (c - half_norm).abs() <= 1e-15 * half_norm,
            "{estimator:?}: objective"
        );
    }
}

#[test]
fn standard_errors_match_the_textbook_contributions() {
    let (data, policy) = random_problem(7, 2, 2, 3, 9, 7, false);
    let gamma = 0.95;
    for estimator in Estimator::ALL {
        if estimator == Estimator::Enac {
            continue;
        }
        check_estimate_against_textbook(estimator, &data, &policy, gamma);
        let est = estimate(estimator, &data, &policy, gamma).unwrap();
        assert!(est.warnings.is_empty(), "{:?}", est.warnings);
    }
}

#[test]
fn enac_standard_errors_match_ordinary_least_squares() {
    let (data, policy) = random_problem(11, 2, 2, 2, 40, 6, false);
    let gamma = 0.9;
    let (psi, ret) = enac_design(&data, &policy, gamma);
    let (n, k) = (psi.nrows(), psi.ncols());
    let d = k - 1;
    let x = psi.qr().solve_lstsq(&ret);
    let resid = &ret - &psi * &x;
    let inv = (psi.transpose() * &psi)
        .llt(faer::Side::Lower)
        .unwrap()
        .inverse();
    let est = estimate(Estimator::Enac, &data, &policy, gamma).unwrap();
    assert!(est.warnings.is_empty(), "{:?}", est.warnings);
    let stderr = est.stderr.unwrap();
    let cov = est.covariance.unwrap();
    for r in 0..ret.ncols() {
        let rss: f64 = (0..n).map(|i| resid[(i, r)].powi(2)).sum();
        let s2 = rss / (n - k) as f64;
        for p in 0..d {
            let se = (s2 * inv[(p, p)]).sqrt();
            assert!(
                (stderr[(p, r)] - se).abs() <= 1e-8 * se,
                "{} vs {se}",
                stderr[(p, r)]
            );
        }
        let expected = Mat::from_fn(d, d, |a, b| n as f64 * s2 * inv[(a, b)]);
        assert_close(&cov[r], &expected, 1e-8, 0.0, "eNAC covariance");
    }
}

#[test]
fn enac_with_fewer_episodes_than_parameters_uses_the_pseudo_inverse() {
    // d = 6 parameters, 4 episodes: Ψ has rank 4 < d + 1.
    let (data, policy) = random_problem(5, 3, 2, 2, 4, 5, false);
    let gamma = 0.9;
    let est = estimate(Estimator::Enac, &data, &policy, gamma).unwrap();
    assert!(est.stderr.is_none() && est.covariance.is_none());
    assert_eq!(est.warnings.len(), 2, "{:?}", est.warnings);
    assert!(
        est.jacobian
            .col_iter()
            .all(|c| c.iter().all(|v| v.is_finite()))
    );
    // The pseudo-inverse solution interpolates the returns: Ψ x = R (with the fitted baseline,
    // recovered here as the mean residual, since Ψ x = R exactly implies it).
    let (psi, ret) = enac_design(&data, &policy, gamma);
    let fast = jacobian(Estimator::Enac, &data, &policy, gamma).unwrap();
    assert_close(&fast, &est.jacobian, 1e-12, 1e-12, "fast vs estimate");
    let mut ws = Workspace::new();
    let _ = ws.jacobian(
        Estimator::Enac,
        &data,
        &policy,
        gamma,
        &DatasetFeatures::of(&data),
    );
    for r in 0..ret.ncols() {
        let fitted: Vec<f64> = (0..psi.nrows())
            .map(|i| {
                (0..psi.ncols() - 1)
                    .map(|p| psi[(i, p)] * fast[(p, r)])
                    .sum()
            })
            .collect();
        let baseline = ret[(0, r)] - fitted[0];
        for i in 0..psi.nrows() {
            let err = (ret[(i, r)] - fitted[i] - baseline).abs();
            assert!(
                err <= 1e-8 * ret[(i, r)].abs().max(1.0),
                "episode {i}: {err:e}"
            );
        }
    }
}

#[test]
fn one_episode() {
    let (data, policy) = random_problem(3, 2, 2, 2, 1, 6, true);
    for estimator in [Estimator::ReinforceBaseline, Estimator::GpomdpBaseline] {
        let expected = GradientError::TooFewEpisodes {
            estimator,
            n_episodes: 1,
        };
        assert_eq!(
            jacobian(estimator, &data, &policy, 0.9),
            Err(expected.clone())
        );
        assert_eq!(
            estimate(estimator, &data, &policy, 0.9),
            Err(expected.clone())
        );
        assert!(expected.to_string().contains("at least 2 episodes"));
    }
    for estimator in [Estimator::Reinforce, Estimator::Gpomdp] {
        let est = estimate(estimator, &data, &policy, 0.9).unwrap();
        let expected = textbook_jacobian(estimator, &data, &policy, 0.9);
        assert_close(
            &est.jacobian,
            &expected,
            1e-12,
            1e-12,
            estimator.long_name(),
        );
        assert!(est.stderr.is_none() && est.covariance.is_none());
        assert_eq!(est.warnings.len(), 1);
    }
    // eNAC with one episode: the minimum-norm-type solution interpolates the single return.
    let est = estimate(Estimator::Enac, &data, &policy, 0.9).unwrap();
    assert!(est.stderr.is_none() && !est.warnings.is_empty());
    assert!(
        est.jacobian
            .col_iter()
            .all(|c| c.iter().all(|v| v.is_finite()))
    );
}

#[test]
fn invalid_arguments_are_typed_errors() {
    let (data, policy) = random_problem(1, 2, 2, 3, 4, 5, true);
    for gamma in [0.0, -0.5, 1.0 + 1e-12, f64::NAN, f64::INFINITY] {
        for estimator in Estimator::ALL {
            assert!(matches!(
                jacobian(estimator, &data, &policy, gamma),
                Err(GradientError::InvalidParameter(p)) if p.name == "gamma"
            ));
        }
    }
    assert!(jacobian(Estimator::Gpomdp, &data, &policy, 1.0).is_ok());

    let wrong_state = GaussianPolicy::isotropic(
        MeanModel::Linear {
            state_dim: 3,
            action_dim: 2,
        },
        vec![0.0; 6],
        1.0,
    )
    .unwrap();
    assert_eq!(
        jacobian(Estimator::Reinforce, &data, &wrong_state, 0.9),
        Err(GradientError::DimensionMismatch {
            what: "policy state dimension",
            expected: 2,
            found: 3
        })
    );
    let wrong_action = GaussianPolicy::isotropic(
        MeanModel::Linear {
            state_dim: 2,
            action_dim: 1,
        },
        vec![0.0; 2],
        1.0,
    )
    .unwrap();
    assert!(matches!(
        estimate(Estimator::Enac, &data, &wrong_action, 0.9),
        Err(GradientError::DimensionMismatch {
            what: "policy action dimension",
            ..
        })
    ));
    assert!(matches!(
        jacobian_with_rewards(
            Estimator::Gpomdp,
            &data,
            &policy,
            0.9,
            &DatasetFeatures::new(2)
        ),
        Err(GradientError::DimensionMismatch {
            what: "reward feature dimension",
            expected: 3,
            found: 2
        })
    ));
    let mut ws = Workspace::new();
    let mut out = Mat::zeros(2, 2);
    assert!(matches!(
        ws.jacobian_into(
            Estimator::GpomdpBaseline,
            &data,
            &policy,
            0.9,
            &DatasetFeatures::of(&data),
            out.as_mut()
        ),
        Err(GradientError::DimensionMismatch {
            what: "output columns",
            ..
        })
    ));
    let mut out = Mat::zeros(2, 3);
    ws.jacobian_into(
        Estimator::GpomdpBaseline,
        &data,
        &policy,
        0.9,
        &DatasetFeatures::of(&data),
        out.as_mut(),
    )
    .unwrap();
    assert_eq!(
        out,
        jacobian(Estimator::GpomdpBaseline, &data, &policy, 0.9).unwrap()
    );
}

/// A reward that is NaN at one step.
struct Poisoned {
    episode_len_marker: usize,
}

impl StepRewards for Poisoned {
    fn dim(&self) -> usize {
        2
    }
    fn rewards(&self, episode: &Episode<'_>, t: usize, out: &mut [f64]) {
        out[0] = 1.0;
        out[1] = if episode.len() == self.episode_len_marker && t == 2 {
            f64::NAN
        } else {
            0.5
        };
    }
}

#[test]
fn non_finite_scores_and_rewards_name_episode_and_step() {
    // Episode lengths 2, 4, 3: the reward is NaN at episode 1, step 2.
    let mut b = DatasetBuilder::new(1, 1, 1);
    for (len, big_at) in [(2, None), (4, Some(1)), (3, None)] {
        for t in 0..len {
            let s = if Some(t) == big_at { 1e200 } else { 1.0 };
            let a = if Some(t) == big_at { -1e200 } else { 0.5 };
            b.push_step(&[s], &[a], &[1.0]).unwrap();
        }
        b.end_episode(false).unwrap();
    }
    let data = b.build().unwrap();
    let policy = GaussianPolicy::isotropic(MeanModel::Diagonal { dim: 1 }, vec![1.0], 1.0).unwrap();
    for estimator in Estimator::ALL {
        // The score s (a − θ s) at episode 1, step 1 overflows to −∞.
        assert!(matches!(
            jacobian(estimator, &data, &policy, 0.9),
            Err(GradientError::NonFinite {
                quantity: Quantity::Score,
                episode: 1,
                step: 1,
                component: 0,
                ..
            })
        ));
    }
    // A finite dataset with a poisoned reward source.
    let mut b = DatasetBuilder::new(1, 1, 1);
    for len in [3, 4, 3] {
        for _ in 0..len {
            b.push_step(&[0.3], &[0.1], &[1.0]).unwrap();
        }
        b.end_episode(false).unwrap();
    }
    let data = b.build().unwrap();
    for estimator in Estimator::ALL {
        let err = estimate_with_rewards(
            estimator,
            &data,
            &policy,
            0.9,
            &Poisoned {
                episode_len_marker: 4,
            },
        )
        .unwrap_err();
        assert!(
            matches!(
                err,
                GradientError::NonFinite {
                    quantity: Quantity::Reward,
                    episode: 1,
                    step: 2,
                    component: 1,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(err.to_string().contains("episode 1, step 2"));
    }
}

#[test]
fn workspace_reuse_across_shapes_gives_fresh_results() {
    let mut ws = Workspace::new();
    let problems = [
        random_problem(21, 3, 3, 4, 8, 9, true),
        random_problem(22, 1, 1, 2, 5, 3, true),
        random_problem(23, 2, 3, 1, 6, 12, false),
    ];
    for _ in 0..2 {
        for (data, policy) in &problems {
            for estimator in Estimator::ALL {
                let fresh = jacobian(estimator, data, policy, 0.8).unwrap();
                let reused = ws
                    .jacobian(estimator, data, policy, 0.8, &DatasetFeatures::of(data))
                    .unwrap();
                assert_eq!(fresh, reused, "{estimator}");
                let e1 = estimate(estimator, data, policy, 0.8).unwrap();
                let e2 = ws
                    .estimate(estimator, data, policy, 0.8, &DatasetFeatures::of(data))
                    .unwrap();
                assert_eq!(e1, e2, "{estimator}");
            }
        }
    }
}

#[test]
fn estimators_without_signal_in_a_component_give_zero() {
    // State component 1 is always 0: the score's component 1 vanishes, so row 1 of D is 0 and
    // the RB/GB baselines hit their 0/0 case.
    let mut b = DatasetBuilder::new(2, 2, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for len in [3, 5, 4, 1] {
        for _ in 0..len {
            let s = [rng.random_range(-1.0..1.0), 0.0];
            let a = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let f = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            b.push_step(&s, &a, &f).unwrap();
        }
        b.end_episode(false).unwrap();
    }
    let data = b.build().unwrap();
    let policy =
        GaussianPolicy::isotropic(MeanModel::Diagonal { dim: 2 }, vec![-0.5, 0.3], 1.0).unwrap();
    for estimator in Estimator::ALL {
        let est = estimate(estimator, &data, &policy, 0.9).unwrap();
        let scale = max_abs(&est.jacobian);
        for r in 0..2 {
            assert!(est.jacobian[(1, r)].abs() <= 1e-12 * scale, "{estimator}");
            assert!(est.jacobian[(0, r)] != 0.0);
        }
        if estimator == Estimator::Enac {
            // Ψ has a zero column: compare row 0 with the least-squares solve without it.
            let (psi, ret) = enac_design(&data, &policy, 0.9);
            let reduced = Mat::from_fn(psi.nrows(), 2, |i, j| psi[(i, if j == 0 { 0 } else { 2 })]);
            let x = reduced.qr().solve_lstsq(&ret);
            for r in 0..2 {
                assert!((est.jacobian[(0, r)] - x[(0, r)]).abs() <= 1e-9 * x[(0, r)].abs());
            }
            assert_eq!(est.warnings.len(), 1, "{:?}", est.warnings);
        } else {
            let expected = textbook_jacobian(estimator, &data, &policy, 0.9);
            assert_close(
                &est.jacobian,
                &expected,
                1e-12,
                1e-12,
                estimator.long_name(),
            );
        }
    }
}

#[test]
fn errors_are_send_sync() {
    fn assert_send_sync<T: Send + Sync + std::error::Error + 'static>() {}
    assert_send_sync::<GradientError>();
    assert_send_sync::<girl_gradient::ParseEstimatorError>();
}

#[test]
fn many_chunks_of_long_variable_length_episodes_match_the_textbook() {
    // 600 episodes of 1..=40 steps: the G and GB fast paths buffer several chunks of steps
    // and episodes (the last one partial); estimate() takes the per-episode route.
    let (data, policy) = random_problem(31, 2, 1, 2, 600, 40, false);
    let gamma = 0.97;
    let mut ws = Workspace::new();
    for estimator in Estimator::ALL {
        let expected = textbook_jacobian(estimator, &data, &policy, gamma);
        let fast = ws
            .jacobian(
                estimator,
                &data,
                &policy,
                gamma,
                &DatasetFeatures::of(&data),
            )
            .unwrap();
        let full = ws
            .estimate(
                estimator,
                &data,
                &policy,
                gamma,
                &DatasetFeatures::of(&data),
            )
            .unwrap();
        let tol = if estimator == Estimator::Enac {
            1e-9
        } else {
            1e-11
        };
        assert_close(&fast, &expected, tol, 1e-12, estimator.long_name());
        assert_close(&full.jacobian, &fast, 1e-11, 1e-12, "estimate vs jacobian");
    }
}

#[test]
fn overflowing_sums_of_finite_scores_are_reported() {
    // Each score is s (a − θ s) = 1e308 (finite); their sum over two steps is not.
    let mut b = DatasetBuilder::new(1, 1, 1);
    for _ in 0..2 {
        for _ in 0..2 {
            b.push_step(&[1e154], &[1e154], &[1.0]).unwrap();
        }
        b.end_episode(false).unwrap();
    }
    let data = b.build().unwrap();
    let policy = GaussianPolicy::isotropic(MeanModel::Diagonal { dim: 1 }, vec![0.0], 1.0).unwrap();
    for estimator in Estimator::ALL {
        let err = jacobian(estimator, &data, &policy, 1.0).unwrap_err();
        assert_eq!(err, GradientError::Overflow, "{estimator}");
        assert!(err.to_string().contains("overflowed"));
        assert_eq!(
            estimate(estimator, &data, &policy, 1.0).unwrap_err(),
            GradientError::Overflow
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Chunked parallel reduction: bit-identical for any thread count.
// ---------------------------------------------------------------------------------------------

/// Every bit of an estimate: D, standard errors, covariances.
fn estimate_bits(e: &girl_gradient::GradientEstimate) -> Vec<u64> {
    let mut bits = Vec::new();
    let mut push = |m: &Mat<f64>| {
        for j in 0..m.ncols() {
            for i in 0..m.nrows() {
                bits.push(m[(i, j)].to_bits());
            }
        }
    };
    push(&e.jacobian);
    if let Some(s) = &e.stderr {
        push(s);
    }
    for c in e.covariance.iter().flatten() {
        push(c);
    }
    bits
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// A problem large enough for the parallel path: several chunks and work above the threshold.
fn parallel_problem() -> (Dataset<'static>, GaussianPolicy) {
    let (data, policy) = random_problem(
        41,
        3,
        2,
        4,
        5 * girl_gradient::EPISODES_PER_CHUNK / 2,
        60,
        false,
    );
    let work = data.total_steps() * (policy.n_params() + 1) * (data.feature_dim() + 1);
    assert!(work >= girl_gradient::PARALLEL_MIN_WORK, "work {work}");
    assert!(data.n_episodes() > 2 * girl_gradient::EPISODES_PER_CHUNK);
    (data, policy)
}

#[test]
fn results_are_bit_identical_for_1_2_and_4_threads() {
    let (data, policy) = parallel_problem();
    assert_bit_identical_for_1_2_and_4_threads(&data, &policy, &Estimator::ALL);
    // GB's blocked-product route (max(d, q) > 8), above the parallel threshold too.
    let (data, policy) = random_problem(
        43,
        3,
        4,
        3,
        5 * girl_gradient::EPISODES_PER_CHUNK / 2,
        60,
        false,
    );
    assert!(data.n_episodes() > 2 * girl_gradient::EPISODES_PER_CHUNK && policy.n_params() > 8);
    let work = data.total_steps() * (policy.n_params() + 1) * (data.feature_dim() + 1);
    assert!(work >= girl_gradient::PARALLEL_MIN_WORK, "work {work}");
    assert_bit_identical_for_1_2_and_4_threads(&data, &policy, &[Estimator::GpomdpBaseline]);
}

fn assert_bit_identical_for_1_2_and_4_threads(
    data: &Dataset,
    policy: &GaussianPolicy,
    estimators: &[Estimator],
) {
    let gamma = 0.97;
    for &estimator in estimators {
        let run = |threads: usize| {
            pool(threads).install(|| {
                let d = jacobian(estimator, data, policy, gamma).unwrap();
                let e = estimate(estimator, data, policy, gamma).unwrap();
                (d, e)
            })
        };
        let (d1, e1) = run(1);
        assert!(
            e1.stderr.is_some() && e1.covariance.is_some(),
            "{estimator}"
        );
        for threads in [2, 4] {
            let (d, e) = run(threads);
            let bits = |m: &Mat<f64>| {
                estimate_bits(&girl_gradient::GradientEstimate {
                    jacobian: m.clone(),
                    stderr: None,
                    covariance: None,
                    n_episodes: 0,
                    estimator,
                    warnings: Vec::new(),
                })
            };
            assert_eq!(
                bits(&d),
                bits(&d1),
                "{estimator}: jacobian, {threads} threads"
            );
            assert_eq!(
                estimate_bits(&e),
                estimate_bits(&e1),
                "{estimator}: estimate, {threads} threads"
            );
        }
    }
}

#[test]
fn chunked_parallel_estimates_match_the_textbook() {
    // Above the parallel threshold, on 2 threads: D, standard errors and covariances against the
    // per-episode textbook formulas (docs/method.md §3.7), written independently above.
    let (data, policy) = parallel_problem();
    let gamma = 0.97;
    pool(2).install(|| {
        for estimator in Estimator::ALL {
            if estimator == Estimator::Enac {
                continue;
            }
            let c = textbook_contributions(estimator, &data, &policy, gamma);
            let (n, d, q) = (c.len(), policy.n_params(), data.feature_dim());
            let nf = n as f64;
            let mean = Mat::from_fn(d, q, |p, r| c.iter().map(|ci| ci[p][r]).sum::<f64>() / nf);
            let est = estimate(estimator, &data, &policy, gamma).unwrap();
            assert_close(&est.jacobian, &mean, 1e-11, 1e-12, estimator.long_name());
            let fast = jacobian(estimator, &data, &policy, gamma).unwrap();
            assert_close(&fast, &mean, 1e-11, 1e-12, "jacobian");
            let cov = est.covariance.as_ref().unwrap();
            let stderr = est.stderr.as_ref().unwrap();
            for r in 0..q {
                let expected = Mat::from_fn(d, d, |a, b| {
                    c.iter()
                        .map(|ci| (ci[a][r] - mean[(a, r)]) * (ci[b][r] - mean[(b, r)]))
                        .sum::<f64>()
                        / (nf - 1.0)
                });
                assert_close(&cov[r], &expected, 1e-10, 1e-12, "covariance");
                for p in 0..d {
                    let se = (expected[(p, p)] / nf).sqrt();
                    assert!(
                        (stderr[(p, r)] - se).abs() <= 1e-10 * se,
                        "{estimator} stderr"
                    );
                }
            }
        }
    });
}

#[test]
fn estimates_inside_a_busy_pool_equal_the_sequential_ones() {
    // Experiments parallelize over cells: estimators called from inside a pool whose workers
    // are all busy run their chunks by work stealing in that pool, with the same results.
    use rayon::prelude::*;
    let (data, policy) = parallel_problem();
    let expected: Vec<_> = Estimator::ALL
        .iter()
        .map(|&e| estimate_bits(&pool(1).install(|| estimate(e, &data, &policy, 0.9).unwrap())))
        .collect();
    let got: Vec<_> = pool(2).install(|| {
        Estimator::ALL
            .par_iter()
            .map(|&e| estimate_bits(&estimate(e, &data, &policy, 0.9).unwrap()))
            .collect()
    });
    assert_eq!(got, expected);
}

// ---------------------------------------------------------------------------------------------
// Per-episode samples and the full covariance of vec(D).
// ---------------------------------------------------------------------------------------------

#[test]
fn gradient_samples_and_full_covariance_match_the_textbook() {
    use girl_gradient::{
        CovarianceEstimator, EstimateOptions, estimate_with_options, gradient_samples,
    };
    let (data, policy) = random_problem(17, 2, 2, 3, 30, 8, false);
    let gamma = 0.93;
    let options = EstimateOptions {
        full_covariance: Some(CovarianceEstimator::Sample),
    };
    for estimator in Estimator::ALL {
        if estimator == Estimator::Enac {
            continue;
        }
        let c = textbook_contributions(estimator, &data, &policy, gamma);
        let (n, d, q) = (c.len(), policy.n_params(), data.feature_dim());
        let nf = n as f64;
        let samples = gradient_samples(estimator, &data, &policy, gamma).unwrap();
        assert_eq!(
            (
                samples.n_samples(),
                samples.n_params(),
                samples.n_features()
            ),
            (n, d, q)
        );
        let scale = c
            .iter()
            .flatten()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..n {
            for p in 0..d {
                for r in 0..q {
                    assert!((samples.get(i, p, r) - c[i][p][r]).abs() <= 1e-12 * scale);
                }
            }
        }
        let out = estimate_with_options(estimator, &data, &policy, gamma, options).unwrap();
        let full = out.covariance.expect("asked for");
        let per_column = out.estimate.covariance.as_ref().unwrap();
        let mean = |p: usize, r: usize| c.iter().map(|ci| ci[p][r]).sum::<f64>() / nf;
        for r in 0..q {
            for s in 0..q {
                let expected = Mat::from_fn(d, d, |a, b| {
                    c.iter()
                        .map(|ci| (ci[a][r] - mean(a, r)) * (ci[b][s] - mean(b, s)))
                        .sum::<f64>()
                        / ((nf - 1.0) * nf)
                });
                let block = full.block(r, s).to_owned();
                assert_close(&block, &expected, 1e-10, 1e-14, "full covariance block");
                if r == s {
                    let diag = Mat::from_fn(d, d, |a, b| per_column[r][(a, b)] / nf);
                    assert_close(
                        &block,
                        &diag,
                        1e-10,
                        1e-14,
                        "diagonal block vs per-column / N",
                    );
                }
            }
        }
        let plain =
            estimate_with_options(estimator, &data, &policy, gamma, EstimateOptions::default())
                .unwrap();
        assert!(plain.covariance.is_none());
        assert_eq!(plain.estimate, out.estimate);
    }
    assert!(matches!(
        gradient_samples(Estimator::Enac, &data, &policy, gamma),
        Err(GradientError::NoGradientSamples(Estimator::Enac))
    ));
}

#[test]
fn enac_full_covariance_matches_least_squares() {
    use girl_gradient::{CovarianceEstimator, EstimateOptions, estimate_with_options};
    let (data, policy) = random_problem(19, 2, 2, 3, 50, 6, false);
    let gamma = 0.9;
    let (psi, ret) = enac_design(&data, &policy, gamma);
    let (n, k) = (psi.nrows(), psi.ncols());
    let (d, q) = (k - 1, ret.ncols());
    let x = psi.qr().solve_lstsq(&ret);
    let resid = &ret - &psi * &x;
    let inv = (psi.transpose() * &psi)
        .llt(faer::Side::Lower)
        .unwrap()
        .inverse();
    let out = estimate_with_options(
        Estimator::Enac,
        &data,
        &policy,
        gamma,
        EstimateOptions {
            full_covariance: Some(CovarianceEstimator::Sample),
        },
    )
    .unwrap();
    let full = out.covariance.unwrap();
    let per_column = out.estimate.covariance.unwrap();
    for r in 0..q {
        for s in 0..q {
            let sigma: f64 =
                (0..n).map(|i| resid[(i, r)] * resid[(i, s)]).sum::<f64>() / (n - k) as f64;
            let expected = Mat::from_fn(d, d, |a, b| sigma * inv[(a, b)]);
            let block = full.block(r, s).to_owned();
            assert_close(&block, &expected, 1e-8, 0.0, "eNAC block");
            if r == s {
                let diag = Mat::from_fn(d, d, |a, b| per_column[r][(a, b)] / n as f64);
                assert_close(
                    &block,
                    &diag,
                    1e-10,
                    0.0,
                    "eNAC diagonal block vs per-column / N",
                );
            }
        }
    }
}
