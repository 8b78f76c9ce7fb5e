//! `girl fit` and `girl jacobian` on the library path: the same numbers as the binary before
//! the rewrite (fixtures), the discount's sources, and the human-readable report.

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

mod common;

use common::{fixtures, girl, scratch, stderr, stdout, stdout_json};

fn json(o: &Output) -> Value {
    stdout_json(o)
}

/// Every field of `expected` is in `actual` with the same value; numbers agree to `tol`
/// relative (summation order may change in the estimators; any real change is far larger).
/// Fields only in `actual` are new and allowed.
fn assert_same_numbers(expected: &Value, actual: &Value, path: &str, tol: f64) {
    match (expected, actual) {
        (Value::Object(e), Value::Object(a)) => {
            for (k, v) in e {
                let sub = format!("{path}.{k}");
                let got = a.get(k).unwrap_or_else(|| panic!("{sub} is missing"));
                assert_same_numbers(v, got, &sub, tol);
            }
        }
        (Value::Array(e), Value::Array(a)) => {
            assert_eq!(e.len(), a.len(), "{path}: length");
            for (i, (x, y)) in e.iter().zip(a).enumerate() {
                assert_same_numbers(x, y, &format!("{path}[{i}]"), tol);
            }
        }
        (Value::Number(e), Value::Number(a)) => {
            let (x, y) = (e.as_f64().unwrap(), a.as_f64().unwrap());
            assert!(
                (x - y).abs() <= tol * x.abs().max(y.abs()).max(1.0),
                "{path}: {x} before, {y} now"
            );
        }
        (e, a) => assert_eq!(e, a, "{path}"),
    }
}

/// The fixture cases: (expected file, arguments after the demos/policy pair).
const CASES: &[(&str, &str, &str, &[&str])] = &[
    (
        "fit_lqr2_gb_pgirl",
        "lqr2/demos.csv",
        "lqr2/policy.json",
        &["fit", "--estimator", "gb", "--solver", "pgirl"],
    ),
    (
        "fit_lqr2_gb_girl",
        "lqr2/demos.csv",
        "lqr2/policy.json",
        &["fit", "--estimator", "gb", "--solver", "girl"],
    ),
    (
        "fit_lqr2_g_reestimate",
        "lqr2/demos.csv",
        "lqr2/policy.json",
        &[
            "fit",
            "--estimator",
            "g",
            "--solver",
            "girl",
            "--girl-mode",
            "reestimate",
        ],
    ),
    (
        "fit_lqr3mle_rb_pgirl",
        "lqr3/demos.csv",
        "lqr3/policy_mle.json",
        &["fit", "--estimator", "rb", "--solver", "pgirl"],
    ),
    (
        "fit_lqr3_enac_girl",
        "lqr3/demos.csv",
        "lqr3/policy.json",
        &["fit", "--estimator", "enac", "--solver", "girl"],
    ),
    (
        "fit_drop_gb_pgirl",
        "drop/demos.csv",
        "drop/policy.json",
        &["fit", "--estimator", "gb", "--solver", "pgirl"],
    ),
    (
        "fit_drop_rb_girl",
        "drop/demos.csv",
        "drop/policy.json",
        &["fit", "--estimator", "rb", "--solver", "girl"],
    ),
    (
        "jacobian_lqr2_r",
        "lqr2/demos.csv",
        "lqr2/policy.json",
        &["jacobian", "--estimator", "r"],
    ),
    (
        "jacobian_lqr3mle_gb",
        "lqr3/demos.csv",
        "lqr3/policy_mle.json",
        &["jacobian", "--estimator", "gb"],
    ),
];

