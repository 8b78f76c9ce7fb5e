//! COBYLA (Powell 1994: linear models of the objective and of every constraint, interpolated on a
//! simplex of `n + 1` points, inside a trust region of radius `ρ` that shrinks from `ρ_beg` to
//! `ρ_end`) through the `cobyla` crate, a Rust translation of NLopt's COBYLA, the optimizer the
//! paper's GIRL used (docs/method.md §5.3).
//!
//! Stopping rules are NLopt's: `ρ_end = xtol_rel·ρ_beg` (the search stops when the trust region
//! has shrunk to `ρ_end`), and, each time `ρ` is halved, a relative objective change below
//! `ftol_rel` between the best values of two consecutive radii; or the evaluation cap.

use std::cell::RefCell;

use cobyla::{FailStatus, Func, RhoBeg, StopTols, SuccessStatus};

use crate::general::SearchTermination;
use crate::{Result, SolveError};

/// A linear inequality constraint `aᵀx + b ≥ 0` (COBYLA models linear constraints exactly).
pub(crate) struct LinearInequality {
    pub a: Vec<f64>,
    pub b: f64,
}

/// The parameters of one COBYLA run.
pub(crate) struct CobylaProblem<'a> {
    pub x0: &'a [f64],
    /// `(lower, upper)` per coordinate (may be infinite).
    pub bounds: Vec<(f64, f64)>,
    pub constraints: Vec<LinearInequality>,
    pub rho_begin: f64,
    pub xtol_rel: f64,
    pub ftol_rel: f64,
    pub max_evaluations: usize,
}

pub(crate) struct CobylaOutcome {
    pub x: Vec<f64>,
    /// `f(x)` as COBYLA reports it.
    pub fx: f64,
    pub evaluations: usize,
    /// The evaluation (1-based) at which the lowest value seen was first reached.
    pub evaluations_to_best: usize,
    pub termination: SearchTermination,
}

struct State<F> {
    f: F,
    evaluations: usize,
    best: f64,
    best_at: usize,
    error: Option<SolveError>,
}

