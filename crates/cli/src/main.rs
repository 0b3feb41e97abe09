//! `belt`: the command-line front end. Flags and wiring only; the work is in the libraries.
//!
//! Conventions every subcommand follows: `--seed` on everything random, `--json` makes the last
//! line printed one JSON object, errors print as a readable chain and exit non-zero.

use anyhow::Result;
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

mod chains;
mod dynamics;
mod learn;
mod plan;
mod render;
mod skills;

/// BELT in Rust: Broadly-Exploring, Local-Policy Trees for long-horizon task planning.
#[derive(Debug, Parser)]
#[command(name = "belt", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Enumerate the playground's valid task chains (Chain-k).
    Chains(chains::ChainsArgs),
    /// Record play data with the scripted skills (Parquet + JSON sidecar).
    Play(learn::PlayArgs),
    /// Train a network: the goal-conditioned policy, the TDC, the task model or the action model.
    Train(learn::TrainArgs),
    /// Evaluate a trained policy.
    Policy(learn::PolicyArgs),
    /// Collect policy rollouts (D_π) from play states towards play goals.
    Rollouts(learn::RolloutsArgs),
    /// Record corrective play: the scripted skills take over from the policy's own states.
    Corrections(learn::CorrectionsArgs),
    /// Evaluate a temporal distance classifier.
    Tdc(learn::TdcArgs),
    /// Check the learned task model.
    TaskModel(dynamics::TaskModelArgs),
    /// Check the learned action model.
    ActionModel(dynamics::ActionModelArgs),
    /// Draw BELT's goal samples from D_π (policy rollouts).
    Goals(plan::GoalsArgs),
    /// Plan a task chain with BELT (simulator, task model or action model edges).
    Plan(plan::PlanArgs),
    /// Execute a plan with the policy in the simulator, several times.
    Execute(plan::ExecuteArgs),
    /// Run the Chain-4 evaluation: BELT variants and baselines, one JSONL line per chain.
    Eval(plan::EvalArgs),
    /// Tables and the bias figure from `belt eval` results.
    Report(plan::ReportArgs),
    /// Run and check the scripted skills (per task, or as chains).
    Skills(skills::SkillsArgs),
    /// Write PNG pictures of playground states (CPU rasteriser; no GPU needed).
    Render(render::RenderArgs),
}

/// `path` made absolute through its nearest existing ancestor (the file, and folders a
/// writer would create for it, may not exist yet).
fn resolved(path: &std::path::Path) -> Option<std::path::PathBuf> {
    let path = std::path::absolute(path).ok()?;
    let mut rest = Vec::new();
    let mut at = path.as_path();
    loop {
        if let Ok(p) = std::fs::canonicalize(at) {
            return Some(rest.iter().rev().fold(p, |p, part| p.join(part)));
        }
        rest.push(at.file_name()?.to_owned());
        at = at.parent()?;
    }
}

/// Whether `a` and `b` are the same existing file (by device and inode on unix, so a hard
/// link or another spelling of the path is caught too).
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        x.dev() == y.dev() && x.ino() == y.ino()
    }
    #[cfg(not(unix))]
    {
        let _ = (x, y);
        std::fs::canonicalize(a).ok() == std::fs::canonicalize(b).ok()
    }
}

/// Refuses an output file `out` (given with `flag`) that is one of the run's inputs, or lies
/// inside an input folder: writing it would replace what the run, or the next one, reads
/// (a plan written over the goal samples, a trace over a policy's configuration). `inputs`
/// are (what, path) pairs, e.g. ("the goal samples", models/goals.json).
pub(crate) fn refuse_writing_over_inputs(
    flag: &str,
    out: &std::path::Path,
    inputs: &[(&str, impl AsRef<std::path::Path>)],
) -> Result<()> {
    let Some(target) = resolved(out) else {
        return Ok(());
    };
    for (what, input) in inputs {
        let input = input.as_ref();
        let Ok(i) = std::fs::canonicalize(input) else {
            continue;
        };
        let place = if same_file(out, input) || target == i {
            "is"
        } else if i.is_dir() && target.starts_with(&i) {
            "is inside"
        } else {
            continue;
        };
        anyhow::bail!(
            "{flag} {} {place} {what} ({}), which this run reads; give {flag} another path",
            out.display(),
            input.display()
        );
    }
    Ok(())
}

