//! Checkpoint folders: `policy.safetensors` (weights + normalisation), `policy.json`
//! ([`CheckpointConfig`]) and, for training checkpoints, `optim.safetensors` (Adam moments).
//!
//! A folder is written under a `.tmp` name and renamed when complete, so a folder with the
//! final name is always whole; `policy.json` records an FNV-1a hash of the weights file, so
//! a truncated or altered weights file is caught on load.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use crate::data::{LayoutInfo, fnv1a64_hex, write_json_atomic};
use crate::error::{LearnError, Result, io_err};
use crate::model::ModelDims;
use crate::train::TrainConfig;

/// Weights file name inside a checkpoint folder.
pub const WEIGHTS_FILE: &str = "policy.safetensors";
/// Config file name inside a checkpoint folder.
pub const CONFIG_FILE: &str = "policy.json";
/// Optimiser-state file name inside a training checkpoint folder.
pub const OPTIM_FILE: &str = "optim.safetensors";
/// Version of the checkpoint format.
pub const CHECKPOINT_VERSION: u32 = 1;

/// Metrics stored with a checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMetrics {
    /// Mean training loss over the last evaluation interval.
    pub train_loss: Option<f32>,
    /// Last validation loss.
    pub val_loss: Option<f32>,
    /// Training wall time so far, seconds (summed over resumed runs).
    pub wall_s: f64,
    /// The per-step figures summed since the last evaluation, for a run resumed between two
    /// evaluations to report the same interval means as one that ran through (empty in a
    /// checkpoint at an evaluation step and in a finished model).
    #[serde(default, skip_serializing_if = "Interval::is_empty")]
    pub interval: Interval,
}

/// Running sums of a training loop's per-step figures (its loss, then what else it averages
/// per evaluation interval: the policy's NLL and KL, the TDC's accuracy) since its last
/// evaluation.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// One sum per figure, in the training loop's order (written as each `f64`'s bits: a
    /// decimal in JSON need not read back to the same `f64`).
    #[serde(with = "f64_bits")]
    pub sums: Vec<f64>,
    /// Training steps summed.
    pub steps: usize,
}

/// `Vec<f64>` (de)serialised as the `u64` bits of each value, exactly.
mod f64_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|x| x.to_bits()))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<u64>::deserialize(d)?
            .into_iter()
            .map(f64::from_bits)
            .collect())
    }
}

impl Interval {
    /// No step summed yet.
    pub fn is_empty(&self) -> bool {
        self.steps == 0
    }

    /// Adds one step's figures.
    pub(crate) fn add(&mut self, figures: &[f64]) {
        self.sums.resize(figures.len(), 0.0);
        for (s, f) in self.sums.iter_mut().zip(figures) {
            *s += f;
        }
        self.steps += 1;
    }

    /// The mean of figure `i` over the steps summed (0 before any step).
    pub(crate) fn mean(&self, i: usize) -> f64 {
        self.sums.get(i).copied().unwrap_or(0.0) / self.steps.max(1) as f64
    }

    /// The interval a run resumed from the checkpoint in `dir` goes on with: its saved sums,
    /// which must hold `figures` sums when any step was summed.
    pub(crate) fn resumed(&self, figures: usize, dir: &Path) -> Result<Self> {
        if !self.is_empty() && self.sums.len() != figures {
            return Err(LearnError::CorruptCheckpoint {
                path: dir.to_path_buf(),
                reason: format!(
                    "its losses since the last evaluation hold {} figures where this kind of \
                     training keeps {figures}: it was written by another trainer or version; \
                     remove the checkpoint folder to resume from the one before",
                    self.sums.len()
                ),
            });
        }
        Ok(self.clone())
    }
}

