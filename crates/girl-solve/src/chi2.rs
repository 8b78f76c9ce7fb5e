//! The χ² survival function through the regularized incomplete gamma function
//! (docs/method.md §11.3), for the p-value of the Σ-GIRL test.
//!
//! `P(χ²_k > x) = Q(k/2, x/2)` with `Q(a, x) = Γ(a, x)/Γ(a)`. For `x < a + 1` the series
//! `P(a, x) = e^{−x} xᵃ/Γ(a) · Σ_{n≥0} xⁿ / (a (a+1) ⋯ (a+n))` converges fast and `Q = 1 − P`
//! loses nothing (there `Q` is not small); for `x ≥ a + 1` the continued fraction
//! `Γ(a, x) = e^{−x} xᵃ · 1/(x + 1 − a − 1·(1−a)/(x + 3 − a − 2·(2−a)/(x + 5 − a − ⋯)))`,
//! evaluated by the modified Lentz method, gives `Q` directly with full relative precision in
//! the far tail. `ln Γ` is the Lanczos approximation (`g = 7`, 9 terms, relative error
//! `< 2·10⁻¹⁵` for the half-integers used here). No dependency: the function is 60 lines and
//! is tested against closed forms and tabulated quantiles.

/// Lanczos coefficients for `g = 7`, `n = 9`.
const LANCZOS: [f64; 9] = [
    0.999_999_999_999_809_9,
    676.520_368_121_885_1,
    -1_259.139_216_722_402_8,
    771.323_428_777_653_1,
    -176.615_029_162_140_6,
    12.507_343_278_686_905,
    -0.138_571_095_265_720_12,
    9.984_369_578_019_572e-6,
    1.505_632_735_149_311_6e-7,
];