/// Parses one folder of a comma-separated `--data` list; an empty one (two commas in a row,
/// or a comma at either end) is refused with what is accepted.
pub(crate) fn data_folder(s: &str) -> std::result::Result<std::path::PathBuf, String> {
    if s.trim().is_empty() {
        return Err(
            "an empty folder name in the list (two commas in a row, or a comma at \
                    either end); accepted: data folders separated by single commas, e.g. \
                    out/play,out/rollouts"
                .into(),
        );
    }
    Ok(s.into())
}

/// Parses a `--data` that takes one folder: a comma-separated list (no such folder exists)
/// is refused with what is accepted.
pub(crate) fn one_folder(s: &str) -> std::result::Result<std::path::PathBuf, String> {
    if s.contains(',') && !std::path::Path::new(s).exists() {
        return Err(
            "this --data takes one folder, not a comma-separated list: give one folder".into(),
        );
    }
    Ok(s.into())
}

/// Writes `bytes` to the output file `path`, creating its folder; through a temporary file
/// and a rename, so a killed run leaves the file whole or as it was.
pub(crate) fn write_output(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("creating {}: {e}", dir.display()))?;
    }
    Ok(belt_learn::data::write_atomic(path, bytes)?)
}

/// What a command writes into a single output file: a JSON object with these `fields`
/// among its own. An existing file at the output path is replaced only when it holds one
/// (or is empty), so that a mistyped path does not replace a file of another kind.
pub(crate) struct FileKind {
    /// What the file is, as the refusal names it.
    pub noun: &'static str,
    /// Top-level fields every such file has.
    pub fields: &'static [&'static str],
}

impl FileKind {
    /// `belt plan --out`.
    pub const PLAN: Self = Self {
        noun: "a plan (`belt plan --out`)",
        fields: &["problem", "edges", "states"],
    };
    /// `belt goals --out`.
    pub const GOALS: Self = Self {
        noun: "goal samples (`belt goals --out`)",
        fields: &["layout_hash", "goals"],
    };
    /// `belt execute --trace`.
    pub const EXECUTION_TRACE: Self = Self {
        noun: "an execution trace (`belt execute --trace`)",
        fields: &["state_names", "planned", "executions"],
    };
    /// `belt policy trace --out`.
    pub const POLICY_TRACE: Self = Self {
        noun: "a policy trace (`belt policy trace --out`)",
        fields: &["state_names", "action_names", "trials"],
    };

    /// Whether the file at `path` is empty or one of these: a JSON object with the fields
    /// (its values are skipped, not built). A file that does not begin as a JSON object is
    /// not read further.
    fn holds_one(&self, path: &std::path::Path) -> Result<bool> {
        use std::io::Read;
        let read_err = |e: std::io::Error| anyhow::anyhow!("reading {}: {e}", path.display());
        let mut file = std::fs::File::open(path).map_err(read_err)?;
        let mut head = [0u8; 4096];
        let n = file.read(&mut head).map_err(read_err)?;
        if head[..n]
            .iter()
            .find(|b| !b.is_ascii_whitespace())
            .is_some_and(|b| *b != b'{')
        {
            return Ok(false);
        }
        let mut bytes = head[..n].to_vec();
        file.read_to_end(&mut bytes).map_err(read_err)?;
        if bytes.iter().all(u8::is_ascii_whitespace) {
            return Ok(true);
        }
        type Fields = std::collections::HashMap<String, serde::de::IgnoredAny>;
        Ok(serde_json::from_slice::<Fields>(&bytes)
            .is_ok_and(|o| self.fields.iter().all(|f| o.contains_key(*f))))
    }
}

/// Checks, before a run's work, that the file `path` given as `flag` is none of the run's
/// `inputs` ([`refuse_writing_over_inputs`]) and can be written where [`write_output`] will
/// write it: the path does not end in a separator, `.` or `..`, no folder or special file
/// stands in its place, none of its folders is a file, and the nearest of them that exists
/// takes new entries; and that a file already there is empty or of the `kind` the run writes
/// (`None`: the command checks that itself). The check leaves nothing behind. A bad place is
/// named now, rather than after the work, which would then be lost.
pub(crate) fn check_output_file(
    flag: &str,
    path: &std::path::Path,
    inputs: &[(&str, impl AsRef<std::path::Path>)],
    kind: Option<&FileKind>,
) -> Result<()> {
    refuse_writing_over_inputs(flag, path, inputs)?;
    if path.is_dir() {
        anyhow::bail!(
            "{flag} {} is a folder; give the path of a file (new or existing)",
            path.display()
        );
    }
    let text = path.as_os_str().to_string_lossy();
    let last = text
        .rsplit(std::path::is_separator)
        .next()
        .unwrap_or_default();
    if last.is_empty() || last == "." || last == ".." {
        anyhow::bail!(
            "{flag} {} ends in a path separator, `.` or `..`, which name a folder; give the \
             path of a file (new or existing)",
            path.display()
        );
    }
    // The file is written beside and renamed into place: a device or a pipe there would be
    // replaced, not written to.
    if path.exists() && !path.is_file() {
        anyhow::bail!(
            "{flag} {} is not a plain file (a device, a pipe or a socket); give the path of a \
             file (new or existing)",
            path.display()
        );
    }
    if let Some(kind) = kind.filter(|_| path.is_file()) {
        if !kind.holds_one(path)? {
            anyhow::bail!(
                "{flag} {} already holds a file that is not {}, which this run would \
                 replace; give another path, or remove the file first",
                path.display(),
                kind.noun
            );
        }
    }
    let dir = path.parent().unwrap_or(std::path::Path::new(""));
    check_place(flag, path, dir)
}