/// Contents of `policy.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointConfig {
    /// Checkpoint format version.
    pub format_version: u32,
    /// Network sizes.
    pub dims: ModelDims,
    /// Lower action bounds (the MODL head works on `[-1, 1]`, rescaled to these).
    pub action_low: Vec<f32>,
    /// Upper action bounds.
    pub action_high: Vec<f32>,
    /// State layout the policy was trained on.
    pub layout: LayoutInfo,
    /// Hash of the training data file.
    pub data_hash: String,
    /// Environment version string of the training data.
    pub env_version: String,
    /// The training configuration.
    pub train: TrainConfig,
    /// Optimiser steps done.
    pub step: usize,
    /// Metrics at that step.
    pub metrics: CheckpointMetrics,
    /// FNV-1a hash (16 hex digits) of `policy.safetensors`.
    pub weights_hash: String,
    /// How the policy draws its actions (an inference setting: training writes the
    /// default, `belt policy configure` changes it; absent in older files, which read as
    /// the default).
    #[serde(default)]
    pub sampling: Sampling,
}

/// How a policy draws an action from its mixture of discretised logistics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sampling {
    /// Factor on every logistic's scale when an action is drawn: 1 samples the learned
    /// distribution (the default), 0 plays the drawn component's mean. The component is
    /// always drawn from the learned weights (the most probable one alone reaches few goals,
    /// docs/policy.md).
    pub noise_scale: f32,
}

impl Default for Sampling {
    fn default() -> Self {
        Self { noise_scale: 1.0 }
    }
}

impl Sampling {
    /// Checks the settings, naming what is wrong and what is accepted.
    pub fn validate(&self) -> Result<()> {
        if !(self.noise_scale.is_finite() && self.noise_scale >= 0.0) {
            return Err(LearnError::Config(format!(
                "sampling noise_scale must be a finite number at least 0 (1 samples the learned \
                 distribution, 0 plays each drawn component's mean), got {}",
                self.noise_scale
            )));
        }
        Ok(())
    }
}

/// Fails with [`LearnError::ActionBoundsMismatch`] unless the checkpoint in `dir`, which acts
/// in `[actual_low, actual_high]`, uses the environment's bounds `[low, high]` (to 1e-6).
pub fn check_action_bounds(
    dir: &Path,
    (actual_low, actual_high): (&[f32], &[f32]),
    (low, high): (&[f32], &[f32]),
) -> Result<()> {
    let same = |a: &[f32], b: &[f32]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6)
    };
    if same(actual_low, low) && same(actual_high, high) {
        return Ok(());
    }
    Err(LearnError::ActionBoundsMismatch {
        path: dir.to_path_buf(),
        expected_low: low.to_vec(),
        expected_high: high.to_vec(),
        actual_low: actual_low.to_vec(),
        actual_high: actual_high.to_vec(),
    })
}

/// Reads and parses `policy.json` of a checkpoint folder.
pub fn read_config(dir: &Path) -> Result<CheckpointConfig> {
    let path = dir.join(CONFIG_FILE);
    let text = crate::error::read_model_file(dir, CONFIG_FILE, "policy")?;
    serde_json::from_str(&text).map_err(|source| LearnError::Json { path, source })
}

/// Sets how the policy in `dir` draws its actions: rewrites its `policy.json` (atomically,
/// via a temporary file and a rename) with `sampling` and everything else as it was; the
/// weights are not touched. Returns the new configuration.
pub fn configure_sampling(dir: &Path, sampling: Sampling) -> Result<CheckpointConfig> {
    sampling.validate()?;
    let mut cfg = read_config(dir)?;
    cfg.sampling = sampling;
    write_json_atomic(&dir.join(CONFIG_FILE), &cfg)?;
    Ok(cfg)
}

/// The names of the entries in the folder `dir` other than `own`, sorted: what a job that
/// writes only `own` there would mix with or overwrite.
pub fn entries_besides(dir: &Path, own: &[&str]) -> std::io::Result<Vec<String>> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let name = entry?.file_name().to_string_lossy().into_owned();
        if !own.contains(&name.as_str()) {
            names.push(name);
        }
    }
    names.sort();
    Ok(names)
}

