//! The model checks' fresh data (`fresh_check_data`): play, then D_π rollouts of the committed
//! policy, with progress for each. A second call into the same folder with the same settings
//! makes nothing and uses them, one after an interruption keeps the finished stage, and one
//! with other settings, or into finished data without its record, is refused.

use std::path::PathBuf;

use belt_eval::EvalError;
use belt_eval::layout::load_policy;
use belt_eval::model_checks::{
    FRESH_FILE, FRESH_LOCK, FreshData, FreshFolders, FreshStage, fresh_check_data,
};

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

#[test]
fn fresh_data_is_made_again_where_it_is_missing_and_never_taken_from_another_job() {
    let policy = load_policy(&models_dir().join("policy-gcbc")).unwrap();
    let fresh = FreshData {
        play_minutes: 0.2,
        rollouts: 4,
        seed: 6,
    };
    let work = tempfile::tempdir().unwrap();
    let made = fresh_check_data(&policy, &fresh, work.path(), |_, _, _| {}).unwrap();
    let bytes = data_bytes(&made);

    // A complete record whose rollouts are gone: they are made again, the same bytes.
    std::fs::remove_dir_all(&made.rollouts).unwrap();
    let again = fresh_check_data(&policy, &fresh, work.path(), |_, _, _| {}).unwrap();
    assert!(!again.reused);
    assert_eq!(data_bytes(&again), bytes);

    // An incomplete record whose play holds saved work it cannot resume (another build's): the
    // play is made again from the start, the same bytes.
    let record_path = work.path().join(FRESH_FILE);
    let record = std::fs::read_to_string(&record_path).unwrap();
    std::fs::write(
        &record_path,
        record.replace("\"complete\": true", "\"complete\": false"),
    )
    .unwrap();
    std::fs::remove_dir_all(&made.play).unwrap();
    let stale = made.play.join("partial");
    std::fs::create_dir_all(&stale).unwrap();
    std::fs::write(stale.join("job.json"), "{\"kind\": \"another build\"}").unwrap();
    let again = fresh_check_data(&policy, &fresh, work.path(), |_, _, _| {}).unwrap();
    assert_eq!(data_bytes(&again), bytes);
    assert_eq!(std::fs::read_to_string(&record_path).unwrap(), record);

    // A check's lock goes with it. Another check holding the folder's lock: refused, naming
    // its process and the folder.
    let lock_path = work.path().join(FRESH_LOCK);
    #[cfg(unix)]
    assert!(!lock_path.exists(), "the lock goes with the check");
    let lock = std::fs::File::create(&lock_path).unwrap();
    std::fs::write(&lock_path, "4242").unwrap();
    lock.try_lock().unwrap();
    let err = fresh_check_data(&policy, &fresh, work.path(), |_, _, _| {}).unwrap_err();
    assert!(
        err.to_string()
            .contains("another check (process 4242) is making or reading the fresh data in"),
        "{err}"
    );
    drop(lock);

    // A record that is not one: refused, saying what to remove.
    std::fs::write(&record_path, "{\"complete\": 1}").unwrap();
    let err = fresh_check_data(&policy, &fresh, work.path(), |_, _, _| {}).unwrap_err();
    assert!(matches!(err, EvalError::Format { .. }), "{err}");
    assert!(err.to_string().contains("to make the data afresh"), "{err}");

    // Another job's unfinished play and no record: refused, and left as it was.
    let other = tempfile::tempdir().unwrap();
    let partial = other.path().join("play").join("partial");
    std::fs::create_dir_all(&partial).unwrap();
    std::fs::write(partial.join("job.json"), "{}").unwrap();
    let err = fresh_check_data(&policy, &fresh, other.path(), |_, _, _| {}).unwrap_err();
    assert!(matches!(err, EvalError::OutputExists { .. }), "{err}");
    assert!(!other.path().join(FRESH_FILE).exists());
    assert_eq!(
        std::fs::read_to_string(partial.join("job.json")).unwrap(),
        "{}"
    );
}
