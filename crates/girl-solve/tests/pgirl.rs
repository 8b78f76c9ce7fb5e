//! PGIRL (docs/method.md §4) against independent truths.
mod common;

use common::*;
use faer::Mat;
use girl_mdp::Dataset;
use girl_solve::{Branch, DropReason, NullSpaceSelection, Pgirl, PlaneVariant, SearchMode};

fn both_variants() -> [Pgirl; 2] {
    [
        Pgirl::new(),
        Pgirl::new().variant(PlaneVariant::MinNormDirection),
    ]
}

#[test]
fn reference_values_9_two_d_case() {
    // The 4-decimal Jacobian of docs/method.md §9: ω_E = (0.3, 0.7). Rounding limits the match.
    let d = mat(&[&[-158.0775, 67.7475], &[112.6202, -48.2658]]);
    for p in both_variants() {
        let r = p.solve(&d).unwrap();
        assert!(linf(&r.weights, &[0.3, 0.7]) < 1e-5, "{:?}", r.weights);
        assert!(r.diagnostics.dropped.is_empty(), "no column may be pruned");
        assert!(!r.diagnostics.projected);
    }
    let r = Pgirl::new().solve(&d).unwrap();
    assert_eq!(r.diagnostics.branch, Branch::UniqueNullVector);
    assert_eq!(r.diagnostics.null_space_dim, 1);
}

#[test]
fn closed_form_reproduces_reference_values_9() {
    // The test helper's closed form against the reference numbers of docs/method.md §9.
    let k = optimal_gain(&[0.3, 0.7]);
    assert!(linf(&k, &[-0.469941, -0.704217]) < 1e-6);
    let d = exact_jacobian_inf(&k);
    let want = [[-158.0775, 67.7475], [112.6202, -48.2658]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((d[(i, j)] - want[i][j]).abs() < 1e-4);
        }
    }
    let d3 = exact_jacobian_inf(&optimal_gain(&[0.2, 0.7, 0.1]));
    let want3 = [
        [-217.4407, 54.3602, 54.3602],
        [112.6202, -48.2658, 112.6202],
        [35.8035, 35.8035, -322.2311],
    ];
    for i in 0..3 {
        for j in 0..3 {
            assert!((d3[(i, j)] - want3[i][j]).abs() < 1e-4);
        }
    }
    assert!(norm2(&mat_vec(&d3, &[0.2, 0.7, 0.1])) < 1e-11);
}

#[test]
fn exact_infinite_horizon_lqr_recovers_weights_dims_2_to_20() {
    let mut r = rng(20160212);
    for dim in 2..=20 {
        for _ in 0..3 {
            let w = random_simplex(&mut r, dim);
            let d = exact_jacobian_inf(&optimal_gain(&w));
            for p in both_variants() {
                let res = p.solve(&d).unwrap();
                let err = linf(&res.weights, &w);
                assert!(err < 1e-8, "dim {dim}: error {err:e}");
                assert!(res.diagnostics.dropped.is_empty());
                assert!(!res.diagnostics.projected);
                assert_eq!(res.diagnostics.null_space_dim, 1);
                assert_eq!(res.diagnostics.rank_d, dim - 1);
            }
        }
    }
}

#[test]
fn exact_finite_horizon_lqr_is_about_1e5_off() {
    // The expert's gain is optimal for the infinite horizon, so D⁵⁰ω_E ≠ 0 and the recovered
    // weights are ≈1e-5 off (docs/method.md §2). Measured: 1.6e-5 .. 6.6e-5 over dims 2..20.
    let mut r = rng(7);
    for dim in 2..=20 {
        let w = random_simplex(&mut r, dim);
        let d = exact_jacobian_finite(&optimal_gain(&w), 50);
        let res = Pgirl::new().solve(&d).unwrap();
        let err = linf(&res.weights, &w);
        assert!(err > 1e-7 && err < 3e-4, "dim {dim}: error {err:e}");
    }
}

/// `G⁻¹1 / (1ᵀG⁻¹1)` by Gaussian elimination, independent of the SVD route.
fn closed_form(d: &Mat<f64>) -> Vec<f64> {
    let q = d.ncols();
    let g = d.transpose() * d;
    let lu = g.partial_piv_lu();
    let ones = Mat::<f64>::from_fn(q, 1, |_, _| 1.0);
    use faer::linalg::solvers::Solve;
    let x = lu.solve(&ones);
    let s: f64 = (0..q).map(|i| x[(i, 0)]).sum();
    (0..q).map(|i| x[(i, 0)] / s).collect()
}

