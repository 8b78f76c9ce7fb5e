//! Issue 12 at the binary level: exit codes, stdout write failures, argument domains, memory
//! limits, policy-file diagnostics, atomic `girl simulate` output sets checked by `girl fit`.
//! Every test runs the real binary and asserts its exit code and message.

mod common;

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

use common::{assert_exit, assert_fails, girl, scratch, stderr, stdout, stdout_json, write};

fn girl_cmd(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_girl"));
    c.args(args);
    c
}

/// A small simulated set (2-D LQR, 20 episodes of 50 steps) in `dir/run`; returns its path.
fn simulated(dir: &Path) -> String {
    let out = dir.join("run");
    let out_s = out.to_str().unwrap();
    let o = girl(&[
        "simulate",
        "lqr",
        "--dim",
        "2",
        "--weights",
        "0.3,0.7",
        "--episodes",
        "20",
        "--seed",
        "3",
        "--out",
        out_s,
    ]);
    stdout(&o);
    out_s.to_string()
}

/// Every command that prints, with arguments that succeed (`run` is a simulated set).
fn printing_commands(run: &str, scratch_out: &str) -> Vec<Vec<String>> {
    let demos = format!("{run}/demos.csv");
    let policy = format!("{run}/policy.json");
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    vec![
        s(&["lqr", "expert", "--dim", "2", "--weights", "0.3,0.7"]),
        s(&[
            "lqr",
            "expert",
            "--dim",
            "2",
            "--weights",
            "0.3,0.7",
            "--json",
        ]),
        s(&["lqr", "exact", "--dim", "1", "--gains", "-0.5"]),
        s(&["lqr", "exact", "--dim", "1", "--gains", "-0.5", "--json"]),
        s(&[
            "mountain-car",
            "replay",
            "--start",
            "-0.5,0",
            "--actions",
            "2,2,0",
        ]),
        s(&[
            "mountain-car",
            "replay",
            "--start",
            "-0.5,0",
            "--actions",
            "2,2,0",
            "--json",
        ]),
        s(&[
            "simulate",
            "lqr",
            "--dim",
            "1",
            "--weights",
            "1",
            "--episodes",
            "2",
            "--seed",
            "1",
            "--out",
            scratch_out,
        ]),
        s(&[
            "simulate",
            "mountain-car",
            "--episodes",
            "1",
            "--seed",
            "1",
            "--out",
            scratch_out,
        ]),
        s(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &policy,
            "--estimator",
            "gb",
        ]),
        s(&[
            "fit",
            "--demos",
            &demos,
            "--policy",
            &policy,
            "--estimator",
            "gb",
        ]),
        s(&[
            "fit",
            "--demos",
            &demos,
            "--policy",
            &policy,
            "--estimator",
            "gb",
            "--json",
        ]),
    ]
}

#[test]
fn exit_codes_are_0_success_1_bad_input_2_usage_and_documented_in_help() {
    let help = stdout(&girl(&["--help"]));
    for fragment in [
        "Exit status:",
        "0  success",
        "1  bad input",
        "2  usage error",
        "--max-memory",
    ] {
        assert!(
            help.contains(fragment),
            "'{fragment}' not in --help:\n{help}"
        );
    }
    // 0: success.
    let o = girl(&["lqr", "expert", "--dim", "1", "--weights", "1", "--json"]);
    assert_eq!(o.status.code(), Some(0));
    // 1: bad input (an argument outside its domain, a missing file) or a failed computation.
    assert_fails(
        &girl(&["lqr", "expert", "--dim", "1", "--weights", "2"]),
        &["--weights"],
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            "/nonexistent/d.csv",
            "--policy",
            "/nonexistent/p.json",
            "--estimator",
            "g",
        ]),
        &["/nonexistent/d.csv"],
    );
    // 2: usage errors, found by the parser.
    assert_exit(&girl(&["lqr", "expert", "--dim", "two"]), 2, &["--dim"]);
    assert_exit(&girl(&["no-such-command"]), 2, &["no-such-command"]);
    assert_exit(&girl(&["lqr", "expert", "--weights", "1"]), 2, &["--dim"]);
    assert_exit(
        &girl(&[
            "lqr",
            "expert",
            "--dim",
            "1",
            "--weights",
            "1",
            "--max-memory",
            "lots",
        ]),
        2,
        &["--max-memory", "lots"],
    );
}

