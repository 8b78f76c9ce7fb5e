//! `girl simulate lqr` with the multi-objective variants of the paper: the 1-D two-objective LQR
//! of Fig. 3 (`--dim 1 --weights 0.4,0.6 --s0-uniform 3`) and `q ≠ n` in general. Runs the
//! real binary.

use std::path::PathBuf;

mod common;

use common::{assert_fails, girl, scratch, stderr};

fn json_file(p: PathBuf) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The scalar discounted Riccati gain for `s' = s + a`, cost `Q s² + R a²`: the positive root of
/// `γP² + (R − γQ − γR)P − QR = 0`, `k = −γP/(R + γP)` (docs/method.md §2.2, solved by hand).
fn scalar_gain(q: f64, r: f64, gamma: f64) -> f64 {
    let b = r - gamma * q - gamma * r;
    let p = (-b + (b * b + 4.0 * gamma * q * r).sqrt()) / (2.0 * gamma);
    -gamma * p / (r + gamma * p)
}

#[test]
fn fig3_one_dimensional_two_objective_lqr() {
    let dir = scratch("fig3");
    let out = dir.join("run");
    let o = girl(&[
        "simulate",
        "lqr",
        "--dim",
        "1",
        "--weights",
        "0.4,0.6",
        "--s0-uniform",
        "3",
        "--episodes",
        "50",
        "--seed",
        "11",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let meta = json_file(out.join("meta.json"));
    assert_eq!(meta["objectives"], "state-action");
    assert_eq!(meta["n_objectives"], 2);
    assert_eq!(meta["s0_uniform"], 3.0);
    let policy = json_file(out.join("policy.json"));
    let k = floats(&policy["theta"]);
    assert_eq!(k.len(), 1);
    let truth = scalar_gain(0.4, 0.6, 0.9);
    assert!((k[0] - truth).abs() < 1e-10, "{} vs {truth}", k[0]);
    // demos.csv: one state, one action, two features φ_1 = −s², φ_2 = −a² on the pre-step
    // state; every start within [−3, 3].
    let demos = std::fs::read_to_string(out.join("demos.csv")).unwrap();
    let mut lines = demos.lines();
    assert_eq!(
        lines.next().unwrap(),
        "episode,step,s0,a0,phi0,phi1,terminal"
    );
    let mut starts = 0;
    for line in lines {
        let f: Vec<f64> = line
            .split(',')
            .take(6)
            .map(|v| v.parse().unwrap())
            .collect();
        let (s, a) = (f[2], f[3]);
        assert!((f[4] + s * s).abs() <= 1e-12 * (1.0 + s * s), "{line}");
        assert!((f[5] + a * a).abs() <= 1e-12 * (1.0 + a * a), "{line}");
        if f[1] == 0.0 {
            assert!(s.abs() <= 3.0, "{line}");
            starts += 1;
        }
    }
    assert_eq!(starts, 50);
    // The same gain from `girl lqr expert`.
    let o = girl(&[
        "lqr",
        "expert",
        "--dim",
        "1",
        "--weights",
        "0.4,0.6",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((floats(&v["gains"])[0] - truth).abs() < 1e-10);
}

#[test]
fn state_action_objectives_in_more_dimensions_and_errors() {
    let dir = scratch("qn");
    let out = dir.join("run");
    let out_s = out.to_str().unwrap();
    // q = 2 < n = 3: two weights select the state/action objectives; the expert's gain is the
    // scalar one in every coordinate (A = B = I, Q = 0.3 I, R = 0.7 I decouple).
    let o = girl(&[
        "simulate",
        "lqr",
        "--dim",
        "3",
        "--weights",
        "0.3,0.7",
        "--episodes",
        "4",
        "--seed",
        "2",
        "--out",
        out_s,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let k = floats(&json_file(out.join("policy.json"))["theta"]);
    let truth = scalar_gain(0.3, 0.7, 0.9);
    assert_eq!(k.len(), 3);
    assert!(k.iter().all(|v| (v - truth).abs() < 1e-10), "{k:?}");
    let demos = std::fs::read_to_string(out.join("demos.csv")).unwrap();
    assert_eq!(
        demos.lines().next().unwrap(),
        "episode,step,s0,s1,s2,a0,a1,a2,phi0,phi1,terminal"
    );
    // At --dim 2 two weights mean the paper's objectives unless state-action is asked for.
    let o = girl(&[
        "simulate",
        "lqr",
        "--dim",
        "2",
        "--objectives",
        "state-action",
        "--weights",
        "0.3,0.7",
        "--episodes",
        "2",
        "--seed",
        "2",
        "--out",
        out_s,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        json_file(out.join("meta.json"))["objectives"],
        "state-action"
    );
    let k2 = floats(&json_file(out.join("policy.json"))["theta"]);
    assert!(k2.iter().all(|v| (v - truth).abs() < 1e-10), "{k2:?}");
    // Errors: typed messages, exit code 1, no panic.
    for (extra, fragment) in [
        (
            vec![
                "--dim",
                "1",
                "--objectives",
                "paper",
                "--weights",
                "0.4,0.6",
            ],
            "has 2 entries but --dim is 1",
        ),
        (
            vec![
                "--dim",
                "3",
                "--objectives",
                "state-action",
                "--weights",
                "0.2,0.3,0.5",
            ],
            "state-action has 2 objectives",
        ),
        (vec!["--dim", "1", "--weights", "0.5,0.6"], "sum to 1.1"),
        (
            vec!["--dim", "1", "--weights", "0.4,0.6", "--s0-uniform", "0"],
            "--s0-uniform must be positive",
        ),
    ] {
        let mut args = vec![
            "simulate",
            "lqr",
            "--episodes",
            "2",
            "--seed",
            "1",
            "--out",
            out_s,
        ];
        args.extend(extra);
        assert_fails(&girl(&args), &[fragment]);
    }
}