#[test]
fn plane_equals_closed_form_when_g_is_invertible() {
    let mut r = rng(11);
    let mut non_negative_cases = 0;
    for case in 0..60 {
        let q = 2 + case % 6;
        let d = q + case % 3;
        // A near-optimal expert plus noise: G is invertible.
        let w = random_simplex(&mut r, q);
        let base = jacobian_with_null(&mut r, d, &w);
        let w2 = random_simplex(&mut r, q);
        let noise = jacobian_with_null(&mut r, d, &w2);
        let dm = Mat::from_fn(d, q, |i, j| base[(i, j)] + 0.05 * noise[(i, j)]);
        let cf = closed_form(&dm);
        let l1: f64 = cf.iter().map(|v| v.abs()).sum();
        let res = Pgirl::new().solve(&dm).unwrap();
        let raw = &res.diagnostics.raw;
        let sign = if raw.iter().zip(&cf).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
            -1.0
        } else {
            1.0
        };
        let err = raw
            .iter()
            .zip(&cf)
            .fold(0.0f64, |m, (a, b)| m.max((a - sign * b / l1).abs()));
        assert!(err < 1e-9, "case {case}: {err:e}");
        if cf.iter().all(|v| *v >= 0.0) {
            non_negative_cases += 1;
            assert!(linf(&res.weights, &cf) < 1e-9);
            assert!(!res.diagnostics.projected);
            // GIRL agrees with PGIRL whenever the closed form is non-negative (docs/method.md §4).
            let girl = girl_solve::Girl::new().solve(&dm).unwrap();
            assert!(linf(&girl.weights, &cf) < 1e-9, "case {case}");
        } else {
            assert!(res.diagnostics.projected);
        }
        assert_on_simplex(&res.weights);
    }
    assert!(non_negative_cases > 10);
}

#[test]
fn duplicated_and_zero_columns_of_d() {
    let w = [0.2, 0.7, 0.1];
    let d3 = exact_jacobian_inf(&optimal_gain(&w));
    // Columns: 0, 1, 2 of the exact Jacobian, 3 = copy of 1, 4 = zero, 5 = 3 × column 2.
    let d = Mat::from_fn(3, 6, |i, j| match j {
        0..=2 => d3[(i, j)],
        3 => d3[(i, 1)],
        4 => 0.0,
        _ => 3.0 * d3[(i, 2)],
    });
    for p in both_variants() {
        let r = p.solve(&d).unwrap();
        assert!(linf(&r.weights, &[0.2, 0.7, 0.1, 0.0, 0.0, 0.0]) < 1e-12);
        let reasons: Vec<_> = r
            .diagnostics
            .dropped
            .iter()
            .map(|x| (x.index, x.reason))
            .collect();
        assert_eq!(reasons.len(), 3);
        assert!(matches!(
            reasons[0],
            (3, DropReason::ParallelGradient { kept: 1, .. })
        ));
        assert!(matches!(reasons[1], (4, DropReason::ZeroGradient { .. })));
        assert!(matches!(
            reasons[2],
            (5, DropReason::ParallelGradient { kept: 2, .. })
        ));
        assert_eq!(r.diagnostics.kept, vec![0, 1, 2]);
    }
}

/// A dataset with the given per-step features (`q` per step), fixed-length episodes unless
/// `terminal` says otherwise.
fn dataset(
    q: usize,
    steps: &[Vec<f64>],
    offsets: Vec<usize>,
    terminal: Vec<bool>,
) -> Dataset<'static> {
    let n = steps.len();
    let feats: Vec<f64> = steps.iter().flatten().copied().collect();
    Dataset::new(
        1,
        1,
        q,
        vec![0.0; n],
        vec![0.0; n],
        feats,
        offsets,
        terminal,
    )
    .unwrap()
}

