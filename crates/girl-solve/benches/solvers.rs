//! Criterion benches: PGIRL and fast GIRL on exact LQR Jacobians (solver only), end to end
//! with girl-gradient (estimator + solver, data in memory), and paper-faithful GIRL on 5-D.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use girl_envs::{Horizon, Lqr};
use girl_gradient::Estimator;
use girl_solve::{GeneralGirl, Girl, LinearReward, Pgirl, PlaneVariant};
use std::hint::black_box;

/// Table 1's weights for 5-D (docs/method.md §7.3); uniform weights otherwise.
fn weights(dim: usize) -> Vec<f64> {
    if dim == 5 {
        vec![0.0188, 0.2683, 0.0816, 0.5197, 0.1116]
    } else {
        vec![1.0 / dim as f64; dim]
    }
}

fn solvers_on_exact_jacobians(c: &mut Criterion) {
    let mut g = c.benchmark_group("solver_only");
    for dim in [5usize, 20] {
        let lqr = Lqr::paper(dim).unwrap();
        let policy = lqr.expert_policy(&weights(dim), 1.0).unwrap();
        let d = lqr.exact_jacobian(&policy, Horizon::Finite(50)).unwrap();
        g.bench_with_input(BenchmarkId::new("pgirl", dim), &d, |b, d| {
            b.iter(|| Pgirl::new().solve(black_box(d)).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("pgirl_min_norm", dim), &d, |b, d| {
            b.iter(|| {
                Pgirl::new()
                    .variant(PlaneVariant::MinNormDirection)
                    .solve(black_box(d))
                    .unwrap()
            })
        });
        g.bench_with_input(BenchmarkId::new("girl_fast", dim), &d, |b, d| {
            b.iter(|| Girl::new().solve(black_box(d)).unwrap())
        });
    }
    g.finish();
}

fn end_to_end(c: &mut Criterion) {
    let mut g = c.benchmark_group("end_to_end_gb");
    g.sample_size(20);
    for dim in [5usize, 20] {
        let lqr = Lqr::paper(dim).unwrap();
        let policy = lqr.expert_policy(&weights(dim), 1.0).unwrap();
        let full = lqr.simulate(&policy, 1000, 1).unwrap();
        for n in [10usize, 100, 1000] {
            let data = full.prefix(n).unwrap();
            let id = format!("{dim}d_{n}ep");
            g.bench_function(BenchmarkId::new("pgirl", &id), |b| {
                b.iter(|| {
                    let d = girl_gradient::jacobian(
                        Estimator::GpomdpBaseline,
                        black_box(&data),
                        &policy,
                        0.9,
                    )
                    .unwrap();
                    Pgirl::new().solve_with_data(&d, &data).unwrap()
                })
            });
            g.bench_function(BenchmarkId::new("girl_fast", &id), |b| {
                b.iter(|| {
                    let d = girl_gradient::jacobian(
                        Estimator::GpomdpBaseline,
                        black_box(&data),
                        &policy,
                        0.9,
                    )
                    .unwrap();
                    Girl::new().solve_with_data(&d, &data).unwrap()
                })
            });
        }
    }
    g.finish();
}

fn paper_faithful(c: &mut Criterion) {
    let mut g = c.benchmark_group("girl_paper_faithful_gb");
    g.sample_size(10);
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&weights(5), 1.0).unwrap();
    let full = lqr.simulate(&policy, 1000, 1).unwrap();
    for n in [10usize, 100, 1000] {
        let data = full.prefix(n).unwrap();
        let reward = LinearReward::of(&data);
        g.bench_function(BenchmarkId::new("5d", n), |b| {
            b.iter(|| {
                GeneralGirl::new(Estimator::GpomdpBaseline, 0.9)
                    .solve(black_box(&data), &policy, &reward)
                    .unwrap()
            })
        });
    }
    g.finish();
}

/// The two parts of the end-to-end time, separately: the estimator pass and the data
/// pre-processing of docs/method.md §4 step 2a.
fn components(c: &mut Criterion) {
    let mut g = c.benchmark_group("components_5d_1000ep");
    g.sample_size(20);
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&weights(5), 1.0).unwrap();
    let data = lqr.simulate(&policy, 1000, 1).unwrap();
    g.bench_function("gb_jacobian", |b| {
        b.iter(|| {
            girl_gradient::jacobian(Estimator::GpomdpBaseline, black_box(&data), &policy, 0.9)
                .unwrap()
        })
    });
    g.bench_function("preprocess_dataset", |b| {
        b.iter(|| girl_solve::preprocess_dataset(black_box(&data), &Default::default()).unwrap())
    });
    g.finish();
}

criterion_group!(
    benches,
    solvers_on_exact_jacobians,
    components,
    end_to_end,
    paper_faithful
);
criterion_main!(benches);
