//! Criterion benches of Σ-GIRL and the multiple-intention clustering (docs/method.md §11) at the
//! sizes of their targets: Σ-GIRL on 1000 per-episode samples of the 5-D LQR shape
//! (`d = q = 5`), covariance included; EM clustering of 30 agents × 100 episodes with `d = 50`,
//! `q = 3` (the Σ-GIRL authors' gridworld shape), covariances included. The samples are
//! synthetic (fixed seeds): the exact 5-D LQR Jacobian, or a random Jacobian with a planted
//! null vector, plus independent noise per episode.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use girl_envs::{Horizon, Lqr};
use girl_gradient::{CovarianceEstimator, GradientSamples};
use girl_solve::{IntentionAgent, IntentionClustering, SigmaGirl};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn noisy_samples(mean: &Mat<f64>, n: usize, noise: f64, rng: &mut ChaCha8Rng) -> GradientSamples {
    let (d, q) = (mean.nrows(), mean.ncols());
    let mut v = Vec::with_capacity(n * d * q);
    for _ in 0..n {
        for p in 0..d {
            for r in 0..q {
                let e: f64 = (0..12).map(|_| rng.random_range(0.0..1.0)).sum::<f64>() - 6.0;
                v.push(mean[(p, r)] + noise * e);
            }
        }
    }
    GradientSamples::from_ndq(n, d, q, v).unwrap()
}

fn sigma_girl_5d(c: &mut Criterion) {
    let w = [0.15, 0.25, 0.2, 0.3, 0.1];
    let lqr = Lqr::paper(5).unwrap();
    let policy = lqr.expert_policy(&w, 1.0).unwrap();
    let d = lqr.exact_jacobian(&policy, Horizon::Finite(50)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let samples = noisy_samples(&d, 1000, 50.0, &mut rng);
    c.bench_function("sigma_girl_5d_1000_sample_cov", |b| {
        b.iter(|| {
            SigmaGirl::new()
                .solve_samples(black_box(&samples), CovarianceEstimator::Sample)
                .unwrap()
        })
    });
}

fn clustering_gridworld_shape(c: &mut Criterion) {
    let (agents, d, q, n) = (30, 50, 3, 100);
    let intentions = [[0.7, 0.2, 0.1], [0.1, 0.3, 0.6]];
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let samples: Vec<GradientSamples> = (0..agents)
        .map(|j| {
            let w = intentions[j % 2];
            let ww: f64 = w.iter().map(|x| x * x).sum();
            let mut m = Mat::from_fn(d, q, |_, _| rng.random_range(-1.0..1.0));
            for p in 0..d {
                let dw: f64 = (0..q).map(|r| m[(p, r)] * w[r]).sum();
                for r in 0..q {
                    m[(p, r)] -= dw * w[r] / ww;
                }
            }
            noisy_samples(&m, n, 1.0, &mut rng)
        })
        .collect();
    let mut g = c.benchmark_group("clustering_30x100_d50_q3");
    g.sample_size(10);
    g.bench_function("em_k2_with_covariances", |b| {
        b.iter(|| {
            let a: Vec<IntentionAgent> = samples
                .iter()
                .map(|s| IntentionAgent::from_samples(s, CovarianceEstimator::Sample).unwrap())
                .collect();
            IntentionClustering::new(2).fit(black_box(&a)).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, sigma_girl_5d, clustering_gridworld_shape);
criterion_main!(benches);
