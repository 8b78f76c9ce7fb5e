//! Σ-GIRL on simulated LQR data: calibration of the χ² test (docs/method.md §11.3).
//!
//! The per-episode GB contributions of docs/method.md §3.7 are computed here straight from the
//! formula, independently of girl-gradient's estimators.

use girl_envs::Lqr;
use girl_gradient::{CovarianceEstimator, GradientSamples};
use girl_mdp::Dataset;
use girl_policy::DifferentiablePolicy;
use girl_solve::SigmaGirl;

/// Per-episode GPOMDP-with-baseline contributions
/// `c_{i,p,r} = Σ_t S_{t,p} (γᵗφ_r(t) − b_{p,r,t})`, the baselines
/// `b_{p,r,t} = Σ_i S_{t,p}² γᵗφ_r(t) / Σ_i S_{t,p}²` at their full-sample values (equal-length
/// episodes).
fn gpomdp_baseline_samples<P: DifferentiablePolicy>(
    data: &Dataset,
    policy: &P,
    gamma: f64,
) -> GradientSamples {
    let (d, q, n) = (policy.n_params(), data.feature_dim(), data.n_episodes());
    let horizon = data.episode(0).len();
    // running[i][t][p] and discounted rewards[i][t][r]
    let mut running = vec![0.0; n * horizon * d];
    let mut rewards = vec![0.0; n * horizon * q];
    let mut score = vec![0.0; d];
    for (i, ep) in data.episodes().enumerate() {
        assert_eq!(ep.len(), horizon);
        let mut acc = vec![0.0; d];
        let mut discount = 1.0;
        for t in 0..horizon {
            policy.score(ep.state(t), ep.action(t), &mut score);
            for p in 0..d {
                acc[p] += score[p];
                running[(i * horizon + t) * d + p] = acc[p];
            }
            for r in 0..q {
                rewards[(i * horizon + t) * q + r] = discount * ep.features(t)[r];
            }
            discount *= gamma;
        }
    }
    let mut values = vec![0.0; n * d * q];
    for t in 0..horizon {
        for p in 0..d {
            let den: f64 = (0..n)
                .map(|i| running[(i * horizon + t) * d + p].powi(2))
                .sum();
            for r in 0..q {
                let num: f64 = (0..n)
                    .map(|i| {
                        running[(i * horizon + t) * d + p].powi(2)
                            * rewards[(i * horizon + t) * q + r]
                    })
                    .sum();
                let b = if den > 0.0 { num / den } else { 0.0 };
                for i in 0..n {
                    values[(i * d + p) * q + r] += running[(i * horizon + t) * d + p]
                        * (rewards[(i * horizon + t) * q + r] - b);
                }
            }
        }
    }
    GradientSamples::from_ndq(n, d, q, values).unwrap()
}

/// The smallest `lo` and largest `hi` with `P(X < lo) ≤ a/2` and `P(X > hi) ≤ a/2` for
/// `X ~ Binomial(n, p)` (pmf summed directly in logs).
fn binomial_interval(n: u64, p: f64, a: f64) -> (u64, u64) {
    let ln_choose = |k: u64| -> f64 { (1..=k).map(|j| ((n - k + j) as f64 / j as f64).ln()).sum() };
    let pmf: Vec<f64> = (0..=n)
        .map(|k| (ln_choose(k) + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln()).exp())
        .collect();
    let mut lo = 0;
    let mut below = 0.0;
    while below + pmf[lo as usize] <= a / 2.0 {
        below += pmf[lo as usize];
        lo += 1;
    }
    let mut hi = n;
    let mut above = 0.0;
    while above + pmf[hi as usize] <= a / 2.0 {
        above += pmf[hi as usize];
        hi -= 1;
    }
    (lo, hi)
}

/// Drops reward feature `r` from per-episode samples.
fn drop_feature(samples: &GradientSamples, r: usize) -> GradientSamples {
    let (n, d, q) = (
        samples.n_samples(),
        samples.n_params(),
        samples.n_features(),
    );
    let mut v = Vec::with_capacity(n * d * (q - 1));
    for i in 0..n {
        for p in 0..d {
            for s in (0..q).filter(|&s| s != r) {
                v.push(samples.get(i, p, s));
            }
        }
    }
    GradientSamples::from_ndq(n, d, q - 1, v).unwrap()
}

