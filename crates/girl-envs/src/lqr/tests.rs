//! Tests of the LQR closed forms: docs/method.md §9 reference numbers, independent derivative
//! routes, finite differences, Monte-Carlo, eNAC target and error paths.

use faer::Mat;
use faer::linalg::solvers::Solve;
use girl_mdp::rng::{ChaCha8Rng, stream};
use girl_policy::{DifferentiablePolicy, GaussianPolicy, MeanModel};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use rand::RngExt;

use super::exact::Kind;
use super::*;
use crate::linalg::{stein, trace_product};
use crate::{EnvError, Horizon};

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn mat(rows: &[&[f64]]) -> Mat<f64> {
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn max_abs(m: &Mat<f64>) -> f64 {
    m.norm_max()
}

/// Largest column 2-norm of a `d × q` Jacobian.
fn max_col_norm(m: &Mat<f64>) -> f64 {
    (0..m.ncols())
        .map(|j| m.col(j).norm_l2())
        .fold(0.0, f64::max)
}

fn diag_policy(theta: &[f64], std: f64) -> GaussianPolicy {
    GaussianPolicy::isotropic(
        MeanModel::Diagonal { dim: theta.len() },
        theta.to_vec(),
        std,
    )
    .unwrap()
}

fn linear_policy(k: &Mat<f64>, cov: &Mat<f64>) -> GaussianPolicy {
    let (m, n) = (k.nrows(), k.ncols());
    GaussianPolicy::new(
        MeanModel::Linear {
            state_dim: n,
            action_dim: m,
        },
        (0..m)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| k[(i, j)])
            .collect(),
        (0..m)
            .flat_map(|i| (0..m).map(move |j| (i, j)))
            .map(|(i, j)| cov[(i, j)])
            .collect(),
    )
    .unwrap()
}

fn uniform_mat(rng: &mut ChaCha8Rng, r: usize, c: usize, h: f64) -> Mat<f64> {
    let mut m = Mat::zeros(r, c);
    for j in 0..c {
        for i in 0..r {
            m[(i, j)] = rng.random_range(-h..h);
        }
    }
    m
}

/// A random symmetric PSD matrix `C Cᵀ/dim + floor·I`.
fn random_psd(rng: &mut ChaCha8Rng, dim: usize, floor: f64) -> Mat<f64> {
    let c = uniform_mat(rng, dim, dim, 1.0);
    let mut m = (&c * c.transpose()) * (1.0 / dim as f64);
    for i in 0..dim {
        m[(i, i)] += floor;
    }
    Mat::from_fn(dim, dim, |i, j| 0.5 * (m[(i, j)] + m[(j, i)]))
}

/// Random weights on the simplex (normalized −log U).
fn random_weights(rng: &mut ChaCha8Rng, q: usize) -> Vec<f64> {
    let e: Vec<f64> = (0..q).map(|_| -(1.0 - rng.random::<f64>()).ln()).collect();
    let s: f64 = e.iter().sum();
    e.into_iter().map(|x| x / s).collect()
}

/// A general LQR: random `A` (entries U[−1, 1]), `B` (`n × m`), `q` random PSD objectives
/// with positive definite `R_i`, random fixed start.
fn random_lqr(rng: &mut ChaCha8Rng, n: usize, m: usize, q: usize, horizon: usize) -> Lqr {
    let a = uniform_mat(rng, n, n, 1.0);
    let b = uniform_mat(rng, n, m, 1.0);
    let qs = (0..q).map(|_| random_psd(rng, n, 0.05)).collect();
    let rs = (0..q).map(|_| random_psd(rng, m, 0.1)).collect();
    let s0 = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
    Lqr::builder(n)
        .a(a)
        .b(b)
        .objectives(qs, rs)
        .gamma(0.9)
        .horizon(horizon)
        .initial_state(InitialState::Fixed(s0))
        .build()
        .unwrap()
}

/// A stabilizing full gain: the Riccati gain for random weights plus a perturbation, shrunk
/// until `√γ ρ(A + BK) < 1`.
fn stabilizing_gain(lqr: &Lqr, rng: &mut ChaCha8Rng, size: f64) -> Mat<f64> {
    let w = random_weights(rng, lqr.n_objectives());
    let k0 = lqr.optimal_gain(&w).unwrap();
    let delta = uniform_mat(rng, k0.nrows(), k0.ncols(), size);
    let mut scale = 1.0;
    loop {
        let k = &k0 + scale * &delta;
        if lqr.check_stabilizing(&lqr.closed_loop(&k)).is_ok() {
            return k;
        }
        scale *= 0.5;
    }
}

/// A random SPD covariance.
fn random_cov(rng: &mut ChaCha8Rng, m: usize) -> Mat<f64> {
    random_psd(rng, m, 0.3)
}

/// Route (2) of the brief: differentiate the finite-horizon backward recursion
/// (docs/method.md §2) direction by direction.
fn jacobian_by_recursion(lqr: &Lqr, policy: &GaussianPolicy, horizon: usize) -> Mat<f64> {
    let v = lqr.view(policy).unwrap();
    let f = lqr.closed_loop(&v.k);
    let (n, m) = (lqr.state_dim(), lqr.action_dim());
    let g = lqr.gamma();
    let m0 = lqr.initial_second_moment();
    let b = lqr.b().to_owned();
    let mut out = Mat::zeros(v.d, lqr.n_objectives());
    for r in 0..lqr.n_objectives() {
        let (ps, _) = lqr.backward(&v, &f, r, horizon);
        let rr = lqr.r(r).to_owned();
        for p in 0..v.d {
            let dk = Mat::from_fn(m, n, |i, j| match v.kind {
                Kind::Diagonal => f64::from(u8::from(i == p && j == p)),
                Kind::Linear => f64::from(u8::from(i * n + j == p)),
            });
            let df = &b * &dk;
            let mut dp = Mat::<f64>::zeros(n, n);
            let mut dc = 0.0;
            for h in 1..=horizon {
                let prev = &ps[h - 1];
                let dc_new =
                    g * trace_product(v.sigma.as_ref(), (b.transpose() * &dp * &b).as_ref())
                        + g * dc;
                let dp_new = dk.transpose() * &rr * &v.k
                    + v.k.transpose() * &rr * &dk
                    + g * (df.transpose() * prev * &f
                        + f.transpose() * prev * &df
                        + f.transpose() * &dp * &f);
                dp = dp_new;
                dc = dc_new;
            }
            out[(p, r)] = -(trace_product(dp.as_ref(), m0.as_ref()) + dc);
        }
    }
    out
}

