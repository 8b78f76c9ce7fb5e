//! Estimator throughput on the paper's LQR (docs/method.md §2): 50-step episodes, expert policy for
//! uniform weights, `Σ = I`.
//!
//! `cargo bench -p girl-gradient -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use girl_envs::Lqr;
use girl_gradient::{DatasetFeatures, Estimator, Workspace, estimate, jacobian};
use girl_mdp::Dataset;
use girl_policy::GaussianPolicy;

fn paper_problem(dim: usize, episodes: usize) -> (Lqr, GaussianPolicy, Dataset) {
    let lqr = Lqr::paper(dim).expect("paper LQR");
    let weights = vec![1.0 / dim as f64; dim];
    let policy = lqr.expert_policy(&weights, 1.0).expect("expert policy");
    let data = lqr.simulate(&policy, episodes, 42).expect("simulation");
    (lqr, policy, data)
}

fn jacobian_5d(c: &mut Criterion) {
    let mut group = c.benchmark_group("jacobian_5d");
    for episodes in [10, 100, 1000] {
        let (lqr, policy, data) = paper_problem(5, episodes);
        for estimator in Estimator::ALL {
            group.bench_with_input(
                BenchmarkId::new(estimator.short_name(), episodes),
                &data,
                |b, data| {
                    b.iter(|| jacobian(estimator, black_box(data), &policy, lqr.gamma()).unwrap())
                },
            );
        }
    }
    group.finish();
}

fn jacobian_20d(c: &mut Criterion) {
    let mut group = c.benchmark_group("jacobian_20d");
    let episodes = 1000;
    let (lqr, policy, data) = paper_problem(20, episodes);
    for estimator in Estimator::ALL {
        group.bench_with_input(
            BenchmarkId::new(estimator.short_name(), episodes),
            &data,
            |b, data| {
                b.iter(|| jacobian(estimator, black_box(data), &policy, lqr.gamma()).unwrap())
            },
        );
    }
    group.finish();
}

fn with_stderr_and_workspace(c: &mut Criterion) {
    let episodes = 1000;
    let (lqr, policy, data) = paper_problem(5, episodes);
    let mut group = c.benchmark_group("estimate_5d");
    group.bench_with_input(
        BenchmarkId::new(Estimator::GpomdpBaseline.short_name(), episodes),
        &data,
        |b, data| {
            b.iter(|| {
                estimate(
                    Estimator::GpomdpBaseline,
                    black_box(data),
                    &policy,
                    lqr.gamma(),
                )
                .unwrap()
            })
        },
    );
    group.finish();

    // Repeated evaluations on one dataset (GIRL): a reused workspace, no allocation.
    let mut group = c.benchmark_group("workspace_5d");
    let features = DatasetFeatures::of(&data);
    let mut workspace = Workspace::new();
    let mut out = Mat::zeros(5, 5);
    for estimator in [Estimator::GpomdpBaseline, Estimator::Enac] {
        group.bench_with_input(
            BenchmarkId::new(estimator.short_name(), episodes),
            &data,
            |b, data| {
                b.iter(|| {
                    workspace
                        .jacobian_into(
                            estimator,
                            black_box(data),
                            &policy,
                            lqr.gamma(),
                            &features,
                            out.as_mut(),
                        )
                        .unwrap()
                })
            },
        );
    }
    group.finish();
}

criterion_group!(
    benches,
    jacobian_5d,
    jacobian_20d,
    with_stderr_and_workspace
);
criterion_main!(benches);
