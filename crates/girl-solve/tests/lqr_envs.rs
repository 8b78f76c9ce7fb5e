//! End to end with girl-envs (exact LQR Jacobians, simulated data) and girl-gradient.
mod common;

use common::*;
use girl_envs::{Horizon, Lqr};
use girl_gradient::Estimator;
use girl_solve::{
    Domain, GeneralGirl, Girl, LinearReward, ParametricReward, Pgirl, PlaneVariant,
    SearchTermination, data_driven_epsilon, error_bound,
};

#[test]
fn girl_envs_jacobian_matches_the_closed_form() {
    // Two independent routes to the exact Jacobian (girl-envs' Lyapunov adjoint, and the
    // per-dimension closed form of docs/method.md §2 in tests/common).
    let mut r = rng(1);
    for dim in [2, 3, 7] {
        let w = random_simplex(&mut r, dim);
        let lqr = Lqr::paper(dim).unwrap();
        let policy = lqr.expert_policy(&w, 1.0).unwrap();
        let k = optimal_gain(&w);
        for horizon in [Horizon::Infinite, Horizon::Finite(50)] {
            let a = lqr.exact_jacobian(&policy, horizon).unwrap();
            let b = match horizon {
                Horizon::Infinite => exact_jacobian_inf(&k),
                Horizon::Finite(t) => exact_jacobian_finite(&k, t),
            };
            for i in 0..dim {
                for j in 0..dim {
                    assert!((a[(i, j)] - b[(i, j)]).abs() < 1e-8 * b[(i, j)].abs().max(1.0));
                }
            }
        }
    }
}

#[test]
fn exact_jacobians_from_girl_envs_recover_the_expert_dims_2_to_20() {
    let mut r = rng(2);
    let mut worst_inf = 0.0f64;
    let (mut lo_fin, mut hi_fin) = (f64::INFINITY, 0.0f64);
    for dim in 2..=20 {
        for _ in 0..2 {
            let w = random_simplex(&mut r, dim);
            let lqr = Lqr::paper(dim).unwrap();
            let policy = lqr.expert_policy(&w, 1.0).unwrap();
            let d = lqr.exact_jacobian(&policy, Horizon::Infinite).unwrap();
            for err in [
                linf(&Pgirl::new().solve(&d).unwrap().weights, &w),
                linf(
                    &Pgirl::new()
                        .variant(PlaneVariant::MinNormDirection)
                        .solve(&d)
                        .unwrap()
                        .weights,
                    &w,
                ),
                linf(&Girl::new().solve(&d).unwrap().weights, &w),
            ] {
                assert!(err < 1e-8, "dim {dim}: {err:e}");
                worst_inf = worst_inf.max(err);
            }
            // The 50-step Jacobian: the expert is not optimal for it, ≈1e-5 off (docs/method.md §2).
            let d = lqr.exact_jacobian(&policy, Horizon::Finite(50)).unwrap();
            let err = linf(&Pgirl::new().solve(&d).unwrap().weights, &w);
            let err_girl = linf(&Girl::new().solve(&d).unwrap().weights, &w);
            assert!((err - err_girl).abs() < 1e-9);
            assert!(err > 1e-7 && err < 3e-4, "dim {dim}: {err:e}");
            lo_fin = lo_fin.min(err);
            hi_fin = hi_fin.max(err);
        }
    }
    eprintln!("exact D^inf: worst L_inf {worst_inf:.1e}; exact D^50: {lo_fin:.1e} .. {hi_fin:.1e}");
}