/// The exact expert of the 5-D paper LQR for interior weights (away from the simplex boundary,
/// where the null distribution of T is a χ̄² mixture, docs/method.md §11.3), 200 datasets of
/// N = 1000 episodes, GB contributions, sample covariance:
/// - size: with the full model the null holds (up to the O(γ^T) finite-horizon floor of
///   docs/method.md §2.5, measured T ≈ 2e-5 at the exact Jacobian, far below the noise): the
///   rejection count at α = 0.05 must lie in the binomial 99 % interval of Binomial(200, 0.05);
/// - power: with reward feature 1 (weight 0.25) removed from the model, the null is false.
#[test]
fn chi_square_test_is_calibrated_on_the_exact_lqr_expert() {
    let w = [0.15, 0.25, 0.2, 0.3, 0.1];
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let solver = SigmaGirl::new();
    let datasets = 200;
    let (mut size, mut power) = (0u64, 0u64);
    for seed in 0..datasets {
        let data = lqr.simulate(&policy, 1000, 0x5161_0000 + seed).unwrap();
        let samples = gpomdp_baseline_samples(&data, &policy, lqr.gamma());
        let full = solver
            .solve_samples(&samples, CovarianceEstimator::Sample)
            .unwrap();
        assert_eq!(full.test.dof, 1);
        if full.test.p_value.expect("applicable: d = 5, k = 5") < 0.05 {
            size += 1;
        }
        let reduced = solver
            .solve_samples(&drop_feature(&samples, 1), CovarianceEstimator::Sample)
            .unwrap();
        assert_eq!(reduced.test.dof, 2);
        if reduced.test.p_value.expect("applicable: d = 5, k = 4") < 0.05 {
            power += 1;
        }
    }
    let (lo, hi) = binomial_interval(datasets, 0.05, 0.01);
    println!(
        "Σ-GIRL χ² test, 5-D LQR, N = 1000, GB, {datasets} datasets: size {size}/{datasets} \
         (99 % interval [{lo}, {hi}]), power with feature 1 removed {power}/{datasets}"
    );
    assert!(
        (lo..=hi).contains(&size),
        "{size} rejections outside [{lo}, {hi}]"
    );
    assert!(
        power > hi,
        "power {power}/{datasets} no better than the size"
    );
}

#[test]
fn binomial_interval_known_case() {
    // Binomial(200, 0.05), summed independently: P(X ≤ 2) = 0.0023, P(X ≤ 3) = 0.0090;
    // P(X ≥ 19) = 0.0058, P(X ≥ 20) = 0.0027, so the 99 % interval is [3, 19].
    assert_eq!(binomial_interval(200, 0.05, 0.01), (3, 19));
}

/// girl-gradient's own per-episode GB contributions agree with the independent formula above,
/// so the calibration holds for what users get from `girl_gradient::gradient_samples`.
#[test]
fn girl_gradient_samples_match_the_formula() {
    let lqr = Lqr::paper(3).unwrap();
    let policy = lqr.expert_policy(&[0.2, 0.5, 0.3], 1.0).unwrap();
    let data = lqr.simulate(&policy, 40, 7).unwrap();
    let ours = gpomdp_baseline_samples(&data, &policy, lqr.gamma());
    let theirs = girl_gradient::gradient_samples(
        girl_gradient::Estimator::GpomdpBaseline,
        &data,
        &policy,
        lqr.gamma(),
    )
    .unwrap();
    assert_eq!(theirs.n_samples(), 40);
    for i in 0..40 {
        for p in 0..3 {
            for r in 0..3 {
                let (a, b) = (ours.get(i, p, r), theirs.get(i, p, r));
                assert!(
                    (a - b).abs() < 1e-9 * (1.0 + a.abs()),
                    "({i},{p},{r}): {a} vs {b}"
                );
            }
        }
    }
}

