//! Linear GIRL (docs/method.md §5) against independent truths.
mod common;

use common::*;
use faer::Mat;
use girl_solve::{Girl, GirlNorm, GirlTermination, Pgirl, PreprocessOptions};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

/// Reference QP solver by brute force over supports: on each support S the equality-constrained
/// minimizer of ωᵀGω with 1ᵀω = 1 from the KKT system [G_SS 1; 1ᵀ 0] (solved by LU); keep the
/// candidates that are feasible and satisfy the multiplier signs; return the best objective.
fn brute_force_qp(d: &Mat<f64>) -> (f64, Vec<f64>) {
    use faer::linalg::solvers::Solve;
    let q = d.ncols();
    let g = d.transpose() * d;
    let mut best = (f64::INFINITY, vec![]);
    for mask in 1u32..(1 << q) {
        let s: Vec<usize> = (0..q).filter(|&j| mask >> j & 1 == 1).collect();
        let n = s.len();
        let kkt = Mat::from_fn(n + 1, n + 1, |i, j| match (i < n, j < n) {
            (true, true) => g[(s[i], s[j])],
            (true, false) | (false, true) => 1.0,
            _ => 0.0,
        });
        let rhs = Mat::from_fn(n + 1, 1, |i, _| if i == n { 1.0 } else { 0.0 });
        let x = kkt.partial_piv_lu().solve(&rhs);
        if (0..=n).any(|i| !x[(i, 0)].is_finite()) {
            continue;
        }
        let mut w = vec![0.0; q];
        for (a, &j) in s.iter().enumerate() {
            w[j] = x[(a, 0)];
        }
        if w.iter().any(|v| *v < -1e-12) {
            continue;
        }
        let obj = 0.5 * norm2(&mat_vec(d, &w)).powi(2);
        if obj < best.0 {
            best = (obj, w);
        }
    }
    best
}

/// KKT residual of min ½‖Dω‖² on the simplex: with ∇ = Gω and ν = min over the support of ∇,
/// stationarity on the support and ∇_j ≥ ν off it.
fn kkt_violation(d: &Mat<f64>, w: &[f64]) -> f64 {
    let g = d.transpose() * d;
    let q = w.len();
    let grad: Vec<f64> = (0..q)
        .map(|i| (0..q).map(|j| g[(i, j)] * w[j]).sum())
        .collect();
    let support: Vec<usize> = (0..q).filter(|&j| w[j] > 1e-12).collect();
    let nu = support.iter().map(|&j| grad[j]).sum::<f64>() / support.len() as f64;
    let scale = (0..q).map(|j| g[(j, j)]).fold(0.0f64, f64::max);
    let mut v = 0.0f64;
    for j in 0..q {
        if support.contains(&j) {
            v = v.max((grad[j] - nu).abs());
        } else {
            v = v.max(nu - grad[j]);
        }
    }
    v / scale
}

#[test]
fn qp_matches_brute_force_reference() {
    let mut r = rng(23);
    for case in 0..80 {
        let q = 2 + case % 6;
        let rows = 1 + case % 7;
        let d = Mat::from_fn(rows, q, |_, _| {
            rand::RngExt::random::<f64>(&mut r) * 2.0 - 1.0
        });
        let res = Girl::new().solve(&d).unwrap();
        // The reference solves the same problem: over the features kept by the §4 step 2
        // pre-processing (zero and parallel columns removed).
        let kept = &res.diagnostics.kept;
        let dk = Mat::from_fn(rows, kept.len(), |i, j| d[(i, kept[j])]);
        let (obj, wk) = brute_force_qp(&dk);
        let mut w = vec![0.0; q];
        for (a, &j) in kept.iter().enumerate() {
            w[j] = wk[a];
        }
        assert_on_simplex(&res.weights);
        let ours = 0.5 * norm2(&mat_vec(&d, &res.weights)).powi(2);
        assert!((res.objective - ours).abs() <= 1e-15 * ours.max(1.0));
        assert!(
            ours <= obj + 1e-12 * obj.max(1e-12),
            "case {case}: {ours} vs {obj} {:?} {:?} {:?} {d:?}",
            res.weights,
            w,
            res.diagnostics
        );
        assert!(
            kkt_violation(&d, &res.weights) < 1e-10,
            "case {case}: {} {:?} {:?} {:?}",
            kkt_violation(&d, &res.weights),
            res.weights,
            res.diagnostics,
            w
        );
        if res.diagnostics.termination == GirlTermination::Optimal {
            assert!(
                linf(&res.weights, &w) < 1e-9,
                "case {case}: {:?} {:?} {ours} {obj} {d:?}",
                res.weights,
                w
            );
        }
    }
}

#[test]
fn exact_lqr_recovers_weights_in_every_norm() {
    let mut r = rng(99);
    for dim in 2..=20 {
        let w = random_simplex(&mut r, dim);
        let d = exact_jacobian_inf(&optimal_gain(&w));
        for norm in [GirlNorm::L2, GirlNorm::L1, GirlNorm::Inf] {
            let res = Girl::new().norm(norm).solve(&d).unwrap();
            let err = linf(&res.weights, &w);
            assert!(err < 1e-8, "dim {dim} {norm:?}: {err:e}");
            assert_eq!(res.diagnostics.termination, GirlTermination::Optimal);
        }
    }
}

