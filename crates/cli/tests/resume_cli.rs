//! A data job killed for real (SIGKILL) and run again with the same command finishes with the
//! uninterrupted run's bytes.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::belt;

/// `belt play --minutes 25`: 45,000 steps in episodes of 1,800, so one segment (34,200
/// steps, the first episode boundary past 32,768) is saved before the end.
fn play_args(out: &str) -> Vec<&str> {
    vec!["play", "--minutes", "25", "--seed", "3", "--out", out]
}

#[test]
fn a_killed_belt_play_resumes_to_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    let killed = tmp.path().join("killed");
    let (whole_s, killed_s) = (whole.to_str().unwrap(), killed.to_str().unwrap());

    let out = belt(&play_args(whole_s));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let mut child = Command::new(env!("CARGO_BIN_EXE_belt"))
        .args(play_args(killed_s))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("run belt");
    let segment = killed.join("partial").join("segment-000000.bin");
    let started = Instant::now();
    while !segment.is_file() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "belt play ended before its first segment was saved"
        );
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no segment after 300 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!killed.join("play.json").exists(), "killed before the end");

    let out = belt(&play_args(killed_s));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("resumed: 34200 of 45000 steps"), "{err}");
    for f in ["play.parquet", "play.json"] {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(killed.join(f)).unwrap(),
            "{f} differs after the kill and the rerun"
        );
    }
    assert!(!killed.join("partial").exists());
}