/// For a run starting afresh in `out_dir` (no checkpoints there to resume), before it writes
/// anything:
/// - refuses a folder holding what a training run does not write there (its `losses.csv`,
///   `checkpoints/` and the final model's folder `model`), e.g. a trained model, play data or
///   rollouts given as `--out`: the run would replace their `losses.csv` and mix its files
///   with theirs (names beginning with `.`, and the model folder's `.tmp` that a run killed
///   while writing it leaves, are not counted);
/// - refuses a final-model folder `out_dir/model` that already holds files (a finished run's
///   model whose checkpoints are gone, or a model copied there), which the run would
///   otherwise replace without a word.
pub fn refuse_fresh_start_over(out_dir: &Path, model: &str, what: &'static str) -> Result<()> {
    // The final model's folder as it is written, left by a run killed while writing it.
    let model_tmp = format!("{model}.tmp");
    let own = [
        crate::train::LOSSES_CSV,
        crate::train::CHECKPOINTS_DIR,
        model,
        &model_tmp,
    ];
    let mut foreign = entries_besides(out_dir, &own).map_err(io_err(out_dir))?;
    foreign.retain(|name| !name.starts_with('.'));
    let refuse = |reason: String| LearnError::OutFolder {
        dir: out_dir.to_path_buf(),
        reason,
    };
    if !foreign.is_empty() {
        let shown = foreign.len().min(4);
        let mut found = foreign[..shown].join(", ");
        if foreign.len() > shown {
            found.push_str(&format!(" and {} more", foreign.len() - shown));
        }
        return Err(refuse(format!(
            "it holds {found}, which training the {what} does not write (it writes {}, {}/ \
             and {model}/ there), and there are no checkpoints to resume: training there \
             would replace or mix with what it holds; give a new or empty folder",
            crate::train::LOSSES_CSV,
            crate::train::CHECKPOINTS_DIR,
        )));
    }
    let dir = out_dir.join(model);
    if dir.is_file() {
        return Err(refuse(format!(
            "{} is a file where the trained {what} would go; give another --out",
            dir.display()
        )));
    }
    let holds_files = std::fs::read_dir(&dir).is_ok_and(|mut e| e.next().is_some());
    if holds_files {
        return Err(LearnError::FinishedModel { dir, what });
    }
    Ok(())
}

/// Reads the weights of a checkpoint folder as raw bytes, checking them against the hash in
/// `cfg`.
pub(crate) fn read_weights_bytes(dir: &Path, cfg: &CheckpointConfig) -> Result<Vec<u8>> {
    read_hashed_bytes(&dir.join(WEIGHTS_FILE), &cfg.weights_hash, CONFIG_FILE)
}

/// Reads a weights file, checking its FNV-1a hash against `expected` (recorded in the
/// config file `config_name` next to it).
pub(crate) fn read_hashed_bytes(path: &Path, expected: &str, config_name: &str) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let hash = fnv1a64_hex(&bytes);
    if hash != expected {
        return Err(LearnError::CorruptCheckpoint {
            path: path.to_path_buf(),
            reason: format!(
                "file hash {hash} differs from {expected} recorded in {config_name} (truncated or modified)"
            ),
        });
    }
    Ok(bytes)
}

/// The [`RunSettings`] of a trainer's configuration `$c` (each has these fields).
macro_rules! run_settings {
    ($c:expr) => {
        $crate::checkpoint::RunSettings {
            steps: $c.steps,
            batch: $c.batch,
            lr: $c.lr,
            grad_clip: $c.grad_clip,
            val_fraction: $c.val_fraction,
            eval_every: $c.eval_every,
            checkpoint_every: $c.checkpoint_every,
        }
    };
}
pub(crate) use run_settings;

