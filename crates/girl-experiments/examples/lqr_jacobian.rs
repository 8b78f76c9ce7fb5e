//! Estimate the per-feature policy gradient D of the paper's 5-D LQR expert and compare it
//! with the exact Jacobian.

use girl_envs::{Horizon, Lqr};
use girl_gradient::{Estimator, estimate};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The paper's 5-D LQR (A = B = I, ε = 0.1, γ = 0.9, 50 steps, s0 = −10) and its expert,
    // optimal for these weights, acting with a unit-variance Gaussian.
    let lqr = Lqr::paper(5)?;
    let w = [0.0188, 0.2683, 0.0816, 0.5197, 0.1116];
    let expert = lqr.expert_policy(&w, 1.0)?;

    let demos = lqr.simulate(&expert, 1000, 42)?; // 1000 episodes, seed 42
    let est = estimate(Estimator::GpomdpBaseline, &demos, &expert, lqr.gamma())?;
    let exact = lqr.exact_jacobian(&expert, Horizon::Finite(50))?;

    println!("D (d x q):\n{:?}", est.jacobian);
    println!("standard errors:\n{:?}", est.stderr);
    println!(
        "relative error: {:.2e}",
        (&est.jacobian - &exact).norm_l2() / exact.norm_l2()
    );
    Ok(())
}
