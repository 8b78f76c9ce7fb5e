//! The `girl` command end to end: real files, exit codes and messages.

mod common;

use common::{assert_fails, girl, scratch, stderr, stdout_json, write};

const POLICY_1D: &str =
    r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5],"covariance":[[1]]}"#;
const HEADER_1D: &str = "episode,step,s0,a0,phi0,phi1\n";

fn demos_1d(rows: &str) -> String {
    format!("{HEADER_1D}{rows}")
}

const GOOD_ROWS: &str =
    "0,0,1,0.5,-1,-0.25\n0,1,0.5,-0.2,-0.25,-0.04\n1,0,-1,0.3,-1,-0.09\n1,1,-0.7,0.1,-0.49,-0.01\n";

#[test]
fn lqr_exact_matches_the_reference_jacobian_and_accepts_negative_numbers() {
    // docs/method.md §9: ω = (0.3, 0.7) → k = (−0.469941, −0.704217) and its infinite-horizon D.
    let expert = stdout_json(&girl(&[
        "lqr",
        "expert",
        "--dim",
        "2",
        "--weights",
        "0.3,0.7",
        "--json",
    ]));
    let k: Vec<f64> = expert["gains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (k[0] + 0.469941).abs() < 1e-6 && (k[1] + 0.704217).abs() < 1e-6,
        "{k:?}"
    );
    let gains = format!("{},{}", k[0], k[1]);
    for form in [
        vec!["--gains", gains.as_str(), "--s0", "-10"],
        vec!["--gains", gains.as_str(), "--s0=-10"],
    ] {
        let mut args = vec!["lqr", "exact", "--dim", "2", "--horizon", "inf", "--json"];
        args.extend(form);
        let out = stdout_json(&girl(&args));
        let d = &out["jacobian"];
        let expected = [[-158.0775, 67.7475], [112.6202, -48.2658]];
        for i in 0..2 {
            for j in 0..2 {
                let v = d[i][j].as_f64().unwrap();
                assert!((v - expected[i][j]).abs() < 1e-4, "{d}");
            }
        }
    }
    let out = girl(&[
        "lqr",
        "exact",
        "--dim",
        "2",
        "--gains",
        "-0.5,-0.7",
        "--json",
    ]);
    assert_eq!(stdout_json(&out)["values"].as_array().unwrap().len(), 2);
}