/// The settings every trainer's configuration has, checked alike by each.
pub(crate) struct RunSettings {
    pub(crate) steps: usize,
    pub(crate) batch: usize,
    pub(crate) lr: f64,
    pub(crate) grad_clip: f64,
    pub(crate) val_fraction: f64,
    pub(crate) eval_every: usize,
    pub(crate) checkpoint_every: usize,
}

impl RunSettings {
    /// The first setting out of range, said with what is accepted.
    pub(crate) fn check(&self) -> std::result::Result<(), String> {
        if self.steps == 0 {
            return Err("steps must be at least 1 (0 trains nothing)".into());
        }
        if self.batch == 0 {
            return Err("batch must be positive".into());
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(format!("lr must be positive, got {}", self.lr));
        }
        if !(self.grad_clip >= 0.0 && self.grad_clip.is_finite()) {
            return Err(format!(
                "grad_clip must be a gradient norm > 0, or 0 for no clipping, got {}",
                self.grad_clip
            ));
        }
        if !(0.0..1.0).contains(&self.val_fraction) {
            return Err(format!(
                "val_fraction must be in [0, 1), got {}",
                self.val_fraction
            ));
        }
        if self.eval_every == 0 || self.checkpoint_every == 0 {
            return Err("eval_every and checkpoint_every must be positive".into());
        }
        Ok(())
    }
}

/// How many training checkpoints a run keeps: the newest.
const KEEP_CHECKPOINTS: usize = 2;

/// The checkpoint side of a training loop, the same for every trainer: when it evaluates and
/// when it writes a training checkpoint (every `eval_every` / `checkpoint_every` steps, at
/// the last step, and a checkpoint when the loop is told to stop), which checkpoints stand
/// (the newest [`KEEP_CHECKPOINTS`]), and what the run's model is when it ends. Each
/// trainer gives the writing itself, as a closure over the folder to write.
#[derive(Debug)]
pub(crate) struct Checkpoints {
    root: PathBuf,
    steps: usize,
    eval_every: usize,
    checkpoint_every: usize,
    start_step: usize,
    last_good: Option<PathBuf>,
}

impl Checkpoints {
    /// The checkpoints under `root` of a run of `steps` steps that evaluates every
    /// `eval_every` and checkpoints every `checkpoint_every` (both positive, as the
    /// trainers' configurations check), starting at `start_step`: from the checkpoint
    /// `resumed` where it resumed.
    pub(crate) fn new(
        root: PathBuf,
        (steps, eval_every, checkpoint_every): (usize, usize, usize),
        start_step: usize,
        resumed: Option<PathBuf>,
    ) -> Self {
        Self {
            root,
            steps,
            eval_every,
            checkpoint_every,
            start_step,
            last_good: resumed,
        }
    }

    /// The newest whole checkpoint: the last one written, or the one resumed from.
    pub(crate) fn last_good(&self) -> Option<&Path> {
        self.last_good.as_deref()
    }

    /// Whether the loop evaluates after `step` steps.
    pub(crate) fn eval_due(&self, step: usize) -> bool {
        step % self.eval_every == 0 || step == self.steps
    }

