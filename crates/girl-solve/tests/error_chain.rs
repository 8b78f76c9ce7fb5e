//! The library error types compose: each wraps the one below with `#[from]`, keeps it as its
//! `source()` (or displays it transparently), and every one is `Send + Sync + 'static` so it
//! can cross threads (rayon) and be boxed into `dyn Error`.

use std::error::Error;

use girl_gradient::GradientError;
use girl_mdp::{Discount, InvalidParameter, MdpError};
use girl_policy::PolicyError;
use girl_solve::SolveError;

fn assert_error<E: Error + Send + Sync + 'static>() {}

#[test]
fn every_error_type_is_send_sync_static() {
    assert_error::<MdpError>();
    assert_error::<InvalidParameter>();
    assert_error::<girl_mdp::TooLarge>();
    assert_error::<girl_mdp::formats::FormatError>();
    assert_error::<PolicyError>();
    assert_error::<GradientError>();
    assert_error::<SolveError>();
    assert_error::<girl_envs::EnvError>();
}

fn mdp() -> Result<(), MdpError> {
    Err(MdpError::EmptyDataset)
}
fn policy() -> Result<(), PolicyError> {
    mdp()?;
    Ok(())
}
fn gradient() -> Result<(), GradientError> {
    policy()?;
    Ok(())
}
fn solve_from_gradient() -> Result<(), SolveError> {
    gradient()?;
    Ok(())
}
fn solve_from_policy() -> Result<(), SolveError> {
    policy()?;
    Ok(())
}
fn solve_from_discount(gamma: f64) -> Result<Discount, SolveError> {
    Ok(Discount::new(gamma)?)
}

#[test]
fn errors_wrap_the_layer_below_and_keep_its_message() {
    let bottom = MdpError::EmptyDataset.to_string();
    assert!(matches!(
        policy(),
        Err(PolicyError::Mdp(MdpError::EmptyDataset))
    ));
    assert!(matches!(
        gradient(),
        Err(GradientError::Policy(PolicyError::Mdp(_)))
    ));
    assert!(matches!(
        solve_from_policy(),
        Err(SolveError::Policy(PolicyError::Mdp(_)))
    ));
    let e = solve_from_gradient().unwrap_err();
    assert!(e.to_string().contains(&bottom), "{e}");
    // The gradient layer is kept as the source, not flattened into a string.
    assert!(e.source().is_some());
    // One shape for an invalid parameter, whichever crate reports it.
    let e = solve_from_discount(1.5).unwrap_err();
    match &e {
        SolveError::InvalidParameter(p) => {
            assert_eq!(p.name, "gamma");
            assert_eq!(p.value.as_deref(), Some("1.5"));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        e.to_string(),
        "invalid gamma = 1.5: the discount factor must lie in (0, 1]"
    );
    // The environment layer reports the same discount error with the same words.
    let env = girl_envs::lqr::Lqr::builder(2)
        .gamma(1.5)
        .build()
        .unwrap_err();
    assert_eq!(env.to_string(), e.to_string());
}
