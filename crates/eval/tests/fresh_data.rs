//! The model checks' fresh data (`fresh_check_data`): play, then D_π rollouts of the committed
//! policy, with progress for each. A second call into the same folder with the same settings
//! makes nothing and uses them, one after an interruption keeps the finished stage, and one
//! with other settings, or into finished data without its record, is refused.

use std::path::PathBuf;

use belt_eval::EvalError;
use belt_eval::layout::load_policy;
use belt_eval::model_checks::{FRESH_FILE, FreshData, FreshFolders, FreshStage, fresh_check_data};

fn models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// The bytes of the play and the rollouts in `made`.
fn data_bytes(made: &FreshFolders) -> (Vec<u8>, Vec<u8>) {
    let read = |p: PathBuf| std::fs::read(p).unwrap();
    (
        read(made.play.join("play.parquet")),
        read(made.rollouts.join("rollouts.parquet")),
    )
}

#[test]
fn fresh_data_reports_progress_and_is_reused_only_with_the_same_settings() {
    let policy = load_policy(&models_dir().join("policy-gcbc")).unwrap();
    let work = tempfile::tempdir().unwrap();
    let fresh = FreshData {
        play_minutes: 0.2,
        rollouts: 6,
        seed: 5,
    };
    let mut reports = Vec::new();
    let made = fresh_check_data(&policy, &fresh, work.path(), |stage, done, total| {
        reports.push((stage, done, total))
    })
    .unwrap();
    assert!(!made.reused);
    assert_eq!(made.play, work.path().join("play"));
    assert_eq!(made.rollouts, work.path().join("rollouts"));
    // Play first, then the rollouts, each counting up to its total.
    let split = reports
        .iter()
        .position(|r| r.0 == FreshStage::Rollouts)
        .expect("rollout progress");
    assert!(split > 0, "{reports:?}");
    let (play, rollouts) = reports.split_at(split);
    assert!(play.iter().all(|r| r.0 == FreshStage::Play), "{reports:?}");
    assert!(rollouts.iter().all(|r| r.0 == FreshStage::Rollouts));
    assert_eq!(play.last().map(|r| (r.1, r.2)), Some((360, 360)));
    assert_eq!(rollouts.last().map(|r| (r.1, r.2)), Some((6, 6)));
    assert!(work.path().join(FRESH_FILE).is_file());

    // The same settings again: nothing is made, the data is left as it was.
    let bytes = data_bytes(&made);
    let mut calls = 0;
    let again = fresh_check_data(&policy, &fresh, work.path(), |_, _, _| calls += 1).unwrap();
    assert!(again.reused);
    assert_eq!(calls, 0);
    assert_eq!(data_bytes(&again), bytes);

    // A call stopped after the play (its record not complete, no rollouts): the next call keeps
    // the play and makes the same rollouts again.
    let record_path = work.path().join(FRESH_FILE);
    let record = std::fs::read_to_string(&record_path).unwrap();
    assert!(record.contains("\"complete\": true"), "{record}");
    std::fs::write(
        &record_path,
        record.replace("\"complete\": true", "\"complete\": false"),
    )
    .unwrap();
    std::fs::remove_dir_all(&made.rollouts).unwrap();
    let mut stages = Vec::new();
    let resumed = fresh_check_data(&policy, &fresh, work.path(), |stage, _, _| {
        stages.push(stage)
    })
    .unwrap();
    assert!(!resumed.reused);
    assert!(!stages.is_empty() && stages.iter().all(|s| *s == FreshStage::Rollouts));
    assert_eq!(data_bytes(&resumed), bytes);
    assert_eq!(std::fs::read_to_string(&record_path).unwrap(), record);

    // Other settings: refused, naming the field, and the data is still there.
    let more = FreshData {
        rollouts: 7,
        ..fresh.clone()
    };
    let err = fresh_check_data(&policy, &more, work.path(), |_, _, _| {}).unwrap_err();
    assert!(matches!(err, EvalError::OtherRun { .. }), "{err}");
    assert!(
        err.to_string().contains("fresh.rollouts: 6 there, 7 now"),
        "{err}"
    );
    assert_eq!(data_bytes(&made), bytes);

    // Finished data without its record is not taken for fresh data of these settings.
    std::fs::remove_file(&record_path).unwrap();
    let err = fresh_check_data(&policy, &fresh, work.path(), |_, _, _| {}).unwrap_err();
    assert!(matches!(err, EvalError::OutputExists { .. }), "{err}");
    assert!(!record_path.exists());
}