#[test]
fn simulate_then_fit_recovers_the_weights() {
    let dir = scratch("simfit");
    let out = dir.join("run");
    let o = girl(&[
        "simulate",
        "lqr",
        "--dim",
        "2",
        "--weights",
        "0.3,0.7",
        "--episodes",
        "300",
        "--seed",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let demos = out.join("demos.csv");
    let policy = out.join("policy.json");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["seed"], 7);
    for solver in ["pgirl", "girl"] {
        let rec = stdout_json(&girl(&[
            "fit",
            "--demos",
            demos.to_str().unwrap(),
            "--policy",
            policy.to_str().unwrap(),
            "--estimator",
            "gb",
            "--solver",
            solver,
            "--json",
        ]));
        let w: Vec<f64> = rec["weights"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        // 300 episodes of the 2-D LQR: the GB weights are within a few 1e-2 of (0.3, 0.7).
        assert!((w[0] - 0.3).abs() < 0.05, "{solver}: {w:?}");
        assert!(((w[0] + w[1]) - 1.0).abs() < 1e-12);
        assert_eq!(rec["algorithm"], solver);
        for stage in ["load", "gradient", "solve"] {
            assert!(rec["timing_s"][stage].as_f64().unwrap() >= 0.0);
        }
        assert!(rec["error_bound"]["bound_l2"].as_f64().is_some());
        assert!(rec["version"].is_string());
    }
    // Paper-faithful GIRL (re-estimating the gradient per evaluation) agrees with fast GIRL on a
    // linear reward when it converged before its cap (docs/method.md §5: 1e-6 in L∞).
    let fit = |mode: &str| {
        stdout_json(&girl(&[
            "fit",
            "--demos",
            demos.to_str().unwrap(),
            "--policy",
            policy.to_str().unwrap(),
            "--estimator",
            "gb",
            "--solver",
            "girl",
            "--girl-mode",
            mode,
            "--json",
        ]))
    };
    let (fast, slow) = (fit("fast"), fit("reestimate"));
    assert_eq!(
        slow["diagnostics"]["cap_hit"], false,
        "{}",
        slow["diagnostics"]
    );
    assert!(
        slow["diagnostics"]["evaluations"].as_u64().unwrap()
            <= slow["diagnostics"]["max_evals"].as_u64().unwrap()
    );
    for i in 0..2 {
        let (a, b) = (
            fast["weights"][i].as_f64().unwrap(),
            slow["weights"][i].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-6, "fast {a} vs reestimate {b}");
    }
    let jac = stdout_json(&girl(&[
        "jacobian",
        "--demos",
        demos.to_str().unwrap(),
        "--policy",
        policy.to_str().unwrap(),
        "--estimator",
        "enac",
        "--json",
    ]));
    assert_eq!(jac["n_episodes"], 300);
    assert_eq!(jac["jacobian"].as_array().unwrap().len(), 2);
    assert_eq!(jac["stderr"][0].as_array().unwrap().len(), 2);
}

#[test]
fn malformed_demonstrations_name_file_line_and_column() {
    let dir = scratch("demos");
    let policy = write(&dir, "p.json", POLICY_1D);
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "missing.csv",
            "episode,step,s0,a0\n0,0,1,2\n".into(),
            vec!["missing column 'phi0'"],
        ),
        (
            "misnamed.csv",
            "episode,step,s0,act0,phi0\n0,0,1,2,3\n".into(),
            vec!["line 1, column 4 (act0)", "unknown column"],
        ),
        (
            "text.csv",
            demos_1d("0,0,1,abc,-1,-1\n"),
            vec!["line 2, column 4 (a0)", "'abc' is not a number"],
        ),
        (
            "nan.csv",
            demos_1d("0,0,1,0.5,-1,-1\n0,1,NaN,0.5,-1,-1\n"),
            vec!["line 3, column 3 (s0)", "not finite"],
        ),
        (
            "inf.csv",
            demos_1d("0,0,1,0.5,-1,inf\n"),
            vec!["line 2, column 6 (phi1)", "not finite"],
        ),
        (
            "ragged.csv",
            demos_1d("0,0,1,0.5,-1\n"),
            vec!["line 2", "5 fields but the header has 6"],
        ),
        (
            "order.csv",
            demos_1d("0,0,1,0.5,-1,-1\n0,2,1,0.5,-1,-1\n"),
            vec!["line 3", "expected step 1, found 2"],
        ),
        (
            "regroup.csv",
            demos_1d("0,0,1,0.5,-1,-1\n1,0,1,0.5,-1,-1\n0,1,1,0.5,-1,-1\n"),
            vec!["line 4", "not contiguous"],
        ),
        ("empty.csv", String::new(), vec!["empty.csv", "empty"]),
        ("header_only.csv", HEADER_1D.into(), vec!["no data rows"]),
    ];
    for (name, contents, fragments) in cases {
        let demos = write(&dir, name, &contents);
        let o = girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &policy,
            "--estimator",
            "g",
        ]);
        let mut all = vec![name];
        all.extend(fragments);
        assert_fails(&o, &all);
    }
}

#[test]
fn empty_episode_in_npz_is_reported() {
    let dir = scratch("npz");
    let policy = write(&dir, "p.json", POLICY_1D);
    let fixture = format!(
        "{}/../girl-mdp/tests/data/demos_bad_starts.npz",
        env!("CARGO_MANIFEST_DIR")
    );
    let o = girl(&[
        "jacobian",
        "--demos",
        &fixture,
        "--policy",
        &policy,
        "--estimator",
        "g",
    ]);
    assert_fails(&o, &["demos_bad_starts.npz", "episode 1 is empty"]);
}

