//! From your own files to reward weights in one call (the README's "Your own demonstrations"):
//!
//! ```sh
//! cargo run --release -p girl-solve --example fit_own_data -- demos.csv policy.json 0.9
//! ```
//!
//! `demos.csv` (or `.npz`) and `policy.json` are in the formats of `docs/formats.md`; a policy
//! file without `theta` is fitted to the demonstrations by maximum likelihood first.

use std::fs::File;
use std::io::BufReader;

use girl_gradient::Estimator;
use girl_mdp::formats::{read_demonstrations_csv, read_demonstrations_npz};
use girl_policy::spec::PolicySpec;
use girl_solve::{IrlProblem, Pgirl};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [demos_path, policy_path, gamma] = args.as_slice() else {
        return Err("usage: fit_own_data DEMOS(.csv|.npz) POLICY.json GAMMA".into());
    };
    let gamma: f64 = gamma.parse()?;

    let file = File::open(demos_path)?;
    let demos = if demos_path.ends_with(".npz") {
        read_demonstrations_npz(BufReader::new(file), demos_path)?
    } else {
        read_demonstrations_csv(file, demos_path)? // the CSV reader buffers its input itself
    };
    let spec = PolicySpec::from_reader(BufReader::new(File::open(policy_path)?), policy_path)?;
    let expert = spec.build(&demos, policy_path)?; // θ fitted by MLE when the file has none

    let solution = IrlProblem::new(&demos, &expert.policy, Estimator::GpomdpBaseline, gamma)
        .solve(Pgirl::new())?;

    println!("weights: {:?}", solution.weights);
    println!("dropped: {:?}", solution.dropped);
    match &solution.error_bound {
        Ok(b) => println!(
            "Theorem 2 bound: {:.4} (informative: {})",
            b.bound, b.informative
        ),
        Err(why) => println!("Theorem 2 bound unavailable: {why}"),
    }
    Ok(())
}