/// `ln Γ(x)` for `x > 0` (Lanczos, with the reflection formula below `x = 0.5`).
pub fn ln_gamma(x: f64) -> f64 {
    if x < 0.5 {
        // Γ(x)Γ(1−x) = π / sin(πx)
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let mut sum = LANCZOS[0];
    for (k, &c) in LANCZOS.iter().enumerate().skip(1) {
        sum += c / (x + k as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// `e^{−x} xᵃ / Γ(a)`, the common prefactor, in logs.
fn prefactor(a: f64, x: f64) -> f64 {
    (-x + a * x.ln() - ln_gamma(a)).exp()
}

const MAX_TERMS: usize = 10_000;

/// Series for the lower regularized gamma `P(a, x)` (use for `x < a + 1`).
fn lower_series(a: f64, x: f64) -> f64 {
    let mut term = 1.0 / a;
    let mut sum = term;
    let mut ap = a;
    for _ in 0..MAX_TERMS {
        ap += 1.0;
        term *= x / ap;
        sum += term;
        if term.abs() < sum.abs() * f64::EPSILON {
            break;
        }
    }
    sum * prefactor(a, x)
}

/// Continued fraction for the upper regularized gamma `Q(a, x)` (use for `x ≥ a + 1`).
fn upper_fraction(a: f64, x: f64) -> f64 {
    let tiny = f64::MIN_POSITIVE / f64::EPSILON;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / tiny;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..MAX_TERMS {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < f64::EPSILON {
            break;
        }
    }
    h * prefactor(a, x)
}

/// The upper regularized incomplete gamma function `Q(a, x) = Γ(a, x)/Γ(a)` for `a > 0`,
/// `x ≥ 0` (`NaN` otherwise).
pub fn regularized_upper_gamma(a: f64, x: f64) -> f64 {
    if !(a > 0.0 && a.is_finite() && x >= 0.0) {
        return f64::NAN;
    }
    if x == 0.0 {
        return 1.0;
    }
    if x.is_infinite() {
        return 0.0;
    }
    if x < a + 1.0 {
        (1.0 - lower_series(a, x)).clamp(0.0, 1.0)
    } else {
        upper_fraction(a, x).clamp(0.0, 1.0)
    }
}

/// The χ² survival function `P(χ²_k > x) = Q(k/2, x/2)` for `k ≥ 1` degrees of freedom
/// (1 for `x ≤ 0`; `NaN` for `k = 0` or `x` NaN).
pub fn chi_square_sf(x: f64, dof: usize) -> f64 {
    if dof == 0 || x.is_nan() {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 1.0;
    }
    regularized_upper_gamma(dof as f64 / 2.0, x / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Even dof: `P(χ²_{2m} > x) = e^{−x/2} Σ_{j<m} (x/2)ʲ/j!` (the Poisson identity), summed
    /// directly.
    fn even_sf(x: f64, m: usize) -> f64 {
        let h = x / 2.0;
        let mut term = 1.0;
        let mut sum = 0.0;
        for j in 0..m {
            if j > 0 {
                term *= h / j as f64;
            }
            sum += term;
        }
        (-h).exp() * sum
    }

    #[test]
    fn ln_gamma_matches_factorials_and_sqrt_pi() {
        let mut fact = 1.0f64;
        for n in 1..30 {
            // Γ(n) = (n−1)!
            assert!((ln_gamma(n as f64) - fact.ln()).abs() < 1e-13 * fact.ln().max(1.0));
            fact *= n as f64;
        }
        // Γ(1/2) = √π, Γ(7/2) = 15√π/8.
        let sqrt_pi = std::f64::consts::PI.sqrt();
        assert!((ln_gamma(0.5) - sqrt_pi.ln()).abs() < 1e-14);
        assert!((ln_gamma(3.5) - (15.0 * sqrt_pi / 8.0).ln()).abs() < 1e-14);
    }

    #[test]
    fn even_dof_match_the_poisson_identity_into_the_far_tail() {
        for m in 1..=12 {
            for &x in &[0.01, 0.5, 1.0, 2.0, 5.0, 10.0, 23.0, 50.0, 100.0, 300.0] {
                let want = even_sf(x, m);
                let got = chi_square_sf(x, 2 * m);
                assert!(
                    (got - want).abs() <= 1e-13 * want.max(1e-300) + 1e-15,
                    "dof {} x {x}: {got} vs {want}",
                    2 * m
                );
            }
        }
    }

    #[test]
    fn tabulated_quantiles() {
        // Upper quantiles of χ² from standard tables (e.g. Abramowitz & Stegun 26.4),
        // to the digits given.
        let cases = [
            (3.841_458_820_694_124, 1, 0.05),
            (6.634_896_601_021_214, 1, 0.01),
            (0.003_932_140_000_019_522, 1, 0.95),
            (11.070_497_693_516_351, 5, 0.05),
            (1.145_476_226_061_769, 5, 0.95),
            (23.209_251_158_954_356, 10, 0.01),
            (7.814_727_903_251_178, 3, 0.05),
            (124.342_113_404_063_9, 100, 0.05),
        ];
        for (x, k, p) in cases {
            let got = chi_square_sf(x, k);
            assert!((got - p).abs() < 1e-10, "dof {k} x {x}: {got} vs {p}");
        }
    }

    #[test]
    fn edges() {
        assert_eq!(chi_square_sf(0.0, 3), 1.0);
        assert_eq!(chi_square_sf(-1.0, 3), 1.0);
        assert_eq!(chi_square_sf(f64::INFINITY, 3), 0.0);
        assert!(chi_square_sf(1.0, 0).is_nan());
        assert!(chi_square_sf(f64::NAN, 2).is_nan());
        // Continuity across the series / continued-fraction switch at x = a + 1.
        let a = 2.5;
        let below = regularized_upper_gamma(a, a + 1.0 - 1e-9);
        let above = regularized_upper_gamma(a, a + 1.0 + 1e-9);
        assert!((below - above).abs() < 1e-9);
    }
}
