//! `belt play`, `belt train policy`, `belt policy check`: play data, training, evaluation.

use anyhow::{Context, Result, bail};
use belt_eval::corrective::{CorrectionConfig, record_corrections};
use belt_eval::goal_reaching::{ActionMode, GoalReachingConfig, policy_check, policy_trace};
use belt_eval::layout::{ACTION_NAMES, layout_info, load_policy};
use belt_eval::play::record_play;
use belt_eval::rollouts::{RolloutConfig, collect_rollouts_with};
use belt_learn::tdc::{TdcConfig, tdc_check, train_tdc};
use belt_learn::{
    Arch, PlayData, Policy, Sampling, TrainConfig, configure_sampling, progress_bar, train_on_data,
};
use belt_playground::play::PlayConfig;
use belt_playground::task::Task;
use clap::{Args, Subcommand, ValueEnum};
use indicatif::ProgressBar;
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

/// Arguments of `belt play`.
#[derive(Debug, Args)]
pub struct PlayArgs {
    /// Minutes of play (simulated time at 30 Hz).
    #[arg(long, default_value_t = 60.0)]
    minutes: f64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (play.parquet + play.json).
    #[arg(long)]
    out: PathBuf,
    /// Probability that the next activity is free reaching to a random point (default: the
    /// play generator's).
    #[arg(long)]
    reach_probability: Option<f64>,
    /// Probability that the next activity is a pause (default: the play generator's).
    #[arg(long)]
    pause_probability: Option<f64>,
    /// Free reaching and pauses command uniform random gripper openings (the generator
    /// before binary gripper commands became the default).
    #[arg(long)]
    continuous_gripper: bool,
    /// Action noise as a fraction of the largest step's translation, in [0, 1] (default: the
    /// play generator's): the bound of each skill run's noise, and the jitter of reaches and
    /// pauses.
    #[arg(long)]
    action_noise: Option<f64>,
    /// Print a summary as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

/// Run `belt play`.
pub fn play(args: &PlayArgs) -> Result<()> {
    crate::check_output_folder("--out", &args.out)?;
    let total = (args.minutes.max(0.0) * 60.0 * 30.0).round() as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(crate::bar_style(
        "play [{bar:40}] {pos}/{len} steps ({elapsed}<{eta})",
    )?);
    let t = std::time::Instant::now();
    let defaults = PlayConfig::default();
    let config = PlayConfig {
        seed: args.seed,
        reach_probability: args.reach_probability.unwrap_or(defaults.reach_probability),
        pause_probability: args.pause_probability.unwrap_or(defaults.pause_probability),
        binary_gripper: !args.continuous_gripper,
        action_noise: args.action_noise.unwrap_or(defaults.action_noise),
        ..defaults
    };
    for (name, p) in [
        ("--reach-probability", config.reach_probability),
        ("--pause-probability", config.pause_probability),
    ] {
        if !(0.0..=1.0).contains(&p) {
            bail!("{name} {p} is not a probability; give a number in [0, 1]");
        }
    }
    if !(0.0..=1.0).contains(&config.action_noise) {
        bail!(
            "--action-noise {} is outside [0, 1]; it is a fraction of the largest step's translation",
            config.action_noise
        );
    }
    if config.reach_probability + config.pause_probability > 1.0 {
        bail!(
            "--reach-probability + --pause-probability = {} exceeds 1; the rest is skills",
            config.reach_probability + config.pause_probability
        );
    }
    let recording = record_play(args.minutes, config, &args.out, |done, _| {
        bar.set_position(done);
        ControlFlow::Continue(())
    })
    .with_context(|| format!("recording play data into {}", args.out.display()))?;
    bar.finish_and_clear();
    say_resumed(
        recording.resumed_steps as usize,
        total as usize,
        "steps",
        &args.out,
    );
    let (sidecar, stats) = (recording.sidecar, recording.stats);
    let wall = t.elapsed().as_secs_f64();
    let succeeded: u64 = stats.per_task.values().map(|c| c.succeeded).sum();
    let attempted: u64 = stats.per_task.values().map(|c| c.attempted).sum();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "out": args.out, "rows": sidecar.rows, "episodes": sidecar.episodes,
                "minutes": sidecar.duration_minutes, "wall_s": wall, "skills_attempted": attempted,
                "skills_succeeded": succeeded, "data_hash": sidecar.data_hash,
                "per_task": stats.per_task.iter().map(|(t, c)| (t.name().to_string(), [c.attempted, c.succeeded])).collect::<std::collections::BTreeMap<_, _>>(),
            })
        );
    } else {
        println!(
            "{:.1} minutes of play ({} steps, {} episodes, {attempted} skills of which {succeeded} succeeded) in {wall:.1} s -> {}",
            sidecar.duration_minutes,
            sidecar.rows,
            sidecar.episodes,
            args.out.display()
        );
    }
    Ok(())
}

