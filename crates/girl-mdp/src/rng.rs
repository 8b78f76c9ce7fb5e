//! Reproducible random streams.
//!
//! Every random number in the project comes from a [`ChaCha8Rng`] built by [`stream`] from an
//! explicit `(seed, index)` pair, never from thread order or the clock: a grid cell, a dataset
//! or an episode block gets its own stream, so results are identical whatever the number of
//! threads or shards.

use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng;

/// The independent stream number `index` of the generator seeded with `seed`.
///
/// ChaCha has a 64-bit stream parameter: streams of one seed are non-overlapping sequences, so
/// `stream(s, i)` and `stream(s, j)` are independent for `i ≠ j`.
pub fn stream(seed: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream(7, 1), |r, _| Some(r.random()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream(7, 1), |r, _| Some(r.random()))
            .collect();
        let c: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream(7, 2), |r, _| Some(r.random()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