    /// After `step` steps: writes that step's training checkpoint with `write` when one is
    /// due or the loop is to `stop`.
    pub(crate) fn after_step(
        &mut self,
        step: usize,
        stop: bool,
        write: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<()> {
        if step % self.checkpoint_every == 0 || step == self.steps || stop {
            self.write(step, write)?;
        }
        Ok(())
    }

    /// Whether a loop that ended after `step` steps stopped before its last.
    pub(crate) fn interrupted(&self, step: usize) -> bool {
        step < self.steps
    }

    /// The run's model when the loop has ended at `step`: the last checkpoint of a run that
    /// was interrupted, else `final_dir` as [`write_final_model`] leaves it. The loop's last
    /// step, or the step it stopped at, always has its checkpoint
    /// ([`Checkpoints::after_step`]), and a run with nothing left to train has the one it
    /// resumed from.
    pub(crate) fn model_dir(
        self,
        step: usize,
        final_dir: PathBuf,
        files: (&str, &str),
        write: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<PathBuf> {
        if self.interrupted(step) {
            return Ok(self.last_good.unwrap_or(final_dir));
        }
        write_final_model(final_dir, files, (step, self.start_step), write)
    }

    fn write(&mut self, step: usize, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        let dir = step_dir(&self.root, step);
        write(&dir)?;
        let all = list_checkpoints(&self.root)?;
        for (_, old) in all.iter().rev().skip(KEEP_CHECKPOINTS) {
            std::fs::remove_dir_all(old).map_err(io_err(old))?;
        }
        self.last_good = Some(dir);
        Ok(())
    }
}

/// Writes a run's final model into `dir` with `write`, unless the run trained nothing
/// (`step == start_step`: a finished run rerun) and `dir` already holds that step's whole
/// model, which then stands as written: its bytes, and the wall time it records, do not
/// change. `files` = (weights, config) file names. Returns `dir`.
pub(crate) fn write_final_model(
    dir: PathBuf,
    files: (&str, &str),
    (step, start_step): (usize, usize),
    write: impl FnOnce(&Path) -> Result<()>,
) -> Result<PathBuf> {
    if step != start_step || !final_model_at(&dir, files, step) {
        write(&dir)?;
    }
    Ok(dir)
}

/// Whether `dir` holds a whole final model of `step`: its config file (`files.1`) records
/// that step and its weights file (`files.0`) has the hash the config records.
fn final_model_at(dir: &Path, files: (&str, &str), step: usize) -> bool {
    let Some(cfg) = std::fs::read_to_string(dir.join(files.1))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    else {
        return false;
    };
    let recorded = cfg.get("step").and_then(serde_json::Value::as_u64);
    let hash = cfg.get("weights_hash").and_then(serde_json::Value::as_str);
    match (recorded, hash) {
        (Some(s), Some(hash)) if s == step as u64 => {
            read_hashed_bytes(&dir.join(files.0), hash, files.1).is_ok()
        }
        _ => false,
    }
}

/// Loads a safetensors file into candle tensors (CPU).
pub(crate) fn load_tensors(path: &Path) -> Result<HashMap<String, Tensor>> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    candle_core::safetensors::load_buffer(&bytes, &candle_core::Device::Cpu).map_err(|e| {
        LearnError::CorruptCheckpoint {
            path: path.to_path_buf(),
            reason: e.to_string(),
        }
    })
}

/// Writes a complete checkpoint folder `dir` atomically (via `dir.tmp` and a rename).
pub(crate) fn write_checkpoint(
    dir: &Path,
    cfg: &mut CheckpointConfig,
    weights: &HashMap<String, Tensor>,
    optim: Option<&HashMap<String, Tensor>>,
) -> Result<()> {
    write_checkpoint_files(
        dir,
        (WEIGHTS_FILE, CONFIG_FILE),
        cfg,
        |c, h| c.weights_hash = h,
        weights,
        optim,
    )
}

/// [`write_checkpoint`] for any serialisable config: `files` = (weights, config) file names,
/// `set_hash` stores the weights file's hash in the config before it is written.
pub(crate) fn write_checkpoint_files<C: Serialize>(
    dir: &Path,
    files: (&str, &str),
    cfg: &mut C,
    set_hash: impl FnOnce(&mut C, String),
    weights: &HashMap<String, Tensor>,
    optim: Option<&HashMap<String, Tensor>>,
) -> Result<()> {
    let tmp = tmp_name(dir);
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
    let wpath = tmp.join(files.0);
    candle_core::safetensors::save(weights, &wpath)?;
    let bytes = std::fs::read(&wpath).map_err(io_err(&wpath))?;
    set_hash(cfg, fnv1a64_hex(&bytes));
    if let Some(o) = optim {
        candle_core::safetensors::save(o, tmp.join(OPTIM_FILE))?;
    }
    write_json_atomic(&tmp.join(files.1), cfg)?;
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(io_err(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io_err(dir))?;
    Ok(())
}

fn tmp_name(dir: &Path) -> PathBuf {
    let mut s = dir.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Name of the training checkpoint folder for `step`.
pub(crate) fn step_dir(root: &Path, step: usize) -> PathBuf {
    root.join(format!("step-{step:09}"))
}

/// Complete training checkpoints under `root`, oldest first, with their steps.
pub(crate) fn list_checkpoints(root: &Path) -> Result<Vec<(usize, PathBuf)>> {
    if !root.is_dir() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for entry in std::fs::read_dir(root).map_err(io_err(root))? {
        let entry = entry.map_err(io_err(root))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(num) = name.strip_prefix("step-") else {
            continue;
        };
        if let Ok(step) = num.parse::<usize>() {
            out.push((step, entry.path()));
        }
    }
    out.sort();
    Ok(out)
}

/// What must match for a training run to resume from a checkpoint: layout, data, network sizes
/// and the resume-relevant training settings (serialised).
pub(crate) struct ResumeKey<'a> {
    pub(crate) layout_hash: &'a str,
    pub(crate) data_hash: &'a str,
    pub(crate) dims: String,
    pub(crate) train: String,
}

/// Refuse to resume when the checkpoint in `dir` (`old`) differs from the run asked for (`new`).
pub(crate) fn check_resume_key(
    dir: &Path,
    what: &str,
    old: &ResumeKey<'_>,
    new: &ResumeKey<'_>,
) -> Result<()> {
    let fields: [(&str, &str, &str); 4] = [
        ("layout hash", new.layout_hash, old.layout_hash),
        ("data hash", new.data_hash, old.data_hash),
        ("network dims", &new.dims, &old.dims),
        (what, &new.train, &old.train),
    ];
    for (field, expected, actual) in fields {
        if expected != actual {
            return Err(LearnError::ResumeMismatch {
                path: dir.to_path_buf(),
                field: field.to_string(),
                expected: expected.to_string(),
                actual: actual.to_string(),
            });
        }
    }
    Ok(())
}

/// The fields in which two JSON descriptions differ, `a` the stored one ("there") and `b`
/// this run's ("now"), as dotted paths into nested objects (`settings.seed: 1 there, 2 now`),
/// for an error message.
pub fn differing_fields(a: &serde_json::Value, b: &serde_json::Value) -> String {
    fn walk(
        prefix: &str,
        a: Option<&serde_json::Value>,
        b: Option<&serde_json::Value>,
        out: &mut Vec<String>,
    ) {
        if a == b {
            return;
        }
        if let (Some(serde_json::Value::Object(a)), Some(serde_json::Value::Object(b))) = (a, b) {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                walk(&path, a.get(k), b.get(k), out);
            }
            return;
        }
        let show = |v: Option<&serde_json::Value>| {
            v.map_or_else(|| "none".to_string(), serde_json::Value::to_string)
        };
        let name = if prefix.is_empty() { "the job" } else { prefix };
        out.push(format!("{name}: {} there, {} now", show(a), show(b)));
    }
    let mut out = Vec::new();
    walk("", Some(a), Some(b), &mut out);
    out.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The steps of the checkpoint folders under `root`.
    fn steps_under(root: &Path) -> Vec<usize> {
        list_checkpoints(root)
            .unwrap()
            .into_iter()
            .map(|(s, _)| s)
            .collect()
    }

    #[test]
    fn run_settings_out_of_range_are_named() {
        let ok = || RunSettings {
            steps: 10,
            batch: 4,
            lr: 1e-3,
            grad_clip: 1.0,
            val_fraction: 0.1,
            eval_every: 5,
            checkpoint_every: 5,
        };
        assert_eq!(ok().check(), Ok(()));
        let no_clip = RunSettings {
            grad_clip: 0.0,
            ..ok()
        };
        assert_eq!(no_clip.check(), Ok(()));
        for (bad, says) in [
            (
                RunSettings {
                    grad_clip: -1.0,
                    ..ok()
                },
                "grad_clip must be",
            ),
            (
                RunSettings {
                    grad_clip: f64::NAN,
                    ..ok()
                },
                "grad_clip must be",
            ),
            (RunSettings { lr: 0.0, ..ok() }, "lr must be positive"),
            (RunSettings { steps: 0, ..ok() }, "steps must be at least 1"),
        ] {
            let e = bad.check().unwrap_err();
            assert!(e.contains(says), "{e}");
        }
    }

    #[test]
    fn the_checkpoint_schedule_keeps_the_newest_two_and_names_the_runs_model() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("checkpoints");
        let write = |dir: &Path| std::fs::create_dir_all(dir).map_err(io_err(dir));
        // 10 steps, evaluating every 4 and checkpointing every 3.
        let mut c = Checkpoints::new(root.clone(), (10, 4, 3), 0, None);
        let evals: Vec<usize> = (1..=10).filter(|&s| c.eval_due(s)).collect();
        assert_eq!(evals, [4, 8, 10]);
        for step in 1..=7 {
            c.after_step(step, step == 7, write).unwrap();
        }
        // Steps 3 and 6 were due, 7 was told to stop; the newest two stand.
        assert_eq!(steps_under(&root), [6, 7]);
        assert_eq!(c.last_good(), Some(step_dir(&root, 7).as_path()));
        assert!(c.interrupted(7));
        let final_dir = tmp.path().join("model");
        let dir = c
            .model_dir(7, final_dir.clone(), ("w", "c"), |_| panic!("interrupted"))
            .unwrap();
        assert_eq!(dir, step_dir(&root, 7));
        // Resumed at 7 and run to the end: 9 is due, 10 is the last step.
        let mut c = Checkpoints::new(root.clone(), (10, 4, 3), 7, Some(dir));
        for step in 8..=10 {
            c.after_step(step, false, write).unwrap();
        }
        assert_eq!(steps_under(&root), [9, 10]);
        assert!(!c.interrupted(10));
        let dir = c
            .model_dir(10, final_dir.clone(), ("w", "c"), write)
            .unwrap();
        assert_eq!(dir, final_dir);
        assert!(final_dir.is_dir());
    }

