//! `belt plan`, `belt execute`, `belt eval`, `belt report` on the committed models, and their
//! errors.

mod common;
use common::{belt_at_root as belt, last_json};
use std::process::Output;

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Copies the files of the flat folder `from` into `to` (made if missing).
fn copy_folder(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// A 3-sample simulator plan of `open_drawer` into `out`, with `extra` flags.
fn sim_plan(out: &std::path::Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "plan",
        "--chain",
        "open_drawer",
        "--model",
        "sim",
        "--samples",
        "3",
    ];
    args.extend_from_slice(extra);
    args.extend(["--out", out.to_str().unwrap()]);
    belt(&args)
}

#[test]
fn a_task_model_plan_is_written_executed_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let plan = tmp.path().join("plan.json");
    let p = plan.to_str().unwrap();
    let out = belt(&[
        "plan",
        "--chain",
        "open_drawer,close_drawer",
        "--start",
        "1",
        "--model",
        "task",
        "--samples",
        "50",
        "--seed",
        "0",
        "--out",
        p,
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v = last_json(&out);
    assert_eq!(v["nodes"], 51);
    assert_eq!(v["chain"], "open_drawer,close_drawer");
    // The cutoff rule's flags are noted as unused only by selectors that do not use them:
    // the oracle selector is the cutoff rule over the environment's own distance. A model
    // named that the plan does not read is noted too (the TDC only the tdc selector reads).
    for (selector, unused, tdc_read) in [
        ("oracle", false, false),
        ("tdc", false, true),
        ("l2", true, false),
    ] {
        let other = tmp.path().join(format!("plan-{selector}.json"));
        let out = belt(&[
            "plan",
            "--chain",
            "open_drawer",
            "--model",
            "task",
            "--samples",
            "10",
            "--selector",
            selector,
            "--d-cutoff",
            "32",
            "--progress-first",
            "--goal-draws",
            "3",
            "--tdc",
            "models/tdc",
            "--action-model",
            "models/action-model",
            "--out",
            other.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{selector}: {}", stderr(&out));
        let err = stderr(&out);
        assert_eq!(err.contains("does not use it"), unused, "{selector}: {err}");
        assert_eq!(
            err.contains("note: --tdc models/tdc is not read: no planner of this run selects"),
            !tdc_read,
            "{selector}: {err}"
        );
        assert!(
            err.contains("note: --action-model models/action-model is not read"),
            "{selector}: {err}"
        );
        assert!(!err.contains("--goals"), "{selector}: {err}");
        assert_eq!(
            err.contains("--progress-first orders"),
            unused,
            "{selector}: {err}"
        );
        assert_eq!(
            err.contains("--goal-draws draws goals again"),
            unused,
            "{selector}: {err}"
        );
    }
    // `belt eval` says the same of methods named with them.
    let results = tmp.path().join("notes.jsonl");
    let out = belt(&[
        "eval",
        "--methods",
        "belt-task:uniform+progress+draws3,belt-task:tdc64+progress",
        "--chains",
        "1",
        "--replays",
        "1",
        "--samples",
        "10",
        "--out",
        results.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert_eq!(err.matches("changes nothing").count(), 2, "{err}");
    assert!(
        err.contains("+progress orders") && err.contains("+draws3 draws goals again"),
        "{err}"
    );
    let trace = tmp.path().join("trace.json");
    let out = belt(&[
        "execute",
        p,
        "--replays",
        "2",
        "--seed",
        "3",
        "--json",
        "--goals",
        "models/goals.json",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(
            "note: --goals models/goals.json is not read: `belt execute` reads only the plan"
        ),
        "{}",
        stderr(&out)
    );
    let v = last_json(&out);
    assert_eq!(v["replays"], 2);
    assert_eq!(v["verdicts"].as_array().unwrap().len(), 2);
    // The trace holds the plan's predicted states and each execution from the start on, one
    // state per control step, with its verdict as printed.
    let plan_v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
    assert_eq!(t["planned"], plan_v["states"]);
    assert_eq!(t["state_names"].as_array().unwrap().len(), 23);
    let steps: u64 = plan_v["edges"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["steps"].as_u64().unwrap())
        .sum();
    assert!(
        steps > 0,
        "the plan has edges to trace: {}",
        plan_v["edges"]
    );
    let ends = t["edge_ends"].as_array().unwrap();
    assert_eq!(ends.last().and_then(|e| e.as_u64()), Some(steps));
    let execs = t["executions"].as_array().unwrap();
    assert_eq!(execs.len(), 2);
    for (k, e) in execs.iter().enumerate() {
        assert_eq!(e["success"], v["verdicts"][k]);
        assert_eq!(e["tasks_done"], v["tasks_done"][k]);
        // (The same start to within rounding: a reset settles the scene from wherever the
        // simulator was.)
        let start = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let (a, b) = (start(&e["states"][0]), start(&plan_v["states"][0]));
        assert_eq!(a.len(), b.len());
        assert!(
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9),
            "{a:?} vs {b:?}"
        );
        assert_eq!(e["states"].as_array().unwrap().len() as u64, steps + 1);
    }
    // The plan names its policy, and is executed with it: another policy is refused, and so
    // is a trace that would overwrite the plan.
    assert_eq!(plan_v["policy_dir"], "models/policy-gcbc");
    assert_eq!(plan_v["policy"].as_str().map(str::len), Some(16));
    // It names its other models too, and replanning with other ones says which.
    for m in ["tdc", "goals", "propagator"] {
        assert_eq!(plan_v["models"][m].as_str().map(str::len), Some(16), "{m}");
    }
    let mut goals: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(common::root().join("models/goals.json")).unwrap(),
    )
    .unwrap();
    goals["goals"][0][0] = 0.5.into();
    let other_goals = tmp.path().join("goals.json");
    std::fs::write(&other_goals, goals.to_string()).unwrap();
    let replan = |extra: &[&str]| {
        let mut args = vec!["execute", p, "--replays", "1", "--replan", "1"];
        args.extend_from_slice(extra);
        let out = belt(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        stderr(&out)
    };
    let err = replan(&["--goals", other_goals.to_str().unwrap()]);
    assert!(
        err.contains("note: replanning with other models than") && err.contains("goal samples: "),
        "{err}"
    );
    assert!(!replan(&[]).contains("note: replanning"));
    let out = belt(&["execute", p, "--policy", "models/policy"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("was planned with the policy of weights hash"),
        "{}",
        stderr(&out)
    );
    let plan_text = std::fs::read_to_string(&plan).unwrap();
    let same = tmp.path().join(".").join("plan.json");
    let out = belt(&["execute", p, "--trace", same.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("is the plan being executed"));
    let linked = tmp.path().join("linked.json");
    std::fs::hard_link(&plan, &linked).unwrap();
    let out = belt(&["execute", p, "--trace", linked.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("is the plan being executed"));
    assert_eq!(std::fs::read_to_string(&plan).unwrap(), plan_text);
    // A policy folder that now holds other weights than the plan was made with is refused,
    // naming the folder the plan recorded.
    let mine = tmp.path().join("my-policy");
    copy_folder(&common::root().join("models/policy-gcbc"), &mine);
    let mine_plan = tmp.path().join("mine.json");
    let out = sim_plan(&mine_plan, &["--policy", mine.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    copy_folder(&common::root().join("models/policy"), &mine);
    let out = belt(&["execute", mine_plan.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("now holds weights hash"),
        "{}",
        stderr(&out)
    );
    // A Play-LMP plan (a latent per task) executes with the Play-LMP without --policy.
    let lmp = tmp.path().join("lmp.json");
    let out = sim_plan(&lmp, &["--policy", "models/policy"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = belt(&["execute", lmp.to_str().unwrap(), "--replays", "1", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(last_json(&out)["replays"], 1);
    // The GCBC plan as written before plans named their policy: its latents (none) say it is
    // not the Play-LMP's, and it runs with the default GCBC (with a note).
    assert!(!plan_v["edges"].as_array().unwrap().is_empty());
    let mut old = plan_v.clone();
    let fields = old.as_object_mut().unwrap();
    fields.remove("policy").unwrap();
    fields.remove("policy_dir").unwrap();
    let legacy = tmp.path().join("legacy.json");
    std::fs::write(&legacy, old.to_string()).unwrap();
    let l = legacy.to_str().unwrap();
    let out = belt(&["execute", l, "--replays", "1", "--policy", "models/policy"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("names no policy") && stderr(&out).contains("a GCBC"),
        "{}",
        stderr(&out)
    );
    let out = belt(&["execute", l, "--replays", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("note:"), "{}", stderr(&out));
    // A plan file that parses but does not hold together is refused before anything runs,
    // naming what is wrong (an empty chain once counted as an executed success).
    let edited = tmp.path().join("edited.json");
    let refused = |edit: &dyn Fn(&mut serde_json::Value), why: &str| {
        let mut v = plan_v.clone();
        edit(&mut v);
        std::fs::write(&edited, v.to_string()).unwrap();
        let out = belt(&["execute", edited.to_str().unwrap(), "--replays", "1"]);
        assert_eq!(out.status.code(), Some(1), "{why}");
        let err = stderr(&out);
        assert!(
            err.contains("is not a plan `belt execute` can run") && err.contains(why),
            "{err}"
        );
    };
    refused(
        &|v| v["problem"]["tasks"] = serde_json::json!([]),
        "no tasks",
    );
    refused(
        &|v| v["problem"]["pose"]["ee_pos"][0] = serde_json::json!(1e9),
        "its start pose is invalid: start pose ee_pos.x = 1000000000 is outside",
    );
    let out = belt(&["execute", p, "--replays", "1", "--hold", "1000000"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("an edge runs at most"),
        "{}",
        stderr(&out)
    );
    refused(
        &|v| v["problem"]["tasks"] = serde_json::json!(["open_drawer", "open_drawer"]),
        "cannot run from its start",
    );
    refused(
        &|v| v["edges"][0]["steps"] = 0.into(),
        "edge 0 runs 0 steps",
    );
    refused(
        &|v| v["edges"][0]["steps"] = 1_000_000_000.into(),
        "an edge runs 1 to",
    );
    refused(
        &|v| v["settings"]["planner"]["durations"] = serde_json::json!([0]),
        "planner settings are invalid",
    );
    refused(
        &|v| {
            v["solved"] = true.into();
            v["edges"] = serde_json::json!([]);
            v["states"] = serde_json::json!([v["states"][0].clone()]);
        },
        "marked solved but has no edges",
    );
    refused(
        &|v| v["states"] = serde_json::json!([v["states"][0].clone()]),
        "predicted states for",
    );
    refused(
        &|v| v["states"][1] = serde_json::json!([0.0, 1.0, 2.0]),
        "predicted state 1 has 3 entries",
    );
    refused(
        &|v| v["edges"][0]["task"]["goal"][2] = 1e30.into(),
        "edge 0's goal entry 2",
    );
    // A latent plan the policy it names does not take is named by its edge.
    let mut v = plan_v.clone();
    v["edges"][0]["z"] = serde_json::json!(vec![0.0; 16]);
    std::fs::write(&edited, v.to_string()).unwrap();
    let out = belt(&["execute", edited.to_str().unwrap(), "--replays", "1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("edge 0 carries a 16-entry latent plan"),
        "{}",
        stderr(&out)
    );

    let res = tmp.path().join("r.jsonl");
    let r = res.to_str().unwrap();
    let out = belt(&[
        "eval",
        "--methods",
        "belt-task:l2,chain-lmp",
        "--chains",
        "2",
        "--samples",
        "20",
        "--replays",
        "1",
        "--seed",
        "2",
        "--out",
        r,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(std::fs::read_to_string(&res).unwrap().lines().count(), 4);
    let rep = tmp.path().join("rep");
    let out = belt(&["report", r, "--out", rep.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(last_json(&out)["table1"].as_array().unwrap().len(), 2);
    assert!(rep.join("report.md").is_file() && rep.join("bias.svg").is_file());
    assert!(rep.join("bias.png").is_file());
}

#[test]
fn bad_planning_input_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let junk = tmp.path().join("junk.json");
    std::fs::write(&junk, "{\"not\": \"a plan\"}").unwrap();
    let r = tmp.path().join("r.jsonl");
    let r = r.to_str().unwrap();
    let none = tmp.path().join("none");
    let none = none.to_str().unwrap();
    // A task model of another GCBC's rollouts (its record of that policy changed on a copy).
    let other_tm = tmp.path().join("other-task-model");
    copy_folder(&common::root().join("models/task-model"), &other_tm);
    let cfg_path = other_tm.join("task_model.json");
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    cfg["policy_weights_hash"] = "0123456789abcdef".into();
    std::fs::write(&cfg_path, serde_json::to_string(&cfg).unwrap()).unwrap();
    let other_tm = other_tm.to_str().unwrap();
    // Copies of model files for outputs given one of the run's inputs by mistake (a plan
    // over the goal samples, a trace inside a policy's folder): refused before anything is
    // written, so the copies stay as they were.
    let goals = tmp.path().join("goals.json");
    std::fs::copy(common::root().join("models/goals.json"), &goals).unwrap();
    let goals = goals.to_str().unwrap();
    let policy = tmp.path().join("policy-gcbc");
    copy_folder(&common::root().join("models/policy-gcbc"), &policy);
    let policy_json = policy.join("policy.json");
    let policy_text = std::fs::read_to_string(&policy_json).unwrap();
    let below = policy.join("new/plan.json");
    let below = below.to_str().unwrap().to_string();
    let (policy, policy_json) = (policy.to_str().unwrap(), policy_json.to_str().unwrap());
    let cases: [(&[&str], &str); 26] = [
        (
            &[
                "plan",
                "--chain",
                "open_drawer",
                "--policy",
                policy,
                "--out",
                &below,
            ],
            "is inside the policy folder",
        ),
        (
            &[
                "plan",
                "--chain",
                "open_drawer",
                "--goals",
                goals,
                "--out",
                goals,
            ],
            "is the goal samples",
        ),
        (
            &[
                "plan",
                "--chain",
                "open_drawer",
                "--policy",
                policy,
                "--out",
                policy_json,
            ],
            "is inside the policy folder",
        ),
        (
            &[
                "policy",
                "trace",
                "--model",
                policy,
                "--tasks",
                "open_drawer",
                "--out",
                policy_json,
            ],
            "is inside the traced policy's folder",
        ),
        (
            &["goals", "--data", policy, "--out", policy_json],
            "is inside the D_π folder",
        ),
        (
            &["goals", "--count", "100000000", "--out", r],
            "--count 100000000 is out of range; give 1 to 1000000",
        ),
        (
            &["plan", "--chain", "open_drawer", "--d-cutoff", "-1"],
            "--d-cutoff -1 is invalid; give a positive finite number",
        ),
        (
            &["plan", "--chain", "open_drawer", "--samples", "0"],
            "--samples 0 plans nothing; give at least 1",
        ),
        (
            &["plan", "--chain", "open_drawer", "--model", "quantum"],
            "sim, task or action",
        ),
        (&["plan", "--chain", "close_drawer,sweep_object"], "admits"),
        (
            &["plan", "--chain", "open_drawer", "--start", "drawer=open"],
            "no start matching drawer=open,seed=0 admits the chain open_drawer; the reset \
             states that do: drawer closed",
        ),
        (
            &["eval", "--methods", "belt-gpu", "--out", r],
            "belt-sim|belt-task",
        ),
        (&["eval", "--shard", "2/2", "--out", r], "0 <= k < n"),
        (
            &["eval", "--chains", "2", "--shard", "5/10", "--out", r],
            "--shard 5/10: shard k of n takes the chains at positions k, k + n, …, so this one \
             takes none of the 2 chains; give k below 2",
        ),
        (
            &["eval", "--methods", "belt-task,", "--out", r],
            "--methods \"belt-task,\" has an empty entry",
        ),
        (
            &["eval", "--durations", "0", "--out", r],
            "edge duration 0 is not allowed",
        ),
        (
            &["eval", "--chains", "0", "--out", r],
            "--chains 0 runs nothing",
        ),
        (&["execute", junk.to_str().unwrap()], "not a plan"),
        // `belt train --out X` keeps the model in X/<kind>: the error names that folder.
        (
            &["plan", "--chain", "open_drawer", "--tdc", "models"],
            "models/tdc has: give that folder",
        ),
        (
            &[
                "plan",
                "--chain",
                "open_drawer",
                "--model",
                "task",
                "--task-model",
                none,
            ],
            "does not exist; give one with --task-model",
        ),
        (
            &["eval", "--length", "7", "--out", r],
            "--length 7 is out of range; accepted: 1 to 6",
        ),
        (
            &["eval", "--methods", "belt-task,belt-task:tdc64", "--out", r],
            "names belt-task:tdc64 twice",
        ),
        // The committed task model models the GCBC, not the Play-LMP.
        (
            &[
                "plan",
                "--chain",
                "open_drawer",
                "--model",
                "task",
                "--policy",
                "models/policy",
            ],
            "0-entry latent plans, and the policy in models/policy has 16",
        ),
        (
            &[
                "plan",
                "--chain",
                "open_drawer",
                "--model",
                "task",
                "--task-model",
                other_tm,
            ],
            "models the policy with weights hash 0123456789abcdef (its D_π), and the policy \
             in models/policy-gcbc has",
        ),
        (
            &[
                "eval",
                "--methods",
                "cem-task",
                "--task-model",
                other_tm,
                "--out",
                r,
            ],
            "models the policy with weights hash 0123456789abcdef",
        ),
        (
            &[
                "plan",
                "--chain",
                "open_drawer",
                "--durations",
                "32,4000000",
            ],
            "edge duration 4000000 is too long",
        ),
    ];
    for (args, want) in cases {
        let out = belt(args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = stderr(&out);
        assert!(err.contains(want), "{args:?}: {err}");
    }
    assert!(
        !std::path::Path::new(r).exists(),
        "a refused eval left its results file"
    );
    // A --data that takes one folder refuses a list (clap's exit code 2).
    for cmd in [&["train", "task-model"][..], &["goals"]] {
        let out = belt(&[cmd, &["--data", "a,b", "--out", r]].concat());
        assert_eq!(out.status.code(), Some(2), "{cmd:?}");
        let err = stderr(&out);
        assert!(
            err.contains("this --data takes one folder, not a comma-separated list"),
            "{cmd:?}: {err}"
        );
    }
    // A start that does not parse is refused with the flag's usage (clap's exit code 2).
    let out = belt(&["plan", "--chain", "open_drawer", "--start", "drawer=ajar"]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.contains("--start <START>': invalid start \"drawer=ajar\": unknown drawer \"ajar\""),
        "{err}"
    );
    assert_eq!(
        std::fs::read(goals).unwrap(),
        std::fs::read(common::root().join("models/goals.json")).unwrap()
    );
    assert_eq!(std::fs::read_to_string(policy_json).unwrap(), policy_text);
    assert!(!std::path::Path::new(policy).join("new").exists());
    // Run away from the repository root (the test's working directory has no models/), the
    // default model paths are missing, and the error says where they are.
    let out = common::belt(&["plan", "--chain", "open_drawer"]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains("--policy models/policy-gcbc does not exist in")
            && err.contains("run from the repository root"),
        "{err}"
    );
    // A model the run does not use is not read: a simulator plan with a task model folder
    // that holds no task model runs.
    let plan = tmp.path().join("sim.json");
    let out = sim_plan(&plan, &["--task-model", "models/tdc"]);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn the_tdc_check_runs_on_fresh_data_without_a_data_folder() {
    let out = belt(&[
        "tdc",
        "check",
        "--model",
        "models/tdc",
        "--play-minutes",
        "2",
        "--rollouts",
        "60",
        "--pairs",
        "500",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v = last_json(&out);
    assert_eq!(v["pairs"], 500);
    let acc = v["accuracy"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&acc), "{acc}");
    assert!(v["within_one_bin"].as_f64().unwrap() >= acc);
}

#[test]
fn the_policy_check_reports_every_task_and_repeats_itself() {
    let args = [
        "policy",
        "check",
        "--model",
        "models/policy",
        "--trials",
        "1",
        "--seed",
        "4",
        "--replan-every",
        "8",
        "--json",
    ];
    let out = belt(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let v = last_json(&out);
    assert_eq!(v["arch"], "lmp");
    let tasks = v["tasks"].as_object().unwrap();
    assert_eq!(tasks.len(), 18);
    assert!(tasks.values().all(|t| t["trials"] == 1));
    let mean = v["mean"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&mean), "{mean}");
    // Successes within BELT's edge lengths: at most the task's success, never fewer with a
    // longer edge.
    for t in tasks.values() {
        let within: Vec<f64> = ["32", "64", "96"]
            .iter()
            .map(|k| t["success_within"][k].as_f64().unwrap())
            .collect();
        let success = t["success"].as_f64().unwrap();
        assert!(
            within.windows(2).all(|w| w[0] <= w[1]) && within[2] <= success,
            "{t}"
        );
        assert_eq!(t["mean_steps_to_success"].is_null(), success == 0.0, "{t}");
    }
    assert!(v["mean_within"]["96"].as_f64().unwrap() <= mean);
    // The same seed gives the same bytes.
    assert_eq!(belt(&args).stdout, out.stdout);
    let out = belt(&[
        "policy",
        "check",
        "--model",
        "models/policy",
        "--min-steps",
        "0",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("--min-steps"), "{}", stderr(&out));
}

#[test]
fn the_policy_trace_writes_every_step_and_names_a_bad_task() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("t/trace.json");
    let f = file.to_str().unwrap();
    let base = [
        "policy",
        "trace",
        "--model",
        "models/policy",
        "--trials",
        "2",
    ];
    let mut args = base.to_vec();
    args.extend(["--tasks", "push_blue,close_drawer", "--out", f, "--json"]);
    let out = belt(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let v = last_json(&out);
    let tasks = v["tasks"].as_object().unwrap();
    assert_eq!(tasks.len(), 2);
    assert!(tasks.values().all(|t| t["trials"] == 2));
    let trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(trace["state_names"].as_array().unwrap().len(), 23);
    assert_eq!(trace["action_names"].as_array().unwrap().len(), 5);
    let trials = trace["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 4);
    for t in trials {
        assert_eq!(
            t["states"].as_array().unwrap().len(),
            t["actions"].as_array().unwrap().len()
        );
    }

    let mut args = base.to_vec();
    args.extend(["--tasks", "push_purple", "--out", f]);
    let out = belt(&args);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains("push_purple") && err.contains("push_red") && err.contains("--tasks"),
        "{err}"
    );

    let mut args = base.to_vec();
    args.extend(["--tasks", " ", "--out", f]);
    let out = belt(&args);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("--tasks is empty"), "{err}");
}

#[test]
fn options_a_run_does_not_read_are_noted_or_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    // The oracle baselines plan nothing: the planner's and CEM's flags are noted.
    let out = belt(&[
        "eval",
        "--methods",
        "lmp,chain-lmp",
        "--chains",
        "1",
        "--replays",
        "1",
        "--samples",
        "7",
        "--durations",
        "16",
        "--cem-iterations",
        "9",
        "--goals",
        "models/goals.json",
        "--out",
        &t("oracles.jsonl"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    for flag in ["--samples", "--durations", "--goals"] {
        assert!(
            err.contains(&format!(
                "note: {flag} changes no result: lmp and chain-lmp"
            )),
            "{flag}: {err}"
        );
    }
    assert!(
        err.contains("note: --cem-iterations 9 changes no result: none of --methods"),
        "{err}"
    );
    // A frame interval without frames is refused by the parser, before any work.
    for args in [
        &["execute", "plan.json", "--every", "5"][..],
        &["skills", "run", "--chain", "open_drawer", "--every", "5"],
    ] {
        let out = belt(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            stderr(&out).contains("--frames"),
            "{args:?}: {}",
            stderr(&out)
        );
    }
    // A GCBC has no latent plan to redraw.
    let out = belt(&[
        "policy",
        "check",
        "--model",
        "models/policy-gcbc",
        "--trials",
        "1",
        "--replan-every",
        "5",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(
            "note: --replan-every 5 is not read: the policy in models/policy-gcbc is a GCBC"
        ),
        "{}",
        stderr(&out)
    );
    // A check on --data makes no fresh data: its flags are noted (the TDC check's --seed
    // draws its pairs, and is read).
    let play = t("play");
    common::succeeded(&belt(&[
        "play",
        "--minutes",
        "0.5",
        "--seed",
        "3",
        "--out",
        &play,
    ]));
    let out = belt(&[
        "tdc",
        "check",
        "--model",
        "models/tdc",
        "--data",
        &play,
        "--pairs",
        "50",
        "--seed",
        "3",
        "--rollouts",
        "5",
        "--work",
        &t("work"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    for flag in ["--rollouts", "--work"] {
        assert!(
            err.contains(&format!("note: {flag} is not read: it sets the fresh data")),
            "{flag}: {err}"
        );
    }
    assert!(!err.contains("note: --seed"), "{err}");
    assert!(!tmp.path().join("work").exists());
    // The task-model check draws nothing with --seed; the action-model check reads it.
    let rollouts = t("rollouts");
    common::succeeded(&belt(&[
        "rollouts",
        "--policy",
        "models/policy-gcbc",
        "--play",
        &play,
        "--count",
        "4",
        "--out",
        &rollouts,
    ]));
    let out = belt(&[
        "task-model",
        "check",
        "--model",
        "models/task-model",
        "--data",
        &rollouts,
        "--seed",
        "5",
        "--policy",
        "models/policy",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    for flag in ["--seed", "--policy"] {
        assert!(
            stderr(&out).contains(&format!("note: {flag} is not read: it sets the fresh data")),
            "{flag}: {}",
            stderr(&out)
        );
    }
    let out = belt(&[
        "action-model",
        "check",
        "--model",
        "models/action-model",
        "--data",
        &play,
        "--seed",
        "5",
        "--play-minutes",
        "3",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("note: --play-minutes is not read") && !err.contains("note: --seed"),
        "{err}"
    );
    // Training on with a cosine rate is told what it does to the schedule (and in plain
    // text: no colour codes where stderr is not a terminal).
    let config = t("tiny.toml");
    std::fs::write(
        &config,
        "arch = \"gcbc\"\nhidden = 16\nbatch = 4\nwindow_min = 8\nwindow_max = 16\nsteps = 2\n\
         lr_final = 1e-5\ncheckpoint_every = 1\neval_every = 1\n",
    )
    .unwrap();
    let train = |steps: &str| {
        belt(&[
            "train",
            "policy",
            "--data",
            &play,
            "--config",
            &config,
            "--out",
            &t("policy"),
            "--steps",
            steps,
        ])
    };
    let out = train("2");
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(!stderr(&out).contains("cosine"), "{}", stderr(&out));
    let out = train("4");
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("resuming a run of 2 steps at step 2 to train to 4: its cosine learning rate"),
        "{err}"
    );
    // Nothing to train: nothing to warn of.
    let out = train("1");
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(!stderr(&out).contains("cosine"), "{}", stderr(&out));
    assert!(!err.contains('\u{1b}'), "{err:?}");
}