#[test]
fn bad_policies_and_options_are_clear_errors() {
    let dir = scratch("opts");
    let demos = write(&dir, "d.csv", &demos_1d(GOOD_ROWS));
    let good = write(&dir, "p.json", POLICY_1D);
    let two_d = write(
        &dir,
        "p2.json",
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5,-0.5],"covariance":[[1,0],[0,1]]}"#,
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &two_d,
            "--gamma",
            "0.9",
            "--estimator",
            "g",
        ]),
        &["p2.json", "covariance is 2x2", "1-dimensional actions"],
    );
    let not_pd = write(
        &dir,
        "np.json",
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5],"covariance":[[-1]]}"#,
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &not_pd,
            "--gamma",
            "0.9",
            "--estimator",
            "g",
        ]),
        &["np.json", "not symmetric positive definite"],
    );
    let broken = write(
        &dir,
        "b.json",
        r#"{"kind":"gaussian","basis":{"kind":"diag"}}"#,
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &broken,
            "--gamma",
            "0.9",
            "--estimator",
            "g",
        ]),
        &["b.json", "invalid policy file", "unknown variant `diag`"],
    );
    for gamma in ["0", "1.5", "-0.3"] {
        let o = girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &good,
            "--estimator",
            "g",
            "--gamma",
            gamma,
        ]);
        assert_fails(
            &o,
            &[
                "invalid --gamma = ",
                "the discount factor must lie in (0, 1]",
            ],
        );
    }
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &good,
            "--estimator",
            "gpomdp2",
        ]),
        &["unknown estimator 'gpomdp2'"],
    );
    assert_fails(
        &girl(&[
            "fit",
            "--demos",
            &demos,
            "--policy",
            &good,
            "--estimator",
            "gb",
            "--solver",
            "lstd",
        ]),
        &["unknown solver 'lstd'"],
    );
    let one_episode = write(
        &dir,
        "one.csv",
        &demos_1d("0,0,1,0.5,-1,-1\n0,1,1,0.5,-1,-1\n"),
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--gamma",
            "0.9",
            "--demos",
            &one_episode,
            "--policy",
            &good,
            "--estimator",
            "gb",
        ]),
        &["one.csv"],
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            "/nonexistent/d.csv",
            "--policy",
            &good,
            "--estimator",
            "g",
        ]),
        &["/nonexistent/d.csv"],
    );
}