/// Policy architecture.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum ArchArg {
    /// Play-LMP (latent plans).
    Lmp,
    /// Play-GCBC (no latent; the ablation).
    Gcbc,
}

/// Arguments of `belt train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(subcommand)]
    what: TrainWhat,
}

/// Flags every training command shares.
#[derive(Debug, Args)]
pub(crate) struct TrainCommon {
    /// Output folder: losses.csv, checkpoints/ and the final model (resumes a run found there).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Optimiser steps (default: the configuration's).
    #[arg(long)]
    steps: Option<usize>,
    /// Seed (default: the configuration's `seed`, or 0).
    #[arg(long)]
    seed: Option<u64>,
    /// A TOML file with configuration fields overriding the defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the training report as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

impl TrainCommon {
    /// The configuration file's values (or the defaults), with `--seed` and `--steps` applied
    /// where given: a flag overrides the file, the file the defaults.
    pub(crate) fn config<T: serde::de::DeserializeOwned + Default>(
        &self,
        set: impl FnOnce(&mut T, Option<u64>, Option<usize>),
    ) -> Result<T> {
        if self.steps == Some(0) {
            bail!("--steps 0 trains nothing; give at least 1");
        }
        let mut cfg: T = read_config(self.config.as_ref())?;
        set(&mut cfg, self.seed, self.steps);
        Ok(cfg)
    }

    /// Print a report as JSON or as `text`.
    pub(crate) fn report<R: serde::Serialize>(
        &self,
        report: &R,
        text: impl FnOnce() -> String,
    ) -> Result<()> {
        if self.json {
            println!("{}", serde_json::to_string(report)?);
        } else {
            println!("{}", text());
        }
        Ok(())
    }
}

/// What a training run did, for its summary line: `steps` reached, from `resumed_from` (a
/// checkpoint, or a fresh start), with `asked` steps in the configuration.
pub(crate) fn trained(steps: usize, resumed_from: Option<usize>, asked: usize) -> String {
    match resumed_from {
        None => format!("trained {steps} steps"),
        Some(r) if r >= asked => format!(
            "nothing to train: the run was already at step {r}{}",
            if r > asked {
                format!(" (past the {asked} asked; left as it is)")
            } else {
                String::new()
            }
        ),
        Some(r) => format!("trained steps {r} to {steps}"),
    }
}

/// A metric of a training summary: four decimals, or "none" (no validation split).
pub(crate) fn metric(v: Option<f32>) -> String {
    v.map_or_else(|| "none".into(), |v| format!("{v:.4}"))
}

#[derive(Debug, Subcommand)]
enum TrainWhat {
    /// Train the temporal distance classifier on play and/or rollout folders.
    Tdc {
        /// Data folders (play data or D_π rollouts), comma separated.
        #[arg(long, value_delimiter = ',', required = true, value_parser = crate::data_folder)]
        data: Vec<PathBuf>,
        #[command(flatten)]
        common: TrainCommon,
    },
    /// Train the goal-conditioned policy on play data.
    Policy {
        /// Architecture (default: the configuration's `arch`, or lmp).
        #[arg(long, value_enum)]
        arch: Option<ArchArg>,
        /// Play data folders (from `belt play`, `belt corrections`), comma separated; their
        /// episodes are pooled.
        #[arg(long, value_delimiter = ',', required = true, value_parser = crate::data_folder)]
        data: Vec<PathBuf>,
        /// A Play-GCBC policy folder to start the decoder from, in place of the
        /// configuration's `init_decoder` (e.g. a GCBC trained into another folder than the
        /// one models/train-lmp.toml names).
        #[arg(long)]
        init_decoder: Option<PathBuf>,
        #[command(flatten)]
        common: TrainCommon,
    },
    /// Train the task model p(x_{t+T} | x_t, x_g, z, T) on D_π rollouts.
    TaskModel {
        /// D_π rollout folder (from `belt rollouts`; one folder).
        #[arg(long, value_parser = crate::one_folder)]
        data: PathBuf,
        #[command(flatten)]
        common: TrainCommon,
    },
    /// Train the action model p(x_{t+1} | x_t, a_t) on play and/or rollout folders.
    ActionModel {
        /// Data folders (play data or D_π rollouts), comma separated.
        #[arg(long, value_delimiter = ',', required = true, value_parser = crate::data_folder)]
        data: Vec<PathBuf>,
        #[command(flatten)]
        common: TrainCommon,
    },
}

/// Read a TOML configuration file, or the type's defaults.
fn read_config<T: serde::de::DeserializeOwned + Default>(path: Option<&PathBuf>) -> Result<T> {
    match path {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str(&text)
                .with_context(|| format!("parsing {} as a training configuration", path.display()))
        }
        None => Ok(T::default()),
    }
}

