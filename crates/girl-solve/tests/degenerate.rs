//! Degenerate Jacobians are flagged, never dressed up as answers; extreme scales of `D` do not
//! change the weights.

use faer::Mat;
use girl_solve::{Girl, Pgirl, SolveError};

/// docs/method.md §9: the exact 2-D LQR Jacobian for ω_E = (0.3, 0.7).
fn exact_2d() -> Mat<f64> {
    Mat::from_fn(2, 2, |i, j| {
        [[-158.0775, 67.7475], [112.6202, -48.2658]][i][j]
    })
}

#[test]
fn an_exactly_zero_jacobian_is_an_error_for_every_solver() {
    let zero = Mat::<f64>::zeros(2, 3);
    for e in [
        Pgirl::new().solve(&zero).map(|_| ()).unwrap_err(),
        Girl::new().solve(&zero).map(|_| ()).unwrap_err(),
    ] {
        assert_eq!(e, SolveError::ZeroJacobian { rows: 2, cols: 3 });
        assert!(e.to_string().contains("exactly zero"), "{e}");
    }
}

#[test]
fn a_jacobian_scaled_by_1e_minus_300_gives_the_same_weights() {
    // A policy covariance of 1e300·I scales every score, hence D, by ~1e-300: DᵀD underflowed
    // and PGIRL answered [1, 0] for the true [0.3, 0.7].
    let d = exact_2d();
    let reference = Pgirl::new().solve(&d).unwrap().weights;
    assert!((reference[0] - 0.3).abs() < 1e-4, "{reference:?}");
    for scale in [1e-300, 1e-200, 1e200, 1e300] {
        let scaled = Mat::from_fn(2, 2, |i, j| d[(i, j)] * scale);
        let w = Pgirl::new().solve(&scaled).unwrap().weights;
        for (a, b) in w.iter().zip(&reference) {
            assert!(
                (a - b).abs() < 1e-12,
                "scale {scale}: {w:?} vs {reference:?}"
            );
        }
    }
}