/// Route (1) for the infinite horizon without the adjoint: `dP` solves the Lyapunov equation
/// `dP = dKᵀE + EᵀdK + γFᵀdPF`, `dJ = −[tr(dP M₀) + γ tr(ΣBᵀdPB)/(1 − γ)]`.
fn jacobian_by_direct_lyapunov(lqr: &Lqr, policy: &GaussianPolicy) -> Mat<f64> {
    let v = lqr.view(policy).unwrap();
    let f = lqr.closed_loop(&v.k);
    let (n, m) = (lqr.state_dim(), lqr.action_dim());
    let g = lqr.gamma();
    let m0 = lqr.initial_second_moment();
    let b = lqr.b().to_owned();
    let mut out = Mat::zeros(v.d, lqr.n_objectives());
    for r in 0..lqr.n_objectives() {
        let p = lqr.lyapunov_value(&v, &f, r).unwrap();
        let e = lqr.r(r) * &v.k + g * (b.transpose() * &p * &f);
        for q in 0..v.d {
            let dk = Mat::from_fn(m, n, |i, j| match v.kind {
                Kind::Diagonal => f64::from(u8::from(i == q && j == q)),
                Kind::Linear => f64::from(u8::from(i * n + j == q)),
            });
            let s = dk.transpose() * &e + e.transpose() * &dk;
            let dp = stein(f.as_ref(), g, s.as_ref(), false).unwrap();
            out[(q, r)] = -(trace_product(dp.as_ref(), m0.as_ref())
                + g * trace_product(v.sigma.as_ref(), (b.transpose() * &dp * &b).as_ref())
                    / (1.0 - g));
        }
    }
    out
}

/// Central finite differences of the exact values in θ.
fn jacobian_by_finite_differences(
    lqr: &Lqr,
    policy: &GaussianPolicy,
    horizon: Horizon,
) -> Mat<f64> {
    let theta = policy.params().to_vec();
    let q = lqr.n_objectives();
    let mut out = Mat::zeros(theta.len(), q);
    for p in 0..theta.len() {
        let h = 1e-5 * theta[p].abs().max(1.0);
        let mut plus = policy.clone();
        let mut minus = policy.clone();
        let mut t = theta.clone();
        t[p] += h;
        plus.set_params(&t).unwrap();
        t[p] -= 2.0 * h;
        minus.set_params(&t).unwrap();
        let jp = lqr.exact_values(&plus, horizon).unwrap();
        let jm = lqr.exact_values(&minus, horizon).unwrap();
        for r in 0..q {
            out[(p, r)] = (jp[r] - jm[r]) / (2.0 * h);
        }
    }
    out
}

/// `‖X − Y‖_max ≤ tol · scale`, with a message.
fn assert_close(x: &Mat<f64>, y: &Mat<f64>, tol: f64, scale: f64, what: &str) {
    let err = max_abs(&(x - y));
    assert!(
        err <= tol * scale,
        "{what}: max difference {err:e} > {tol:e} × {scale:e}\n{x:?}\n{y:?}"
    );
}