/// The policy's training configuration: the file's (or the defaults), then the flags given.
fn policy_config(arch: Option<ArchArg>, common: &TrainCommon) -> Result<TrainConfig> {
    common.config(|c: &mut TrainConfig, seed, steps| {
        c.arch = match arch {
            Some(ArchArg::Lmp) => Arch::Lmp,
            Some(ArchArg::Gcbc) => Arch::Gcbc,
            None => c.arch,
        };
        c.seed = seed.unwrap_or(c.seed);
        c.steps = steps.unwrap_or(c.steps);
    })
}

/// Run `belt train`.
pub fn train(args: &TrainArgs) -> Result<()> {
    // The run writes checkpoints/, losses.csv and its model into --out: not into what it reads.
    let (data, common, init) = match &args.what {
        TrainWhat::TaskModel { data, common } => (std::slice::from_ref(data), common, None),
        TrainWhat::ActionModel { data, common } | TrainWhat::Tdc { data, common } => {
            (&data[..], common, None)
        }
        TrainWhat::Policy {
            data,
            init_decoder,
            common,
            ..
        } => (&data[..], common, init_decoder.as_ref()),
    };
    let mut inputs: Vec<(&str, &PathBuf)> = data.iter().map(|d| ("a --data folder", d)).collect();
    inputs.extend(init.map(|d| ("the --init-decoder policy", d)));
    crate::refuse_writing_over_inputs("--out", &common.out, &inputs)?;
    crate::check_output_folder("--out", &common.out)?;
    match &args.what {
        TrainWhat::TaskModel { data, common } => {
            crate::dynamics::train(crate::dynamics::Which::Task(data), common)
        }
        TrainWhat::ActionModel { data, common } => {
            crate::dynamics::train(crate::dynamics::Which::Action(data), common)
        }
        TrainWhat::Tdc { data, common } => {
            let cfg: TdcConfig = common.config(|c: &mut TdcConfig, seed, steps| {
                c.seed = seed.unwrap_or(c.seed);
                c.steps = steps.unwrap_or(c.steps);
            })?;
            let dirs: Vec<&std::path::Path> = data.iter().map(PathBuf::as_path).collect();
            let out = &common.out;
            let report = train_tdc(&cfg, &dirs, out, progress_bar(cfg.steps))
                .with_context(|| format!("training a TDC into {}", out.display()))?;
            common.report(&report, || {
                format!(
                    "{} in {:.0} s: validation loss {}, accuracy {}; TDC in {}",
                    trained(report.steps, report.resumed_from, cfg.steps),
                    report.wall_s,
                    metric(report.final_val_loss),
                    metric(report.final_val_accuracy),
                    report.tdc_dir.display()
                )
            })
        }
        TrainWhat::Policy {
            arch,
            data,
            init_decoder,
            common,
        } => {
            let mut cfg = policy_config(*arch, common)?;
            if let Some(dir) = init_decoder {
                cfg.init_decoder = Some(dir.clone());
            }
            let out = &common.out;
            let dirs: Vec<&std::path::Path> = data.iter().map(PathBuf::as_path).collect();
            let names = || {
                data.iter()
                    .map(|d| d.display().to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            };
            let play = PlayData::load_many(&dirs)
                .with_context(|| format!("loading play data {}", names()))?;
            let report =
                train_on_data(&cfg, &play, out, progress_bar(cfg.steps)).with_context(|| {
                    format!("training a policy on {} into {}", names(), out.display())
                })?;
            common.report(&report, || {
                format!(
                    "{} in {:.0} s (all runs {:.0} s): train loss {}, validation loss {}; policy in {}",
                    trained(report.steps, report.resumed_from, cfg.steps),
                    report.wall_s,
                    report.total_wall_s,
                    metric(report.final_train_loss),
                    metric(report.final_val_loss),
                    report.policy_dir.display()
                )
            })
        }
    }
}

/// Arguments of `belt policy`.
#[derive(Debug, Args)]
pub struct PolicyArgs {
    #[command(subcommand)]
    what: PolicyWhat,
}

#[derive(Debug, Subcommand)]
enum PolicyWhat {
    /// The 18-task goal-reaching benchmark (goals from scripted executions; success by detector).
    Check {
        #[command(flatten)]
        bench: BenchArgs,
        /// Print `{"arch":..,"tasks":{..},"mean":M,"mean_within":{..}}` as the last line. Each
        /// task gives its success, its success within 32 / 64 / 96 policy steps (one BELT edge
        /// of that length), its mean steps to success and its scripted executions' mean length.
        #[arg(long)]
        json: bool,
    },
    /// Set how a policy folder's policy draws its actions (rewrites its policy.json; the
    /// weights are untouched). Every user of the folder (the benchmark, BELT, rollouts)
    /// then draws that way.
    Configure {
        /// Policy folder (policy.json + weights).
        #[arg(long)]
        model: PathBuf,
        /// Factor on each logistic's scale when an action is drawn: 1 samples the learned
        /// distribution (what training writes), 0 plays the drawn mixture component's mean.
        #[arg(long)]
        noise_scale: f32,
    },
    /// The benchmark's trials recorded step by step (trial k is trial k of `check` with the
    /// same flags): start, goal, every state and action, into one JSON file; prints per task
    /// the success and the mean closest approaches of the gripper to its goal position and to
    /// the block, and of the block to its goal position.
    Trace {
        #[command(flatten)]
        bench: BenchArgs,
        /// Tasks to trace, comma-separated (default: all 18).
        #[arg(long)]
        tasks: Option<String>,
        /// Output file (JSON: settings, state and action names, one entry per trial; a trace
        /// there is replaced, a file of another kind is refused).
        #[arg(long)]
        out: PathBuf,
        /// Print the per-task summary as one JSON object on the last line.
        #[arg(long)]
        json: bool,
    },
}

/// The benchmark's settings, shared by `belt policy check` and `belt policy trace`.
#[derive(Debug, Args)]
struct BenchArgs {
    /// Policy folder (policy.json + weights).
    #[arg(long)]
    model: PathBuf,
    /// Trials per task.
    #[arg(long, default_value_t = 20)]
    trials: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Take the most probable mixture component's mean instead of sampling actions.
    #[arg(long)]
    greedy: bool,
    /// Factor on each logistic's scale when an action is drawn, in place of the policy
    /// folder's own (`belt policy configure`; 1: the learned distribution, 0: the drawn
    /// component's mean). Not with --greedy, which draws nothing.
    #[arg(long, conflicts_with = "greedy")]
    noise_scale: Option<f32>,
    /// Shortest rollout (control steps); a task whose scripted execution took longer gets
    /// that long. The benchmark's default is 96.
    #[arg(long, default_value_t = 96)]
    min_steps: usize,
    /// Redraw a Play-LMP's latent plan from the plan proposal every this many steps (0:
    /// once per trial) [default: 32]. A GCBC has no latent plan: with action chunks it starts
    /// a new chunk there, without them it does not read it.
    #[arg(long)]
    replan_every: Option<usize>,
}

impl BenchArgs {
    fn load(&self) -> Result<(Policy, GoalReachingConfig)> {
        let max = belt_core::MAX_DURATION as usize;
        if self.min_steps == 0 || self.min_steps > max {
            bail!(
                "--min-steps {} is out of range; give 1 to {max} control steps",
                self.min_steps
            );
        }
        let mut policy = load_policy(&self.model)
            .with_context(|| format!("loading the policy in {}", self.model.display()))?;
        if let Some(noise_scale) = self.noise_scale {
            policy
                .set_sampling(Sampling { noise_scale })
                .context("--noise-scale")?;
        }
        let cfg = GoalReachingConfig {
            trials: self.trials,
            seed: self.seed,
            action: if self.greedy {
                ActionMode::Greedy
            } else {
                ActionMode::Sample
            },
            min_steps: self.min_steps,
            replan_every: self
                .replan_every
                .unwrap_or(GoalReachingConfig::default().replan_every),
            ..GoalReachingConfig::default()
        };
        if let (Some(n), 0, ..=1) = (self.replan_every, policy.latent_dim(), policy.chunk()) {
            eprintln!(
                "note: --replan-every {n} is not read: the policy in {} is a GCBC without action \
                 chunks, which has no latent plan to redraw and no chunk to start again",
                self.model.display()
            );
        }
        Ok((policy, cfg))
    }
}

/// Run `belt policy`.
pub fn policy(args: &PolicyArgs) -> Result<()> {
    match &args.what {
        PolicyWhat::Check { bench, json } => {
            let (policy, cfg) = bench.load()?;
            let report = policy_check(&policy, &cfg)?;
            if *json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                let within = |m: &BTreeMap<usize, f64>| {
                    m.iter()
                        .map(|(k, v)| format!("{v:.2} in {k}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                for (task, r) in &report.tasks {
                    let steps = r
                        .mean_steps_to_success
                        .map_or("--".into(), |s| format!("{s:.0}"));
                    println!(
                        "{task:<18} {:>5.2} ({} trials; {}; mean steps {steps}, scripted {:.0})",
                        r.success,
                        r.trials,
                        within(&r.success_within),
                        r.mean_scripted_steps
                    );
                }
                println!(
                    "{} mean success {:.3} ({} steps)",
                    report.arch,
                    report.mean,
                    within(&report.mean_within)
                );
            }
            Ok(())
        }
        PolicyWhat::Configure { model, noise_scale } => {
            let cfg = configure_sampling(
                model,
                Sampling {
                    noise_scale: *noise_scale,
                },
            )
            .with_context(|| format!("configuring the policy in {}", model.display()))?;
            println!(
                "{}: actions drawn with noise scale {}",
                model.display(),
                cfg.sampling.noise_scale
            );
            Ok(())
        }
        PolicyWhat::Trace {
            bench,
            tasks,
            out,
            json,
        } => trace(bench, tasks.as_deref(), out, *json),
    }
}

/// `belt policy trace`.
fn trace(bench: &BenchArgs, tasks: Option<&str>, out: &std::path::Path, json: bool) -> Result<()> {
    crate::check_output_file(
        "--out",
        out,
        &[("the traced policy's folder", &bench.model)],
        Some(&crate::FileKind::POLICY_TRACE),
    )?;
    let (policy, cfg) = bench.load()?;
    let mut tasks = match tasks {
        Some(spec) => crate::skills::parse_tasks(spec, "--tasks")?,
        None => Task::ALL.to_vec(),
    };
    // A task named twice is traced once.
    let mut seen = std::collections::BTreeSet::new();
    tasks.retain(|t| seen.insert(*t));
    let traces = policy_trace(&policy, &cfg, &tasks)?;
    let names = layout_info().names;
    let index = |prefix: &str| -> Option<Vec<usize>> {
        ["x", "y", "z"]
            .iter()
            .map(|c| names.iter().position(|n| *n == format!("{prefix}.{c}")))
            .collect()
    };
    let (ee, block) = (index("ee_pos"), index("block_pos"));
    let file = serde_json::json!({
        "model": bench.model, "arch": format!("{:?}", policy.config().train.arch).to_lowercase(),
        "config": cfg, "state_names": names, "action_names": ACTION_NAMES, "trials": traces,
    });
    crate::write_output(out, &serde_json::to_vec(&file)?)?;

    let mut summary = std::collections::BTreeMap::new();
    for task in &tasks {
        let mine: Vec<_> = traces.iter().filter(|t| t.task == task.name()).collect();
        let mean = |f: &dyn Fn(&belt_eval::goal_reaching::TrialTrace) -> f64| {
            mine.iter().map(|t| f(t)).sum::<f64>() / mine.len().max(1) as f64
        };
        let success = mean(&|t| f64::from(u8::from(t.success)));
        let to_goal =
            |i: &Option<Vec<usize>>| i.as_ref().map(|i| mean(&|t| t.closest_to_goal(i, i)));
        let (gripper, block_m) = (to_goal(&ee), to_goal(&block));
        let reach = ee
            .as_ref()
            .zip(block.as_ref())
            .map(|(e, b)| mean(&|t| t.closest_within(e, b)));
        if !json {
            let cm = |v: Option<f64>| v.map_or("--".into(), |m| format!("{:.1} cm", 100.0 * m));
            println!(
                "{:<18} {success:>5.2} ({} trials)  gripper-goal {:>8}  gripper-block {:>8}  block-goal {:>8}",
                task.name(),
                mine.len(),
                cm(gripper),
                cm(reach),
                cm(block_m)
            );
        }
        summary.insert(
            task.name(),
            serde_json::json!({"trials": mine.len(), "success": success,
                "gripper_to_goal_m": gripper, "gripper_to_block_m": reach, "block_to_goal_m": block_m}),
        );
    }
    if json {
        println!("{}", serde_json::json!({"out": out, "tasks": summary}));
    } else {
        println!("trace of {} trials -> {}", traces.len(), out.display());
    }
    Ok(())
}

/// Arguments of `belt rollouts`.
#[derive(Debug, Args)]
pub struct RolloutsArgs {
    /// Policy folder.
    #[arg(long)]
    policy: PathBuf,
    /// Play data folder the starts and goals come from.
    #[arg(long)]
    play: PathBuf,
    /// Number of rollouts.
    #[arg(long, default_value_t = 1000)]
    count: usize,
    /// Fraction of rollouts whose goal is any play state (as BELT samples its goals) instead of
    /// one --goal-min..--goal-max steps ahead of the start, in [0, 1].
    #[arg(long, default_value_t = RolloutConfig::default().any_goal_fraction)]
    any_goal_fraction: f64,
    /// Fraction of rollouts that start from a fresh reset (a reset state and its pose, as a
    /// chain's start is drawn) instead of a play state, in [0, 1] (not in the paper, which
    /// does not say where D_π's rollouts start: docs/results.md)
    #[arg(long, default_value_t = 0.0)]
    reset_start_fraction: f64,
    /// Rollout lengths T in control steps, comma-separated, drawn uniformly (the edge
    /// durations BELT will plan with; the paper's 32, 64, 96).
    #[arg(long, default_value = "32,64,96", value_delimiter = ',')]
    durations: Vec<u32>,
    /// Fewest play steps between a rollout's start and its goal.
    #[arg(long, default_value_t = RolloutConfig::default().dt_min)]
    goal_min: usize,
    /// Most play steps between a rollout's start and its goal.
    #[arg(long, default_value_t = RolloutConfig::default().dt_max)]
    goal_max: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Print the report as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

/// Tells the user, on stderr, that an interrupted data job was resumed.
fn say_resumed(resumed: usize, count: usize, what: &str, out: &Path) {
    if resumed > 0 {
        eprintln!(
            "resumed: {resumed} of {count} {what} read back from {}, the rest simulated",
            out.join(belt_eval::resume::PARTIAL_DIR).display()
        );
    }
}

/// Run `belt rollouts`: collect D_π.
pub fn rollouts(args: &RolloutsArgs) -> Result<()> {
    crate::check_output_folder("--out", &args.out)?;
    let policy = load_policy(&args.policy)
        .with_context(|| format!("loading the policy in {}", args.policy.display()))?;
    let bar = ProgressBar::new(args.count as u64);
    bar.set_style(crate::bar_style(
        "rollouts [{bar:40}] {pos}/{len} ({elapsed}<{eta})",
    )?);
    let cfg = RolloutConfig {
        seed: args.seed,
        any_goal_fraction: args.any_goal_fraction,
        reset_start_fraction: args.reset_start_fraction,
        horizons: args.durations.clone(),
        dt_min: args.goal_min,
        dt_max: args.goal_max,
        ..RolloutConfig::default()
    };
    let report = collect_rollouts_with(
        &policy,
        &args.play,
        args.count,
        &cfg,
        &args.out,
        |done, _| {
            bar.set_position(done as u64);
            ControlFlow::Continue(())
        },
    )
    .with_context(|| format!("collecting rollouts into {}", args.out.display()))?;
    bar.finish_and_clear();
    say_resumed(report.resumed, args.count, "rollouts", &args.out);
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} rollouts, {} rows -> {}",
            report.rollouts,
            report.rows,
            args.out.display()
        );
    }
    Ok(())
}

