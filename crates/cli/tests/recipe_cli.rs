//! scripts/make-models.sh, the recipe of every shipped model, at toy scale (`SMALL=1`) into
//! folders of its own: every step runs, the models it installs plan and execute, and a rerun
//! leaves their bytes as they were.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use common::{belt, root};

/// Every file under `dir`, by path relative to it, with its bytes.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn the_model_recipe_runs_at_toy_scale_into_folders_of_its_own() {
    let tmp = tempfile::tempdir().unwrap();
    let (work, models) = (tmp.path().join("work"), tmp.path().join("models"));
    let recipe = || {
        let out = Command::new("bash")
            .arg(root().join("scripts/make-models.sh"))
            .env("SMALL", "1")
            .env("WORK", &work)
            .env("MODELS", &models)
            .env("BELT", env!("CARGO_BIN_EXE_belt"))
            .output()
            .expect("run bash");
        assert!(
            out.status.success(),
            "make-models.sh failed:\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        files(&models)
    };
    let committed = files(&root().join("models"));
    let first = recipe();
    for model in [
        "policy/policy.json",
        "policy-gcbc/policy.json",
        "tdc/tdc.json",
        "task-model/task_model.json",
        "action-model/action_model.json",
        "goals.json",
    ] {
        assert!(first.contains_key(model), "no {model} in {first:?}");
    }
    // The Play-LMP's decoder started from this recipe's GCBC, not the committed one.
    let lmp: serde_json::Value = serde_json::from_slice(&first["policy/policy.json"]).unwrap();
    let init = lmp["train"]["init_decoder"].as_str().unwrap();
    assert_eq!(Path::new(init), models.join("policy-gcbc"), "{lmp}");
    // The installed models plan together and the plan executes.
    let m = |name: &str| models.join(name).display().to_string();
    let plan = tmp.path().join("plan.json");
    let out = belt(&[
        "plan",
        "--chain",
        "open_drawer",
        "--model",
        "task",
        "--samples",
        "30",
        "--policy",
        &m("policy-gcbc"),
        "--tdc",
        &m("tdc"),
        "--task-model",
        &m("task-model"),
        "--goals",
        &m("goals.json"),
        "--out",
        plan.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = belt(&["execute", plan.to_str().unwrap(), "--replays", "1"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A rerun finds every step done and installs the same bytes.
    let second = recipe();
    let changed: Vec<_> = first
        .keys()
        .chain(second.keys())
        .filter(|k| first.get(*k) != second.get(*k))
        .collect();
    assert!(changed.is_empty(), "a rerun changed {changed:?}");
    // The committed models were not touched: the recipe installed into its own folder.
    assert!(
        files(&root().join("models")) == committed,
        "models/ changed"
    );
}