#[test]
fn non_unique_minimizer_returns_least_norm() {
    // q = 4 > d = 2 with two independent non-negative null vectors: the optimal set
    // {Dω = 0} ∩ Δ is a polytope; the answer is its least-‖ω‖₂ point, checked by brute force
    // over supports (least-norm solution of [D_S; 1ᵀ] ω_S = [0; 1], kept when ω_S ≥ 0).
    let mut r = rng(31);
    for case in 0..20 {
        let a = random_simplex(&mut r, 4);
        let b = random_simplex(&mut r, 4);
        // Rows orthogonal to both a and b.
        let base = Mat::from_fn(4, 2, |i, j| if j == 0 { a[i] } else { b[i] });
        let qr = base.qr();
        let qf = qr.compute_Q();
        let d = Mat::from_fn(2, 4, |i, j| qf[(j, 2 + i)] * (1.0 + i as f64));
        let res = Girl::new().solve(&d).unwrap();
        assert_eq!(res.diagnostics.termination, GirlTermination::OptimalMinNorm);
        assert!(res.diagnostics.delta > 0.0);
        assert!(norm2(&mat_vec(&d, &res.weights)) < 1e-5);
        // Brute force.
        let mut best = (f64::INFINITY, vec![]);
        for mask in 1u32..16 {
            let s: Vec<usize> = (0..4).filter(|&j| mask >> j & 1 == 1).collect();
            let n = s.len();
            let m = Mat::from_fn(3, n, |i, j| if i < 2 { d[(i, s[j])] } else { 1.0 });
            let pinv = m.thin_svd().unwrap().pseudoinverse();
            let x: Vec<f64> = (0..n).map(|j| pinv[(j, 2)]).collect();
            let mut w = vec![0.0; 4];
            for (k, &j) in s.iter().enumerate() {
                w[j] = x[k];
            }
            let resid = norm2(&mat_vec(&d, &w)) + (w.iter().sum::<f64>() - 1.0).abs();
            if resid < 1e-10 && w.iter().all(|v| *v >= -1e-12) && norm2(&w) < best.0 {
                best = (norm2(&w), w);
            }
        }
        assert!(linf(&res.weights, &best.1) < 1e-5, "case {case}");
    }
}

#[test]
fn lp_norms_against_a_grid() {
    // k = 3: the LP optimum is below every grid point of the simplex, and no more than the
    // Lipschitz constant × grid spacing above the best one.
    let mut r = rng(41);
    for case in 0..10 {
        let d = Mat::from_fn(2 + case % 3, 3, |_, _| {
            rand::RngExt::random::<f64>(&mut r) - 0.5
        });
        for norm in [GirlNorm::L1, GirlNorm::Inf] {
            let girl = Girl::new().norm(norm).exponent(1.0);
            let res = girl.solve(&d).unwrap();
            assert_on_simplex(&res.weights);
            let n = 300;
            let mut grid_min = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=n - i {
                    let w = [
                        i as f64 / n as f64,
                        j as f64 / n as f64,
                        (n - i - j) as f64 / n as f64,
                    ];
                    grid_min = grid_min.min(girl.objective(&d, &w));
                }
            }
            assert!(res.objective <= grid_min + 1e-12, "case {case} {norm:?}");
            let lip: f64 = (0..3)
                .map(|j| norm.norm(&(0..d.nrows()).map(|i| d[(i, j)]).collect::<Vec<_>>()))
                .fold(0.0, f64::max);
            assert!(grid_min - res.objective <= 2.0 * lip / n as f64);
        }
    }
}

#[test]
fn exponent_does_not_change_the_minimizer() {
    let d = mat(&[&[1.0, -2.0, 0.5], &[0.3, 0.4, -1.0]]);
    let a = Girl::new().solve(&d).unwrap();
    let b = Girl::new().exponent(1.0).solve(&d).unwrap();
    assert_eq!(a.weights, b.weights);
    assert!((a.objective - 0.5 * b.objective * b.objective).abs() < 1e-15);
    assert!(Girl::new().exponent(0.5).solve(&d).is_err());
}

fn fixed() -> Config {
    Config {
        cases: 64,
        rng_seed: RngSeed::Fixed(0x6112_2016),
        failure_persistence: None,
        ..Config::default()
    }
}

fn jacobian_strategy() -> impl Strategy<Value = Mat<f64>> {
    (1usize..6, 2usize..7).prop_flat_map(|(rows, q)| {
        proptest::collection::vec(-1.0f64..1.0, rows * q)
            .prop_map(move |v| Mat::from_fn(rows, q, |i, j| v[i * q + j]))
    })
}