/// Arguments of `belt corrections`.
#[derive(Debug, Args)]
pub struct CorrectionsArgs {
    /// Policy folder whose own states the teleoperator corrects.
    #[arg(long)]
    policy: PathBuf,
    /// Number of corrective episodes.
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Largest number of policy steps before the scripted skill takes over.
    #[arg(long, default_value_t = 96)]
    max_policy_steps: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (play.parquet + play.json, readable as play data).
    #[arg(long)]
    out: PathBuf,
    /// Print the report as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

/// Run `belt corrections`: corrective play from the policy's own states.
pub fn corrections(args: &CorrectionsArgs) -> Result<()> {
    crate::check_output_folder("--out", &args.out)?;
    let policy = load_policy(&args.policy)
        .with_context(|| format!("loading the policy in {}", args.policy.display()))?;
    let bar = ProgressBar::new(args.episodes as u64);
    bar.set_style(crate::bar_style(
        "corrections [{bar:40}] {pos}/{len} ({elapsed}<{eta})",
    )?);
    let max = belt_core::MAX_DURATION as usize;
    if args.max_policy_steps > max {
        bail!(
            "--max-policy-steps {} is out of range; give 0 to {max} control steps",
            args.max_policy_steps
        );
    }
    let cfg = CorrectionConfig {
        seed: args.seed,
        max_policy_steps: args.max_policy_steps,
        ..CorrectionConfig::default()
    };
    let (_, report) = record_corrections(&policy, args.episodes, &cfg, &args.out, |done, _| {
        bar.set_position(done as u64);
        ControlFlow::Continue(())
    })
    .with_context(|| format!("recording corrective play into {}", args.out.display()))?;
    bar.finish_and_clear();
    say_resumed(report.resumed, args.episodes, "episodes", &args.out);
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let ok: u64 = report.per_task.values().map(|c| c.succeeded).sum();
        println!(
            "{} corrective episodes ({} accepted by their task's detector), {} rows -> {}",
            report.episodes,
            ok,
            report.rows,
            args.out.display()
        );
    }
    Ok(())
}

