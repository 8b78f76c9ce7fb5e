//! The estimates do not depend on where their buffers happen to be allocated.
//!
//! SIMD kernels that split a slice into an unaligned head, aligned body and tail sum in an
//! order that depends on the address modulo the vector width, so the same data at another
//! address can give a result that differs in the last bits (the `girl` command and the Python
//! bindings read identical datasets into buffers at different addresses). Each estimator must
//! give bit-identical D, standard errors and covariances on copies of one dataset whose arrays
//! start at different offsets from a 64-byte boundary, with the heap in different states (so
//! the estimators' scratch buffers move too).

use girl_envs::{InitialState, Lqr};
use girl_gradient::{
    CovarianceEstimator, EstimateOptions, Estimator, GradientSamples, estimate_with_options,
};
use girl_mdp::Dataset;
use girl_policy::GaussianPolicy;

/// The offsets modulo 64 bytes tried for the dataset's arrays (the allocator returns 16-byte
/// aligned blocks; AVX2 vectors are 32 bytes, AVX-512 ones 64).
const OFFSETS: [usize; 4] = [0, 16, 32, 48];

/// A copy of `values` in a new `Vec` whose buffer starts `offset` bytes past a 64-byte
/// boundary, or `None` if the allocator gave no such block in 4096 tries. Rejected blocks are
/// kept alive in `pool` so that each try gets a new address.
fn vec_at(values: &[f64], offset: usize, pool: &mut Vec<Vec<f64>>) -> Option<Vec<f64>> {
    for _ in 0..4096 {
        let mut v = Vec::with_capacity(values.len());
        if v.as_ptr() as usize % 64 == offset {
            v.extend_from_slice(values);
            return Some(v);
        }
        pool.push(v);
        // Vary the block sizes so the allocator's free lists move.
        pool.push(Vec::with_capacity(1 + pool.len() % 7));
    }
    None
}

/// A copy of `data` whose arrays start `offset` bytes past a 64-byte boundary.
fn copied_at(data: &Dataset, offset: usize, pool: &mut Vec<Vec<f64>>) -> Option<Dataset<'static>> {
    let states = vec_at(data.states(), offset, pool)?;
    let actions = vec_at(data.actions(), offset, pool)?;
    let features = vec_at(data.features(), offset, pool)?;
    for v in [&states, &actions, &features] {
        assert_eq!(v.as_ptr() as usize % 64, offset);
    }
    Some(
        Dataset::new(
            data.state_dim(),
            data.action_dim(),
            data.feature_dim(),
            states,
            actions,
            features,
            data.offsets().to_vec(),
            data.terminal().to_vec(),
        )
        .unwrap(),
    )
}

/// Everything an estimate reports, as bits.
fn fingerprint(est: Estimator, data: &Dataset, policy: &GaussianPolicy, gamma: f64) -> Vec<u64> {
    let r = estimate_with_options(
        est,
        data,
        policy,
        gamma,
        EstimateOptions {
            full_covariance: Some(CovarianceEstimator::Sample),
        },
    )
    .unwrap();
    let e = &r.estimate;
    let mut bits = Vec::new();
    let mut push = |m: faer::MatRef<'_, f64>| {
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                bits.push(m[(i, j)].to_bits());
            }
        }
    };
    push(e.jacobian.as_ref());
    if let Some(s) = &e.stderr {
        push(s.as_ref());
    }
    for c in e.covariance.iter().flatten() {
        push(c.as_ref());
    }
    if let Some(full) = &r.covariance {
        push(full.matrix());
    }
    bits
}

fn lqr_case(dim: usize, episodes: usize, horizon: usize) -> (Dataset<'static>, GaussianPolicy) {
    let lqr = Lqr::builder(dim)
        .gamma(0.95)
        .horizon(horizon)
        .initial_state(InitialState::Uniform { half_width: 3.0 })
        .build()
        .unwrap();
    let weights = vec![1.0 / dim as f64; dim];
    let policy = lqr.expert_policy(&weights, 1.0).unwrap();
    let data = lqr.simulate(&policy, episodes, 17).unwrap();
    (data, policy)
}

#[test]
fn every_estimator_is_bit_identical_at_every_dataset_alignment() {
    let mut pool = Vec::new();
    let mut tried = 0;
    // Small and odd sizes: 3-D (d·q = 9), 5-D (25), horizons that are not multiples of a
    // vector width.
    for (dim, episodes, horizon) in [(3, 37, 23), (5, 60, 31), (2, 9, 7)] {
        let (data, policy) = lqr_case(dim, episodes, horizon);
        let copies: Vec<(usize, Dataset)> = OFFSETS
            .iter()
            .filter_map(|&off| copied_at(&data, off, &mut pool).map(|d| (off, d)))
            .collect();
        assert!(
            copies.len() >= 2,
            "the allocator gave only {} alignments",
            copies.len()
        );
        for est in [
            Estimator::Reinforce,
            Estimator::ReinforceBaseline,
            Estimator::Gpomdp,
            Estimator::GpomdpBaseline,
            Estimator::Enac,
        ] {
            let reference = fingerprint(est, &data, &policy, 0.95);
            for (off, copy) in &copies {
                // Vary the heap state too, so the estimators' own scratch buffers land at
                // other addresses.
                let junk: Vec<Vec<f64>> = (0..*off / 8).map(|k| vec![0.0; 3 + k]).collect();
                let got = fingerprint(est, copy, &policy, 0.95);
                drop(junk);
                tried += 1;
                let differing = reference.iter().zip(&got).filter(|(a, b)| a != b).count();
                assert!(
                    differing == 0,
                    "{est:?}, {dim}-D, {episodes} episodes x {horizon}: {differing} of {} \
                     numbers differ with the arrays at {off} bytes past a 64-byte boundary \
                     (the reference's at {})",
                    reference.len(),
                    data.states().as_ptr() as usize % 64
                );
            }
        }
    }
    assert!(tried >= 30);
}

#[test]
fn sample_covariances_are_bit_identical_at_every_alignment() {
    let mut pool = Vec::new();
    let (n, d, q) = (41, 5, 3);
    let values: Vec<f64> = (0..n * d * q)
        .map(|i| ((i * 7919) % 1013) as f64 / 101.0 - 5.0)
        .collect();
    let fingerprint = |values: Vec<f64>| -> Vec<u64> {
        let s = GradientSamples::from_ndq(n, d, q, values).unwrap();
        let mut bits = Vec::new();
        for how in [
            CovarianceEstimator::Sample,
            CovarianceEstimator::Diagonal,
            CovarianceEstimator::LedoitWolf,
        ] {
            let c = s.covariance(how).unwrap();
            let m = c.matrix();
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    bits.push(m[(i, j)].to_bits());
                }
            }
        }
        bits
    };
    let reference = fingerprint(values.clone());
    let mut tried = 0;
    for off in OFFSETS {
        if let Some(copy) = vec_at(&values, off, &mut pool) {
            tried += 1;
            assert!(
                reference == fingerprint(copy),
                "covariances differ at offset {off}"
            );
        }
    }
    assert!(tried >= 2);
}
