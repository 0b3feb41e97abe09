//! The one error type of the crate.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while reading play data, training or loading a policy.
///
/// Variants carry the offending input (path, expected vs actual value) so that the message
/// alone says what to fix.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// A file or folder could not be read or written.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A data folder lacks its sidecar: the folder is missing, not a folder, of another kind,
    /// or an unfinished run's.
    #[error("{dir} is not a {kind} folder: {problem}")]
    MissingSidecar {
        /// The folder that was given.
        dir: PathBuf,
        /// What it should be: "play-data" (`play.json`) or "D_π rollouts" (`rollouts.json`).
        kind: &'static str,
        /// What is wrong with it, and what is accepted.
        problem: String,
    },
    /// A model folder lacks its configuration file: it does not exist, is a file, or is the
    /// output folder of `belt train` (which keeps the model one level down).
    #[error("{dir} is not {} {what} folder: {problem}", article(what))]
    NotAModel {
        /// The folder that was given.
        dir: PathBuf,
        /// The model it should hold ("policy", "TDC", "task model", ...).
        what: &'static str,
        /// What is wrong with it, and what is accepted.
        problem: String,
    },
    /// A JSON file (sidecar, checkpoint config) does not parse.
    #[error("cannot parse JSON file {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// The Parquet reader or writer failed.
    #[error("Parquet error on {path}: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: parquet::errors::ParquetError,
    },
    /// An Arrow operation failed while building or reading a batch.
    #[error("Arrow error on {path}: {source}")]
    Arrow {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: arrow_schema::ArrowError,
    },
    /// The Parquet columns are not the ones the sidecar's layout implies.
    #[error("columns of {path} do not match its sidecar: expected {expected:?}, found {actual:?}")]
    Columns {
        /// The Parquet file.
        path: PathBuf,
        /// Column names implied by the sidecar.
        expected: Vec<String>,
        /// Column names in the file.
        actual: Vec<String>,
    },
    /// A column has an unexpected Arrow type.
    #[error("column `{column}` of {path} has type {actual}, expected {expected}")]
    ColumnType {
        /// The Parquet file.
        path: PathBuf,
        /// The column name.
        column: String,
        /// The expected type.
        expected: String,
        /// The type found.
        actual: String,
    },
    /// The Parquet file's row count differs from the sidecar's.
    #[error("{path} has {actual} rows, its sidecar says {expected}")]
    RowCount {
        /// The Parquet file.
        path: PathBuf,
        /// Rows according to the sidecar.
        expected: u64,
        /// Rows in the file.
        actual: u64,
    },
    /// The data file's hash differs from the sidecar's (file changed or truncated).
    #[error("data hash of {path} is {actual}, its sidecar says {expected}")]
    DataHash {
        /// The Parquet file.
        path: PathBuf,
        /// Hash according to the sidecar.
        expected: String,
        /// Hash of the file's bytes.
        actual: String,
    },
    /// Rows are not ordered by episode with `t` counting 0, 1, 2, … inside an episode.
    #[error(
        "{path} row {row}: episode {episode} has t = {actual}, expected {expected} (rows must be grouped by episode, t counting from 0)"
    )]
    StepOrder {
        /// The Parquet file.
        path: PathBuf,
        /// Row index.
        row: usize,
        /// Episode id of that row.
        episode: u32,
        /// Expected step index.
        expected: u32,
        /// Step index in the file.
        actual: u32,
    },
    /// A vector or tensor has the wrong length or shape.
    #[error("{what}: expected {expected}, got {actual}")]
    Shape {
        /// What was being checked.
        what: String,
        /// The expected length or shape.
        expected: String,
        /// The length or shape given.
        actual: String,
    },
    /// A checkpoint was trained on a different state/action layout.
    #[error(
        "checkpoint {path} was trained for layout hash {actual}, but layout hash {expected} was requested"
    )]
    LayoutMismatch {
        /// The checkpoint folder.
        path: PathBuf,
        /// Layout hash the caller expects.
        expected: String,
        /// Layout hash stored in the checkpoint.
        actual: String,
    },
    /// A checkpoint acts in other action units than the environment it is used with (a
    /// different control rate or action scale).
    #[error(
        "checkpoint {path} was trained on actions in [{actual_low:?}, {actual_high:?}], but this environment takes actions in [{expected_low:?}, {expected_high:?}] (another control rate or action scale); retrain it on data recorded by this build"
    )]
    ActionBoundsMismatch {
        /// The checkpoint folder.
        path: PathBuf,
        /// The environment's lower action bounds.
        expected_low: Vec<f32>,
        /// The environment's upper action bounds.
        expected_high: Vec<f32>,
        /// The checkpoint's lower action bounds.
        actual_low: Vec<f32>,
        /// The checkpoint's upper action bounds.
        actual_high: Vec<f32>,
    },
    /// A checkpoint in the output folder belongs to another configuration or data set.
    #[error(
        "cannot resume from {path}: its {field} differs ({}); use a fresh output folder",
        resume_difference(.actual, .expected)
    )]
    ResumeMismatch {
        /// The checkpoint folder.
        path: PathBuf,
        /// The field that differs.
        field: String,
        /// This run's value.
        expected: String,
        /// The checkpoint's value.
        actual: String,
    },
    /// A run starting afresh (no checkpoints to resume) would replace a finished model.
    #[error(
        "{} already holds a trained {what}, and no checkpoints beside it to resume; training \
         afresh would replace it: give a new or empty --out, or remove {} first",
        dir.display(),
        dir.display()
    )]
    FinishedModel {
        /// The final model's folder.
        dir: PathBuf,
        /// What the folder holds ("policy", "TDC", ...).
        what: &'static str,
    },
    /// A run's `--out` folder cannot take its files: it holds what a training run does not
    /// write there, or a file stands where its model would go.
    #[error("--out {}: {reason}", dir.display())]
    OutFolder {
        /// The `--out` folder.
        dir: PathBuf,
        /// What is there and what is accepted.
        reason: String,
    },
    /// A safetensors file is truncated, corrupt or lacks a tensor.
    #[error(
        "corrupt or incomplete checkpoint file {path}: {reason} (in a training run's \
         checkpoints/, removing that step's folder resumes from the one before)"
    )]
    CorruptCheckpoint {
        /// The safetensors file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The training loss became NaN or infinite.
    #[error(
        "training loss became non-finite ({loss}) at step {step}; stopped. Last good checkpoint: {}",
        last_good.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "none".into())
    )]
    NonFiniteLoss {
        /// Step at which it happened.
        step: usize,
        /// The loss value.
        loss: f32,
        /// The last checkpoint written before it, kept untouched.
        last_good: Option<PathBuf>,
    },
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// No training window fits in the selected episodes.
    #[error(
        "no window of {window_min}..={window_max} steps fits in the {episodes} selected episodes (longest has {longest} steps)"
    )]
    NoWindows {
        /// Shortest window length.
        window_min: usize,
        /// Longest window length.
        window_max: usize,
        /// Number of episodes considered.
        episodes: usize,
        /// Longest episode length.
        longest: usize,
    },
    /// An error inside candle.
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
}