fn expected(name: &str) -> Value {
    let path = fixtures().join("expected").join(format!("{name}.json"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn run_case(name: &str, demos: &Path, policy: &Path, args: &[&str], tol: f64) {
    let mut all: Vec<&str> = vec![args[0]];
    all.extend([
        "--demos",
        demos.to_str().unwrap(),
        "--policy",
        policy.to_str().unwrap(),
    ]);
    all.extend(&args[1..]);
    all.extend(["--gamma", "0.9", "--json"]);
    let rec = json(&girl(&all));
    let mut expected = expected(name);
    if name.contains("reestimate") {
        // The paper-faithful search itself changed since the fixtures (Nelder–Mead → COBYLA,
        // docs/method.md §5.3): its weights and diagnostics are its own; everything that comes
        // from the estimate (D, stderr, the bound, the policy) must not move.
        let e = expected.as_object_mut().unwrap();
        e.remove("weights");
        e.remove("diagnostics");
    }
    assert_same_numbers(&expected, &rec, name, tol);
}

#[test]
fn fit_and_jacobian_print_the_numbers_of_the_previous_binary() {
    let dir = fixtures();
    for (name, demos, policy, args) in CASES {
        run_case(name, &dir.join(demos), &dir.join(policy), args, 1e-12);
    }
    // Mountain car (49 RBF features, Gibbs MLE, max-expert-value), simulated with a fixed seed.
    // D agrees to 4e-15 relative since the one-pass estimator changed the summation order; the
    // max-expert-value LP vertex on a rank-6 D with a 43-dimensional null space amplifies that
    // to 4e-11 in the weights, hence 1e-9 here.
    let out = scratch("mc").join("run");
    let o = girl(&[
        "simulate",
        "mountain-car",
        "--episodes",
        "5",
        "--seed",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    run_case(
        "fit_mc_gb_pgirl_mev",
        &out.join("demos.csv"),
        &out.join("policy.json"),
        &[
            "fit",
            "--estimator",
            "gb",
            "--solver",
            "pgirl",
            "--selection",
            "max-expert-value",
        ],
        1e-9,
    );
}

#[test]
fn the_record_is_the_library_solution_with_the_policy_and_every_stage_time() {
    let dir = fixtures();
    let demos = dir.join("drop/demos.csv");
    let policy = dir.join("drop/policy.json");
    let rec = json(&girl(&[
        "fit",
        "--demos",
        demos.to_str().unwrap(),
        "--policy",
        policy.to_str().unwrap(),
        "--estimator",
        "gb",
        "--gamma",
        "0.9",
        "--json",
    ]));
    for key in [
        "weights",
        "algorithm",
        "estimator",
        "gamma",
        "gamma_source",
        "n_episodes",
        "total_steps",
        "jacobian",
        "stderr",
        "kept",
        "dropped",
        "diagnostics",
        "error_bound",
        "warnings",
        "policy",
        "policy_fit",
        "timing_s",
        "version",
    ] {
        assert!(rec.get(key).is_some(), "missing {key}");
    }
    assert_eq!(rec["gamma_source"], "flag");
    assert_eq!(rec["kept"], serde_json::json!([0, 1]));
    assert_eq!(rec["dropped"][0]["rule"], "zero_in_data");
    assert_eq!(rec["dropped"][1]["rule"], "linearly_dependent_in_data");
    assert_eq!(rec["diagnostics"]["mode"], "pgirl");
    let t = &rec["timing_s"];
    for stage in [
        "load",
        "policy_fit",
        "gradient",
        "solve",
        "preprocess",
        "bound",
    ] {
        assert!(t[stage].as_f64().unwrap() >= 0.0, "{stage}");
    }
    assert!(
        t["solve"].as_f64().unwrap() + 1e-9
            >= t["preprocess"].as_f64().unwrap() + t["bound"].as_f64().unwrap()
    );
    assert!(
        rec["error_bound"]["assumptions"]
            .as_str()
            .unwrap()
            .contains("docs/method.md §6")
    );
}

#[test]
fn the_discount_comes_from_the_flag_or_meta_json_and_is_never_guessed() {
    let dir = scratch("gamma");
    let src = fixtures().join("lqr2");
    std::fs::copy(src.join("demos.csv"), dir.join("demos.csv")).unwrap();
    std::fs::copy(src.join("policy.json"), dir.join("policy.json")).unwrap();
    let demos = dir.join("demos.csv");
    let policy = dir.join("policy.json");
    let fit = |extra: &[&str]| {
        let mut args = vec![
            "fit",
            "--demos",
            demos.to_str().unwrap(),
            "--policy",
            policy.to_str().unwrap(),
            "--estimator",
            "gb",
            "--json",
        ];
        args.extend(extra);
        girl(&args)
    };
    let jacobian = |extra: &[&str]| {
        let mut args = vec![
            "jacobian",
            "--demos",
            demos.to_str().unwrap(),
            "--policy",
            policy.to_str().unwrap(),
            "--estimator",
            "g",
            "--json",
        ];
        args.extend(extra);
        girl(&args)
    };
    // No meta.json, no --gamma: an error that says where γ can come from.
    for o in [fit(&[]), jacobian(&[])] {
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{err}");
        for fragment in ["no discount", "demos.csv", "--gamma", "meta.json", ".npz"] {
            assert!(err.contains(fragment), "expected '{fragment}' in: {err}");
        }
    }
    // From meta.json.
    std::fs::write(
        dir.join("meta.json"),
        r#"{"environment": "lqr", "gamma": 0.8}"#,
    )
    .unwrap();
    let rec = json(&fit(&[]));
    assert_eq!(rec["gamma"], 0.8);
    assert_eq!(rec["gamma_source"], "meta_json");
    let jac = json(&jacobian(&[]));
    assert_eq!(jac["gamma"], 0.8);
    assert_eq!(jac["gamma_source"], "meta_json");
    // The flag wins over meta.json, with a warning.
    let o = fit(&["--gamma", "0.9"]);
    assert!(
        stderr(&o).contains("warning: --gamma 0.9 differs"),
        "{}",
        stderr(&o)
    );
    let rec = json(&o);
    assert_eq!(rec["gamma"], 0.9);
    assert_eq!(rec["gamma_source"], "flag");
    // Agreeing flag: no warning.
    let o = fit(&["--gamma", "0.8"]);
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    // A bad meta.json is named.
    std::fs::write(dir.join("meta.json"), r#"{"gamma": 1.5}"#).unwrap();
    let o = fit(&[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("meta.json"), "{}", stderr(&o));
    assert!(stderr(&o).contains("(0, 1]"), "{}", stderr(&o));
    std::fs::write(dir.join("meta.json"), "{not json").unwrap();
    let o = fit(&[]);
    assert!(
        stderr(&o).contains("meta.json: not valid JSON"),
        "{}",
        stderr(&o)
    );
    // A meta.json without gamma is as good as none.
    std::fs::write(dir.join("meta.json"), r#"{"environment": "lqr"}"#).unwrap();
    assert!(stderr(&fit(&[])).contains("no discount"));
}

#[test]
fn the_text_report_says_in_words_what_the_record_says_in_flags() {
    let dir = fixtures();
    let text = stdout(&girl(&[
        "fit",
        "--demos",
        dir.join("drop/demos.csv").to_str().unwrap(),
        "--policy",
        dir.join("drop/policy.json").to_str().unwrap(),
        "--estimator",
        "gb",
        "--gamma",
        "0.9",
    ]));
    for fragment in [
        "gamma = 0.9 (from --gamma)",
        "theta as given in",
        "phi2: identically 0 in the data",
        "phi3: a linear combination of the features kept before it",
        "the trivial sqrt(2)",
        "not informative",
        "time: load",
        "gradient",
        "pre-processing",
    ] {
        assert!(text.contains(fragment), "expected '{fragment}' in:\n{text}");
    }
    let text = stdout(&girl(&[
        "fit",
        "--demos",
        dir.join("lqr3/demos.csv").to_str().unwrap(),
        "--policy",
        dir.join("lqr3/policy_mle.json").to_str().unwrap(),
        "--estimator",
        "rb",
        "--gamma",
        "0.9",
    ]));
    assert!(
        text.contains("theta fitted by maximum likelihood (log-likelihood -1312.27"),
        "{text}"
    );
    assert!(text.contains("policy fit"), "{text}");
}

#[test]
fn identical_episodes_give_no_bound_rather_than_a_bound_of_zero() {
    // Every state 0: the diagonal Gaussian's score is 0, D = 0 and every covariance is 0. The
    // previous binary printed "Theorem 2 bound: 0.0000" here.
    let dir = scratch("zero");
    let mut rows = String::from("episode,step,s0,a0,phi0,phi1\n");
    for e in 0..4 {
        for t in 0..3 {
            let a = [0.5, -0.2, 0.3, 0.1][(e + t) % 4];
            rows.push_str(&format!(
                "{e},{t},0,{a},{},{}\n",
                -0.1 * a * a,
                -a * a - 0.5
            ));
        }
    }
    std::fs::write(dir.join("d.csv"), rows).unwrap();
    std::fs::write(
        dir.join("p.json"),
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5],"covariance":[[1]]}"#,
    )
    .unwrap();
    let args = |json: bool| {
        let mut a = vec![
            "fit".to_string(),
            "--demos".into(),
            dir.join("d.csv").display().to_string(),
            "--policy".into(),
            dir.join("p.json").display().to_string(),
            "--estimator".into(),
            "g".into(),
            "--solver".into(),
            "girl".into(),
            "--gamma".into(),
            "0.9".into(),
        ];
        if json {
            a.push("--json".into());
        }
        a
    };
    // D is exactly zero: every weight vector explains the data, so the solvers refuse
    // (SolveError::ZeroJacobian) instead of printing weights; no bound is printed either.
    for json in [true, false] {
        let o = Command::new(env!("CARGO_BIN_EXE_girl"))
            .args(args(json))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains("is exactly zero"), "{err}");
        assert!(!String::from_utf8_lossy(&o.stdout).contains("0.0000"));
    }
}
