//! Criterion bench of the library path a user meets (`IrlProblem::solve`, what `girl fit`
//! times as `timing_s.gradient + timing_s.solve`): GB estimate with standard errors and
//! covariances, data pre-processing, PGIRL and the Theorem 2 bound, on the paper LQR with
//! 1000 episodes × 50 steps in 5-D and 20-D.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use girl_envs::Lqr;
use girl_gradient::Estimator;
use girl_solve::{Girl, IrlProblem, Pgirl};
use std::hint::black_box;

/// Table 1's weights for 5-D (docs/method.md §7.3); uniform weights otherwise.
fn weights(dim: usize) -> Vec<f64> {
    if dim == 5 {
        vec![0.0188, 0.2683, 0.0816, 0.5197, 0.1116]
    } else {
        vec![1.0 / dim as f64; dim]
    }
}

fn irl_problem(c: &mut Criterion) {
    let mut g = c.benchmark_group("irl_problem_gb_1000ep");
    g.sample_size(20);
    for dim in [5usize, 20] {
        let lqr = Lqr::paper(dim).unwrap();
        let policy = lqr.expert_policy(&weights(dim), 1.0).unwrap();
        let data = lqr.simulate(&policy, 1000, 1).unwrap();
        let problem = IrlProblem::new(&data, &policy, Estimator::GpomdpBaseline, 0.9);
        g.bench_function(BenchmarkId::new("pgirl", dim), |b| {
            b.iter(|| black_box(&problem).solve(Pgirl::new()).unwrap())
        });
        g.bench_function(BenchmarkId::new("girl_fast", dim), |b| {
            b.iter(|| black_box(&problem).solve(Girl::new()).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, irl_problem);
criterion_main!(benches);