fn dot(d: &Mat<f64>, w: &[f64]) -> Vec<f64> {
    (0..d.nrows())
        .map(|p| (0..d.ncols()).map(|r| d[(p, r)] * w[r]).sum())
        .collect()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

// ---------------------------------------------------------------------------------------------
// docs/method.md §9 reference numbers
// ---------------------------------------------------------------------------------------------

#[test]
fn reference_gains_match_method_section_9() {
    let cases: [(&[f64], &[f64]); 3] = [
        (&[0.3, 0.7], &[-0.469941, -0.704217]),
        (&[0.5, 0.5], &[-0.588403, -0.588403]),
        (&[0.2, 0.7, 0.1], &[-0.405023, -0.704217, -0.331518]),
    ];
    for (w, expected) in cases {
        let lqr = Lqr::paper(w.len()).unwrap();
        let k = lqr.optimal_gain(w).unwrap();
        for i in 0..w.len() {
            for j in 0..w.len() {
                if i == j {
                    // Printed to 6 decimals.
                    assert!((k[(i, i)] - expected[i]).abs() <= 5e-7 + 1e-12, "{k:?}");
                } else {
                    assert_eq!(k[(i, j)], 0.0);
                }
            }
        }
    }
    // 1-D (A = B = 1), (Q, R) = (0.3, 0.7): k = −0.438245, P = 0.606771; (0.8, 0.2): k = −0.812424.
    let one_d = |q: f64, r: f64| {
        Lqr::builder(1)
            .objectives(vec![mat(&[&[q]])], vec![mat(&[&[r]])])
            .build()
            .unwrap()
    };
    let sol = one_d(0.3, 0.7).riccati(&[1.0]).unwrap();
    assert!((sol.gain[(0, 0)] + 0.438245).abs() <= 5e-7);
    assert!((sol.value_matrix[(0, 0)] - 0.606771).abs() <= 5e-7);
    let k = one_d(0.8, 0.2).optimal_gain(&[1.0]).unwrap();
    assert!((k[(0, 0)] + 0.812424).abs() <= 5e-7);
}

#[test]
fn decoupled_gain_matches_the_scalar_riccati_recursion() {
    // docs/method.md §2: Q_j = ε + (1−2ε)ω_j, R_j = (1−ε) − (1−2ε)ω_j, k = −γP/(R_j + γP),
    // P = Q_j + γ(1+k)²P + k²R_j, iterated to a fixed point per dimension.
    let mut rng = stream(41, 0);
    let (eps, g) = (PAPER_EPSILON, PAPER_GAMMA);
    for n in [1usize, 3, 6] {
        let lqr = Lqr::paper(n).unwrap();
        let w = random_weights(&mut rng, n);
        let sol = lqr.riccati(&w).unwrap();
        for j in 0..n {
            let (qj, rj) = (
                eps + (1.0 - 2.0 * eps) * w[j],
                (1.0 - eps) - (1.0 - 2.0 * eps) * w[j],
            );
            let mut p = qj;
            for _ in 0..2000 {
                let k = -g * p / (rj + g * p);
                p = qj + g * (1.0 + k) * (1.0 + k) * p + k * k * rj;
            }
            let k = -g * p / (rj + g * p);
            assert!((sol.gain[(j, j)] - k).abs() <= 1e-12, "n={n} j={j}");
            assert!((sol.value_matrix[(j, j)] - p).abs() <= 1e-12 * p);
        }
    }
}

#[test]
fn reference_jacobians_match_method_section_9() {
    let cases: [(&[f64], &[&[f64]]); 2] = [
        (&[0.3, 0.7], &[&[-158.0775, 67.7475], &[112.6202, -48.2658]]),
        (
            &[0.2, 0.7, 0.1],
            &[
                &[-217.4407, 54.3602, 54.3602],
                &[112.6202, -48.2658, 112.6202],
                &[35.8035, 35.8035, -322.2311],
            ],
        ),
    ];
    for (w, expected) in cases {
        for sign in [-10.0, 10.0] {
            let lqr = Lqr::builder(w.len())
                .initial_state(InitialState::Fixed(vec![sign; w.len()]))
                .build()
                .unwrap();
            let expert = lqr.expert_policy(w, 1.0).unwrap();
            assert!(matches!(expert.mean_model(), MeanModel::Diagonal { .. }));
            let d = lqr.exact_jacobian(&expert, Horizon::Infinite).unwrap();
            // Printed to 4 decimals.
            assert_close(&d, &mat(expected), 5e-5 + 1e-9, 1.0, "D^inf vs §9");
            let dw = dot(&d, w);
            assert!(norm(&dw) <= 1e-9 * max_col_norm(&d), "Dω = {dw:?}");
        }
    }
}

#[test]
fn optimal_experts_have_zero_scalarized_gradient_up_to_20_dimensions() {
    // Table 1's 5-D weights (docs/method.md §7.3) and random weights at 10 and 20 dimensions:
    // D^∞ ω_E = 0 to 1e-9 relative (measured ≈ 1e-14), and the finite-horizon routes agree.
    let mut rng = stream(50, 0);
    let table1 = vec![0.0188, 0.2683, 0.0816, 0.5197, 0.1116];
    for w in [
        table1,
        random_weights(&mut rng, 10),
        random_weights(&mut rng, 20),
    ] {
        let lqr = Lqr::paper(w.len()).unwrap();
        let expert = lqr.expert_policy(&w, 1.0).unwrap();
        let d = lqr.exact_jacobian(&expert, Horizon::Infinite).unwrap();
        assert!(norm(&dot(&d, &w)) <= 1e-9 * max_col_norm(&d));
        if w.len() <= 10 {
            let dt = lqr.exact_jacobian(&expert, Horizon::Finite(50)).unwrap();
            let d2 = jacobian_by_recursion(&lqr, &expert, 50);
            assert_close(&dt, &d2, 1e-11, max_col_norm(&d2), "routes (2) vs (3)");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Values: closed forms and independent routes
// ---------------------------------------------------------------------------------------------

#[test]
fn lyapunov_route_matches_the_per_dimension_closed_form() {
    // A = B = I, diagonal K: P_{r,j} = (Q_r(j,j) + k_j² R_r(j,j)) / (1 − γ(1+k_j)²).
    let mut rng = stream(42, 0);
    for n in [1usize, 2, 4, 7] {
        let lqr = Lqr::paper(n).unwrap();
        let g = lqr.gamma();
        let lim = g.sqrt().recip();
        // |1 + k_j| < γ^{-1/2}: k_j ∈ (−1 − lim, lim − 1), kept 5 % inside.
        let theta: Vec<f64> = (0..n)
            .map(|_| rng.random_range(-0.95 * lim..0.95 * lim) - 1.0)
            .collect();
        let std = rng.random_range(0.3..2.0);
        let policy = diag_policy(&theta, std);
        let v = lqr.view(&policy).unwrap();
        let f = lqr.closed_loop(&v.k);
        let m0 = lqr.initial_second_moment();
        let j = lqr.exact_values(&policy, Horizon::Infinite).unwrap();
        for r in 0..n {
            let p = lqr.lyapunov_value(&v, &f, r).unwrap();
            let mut jr = 0.0;
            for c in 0..n {
                let (q, rr, k) = (lqr.q(r)[(c, c)], lqr.r(r)[(c, c)], theta[c]);
                let closed = (q + k * k * rr) / (1.0 - g * (1.0 + k).powi(2));
                assert!((p[(c, c)] - closed).abs() <= 1e-12 * closed, "P_{r},{c}");
                for c2 in 0..n {
                    if c2 != c {
                        assert!(p[(c, c2)].abs() <= 1e-12 * closed);
                    }
                }
                jr -= closed * m0[(c, c)] + std * std * (rr + g * closed) / (1.0 - g);
            }
            assert!(
                (j[r] - jr).abs() <= 1e-12 * jr.abs(),
                "J_{r}: {} vs {jr}",
                j[r]
            );
        }
    }
}

#[test]
fn finite_values_backward_and_forward_agree() {
    // J_r^T = −Σ_{t<T} γ^t [tr((Q_r + KᵀR_rK) M_t) + tr(R_r Σ)] (forward, from M_t) against the
    // backward recursion of docs/method.md §2; and J^T → J^∞ as T grows.
    let mut rng = stream(43, 0);
    for (n, m) in [(1, 1), (2, 3), (3, 2)] {
        let lqr = random_lqr(&mut rng, n, m, 2, 30);
        let k = stabilizing_gain(&lqr, &mut rng, 0.2);
        let policy = linear_policy(&k, &random_cov(&mut rng, m));
        let v = lqr.view(&policy).unwrap();
        let moments = lqr.state_second_moments(&policy, 30).unwrap();
        let j = lqr.exact_values(&policy, Horizon::Finite(30)).unwrap();
        for r in 0..2 {
            let qk = lqr.q(r) + v.k.transpose() * lqr.r(r) * &v.k;
            let noise = trace_product(lqr.r(r), v.sigma.as_ref());
            let fwd: f64 = moments
                .iter()
                .enumerate()
                .map(|(t, mt)| {
                    -lqr.gamma().powi(t as i32) * (trace_product(qk.as_ref(), mt.as_ref()) + noise)
                })
                .sum();
            assert!((j[r] - fwd).abs() <= 1e-12 * fwd.abs(), "{} vs {fwd}", j[r]);
        }
        let long = lqr.exact_values(&policy, Horizon::Finite(2000)).unwrap();
        let inf = lqr.exact_values(&policy, Horizon::Infinite).unwrap();
        for r in 0..2 {
            assert!((long[r] - inf[r]).abs() <= 1e-10 * inf[r].abs());
        }
    }
}

#[test]
fn finite_and_infinite_horizon_differ_by_the_documented_amount() {
    // docs/method.md §2: at the paper's parameters J^T and J^∞ differ by 7–9e-4 relative (D by
    // about 6e-4), and D^T ω_E ≠ 0 while D^∞ ω_E = 0. Measured for ω = (0.3, 0.7): J 7.10e-4
    // and 7.63e-4, D 5.74e-4 (max-entry relative).
    let lqr = Lqr::paper(2).unwrap();
    let w = [0.3, 0.7];
    let expert = lqr.expert_policy(&w, 1.0).unwrap();
    let jt = lqr.exact_values(&expert, Horizon::Finite(50)).unwrap();
    let ji = lqr.exact_values(&expert, Horizon::Infinite).unwrap();
    for r in 0..2 {
        let rel = (jt[r] - ji[r]).abs() / ji[r].abs();
        assert!((7e-4..=9e-4).contains(&rel), "objective {r}: {rel:e}");
        // J^T > J^∞: the infinite horizon adds the (negative) tail.
        assert!(jt[r] > ji[r]);
    }
    let dt = lqr.exact_jacobian(&expert, Horizon::Finite(50)).unwrap();
    let di = lqr.exact_jacobian(&expert, Horizon::Infinite).unwrap();
    let rel_d = max_abs(&(&dt - &di)) / max_abs(&di);
    assert!((3e-4..=1e-3).contains(&rel_d), "D: {rel_d:e}");
    // D^T ω_E ≠ 0, far above the rounding level of D^∞ ω_E (measured ‖D^T ω‖ / max_r ‖D_r‖ =
    // 3.9e-5; §2's "3e-3 to 1e-2 relative" must use another normalization), and the
    // minimizer of ‖D^T ω‖² on the simplex is ≈ 1e-5 off ω_E (measured 1.33e-5).
    let rel_dw = norm(&dot(&dt, &w)) / max_col_norm(&dt);
    assert!((1e-5..=1e-4).contains(&rel_dw), "D^T ω: {rel_dw:e}");
    let (d1, d2) = (dt.col(0).to_owned(), dt.col(1).to_owned());
    let diff = &d1 - &d2;
    let a = -(d2.transpose() * &diff) / diff.squared_norm_l2();
    assert!((5e-6..=5e-5).contains(&(a - 0.3).abs()), "ω̂₁ = {a}");
}

// ---------------------------------------------------------------------------------------------
// Gradients: independent routes and finite differences
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 12,
        rng_seed: RngSeed::Fixed(0x6172_6c21),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn finite_horizon_gradient_routes_agree(seed in any::<u64>(), n in 1usize..4, m in 1usize..4, horizon in 1usize..40) {
        let mut rng = stream(seed, 0);
        let lqr = random_lqr(&mut rng, n, m, 2, horizon);
        // Full gain on a general system; no stability needed for a finite horizon.
        let k = &stabilizing_gain(&lqr, &mut rng, 0.3) + uniform_mat(&mut rng, m, n, 0.2);
        let policy = linear_policy(&k, &random_cov(&mut rng, m));
        let d3 = lqr.exact_jacobian(&policy, Horizon::Finite(horizon)).unwrap();
        let d2 = jacobian_by_recursion(&lqr, &policy, horizon);
        assert_close(&d3, &d2, 1e-11, max_col_norm(&d2), "routes (2) vs (3), full gain");
        // Diagonal gain on a square general system.
        let lqr = random_lqr(&mut rng, n, n, 3, horizon);
        let theta: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..0.5)).collect();
        let policy = diag_policy(&theta, rng.random_range(0.3..2.0));
        let d3 = lqr.exact_jacobian(&policy, Horizon::Finite(horizon)).unwrap();
        let d2 = jacobian_by_recursion(&lqr, &policy, horizon);
        assert_close(&d3, &d2, 1e-11, max_col_norm(&d2), "routes (2) vs (3), diagonal gain");
    }

    #[test]
    fn infinite_horizon_adjoint_matches_the_differentiated_lyapunov_equation(seed in any::<u64>(), n in 1usize..5, m in 1usize..4) {
        let mut rng = stream(seed, 1);
        let lqr = random_lqr(&mut rng, n, m, 3, 50);
        let k = stabilizing_gain(&lqr, &mut rng, 0.3);
        let policy = linear_policy(&k, &random_cov(&mut rng, m));
        let adjoint = lqr.exact_jacobian(&policy, Horizon::Infinite).unwrap();
        let direct = jacobian_by_direct_lyapunov(&lqr, &policy);
        assert_close(&adjoint, &direct, 1e-10, max_col_norm(&direct), "adjoint vs direct dP");
    }

    #[test]
    fn exact_gradients_match_finite_differences(seed in any::<u64>(), n in 1usize..4, m in 1usize..4) {
        let mut rng = stream(seed, 2);
        // Full gain, general A, B, both horizons.
        let lqr = random_lqr(&mut rng, n, m, 2, 25);
        let k = stabilizing_gain(&lqr, &mut rng, 0.3);
        let policy = linear_policy(&k, &random_cov(&mut rng, m));
        for horizon in [Horizon::Finite(25), Horizon::Infinite] {
            let d = lqr.exact_jacobian(&policy, horizon).unwrap();
            let fd = jacobian_by_finite_differences(&lqr, &policy, horizon);
            assert_close(&d, &fd, 1e-6, max_col_norm(&d), "full gain vs finite differences");
        }
        // Diagonal gain on the paper's LQR (stabilizing: |1 + k_j| < γ^{-1/2}) and on a general
        // square system with a contracting A.
        let paper = Lqr::paper(n).unwrap();
        let theta: Vec<f64> = (0..n).map(|_| rng.random_range(-1.9..0.0)).collect();
        let policy = diag_policy(&theta, rng.random_range(0.3..2.0));
        for horizon in [Horizon::Finite(50), Horizon::Infinite] {
            let d = paper.exact_jacobian(&policy, horizon).unwrap();
            let fd = jacobian_by_finite_differences(&paper, &policy, horizon);
            assert_close(&d, &fd, 1e-6, max_col_norm(&d), "paper diagonal vs finite differences");
        }
        let general = Lqr::builder(n)
            .a(uniform_mat(&mut rng, n, n, 0.5 / n as f64))
            .b(uniform_mat(&mut rng, n, n, 1.0))
            .build()
            .unwrap();
        let mut theta: Vec<f64> = (0..n).map(|_| rng.random_range(-0.3..0.3)).collect();
        while general.check_stabilizing(&general.closed_loop(&diag_policy(&theta, 1.0).gain_matrix_mat())).is_err() {
            theta.iter_mut().for_each(|t| *t *= 0.5);
        }
        let policy = diag_policy(&theta, 0.8);
        for horizon in [Horizon::Finite(20), Horizon::Infinite] {
            let d = general.exact_jacobian(&policy, horizon).unwrap();
            let fd = jacobian_by_finite_differences(&general, &policy, horizon);
            assert_close(&d, &fd, 1e-6, max_col_norm(&d), "general diagonal vs finite differences");
        }
    }

    #[test]
    fn scalarized_gradient_vanishes_at_the_optimal_gain(seed in any::<u64>(), n in 1usize..5, m in 1usize..4) {
        // K* minimizes the scalarized infinite-horizon cost for any M₀ and Σ, so D^∞ω = 0.
        let mut rng = stream(seed, 3);
        let q = 3;
        let lqr = random_lqr(&mut rng, n, m, q, 50);
        let w = random_weights(&mut rng, q);
        let expert = lqr.expert_policy(&w, rng.random_range(0.3..2.0)).unwrap();
        let linear = matches!(expert.mean_model(), MeanModel::Linear { .. });
        prop_assert_eq!(linear, !lqr.is_decoupled());
        let d = lqr.exact_jacobian(&expert, Horizon::Infinite).unwrap();
        let dw = dot(&d, &w);
        prop_assert!(norm(&dw) <= 1e-9 * max_col_norm(&d), "Dω = {:?}, D = {:?}", dw, d);
    }
}

trait GainMat {
    fn gain_matrix_mat(&self) -> Mat<f64>;
}

impl GainMat for GaussianPolicy {
    fn gain_matrix_mat(&self) -> Mat<f64> {
        let (n, m) = (
            girl_policy::ActionSampler::state_dim(self),
            girl_policy::ActionSampler::action_dim(self),
        );
        let k = self.gain_matrix();
        Mat::from_fn(m, n, |i, j| k[i * n + j])
    }
}

// ---------------------------------------------------------------------------------------------
// Monte-Carlo
// ---------------------------------------------------------------------------------------------

/// Per-episode discounted feature returns `R_{i,r} = Σ_t γ^t φ_r(t)`, and for each objective
/// the z-score `(mean − J_r^T) / (sd_{ddof=1}/√N)`.
fn return_z_scores(lqr: &Lqr, policy: &GaussianPolicy, n_episodes: usize, seed: u64) -> Vec<f64> {
    let data = lqr.simulate(policy, n_episodes, seed).unwrap();
    let exact = lqr
        .exact_values(policy, Horizon::Finite(lqr.horizon()))
        .unwrap();
    let q = lqr.n_objectives();
    (0..q)
        .map(|r| {
            let returns: Vec<f64> = data
                .episodes()
                .map(|e| {
                    (0..e.len())
                        .map(|t| lqr.gamma().powi(t as i32) * e.features(t)[r])
                        .sum()
                })
                .collect();
            let nf = returns.len() as f64;
            let mean = returns.iter().sum::<f64>() / nf;
            let var = returns.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (nf - 1.0);
            (mean - exact[r]) / (var / nf).sqrt()
        })
        .collect()
}

#[test]
fn monte_carlo_returns_converge_to_the_finite_horizon_values() {
    // Paper 2-D LQR with the expert for ω = (0.3, 0.7): 4000 episodes of 50 steps.
    // Measured z-scores (seed 2016): see the assertion message.
    let lqr = Lqr::paper(2).unwrap();
    let expert = lqr.expert_policy(&[0.3, 0.7], 1.0).unwrap();
    let z = return_z_scores(&lqr, &expert, 4000, 2016);
    assert!(z.iter().all(|z| z.abs() < 4.0), "z = {z:?}");
    // The 1-D MLE setting of §7.4: φ₁ = −s², φ₂ = −a², s0 ~ U[−3, 3], expert std 1.
    let lqr = Lqr::builder(1)
        .objectives(
            vec![mat(&[&[1.0]]), mat(&[&[0.0]])],
            vec![mat(&[&[0.0]]), mat(&[&[1.0]])],
        )
        .initial_state(InitialState::Uniform { half_width: 3.0 })
        .build()
        .unwrap();
    let expert = lqr.expert_policy(&[0.4, 0.6], 1.0).unwrap();
    let z = return_z_scores(&lqr, &expert, 4000, 7);
    assert!(z.iter().all(|z| z.abs() < 4.0), "z = {z:?}");
    // A general system with a full gain and correlated noise.
    let mut rng = stream(44, 0);
    let lqr = random_lqr(&mut rng, 3, 2, 2, 30);
    let k = stabilizing_gain(&lqr, &mut rng, 0.2);
    let policy = linear_policy(&k, &random_cov(&mut rng, 2));
    let z = return_z_scores(&lqr, &policy, 3000, 8);
    assert!(z.iter().all(|z| z.abs() < 4.0), "z = {z:?}");
}

#[test]
fn monte_carlo_score_moments_match_the_closed_forms() {
    // F̂ = mean_i Σ_t γ^t g_t g_tᵀ against discounted_fisher, entry by entry within 4 standard
    // errors; for a linear model with correlated noise (Σ⁻¹ ⊗ M_t) and a diagonal model with a
    // full covariance (Σ⁻¹ ∘ M_t).
    let mut rng = stream(45, 0);
    let lqr = random_lqr(&mut rng, 2, 2, 1, 20);
    let k = stabilizing_gain(&lqr, &mut rng, 0.2);
    let cov = mat(&[&[1.0, 0.6], &[0.6, 2.0]]);
    let linear = linear_policy(&k, &cov);
    let diagonal = GaussianPolicy::new(
        MeanModel::Diagonal { dim: 2 },
        vec![k[(0, 0)], k[(1, 1)]],
        vec![1.0, 0.6, 0.6, 2.0],
    )
    .unwrap();
    for policy in [linear, diagonal] {
        let exact = lqr.discounted_fisher(&policy).unwrap();
        let data = lqr.simulate(&policy, 3000, 9).unwrap();
        let d = policy.n_params();
        let mut per_episode = Vec::new();
        let mut g = vec![0.0; d];
        for e in data.episodes() {
            let mut c = Mat::<f64>::zeros(d, d);
            for t in 0..e.len() {
                policy.score(e.state(t), e.action(t), &mut g);
                let w = lqr.gamma().powi(t as i32);
                for i in 0..d {
                    for j in 0..d {
                        c[(i, j)] += w * g[i] * g[j];
                    }
                }
            }
            per_episode.push(c);
        }
        let nf = per_episode.len() as f64;
        for i in 0..d {
            for j in 0..d {
                let xs: Vec<f64> = per_episode.iter().map(|c| c[(i, j)]).collect();
                let mean = xs.iter().sum::<f64>() / nf;
                let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (nf - 1.0);
                let z = (mean - exact[(i, j)]) / (var / nf).sqrt();
                assert!(
                    z.abs() < 4.0,
                    "entry ({i},{j}): {mean} vs {} (z = {z})",
                    exact[(i, j)]
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// eNAC target
// ---------------------------------------------------------------------------------------------

#[test]
fn enac_target_is_the_natural_gradient_up_to_gamma_to_the_horizon_on_the_paper_lqr() {
    // Decoupled case (A = B = I, diagonal everything, Σ = σ²I): per dimension p both
    // x*_p = Σ_t γ^{2t} m_t(−2σ²e_t) / Σ_t γ^{2t} m_t and (F_γ⁻¹∇J^T)_p = Σ_t γ^t m_t(−2σ²e_t) /
    // Σ_t γ^t m_t are weighted averages of −2σ²e_t, with m_t = M_t(p,p) and
    // e_t = R_r k + γP⁽ᵀ⁻ᵗ⁻¹⁾f (f = 1 + k). Since P⁽ʰ⁾ = P^∞(1 − γ^h f^{2h}),
    // e_t = e^∞ + δ_t with |δ_t| = γ^{T−t} |f|^{2(T−t)−1} P^∞, so both lie within
    // 2σ² Σ_t w_t|δ_t| of −2σ²e^∞ and
    //   |x* − F_γ⁻¹∇J^T| ≤ tol = 4σ² γ^T P^∞ Σ_t m_t |f|^{2(T−t)−1} / Σ_t γ^{2t} m_t
    // (using γ^{2t}γ^{T−t} ≤ γ^T, γ^tγ^{T−t} = γ^T and Σ_t γ^t m_t ≥ Σ_t γ^{2t} m_t): O(γ^T).
    for (w, std) in [(vec![0.3, 0.7], 1.0), (vec![0.2, 0.7, 0.1], 0.5)] {
        let n = w.len();
        let lqr = Lqr::paper(n).unwrap();
        let g = lqr.gamma();
        let big_t = lqr.horizon();
        let expert = lqr.expert_policy(&w, std).unwrap();
        let x = lqr.enac_target(&expert).unwrap();
        let fisher = lqr.discounted_fisher(&expert).unwrap();
        let dt = lqr.exact_jacobian(&expert, Horizon::Finite(big_t)).unwrap();
        let natural = fisher.llt(faer::Side::Lower).unwrap().solve(&dt);
        let moments = lqr.state_second_moments(&expert, big_t).unwrap();
        let theta = expert.params().to_vec();
        let s2 = std * std;
        for p in 0..n {
            let f = 1.0 + theta[p];
            let den: f64 = (0..big_t)
                .map(|t| g.powi(2 * t as i32) * moments[t][(p, p)])
                .sum();
            let tail: f64 = (0..big_t)
                .map(|t| moments[t][(p, p)] * f.abs().powi(2 * (big_t - t) as i32 - 1))
                .sum();
            for r in 0..n {
                let (q, rr) = (lqr.q(r)[(p, p)], lqr.r(r)[(p, p)]);
                let p_inf = (q + theta[p].powi(2) * rr) / (1.0 - g * f * f);
                let tol = 4.0 * s2 * g.powi(big_t as i32) * p_inf * tail / den;
                let diff = (x[(p, r)] - natural[(p, r)]).abs();
                assert!(diff <= tol, "({p},{r}): |x* − F⁻¹∇J| = {diff:e} > {tol:e}");
                // Both close to the infinite-horizon natural gradient −2σ²e^∞ as well.
                let e_inf = rr * theta[p] + g * p_inf * f;
                assert!((x[(p, r)] + 2.0 * s2 * e_inf).abs() <= tol);
            }
        }
    }
}

#[test]
fn enac_target_for_a_full_gain_tends_to_minus_two_sigma_e() {
    // Linear model on a general system: with E_r constant in t (long horizon), the normal
    // equations Σ_t γ^{2t}(Σ⁻¹ ⊗ M_t) x = Σ_t γ^{2t} vec(−2E_rM_t) are solved by
    // x = vec(−2ΣE_r^∞); also F_γ⁻¹∇J^T → the same. γ^400 ≈ 5e-19.
    let mut rng = stream(46, 0);
    let lqr = random_lqr(&mut rng, 3, 2, 2, 400);
    let k = stabilizing_gain(&lqr, &mut rng, 0.2);
    let cov = random_cov(&mut rng, 2);
    let policy = linear_policy(&k, &cov);
    let v = lqr.view(&policy).unwrap();
    let f = lqr.closed_loop(&v.k);
    let x = lqr.enac_target(&policy).unwrap();
    let natural = lqr
        .discounted_fisher(&policy)
        .unwrap()
        .llt(faer::Side::Lower)
        .unwrap()
        .solve(&lqr.exact_jacobian(&policy, Horizon::Finite(400)).unwrap());
    for r in 0..2 {
        let p = lqr.lyapunov_value(&v, &f, r).unwrap();
        let e = lqr.r(r) * &v.k + lqr.gamma() * (lqr.b().transpose() * &p * &f);
        let target = -2.0 * (&cov * &e);
        let expected = Mat::from_fn(6, 1, |i, _| target[(i / 3, i % 3)]);
        let scale = max_abs(&expected);
        let xr = Mat::from_fn(6, 1, |i, _| x[(i, r)]);
        let nr = Mat::from_fn(6, 1, |i, _| natural[(i, r)]);
        assert_close(&xr, &expected, 1e-9, scale, "x* vs −2ΣE");
        assert_close(&nr, &expected, 1e-9, scale, "F⁻¹∇J vs −2ΣE");
    }
}

#[test]
fn enac_target_rejects_a_singular_normal_matrix() {
    // One step from a fixed start: E[g gᵀ] = Σ⁻¹ ⊗ s0 s0ᵀ has rank m for a full gain.
    let lqr = Lqr::builder(2).horizon(1).build().unwrap();
    let k = mat(&[&[-0.5, 0.0], &[0.0, -0.5]]);
    let policy = linear_policy(&k, &Mat::identity(2, 2));
    assert!(matches!(
        lqr.enac_target(&policy),
        Err(EnvError::NotPositiveDefinite { .. })
    ));
    // The diagonal model only sees the diagonal of M₀: fine.
    assert!(lqr.enac_target(&diag_policy(&[-0.5, -0.5], 1.0)).is_ok());
}

// ---------------------------------------------------------------------------------------------
// Environment, simulation, policies
// ---------------------------------------------------------------------------------------------

#[test]
fn environment_steps_follow_the_dynamics_and_features() {
    let mut rng = stream(47, 0);
    let lqr = random_lqr(&mut rng, 3, 2, 2, 10);
    let s = [0.5, -1.0, 2.0];
    let a = [0.3, -0.7];
    let mut next = [0.0; 3];
    let mut phi = [0.0; 2];
    let t = lqr.step(&s, &a, &mut rng, &mut next, &mut phi);
    assert_eq!(t, Transition::Continue);
    let sv = Mat::from_fn(3, 1, |i, _| s[i]);
    let av = Mat::from_fn(2, 1, |i, _| a[i]);
    let expected = lqr.a() * &sv + lqr.b() * &av;
    for i in 0..3 {
        assert!((next[i] - expected[(i, 0)]).abs() <= 1e-14);
    }
    for r in 0..2 {
        let c =
            (sv.transpose() * lqr.q(r) * &sv)[(0, 0)] + (av.transpose() * lqr.r(r) * &av)[(0, 0)];
        assert!((phi[r] + c).abs() <= 1e-13);
    }
    // Paper LQR (diagonal fast path): φ_i = −(sᵀQ_i s + aᵀR_i a), s' = s + a.
    let paper = Lqr::paper(2).unwrap();
    let mut next = [0.0; 2];
    paper.step(&[1.0, 2.0], &[-0.5, 0.5], &mut rng, &mut next, &mut phi);
    assert_eq!(next, [0.5, 2.5]);
    assert!((phi[0] + (0.9 + 0.4 + 0.025 + 0.225)).abs() <= 1e-14);
    assert!((phi[1] + (0.1 + 3.6 + 0.225 + 0.025)).abs() <= 1e-14);
}

#[test]
fn reset_draws_from_the_initial_state_distribution() {
    let mut rng = stream(48, 0);
    let lqr = Lqr::builder(3)
        .initial_state(InitialState::Uniform { half_width: 3.0 })
        .build()
        .unwrap();
    let mut s = [0.0; 3];
    let n = 20_000;
    let mut second = [0.0; 3];
    for _ in 0..n {
        lqr.reset(&mut rng, &mut s);
        for j in 0..3 {
            assert!(s[j].abs() <= 3.0);
            second[j] += s[j] * s[j];
        }
    }
    let m0 = lqr.initial_second_moment();
    for j in 0..3 {
        assert_eq!(m0[(j, j)], 3.0);
        // Var(s²) = E[s⁴] − 9 = 81/5 − 9 = 7.2 for U[−3, 3].
        assert!((second[j] / n as f64 - 3.0).abs() <= 4.0 * (7.2f64 / n as f64).sqrt());
    }
    let paper = Lqr::paper(2).unwrap();
    paper.reset(&mut rng, &mut s[..2]);
    assert_eq!(&s[..2], &[-10.0, -10.0]);
    assert_eq!(paper.initial_second_moment()[(0, 1)], 100.0);
}

#[test]
fn simulate_is_reproducible_and_shaped() {
    let lqr = Lqr::paper(2).unwrap();
    let expert = lqr.expert_policy(&[0.5, 0.5], 1.0).unwrap();
    let d = lqr.simulate(&expert, 5, 3).unwrap();
    assert_eq!(d.n_episodes(), 5);
    assert_eq!(d.total_steps(), 5 * PAPER_HORIZON);
    assert_eq!((d.state_dim(), d.action_dim(), d.feature_dim()), (2, 2, 2));
    assert!(d.terminal().iter().all(|t| !t));
    assert_eq!(d, lqr.simulate(&expert, 5, 3).unwrap());
    assert_ne!(d, lqr.simulate(&expert, 5, 4).unwrap());
    // Same as a manual rollout on stream(seed, 0).
    let manual = girl_mdp::rollout(&lqr, &expert, 5, PAPER_HORIZON, &mut stream(3, 0)).unwrap();
    assert_eq!(d, manual);
    for e in d.episodes() {
        assert_eq!(e.state(0), &[-10.0, -10.0]);
        for t in 1..e.len() {
            for j in 0..2 {
                assert!((e.state(t)[j] - (e.state(t - 1)[j] + e.action(t - 1)[j])).abs() <= 1e-12);
            }
        }
    }
}

#[test]
fn expert_policy_uses_the_right_mean_model() {
    let paper = Lqr::paper(3).unwrap();
    let w = [0.2, 0.7, 0.1];
    let expert = paper.expert_policy(&w, 1.0).unwrap();
    assert_eq!(expert.mean_model(), &MeanModel::Diagonal { dim: 3 });
    let k = paper.optimal_gain(&w).unwrap();
    assert_eq!(expert.params(), &[k[(0, 0)], k[(1, 1)], k[(2, 2)]]);
    assert_eq!(
        expert.covariance(),
        &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    );
    let mut rng = stream(49, 0);
    let general = random_lqr(&mut rng, 3, 2, 2, 10);
    let expert = general.expert_policy(&[0.5, 0.5], 0.5).unwrap();
    assert_eq!(
        expert.mean_model(),
        &MeanModel::Linear {
            state_dim: 3,
            action_dim: 2
        }
    );
    let k = general.optimal_gain(&[0.5, 0.5]).unwrap();
    assert_eq!(expert.gain_matrix_mat(), k);
    assert_eq!(expert.covariance(), &[0.25, 0.0, 0.0, 0.25]);
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

#[test]
fn bad_inputs_are_typed_errors() {
    let lqr = Lqr::paper(2).unwrap();
    // Non-stabilizing diagonal gain for the infinite horizon: |1 + k| ≥ γ^{-1/2} ≈ 1.054.
    let unstable = diag_policy(&[-0.5, 0.1], 1.0);
    match lqr.exact_values(&unstable, Horizon::Infinite) {
        Err(EnvError::GainNotStabilizing {
            spectral_radius,
            component: Some(1),
            ..
        }) => assert!((spectral_radius - 1.1).abs() < 1e-15),
        other => panic!("unexpected {other:?}"),
    }
    assert!(matches!(
        lqr.exact_jacobian(&unstable, Horizon::Infinite),
        Err(EnvError::GainNotStabilizing { .. })
    ));
    // ... while the finite horizon is fine.
    assert!(lqr.exact_values(&unstable, Horizon::Finite(50)).is_ok());
    // γ = 1 with an infinite horizon, and for the Riccati solver; finite horizons work.
    let episodic = Lqr::builder(2).gamma(1.0).build().unwrap();
    let stable = diag_policy(&[-0.5, -0.5], 1.0);
    assert_eq!(
        episodic.exact_values(&stable, Horizon::Infinite),
        Err(EnvError::UndiscountedInfiniteHorizon)
    );
    assert_eq!(
        episodic.optimal_gain(&[0.5, 0.5]).unwrap_err(),
        EnvError::UndiscountedInfiniteHorizon
    );
    assert!(
        episodic
            .exact_jacobian(&stable, Horizon::Finite(10))
            .is_ok()
    );
    // γ out of range.
    for g in [0.0, -0.1, 1.5, f64::NAN] {
        assert!(matches!(
            Lqr::builder(2).gamma(g).build(),
            Err(EnvError::InvalidParameter(p)) if p.name == "gamma"
        ));
    }
    // Wrong dimensions.
    assert!(matches!(
        Lqr::builder(2).a(Mat::identity(3, 3)).build(),
        Err(EnvError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        Lqr::builder(2).b(Mat::identity(3, 2)).build(),
        Err(EnvError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        Lqr::builder(2)
            .initial_state(InitialState::Fixed(vec![1.0; 3]))
            .build(),
        Err(EnvError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        Lqr::builder(1)
            .objectives(vec![mat(&[&[1.0]])], vec![])
            .build(),
        Err(EnvError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        lqr.exact_values(&diag_policy(&[-0.5; 3], 1.0), Horizon::Finite(5)),
        Err(EnvError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        lqr.simulate(&diag_policy(&[-0.5; 3], 1.0), 2, 0),
        Err(EnvError::DimensionMismatch { .. })
    ));
    // Weights.
    assert_eq!(
        lqr.optimal_gain(&[1.0]).unwrap_err(),
        EnvError::WeightsLength {
            expected: 2,
            found: 1
        }
    );
    for w in [[0.5, 0.6], [1.2, -0.2], [f64::NAN, 1.0]] {
        assert!(matches!(
            lqr.optimal_gain(&w),
            Err(EnvError::WeightsNotOnSimplex { .. })
        ));
    }
    assert!(lqr.optimal_gain(&[0.5, 0.5 + 1e-10]).is_ok());
    // Objectives that are not symmetric / not PSD, parameters out of range.
    assert!(matches!(
        Lqr::builder(2)
            .objectives(
                vec![mat(&[&[1.0, 0.5], &[0.0, 1.0]])],
                vec![Mat::identity(2, 2)]
            )
            .build(),
        Err(EnvError::NotSymmetric { .. })
    ));
    assert!(matches!(
        Lqr::builder(2)
            .objectives(
                vec![mat(&[&[1.0, 2.0], &[2.0, 1.0]])],
                vec![Mat::identity(2, 2)]
            )
            .build(),
        Err(EnvError::NotPositiveDefinite {
            semidefinite: true,
            ..
        })
    ));
    assert!(matches!(
        Lqr::builder(2).epsilon(1.5).build(),
        Err(EnvError::InvalidParameter(p)) if p.name == "epsilon"
    ));
    assert!(matches!(
        Lqr::builder(2).horizon(0).build(),
        Err(EnvError::InvalidParameter(p)) if p.name == "horizon"
    ));
    assert!(matches!(
        Lqr::builder(0).build(),
        Err(EnvError::InvalidParameter(p)) if p.name == "dim"
    ));
    assert!(matches!(
        Lqr::builder(2)
            .initial_state(InitialState::Uniform { half_width: 0.0 })
            .build(),
        Err(EnvError::InvalidParameter(_))
    ));
    assert!(matches!(
        Lqr::builder(2)
            .a(mat(&[&[1.0, f64::INFINITY], &[0.0, 1.0]]))
            .build(),
        Err(EnvError::NonFinite { .. })
    ));
    // Riccati: R + γBᵀPB singular (Q = R = 0), and an unstabilizable system (A = 2, B = 0).
    let degenerate = Lqr::builder(1)
        .objectives(vec![mat(&[&[0.0]])], vec![mat(&[&[0.0]])])
        .build()
        .unwrap();
    assert!(matches!(
        degenerate.optimal_gain(&[1.0]),
        Err(EnvError::NotPositiveDefinite {
            semidefinite: false,
            ..
        })
    ));
    let uncontrollable = Lqr::builder(1)
        .a(mat(&[&[2.0]]))
        .b(mat(&[&[0.0]]))
        .build()
        .unwrap();
    assert!(matches!(
        uncontrollable.optimal_gain(&[1.0]),
        Err(EnvError::RiccatiNotConverged { .. })
    ));
    // Policy errors pass through.
    assert!(matches!(
        lqr.expert_policy(&[0.5, 0.5], 0.0),
        Err(EnvError::Policy(_))
    ));
}

#[test]
fn errors_are_send_sync_and_display() {
    fn assert_send_sync<T: Send + Sync + std::error::Error + 'static>() {}
    assert_send_sync::<EnvError>();
    let e = EnvError::GainNotStabilizing {
        spectral_radius: 1.1,
        limit: 1.05,
        component: Some(1),
    };
    assert!(e.to_string().contains("component 1"));
    let e: EnvError = girl_mdp::MdpError::EmptyDataset.into();
    assert_eq!(e.to_string(), "the dataset has no episodes");
}

#[test]
fn accessors_report_the_configuration() {
    let lqr = Lqr::paper(3).unwrap();
    assert_eq!(
        (lqr.state_dim(), lqr.action_dim(), lqr.n_objectives()),
        (3, 3, 3)
    );
    assert_eq!((lqr.gamma(), lqr.horizon()), (0.9, 50));
    assert_eq!(lqr.initial_state(), &InitialState::Fixed(vec![-10.0; 3]));
    assert!(lqr.is_decoupled());
    assert_eq!(lqr.q(1)[(1, 1)], 0.9);
    assert_eq!(lqr.q(1)[(0, 0)], 0.1);
    assert_eq!(lqr.r(1)[(1, 1)], 0.1);
    assert_eq!(lqr.r(1)[(2, 2)], 0.9);
    assert_eq!(lqr.a(), Mat::<f64>::identity(3, 3));
    let lqr = Lqr::builder(2).b(mat(&[&[1.0], &[0.5]])).build().unwrap();
    assert_eq!(lqr.action_dim(), 1);
    assert!(!lqr.is_decoupled());
    // R_i for m < n: ε at (i, i) when i < m, 1 − ε elsewhere.
    assert_eq!(lqr.r(0)[(0, 0)], 0.1);
    assert_eq!(lqr.r(1)[(0, 0)], 0.9);
    let k = lqr.optimal_gain(&[0.5, 0.5]).unwrap();
    assert_eq!((k.nrows(), k.ncols()), (1, 2));
}