#[test]
fn degenerate_features_in_the_data() {
    // Five features per step: 0..2 informative (random), 3 = copy of 1, 4 = constant 1.
    let mut r = rng(3);
    let steps: Vec<Vec<f64>> = (0..20)
        .map(|_| {
            let a: Vec<f64> = (0..3)
                .map(|_| rand::RngExt::random::<f64>(&mut r))
                .collect();
            vec![a[0], a[1], a[2], a[1], 1.0]
        })
        .collect();
    let offsets: Vec<usize> = (0..=4).map(|i| 5 * i).collect();
    let data = dataset(5, &steps, offsets.clone(), vec![false; 4]);
    // D: the exact 3-D Jacobian, the duplicate's column equal to column 1, and an arbitrary
    // (estimation-noise-like) column for the constant feature.
    let w = [0.2, 0.7, 0.1];
    let d3 = exact_jacobian_inf(&optimal_gain(&w));
    let d = Mat::from_fn(3, 5, |i, j| match j {
        0..=2 => d3[(i, j)],
        3 => d3[(i, 1)],
        _ => [0.3, -0.1, 0.2][i],
    });
    let res = Pgirl::new().solve_with_data(&d, &data).unwrap();
    assert!(linf(&res.weights, &[0.2, 0.7, 0.1, 0.0, 0.0]) < 1e-12);
    let reasons: Vec<_> = res
        .diagnostics
        .dropped
        .iter()
        .map(|x| (x.index, x.reason))
        .collect();
    assert!(matches!(
        reasons[..],
        [
            (3, DropReason::LinearlyDependentInData { .. }),
            (4, DropReason::ConstantInData { value: 1.0 })
        ]
    ));
    assert_eq!(res.diagnostics.rank_limited_by_episodes, Some(false));
    // The same with the selection computed once and reused.
    let sel = girl_solve::preprocess_dataset(&data, &Default::default()).unwrap();
    let again = Pgirl::new()
        .solve_with_selection(&d, &sel, Some(data.n_episodes()))
        .unwrap();
    assert_eq!(again, res);
    let girl = girl_solve::Girl::new();
    assert_eq!(
        girl.solve_with_selection(&d, &sel).unwrap(),
        girl.solve_with_data(&d, &data).unwrap()
    );

    // With a terminal episode the constant feature rewards episode length and is kept; its
    // column then enters the solve (here it makes the null space empty: PGIRL returns the
    // plane solution with all four kept features).
    let data = dataset(5, &steps, offsets, vec![true, false, false, false]);
    let res = Pgirl::new().solve_with_data(&d, &data).unwrap();
    assert_eq!(res.diagnostics.kept, vec![0, 1, 2, 4]);
    assert_on_simplex(&res.weights);
}

/// Null vector of a `d × (d+1)` matrix by cofactors (`v_j = (−1)^j det(A without column j)`),
/// independent of any SVD.
fn cofactor_null(a: &Mat<f64>) -> Vec<f64> {
    let n = a.ncols();
    (0..n)
        .map(|j| {
            let cols: Vec<usize> = (0..n).filter(|&c| c != j).collect();
            let sub = Mat::from_fn(a.nrows(), n - 1, |r, c| a[(r, cols[c])]);
            let det = sub.partial_piv_lu();
            let u = det.U();
            let p = det.P();
            let mut dv: f64 = (0..n - 1).map(|i| u[(i, i)]).product();
            // Permutation sign.
            let perm: Vec<usize> = p.arrays().0.to_vec();
            let mut seen = vec![false; perm.len()];
            for s in 0..perm.len() {
                if !seen[s] {
                    let mut len = 0;
                    let mut c = s;
                    while !seen[c] {
                        seen[c] = true;
                        c = perm[c];
                        len += 1;
                    }
                    if len % 2 == 0 {
                        dv = -dv;
                    }
                }
            }
            if j % 2 == 1 { -dv } else { dv }
        })
        .collect()
}

fn sparsity(w: &[f64]) -> f64 {
    let l1: f64 = w.iter().map(|v| v.abs()).sum();
    let h: f64 = w.iter().map(|v| v.abs().sqrt()).sum();
    h * h / l1
}

/// Brute force over all supports of size d + 1 of a generic d × q Jacobian (q > d + 1).
fn brute_force_sparsest(d: &Mat<f64>) -> (f64, Vec<usize>) {
    let (rows, q) = (d.nrows(), d.ncols());
    let s = rows + 1;
    let mut best = (f64::INFINITY, Vec::new());
    let mut t: Vec<usize> = (0..s).collect();
    loop {
        let sub = Mat::from_fn(rows, s, |i, j| d[(i, t[j])]);
        let v = cofactor_null(&sub);
        let f = sparsity(&v);
        if f < best.0 * (1.0 - 1e-12) {
            best = (f, t.clone());
        }
        let Some(i) = (0..s).rev().find(|&i| t[i] < q - s + i) else {
            break;
        };
        t[i] += 1;
        for j in i + 1..s {
            t[j] = t[j - 1] + 1;
        }
    }
    best
}

