//! The policy-file reader (`girl_policy::spec`) on hostile input: a byte-order mark, wrong
//! types named by their path, fields of the wrong kind, demonstrations blamed for what is theirs,
//! numbers too large for f64, and arbitrary bytes (never a panic).

use girl_mdp::{Dataset, SizeLimit};
use girl_policy::spec::{PolicyFileError, PolicySpec};
use proptest::prelude::*;

/// Two episodes of 1-D states and actions (`actions` as given).
fn dataset(actions: &[f64]) -> Dataset<'static> {
    let t = actions.len();
    Dataset::new(
        1,
        1,
        1,
        (0..t).map(|k| 0.3 + k as f64 * 0.1).collect(),
        actions.to_vec(),
        vec![0.0; t],
        vec![0, t / 2, t],
        vec![false, false],
    )
    .unwrap()
}

const GAUSSIAN: &str =
    r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5],"covariance":[[1]]}"#;

fn schema_message(text: &str) -> String {
    match PolicySpec::from_json(text, "p.json") {
        Err(e @ PolicyFileError::Schema { .. }) => e.to_string(),
        other => panic!("expected a schema error, got {other:?}"),
    }
}

#[test]
fn a_byte_order_mark_is_skipped() {
    let with = PolicySpec::from_json(&format!("\u{feff}{GAUSSIAN}"), "p.json").unwrap();
    assert_eq!(with, PolicySpec::from_json(GAUSSIAN, "p.json").unwrap());
    let bytes = [b"\xef\xbb\xbf".as_slice(), GAUSSIAN.as_bytes()].concat();
    assert_eq!(
        PolicySpec::from_reader(bytes.as_slice(), "p.json").unwrap(),
        with
    );
}

#[test]
fn wrong_types_are_named_by_their_path() {
    for (text, path, what) in [
        (
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5,null],"covariance":[[1]]}"#,
            "theta[1]: ",
            "invalid type: null, expected f64",
        ),
        (
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"covariance":[[1,0],[0,"x"]]}"#,
            "covariance[1][1]: ",
            "invalid type: string",
        ),
        (
            r#"{"kind":"gaussian","basis":{"kind":"polynomial","degree":2.5},"covariance":[[1]]}"#,
            "basis.degree: ",
            "invalid type",
        ),
        (
            r#"{"kind":"gibbs","basis":{"kind":"linear"},"n_actions":-3,"temperature":1}"#,
            "n_actions: ",
            "invalid value",
        ),
        (
            r#"{"kind":"gaussian","basis":{"kind":"cubic"},"covariance":[[1]]}"#,
            "basis.kind: ",
            "unknown variant `cubic`",
        ),
        (
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"covariance":[[1]],"mean":0}"#,
            "",
            "unknown field `mean`",
        ),
    ] {
        let m = schema_message(text);
        assert!(
            m.starts_with(&format!("p.json: invalid policy file: {path}")),
            "{m}"
        );
        assert!(m.contains(what), "{m}");
        assert!(m.contains("line 1 column"), "{m}");
    }
    // Fields of another kind, and missing ones, are named too.
    for (text, fragment) in [
        (
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"covariance":[[1]],"temperature":1}"#,
            "temperature: a gaussian policy has no field `temperature`",
        ),
        (
            r#"{"kind":"gibbs","basis":{"kind":"linear"},"n_actions":2,"temperature":1,"covariance":[[1]]}"#,
            "covariance: a gibbs policy has no field `covariance`",
        ),
        (
            r#"{"kind":"gaussian","basis":{"kind":"diagonal","degree":2},"covariance":[[1]]}"#,
            "basis.degree: a diagonal basis has no field",
        ),
        (
            r#"{"kind":"gaussian","basis":{"kind":"polynomial"},"covariance":[[1]]}"#,
            "missing field `basis.degree`",
        ),
        (
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"}}"#,
            "missing field `covariance`",
        ),
        (
            r#"{"kind":"gibbs","basis":{"kind":"linear"},"temperature":1}"#,
            "missing field `n_actions`",
        ),
    ] {
        let m = schema_message(text);
        assert!(m.contains(fragment), "expected '{fragment}' in {m}");
    }
    // Trailing garbage and invalid UTF-8 are schema errors too.
    assert!(schema_message(&format!("{GAUSSIAN} x")).contains("trailing"));
    let e = PolicySpec::from_reader(&b"{\"kind\": \"\xff\"}"[..], "p.json").unwrap_err();
    assert!(e.to_string().contains("not UTF-8"), "{e}");
}