proptest! {
    #![proptest_config(fixed())]

    #[test]
    fn girl_objective_is_minimal_on_the_simplex(
        d in jacobian_strategy(),
        points in proptest::collection::vec(proptest::collection::vec(0.0f64..1.0, 6), 16),
    ) {
        let q = d.ncols();
        prop_assume!((0..q).any(|j| (0..d.nrows()).any(|i| d[(i, j)] != 0.0)));
        let girl = Girl::new();
        let res = girl.solve(&d).unwrap();
        assert_on_simplex(&res.weights);
        // Random points on the simplex of the kept features (GIRL solves over the features
        // left by the §4 step 2 pre-processing; dropped ones have weight 0).
        let kept = &res.diagnostics.kept;
        for p in &points {
            let mut p: Vec<f64> = p[..q].iter().map(|x| -(1.0 - x).ln()).collect();
            for j in 0..q {
                if !kept.contains(&j) { p[j] = 0.0; }
            }
            let s: f64 = p.iter().sum();
            if s <= 0.0 { continue; }
            let p: Vec<f64> = p.iter().map(|x| x / s).collect();
            let other = girl.objective(&d, &p);
            prop_assert!(res.objective <= other + 1e-12 * other.max(1e-300) + 1e-300);
        }
    }

    #[test]
    fn outputs_are_always_on_the_simplex(d in jacobian_strategy()) {
        prop_assume!((0..d.ncols()).any(|j| (0..d.nrows()).any(|i| d[(i, j)] != 0.0)));
        for p in [Pgirl::new(), Pgirl::new().variant(girl_solve::PlaneVariant::MinNormDirection)] {
            let r = p.solve(&d).unwrap();
            assert_on_simplex(&r.weights);
            prop_assert_eq!(r.weights.len(), d.ncols());
        }
        for norm in [GirlNorm::L1, GirlNorm::L2, GirlNorm::Inf] {
            assert_on_simplex(&Girl::new().norm(norm).solve(&d).unwrap().weights);
        }
    }

    #[test]
    fn permuting_features_permutes_the_weights(
        seed in 0u64..1_000_000,
        q in 2usize..9,
        extra_rows in 0usize..3,
        perm_seed in 0u64..1_000_000,
    ) {
        // A generic near-optimal Jacobian with d ≥ q − 1 (unique answers).
        let mut r = rng(seed);
        let w = random_simplex(&mut r, q);
        let d = jacobian_with_null(&mut r, q - 1 + extra_rows, &w);
        let mut perm: Vec<usize> = (0..q).collect();
        let mut pr = rng(perm_seed);
        for i in (1..q).rev() {
            let j = rand::RngExt::random_range(&mut pr, 0..=i);
            perm.swap(i, j);
        }
        let dp = Mat::from_fn(d.nrows(), q, |i, j| d[(i, perm[j])]);
        let a = Pgirl::new().solve(&d).unwrap().weights;
        let b = Pgirl::new().solve(&dp).unwrap().weights;
        for j in 0..q {
            prop_assert!((b[j] - a[perm[j]]).abs() < 1e-9);
        }
        let a = Girl::new().solve(&d).unwrap().weights;
        let b = Girl::new().solve(&dp).unwrap().weights;
        for j in 0..q {
            prop_assert!((b[j] - a[perm[j]]).abs() < 1e-9);
        }
    }
}

#[test]
fn duplicated_gradient_column_with_data_splits_evenly() {
    // With data, pre-processing looks at the per-step features (§4 step 2a), which here are
    // independent; the Jacobian nevertheless has two equal columns, so the minimizer is not
    // unique and GIRL returns the least-norm one, splitting the weight evenly (docs/method.md §5).
    let w = [0.2, 0.7, 0.1];
    let d3 = exact_jacobian_inf(&optimal_gain(&w));
    let d = Mat::from_fn(3, 4, |i, j| if j < 3 { d3[(i, j)] } else { d3[(i, 1)] });
    let mut r = rng(8);
    let n = 12;
    let feats: Vec<f64> = (0..4 * n)
        .map(|_| rand::RngExt::random::<f64>(&mut r))
        .collect();
    let data = girl_mdp::Dataset::new(
        1,
        1,
        4,
        vec![0.0; n],
        vec![0.0; n],
        feats,
        vec![0, 6, 12],
        vec![false, false],
    )
    .unwrap();
    let res = Girl::new().solve_with_data(&d, &data).unwrap();
    assert!(res.diagnostics.dropped.is_empty());
    assert_eq!(res.diagnostics.termination, GirlTermination::OptimalMinNorm);
    assert!(
        linf(&res.weights, &[0.2, 0.35, 0.1, 0.35]) < 1e-9,
        "{:?}",
        res.weights
    );
    // Jacobian-only: the copy is pruned (§4 step 2b) and the answer is exact.
    let res = Girl::new().solve(&d).unwrap();
    assert!(linf(&res.weights, &[0.2, 0.7, 0.1, 0.0]) < 1e-12);
    assert_eq!(res.diagnostics.termination, GirlTermination::Optimal);
    let _ = PreprocessOptions::default();
}
