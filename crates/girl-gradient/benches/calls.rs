//! A fixed number of GB calls on the paper's LQR (1000 episodes × 50 steps), for
//! instruction counts that do not depend on the machine's load:
//!
//! ```sh
//! cargo bench -p girl-gradient --bench calls --no-run
//! valgrind --tool=callgrind target/release/deps/calls-* estimate 5 3
//! ```
//!
//! Arguments: `jacobian` or `estimate`, the dimension, the number of calls (defaults
//! `estimate 5 1`). Without valgrind it prints nothing and only runs the calls; with the
//! environment variable `CALLS_TIMES` set it prints the minimum, 10 % quantile and median wall
//! time per call (on a loaded machine the minimum is the steadiest).
#![allow(missing_docs)]

use std::hint::black_box;

use girl_envs::Lqr;
use girl_gradient::{Estimator, estimate, jacobian};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `cargo bench` passes `--bench`: then run one short default call.
    let args: Vec<&str> = args
        .iter()
        .map(String::as_str)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let what = args.first().copied().unwrap_or("estimate");
    let dim: usize = args.get(1).map_or(5, |s| s.parse().expect("dimension"));
    let calls: usize = args.get(2).map_or(1, |s| s.parse().expect("calls"));
    let lqr = Lqr::paper(dim).expect("paper LQR");
    let weights = vec![1.0 / dim as f64; dim];
    let policy = lqr.expert_policy(&weights, 1.0).expect("expert policy");
    let data = lqr.simulate(&policy, 1000, 42).expect("simulation");
    let mut times = Vec::new();
    for _ in 0..calls {
        let t0 = std::time::Instant::now();
        match what {
            "jacobian" => {
                black_box(
                    jacobian(Estimator::GpomdpBaseline, black_box(&data), &policy, 0.9)
                        .expect("jacobian"),
                );
            }
            _ => {
                black_box(
                    estimate(Estimator::GpomdpBaseline, black_box(&data), &policy, 0.9)
                        .expect("estimate"),
                );
            }
        }
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    if std::env::var("CALLS_TIMES").is_ok() {
        times.sort_by(f64::total_cmp);
        println!(
            "{what} {dim}: min {:.3} ms, q10 {:.3}, median {:.3} ms",
            times[0],
            times[times.len() / 10],
            times[times.len() / 2]
        );
    }
}
