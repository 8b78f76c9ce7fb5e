//! Criterion bench of the library path a user meets (`IrlProblem::solve`, what `girl fit`
//! times as `timing_s.gradient + timing_s.solve`): GB estimate with standard errors and
//! covariances, data pre-processing, PGIRL and the Theorem 2 bound, on the paper LQR with
//! 1000 episodes × 50 steps in 5-D and 20-D.
//!
//! `user_path_gb_1000ep/pgirl/5` is the whole path of a Rust user holding the demonstrations as
//! owned arrays and the policy as a policy-file spec, what `girl.fit` does for a Python user:
//! `Dataset::new` (validation and finiteness scan; the arrays are moved, not copied), the policy
//! built from its spec for the estimators (`PolicySpec::build_for_estimation`: the estimator's
//! pass checks the scores), `IrlProblem::solve`.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use girl_envs::Lqr;
use girl_gradient::Estimator;
use girl_mdp::{Dataset, SizeLimit};
use girl_policy::spec::{LoadedPolicy, PolicySpec};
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

fn user_path(c: &mut Criterion) {
    let mut g = c.benchmark_group("user_path_gb_1000ep");
    g.sample_size(20);
    let dim = 5;
    let lqr = Lqr::paper(dim).unwrap();
    let policy = lqr.expert_policy(&weights(dim), 1.0).unwrap();
    let data = lqr.simulate(&policy, 1000, 1).unwrap();
    let spec = PolicySpec::from_gaussian(&policy, None).unwrap();
    // The user's arrays (cloned outside the timed part: a user owns them already).
    let arrays = || {
        (
            data.states().to_vec(),
            data.actions().to_vec(),
            data.features().to_vec(),
            data.offsets().to_vec(),
            data.terminal().to_vec(),
        )
    };
    g.bench_function(BenchmarkId::new("pgirl", dim), |b| {
        b.iter_batched(
            arrays,
            |(states, actions, features, offsets, terminal)| {
                let data =
                    Dataset::new(dim, dim, dim, states, actions, features, offsets, terminal)
                        .unwrap();
                let built = spec
                    .build_for_estimation(&data, "policy", "demos", SizeLimit::default())
                    .unwrap();
                let solution = match &built.policy {
                    LoadedPolicy::Gaussian(p) => {
                        IrlProblem::new(&data, p, Estimator::GpomdpBaseline, 0.9)
                            .solve(Pgirl::new())
                    }
                    LoadedPolicy::Gibbs(p) => {
                        IrlProblem::new(&data, p, Estimator::GpomdpBaseline, 0.9)
                            .solve(Pgirl::new())
                    }
                };
                black_box(solution.unwrap())
            },
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, irl_problem, user_path);
criterion_main!(benches);
