//! Helpers shared by the binary's integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The workspace root (where the committed `models/` are).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `belt`, with the logging its tests read: warnings, in plain text (whatever the
/// environment that runs the tests sets).
fn command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_belt"));
    c.env_remove("BELT_LOG").env_remove("NO_COLOR");
    c
}

/// Runs `belt` with `args` in the test's working directory.
pub fn belt(args: &[&str]) -> Output {
    command().args(args).output().expect("run belt")
}

/// Runs `belt` with `args` from the workspace root.
pub fn belt_at_root(args: &[&str]) -> Output {
    command()
        .current_dir(root())
        .args(args)
        .output()
        .expect("run belt")
}

/// Runs `belt`, expects exit code 1 and returns its stderr.
pub fn fails(args: &[&str]) -> String {
    let o = belt(args);
    assert_eq!(o.status.code(), Some(1), "{args:?} did not fail");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts that a run of `belt` succeeded, showing its stderr where not.
pub fn succeeded(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The last line of stdout, parsed as JSON.
pub fn last_json(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().expect("some output");
    serde_json::from_str(last).unwrap_or_else(|e| panic!("last line is not JSON ({e}): {last}"))
}