/// Shorthand for this crate's results.
pub type Result<T, E = LearnError> = std::result::Result<T, E>;

/// What is wrong with `dir` as a folder to read from, if it does not exist or is a file.
pub(crate) fn not_a_folder(dir: &Path) -> Option<&'static str> {
    if !dir.exists() {
        Some("it does not exist")
    } else if !dir.is_dir() {
        Some("it is a file")
    } else {
        None
    }
}

/// "a" or "an" before `noun` (by its first letter: "an action model", "a TDC").
fn article(noun: &str) -> &'static str {
    match noun.chars().next() {
        Some('a' | 'e' | 'i' | 'o' | 'u') => "an",
        _ => "a",
    }
}

/// The configuration file of each kind of model folder, with the model it names: a folder
/// holding another kind's is named as that kind's (a training run's `--out` reused for
/// another kind of model, or a model given to the wrong flag).
const MODEL_FILES: [(&str, &str); 4] = [
    ("policy.json", "policy"),
    ("tdc.json", "TDC"),
    ("task_model.json", "task model"),
    ("action_model.json", "action model"),
];

/// Reads the configuration `file` of a model folder `dir` holding a `what`, or says why the
/// folder is not one: it does not exist, is a file, or keeps the model in a subfolder (the
/// output folder of `belt train`, whose model is `<out>/<kind>`), naming the subfolder.
pub(crate) fn read_model_file(dir: &Path, file: &str, what: &'static str) -> Result<String> {
    let path = dir.join(file);
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(text),
        Err(source) if source.kind() == std::io::ErrorKind::NotFound || !dir.is_dir() => {
            let problem = if let Some(problem) = not_a_folder(dir) {
                problem.to_string()
            } else {
                let inner: Vec<String> = std::fs::read_dir(dir)
                    .into_iter()
                    .flatten()
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.join(file).is_file())
                    .map(|p| p.display().to_string())
                    .collect();
                let other = MODEL_FILES
                    .iter()
                    .find(|(f, _)| *f != file && dir.join(f).is_file());
                match inner.as_slice() {
                    [] if other.is_some() => {
                        let (f, kind) = other.expect("matched");
                        format!(
                            "it has no `{file}` but a `{f}`, so it holds {} {kind}; give {} \
                             {what} folder (to train, an --out that no other kind of training \
                             run uses)",
                            article(kind),
                            article(what)
                        )
                    }
                    [] => format!("it has no `{file}`"),
                    [one] => format!("it has no `{file}`, but {one} has: give that folder"),
                    many => format!("it has no `{file}`, but these have: {}", many.join(", ")),
                }
            };
            Err(LearnError::NotAModel {
                dir: dir.to_path_buf(),
                what,
                problem,
            })
        }
        Err(source) => Err(LearnError::Io { path, source }),
    }
}

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> LearnError {
    let path = path.into();
    move |source| LearnError::Io { path, source }
}

/// How a checkpoint's value differs from this run's: field by field where both are JSON
/// objects (a configuration), else the two values.
fn resume_difference(checkpoint: &str, now: &str) -> String {
    match (
        serde_json::from_str::<serde_json::Value>(checkpoint),
        serde_json::from_str::<serde_json::Value>(now),
    ) {
        (Ok(a @ serde_json::Value::Object(_)), Ok(b @ serde_json::Value::Object(_))) => {
            crate::checkpoint::differing_fields(&a, &b)
        }
        _ => format!("{checkpoint} there, {now} now"),
    }
}
