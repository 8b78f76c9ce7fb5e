//! Theorem 2 (docs/method.md §6): perturb exact Jacobians by noise of column norm ≤ ε and check the
//! bound on every draw.
mod common;

use common::*;
use faer::Mat;
use girl_solve::{Pgirl, PlaneVariant, error_bound, inradius, theorem2_bound};
use rand::RngExt;

fn gaussian(r: &mut rand_chacha::ChaCha8Rng) -> f64 {
    // Box–Muller.
    let u1: f64 = 1.0 - r.random::<f64>();
    let u2: f64 = r.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[test]
fn bound_holds_on_every_perturbed_draw() {
    let mut r = rng(2016);
    let mut worst_ratio = 0.0f64;
    let mut informative = 0;
    for trial in 0..400 {
        let q = 2 + trial % 5;
        let w = random_simplex(&mut r, q);
        let d = exact_jacobian_inf(&optimal_gain(&w));
        let rho = inradius(&d).unwrap().radius;
        let scale = [0.01, 0.1, 0.3, 0.6, 0.9, 1.5][trial % 6];
        let eps = scale * rho;
        // Noise per column: a uniform direction with radius in [0, ε] (half the draws exactly ε).
        let mut noisy = d.clone();
        let mut eps_actual = vec![0.0; q];
        for j in 0..q {
            let dir: Vec<f64> = (0..d.nrows()).map(|_| gaussian(&mut r)).collect();
            let n = norm2(&dir);
            let radius = if trial % 2 == 0 {
                eps
            } else {
                eps * r.random::<f64>()
            };
            for i in 0..d.nrows() {
                noisy[(i, j)] += radius * dir[i] / n;
            }
            eps_actual[j] = (0..d.nrows())
                .map(|i| (noisy[(i, j)] - d[(i, j)]).powi(2))
                .sum::<f64>()
                .sqrt();
        }
        let b = error_bound(&noisy, &eps_actual).unwrap();
        for variant in [PlaneVariant::GramPlane, PlaneVariant::MinNormDirection] {
            let res = Pgirl::new().variant(variant).solve(&noisy).unwrap();
            let err = norm2(
                &res.weights
                    .iter()
                    .zip(&w)
                    .map(|(a, b)| a - b)
                    .collect::<Vec<_>>(),
            );
            assert!(
                err <= b.bound + 1e-12,
                "trial {trial} ({variant:?}): error {err} > bound {} (ε̄ {}, ρ̄ {})",
                b.bound,
                b.epsilon_bar,
                b.inradius.radius
            );
            if b.informative {
                worst_ratio = worst_ratio.max(err / b.bound);
            }
        }
        if b.informative {
            informative += 1;
        }
    }
    assert!(informative > 200);
    // docs/method.md §6 reports a worst error/bound of 0.70 over its trials.
    assert!(worst_ratio < 1.0, "{worst_ratio}");
    eprintln!("worst error/bound over informative draws: {worst_ratio:.3} ({informative} draws)");
}

#[test]
fn exact_jacobian_gives_a_zero_bound() {
    let w = [0.2, 0.7, 0.1];
    let d = exact_jacobian_inf(&optimal_gain(&w));
    let b = error_bound(&d, &[0.0; 3]).unwrap();
    assert_eq!(b.bound, 0.0);
    assert!(b.inradius.radius > 0.0);
    // q > d + 1: the points are affinely degenerate, ρ̄ = 0 and the bound is √2.
    let d = Mat::from_fn(2, 4, |i, j| ((i + 1) * (j + 2)) as f64 + (j * j) as f64);
    let b = error_bound(&d, &[1e-6; 4]).unwrap();
    assert!(b.inradius.degenerate);
    assert_eq!(b.bound, std::f64::consts::SQRT_2);
    assert_eq!(theorem2_bound(0.5, f64::INFINITY), 0.0);
}
