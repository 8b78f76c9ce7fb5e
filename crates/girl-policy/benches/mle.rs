//! Maximum-likelihood fits on the paper's data sizes: the Gibbs MLE on 3000 mountain-car-like
//! transitions (docs/method.md §8) and the Gaussian 5-RBF MLE on 1000 × 50 one-dimensional samples
//! (docs/method.md §7.4), each also at a tenth of the size.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use girl_mdp::rng::{ChaCha8Rng, stream};
use girl_mdp::{ActionSampler, Dataset, DatasetBuilder};
use girl_policy::{
    CovarianceFit, GaussianMle, GaussianPolicy, GaussianRbfBasis, GibbsMle, GibbsPolicy, MeanModel,
};
use rand::RngExt;

/// `episodes × horizon` steps with states from `draw_state` and actions from `policy`.
fn simulate<P: ActionSampler>(
    policy: &P,
    episodes: usize,
    horizon: usize,
    seed: u64,
    mut draw_state: impl FnMut(&mut ChaCha8Rng, &mut [f64]),
) -> Dataset<'static> {
    let (n, m) = (policy.state_dim(), policy.action_dim());
    let mut rng = stream(seed, 0);
    let mut b = DatasetBuilder::new(n, m, 1);
    let (mut s, mut a) = (vec![0.0; n], vec![0.0; m]);
    for _ in 0..episodes {
        for _ in 0..horizon {
            draw_state(&mut rng, &mut s);
            policy.sample_action(&s, &mut rng, &mut a);
            b.push_step(&s, &a, &[0.0]).unwrap();
        }
        b.end_episode(false).unwrap();
    }
    b.build().unwrap()
}

fn gibbs(c: &mut Criterion) {
    let expert = GibbsPolicy::mountain_car(vec![-0.5, -0.4, -40.0, -1.0, 0.3, -15.0]).unwrap();
    let template = GibbsPolicy::mountain_car(vec![0.0; 6]).unwrap();
    let mut group = c.benchmark_group("gibbs_mle");
    for transitions in [300usize, 3000] {
        // About 65 episodes of ≈ 46 steps, as in docs/method.md §8.
        let data = simulate(&expert, transitions / 50, 50, 1, |rng, s| {
            s[0] = rng.random_range(-1.2..0.6);
            s[1] = rng.random_range(-0.07..0.07);
        });
        group.bench_with_input(
            BenchmarkId::new("mountain_car", transitions),
            &data,
            |b, data| b.iter(|| GibbsMle::default().fit(&template, black_box(data)).unwrap()),
        );
    }
    group.finish();
}

fn gaussian(c: &mut Criterion) {
    let model = MeanModel::features(GaussianRbfBasis::paper_rbf_1d());
    let expert =
        GaussianPolicy::new(model.clone(), vec![1.0, -0.5, 0.3, 0.8, -1.2], vec![2.0]).unwrap();
    let mle = GaussianMle::new(model, CovarianceFit::fixed_isotropic(1, 2.0));
    let mut group = c.benchmark_group("gaussian_mle");
    for episodes in [100usize, 1000] {
        let data = simulate(&expert, episodes, 50, 2, |rng, s| {
            s[0] = rng.random_range(-3.0..3.0)
        });
        group.bench_with_input(
            BenchmarkId::new("rbf5_x50_steps", episodes),
            &data,
            |b, data| b.iter(|| mle.fit(black_box(data)).unwrap()),
        );
    }
    group.finish();
}

criterion_group!(benches, gibbs, gaussian);
criterion_main!(benches);
