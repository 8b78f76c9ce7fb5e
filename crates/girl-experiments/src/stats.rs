//! Small summary statistics used by the aggregations (sample order is fixed by the grid, so every
//! sum runs in the same order whatever the scheduling).

/// Mean, standard deviation (`ddof = 1`), standard error `sd/√n`, median, min and max of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (`ddof = 1`; 0 for `n = 1`).
    pub sd: f64,
    /// Standard error of the mean, `sd/√n`.
    pub se: f64,
    /// Median (mean of the two middle values for even `n`).
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

/// The [`Summary`] of `values`, or `None` when it is empty.
pub fn summarize(values: &[f64]) -> Option<Summary> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let sd = if n > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    };
    Some(Summary {
        n,
        mean,
        sd,
        se: sd / (n as f64).sqrt(),
        median,
        min: sorted[0],
        max: sorted[n - 1],
    })
}

/// `‖a − b‖_∞`.
pub fn linf(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// A number for a CSV field: `{:.6e}`, or empty for a missing or non-finite value.
pub fn csv_num(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.6e}"),
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_a_small_sample() {
        let s = summarize(&[3.0, 1.0, 2.0, 4.0]).unwrap();
        assert_eq!(s.n, 4);
        assert_eq!(s.mean, 2.5);
        assert_eq!(s.median, 2.5);
        assert!((s.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!((s.se - s.sd / 2.0).abs() < 1e-15);
        assert_eq!((s.min, s.max), (1.0, 4.0));
        assert!(summarize(&[]).is_none());
        assert_eq!(summarize(&[7.0]).unwrap().sd, 0.0);
    }

    #[test]
    fn linf_and_csv() {
        assert!((linf(&[0.3, 0.7], &[0.35, 0.6]) - 0.1).abs() < 1e-15);
        assert_eq!(csv_num(None), "");
        assert_eq!(csv_num(Some(f64::NAN)), "");
        assert_eq!(csv_num(Some(1.5)), "1.500000e0");
    }
}