/// Minimizes `f` subject to the bounds and linear inequalities of `p` by COBYLA.
///
/// An error of `f` stops the use of its values (later calls return `f64::MAX` without
/// evaluating) and is returned once COBYLA ends.
pub(crate) fn minimize<F>(f: F, p: &CobylaProblem<'_>) -> Result<CobylaOutcome>
where
    F: FnMut(&[f64]) -> Result<f64>,
{
    let state = RefCell::new(State {
        f,
        evaluations: 0,
        best: f64::INFINITY,
        best_at: 0,
        error: None,
    });
    let objective = |x: &[f64], _: &mut ()| -> f64 {
        let mut s = state.borrow_mut();
        if s.error.is_some() {
            return f64::MAX;
        }
        s.evaluations += 1;
        match (s.f)(x) {
            Ok(v) if v.is_finite() => {
                if v < s.best {
                    s.best = v;
                    s.best_at = s.evaluations;
                }
                v
            }
            Ok(_) => {
                s.error = Some(SolveError::NonFinite {
                    what: "GIRL objective",
                });
                f64::MAX
            }
            Err(e) => {
                s.error = Some(e);
                f64::MAX
            }
        }
    };
    let constraint_fns: Vec<_> = p
        .constraints
        .iter()
        .map(|c| {
            move |x: &[f64], _: &mut ()| -> f64 {
                c.a.iter().zip(x).map(|(a, v)| a * v).sum::<f64>() + c.b
            }
        })
        .collect();
    // The crate calls every constraint through the objective's type parameter, so both are
    // passed as the same trait-object type (`&dyn Func<()>`): the callback's cast is then to
    // the exact type it was given.
    let objective_dyn: &dyn Func<()> = &objective;
    let cons: Vec<&dyn Func<()>> = constraint_fns.iter().map(|c| c as &dyn Func<()>).collect();
    let tols = StopTols {
        ftol_rel: p.ftol_rel,
        xtol_rel: p.xtol_rel,
        ..StopTols::default()
    };
    let outcome = cobyla::minimize(
        objective_dyn,
        p.x0,
        &p.bounds,
        &cons,
        (),
        p.max_evaluations,
        RhoBeg::All(p.rho_begin),
        Some(tols),
    );
    let s = state.into_inner();
    if let Some(e) = s.error {
        return Err(e);
    }
    let (termination, x, fx) = match outcome {
        Ok((status, x, fx)) => (
            match status {
                SuccessStatus::MaxEvalReached | SuccessStatus::MaxTimeReached => {
                    SearchTermination::EvaluationCap
                }
                SuccessStatus::FtolReached => SearchTermination::ObjectiveTolerance,
                SuccessStatus::XtolReached
                | SuccessStatus::Success
                | SuccessStatus::StopValReached => SearchTermination::StepTolerance,
            },
            x,
            fx,
        ),
        Err((FailStatus::RoundoffLimited, x, fx)) => (SearchTermination::RoundoffLimited, x, fx),
        Err((status, _, _)) => {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "COBYLA",
                    format!("the search failed ({status:?})"),
                ),
            ));
        }
    };
    Ok(CobylaOutcome {
        x,
        fx,
        evaluations: s.evaluations,
        evaluations_to_best: s.best_at,
        termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `min (x−2)² + 10(y+1)²` over `x + y ≤ 0.5`, `x, y ∈ [−5, 5]`: the constrained optimum is
    /// on the line, at `x = 2 − 10t/..`; by Lagrange `2(x−2) = 20(y+1) = −λ`, `x + y = 0.5`, so
    /// `x − 2 = 10(y + 1)` and `x = 2 + 10(0.5 − x + 1)` ⇒ `x = 17/11`, `y = 0.5 − 17/11`.
    #[test]
    fn constrained_quadratic_known_optimum() {
        let f =
            |x: &[f64]| -> Result<f64> { Ok((x[0] - 2.0).powi(2) + 10.0 * (x[1] + 1.0).powi(2)) };
        let p = CobylaProblem {
            x0: &[0.0, 0.0],
            bounds: vec![(-5.0, 5.0); 2],
            constraints: vec![LinearInequality {
                a: vec![-1.0, -1.0],
                b: 0.5,
            }],
            rho_begin: 0.5,
            xtol_rel: 1e-10,
            ftol_rel: 0.0,
            max_evaluations: 2000,
        };
        let out = minimize(f, &p).unwrap();
        assert_eq!(out.termination, SearchTermination::StepTolerance);
        let (x, y) = (17.0 / 11.0, 0.5 - 17.0 / 11.0);
        assert!((out.x[0] - x).abs() < 1e-7, "{:?}", out.x);
        assert!((out.x[1] - y).abs() < 1e-7, "{:?}", out.x);
        assert!(out.evaluations < 2000);
        // The cap is honoured and reported.
        let capped = minimize(
            f,
            &CobylaProblem {
                max_evaluations: 7,
                ..p
            },
        )
        .unwrap();
        assert_eq!(capped.termination, SearchTermination::EvaluationCap);
        assert_eq!(capped.evaluations, 7);
    }

    #[test]
    fn objective_errors_are_returned() {
        let p = CobylaProblem {
            x0: &[0.0],
            bounds: vec![(-1.0, 1.0)],
            constraints: vec![],
            rho_begin: 0.1,
            xtol_rel: 1e-8,
            ftol_rel: 0.0,
            max_evaluations: 50,
        };
        let mut calls = 0;
        let r = minimize(
            |_x: &[f64]| {
                calls += 1;
                if calls > 3 {
                    Err(SolveError::NoValidSupport)
                } else {
                    Ok(1.0)
                }
            },
            &p,
        );
        assert!(matches!(r, Err(SolveError::NoValidSupport)));
        let r = minimize(|_x: &[f64]| Ok(f64::NAN), &p);
        assert!(matches!(r, Err(SolveError::NonFinite { .. })));
    }
}