#[test]
fn q_greater_than_d_enumerates_the_sparsest_member() {
    let mut r = rng(5);
    for case in 0..10 {
        let (rows, q) = (2 + case % 2, 6 + case % 3);
        let w = random_simplex(&mut r, q);
        let d = jacobian_with_null(&mut r, rows, &w);
        let (bf, bt) = brute_force_sparsest(&d);
        for p in both_variants() {
            let res = p.solve(&d).unwrap();
            let diag = &res.diagnostics;
            assert_eq!(diag.null_space_dim, q - rows, "case {case}");
            let Branch::SparsestMember {
                mode,
                supports_evaluated,
                best_f,
            } = diag.branch
            else {
                panic!("branch {:?}", diag.branch);
            };
            assert_eq!(mode, SearchMode::Enumerated);
            let n_supports = (0..rows + 1).fold(1usize, |c, i| c * (q - i) / (i + 1));
            assert_eq!(supports_evaluated, n_supports);
            assert!(
                (best_f - bf).abs() < 1e-9 * bf,
                "case {case}: {best_f} vs {bf}"
            );
            let support: Vec<usize> = (0..q).filter(|&j| diag.raw[j] != 0.0).collect();
            assert_eq!(support, bt);
            assert_on_simplex(&res.weights);
            // The raw member is in the null space.
            assert!(norm2(&mat_vec(&d, &diag.raw)) < 1e-12);
        }
    }
}

#[test]
fn q_much_greater_than_d_uses_the_seeded_local_search() {
    let mut r = rng(9);
    let (rows, q) = (3, 30); // C(30, 4) = 27 405 > 10⁴ supports.
    let w = random_simplex(&mut r, q);
    let d = jacobian_with_null(&mut r, rows, &w);
    let a = Pgirl::new().solve(&d).unwrap();
    let b = Pgirl::new().solve(&d).unwrap();
    assert_eq!(a, b, "the local search is reproducible");
    let Branch::SparsestMember {
        mode,
        supports_evaluated,
        best_f,
    } = a.diagnostics.branch
    else {
        panic!()
    };
    assert_eq!(mode, SearchMode::LocalSearch);
    assert!(supports_evaluated > 32 && supports_evaluated < 27_405);
    let (bf, _) = brute_force_sparsest(&d);
    assert!(best_f >= bf * (1.0 - 1e-9));
    // A local optimum with 32 starts: close to the global one on this instance.
    assert!(best_f <= bf * 1.2, "{best_f} vs global {bf}");
    assert_eq!(a.diagnostics.raw.iter().filter(|v| **v != 0.0).count(), 4);
    assert!(norm2(&mat_vec(&d, &a.diagnostics.raw)) < 1e-12);
    assert_on_simplex(&a.weights);
}

#[test]
fn rank_limited_by_episodes_is_reported_with_data() {
    // d = q = 5, but D has rank 2 (as from 2 episodes with REINFORCE).
    let mut r = rng(13);
    let u = Mat::from_fn(5, 2, |_, _| rand::RngExt::random::<f64>(&mut r) - 0.5);
    let v = Mat::from_fn(2, 5, |_, _| rand::RngExt::random::<f64>(&mut r) - 0.5);
    let d = &u * &v;
    let steps: Vec<Vec<f64>> = (0..6)
        .map(|_| {
            (0..5)
                .map(|_| rand::RngExt::random::<f64>(&mut r))
                .collect()
        })
        .collect();
    let data = dataset(5, &steps, vec![0, 3, 6], vec![false, false]);
    let res = Pgirl::new().solve_with_data(&d, &data).unwrap();
    assert!(res.diagnostics.null_space_dim > 1);
    assert_eq!(res.diagnostics.rank_limited_by_episodes, Some(true));
    let res = Pgirl::new().solve(&d).unwrap();
    assert_eq!(res.diagnostics.rank_limited_by_episodes, None);
}

