//! Helpers shared by the training tests.

use std::path::{Path, PathBuf};

use belt_learn::train::{CHECKPOINTS_DIR, LOSSES_CSV};

/// Leaves `out_dir`, a finished training run, as a SIGKILL during its last checkpoint save
/// would: that checkpoint is a torn `step-NNNNNNNNN.tmp` folder (its files half written:
/// `weights_file` missing), the losses row of its step is already written, and the trained
/// model folder `model_dir` was never written. Returns the torn folder.
pub fn kill_during_last_save(out_dir: &Path, weights_file: &str, model_dir: &Path) -> PathBuf {
    let ck = out_dir.join(CHECKPOINTS_DIR);
    let mut steps: Vec<PathBuf> = std::fs::read_dir(&ck)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_str()
                .unwrap()
                .starts_with("step-")
        })
        .collect();
    steps.sort();
    let last = steps.pop().expect("a finished run has checkpoints");
    assert!(!steps.is_empty(), "an earlier checkpoint to resume from");
    let mut torn = last.clone().into_os_string();
    torn.push(".tmp");
    let torn = PathBuf::from(torn);
    std::fs::rename(&last, &torn).unwrap();
    std::fs::remove_file(torn.join(weights_file)).unwrap();
    std::fs::remove_dir_all(model_dir).unwrap();
    torn
}

/// The losses file's rows without their last column (wall-clock seconds).
pub fn losses_without_wall(out_dir: &Path) -> Vec<String> {
    std::fs::read_to_string(out_dir.join(LOSSES_CSV))
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').map(|x| x.0.to_string()).unwrap())
        .collect()
}