#[test]
fn simulate_and_lqr_reject_bad_numbers() {
    let dir = scratch("sim");
    let out = dir.join("x");
    let out = out.to_str().unwrap();
    let base = [
        "simulate",
        "lqr",
        "--dim",
        "2",
        "--episodes",
        "3",
        "--seed",
        "1",
        "--out",
        out,
    ];
    for (weights, fragment) in [
        ("0.5,0.6", "sum to 1.1"),
        ("-0.2,1.2", "found -0.2"),
        ("1", "has 1 entries but --dim is 2"),
    ] {
        let mut args = base.to_vec();
        args.extend(["--weights", weights]);
        assert_fails(&girl(&args), &["--weights", fragment]);
    }
    assert_fails(
        &girl(&[
            "lqr",
            "exact",
            "--dim",
            "3",
            "--gains",
            "-0.5,-0.7",
            "--json",
        ]),
        &["--gains has 2 entries but --dim is 3"],
    );
    assert_fails(
        &girl(&[
            "lqr",
            "exact",
            "--dim",
            "1",
            "--gains",
            "0.5",
            "--horizon",
            "inf",
            "--json",
        ]),
        &["stabiliz"],
    );
    assert_fails(
        &girl(&[
            "lqr",
            "exact",
            "--dim",
            "1",
            "--gains",
            "-0.5",
            "--gamma",
            "1",
            "--horizon",
            "inf",
        ]),
        &["gamma"],
    );
    // clap usage errors exit with 2 and no panic.
    let o = girl(&["lqr", "exact", "--dim", "two", "--gains", "1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!stderr(&o).contains("panicked"));
}

#[test]
fn a_policy_without_theta_is_fitted_by_maximum_likelihood() {
    let dir = scratch("mle");
    let out = dir.join("run");
    let o = girl(&[
        "simulate",
        "lqr",
        "--dim",
        "2",
        "--weights",
        "0.3,0.7",
        "--episodes",
        "200",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let demos = out.join("demos.csv");
    let given: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("policy.json")).unwrap()).unwrap();
    let mut unfitted = given.clone();
    unfitted.as_object_mut().unwrap().remove("theta");
    let policy = write(&dir, "unfitted.json", &unfitted.to_string());
    let rec = stdout_json(&girl(&[
        "fit",
        "--demos",
        demos.to_str().unwrap(),
        "--policy",
        &policy,
        "--estimator",
        "gb",
        "--solver",
        "pgirl",
        "--json",
    ]));
    // 200 × 50 steps with unit noise: the least-squares gains are within 4 standard errors
    // (σ/√Σs², Σs² ≥ 200·10² from the first step alone) of the expert's.
    for j in 0..2 {
        let fitted = rec["policy"]["theta"][j].as_f64().unwrap();
        let truth = given["theta"][j].as_f64().unwrap();
        assert!(
            (fitted - truth).abs() < 4.0 / (200.0f64 * 100.0).sqrt(),
            "{fitted} vs {truth}"
        );
    }
    assert!(rec["policy"]["log_likelihood"].as_f64().unwrap() < 0.0);
    assert_eq!(rec["policy_fit"]["converged"], true);
    assert!(
        (rec["weights"][0].as_f64().unwrap() - 0.3).abs() < 0.05,
        "{}",
        rec["weights"]
    );
}

#[test]
fn gibbs_policies_fit_and_reject_non_integral_actions() {
    let dir = scratch("gibbs");
    // Two actions; the expert mostly takes action 1 when s0 > 0.
    let mut rows = String::from("episode,step,s0,a0,phi0,phi1\n");
    for e in 0..6 {
        for t in 0..5 {
            let s = ((e * 5 + t) as f64 * 0.9).sin();
            let a = usize::from(s > 0.0) ^ usize::from((e + t) % 4 == 0);
            rows.push_str(&format!(
                "{e},{t},{s},{a},{},{}\n",
                s * s,
                f64::from(a as u8)
            ));
        }
    }
    let demos = write(&dir, "d.csv", &rows);
    let policy = write(
        &dir,
        "g.json",
        r#"{"kind":"gibbs","basis":{"kind":"polynomial","degree":1},"n_actions":2,"temperature":1}"#,
    );
    let jac = stdout_json(&girl(&[
        "jacobian",
        "--demos",
        &demos,
        "--policy",
        &policy,
        "--estimator",
        "gb",
        "--gamma",
        "0.9",
        "--json",
    ]));
    assert_eq!(jac["jacobian"].as_array().unwrap().len(), 2); // d = (2 − 1) × [1, s]
    let bad = write(
        &dir,
        "bad.csv",
        "episode,step,s0,a0,phi0,phi1\n0,0,0.1,1,0,0\n0,1,0.2,0.5,0,0\n1,0,0.3,0,0,0\n",
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            &bad,
            "--policy",
            &policy,
            "--estimator",
            "gb",
            "--gamma",
            "0.9",
        ]),
        &["bad.csv", "episode 0, step 1", "not an integer", "g.json"],
    );
    // The demonstrations are blamed for actions the policy cannot read, not the policy file.
    let o = girl(&[
        "jacobian",
        "--demos",
        &bad,
        "--policy",
        &policy,
        "--estimator",
        "gb",
        "--gamma",
        "0.9",
    ]);
    assert!(
        stderr(&o).starts_with(&format!("error: {bad}: ")),
        "{}",
        stderr(&o)
    );
}

