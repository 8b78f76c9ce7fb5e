//! Helpers shared by the `girl` command's integration tests (`mod common;` in each test file):
//! running the real binary, scratch directories, and the shape of a clean failure.

// Each test binary uses a different subset of these helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `girl` binary built for these tests with `args` and collects its output.
pub fn girl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_girl"))
        .args(args)
        .output()
        .expect("run girl")
}

/// A fresh directory under the system temp dir, unique per test binary (process id) and test
/// (`name`).
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("girl-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The committed test fixtures, `crates/girl-cli/tests/fixtures`.
pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// Writes `contents` to `dir/name` and returns the path as a string.
pub fn write(dir: &Path, name: &str, contents: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, contents).unwrap();
    p.display().to_string()
}

/// The process's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The process's stdout as text, after asserting that it succeeded.
pub fn stdout(o: &Output) -> String {
    assert!(o.status.success(), "failed: {}", stderr(o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The process's stdout parsed as JSON, after asserting that it succeeded.
pub fn stdout_json(o: &Output) -> serde_json::Value {
    serde_json::from_str(&stdout(o)).expect("JSON on stdout")
}

/// Asserts a clean failure: exit code 1, one `error:` line containing every fragment, no panic.
pub fn assert_fails(o: &Output, fragments: &[&str]) {
    assert_exit(o, 1, fragments);
}

/// Asserts that the process exited with `code`, its stderr starting with `error: ` (clap's
/// usage errors too) and containing every fragment, and no panic.
pub fn assert_exit(o: &Output, code: i32, fragments: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for f in fragments {
        assert!(err.contains(f), "expected '{f}' in: {err}");
    }
}