#[test]
fn a_full_disk_on_stdout_is_exit_1_with_a_message_for_every_command() {
    let dir = scratch("full");
    let run = simulated(&dir);
    let other = dir.join("other");
    for args in printing_commands(&run, other.to_str().unwrap()) {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = girl_cmd(&args)
            .stdout(std::fs::File::create("/dev/full").unwrap())
            .output()
            .unwrap();
        assert_fails(&o, &["writing the output on stdout", "No space left"]);
    }
}

#[test]
fn a_closed_pipe_on_stdout_ends_quietly_for_every_command() {
    let dir = scratch("pipe");
    let run = simulated(&dir);
    let other = dir.join("other");
    for args in printing_commands(&run, other.to_str().unwrap()) {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut child = girl_cmd(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The reader goes away before the command prints anything.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "", "{args:?}");
    }
    // `| head -c 10` on an output far larger than a pipe's buffer.
    let actions = vec!["1"; 20_000].join(",");
    let mut child = girl_cmd(&[
        "mountain-car",
        "replay",
        "--start",
        "-0.5,0",
        "--actions",
        &actions,
    ])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let mut head = [0u8; 10];
    child
        .stdout
        .as_mut()
        .unwrap()
        .read_exact(&mut head)
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stderr(&o), "");
}

#[test]
fn a_closed_stdout_is_exit_1_with_a_message_for_every_command() {
    let dir = scratch("closed");
    let run = simulated(&dir);
    let other = dir.join("other");
    for args in printing_commands(&run, other.to_str().unwrap()) {
        // `girl ... >&-`, through the shell.
        let o = Command::new("sh")
            .arg("-c")
            .arg("exec \"$0\" \"$@\" >&-")
            .arg(env!("CARGO_BIN_EXE_girl"))
            .args(&args)
            .output()
            .unwrap();
        assert_fails(&o, &["standard output is closed"]);
    }
    // Nothing was written to a file in its place.
    assert!(!other.exists());
}

#[test]
fn lqr_options_are_checked_and_named() {
    let dir = scratch("opts");
    let out = dir.join("x");
    let out = out.to_str().unwrap();
    let sim = |extra: &[&str]| {
        let mut args = vec![
            "simulate",
            "lqr",
            "--episodes",
            "2",
            "--seed",
            "1",
            "--out",
            out,
        ];
        args.extend(extra);
        girl(&args)
    };
    for std in ["-1", "0", "nan", "inf", "-inf"] {
        assert_fails(
            &sim(&["--dim", "1", "--weights", "1", "--std", std]),
            &["--std must be a positive, finite standard deviation"],
        );
        assert_fails(
            &girl(&[
                "lqr", "exact", "--dim", "1", "--gains", "-0.5", "--std", std,
            ]),
            &["--std"],
        );
    }
    assert_fails(
        &sim(&["--dim", "1", "--weights", "1", "--std", "1e200"]),
        &["--std 1e200 is out of range"],
    );
    assert_fails(
        &sim(&["--dim", "1", "--weights", "1", "--s0", "1e200"]),
        &["--s0 1e200 is too large"],
    );
    assert_fails(
        &sim(&["--dim", "1", "--weights", "1", "--s0", "nan"]),
        &["--s0 must be finite"],
    );
    assert_fails(
        &sim(&["--dim", "1", "--weights", "1", "--s0-uniform", "1e200"]),
        &["--s0-uniform 1e200 is too large"],
    );
    for args in [
        vec!["--dim", "0", "--weights", "1"],
        vec!["--dim", "0", "--weights", "0.5,0.5"],
    ] {
        assert_fails(&sim(&args), &["--dim must be at least 1"]);
    }
    assert_fails(
        &girl(&["lqr", "expert", "--dim", "0", "--weights", "1"]),
        &["--dim must be at least 1"],
    );
    assert_fails(
        &girl(&["lqr", "exact", "--dim", "0", "--gains", "1"]),
        &["--dim must be at least 1"],
    );
    // Nothing was written by any of the refused runs.
    assert!(!Path::new(out).exists());
}