/// The classic dynamics written out independently (Sutton & Barto; docs/method.md §8 order).
fn classic_step(p: f64, v: f64, a: usize) -> (f64, f64) {
    let mut v = (v + (a as f64 - 1.0) * 0.001 + (3.0 * p).cos() * (-0.0025)).clamp(-0.07, 0.07);
    let p = (p + v).clamp(-1.2, 0.6);
    if p == -1.2 && v < 0.0 {
        v = 0.0;
    }
    (p, v)
}

#[test]
fn mountain_car_replay_matches_the_classic_dynamics_bit_for_bit() {
    let actions: Vec<usize> = (0..400).map(|k| [2, 2, 0, 1, 2, 0, 0, 2][k % 8]).collect();
    let list: Vec<String> = actions.iter().map(|a| a.to_string()).collect();
    let out = stdout_json(&girl(&[
        "mountain-car",
        "replay",
        "--start",
        "-0.5,0",
        "--actions",
        &list.join(","),
        "--json",
    ]));
    let (mut p, mut v) = (-0.5, 0.0);
    let mut ended = None;
    for (k, &a) in actions.iter().enumerate() {
        (p, v) = classic_step(p, v, a);
        assert_eq!(
            out["position"][k].as_f64().unwrap().to_bits(),
            p.to_bits(),
            "step {k}"
        );
        assert_eq!(
            out["velocity"][k].as_f64().unwrap().to_bits(),
            v.to_bits(),
            "step {k}"
        );
        if p >= 0.5 && v >= 0.0 {
            ended = Some(k);
            break;
        }
    }
    assert_eq!(out["terminated_at"].as_u64().map(|k| k as usize), ended);
    let n = out["position"].as_array().unwrap().len();
    assert_eq!(n, ended.map_or(actions.len(), |k| k + 1));
    // Reaching the goal from just below it, with `=` and a negative start.
    let out = stdout_json(&girl(&[
        "mountain-car",
        "replay",
        "--start=0.49,0.06",
        "--actions",
        "2,2",
        "--json",
    ]));
    assert_eq!(out["terminated_at"], 0);
    assert_fails(
        &girl(&[
            "mountain-car",
            "replay",
            "--start",
            "-0.5,0",
            "--actions",
            "1,3",
        ]),
        &["action"],
    );
    assert_fails(
        &girl(&[
            "mountain-car",
            "replay",
            "--start",
            "-0.5",
            "--actions",
            "1",
        ]),
        &["--start needs two numbers"],
    );
}

#[test]
fn simulated_mountain_car_demonstrations_fit_with_a_gibbs_policy() {
    let dir = scratch("mc");
    let out = dir.join("run");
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
    let demos = out.join("demos.csv");
    let header = std::fs::read_to_string(&demos).unwrap();
    assert!(header.starts_with("episode,step,s0,s1,a0,phi0,"));
    assert!(header.lines().next().unwrap().contains("phi48,terminal"));
    let rec = stdout_json(&girl(&[
        "fit",
        "--demos",
        demos.to_str().unwrap(),
        "--policy",
        out.join("policy.json").to_str().unwrap(),
        "--estimator",
        "gb",
        "--solver",
        "pgirl",
        "--selection",
        "max-expert-value",
        "--json",
    ]));
    let w: Vec<f64> = rec["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(w.len(), 49);
    assert!(w.iter().all(|x| *x >= 0.0) && (w.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    assert_eq!(rec["policy"]["theta"].as_array().unwrap().len(), 6);
    assert!(rec["diagnostics"]["null_space_dim"].as_u64().unwrap() > 1);
}
