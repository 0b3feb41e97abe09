//! Errors of the evaluation layer.

/// Errors of `belt-eval`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The environment failed.
    #[error(transparent)]
    Playground(#[from] belt_playground::PlaygroundError),
    /// The learning layer failed (data, checkpoints, inference).
    #[error(transparent)]
    Learn(#[from] belt_learn::LearnError),
    /// A task has no start state that admits it.
    #[error("no start state admits task {0}")]
    NoStart(String),
    /// The scripted skill could not produce a goal for a task.
    #[error("could not produce a goal for {task} by a scripted execution in {tries} tries")]
    NoGoal {
        /// Task name.
        task: String,
        /// Tries made.
        tries: usize,
    },
    /// A start description that no reset state admitting the chain matches.
    #[error(
        "no start matching {start} admits the chain {chain}; the reset states that do: {admitting}"
    )]
    Start {
        /// The description given ([`belt_playground::symbolic::StartSpec`]'s text).
        start: String,
        /// The chain, task names joined by commas.
        chain: String,
        /// The reset states that admit it, described.
        admitting: String,
    },
    /// A parameter value that is not accepted.
    #[error("invalid {name} {value}; accepted: {accepted}")]
    Parameter {
        /// Parameter name.
        name: &'static str,
        /// Value given.
        value: String,
        /// What is accepted.
        accepted: &'static str,
    },
    /// A batched job kept turning the simulation unstable: a draw was redrawn `tries` times
    /// in a row and each became unstable.
    #[error(
        "{what} made the simulation unstable {tries} times in a row; the policy or the scene does not stay stable there"
    )]
    Unstable {
        /// What was being simulated (e.g. "rollout 5").
        what: String,
        /// Draws made.
        tries: usize,
    },
    /// A file or checkpoint written for another observation layout.
    #[error("{what} was written for observation layout {found}, this build uses {expected}")]
    Layout {
        /// What was read.
        what: String,
        /// Its layout hash.
        found: String,
        /// The current layout hash.
        expected: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file is not in the expected format.
    #[error("{path} is not a valid file: {reason}")]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A batched data job was stopped before it finished; its finished batches are kept.
    #[error("stopped after {done} of {count}; run the same command again to resume from {dir}")]
    Interrupted {
        /// Items finished and saved.
        done: usize,
        /// Items asked for.
        count: usize,
        /// The folder the finished batches are kept in.
        dir: std::path::PathBuf,
    },
    /// An output folder holds the saved work of a data job with other settings or another
    /// build.
    #[error(
        "{dir} holds the saved work of a job with other settings or another build ({differs}); run that job again to finish it, or remove {dir} to start afresh"
    )]
    PartialJob {
        /// The partial folder.
        dir: std::path::PathBuf,
        /// What differs.
        differs: String,
    },
    /// Bad planner settings.
    #[error(transparent)]
    Config(#[from] belt_core::ConfigError),
    /// A data job starting afresh was given a folder that already holds files (most likely a
    /// finished run's output, which it would overwrite).
    #[error(
        "{dir} already holds {found} and no unfinished run to resume, so this run would \
         overwrite them; give a new or empty folder, or remove this one to run again"
    )]
    OutputExists {
        /// The output folder.
        dir: std::path::PathBuf,
        /// What is in it (names, comma-separated).
        found: String,
    },
    /// A results file holds records of another run (policy, chain length or settings), a
    /// folder of fresh check data was made with other settings, or another job holds the
    /// output's lock.
    #[error("{path}: {reason}")]
    OtherRun {
        /// The results file, the fresh-data folder's record or a lock file.
        path: std::path::PathBuf,
        /// What differs, and what to do.
        reason: String,
    },
    /// A method needs a learned model that was not found (the message names the folder and
    /// the flag).
    #[error("{0}")]
    MissingModel(String),
    /// A propagator failed outside the planner (e.g. in a CEM rollout).
    #[error("propagating an edge failed: {0}")]
    Propagate(String),
    /// The planner failed.
    #[error(transparent)]
    Plan(#[from] belt_core::PlanError),
}

/// Result alias.
pub type Result<T> = std::result::Result<T, EvalError>;

/// Reads a whole input file as text ([`read_input_bytes`], then UTF-8).
pub fn read_input(path: &std::path::Path) -> Result<String> {
    String::from_utf8(read_input_bytes(path)?).map_err(|e| EvalError::Format {
        path: path.to_path_buf(),
        reason: format!("it is not UTF-8 text ({e})"),
    })
}

/// Reads a whole input file. A folder or a device (such as `/dev/zero`, which read to its
/// end never ends) is refused first; a regular file or a pipe is read.
pub fn read_input_bytes(path: &std::path::Path) -> Result<Vec<u8>> {
    let io = |source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    };
    let kind = std::fs::metadata(path).map_err(io)?.file_type();
    #[cfg(unix)]
    let device = {
        use std::os::unix::fs::FileTypeExt;
        kind.is_char_device() || kind.is_block_device()
    };
    #[cfg(not(unix))]
    let device = false;
    if kind.is_dir() || device {
        return Err(EvalError::Format {
            path: path.to_path_buf(),
            reason: "it is a folder or a device, not a file".into(),
        });
    }
    std::fs::read(path).map_err(io)
}
