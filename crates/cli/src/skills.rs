//! `belt skills`: the scripted skills, judged by the task and chain detectors.

use anyhow::{Context, Result, bail};
use belt_playground::detect::ChainDetector;
use belt_playground::render::{Camera, render_png};
use belt_playground::skills::{
    DEFAULT_MAX_STEPS, chains_check, run_skill, skills_check, start_pose_for,
};
use belt_playground::symbolic::{self, validate_chain};
use belt_playground::task::Task;
use belt_playground::{Observation, Playground};
use clap::{Args, Subcommand};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Arguments of `belt skills`.
#[derive(Debug, Args)]
pub struct SkillsArgs {
    #[command(subcommand)]
    command: SkillsCommand,
}

#[derive(Debug, Subcommand)]
enum SkillsCommand {
    /// Run every task's skill from random valid starts; success by the task's detector.
    Check {
        /// Trials per task.
        #[arg(long, default_value_t = 50)]
        trials: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print `{"tasks":{...}}` as the last line.
        #[arg(long)]
        json: bool,
    },
    /// Execute one chain skill after skill from a random admitting start; optional frames.
    Run {
        /// Task names separated by commas, e.g. open_drawer,push_red,close_drawer,rotate_left.
        #[arg(long)]
        chain: String,
        /// Seed (start state and skill noise).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Write PNG frames of the executed chain into this folder (frame_STEP.png; an earlier
        /// run's frame_*.png there are removed first).
        #[arg(long)]
        frames: Option<PathBuf>,
        /// With --frames: draw every this many control steps (and each task's last step).
        #[arg(long, default_value_t = 15, requires = "frames")]
        every: usize,
        /// Print the verdict as one JSON object on the last line.
        #[arg(long)]
        json: bool,
    },
    /// Execute random valid chains skill after skill; success by the chain detector.
    Chains {
        /// Number of chains.
        #[arg(long, default_value_t = 200)]
        count: usize,
        /// Chain length (1 to 6).
        #[arg(long, default_value_t = 4)]
        length: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print `{"chains":N,"success":R}` as the last line.
        #[arg(long)]
        json: bool,
    },
}

#[derive(serde::Serialize)]
struct ChainRun<'a> {
    chain: &'a [String],
    start: String,
    success: bool,
    steps: usize,
    tasks_done: Vec<&'static str>,
}

/// Parse "a,b,c", the value of the flag `flag`, into tasks; an unknown name lists the valid
/// ones.
pub(crate) fn parse_tasks(spec: &str, flag: &str) -> Result<Vec<Task>> {
    if spec.trim().is_empty() {
        bail!("{flag} is empty; give task names separated by commas");
    }
    let tasks = spec
        .split(',')
        .map(|n| n.trim().parse::<Task>())
        .collect::<std::result::Result<Vec<_>, _>>()
        .with_context(|| format!("{flag} {spec:?}"))?;
    Ok(tasks)
}