#[test]
fn sizes_are_checked_against_max_memory_before_allocating() {
    // The issue's case: 8 GB and an allocation panic before; now refused up front.
    let o = girl(&["lqr", "expert", "--dim", "10000", "--weights", "0.5,0.5"]);
    assert_fails(&o, &["--dim 10000", "limit is 4.0 GiB", "--max-memory"]);
    // The limit is the flag's: a small LQR under a tiny limit is refused, and fits above it.
    assert_fails(
        &girl(&[
            "lqr",
            "expert",
            "--dim",
            "2",
            "--weights",
            "0.3,0.7",
            "--max-memory",
            "100",
        ]),
        &["limit is 100 B"],
    );
    stdout(&girl(&[
        "lqr",
        "expert",
        "--dim",
        "2",
        "--weights",
        "0.3,0.7",
        "--max-memory",
        "1M",
    ]));
    let dir = scratch("mem");
    let out = dir.join("x");
    let out = out.to_str().unwrap();
    for episodes in ["18446744073709551615", "1000000000000"] {
        assert_fails(
            &girl(&[
                "simulate",
                "lqr",
                "--dim",
                "1",
                "--weights",
                "1",
                "--episodes",
                episodes,
                "--seed",
                "1",
                "--out",
                out,
            ]),
            &["would need", "limit is 4.0 GiB"],
        );
        assert_fails(
            &girl(&[
                "simulate",
                "mountain-car",
                "--episodes",
                episodes,
                "--seed",
                "1",
                "--out",
                out,
            ]),
            &["--episodes", "limit is 4.0 GiB"],
        );
    }
    // Reading demonstrations, the policy fit: the same limit.
    let run = simulated(&dir);
    let demos = format!("{run}/demos.csv");
    let policy = format!("{run}/policy.json");
    assert_fails(
        &girl(&[
            "fit",
            "--demos",
            &demos,
            "--policy",
            &policy,
            "--estimator",
            "gb",
            "--max-memory",
            "16K",
        ]),
        &[&demos, "limit is 16.0 KiB"],
    );
    let degree = write(
        &dir,
        "deg.json",
        r#"{"kind":"gaussian","basis":{"kind":"polynomial","degree":100000},"covariance":[[1,0],[0,1]]}"#,
    );
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            &degree,
            "--estimator",
            "gb",
        ]),
        &["deg.json", "limit is 4.0 GiB"],
    );
    let gibbs_degree = write(
        &dir,
        "gdeg.json",
        r#"{"kind":"gibbs","basis":{"kind":"polynomial","degree":100000},"n_actions":3,"temperature":1}"#,
    );
    let mc = dir.join("mc");
    stdout(&girl(&[
        "simulate",
        "mountain-car",
        "--episodes",
        "2",
        "--seed",
        "1",
        "--out",
        mc.to_str().unwrap(),
    ]));
    assert_fails(
        &girl(&[
            "jacobian",
            "--demos",
            mc.join("demos.csv").to_str().unwrap(),
            "--policy",
            &gibbs_degree,
            "--estimator",
            "gb",
        ]),
        &["gdeg.json", "limit is 4.0 GiB"],
    );
}

#[test]
fn policy_files_with_a_bom_wrong_types_or_huge_numbers_are_diagnosed() {
    let dir = scratch("policy");
    let run = simulated(&dir);
    let demos = format!("{run}/demos.csv");
    let jacobian = |policy: &str| {
        girl(&[
            "jacobian",
            "--demos",
            &demos,
            "--policy",
            policy,
            "--estimator",
            "gb",
            "--json",
        ])
    };
    // A UTF-8 byte-order mark is accepted, with the same result as without.
    let text = std::fs::read_to_string(format!("{run}/policy.json")).unwrap();
    let bom = write(&dir, "bom.json", &format!("\u{feff}{text}"));
    let plain = write(&dir, "plain.json", &text);
    assert_eq!(
        stdout_json(&jacobian(&bom))["jacobian"],
        stdout_json(&jacobian(&plain))["jacobian"]
    );
    // A wrong-typed field is named by its path.
    let null_theta = write(
        &dir,
        "null.json",
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5,null],"covariance":[[1,0],[0,1]]}"#,
    );
    assert_fails(
        &jacobian(&null_theta),
        &["null.json", "theta[1]", "invalid type: null, expected f64"],
    );
    let bad_cov = write(
        &dir,
        "cov.json",
        r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"covariance":[[1,0],[0,"1"]]}"#,
    );
    assert_fails(&jacobian(&bad_cov), &["cov.json", "covariance[1][1]"]);
    let bad_degree = write(
        &dir,
        "degree.json",
        r#"{"kind":"gaussian","basis":{"kind":"polynomial","degree":-1},"covariance":[[1,0],[0,1]]}"#,
    );
    assert_fails(&jacobian(&bad_degree), &["degree.json", "basis.degree"]);
    // Huge θ or covariance: the policy file is blamed, not the demonstrations.
    for (name, policy) in [
        (
            "theta.json",
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-1e300,-0.5],"covariance":[[1,0],[0,1]]}"#,
        ),
        (
            "bigcov.json",
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[-0.5,-0.5],"covariance":[[1e308,0],[0,1e308]]}"#,
        ),
    ] {
        let path = write(&dir, name, policy);
        let o = jacobian(&path);
        assert_fails(&o, &[name, "too large"]);
        if name == "theta.json" {
            assert_fails(&o, &["at episode 0, step 0 of the demonstrations"]);
        }
        assert!(
            stderr(&o).starts_with(&format!("error: {path}: ")),
            "{}",
            stderr(&o)
        );
        // `fit` and `cluster --agent` blame the policy file in the same words (the estimator's
        // pass finds the overflow; the policy's step check then names the step).
        let agent = format!("{demos}:{path}");
        let others = [
            girl(&[
                "fit",
                "--demos",
                &demos,
                "--policy",
                &path,
                "--estimator",
                "gb",
            ]),
            girl(&[
                "cluster",
                "--clusters",
                "1",
                "--agent",
                &agent,
                "--agent",
                &agent,
            ]),
        ];
        for other in others {
            assert_eq!(stderr(&other), stderr(&o), "{name}");
        }
    }
}

