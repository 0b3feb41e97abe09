//! A data job or an evaluation killed for real (SIGKILL) and run again with the same command
//! finishes with the uninterrupted run's bytes (records, for the evaluation).

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{belt, belt_at_root};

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

/// `belt eval` over 30 chains, two fast methods: 60 pairs, a few seconds.
fn eval_args(out: &str) -> Vec<&str> {
    vec![
        "eval",
        "--methods",
        "belt-task:uniform,chain-lmp",
        "--chains",
        "30",
        "--replays",
        "1",
        "--samples",
        "200",
        "--seed",
        "2",
        "--out",
        out,
    ]
}

/// The records of a results file without their wall times, by (method, chain).
fn records(path: &std::path::Path) -> Vec<serde_json::Value> {
    let mut recs: Vec<serde_json::Value> = std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let v_map = v.as_object_mut().unwrap();
            v_map.remove("plan_seconds");
            v_map
                .remove("seconds")
                .expect("records carry their pair's wall time");
            v
        })
        .collect();
    recs.sort_by_key(|v| (v["method"].to_string(), v["chain_index"].as_u64()));
    recs
}

/// The acceptance: killing `belt eval` mid-run (SIGKILL) and rerunning the same
/// command loses nothing and redoes nothing; the records equal an uninterrupted run's.
#[test]
fn a_killed_belt_eval_resumes_to_the_same_records() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole.jsonl");
    let killed = tmp.path().join("killed.jsonl");
    let (whole_s, killed_s) = (whole.to_str().unwrap(), killed.to_str().unwrap());
    let out = belt_at_root(&eval_args(whole_s));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let mut child = Command::new(env!("CARGO_BIN_EXE_belt"))
        .args(eval_args(killed_s))
        .current_dir(common::root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("run belt");
    let started = Instant::now();
    let lines = || {
        std::fs::read_to_string(&killed)
            .map(|t| t.matches('\n').count())
            .unwrap_or(0)
    };
    while lines() < 4 {
        assert!(child.try_wait().unwrap().is_none(), "belt eval ended early");
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no record after 300 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let done = lines();
    assert!(done < 60, "killed after all 60 pairs");

    let out = belt_at_root(&eval_args(killed_s));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains(&format!("{} (method, chain) pairs run in ", 60 - done))
            && said.contains("pairs per hour)")
            && said.contains(&format!(", {done} already in")),
        "{said}"
    );
    assert_eq!(records(&killed), records(&whole));
    assert!(!tmp.path().join("killed.jsonl.lock").exists());
}
