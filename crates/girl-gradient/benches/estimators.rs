//! Estimator throughput on the paper's LQR (docs/method.md §2): 50-step episodes, expert policy for
//! uniform weights, `Σ = I`.
//!
//! `cargo bench -p girl-gradient --features bench -- --warm-up-time 1 --measurement-time 3`
//!
//! Every bench runs inside an explicit rayon pool (`threads_1` unless the group says otherwise),
//! so "single thread" means one worker whatever the machine.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use girl_envs::Lqr;
use girl_gradient::{DatasetFeatures, Estimator, Workspace, estimate, jacobian};
use girl_mdp::Dataset;
use girl_policy::GaussianPolicy;
use rayon::{ThreadPool, ThreadPoolBuilder};

fn paper_problem(dim: usize, episodes: usize) -> (Lqr, GaussianPolicy, Dataset<'static>) {
    let lqr = Lqr::paper(dim).expect("paper LQR");
    let weights = vec![1.0 / dim as f64; dim];
    let policy = lqr.expert_policy(&weights, 1.0).expect("expert policy");
    let data = lqr.simulate(&policy, episodes, 42).expect("simulation");
    (lqr, policy, data)
}

fn pool(threads: usize) -> ThreadPool {
    ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("rayon pool")
}

fn jacobian_5d(c: &mut Criterion) {
    let pool = pool(1);
    let mut group = c.benchmark_group("jacobian_5d");
    for episodes in [10, 100, 1000] {
        let (lqr, policy, data) = paper_problem(5, episodes);
        for estimator in Estimator::ALL {
            group.bench_with_input(
                BenchmarkId::new(estimator.short_name(), episodes),
                &data,
                |b, data| {
                    pool.install(|| {
                        b.iter(|| {
                            jacobian(estimator, black_box(data), &policy, lqr.gamma()).unwrap()
                        })
                    })
                },
            );
        }
    }
    group.finish();
}

fn jacobian_20d(c: &mut Criterion) {
    let pool = pool(1);
    let mut group = c.benchmark_group("jacobian_20d");
    let episodes = 1000;
    let (lqr, policy, data) = paper_problem(20, episodes);
    for estimator in Estimator::ALL {
        group.bench_with_input(
            BenchmarkId::new(estimator.short_name(), episodes),
            &data,
            |b, data| {
                pool.install(|| {
                    b.iter(|| jacobian(estimator, black_box(data), &policy, lqr.gamma()).unwrap())
                })
            },
        );
    }
    group.finish();
}

/// `estimate` (D, standard errors, per-column covariances) for every estimator, 1000 episodes.
fn estimate_all(c: &mut Criterion) {
    let pool = pool(1);
    for dim in [5, 20] {
        let episodes = 1000;
        let (lqr, policy, data) = paper_problem(dim, episodes);
        let mut group = c.benchmark_group(format!("estimate_{dim}d"));
        for estimator in Estimator::ALL {
            group.bench_with_input(
                BenchmarkId::new(estimator.short_name(), episodes),
                &data,
                |b, data| {
                    pool.install(|| {
                        b.iter(|| {
                            estimate(estimator, black_box(data), &policy, lqr.gamma()).unwrap()
                        })
                    })
                },
            );
        }
        group.finish();
    }
}

/// GB `jacobian` and `estimate` on 1 and 2 threads (the chunked parallel reduction).
fn threads(c: &mut Criterion) {
    let episodes = 1000;
    for dim in [5, 20] {
        let (lqr, policy, data) = paper_problem(dim, episodes);
        let mut group = c.benchmark_group(format!("threads_{dim}d"));
        for n_threads in [1, 2] {
            let pool = pool(n_threads);
            group.bench_with_input(
                BenchmarkId::new("gb_jacobian", n_threads),
                &data,
                |b, data| {
                    pool.install(|| {
                        b.iter(|| {
                            jacobian(
                                Estimator::GpomdpBaseline,
                                black_box(data),
                                &policy,
                                lqr.gamma(),
                            )
                            .unwrap()
                        })
                    })
                },
            );
            group.bench_with_input(
                BenchmarkId::new("gb_estimate", n_threads),
                &data,
                |b, data| {
                    pool.install(|| {
                        b.iter(|| {
                            estimate(
                                Estimator::GpomdpBaseline,
                                black_box(data),
                                &policy,
                                lqr.gamma(),
                            )
                            .unwrap()
                        })
                    })
                },
            );
        }
        group.finish();
    }
}

/// Repeated evaluations on one dataset (GIRL): a reused workspace, no allocation.
fn workspace_reuse(c: &mut Criterion) {
    let pool = pool(1);
    let episodes = 1000;
    let (lqr, policy, data) = paper_problem(5, episodes);
    let mut group = c.benchmark_group("workspace_5d");
    let features = DatasetFeatures::of(&data);
    let mut workspace = Workspace::new();
    let mut out = Mat::zeros(5, 5);
    for estimator in [Estimator::GpomdpBaseline, Estimator::Enac] {
        group.bench_with_input(
            BenchmarkId::new(estimator.short_name(), episodes),
            &data,
            |b, data| {
                pool.install(|| {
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
    estimate_all,
    threads,
    workspace_reuse
);
criterion_main!(benches);