/// `demos.csv` of a simulated set with its last `k` rows removed.
fn drop_last_rows(path: &Path, k: usize) {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let kept = lines[..lines.len() - k].join("\n") + "\n";
    std::fs::write(path, kept).unwrap();
}

#[test]
fn simulate_records_the_set_and_fit_refuses_demos_that_do_not_match() {
    let dir = scratch("meta");
    let run = simulated(&dir);
    let run = Path::new(&run);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("meta.json")).unwrap()).unwrap();
    let demos_bytes = std::fs::read(run.join("demos.csv")).unwrap();
    let rec = &meta["demos"];
    assert_eq!(rec["file"], "demos.csv");
    assert_eq!(rec["episodes"], 20);
    assert_eq!(rec["rows"], 20 * 50);
    assert_eq!(rec["bytes"], demos_bytes.len());
    // FNV-1a 64 written out independently of the command's implementation.
    let mut h: u64 = 0xcbf29ce484222325;
    for b in &demos_bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x100000001b3);
    }
    assert_eq!(rec["fnv1a64"], format!("{h:016x}"));
    // No temporary directory is left next to the set or inside it.
    for d in [dir.as_path(), run] {
        let names: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.contains("girl-tmp")), "{names:?}");
    }
    let fit = || {
        girl(&[
            "fit",
            "--demos",
            run.join("demos.csv").to_str().unwrap(),
            "--policy",
            run.join("policy.json").to_str().unwrap(),
            "--estimator",
            "gb",
            "--json",
        ])
    };
    stdout_json(&fit());
    // A truncated demos.csv that still ends on a row boundary: refused.
    drop_last_rows(&run.join("demos.csv"), 21);
    assert_fails(
        &fit(),
        &[
            "meta.json",
            "does not match",
            "rows: meta.json says 1000, the file has 979",
            "fnv1a64",
        ],
    );
    // One changed digit, same size and rows: caught by the checksum alone.
    let mut changed = demos_bytes.clone();
    let at = changed.len() - 10;
    changed[at] = if changed[at] == b'1' { b'2' } else { b'1' };
    std::fs::write(run.join("demos.csv"), &changed).unwrap();
    let o = fit();
    assert_fails(&o, &["fnv1a64: meta.json says"]);
    assert!(!stderr(&o).contains("rows:"), "{}", stderr(&o));
    // Without the "demos" record the file is used as it is.
    let mut meta = meta;
    meta.as_object_mut().unwrap().remove("demos");
    std::fs::write(run.join("meta.json"), meta.to_string()).unwrap();
    stdout_json(&fit());
}

#[test]
fn a_rerun_replaces_the_whole_set_and_keeps_other_files() {
    let dir = scratch("rerun");
    let run = simulated(&dir);
    let run = Path::new(&run);
    std::fs::write(run.join("notes.txt"), "mine").unwrap();
    let o = girl(&[
        "simulate",
        "lqr",
        "--dim",
        "1",
        "--weights",
        "1",
        "--episodes",
        "7",
        "--seed",
        "1",
        "--out",
        run.to_str().unwrap(),
    ]);
    stdout(&o);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["demos"]["episodes"], 7);
    assert_eq!(meta["dim"], 1);
    let policy: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("policy.json")).unwrap()).unwrap();
    assert_eq!(policy["theta"].as_array().unwrap().len(), 1);
    assert_eq!(
        std::fs::read_to_string(run.join("notes.txt")).unwrap(),
        "mine"
    );
    let names: Vec<String> = std::fs::read_dir(run)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
}