    #[test]
    fn an_interval_sums_means_and_checks_what_it_resumes() {
        let mut i = Interval::default();
        assert_eq!((i.is_empty(), i.mean(0)), (true, 0.0));
        i.add(&[1.0, 4.0]);
        i.add(&[3.0, 0.0]);
        assert_eq!((i.steps, i.mean(0), i.mean(1)), (2, 2.0, 2.0));
        assert_eq!(i.resumed(2, Path::new("ck")).unwrap(), i);
        let e = i.resumed(3, Path::new("ck")).unwrap_err();
        assert!(
            e.to_string()
                .contains("hold 2 figures where this kind of training keeps 3"),
            "{e}"
        );
        // The sums read back bit for bit.
        let odd = Interval {
            sums: vec![0.1 + 0.2, 1.0 / 3.0, f64::MIN_POSITIVE],
            steps: 3,
        };
        let text = serde_json::to_string(&odd).unwrap();
        assert_eq!(
            serde_json::from_str::<Interval>(&text).unwrap(),
            odd,
            "{text}"
        );
        // A checkpoint written at an evaluation step (or before the field existed) has none.
        assert!(Interval::default().resumed(3, Path::new("ck")).is_ok());
        let m: CheckpointMetrics =
            serde_json::from_str(r#"{"train_loss":1.0,"val_loss":null,"wall_s":2.0}"#).unwrap();
        assert!(m.interval.is_empty());
        assert!(!serde_json::to_string(&m).unwrap().contains("interval"));
    }
}