#[test]
fn the_specs_round_trip_through_the_flat_parse() {
    for text in [
        GAUSSIAN,
        r#"{"kind":"gaussian","basis":{"kind":"rbf","centers":[[0.0],[1.0]],"width":0.5},"covariance":[[2]]}"#,
        r#"{"kind":"gaussian","basis":{"kind":"linear"},"theta":null,"covariance":[[2]]}"#,
        r#"{"kind":"gibbs","basis":{"kind":"polynomial","degree":1},"n_actions":3,"temperature":1,"reference":0,"theta":[1,2,3,4]}"#,
    ] {
        let spec = PolicySpec::from_json(text, "p.json").unwrap();
        // The serialized spec parses back to itself, and serde's derived reader agrees.
        let again = PolicySpec::from_json(&spec.to_json(), "p.json").unwrap();
        assert_eq!(again, spec);
        let derived: PolicySpec = serde_json::from_str(text).unwrap();
        assert_eq!(derived, spec);
    }
}

#[test]
fn bad_gibbs_actions_blame_the_demonstrations() {
    let spec = PolicySpec::from_json(
        r#"{"kind":"gibbs","basis":{"kind":"linear"},"n_actions":2,"temperature":1}"#,
        "p.json",
    )
    .unwrap();
    for (actions, fragment) in [
        (vec![0.0, 1.0, 0.5, 1.0], "not an integer"),
        (vec![0.0, 1.0, 2.0, 1.0], "not one of 0..2"),
    ] {
        let e = spec
            .build_for(&dataset(&actions), "p.json", "d.csv", SizeLimit::default())
            .unwrap_err();
        assert!(matches!(e, PolicyFileError::Demonstrations { .. }), "{e:?}");
        let m = e.to_string();
        assert!(m.starts_with("d.csv: "), "{m}");
        assert!(m.contains(fragment) && m.contains("p.json"), "{m}");
    }
}

#[test]
fn numbers_too_large_for_f64_blame_the_policy_file() {
    let data = dataset(&[0.1, -0.2, 0.3, 0.05]);
    for text in [
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-1e300],"covariance":[[1]]}"#,
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5],"covariance":[[1e-320]]}"#,
        r#"{"kind":"gibbs","basis":{"kind":"linear"},"n_actions":2,"temperature":1e-310,"theta":[1e10]}"#,
    ] {
        let spec = PolicySpec::from_json(text, "p.json").unwrap();
        let actions_ok = if text.contains("gibbs") {
            dataset(&[0.0, 1.0, 1.0, 0.0])
        } else {
            data.clone()
        };
        let e = spec
            .build_for(&actions_ok, "p.json", "d.csv", SizeLimit::default())
            .unwrap_err();
        assert!(matches!(e, PolicyFileError::Numerics { .. }), "{e:?}");
        let m = e.to_string();
        assert!(m.starts_with("p.json: ") && m.contains("too large"), "{m}");
    }
}

#[test]
fn an_overflowing_log_density_names_the_step() {
    let spec = PolicySpec::from_json(
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-1e300],"covariance":[[1]]}"#,
        "p.json",
    )
    .unwrap();
    let e = spec
        .build_for(
            &dataset(&[0.1, -0.2, 0.3, 0.05]),
            "p.json",
            "d.csv",
            SizeLimit::default(),
        )
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("log-density is -inf at episode 0, step 0"),
        "{e}"
    );
    // A covariance of 1e300 I is still usable (its inverse is a normal number).
    let spec = PolicySpec::from_json(
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5],"covariance":[[1e300]]}"#,
        "p.json",
    )
    .unwrap();
    assert!(
        spec.build_for(
            &dataset(&[0.1, -0.2, 0.3, 0.05]),
            "p.json",
            "d.csv",
            SizeLimit::default()
        )
        .is_ok()
    );
}

#[test]
fn the_fit_is_sized_against_the_limit() {
    let spec = PolicySpec::from_json(
        r#"{"kind":"gibbs","basis":{"kind":"polynomial","degree":100000},"n_actions":3,"temperature":1}"#,
        "p.json",
    )
    .unwrap();
    let e = spec
        .build_for(
            &dataset(&[0.0, 1.0, 2.0, 1.0]),
            "p.json",
            "d.csv",
            SizeLimit::default(),
        )
        .unwrap_err();
    assert!(e.to_string().contains("limit is 4.0 GiB"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        rng_seed: proptest::test_runner::RngSeed::Fixed(12),
        ..ProptestConfig::default()
    })]
    /// Arbitrary bytes never panic the reader.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = PolicySpec::from_reader(bytes.as_slice(), "fuzz.json");
    }

    /// Valid files with one byte changed never panic the reader nor the build.
    #[test]
    fn mutated_files_never_panic(which in 0usize..3, at in 0usize..200, byte in any::<u8>()) {
        let text = [
            GAUSSIAN,
            r#"{"kind":"gaussian","basis":{"kind":"polynomial","degree":2},"covariance":[[1]]}"#,
            r#"{"kind":"gibbs","basis":{"kind":"rbf","centers":[[0.0],[1.0]],"width":0.5},"n_actions":2,"temperature":1}"#,
        ][which];
        let mut bytes = text.as_bytes().to_vec();
        let at = at % bytes.len();
        bytes[at] = byte;
        if let Ok(spec) = PolicySpec::from_reader(bytes.as_slice(), "fuzz.json") {
            let _ = spec.build_for(&dataset(&[0.0, 1.0, 1.0, 0.0]), "fuzz.json", "d", SizeLimit::default());
        }
    }
}