/// Arguments of `belt tdc`.
#[derive(Debug, Args)]
pub struct TdcArgs {
    #[command(subcommand)]
    what: TdcWhat,
}

#[derive(Debug, Subcommand)]
enum TdcWhat {
    /// Held-out accuracy, within-one-bin accuracy and confusion by bin.
    Check {
        /// TDC folder.
        #[arg(long)]
        model: PathBuf,
        /// Data folders, comma separated: a folder the TDC was trained on (known by its hash,
        /// in any order) gives its held-out episodes, any other folder every episode. Without
        /// it, fresh play and rollouts (the options below; `--seed` also seeds the pair draw).
        #[arg(long, value_delimiter = ',', value_parser = crate::data_folder)]
        data: Vec<PathBuf>,
        /// Pairs to evaluate.
        #[arg(long, default_value_t = 20_000)]
        pairs: usize,
        #[command(flatten)]
        fresh: crate::dynamics::FreshArgs,
        /// Print `{"accuracy":A,"within_one_bin":W,"pairs":N,...}` as the last line.
        #[arg(long)]
        json: bool,
    },
}

/// Run `belt tdc`.
pub fn tdc(args: &TdcArgs) -> Result<()> {
    let TdcWhat::Check {
        model,
        data,
        pairs,
        fresh,
        json,
    } = &args.what;
    if *pairs == 0 {
        bail!("--pairs 0 checks nothing; give at least 1 (default 20000)");
    }
    let check = |dirs: &[&std::path::Path]| {
        tdc_check(model, dirs, *pairs, fresh.seed)
            .with_context(|| format!("checking the TDC in {}", model.display()))
    };
    let r = if data.is_empty() {
        fresh.with_data(|_| Ok(()), |play, rollouts| check(&[play, rollouts]))?
    } else {
        fresh.note_unused_with_data(true);
        let dirs: Vec<&std::path::Path> = data.iter().map(PathBuf::as_path).collect();
        check(&dirs)?
    };
    if *json {
        println!(
            "{}",
            serde_json::json!({
                "accuracy": r.accuracy, "within_one_bin": r.within_one, "pairs": r.pairs,
                "held_out": r.held_out, "unseen_folders": r.unseen_folders, "nll": r.nll,
                "confusion": r.confusion,
            })
        );
    } else {
        println!(
            "accuracy {:.3}, within one bin {:.3}, NLL {:.3} over {} {} pairs",
            r.accuracy,
            r.within_one,
            r.nll,
            r.pairs,
            match (r.held_out, r.unseen_folders) {
                (false, _) => "training",
                (true, 0) => "held-out",
                // Fresh data: a play folder and its rollouts.
                (true, n) if n == if data.is_empty() { 2 } else { data.len() } => "unseen",
                (true, _) => "held-out and unseen",
            }
        );
        for (k, row) in r.confusion.iter().enumerate() {
            println!("  label {k}: {row:?}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[arg(long, value_enum)]
        arch: Option<ArchArg>,
        #[command(flatten)]
        common: TrainCommon,
    }

    fn config(file: &str, flags: &[&str]) -> TrainConfig {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train.toml");
        std::fs::write(&path, file).unwrap();
        let mut args = vec!["belt", "--out", "x", "--config", path.to_str().unwrap()];
        args.extend_from_slice(flags);
        let cli = Cli::parse_from(args);
        policy_config(cli.arch, &cli.common).unwrap()
    }

    #[test]
    fn the_configuration_file_holds_where_no_flag_is_given_and_a_flag_overrides_it() {
        let file = "arch = \"gcbc\"\nseed = 5\nsteps = 7\n";
        let c = config(file, &[]);
        assert_eq!((c.arch, c.seed, c.steps), (Arch::Gcbc, 5, 7));
        let c = config(file, &["--arch", "lmp", "--seed", "2", "--steps", "3"]);
        assert_eq!((c.arch, c.seed, c.steps), (Arch::Lmp, 2, 3));
        let c = config("", &[]);
        let d = TrainConfig::default();
        assert_eq!((c.arch, c.seed, c.steps), (d.arch, d.seed, d.steps));
    }
}
