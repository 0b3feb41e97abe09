//! The loaders every command uses refuse a policy or an action model trained for other action
//! bounds than this playground's (another control rate or action scale), naming both, and load
//! the committed ones.

use std::path::{Path, PathBuf};

use belt_eval::layout::{action_bounds, load_action_model, load_policy};
use belt_learn::LearnError;

fn models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// Copies the checkpoint folder `name` of models/ to `to`, with its upper action bounds in
/// `config` (the JSON file of the checkpoint) tripled.
fn copy_tripled(name: &str, config: &str, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(models_dir().join(name)).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, to.join(path.file_name().unwrap())).unwrap();
    }
    let path = to.join(config);
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for h in json["action_high"].as_array_mut().unwrap() {
        *h = (h.as_f64().unwrap() * 3.0).into();
    }
    std::fs::write(&path, serde_json::to_string(&json).unwrap()).unwrap();
}

fn assert_refused(err: LearnError, dir: &Path) {
    let (_, high) = action_bounds();
    match &err {
        LearnError::ActionBoundsMismatch {
            path,
            expected_high,
            actual_high,
            ..
        } => {
            assert_eq!(path, dir);
            assert_eq!(expected_high, &high);
            for (a, e) in actual_high.iter().zip(&high) {
                assert!(
                    (a - 3.0 * e).abs() < 1e-6,
                    "{actual_high:?} against {high:?}"
                );
            }
        }
        other => panic!("expected ActionBoundsMismatch, got {other}"),
    }
    let text = err.to_string();
    assert!(text.contains("retrain"), "{text}");
}

#[test]
fn checkpoints_for_other_action_bounds_are_refused() {
    load_policy(&models_dir().join("policy-gcbc")).expect("the shipped GCBC loads");
    load_action_model(&models_dir().join("action-model")).expect("the shipped action model loads");

    let tmp = tempfile::tempdir().unwrap();
    let policy = tmp.path().join("policy");
    copy_tripled("policy-gcbc", "policy.json", &policy);
    assert_refused(load_policy(&policy).unwrap_err(), &policy);

    let action = tmp.path().join("action-model");
    copy_tripled("action-model", "action_model.json", &action);
    assert_refused(load_action_model(&action).unwrap_err(), &action);
}