#[test]
fn max_expert_value_selection() {
    // q = 6 > d = 2, ω_E known: the LP picks the null-space member on the simplex maximizing
    // μᵀω. With μ = e_j for a j in the support of a feasible vertex the answer is checked
    // against brute force over vertices of {ω ≥ 0, Σω = 1, Dω = 0}.
    let mut r = rng(17);
    let w = random_simplex(&mut r, 6);
    let d = jacobian_with_null(&mut r, 2, &w);
    let mu: Vec<f64> = (0..6)
        .map(|_| rand::RngExt::random::<f64>(&mut r))
        .collect();
    let res = Pgirl::new()
        .selection(NullSpaceSelection::MaxExpertValue { mu: mu.clone() })
        .solve(&d)
        .unwrap();
    let Branch::MaxExpertValue { expert_value, .. } = res.diagnostics.branch else {
        panic!("{:?}", res.diagnostics.branch)
    };
    assert_on_simplex(&res.weights);
    assert!(norm2(&mat_vec(&d, &res.weights)) < 1e-10);
    // Vertices of the polytope: supports of size 3 with a non-negative null vector.
    let mut best = f64::NEG_INFINITY;
    for a in 0..6 {
        for b in a + 1..6 {
            for c in b + 1..6 {
                let t = [a, b, c];
                let sub = Mat::from_fn(2, 3, |i, j| d[(i, t[j])]);
                let v = cofactor_null(&sub);
                let s: f64 = v.iter().sum();
                let v: Vec<f64> = v.iter().map(|x| x / s).collect();
                if v.iter().all(|x| *x >= -1e-14) {
                    best = best.max(t.iter().zip(&v).map(|(&j, x)| mu[j] * x).sum());
                }
            }
        }
    }
    assert!(best.is_finite() && expert_value > 0.0);
    assert!(
        (expert_value - best).abs() < 1e-10,
        "{expert_value} vs {best}"
    );
    assert!(
        (expert_value - mu.iter().zip(&res.weights).map(|(a, b)| a * b).sum::<f64>()).abs() < 1e-12
    );

    // Infeasible: all columns in one half-plane, so 0 is not in their convex hull.
    let d = mat(&[&[1.0, 2.0, 0.5, 1.5], &[0.1, -0.3, 0.7, 0.2]]);
    let res = Pgirl::new()
        .selection(NullSpaceSelection::MaxExpertValue { mu: vec![1.0; 4] })
        .solve(&d)
        .unwrap();
    assert!(matches!(
        res.diagnostics.branch,
        Branch::MaxExpertValueFallback { .. }
    ));
    let girl = girl_solve::Girl::new().solve(&d).unwrap();
    assert!(linf(&res.weights, &girl.weights) < 1e-12);
}

#[test]
fn single_surviving_feature() {
    // One surviving feature → [1].
    let d = mat(&[&[1.0, 0.0], &[2.0, 0.0]]);
    let r = Pgirl::new().solve(&d).unwrap();
    assert_eq!(r.weights, vec![1.0, 0.0]);
    assert_eq!(r.diagnostics.branch, Branch::SingleFeature);
}

#[test]
fn errors_are_typed() {
    let e = Pgirl::new().solve(&Mat::<f64>::zeros(0, 3)).unwrap_err();
    assert!(matches!(e, girl_solve::SolveError::EmptyJacobian { .. }));
    let e = Pgirl::new().solve(&mat(&[&[1.0, f64::NAN]])).unwrap_err();
    assert!(matches!(e, girl_solve::SolveError::NonFinite { .. }));
    let e = Pgirl::new()
        .selection(NullSpaceSelection::MaxExpertValue { mu: vec![1.0] })
        .solve(&mat(&[&[1.0, -1.0]]))
        .unwrap_err();
    assert!(matches!(
        e,
        girl_solve::SolveError::FeatureCountMismatch { .. }
    ));
    fn send_sync<T: Send + Sync + std::error::Error>() {}
    send_sync::<girl_solve::SolveError>();
}

#[test]
fn mountain_car_shape_six_by_forty_nine() {
    // d = 6, q = 49 (docs/method.md §8): null space of dimension 43, C(49, 7) supports → the seeded
    // local search; the member has the theoretical 7 non-zeros and lies in the null space.
    // MaxExpertValue solves one LP on the same null space.
    let mut r = rng(4);
    let w = random_simplex(&mut r, 49);
    let d = jacobian_with_null(&mut r, 6, &w);
    let res = Pgirl::new().solve(&d).unwrap();
    assert_eq!(res.diagnostics.null_space_dim, 43);
    assert!(matches!(
        res.diagnostics.branch,
        Branch::SparsestMember {
            mode: SearchMode::LocalSearch,
            ..
        }
    ));
    assert_eq!(res.diagnostics.raw.iter().filter(|v| **v != 0.0).count(), 7);
    assert!(norm2(&mat_vec(&d, &res.diagnostics.raw)) < 1e-12);
    assert_on_simplex(&res.weights);
    let mu: Vec<f64> = (0..49).map(|j| (j as f64).sin().abs()).collect();
    let res = Pgirl::new()
        .selection(NullSpaceSelection::MaxExpertValue { mu })
        .solve(&d)
        .unwrap();
    assert!(matches!(
        res.diagnostics.branch,
        Branch::MaxExpertValue { .. }
    ));
    assert!(norm2(&mat_vec(&d, &res.weights)) < 1e-10);
    assert_on_simplex(&res.weights);
}