/// `T(ω) = (c̄ω)ᵀ Σ(ω)⁻¹ (c̄ω)` with `Σ(ω) = Σ_i (c_iω − c̄ω)(c_iω − c̄ω)ᵀ / (N(N − 1))` (the
/// sample covariance of the mean, docs/method.md §11.1–§11.2), from per-episode contributions
/// `c_i` (`d × q`), solved by Gaussian elimination with partial pivoting.
fn sigma_loss_by_hand(samples: &GradientSamples, w: &[f64]) -> f64 {
    let (n, d, q) = (
        samples.n_samples(),
        samples.n_params(),
        samples.n_features(),
    );
    let g: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..d)
                .map(|p| (0..q).map(|r| samples.get(i, p, r) * w[r]).sum())
                .collect()
        })
        .collect();
    let mean: Vec<f64> = (0..d)
        .map(|p| g.iter().map(|gi| gi[p]).sum::<f64>() / n as f64)
        .collect();
    let scale = 1.0 / (n as f64 * (n as f64 - 1.0));
    // The augmented system [Σ | mean].
    let mut a: Vec<Vec<f64>> = (0..d)
        .map(|p| {
            let mut row: Vec<f64> = (0..d)
                .map(|s| {
                    scale
                        * g.iter()
                            .map(|gi| (gi[p] - mean[p]) * (gi[s] - mean[s]))
                            .sum::<f64>()
                })
                .collect();
            row.push(mean[p]);
            row
        })
        .collect();
    for k in 0..d {
        let pivot = (k..d)
            .max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))
            .unwrap();
        a.swap(k, pivot);
        for i in k + 1..d {
            let f = a[i][k] / a[k][k];
            for j in k..=d {
                a[i][j] -= f * a[k][j];
            }
        }
    }
    let mut x = vec![0.0; d];
    for k in (0..d).rev() {
        let s: f64 = (k + 1..d).map(|j| a[k][j] * x[j]).sum();
        x[k] = (a[k][d] - s) / a[k][k];
    }
    mean.iter().zip(&x).map(|(m, xi)| m * xi).sum()
}

/// `IntentionAgent::from_demonstrations` (GB, sample covariance) is Σ-GIRL's loss of the
/// independent per-episode contributions above, at the simplex's barycentre, a vertex and an
/// interior point; with one episode the covariance is undefined and the error says so.
#[test]
fn intention_agent_from_demonstrations_is_the_sigma_loss_of_the_episodes() {
    use girl_gradient::{Estimator, GradientError};
    use girl_solve::{IntentionAgent, SolveError};
    let lqr = Lqr::paper(3).unwrap();
    let policy = lqr.expert_policy(&[0.2, 0.5, 0.3], 1.0).unwrap();
    let data = lqr.simulate(&policy, 60, 11).unwrap();
    let agent = IntentionAgent::from_demonstrations(
        Estimator::GpomdpBaseline,
        &data,
        &policy,
        lqr.gamma(),
        CovarianceEstimator::Sample,
    )
    .unwrap();
    assert!(!agent.is_ridged());
    assert_eq!(agent.n_features(), 3);
    let samples = gpomdp_baseline_samples(&data, &policy, lqr.gamma());
    for w in [
        [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
        [0.0, 1.0, 0.0],
        [0.2, 0.5, 0.3],
    ] {
        let (ours, theirs) = (sigma_loss_by_hand(&samples, &w), agent.loss(&w).unwrap());
        assert!(
            (ours - theirs).abs() <= 1e-8 * ours.abs(),
            "T({w:?}): {theirs} vs {ours} by hand"
        );
    }

    // G (no baseline) estimates D from one episode, but its covariance needs two.
    let one = lqr.simulate(&policy, 1, 11).unwrap();
    let err = IntentionAgent::from_demonstrations(
        Estimator::Gpomdp,
        &one,
        &policy,
        lqr.gamma(),
        CovarianceEstimator::Sample,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            SolveError::Gradient(GradientError::TooFewSamples { n_samples: 1, .. })
        ),
        "{err:?}"
    );
}