/// [`check_output_file`] for the folder `dir` given as `flag`: no file stands in its place
/// or in one of its parents' places, and it, or the nearest of its parents that exists,
/// takes new entries.
pub(crate) fn check_output_folder(flag: &str, dir: &std::path::Path) -> Result<()> {
    if dir.is_file() {
        anyhow::bail!(
            "{flag} {} is a file; give a folder (new or existing)",
            dir.display()
        );
    }
    check_place(flag, dir, dir)
}

/// The progress-bar style of the CLI's long jobs, from an indicatif `template`.
pub(crate) fn bar_style(template: &str) -> Result<indicatif::ProgressStyle> {
    Ok(indicatif::ProgressStyle::with_template(template)?.progress_chars("=> "))
}

/// That `dir` (where `path`, given as `flag`, goes) can be made and written: its nearest
/// existing ancestor (itself included) is a folder in which a folder can be made, tried by
/// making and removing one.
fn check_place(flag: &str, path: &std::path::Path, dir: &std::path::Path) -> Result<()> {
    let here = std::path::Path::new(".");
    let existing = dir
        .ancestors()
        .map(|a| if a.as_os_str().is_empty() { here } else { a })
        .find(|a| a.exists())
        .unwrap_or(here);
    if !existing.is_dir() {
        anyhow::bail!(
            "{flag} {}: {} is a file, not a folder; give a path in a folder (new or existing)",
            path.display(),
            existing.display()
        );
    }
    // A uniquely named folder (tempfile's), so that two runs do not meet.
    let probe = tempfile::Builder::new()
        .prefix(".belt-write-check-")
        .tempdir_in(existing)
        .map_err(|e| {
            anyhow::anyhow!(
                "{flag} {}: nothing can be written in {}: {e}",
                path.display(),
                existing.display()
            )
        })?;
    let shown = probe.path().display().to_string();
    probe
        .close()
        .map_err(|e| anyhow::anyhow!("removing the write check {shown}: {e}"))
}

/// Creates the output folder `dir` (and its parents); a file in its place is named as such.
pub(crate) fn create_folder(dir: &std::path::Path) -> Result<()> {
    if dir.is_file() {
        anyhow::bail!(
            "{} is a file; give a folder (new or existing)",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("creating the folder {}: {e}", dir.display()))
}

/// Creates the frames folder `dir` and removes the frames an earlier run left there
/// (`<prefix>_<digits>.png`), so the folder holds one run's frames; other files are left
/// alone.
pub(crate) fn frames_folder(dir: &std::path::Path, prefix: &str) -> Result<()> {
    create_folder(dir)?;
    let read = |e: std::io::Error| anyhow::anyhow!("reading the folder {}: {e}", dir.display());
    let mut removed = 0;
    for entry in std::fs::read_dir(dir).map_err(read)? {
        let path = entry.map_err(read)?.path();
        // `<prefix>_<digits>.png`, the names belt gives its frames.
        let ours = path.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
            n.strip_prefix(prefix)
                .and_then(|r| r.strip_prefix('_'))
                .and_then(|r| r.strip_suffix(".png"))
                .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
        });
        if ours && path.is_file() {
            std::fs::remove_file(&path)
                .map_err(|e| anyhow::anyhow!("removing the old frame {}: {e}", path.display()))?;
            removed += 1;
        }
    }
    if removed > 0 {
        eprintln!(
            "removed {removed} {prefix}_<step>.png frames of an earlier run from {}",
            dir.display()
        );
    }
    Ok(())
}

