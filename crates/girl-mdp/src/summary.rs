//! Per-feature summaries of a dataset's reward features, computed in the pass that checks them
//! for finiteness when the dataset is built, so that feature pre-processing (docs/method.md §4
//! step 2a) needs no pass over the data of its own.

/// Rows per block of the summary pass: each block is one flat run of `SUMMARY_ROWS · q` values
/// with as many accumulators (the compiler vectorizes it; row by row, `q` values at a time, it
/// does not), folded per feature at the end.
const SUMMARY_ROWS: usize = 8;

/// Per-feature summaries of the reward features `φ_r(t)` over all `n` steps of a dataset:
/// `max_t |φ_r(t)|`, the spread around the first step `max_t |φ_r(t) − φ_r(0)|`, and
/// `Σ_t φ_r(t)²`. The maxima are exact whatever the order; the sum of squares is summed over
/// the steps `t ≡ k (mod 8)` for each `k`, then over `k` in order. Non-finite entries are
/// never summarized: a [`Dataset`](crate::Dataset) with one is refused.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureSummary {
    max_abs: Vec<f64>,
    spread: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl FeatureSummary {
    /// The summary of `features` (step-major, `q` per step, at least one step).
    pub(crate) fn of(features: &[f64], q: usize) -> Self {
        let width = q * SUMMARY_ROWS;
        let first_tiled: Vec<f64> = features[..q].iter().cycle().take(width).copied().collect();
        let mut pass = SummaryPass {
            features,
            first_tiled: &first_tiled,
            max_abs: vec![0.0; width],
            spread: vec![0.0; width],
            sum_sq: vec![0.0; width],
        };
        pulp::Arch::new().dispatch(&mut pass);
        pass.fold(q)
    }

    /// `max_t |φ_r(t)|` per feature `r`.
    pub fn max_abs(&self) -> &[f64] {
        &self.max_abs
    }

    /// `max_t |φ_r(t) − φ_r(0)|` per feature `r`: 0 for a feature constant over the steps.
    pub fn spread(&self) -> &[f64] {
        &self.spread
    }

    /// `Σ_t φ_r(t)²` per feature `r` (`+∞` if it overflows).
    pub fn sum_sq(&self) -> &[f64] {
        &self.sum_sq
    }

    /// Whether every sum is finite: a `NaN` or infinite entry makes its feature's sum of
    /// squares non-finite (as does an overflow of finite entries, for `|φ| ≳ 1e154`).
    pub(crate) fn sums_are_finite(&self) -> bool {
        self.sum_sq.iter().all(|v| v.is_finite())
    }
}

/// The summary pass for pulp's run-time dispatch (the SIMD dispatch faer uses): compiled for
/// the widest instruction set the CPU has (AVX2 where available, else the default x86-64
/// target). Every lane does the same comparisons and additions in the same order either way,
/// so the results are the same bits.
struct SummaryPass<'a> {
    /// The step-major features (`SUMMARY_ROWS · q` values per block).
    features: &'a [f64],
    /// The first step's features, repeated `SUMMARY_ROWS` times.
    first_tiled: &'a [f64],
    /// Per lane: `max |φ|`, `max |φ − φ(0)|`, `Σ φ²`.
    max_abs: Vec<f64>,
    spread: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl pulp::WithSimd for &mut SummaryPass<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let width = self.first_tiled.len();
        let mut blocks = self.features.chunks_exact(width);
        for block in &mut blocks {
            self.add_block(block);
        }
        self.add_block(blocks.remainder());
    }
}

impl SummaryPass<'_> {
    #[inline(always)]
    fn add_block(&mut self, block: &[f64]) {
        let lanes = self
            .max_abs
            .iter_mut()
            .zip(self.spread.iter_mut())
            .zip(self.sum_sq.iter_mut())
            .zip(block.iter().zip(self.first_tiled));
        for (((m, sp), ss), (&v, &f0)) in lanes {
            // `max` keeps `m` for a NaN `x` (`m` is never NaN). Not `if x > m { m = x }`, which
            // the compiler turns into a masked store, slow on AMD CPUs.
            let (a, dv) = (v.abs(), (v - f0).abs());
            *m = m.max(a);
            *sp = sp.max(dv);
            *ss += v * v;
        }
    }

    /// The lanes folded per feature, lane blocks in order.
    fn fold(self, q: usize) -> FeatureSummary {
        let mut summary = FeatureSummary {
            max_abs: vec![0.0; q],
            spread: vec![0.0; q],
            sum_sq: vec![0.0; q],
        };
        for k in 0..SUMMARY_ROWS {
            for r in 0..q {
                let j = k * q + r;
                summary.max_abs[r] = summary.max_abs[r].max(self.max_abs[j]);
                summary.spread[r] = summary.spread[r].max(self.spread[j]);
                summary.sum_sq[r] += self.sum_sq[j];
            }
        }
        summary
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pulp::Simd;

    /// Features over 600 orders of magnitude, with signed zeros, in whole blocks and a
    /// remainder.
    fn wide_features(q: usize, rows: usize) -> Vec<f64> {
        (0..rows * q)
            .map(|k| {
                let x = ((k as f64) * 0.618).sin();
                match k % 7 {
                    0 => -0.0,
                    1 => x * 1e-300,
                    2 => x * 1e300,
                    _ => x,
                }
            })
            .collect()
    }

    /// The dispatched pass (AVX2 where available) and pulp's scalar fallback give the same bits.
    #[test]
    fn summary_pass_is_bit_identical_with_and_without_simd() {
        for q in [1, 3, 5, 20] {
            let features = wide_features(q, 1003);
            let first_tiled: Vec<f64> = features[..q]
                .iter()
                .cycle()
                .take(q * SUMMARY_ROWS)
                .copied()
                .collect();
            let run = |dispatched: bool| {
                let width = q * SUMMARY_ROWS;
                let mut pass = SummaryPass {
                    features: &features,
                    first_tiled: &first_tiled,
                    max_abs: vec![0.0; width],
                    spread: vec![0.0; width],
                    sum_sq: vec![0.0; width],
                };
                if dispatched {
                    pulp::Arch::new().dispatch(&mut pass);
                } else {
                    pulp::Scalar::new().vectorize(&mut pass);
                }
                let s = pass.fold(q);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                (bits(s.max_abs()), bits(s.spread()), bits(s.sum_sq()))
            };
            assert_eq!(run(true), run(false), "q = {q}");
        }
    }

    /// Against the definitions, computed row by row: the maxima exactly, the sums of squares
    /// to rounding (another order of summation of `n` non-negative terms: each within
    /// `(n − 1)·ε` of the exact sum, relatively).
    #[test]
    fn summary_matches_its_definition() {
        for q in [1, 4, 9] {
            let features: Vec<f64> = wide_features(q, 77)
                .into_iter()
                .map(|v| if v.abs() > 1e100 { v * 1e-290 } else { v })
                .collect();
            let s = FeatureSummary::of(&features, q);
            for r in 0..q {
                let column: Vec<f64> = features.chunks_exact(q).map(|row| row[r]).collect();
                let max_abs = column.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let spread = column
                    .iter()
                    .fold(0.0f64, |m, v| m.max((v - column[0]).abs()));
                let sum_sq: f64 = column.iter().map(|v| v * v).sum();
                assert_eq!(s.max_abs()[r], max_abs);
                assert_eq!(s.spread()[r], spread);
                let tol = 2.0 * column.len() as f64 * f64::EPSILON * sum_sq;
                assert!((s.sum_sq()[r] - sum_sq).abs() <= tol, "q {q} r {r}");
            }
        }
    }
}