#[test]
fn end_to_end_5d_1000_episodes_gb() {
    let w = [0.0188, 0.2683, 0.0816, 0.5197, 0.1116];
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let data = lqr.simulate(&policy, 1000, 42).unwrap();
    let est = girl_gradient::estimate(Estimator::GpomdpBaseline, &data, &policy, 0.9).unwrap();
    let pg = Pgirl::new().solve_with_data(&est.jacobian, &data).unwrap();
    let gi = Girl::new().solve_with_data(&est.jacobian, &data).unwrap();
    let e_pgirl = linf(&pg.weights, &w);
    let e_girl = linf(&gi.weights, &w);
    assert!(pg.diagnostics.dropped.is_empty());
    assert_eq!(pg.diagnostics.rank_limited_by_episodes, Some(false));
    assert!(e_pgirl < 0.05, "{e_pgirl}");
    assert!(e_girl < 0.05, "{e_girl}");
    // Data-driven Theorem 2 radii (δ = 0.05) against the actual column errors w.r.t. the
    // exact finite-horizon Jacobian (what GB estimates).
    let exact = lqr.exact_jacobian(&policy, Horizon::Finite(50)).unwrap();
    let eps = data_driven_epsilon(est.covariance.as_ref().unwrap(), 1000, 0.05).unwrap();
    for j in 0..5 {
        let actual = (0..5)
            .map(|i| (est.jacobian[(i, j)] - exact[(i, j)]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(actual <= eps[j], "column {j}: {actual} > {}", eps[j]);
    }
    let b = error_bound(&est.jacobian, &eps).unwrap();
    eprintln!(
        "5-D, 1000 episodes, GB: PGIRL L_inf {e_pgirl:.2e}, GIRL {e_girl:.2e}; \
         eps_bar {:.3e}, rho {:.3e}, bound {:.3}",
        b.epsilon_bar, b.inradius.radius, b.bound
    );
}

#[test]
fn paper_faithful_girl_agrees_with_the_fast_mode_on_linear_rewards() {
    for (dim, n) in [(2usize, 200usize), (3, 200)] {
        let w: Vec<f64> = if dim == 2 {
            vec![0.3, 0.7]
        } else {
            vec![0.2, 0.7, 0.1]
        };
        let lqr = Lqr::paper(dim).unwrap();
        let policy = lqr.expert_policy(&w, 1.0).unwrap();
        let data = lqr.simulate(&policy, n, 7).unwrap();
        for est in [Estimator::GpomdpBaseline, Estimator::ReinforceBaseline] {
            let d = girl_gradient::jacobian(est, &data, &policy, 0.9).unwrap();
            let fast = Girl::new().solve_with_data(&d, &data).unwrap();
            let slow = GeneralGirl::new(est, 0.9)
                .solve(&data, &policy, &LinearReward::of(&data))
                .unwrap();
            let diag = &slow.diagnostics;
            assert_eq!(diag.starts.len(), 1, "affine reward: one start");
            assert!(diag.evaluations <= girl_solve::DEFAULT_MAX_EVALUATIONS);
            if diag.termination.converged() {
                assert!(linf(&slow.weights, &fast.weights) < 1e-6, "{dim} {est:?}");
                assert!(
                    (slow.objective - fast.objective).abs() <= 1e-9 * fast.objective.max(1e-300),
                    "{} vs {}",
                    slow.objective,
                    fast.objective
                );
            } else {
                assert!(diag.cap_hit);
                assert!(slow.objective >= fast.objective * (1.0 - 1e-12));
            }
            eprintln!(
                "{dim}-D {est:?}: {:?} after {} evaluations, |w - fast| {:.1e}",
                diag.termination,
                diag.evaluations,
                linf(&slow.weights, &fast.weights)
            );
        }
    }
}

/// `R(s, a; z) = Σ_r softmax(z)_r φ_r(s, a)`: non-linear in `z`, unconstrained domain, whose
/// minimizer maps to the simplex minimizer of linear GIRL.
struct SoftmaxReward {
    q: usize,
}

fn softmax(z: &[f64]) -> Vec<f64> {
    let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

impl ParametricReward for SoftmaxReward {
    fn n_params(&self) -> usize {
        self.q
    }
    fn value(&self, ep: &girl_mdp::Episode<'_>, t: usize, z: &[f64]) -> f64 {
        // Allocation-free for small q in spirit; tests only.
        softmax(z)
            .iter()
            .zip(ep.features(t))
            .map(|(a, b)| a * b)
            .sum()
    }
    fn gradient(&self, ep: &girl_mdp::Episode<'_>, t: usize, z: &[f64], out: &mut [f64]) {
        let p = softmax(z);
        let f = ep.features(t);
        let mean: f64 = p.iter().zip(f).map(|(a, b)| a * b).sum();
        for r in 0..self.q {
            out[r] = p[r] * (f[r] - mean);
        }
    }
}

#[test]
fn non_linear_reward_multi_start_unconstrained() {
    let w = [0.3, 0.7];
    let lqr = Lqr::paper(2).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let data = lqr.simulate(&policy, 200, 3).unwrap();
    let est = Estimator::GpomdpBaseline;
    let d = girl_gradient::jacobian(est, &data, &policy, 0.9).unwrap();
    let fast = Girl::new().solve_with_data(&d, &data).unwrap();
    let girl = GeneralGirl::new(est, 0.9).domain(Domain::Unconstrained);
    let res = girl.solve(&data, &policy, &SoftmaxReward { q: 2 }).unwrap();
    assert_eq!(res.diagnostics.starts.len(), 8);
    let omega = softmax(&res.weights);
    assert!(
        linf(&omega, &fast.weights) < 1e-4,
        "{omega:?} vs {:?}",
        fast.weights
    );
    assert!(res.objective <= fast.objective * (1.0 + 1e-6) + 1e-12);
    // The best start is the minimum over the starts, and reproducible.
    let min = res
        .diagnostics
        .starts
        .iter()
        .map(|s| s.objective)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(res.objective, min);
    assert_eq!(
        girl.solve(&data, &policy, &SoftmaxReward { q: 2 }).unwrap(),
        res
    );

    // Analytic ∇C against central finite differences.
    let z = [0.4, -0.3];
    let (c, g) = girl
        .objective_gradient(&data, &policy, &SoftmaxReward { q: 2 }, &z)
        .unwrap();
    for j in 0..2 {
        let h = 1e-5;
        let mut zp = z;
        let mut zm = z;
        zp[j] += h;
        zm[j] -= h;
        let cp = girl
            .objective(&data, &policy, &SoftmaxReward { q: 2 }, &zp)
            .unwrap()
            .0;
        let cm = girl
            .objective(&data, &policy, &SoftmaxReward { q: 2 }, &zm)
            .unwrap()
            .0;
        let fd = (cp - cm) / (2.0 * h);
        assert!((fd - g[j]).abs() < 1e-6 * c.max(1.0), "{fd} vs {}", g[j]);
    }
}

#[test]
fn box_domain_and_cap() {
    let w = [0.2, 0.7, 0.1];
    let lqr = Lqr::paper(3).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let data = lqr.simulate(&policy, 50, 5).unwrap();
    let lower = vec![0.1, 0.2, 0.3];
    let upper = vec![1.0, 1.0, 1.0];
    let girl = GeneralGirl::new(Estimator::Gpomdp, 0.9).domain(Domain::Box {
        lower: lower.clone(),
        upper: upper.clone(),
    });
    let reward = LinearReward::of(&data);
    let res = girl.solve(&data, &policy, &reward).unwrap();
    assert!(res.weights.iter().zip(&lower).all(|(v, l)| v >= l));
    assert!(res.weights.iter().zip(&upper).all(|(v, u)| v <= u));
    // No worse than the centre of the box or its lower corner (the minimizer of ‖Dω‖² over
    // this box lies on its boundary).
    let centre: Vec<f64> = lower
        .iter()
        .zip(&upper)
        .map(|(l, u)| 0.5 * (l + u))
        .collect();
    for p in [centre, lower.clone()] {
        assert!(res.objective <= girl.objective(&data, &policy, &reward, &p).unwrap().0);
    }
    // The evaluation cap is honoured and reported, by both optimizers.
    for optimizer in [
        girl_solve::Optimizer::Cobyla,
        girl_solve::Optimizer::NelderMead,
    ] {
        let capped = girl
            .clone()
            .optimizer(optimizer)
            .max_evaluations(12)
            .spread_tol(0.0)
            .solve(&data, &policy, &reward)
            .unwrap();
        assert!(capped.diagnostics.cap_hit);
        assert_eq!(
            capped.diagnostics.termination,
            SearchTermination::EvaluationCap
        );
        assert!(capped.diagnostics.evaluations <= 12);
        assert_eq!(capped.diagnostics.optimizer, optimizer);
    }
}

#[test]
fn projection_flatness_without_penalty_and_restart() {
    // Table 1's 5-D weights have ω_1 = 0.0188, close to a face of the simplex. With the literal
    // §5 search (ω = Π_Δ(z), no outside penalty, no restart) Nelder–Mead collapses onto the
    // face ω_1 = 0 where C(Π_Δ(z)) is flat in z_1, passes the spread test there and reports
    // convergence far above the optimum; the default search does not.
    let w = [0.0188, 0.2683, 0.0816, 0.5197, 0.1116];
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let data = lqr.simulate(&policy, 100, 1).unwrap();
    let est = Estimator::Enac;
    let d = girl_gradient::jacobian(est, &data, &policy, 0.9).unwrap();
    let fast = Girl::new().solve_with_data(&d, &data).unwrap();
    let reward = LinearReward::of(&data);
    let literal = GeneralGirl::new(est, 0.9)
        .optimizer(girl_solve::Optimizer::NelderMead)
        .restart(false)
        .outside_penalty(false)
        .solve(&data, &policy, &reward)
        .unwrap();
    assert_eq!(
        literal.diagnostics.termination,
        SearchTermination::Converged
    );
    assert!(literal.objective > 2.0 * fast.objective);
    assert_eq!(literal.weights[0], 0.0);
    let default = GeneralGirl::new(est, 0.9)
        .solve(&data, &policy, &reward)
        .unwrap();
    assert!(default.objective <= fast.objective * (1.0 + 1e-6));
    assert!(linf(&default.weights, &fast.weights) < 1e-4);
    eprintln!(
        "5-D eNAC 100 episodes: literal C/C* = {:.1}, default C/C* - 1 = {:.1e} ({:?}, {} evaluations)",
        literal.objective / fast.objective,
        default.objective / fast.objective - 1.0,
        default.diagnostics.termination,
        default.diagnostics.evaluations
    );
}

#[test]
fn cobyla_converges_to_the_qp_optimum_on_table1_data() {
    // Table 1's 5-D weights (ω_1 = 0.0188 near a face), every estimator, three sizes, two
    // datasets: COBYLA must stop on its step tolerance before the cap, at the QP's optimum (the
    // exact active-set solution on the same D, an independent route) within 1e-6 in L∞.
    let w = [0.0188, 0.2683, 0.0816, 0.5197, 0.1116];
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let mut worst = 0.0f64;
    let mut max_evals = 0;
    for seed in [1u64, 2] {
        let data = lqr.simulate(&policy, 1000, seed).unwrap();
        for n in [10usize, 100, 1000] {
            let prefix = data.prefix(n).unwrap();
            for est in Estimator::ALL {
                let d = girl_gradient::jacobian(est, &prefix, &policy, 0.9).unwrap();
                let fast = Girl::new().solve_with_data(&d, &prefix).unwrap();
                let slow = GeneralGirl::new(est, 0.9)
                    .solve(&prefix, &policy, &LinearReward::of(&prefix))
                    .unwrap();
                let diag = &slow.diagnostics;
                let gap = linf(&slow.weights, &fast.weights);
                eprintln!(
                    "seed {seed} N {n} {est:?}: {:?} after {} evaluations, gap {gap:.1e}",
                    diag.termination, diag.evaluations
                );
                assert!(diag.termination.converged(), "{seed} {n} {est:?}");
                assert!(!diag.cap_hit);
                assert!(diag.evaluations_to_best <= diag.evaluations);
                // The Frank–Wolfe certificate bounds the suboptimality against the QP's
                // optimum (C convex): C(ω̂) − C* ≤ gap, up to the two routes' rounding.
                let fw = diag.first_order_gap.expect("simplex: certificate reported");
                assert!(fw >= 0.0);
                assert!(
                    slow.objective - fast.objective <= fw + 1e-9 * fast.objective,
                    "{seed} {n} {est:?}: excess {} > gap {fw}",
                    slow.objective - fast.objective
                );
                assert!(gap < 1e-6, "{seed} {n} {est:?}: {gap}");
                assert!((slow.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                assert!(slow.weights.iter().all(|v| *v >= 0.0));
                worst = worst.max(gap);
                max_evals = max_evals.max(diag.evaluations);
            }
        }
    }
    eprintln!("COBYLA on Table 1 data: largest gap {worst:.1e}, most evaluations {max_evals}");
}

#[test]
fn cobyla_resolves_an_ill_conditioned_interior_optimum() {
    // Table 1's slowest run (its dataset 5 at seed 2016: the seed below; N = 10, RB): an interior
    // optimum whose Hessian on the simplex has eigenvalues 3.6e3 … 2.7e6. With the objective
    // rounded in plain f64 (noise 2e-11 at C ≈ 896) COBYLA's linear models stalled 2.07e-6 from
    // the QP's point; the double-double objective (docs/method.md §5.3) brings it within 1e-6.
    let w = [0.0188, 0.2683, 0.0816, 0.5197, 0.1116];
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let data = lqr.simulate(&policy, 1000, 0x6c81_6ff6_b68f_38ae).unwrap();
    let prefix = data.prefix(10).unwrap();
    let est = Estimator::ReinforceBaseline;
    let d = girl_gradient::jacobian(est, &prefix, &policy, 0.9).unwrap();
    let fast = Girl::new().solve_with_data(&d, &prefix).unwrap();
    assert!(fast.weights.iter().all(|&v| v > 0.1), "interior optimum");
    let slow = GeneralGirl::new(est, 0.9)
        .solve(&prefix, &policy, &LinearReward::of(&prefix))
        .unwrap();
    assert!(slow.diagnostics.termination.converged());
    let gap = linf(&slow.weights, &fast.weights);
    eprintln!(
        "ill-conditioned RB run: gap {gap:.2e} after {} evaluations",
        slow.diagnostics.evaluations
    );
    assert!(gap < 1e-6, "gap {gap}");
}