/// Starts `girl simulate lqr` into `out` with enough episodes (10⁷ rows) that writing takes
/// seconds even on a quiet machine (20000 episodes finished before the signal landed),
/// waits until its temporary `demos.csv` has data, interrupts it with SIGINT and returns once it
/// has ended; asserts that it ended because of the signal (status 128 + signal, after its
/// clean-up, with the message on stderr).
fn interrupt_simulation(out: &Path, tmp_demos: impl Fn() -> Option<std::path::PathBuf>) {
    let mut child = girl_cmd(&[
        "simulate",
        "lqr",
        "--dim",
        "1",
        "--weights",
        "1",
        "--episodes",
        "200000",
        "--seed",
        "5",
        "--out",
        out.to_str().unwrap(),
    ])
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let started = std::time::Instant::now();
    loop {
        if let Some(p) = tmp_demos()
            && std::fs::metadata(&p).is_ok_and(|m| m.len() > 0)
        {
            break;
        }
        assert!(
            started.elapsed().as_secs() < 120,
            "the simulation never started writing"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the simulation ended before it could be interrupted"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    // A process started in the background by a non-interactive shell (as CI may run us)
    // inherits SIGINT ignored; SIGTERM then stands in for it: same default action, same test.
    let (flag, signal) = if sigint_ignored() {
        ("-TERM", 15)
    } else {
        ("-INT", 2)
    };
    let kill = Command::new("kill")
        .args([flag, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(128 + signal),
        "{:?}: not ended by {flag}",
        o.status
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("error: interrupted; nothing was written to the output directory"),
        "{err}"
    );
}

/// Whether this process ignores SIGINT (bit 1 of `SigIgn` in /proc/self/status); children
/// inherit the disposition.
fn sigint_ignored() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("SigIgn:"))
                .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
        })
        .is_some_and(|mask| mask & 0b10 != 0)
}

/// The first `girl-tmp` directory in `dir`, if any, joined with `demos.csv`.
fn tmp_demos_in(dir: &Path) -> Option<std::path::PathBuf> {
    std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok())
        .find(|e| e.file_name().to_string_lossy().contains("girl-tmp"))
        .map(|e| e.path().join("demos.csv"))
}

#[test]
fn an_interrupted_simulation_leaves_no_partial_set() {
    let dir = scratch("sigint");
    // A new target: nothing at all appears under it.
    let out = dir.join("fresh");
    interrupt_simulation(&out, || tmp_demos_in(&dir));
    assert!(!out.exists(), "a partial set was left at {}", out.display());
    assert_eq!(tmp_demos_in(&dir), None, "the temporary directory was left");
    // An existing set: it is left as it was, still consistent (fit accepts it).
    let run = simulated(&dir);
    let run = Path::new(&run);
    let before = std::fs::read(run.join("demos.csv")).unwrap();
    let meta_before = std::fs::read(run.join("meta.json")).unwrap();
    interrupt_simulation(run, || tmp_demos_in(run));
    assert_eq!(tmp_demos_in(run), None, "the temporary directory was left");
    assert_eq!(std::fs::read(run.join("demos.csv")).unwrap(), before);
    assert_eq!(std::fs::read(run.join("meta.json")).unwrap(), meta_before);
    stdout_json(&girl(&[
        "fit",
        "--demos",
        run.join("demos.csv").to_str().unwrap(),
        "--policy",
        run.join("policy.json").to_str().unwrap(),
        "--estimator",
        "gb",
        "--json",
    ]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn progress_is_hidden_when_stderr_is_not_a_terminal() {
    let dir = scratch("progress");
    let run = simulated(&dir);
    let o = girl(&[
        "fit",
        "--demos",
        &format!("{run}/demos.csv"),
        "--policy",
        &format!("{run}/policy.json"),
        "--estimator",
        "gb",
    ]);
    stdout(&o);
    assert_eq!(stderr(&o), "");
    let o = girl(&[
        "simulate",
        "mountain-car",
        "--episodes",
        "3",
        "--seed",
        "1",
        "--out",
        dir.join("mc").to_str().unwrap(),
    ]);
    stdout(&o);
    assert_eq!(stderr(&o), "");
}