/// The first step (in episode order) where the policy is not finite is named, past the first
/// episode and step; at that step a bad score is named before the log-density.
#[test]
fn the_first_non_finite_step_is_named_in_any_episode() {
    // 1-D, θ = −0.5, σ² = 1: a state 0 with action 1e200 overflows the log-density only (the
    // score s·(a − θs) is 0); a state 1e200 with action 0 overflows both.
    let spec = PolicySpec::from_json(GAUSSIAN, "p.json").unwrap();
    let build = |states: Vec<f64>, actions: Vec<f64>| {
        let data = Dataset::new(
            1,
            1,
            1,
            states,
            actions,
            vec![0.0; 9],
            vec![0, 3, 6, 9],
            vec![false; 3],
        )
        .unwrap();
        spec.build_for(&data, "p.json", "d.csv", SizeLimit::default())
            .unwrap_err()
            .to_string()
    };
    let mut states = vec![0.5; 9];
    let mut actions = vec![0.1; 9];
    (states[4], actions[4]) = (0.0, 1e200); // episode 1, step 1: log-density only
    (states[5], actions[5]) = (1e200, 0.0); // episode 1, step 2: score and log-density
    let m = build(states.clone(), actions.clone());
    assert!(
        m.contains("log-density is -inf at episode 1, step 1"),
        "{m}"
    );
    (states[4], actions[4]) = (0.5, 0.1);
    let m = build(states, actions);
    assert!(
        m.contains("score component 0 is inf at episode 1, step 2"),
        "{m}"
    );
    assert!(m.starts_with("p.json: ") && m.contains("too large"), "{m}");
}

#[test]
fn build_for_estimation_defers_the_step_check_to_numerics_error() {
    let gaussian = dataset(&[0.1, -0.2, 0.3, 0.05]);
    let gibbs = dataset(&[0.0, 1.0, 1.0, 0.0]);
    let mut found_later = 0;
    for text in [
        GAUSSIAN,
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"covariance":[[1]]}"#,
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-1e300],"covariance":[[1]]}"#,
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5],"covariance":[[1e-320]]}"#,
        r#"{"kind":"gibbs","basis":{"kind":"linear"},"n_actions":2,"temperature":1e-310,"theta":[1e10]}"#,
        r#"{"kind":"gibbs","basis":{"kind":"linear"},"n_actions":2,"temperature":1,"theta":[1e306]}"#,
    ] {
        let spec = PolicySpec::from_json(text, "p.json").unwrap();
        let data = if text.contains("gibbs") {
            &gibbs
        } else {
            &gaussian
        };
        let checked = spec.build_for(data, "p.json", "d.csv", SizeLimit::default());
        let deferred = spec.build_for_estimation(data, "p.json", "d.csv", SizeLimit::default());
        match (checked, deferred) {
            (Ok(checked), Ok(deferred)) => {
                assert_eq!(checked, deferred, "{text}");
                assert_eq!(deferred.numerics_error(data, "p.json"), None, "{text}");
            }
            // Found by the step check: numerics_error finds the same.
            (Err(e @ PolicyFileError::Numerics { .. }), Ok(deferred)) => {
                assert_eq!(deferred.numerics_error(data, "p.json"), Some(e), "{text}");
                found_later += 1;
            }
            // Found before it (a scale whose inverse is not normal): the same error.
            (Err(e), Err(d)) => assert_eq!(e, d, "{text}"),
            (Ok(_), Err(d)) => panic!("{text}: only the deferred build failed: {d}"),
            (Err(e), Ok(_)) => panic!("{text}: the deferred build missed {e}"),
        }
    }
    // θ = -1e300: an overflowing log-density (the Gibbs θ = 1e306 is finite: its log-softmax is
    // shifted by the largest logit).
    assert_eq!(found_later, 1);
}