/// Every value-taking argument of every command takes a negative number as its value, so that `--steps -3`
/// reaches the value's own check, which names what is accepted, rather than clap's
/// "unexpected argument '-3' found".
fn negative_numbers(cmd: clap::Command) -> clap::Command {
    let names: Vec<String> = cmd
        .get_subcommands()
        .map(|c| c.get_name().to_string())
        .collect();
    // Only arguments that take values (clap refuses the setting on a plain flag, in a debug
    // build's checks).
    names.into_iter().fold(
        cmd.mut_args(|a| {
            let takes = a.get_action().takes_values();
            a.allow_negative_numbers(takes)
        }),
        |cmd, name| cmd.mut_subcommand(name, negative_numbers),
    )
}

fn main() {
    // Output piped into a reader that stops early (`belt chains --list | head`) ends the
    // process quietly, as other command-line tools do, instead of a panic in `println!`.
    #[cfg(unix)]
    // SAFETY: restoring the default action of SIGPIPE, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("BELT_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        // Colour codes only where someone reads them (not in a log file or a test's capture),
        // and not where NO_COLOR asks for none.
        .with_ansi(
            std::io::IsTerminal::is_terminal(&std::io::stderr())
                && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()),
        )
        .init();
    let matches = negative_numbers(Cli::command()).get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let Err(e) = run(cli) {
        eprintln!("error: {e}");
        // A message that already quotes its cause (an I/O error's text) is not followed by it
        // again.
        let mut last = e.to_string();
        for cause in e.chain().skip(1) {
            let text = cause.to_string();
            if !last.contains(&text) {
                eprintln!("  caused by: {text}");
            }
            last = text;
        }
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Chains(args) => chains::run(&args),
        Command::Render(args) => render::run(&args),
        Command::Skills(args) => skills::run(&args),
        Command::Play(args) => learn::play(&args),
        Command::Train(args) => learn::train(&args),
        Command::Policy(args) => learn::policy(&args),
        Command::Rollouts(args) => learn::rollouts(&args),
        Command::Corrections(args) => learn::corrections(&args),
        Command::Tdc(args) => learn::tdc(&args),
        Command::Goals(args) => plan::goals(&args),
        Command::Plan(args) => plan::plan(&args),
        Command::Execute(args) => plan::execute_cmd(&args),
        Command::Eval(args) => plan::eval(&args),
        Command::Report(args) => plan::report_cmd(&args),
        Command::TaskModel(args) => dynamics::task_model(&args),
        Command::ActionModel(args) => dynamics::action_model(&args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every value-taking argument of every command takes negative numbers, no flag does (a
    /// debug build's clap asserts that), and the command tree passes clap's own checks.
    #[test]
    fn negative_numbers_go_to_value_arguments_only() {
        fn walk(cmd: &clap::Command, seen: &mut usize) {
            for a in cmd.get_arguments() {
                let takes = a.get_action().takes_values();
                assert_eq!(
                    a.is_allow_negative_numbers_set(),
                    takes,
                    "{} --{:?}",
                    cmd.get_name(),
                    a.get_long()
                );
                *seen += usize::from(takes);
            }
            for c in cmd.get_subcommands() {
                walk(c, seen);
            }
        }
        let cmd = negative_numbers(Cli::command());
        let mut seen = 0;
        walk(&cmd, &mut seen);
        assert!(seen > 50, "{seen} value arguments");
        cmd.debug_assert();
    }

    #[test]
    fn a_frames_folder_loses_only_the_earlier_runs_frames_of_its_prefix() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for f in [
            "exec_00030.png",
            "exec_00060.png",
            "plan_node_00001.png",
            "exec.png",
            "exec_final.png",
            "exec_.png",
        ] {
            std::fs::write(d.join(f), b"png").unwrap();
        }
        std::fs::write(d.join("exec_notes.txt"), b"mine").unwrap();
        std::fs::create_dir(d.join("exec_dir.png")).unwrap();
        super::frames_folder(d, "exec").unwrap();
        let mut left: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                "exec.png",
                "exec_.png",
                "exec_dir.png",
                "exec_final.png",
                "exec_notes.txt",
                "plan_node_00001.png"
            ]
        );
        // A folder that does not exist yet is made; a file in its place is refused.
        super::frames_folder(&d.join("new"), "exec").unwrap();
        assert!(d.join("new").is_dir());
        assert!(super::frames_folder(&d.join("exec_notes.txt"), "exec").is_err());
    }
}