/// Execute one chain with the scripted skills from a random start that admits it.
fn run_chain(
    spec: &str,
    seed: u64,
    frames: Option<&PathBuf>,
    every: usize,
    json: bool,
) -> Result<()> {
    if every == 0 {
        bail!("--every 0 is not a frame interval; give at least 1");
    }
    let tasks = parse_tasks(spec, "--chain")?;
    let starts = symbolic::admitting_starts(&tasks);
    if starts.is_empty() {
        // Say why, from the reset state where the chain gets furthest.
        let mut worst = None;
        for s in symbolic::reset_states() {
            if let Err(e) = validate_chain(&tasks, &s) {
                if worst.as_ref().is_none_or(|(i, _)| e.index > *i) {
                    worst = Some((e.index, format!("from the start state {s}: {e}")));
                }
            }
        }
        let why = worst.map_or_else(String::new, |(_, w)| w);
        bail!("no start state of the playground admits this chain; {why}");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = starts[rng.random_range(0..starts.len())];
    let mut env = Playground::new().context("loading the playground")?;
    let first = env.reset_to_pose(&start_pose_for(&start, &mut rng))?;
    let saved = env.save();
    let mut traj: Vec<Observation> = vec![first];
    let mut actions = Vec::new();
    let mut ends = Vec::new();
    for (k, &task) in tasks.iter().enumerate() {
        let out = run_skill(&mut env, task, &mut rng, DEFAULT_MAX_STEPS)
            .with_context(|| format!("running the {task} skill (step {})", k + 1))?;
        traj.extend(out.states);
        actions.extend(out.actions);
        ends.push(actions.len());
    }
    if let Some(dir) = frames {
        // Replay the recorded actions from the saved start (bit-identical, see the
        // save/restore tests) and draw every `every`-th step and each task's last one.
        crate::frames_folder(dir, "frame")?;
        let camera = Camera::default();
        env.restore(&saved)?;
        let mut written = 0usize;
        let draw = |env: &Playground, step: usize, written: &mut usize| -> Result<()> {
            render_png(env, &camera, &dir.join(format!("frame_{step:05}.png")))?;
            *written += 1;
            Ok(())
        };
        draw(&env, 0, &mut written)?;
        for (i, a) in actions.iter().enumerate() {
            env.step(a)?;
            if (i + 1) % every == 0 || ends.contains(&(i + 1)) {
                draw(&env, i + 1, &mut written)?;
            }
        }
        if env.observation().as_slice() != traj.last().map_or(&[][..], |o| o.as_slice()) {
            bail!("the replay for the frames diverged from the executed run");
        }
        eprintln!("{written} frames in {}", dir.display());
    }
    let detector = ChainDetector::new(tasks.clone());
    let success = detector.check_whole(&traj);
    let done: Vec<&'static str> = (1..=tasks.len())
        .take_while(|&n| ChainDetector::new(tasks[..n].to_vec()).check_whole(&traj))
        .map(|n| tasks[n - 1].name())
        .collect();
    let names: Vec<String> = tasks.iter().map(|t| t.name().to_string()).collect();
    let report = ChainRun {
        chain: &names,
        start: start.to_string(),
        success,
        steps: traj.len() - 1,
        tasks_done: done,
    };
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} from {}: {} after {} steps (done in order: {})",
            names.join(" -> "),
            report.start,
            if success { "success" } else { "failure" },
            report.steps,
            report.tasks_done.join(", ")
        );
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct TaskRate {
    trials: usize,
    success: f64,
}

/// Run `belt skills`.
pub fn run(args: &SkillsArgs) -> Result<()> {
    match &args.command {
        SkillsCommand::Run {
            chain,
            seed,
            frames,
            every,
            json,
        } => run_chain(chain, *seed, frames.as_ref(), *every, *json)?,
        SkillsCommand::Check { trials, seed, json } => {
            if *trials == 0 {
                bail!("--trials 0 checks nothing; give at least 1");
            }
            let report = skills_check(*trials, *seed)?;
            let tasks: BTreeMap<String, TaskRate> = report
                .per_task
                .iter()
                .map(|(t, &(n, ok))| {
                    let rate = if n == 0 { 0.0 } else { ok as f64 / n as f64 };
                    (
                        t.name().to_string(),
                        TaskRate {
                            trials: n,
                            success: rate,
                        },
                    )
                })
                .collect();
            if *json {
                println!(
                    "{}",
                    serde_json::to_string(&serde_json::json!({ "tasks": tasks }))?
                );
            } else {
                println!("{report}");
            }
        }
        SkillsCommand::Chains {
            count,
            length,
            seed,
            json,
        } => {
            if *count == 0 {
                bail!("--count 0 runs no chain; give at least 1");
            }
            crate::chains::check_length(*length)?;
            let report = chains_check(*count, *length, *seed)?;
            let rate = report.successes as f64 / report.trials.max(1) as f64;
            for f in &report.failures {
                eprintln!("failed: {f}");
            }
            if *json {
                #[derive(serde::Serialize)]
                struct Out {
                    chains: usize,
                    length: usize,
                    success: f64,
                }
                println!(
                    "{}",
                    serde_json::to_string(&Out {
                        chains: report.trials,
                        length: *length,
                        success: rate
                    })?
                );
            } else {
                println!(
                    "{}/{} chains of length {length} succeeded ({:.1}%)",
                    report.successes,
                    report.trials,
                    100.0 * rate
                );
            }
        }
    }
    Ok(())
}
