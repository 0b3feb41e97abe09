//! The `belt` binary's conventions: last-line JSON, readable errors, non-zero exit codes.

mod common;
use common::{belt, fails, last_json};

#[test]
fn chains_prints_the_pinned_count_as_json() {
    let out = belt(&["chains", "--length", "4", "--json"]);
    assert!(out.status.success());
    let v = last_json(&out);
    assert_eq!(v["length"], 4);
    assert_eq!(v["count"], belt_playground::symbolic::chains(4).len());
}

#[test]
fn the_chain_list_is_in_the_form_chain_flags_take_and_a_closed_pipe_ends_it_quietly() {
    let out = belt(&["chains", "--length", "2", "--list"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let first = text.lines().next().unwrap();
    assert_eq!(first.split(',').count(), 2, "{first}");
    // The first listed chain is accepted by --chain as printed.
    let out = belt(&["skills", "run", "--chain", first, "--seed", "1", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A reader that stops after one line (`| head -1`) ends the run without a panic.
    use std::io::Read;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_belt"))
        .args(["chains", "--length", "4", "--list"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = [0u8; 16];
    child.stdout.take().unwrap().read_exact(&mut line).unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!err.contains("panicked"), "{err}");
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(libc::SIGPIPE), "{status:?}");
}

#[test]
fn an_unknown_task_lists_the_valid_names() {
    let out = belt(&["skills", "run", "--chain", "open_drawer,push_reed"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("push_reed") && err.contains("push_red") && err.contains("pull_out_of_shelf"),
        "{err}"
    );
}

#[test]
fn an_infeasible_chain_says_which_task_and_why() {
    let out = belt(&["skills", "run", "--chain", "close_drawer,sweep_object"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sweep_object") && err.contains("drawer open"),
        "{err}"
    );
}

#[test]
fn a_feasible_chain_runs_and_reports_json() {
    let out = belt(&[
        "skills",
        "run",
        "--chain",
        "open_drawer,push_green,close_drawer",
        "--seed",
        "3",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = last_json(&out);
    assert_eq!(v["success"], true, "{v}");
}

#[test]
fn render_writes_pngs() {
    let dir = std::env::temp_dir().join(format!("belt-render-test-{}", std::process::id()));
    let out = belt(&[
        "render",
        "--out",
        dir.to_str().unwrap(),
        "--count",
        "1",
        "--width",
        "160",
        "--height",
        "120",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = std::fs::read(dir.join("scene_seed0.png")).expect("png written");
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_error_that_quotes_its_cause_is_not_followed_by_it_again() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.jsonl");
    let err = fails(&[
        "report",
        missing.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(err.contains("missing.jsonl"), "{err}");
    // A folder given as a results file is said to be one, once.
    let err = fails(&[
        "report",
        dir.path().to_str().unwrap(),
        "--out",
        dir.path().join("report").to_str().unwrap(),
    ]);
    assert_eq!(err.matches("a folder or a device").count(), 1, "{err}");
}

#[test]
fn a_missing_data_folder_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let never = tmp.path().join("never-written");
    let never = never.to_str().unwrap();
    let out = belt(&[
        "train",
        "tdc",
        "--data",
        "/nonexistent/play",
        "--out",
        never,
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/play"), "{err}");
    assert!(!tmp.path().join("never-written").exists());
    // An empty name in the list is named as such, with what is accepted.
    for list in ["a,,b", "a,", ",a"] {
        let out = belt(&["train", "tdc", "--data", list, "--out", never]);
        assert_eq!(out.status.code(), Some(2), "{list}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("an empty folder name in the list") && err.contains("single commas"),
            "{list}: {err}"
        );
    }
}

#[test]
fn bad_play_settings_name_the_flag_and_record_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("play");
    let o = out_dir.to_str().unwrap();
    for (flags, named) in [
        (&["--reach-probability", "1.5"][..], "--reach-probability"),
        (&["--pause-probability=-0.1"][..], "--pause-probability"),
        (
            &["--reach-probability", "0.6", "--pause-probability", "0.6"][..],
            "exceeds 1",
        ),
        (&["--action-noise", "2"][..], "--action-noise"),
    ] {
        let mut args = vec!["play", "--minutes", "0.1", "--out", o];
        args.extend_from_slice(flags);
        let out = belt(&args);
        assert_eq!(out.status.code(), Some(1), "{flags:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(named), "{flags:?}: {err}");
        assert!(!out_dir.exists(), "{flags:?} wrote {o}");
    }
}

#[test]
fn policy_configure_sets_the_noise_scale_and_refuses_bad_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("gcbc");
    std::fs::create_dir_all(&dir).unwrap();
    let src = common::root().join("models/policy-gcbc");
    for f in ["policy.json", "policy.safetensors"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    let d = dir.to_str().unwrap();
    let out = belt(&["policy", "configure", "--model", d, "--noise-scale", "0.5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).unwrap()).unwrap();
    assert_eq!(cfg["sampling"]["noise_scale"], 0.5);
    assert_eq!(
        std::fs::read(dir.join("policy.safetensors")).unwrap(),
        std::fs::read(src.join("policy.safetensors")).unwrap()
    );
    let err = fails(&["policy", "configure", "--model", d, "--noise-scale=-1"]);
    assert!(err.contains("noise_scale"), "{err}");
    let err = fails(&[
        "policy",
        "configure",
        "--model",
        "/nonexistent/policy",
        "--noise-scale",
        "1",
    ]);
    assert!(err.contains("/nonexistent/policy"), "{err}");
    // The refused settings left the folder as the last good one wrote it.
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).unwrap()).unwrap();
    assert_eq!(cfg["sampling"]["noise_scale"], 0.5);
}

#[test]
fn output_paths_are_checked_before_the_work_and_inputs_are_not_written_over() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    let file = t("a-file");
    std::fs::write(&file, "kept").unwrap();
    let under_file = format!("{file}/plan.json");
    let slashed = format!("{}/", t("new-folder"));
    let dotted = format!("{}/.", t("new-folder"));
    let at_root = |args: &[&str]| common::belt_at_root(args);
    // `belt plan`: a bad --out or --frames is named before planning (nothing is printed, no
    // plan is made and lost), and the check leaves nothing behind.
    let plan = ["plan", "--chain", "open_drawer", "--samples", "50"];
    for (flag, value, says) in [
        ("--out", under_file.as_str(), "is a file, not a folder"),
        (
            "--out",
            tmp.path().to_str().unwrap(),
            "is a folder; give the path of a file",
        ),
        ("--frames", file.as_str(), "is a file; give a folder"),
        ("--out", "/dev/null", "is not a plain file"),
        (
            "--out",
            slashed.as_str(),
            "ends in a path separator, `.` or `..`",
        ),
        (
            "--out",
            dotted.as_str(),
            "ends in a path separator, `.` or `..`",
        ),
    ] {
        let out = at_root(&[&plan[..], &[flag, value]].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flag} {value}: {err}");
        assert!(
            err.contains(flag) && err.contains(says),
            "{flag} {value}: {err}"
        );
        assert!(out.stdout.is_empty(), "{flag} {value} planned first");
    }
    let mut left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    left.sort();
    assert_eq!(left, ["a-file"], "the checks leave nothing behind");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "kept");

    // `belt execute --trace` and `belt policy trace --out` likewise.
    let plan_path = t("plan.json");
    let out = at_root(&[&plan[..], &["--out", &plan_path]].concat());
    common::succeeded(&out);
    let out = at_root(&[
        "execute",
        &plan_path,
        "--replays",
        "1",
        "--trace",
        &under_file,
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(1) && err.contains("--trace") && out.stdout.is_empty(),
        "{err}"
    );
    let trace = [
        "policy",
        "trace",
        "--model",
        "models/policy-gcbc",
        "--trials",
        "1",
        "--out",
    ];
    let out = at_root(&[&trace[..], &[&under_file]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(1) && err.contains("--out"),
        "{err}"
    );

    // `belt report` does not write its report over a results file it reads.
    let results = t("results.jsonl");
    let eval = [
        "eval",
        "--methods",
        "belt-task",
        "--chains",
        "1",
        "--replays",
        "1",
        "--samples",
        "50",
        "--out",
        &results,
    ];
    let out = at_root(&eval);
    common::succeeded(&out);

    // A file of another kind at an output path is refused before the work and left as it
    // was; one of the kind the run writes is replaced.
    let kept = std::fs::read(&results).unwrap();
    let replays = ["execute", &plan_path, "--replays", "1", "--trace"];
    for (args, says) in [
        ([&plan[..], &["--out", &results]].concat(), "is not a plan"),
        (
            [&replays[..], &[&results]].concat(),
            "is not an execution trace",
        ),
        (
            [&trace[..], &[&plan_path]].concat(),
            "is not a policy trace",
        ),
    ] {
        let out = at_root(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code() == Some(1) && err.contains(says) && out.stdout.is_empty(),
            "{args:?}: {err}"
        );
    }
    assert_eq!(std::fs::read(&results).unwrap(), kept);
    let out = at_root(&[&plan[..], &["--seed", "1", "--out", &plan_path]].concat());
    common::succeeded(&out);

    let report_dir = t("report");
    std::fs::create_dir(&report_dir).unwrap();
    let named = format!("{report_dir}/report.json");
    std::fs::copy(&results, &named).unwrap();
    let before = std::fs::read(&named).unwrap();
    let err = fails(&["report", "--out", &report_dir, &named]);
    assert!(
        err.contains("a results file") && err.contains("which this run reads"),
        "{err}"
    );
    assert_eq!(std::fs::read(&named).unwrap(), before);
    let out = belt(&["report", "--out", &t("new/report"), &results]);
    common::succeeded(&out);
    assert!(tmp.path().join("new/report/report.md").is_file());
}

#[test]
fn training_refuses_repeated_data_its_own_inputs_and_another_kinds_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    let play = t("play");
    let out = belt(&["play", "--minutes", "0.2", "--seed", "1", "--out", &play]);
    common::succeeded(&out);
    // Goal samples say how many distinct states they hold: 1,000 drawn from 360 rows repeat.
    let goals = t("goals.json");
    let out = belt(&["goals", "--data", &play, "--count", "1000", "--out", &goals]);
    common::succeeded(&out);
    let said = String::from_utf8_lossy(&out.stdout);
    let distinct: usize = said
        .split_once("goal samples (")
        .and_then(|(_, rest)| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no distinct count in {said}"));
    assert!(
        said.starts_with("1000 goal samples") && (100..=360).contains(&distinct),
        "{said}"
    );
    let twice = format!("{play},{}/../play", t("play"));
    for what in ["policy", "action-model", "tdc"] {
        let err = fails(&[
            "train",
            what,
            "--data",
            &twice,
            "--out",
            &t(what),
            "--steps",
            "2",
        ]);
        assert!(err.contains("hold the same data"), "{what}: {err}");
    }
    let err = fails(&[
        "train", "tdc", "--data", &play, "--out", &play, "--steps", "2",
    ]);
    assert!(
        err.contains("--out") && err.contains("which this run reads"),
        "{err}"
    );
    let err = fails(&[
        "train",
        "tdc",
        "--data",
        &play,
        "--out",
        &format!("{play}/runs"),
    ]);
    assert!(err.contains("is inside a --data folder"), "{err}");
    // A run into the folder of another kind's run is told what that folder holds.
    let run = t("run");
    let out = belt(&[
        "train", "tdc", "--data", &play, "--out", &run, "--steps", "2",
    ]);
    common::succeeded(&out);
    let err = fails(&[
        "train",
        "action-model",
        "--data",
        &play,
        "--out",
        &run,
        "--steps",
        "2",
    ]);
    assert!(
        err.contains("is not an action model folder")
            && err.contains("so it holds a TDC")
            && err.contains("an --out that no other kind of training run uses"),
        "{err}"
    );
}
