//! `belt goals`, `belt plan`, `belt execute`, `belt eval`, `belt report`: BELT on the
//! playground, its baselines and the Chain-4 evaluation.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use belt_core::{PlannerConfig, SelectorKind};
use belt_eval::evaluate::{EvalConfig, Method, read_records_noting, run_eval, select_chains};
use belt_eval::layout::{layout_info, load_policy};
use belt_eval::planning::{
    ChainProblem, GoalBank, ModelHashes, ModelKind, Models, PlanOutput, PlanSettings, Replanner,
    execute_replanning, execute_traced, plan_chain,
};
use belt_eval::report::{Report, report};
use belt_learn::{Policy, Tdc};
use belt_playground::symbolic::StartSpec;
use clap::Args;
use indicatif::ProgressBar;

/// BELT's default policy, the shipped GCBC.
pub(crate) const DEFAULT_POLICY: &str = "models/policy-gcbc";

/// Where the learned pieces are (defaults: the committed models).
#[derive(Debug, Args, Clone)]
pub struct ModelArgs {
    /// Policy folder [default: models/policy-gcbc, the Play-GCBC, the best goal reacher of the
    /// shipped policies, docs/policy.md; `belt execute`: the policy the plan was made with].
    /// With `models/policy`, the Play-LMP, each planned task also carries a latent plan, as in
    /// the paper; it plans through the simulator or the action model (`belt plan --model sim`
    /// or `action`, `belt eval` methods belt-sim and belt-action), as no task model of its
    /// rollouts is shipped.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Temporal distance classifier folder (TDC-cutoff selector) [default: models/tdc].
    #[arg(long)]
    tdc: Option<PathBuf>,
    /// Goal samples (from `belt goals`) [default: models/goals.json].
    #[arg(long)]
    goals: Option<PathBuf>,
    /// Task model folder (`--model task`, cem-task) [default: models/task-model].
    #[arg(long)]
    task_model: Option<PathBuf>,
    /// Action model folder (`--model action`) [default: models/action-model].
    #[arg(long)]
    action_model: Option<PathBuf>,
}

/// A path flag's value, or its default.
fn given_or(path: &Option<PathBuf>, default: &str) -> PathBuf {
    path.clone().unwrap_or_else(|| default.into())
}

/// The default model paths are relative to the repository root: a run from elsewhere (no
/// `models/` here) that misses one of them, among the `(flag, path, used)` given, is told so,
/// not only that a folder is missing.
fn check_models_here(paths: &[(&str, &PathBuf, bool)]) -> Result<()> {
    if Path::new("models").is_dir() {
        return Ok(());
    }
    let missing = paths
        .iter()
        .find(|(_, p, used)| *used && p.starts_with("models") && !p.exists());
    if let Some((flag, path, _)) = missing {
        let cwd = std::env::current_dir().map_or_else(|_| "?".into(), |d| d.display().to_string());
        bail!(
            "{flag} {} does not exist in {cwd}; the default models are under the repository's \
             models/: run from the repository root, or give {flag} a path to the folder",
            path.display()
        );
    }
    Ok(())
}

impl ModelArgs {
    /// Every model these flags name, as (what, path): the files and folders a run may read.
    fn inputs(&self) -> Vec<(&'static str, PathBuf)> {
        vec![
            self.policy_input(),
            ("the TDC folder", self.tdc_dir()),
            ("the goal samples", self.goals_file()),
            ("the task model folder", self.task_model_dir()),
            ("the action model folder", self.action_model_dir()),
        ]
    }

    fn tdc_dir(&self) -> PathBuf {
        given_or(&self.tdc, "models/tdc")
    }

    fn goals_file(&self) -> PathBuf {
        given_or(&self.goals, "models/goals.json")
    }

    fn task_model_dir(&self) -> PathBuf {
        given_or(&self.task_model, "models/task-model")
    }

    fn action_model_dir(&self) -> PathBuf {
        given_or(&self.action_model, "models/action-model")
    }

    /// Notes each model flag given (not left to its default) that the run does not read,
    /// saying why (`why` of the flag): it reads the TDC only if `tdc`, the goal samples only
    /// if `goals`, and the learned models of `kinds`. A user who names a model the run does
    /// not use is told so, not left to think it planned with it.
    fn note_unused(
        &self,
        tdc: bool,
        goals: bool,
        kinds: &[ModelKind],
        why: impl Fn(&str) -> &'static str,
    ) {
        let flags = [
            ("--tdc", &self.tdc, tdc),
            ("--goals", &self.goals, goals),
            (
                "--task-model",
                &self.task_model,
                kinds.contains(&ModelKind::Task),
            ),
            (
                "--action-model",
                &self.action_model,
                kinds.contains(&ModelKind::Action),
            ),
        ];
        for (flag, path, used) in flags {
            if let (Some(path), false) = (path, used) {
                eprintln!("note: {flag} {} is not read: {}", path.display(), why(flag));
            }
        }
    }

    /// The policy folder as one of [`ModelArgs::inputs`].
    fn policy_input(&self) -> (&'static str, PathBuf) {
        ("the policy folder", self.policy_dir())
    }

    /// The policy folder: `--policy`, or the shipped GCBC.
    fn policy_dir(&self) -> PathBuf {
        given_or(&self.policy, DEFAULT_POLICY)
    }

    /// Loads the models the run uses: the TDC where `need_tdc`, the task and action models of
    /// `kinds` (the task model checked against the policy). A folder the run does not use
    /// is not read.
    fn load(&self, need_tdc: bool, kinds: &[ModelKind], durations: &[u32]) -> Result<Models> {
        self.load_with(None, need_tdc, kinds, durations)
    }

    /// [`ModelArgs::load`] with the policy already loaded from [`ModelArgs::policy_dir`]
    /// where `policy` is given (`belt execute` has read it to check the plan's).
    fn load_with(
        &self,
        policy: Option<Policy>,
        need_tdc: bool,
        kinds: &[ModelKind],
        durations: &[u32],
    ) -> Result<Models> {
        let need_task = kinds.contains(&ModelKind::Task);
        let need_action = kinds.contains(&ModelKind::Action);
        let layout = layout_info();
        let policy_dir = self.policy_dir();
        let (tdc_dir, goals_file) = (self.tdc_dir(), self.goals_file());
        let (task_dir, action_dir) = (self.task_model_dir(), self.action_model_dir());
        check_models_here(&[
            ("--policy", &policy_dir, policy.is_none()),
            ("--tdc", &tdc_dir, need_tdc),
            ("--goals", &goals_file, true),
            ("--task-model", &task_dir, need_task),
            ("--action-model", &action_dir, need_action),
        ])?;
        self.note_unused(need_tdc, true, kinds, |flag| match flag {
            "--tdc" => {
                "no planner of this run selects nodes with the TDC (only the tdc selector does)"
            }
            "--task-model" => {
                "no planner of this run propagates with the task model (only `--model task`, \
                 eval's belt-task and cem-task, and replans of plans made with them do)"
            }
            _ => {
                "no planner of this run propagates with the action model (only `--model \
                 action`, eval's belt-action, and replans of plans made with them do)"
            }
        });
        let policy = match policy {
            Some(policy) => policy,
            None => load_policy(&policy_dir)
                .with_context(|| format!("loading the policy from {}", policy_dir.display()))?,
        };
        let tdc = if need_tdc {
            Some(Arc::new(
                Tdc::load_for_layout(&tdc_dir, &layout)
                    .with_context(|| format!("loading the TDC from {}", tdc_dir.display()))?,
            ))
        } else {
            None
        };
        let goals = GoalBank::load(&goals_file).with_context(|| {
            format!(
                "loading the goal samples {} (make them with `belt goals`)",
                goals_file.display()
            )
        })?;
        let learned = belt_eval::edges::LearnedModels::load_needed(
            &task_dir,
            &action_dir,
            need_task,
            need_action,
        )
        .context("loading the learned models the run uses")?;
        if let Some(tm) = &learned.task {
            let scale = tm.config().train.horizon_scale;
            if let Some(d) = durations.iter().find(|&&d| d as f32 > scale) {
                eprintln!(
                    "note: the task model in {} scales edge durations by {scale} steps, the \
                     longest of its D_π by default; a duration of {d} asks it to extrapolate",
                    task_dir.display()
                );
            }
            let (want, have) = (tm.config().dims.latent_dim, policy.latent_dim());
            if want != have {
                bail!(
                    "the task model in {} models a policy with {want}-entry latent plans, and the \
                     policy in {} has {have} ({}); give a task model trained on this policy's \
                     rollouts with --task-model, or its own policy with --policy",
                    task_dir.display(),
                    policy_dir.display(),
                    if have == 0 { "a GCBC" } else { "a Play-LMP" }
                );
            }
            // Its edges are that policy's rollouts: with another policy they predict what the
            // policy executing the plan does not do.
            let have = &policy.config().weights_hash;
            if let Some(want) = tm
                .config()
                .policy_weights_hash
                .as_deref()
                .filter(|w| w != have)
            {
                bail!(
                    "the task model in {} models the policy with weights hash {want} (its D_π), \
                     and the policy in {} has {have}; give a task model trained on this \
                     policy's rollouts with --task-model, or its own policy with --policy",
                    task_dir.display(),
                    policy_dir.display()
                );
            }
        }
        Ok(Models {
            policy: Arc::new(policy),
            tdc,
            goals: Arc::new(goals),
            learned: Some(Arc::new(learned)),
        })
    }
}

/// Planner flags shared by `belt plan` and `belt eval`.
#[derive(Debug, Args, Clone)]
pub struct PlannerArgs {
    /// Planner iterations (edge rollouts; CEM gets the same budget) [default: 2500].
    #[arg(long)]
    samples: Option<usize>,
    /// Edge durations in control steps, comma-separated (CEM draws from the same)
    /// [default: 32,64,96].
    #[arg(long, value_delimiter = ',')]
    durations: Option<Vec<u32>>,
    /// Cutoff (control steps) of the `tdc` and `oracle` selectors, and of eval methods without
    /// a selector suffix [default: 64, the paper's].
    #[arg(long)]
    d_cutoff: Option<f64>,
}

impl PlannerArgs {
    /// Checks the flags before any model is loaded (`--samples 0`; a `--d-cutoff` that is not
    /// a positive finite number of control steps) and returns the cutoff: `--d-cutoff`, or the
    /// paper's 64.
    fn checked_d_cutoff(&self) -> Result<f64> {
        if self.samples == Some(0) {
            bail!("--samples 0 plans nothing; give at least 1 (the paper's: 2500)");
        }
        let d = self.d_cutoff.unwrap_or(64.0);
        if !(d.is_finite() && d > 0.0) {
            bail!(
                "--d-cutoff {d} is invalid; give a positive finite number of control steps (e.g. 64, the paper's)"
            );
        }
        Ok(d)
    }

    fn config(&self) -> PlannerConfig {
        let mut cfg = PlannerConfig::default();
        if let Some(samples) = self.samples {
            cfg.samples = samples;
        }
        if let Some(durations) = &self.durations {
            cfg.durations = durations.clone();
        }
        cfg
    }

    /// The flags given (not left to their defaults) that only the planners read: BELT's and
    /// CEM's.
    fn given_planner_flags(&self) -> Vec<&'static str> {
        [
            ("--samples", self.samples.is_some()),
            ("--durations", self.durations.is_some()),
        ]
        .into_iter()
        .filter_map(|(flag, given)| given.then_some(flag))
        .collect()
    }
}

/// Arguments of `belt goals`.
#[derive(Debug, Args)]
pub struct GoalsArgs {
    /// D_π folder (from `belt rollouts`), or a play folder (one folder).
    #[arg(long, default_value = "out/rollouts", value_parser = crate::one_folder)]
    data: PathBuf,
    /// Number of goal samples (at most 1,000,000).
    #[arg(long, default_value_t = 2500)]
    count: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output JSON file (the committed samples are models/goals.json; goal samples there
    /// are replaced, a file of another kind is refused).
    #[arg(long)]
    out: PathBuf,
    /// Draw from the task completions only (not in the paper): in every rollout, the state at
    /// which each task's detector fires on it, so each goal shows one task just done.
    #[arg(long)]
    completions: bool,
}

/// Run `belt goals`.
pub fn goals(args: &GoalsArgs) -> Result<()> {
    const MAX_GOALS: usize = 1_000_000;
    if args.count == 0 || args.count > MAX_GOALS {
        bail!(
            "--count {} is out of range; give 1 to {MAX_GOALS} goal samples (the paper's: 2500)",
            args.count
        );
    }
    crate::check_output_file(
        "--out",
        &args.out,
        &[("the D_π folder the goals are drawn from", &args.data)],
        Some(&crate::FileKind::GOALS),
    )?;
    let bank = if args.completions {
        GoalBank::draw_completions(&args.data, args.count, args.seed)
    } else {
        GoalBank::draw(&args.data, args.count, args.seed)
    }
    .with_context(|| format!("drawing goal samples from {}", args.data.display()))?;
    bank.save(&args.out)?;
    // Samples are drawn with replacement: how many states are distinct says how much of the
    // bank repeats (a source of few rows repeats most of a large count).
    let distinct: std::collections::HashSet<Vec<u32>> = bank
        .goals
        .iter()
        .map(|g| g.iter().map(|x| x.to_bits()).collect())
        .collect();
    println!(
        "{} goal samples ({} distinct states) from {} -> {}",
        bank.goals.len(),
        distinct.len(),
        args.data.display(),
        args.out.display()
    );
    Ok(())
}

/// Arguments of `belt plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The chain, task names separated by commas (see `belt chains --list`).
    #[arg(long)]
    chain: String,
    /// The start: a seed, which draws a reset state admitting the chain and its pose; or
    /// key=value pairs that fix some of the reset state, drawn among those that match, e.g.
    /// `drawer=closed,door=left,block=in_drawer,seed=3` (keys drawer=open|closed,
    /// door=left|right, where left is closed, block=in_drawer|in_shelf or a desk pose
    /// flat|upright with a spot _left|_center|_right, or without one for any of the three,
    /// seed=N; a key left out matches every value).
    #[arg(long, default_value = "0")]
    start: StartSpec,
    /// Propagator: sim (policy in MuJoCo), task (task model) or action (action model).
    #[arg(long, default_value = "sim")]
    model: String,
    /// Node selector: tdc, l2, uniform, or oracle (the task detectors' distance in place of
    /// the TDC; a diagnostic, not the paper's).
    #[arg(long, default_value = "tdc")]
    selector: String,
    /// Prefer, among the nodes the TDC selector finds eligible, those whose path has done
    /// more of the chain, then the cheapest (not in the paper, which picks the cheapest:
    /// docs/results.md measures both).
    #[arg(long)]
    progress_first: bool,
    /// Draw up to this many goals per iteration while the selector finds no node fit to
    /// expand towards the drawn one (the TDC selector: none within the cutoff); the last
    /// draw takes the nearest node. 1 (the default) expands towards every goal drawn.
    #[arg(long, default_value_t = 1)]
    goal_draws: u32,
    /// Goal bias (not in the paper): for each selected node, draw up to this many goals until
    /// one (composed at the node with `--compose`), fed to the chain detector after the node's
    /// state, would complete the chain's next task there; where none would, the first drawn
    /// is expanded. 1 (the default) expands towards every goal drawn.
    #[arg(long, default_value_t = 1)]
    aim_draws: u32,
    /// Composed tasks (not in the paper): each edge's goal keeps the objects of the edge's
    /// start but one that the drawn goal has elsewhere, taken from the goal with its gripper,
    /// so every edge asks the policy to move one object (docs/results.md).
    #[arg(long)]
    compose: bool,
    /// Shorten a found plan (not in the paper): drop edges one at a time while the model's
    /// prediction of the rest still completes the chain.
    #[arg(long)]
    shortcut: bool,
    #[command(flatten)]
    planner: PlannerArgs,
    #[command(flatten)]
    models: ModelArgs,
    /// Seed of the plan.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the plan here (JSON; a plan already there is replaced, a file of another kind
    /// is refused).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw each planned node's (predicted) state into this folder (plan_node_K.png; an earlier
    /// run's plan_node_*.png there are removed first).
    #[arg(long)]
    frames: Option<PathBuf>,
    /// Print a summary as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

/// Draws observations as scenes: the scene is reset to the pose each observation shows (a
/// settled scene: buttons released, nothing moving), so model predictions can be drawn too.
fn draw_observations(dir: &Path, prefix: &str, states: &[(usize, Vec<f64>)]) -> Result<usize> {
    use belt_playground::render::{Camera, render_png};
    crate::frames_folder(dir, prefix)?;
    let mut env = belt_playground::Playground::new()?;
    let camera = Camera::default();
    let mut n = 0;
    for (k, obs) in states {
        let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let Some(pose) = belt_eval::rollouts::pose_from_observation(&o32) else {
            eprintln!("{prefix} {k}: the state is outside the scene's ranges; not drawn");
            continue;
        };
        if env.reset_to_pose(&pose).is_err() {
            eprintln!("{prefix} {k}: the scene cannot be set to this state; not drawn");
            continue;
        }
        render_png(&env, &camera, &dir.join(format!("{prefix}_{k:05}.png")))?;
        n += 1;
    }
    Ok(n)
}

/// Notes on the settings of the cutoff rule (the tdc and oracle selectors) that a run with
/// `selector` (named `name`) sets but does not use: `progress` and `draws`, each named as
/// the run gave it where given. Said, not passed over in silence.
fn unused_cutoff_settings(
    name: &str,
    selector: SelectorKind,
    progress: Option<&str>,
    draws: Option<&str>,
) -> Vec<String> {
    if !matches!(selector, SelectorKind::L2 | SelectorKind::Uniform) {
        return Vec::new();
    }
    let progress = progress.map(|p| {
        format!(
            "{p} orders the nodes the tdc and oracle selectors find eligible; {name} picks \
             without cost, so it changes nothing"
        )
    });
    let draws = draws.map(|d| {
        format!(
            "{d} draws goals again until a node is within the cutoff of the tdc and oracle \
             selectors; {name} finds every node eligible, so it changes nothing"
        )
    });
    progress.into_iter().chain(draws).collect()
}

/// Run `belt plan`.
pub fn plan(args: &PlanArgs) -> Result<()> {
    let tasks = crate::skills::parse_tasks(&args.chain, "--chain")?;
    if let Some(out) = &args.out {
        crate::check_output_file(
            "--out",
            out,
            &args.models.inputs(),
            Some(&crate::FileKind::PLAN),
        )?;
    }
    if let Some(dir) = &args.frames {
        crate::check_output_folder("--frames", dir)?;
    }
    let selector = SelectorKind::parse(&args.selector, args.planner.checked_d_cutoff()?)?;
    let uses_cutoff = !matches!(selector, SelectorKind::L2 | SelectorKind::Uniform);
    if !uses_cutoff && args.planner.d_cutoff.is_some() {
        eprintln!(
            "note: --d-cutoff is the cutoff of the tdc and oracle selectors; --selector {} \
             does not use it",
            args.selector
        );
    }
    let selector_name = format!("--selector {}", args.selector);
    for note in unused_cutoff_settings(
        &selector_name,
        selector,
        args.progress_first.then_some("--progress-first"),
        (args.goal_draws > 1).then_some("--goal-draws"),
    ) {
        eprintln!("note: {note}");
    }
    let model = ModelKind::parse(&args.model)?;
    let models = args.models.load(
        matches!(selector, SelectorKind::Tdc { .. }),
        &[model],
        &args.planner.config().durations,
    )?;
    let problem = ChainProblem::from_start(tasks, &args.start)?;
    let settings = PlanSettings {
        model,
        selector,
        planner: PlannerConfig {
            progress_first: args.progress_first,
            goal_draws: args.goal_draws,
            aim_draws: args.aim_draws,
            ..args.planner.config()
        },
        seed: args.seed,
        compose: args.compose,
        shortcut: args.shortcut,
    };
    let mut out = plan_chain(&problem, &models, &settings)?;
    out.policy_dir = Some(args.models.policy_dir());
    if let Some(path) = &args.out {
        write_json(path, &out)?;
    }
    if let Some(dir) = &args.frames {
        let states: Vec<(usize, Vec<f64>)> = out.states.iter().cloned().enumerate().collect();
        let n = draw_observations(dir, "plan_node", &states)?;
        eprintln!("{n} planned states drawn in {}", dir.display());
    }
    let summary = serde_json::json!({
        "chain": problem.name(), "start": problem.start.to_string(), "solved": out.solved,
        "tasks_done": out.tasks_done, "edges": out.edges.len(), "cost": out.cost,
        "nodes": out.nodes, "nodes_by_tasks_done": out.nodes_by_tasks_done,
        "edges_by_tasks_done": out.edges_by_tasks_done,
        "root_children": out.shape.root_children, "mean_depth": out.shape.mean_depth,
        "max_depth": out.shape.max_depth,
        "goal_redraws": out.goal_redraws, "aimed_edges": out.aimed_edges,
        "seconds": out.seconds,
    });
    if args.json {
        println!("{summary}");
    } else {
        println!(
            "{} from {}: {} ({} of {} tasks, {} edges, cost {} steps, {} nodes (by tasks done: {:?}; depth mean {:.1}, max {}), {:.2} s)",
            problem.name(),
            problem.start,
            if out.solved { "solved" } else { "not solved" },
            out.tasks_done,
            problem.tasks.len(),
            out.edges.len(),
            out.cost,
            out.nodes,
            out.nodes_by_tasks_done,
            out.shape.mean_depth,
            out.shape.max_depth,
            out.seconds
        );
    }
    Ok(())
}

/// Writes `value` as pretty JSON to `path` ([`crate::write_output`]).
fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    crate::write_output(path, serde_json::to_string_pretty(value)?.as_bytes())
}

/// Arguments of `belt execute`.
#[derive(Debug, Args)]
pub struct ExecuteArgs {
    /// A plan written by `belt plan --out`.
    plan: PathBuf,
    /// Executions of the plan.
    #[arg(long, default_value_t = 9)]
    replays: usize,
    /// Seed of the executions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The models (only the policy unless `--replan` is above 0).
    #[command(flatten)]
    models: ModelArgs,
    /// Draw the first execution into this folder: every `--every` steps and each edge's end
    /// (exec_STEP.png; an earlier run's exec_*.png there are removed first).
    #[arg(long)]
    frames: Option<PathBuf>,
    /// Frame interval (control steps) of `--frames`.
    #[arg(long, default_value_t = 30, requires = "frames")]
    every: usize,
    /// Print `{"replays":N,"successes":K,"verdicts":[..],"tasks_done":[..]}` as the last line.
    #[arg(long)]
    json: bool,
    /// Write every execution step by step into this JSON file, beside the plan's predicted
    /// node states: `{"state_names", "planned", "edge_ends", "executions": [{"success",
    /// "tasks_done", "edge_ends", "states"}]}` (`edge_ends[k]`: the step index of edge k's end
    /// state in `states`, whose entry 0 is the start; the top-level one as planned, each
    /// execution's as executed), to compare where the plan and the executions part. A trace
    /// already there is replaced; a file of another kind, and the plan itself, are refused.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Edge timing. 1 (the paper): each edge runs its planned duration, open loop. h > 1: an
    /// edge whose goal would complete the chain's next task runs until the chain detector sees
    /// that task done, for at most h times its duration; the other edges run their duration.
    #[arg(long, default_value_t = 1)]
    hold: u32,
    /// Replans per execution at most (not in the paper, which executes its one plan open
    /// loop): where an edge aimed at the chain's next task ends without it done, or the plan's
    /// edges run out first, plan the rest of the chain again from where the execution stands,
    /// with the plan's settings and the models given here. 0 (the default): no replanning.
    #[arg(long, default_value_t = 0)]
    replan: usize,
}

/// Run `belt execute`.
pub fn execute_cmd(args: &ExecuteArgs) -> Result<()> {
    let text = belt_eval::read_input(&args.plan)
        .with_context(|| format!("reading the plan {}", args.plan.display()))?;
    let plan: PlanOutput = serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a plan written by `belt plan --out`",
            args.plan.display()
        )
    })?;
    if let Err(why) = plan.check() {
        bail!(
            "{} is not a plan `belt execute` can run: {why}; give a plan written by `belt plan --out`",
            args.plan.display()
        );
    }
    if args.replays == 0 {
        bail!("--replays 0 runs nothing; give at least 1");
    }
    // Replanned edges take the plan's durations.
    let replanned = (args.replan > 0).then(|| plan.settings.planner.durations.iter().copied());
    let longest = plan
        .edges
        .iter()
        .map(|e| e.steps)
        .chain(replanned.into_iter().flatten())
        .max()
        .unwrap_or(1);
    let max = belt_core::MAX_DURATION;
    if u64::from(args.hold) * u64::from(longest) > u64::from(max) {
        bail!(
            "--hold {} would run the plan's {longest}-step edge for up to {} steps; an edge runs \
             at most {max}: give --hold {} or less (1, the paper's: each edge its planned duration)",
            args.hold,
            u64::from(args.hold) * u64::from(longest),
            (max / longest).max(1)
        );
    }
    if args.every == 0 {
        bail!("--every 0 is not a frame interval; give at least 1");
    }
    // The plan's edges are tasks for the policy it was planned with: execute with that one.
    let mut model_args = args.models.clone();
    let from_plan = model_args.policy.is_none() && plan.policy_dir.is_some();
    if from_plan {
        model_args.policy = plan.policy_dir.clone();
    }
    if let Some(t) = &args.trace {
        // Without replanning, execute reads the plan and its policy only.
        let mut inputs = if args.replan == 0 {
            vec![model_args.policy_input()]
        } else {
            model_args.inputs()
        };
        inputs.insert(0, ("the plan being executed", args.plan.clone()));
        crate::check_output_file(
            "--trace",
            t,
            &inputs,
            Some(&crate::FileKind::EXECUTION_TRACE),
        )?;
    }
    if let Some(dir) = &args.frames {
        crate::check_output_folder("--frames", dir)?;
    }
    let policy_dir = model_args.policy_dir();
    check_models_here(&[("--policy", &policy_dir, true)])?;
    let policy = load_policy(&policy_dir).with_context(|| {
        if from_plan {
            format!(
                "loading the policy from {}, the folder {} was planned with (relative to where \
                 `belt plan` ran); give its policy with --policy",
                policy_dir.display(),
                args.plan.display()
            )
        } else {
            format!("loading the policy from {}", policy_dir.display())
        }
    })?;
    let hash = &policy.config().weights_hash;
    if let Some(want) = plan.policy.as_ref().filter(|&w| w != hash) {
        if from_plan {
            bail!(
                "{} was planned with the policy of weights hash {want}, and its folder {} now \
                 holds weights hash {hash}; give the folder of the policy it was planned with \
                 with --policy",
                args.plan.display(),
                policy_dir.display()
            );
        }
        bail!(
            "{} was planned with the policy of weights hash {want}{}, and the policy in {} has \
             weights hash {hash}; a plan's tasks are for the policy it was made with: leave out \
             --policy or give that policy's folder",
            args.plan.display(),
            plan.policy_dir
                .as_ref()
                .map(|d| format!(" (loaded from {})", d.display()))
                .unwrap_or_default(),
            policy_dir.display()
        );
    }
    // A plan written before plans named their policy: its latents still tell a Play-LMP's
    // plan (a latent per task) from a GCBC's (none).
    let other = plan
        .edges
        .iter()
        .enumerate()
        .find(|(_, e)| e.z.len() != policy.latent_dim());
    if let (Some((k, e)), Some(_)) = (other, &plan.policy) {
        bail!(
            "{}'s edge {k} carries a {}-entry latent plan, and the policy it was planned with \
             ({}) takes {}: the plan was changed after `belt plan` wrote it; give a plan as \
             `belt plan --out` writes it",
            args.plan.display(),
            e.z.len(),
            policy_dir.display(),
            policy.latent_dim()
        );
    }
    if plan.policy.is_none() {
        if let Some(latent) = other.map(|(_, e)| e.z.len()) {
            bail!(
                "{} names no policy (it was written before plans did), and its tasks carry \
                 {latent}-entry latent plans while the policy in {} takes {}; give the policy \
                 it was planned with with --policy ({})",
                args.plan.display(),
                policy_dir.display(),
                policy.latent_dim(),
                if latent == 0 {
                    "a GCBC, such as models/policy-gcbc"
                } else {
                    "a Play-LMP, such as models/policy"
                }
            );
        }
        eprintln!(
            "note: {} names no policy (it was written before plans did); executing it with {}",
            args.plan.display(),
            policy_dir.display()
        );
    }
    if args.replan == 0 {
        model_args.note_unused(
            false,
            false,
            &[],
            |_| "`belt execute` reads only the plan and its policy, unless --replan is above 0",
        );
    }
    let layout = layout_info();
    let traced = if args.replan > 0 {
        let need_tdc = matches!(plan.settings.selector, SelectorKind::Tdc { .. });
        let models = model_args.load_with(
            Some(policy),
            need_tdc,
            &[plan.settings.model],
            &plan.settings.planner.durations,
        )?;
        let differing = plan
            .models
            .differing(&ModelHashes::of(&models, &plan.settings));
        if !differing.is_empty() {
            eprintln!(
                "note: replanning with other models than {} was made with ({}); give the \
                 plan's with --tdc, --goals, --task-model or --action-model to replan as it was \
                 planned",
                args.plan.display(),
                differing.join("; ")
            );
        }
        let replanner = Replanner {
            models: &models,
            settings: &plan.settings,
            replans: args.replan,
        };
        execute_replanning(
            &plan.problem,
            &plan.edges,
            args.hold,
            replanner,
            args.replays,
            args.seed,
        )?
    } else {
        execute_traced(
            &plan.problem,
            &policy,
            &plan.edges,
            args.hold,
            args.replays,
            args.seed,
        )?
    };
    let replans: Vec<usize> = traced.iter().map(|x| x.replans).collect();
    // The step index of each edge's end state as planned (entry 0 is the start).
    let planned_ends: Vec<usize> = plan
        .edges
        .iter()
        .scan(0usize, |t, e| {
            *t += e.steps as usize;
            Some(*t)
        })
        .collect();
    if let (Some(dir), Some(first)) = (&args.frames, traced.first()) {
        let traj = &first.states;
        let states: Vec<(usize, Vec<f64>)> = traj
            .iter()
            .enumerate()
            .filter(|(i, _)| {
                i % args.every == 0 || first.edge_ends.contains(i) || *i + 1 == traj.len()
            })
            .map(|(i, o)| (i, o.to_vec()))
            .collect();
        let n = draw_observations(dir, "exec", &states)?;
        eprintln!("{n} frames of the first execution in {}", dir.display());
    }
    let verdicts: Vec<bool> = traced.iter().map(|x| x.success).collect();
    let ok = verdicts.iter().filter(|&&v| v).count();
    let detector = plan.problem.detector();
    let tasks_done: Vec<usize> = traced
        .iter()
        .map(|x| detector.tasks_done_whole(&x.states))
        .collect();
    if let Some(path) = &args.trace {
        let executions: Vec<serde_json::Value> = traced
            .iter()
            .zip(&tasks_done)
            .map(|(x, done)| {
                serde_json::json!({"success": x.success, "tasks_done": done,
                    "edge_ends": x.edge_ends, "replans": x.replans, "states": x.states})
            })
            .collect();
        write_json(
            path,
            &serde_json::json!({"state_names": layout.names, "planned": plan.states,
                "edge_ends": planned_ends, "executions": executions}),
        )?;
        eprintln!("{} executions traced -> {}", traced.len(), path.display());
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({"chain": plan.problem.name(), "planned_solved": plan.solved,
                "replays": verdicts.len(), "successes": ok, "verdicts": verdicts,
                "tasks_done": tasks_done, "replans": replans})
        );
    } else {
        println!(
            "{}: {ok} of {} executions succeeded (plan {}; chain tasks done per execution {:?} of {})",
            plan.problem.name(),
            verdicts.len(),
            if plan.solved { "solved" } else { "unsolved" },
            tasks_done,
            plan.problem.tasks.len()
        );
    }
    Ok(())
}

/// Arguments of `belt eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Methods, comma-separated: belt-sim, belt-task, belt-action (each optionally
    /// `:tdc<d>`, `:oracle<d>`, `:l2`, `:uniform`, then `+progress`, `+draws<n>`, `+aim<n>`, `+compose`, `+shortcut`, `+replan<r>`, `+hold<h>`), cem-sim,
    /// cem-task (optionally `+progress`: refit to the sequences that did the most chain tasks,
    /// not only the successful ones, and `+hold<h>`), lmp, chain-lmp. The default is every row of the
    /// paper's Table 1.
    #[arg(
        long,
        default_value = "belt-task,belt-sim,belt-action,cem-sim,cem-task,lmp,chain-lmp"
    )]
    methods: String,
    /// How many chains (drawn by --seed), or `all`.
    #[arg(long, default_value = "100")]
    chains: String,
    /// Chain length, 1 to 6 (the paper: Chain-4). Keep one length per results file.
    #[arg(long, default_value_t = 4)]
    length: usize,
    /// Executions per plan.
    #[arg(long, default_value_t = 9)]
    replays: usize,
    /// Seed (chain draw, starts, plans, executions).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// CEM refit iterations [default: 5].
    #[arg(long)]
    cem_iterations: Option<usize>,
    #[command(flatten)]
    planner: PlannerArgs,
    #[command(flatten)]
    models: ModelArgs,
    /// Only the chains at positions p with p % n == k (given as k/n).
    #[arg(long, default_value = "0/1", allow_hyphen_values = true)]
    shard: String,
    /// Results file (JSONL; a rerun skips what is already there).
    #[arg(long)]
    out: PathBuf,
}

/// Run `belt eval`.
pub fn eval(args: &EvalArgs) -> Result<()> {
    let d_cutoff = args.planner.checked_d_cutoff()?;
    if args.methods.split(',').any(|m| m.trim().is_empty()) {
        bail!(
            "--methods {:?} has an empty entry (two commas in a row, or a comma at either \
             end); give method names separated by single commas, e.g. belt-task,cem-task",
            args.methods
        );
    }
    let methods = args
        .methods
        .split(',')
        .map(|m| Method::parse(m.trim(), d_cutoff))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let takes_default = |m: &str| {
        let body = m.trim().split('+').next().unwrap_or_default();
        body.starts_with("belt-") && !body.contains(':')
    };
    if args.planner.d_cutoff.is_some() && !args.methods.split(',').any(takes_default) {
        eprintln!(
            "note: --d-cutoff is the cutoff of `belt-*` methods without a selector suffix; \
             none of --methods {} is one, so it changes nothing",
            args.methods
        );
    }
    for m in &methods {
        if let Method::Belt {
            selector,
            progress_first,
            goal_draws,
            ..
        } = m
        {
            let draws = format!("+draws{goal_draws}");
            for note in unused_cutoff_settings(
                &m.name(),
                *selector,
                progress_first.then_some("+progress"),
                (*goal_draws > 1).then_some(draws.as_str()),
            ) {
                eprintln!("note: {note}");
            }
        }
    }
    let runs_cem = methods.iter().any(|m| matches!(m, Method::Cem { .. }));
    match args.cem_iterations {
        Some(0) if runs_cem => bail!("--cem-iterations 0 runs no CEM; give at least 1 (default 5)"),
        Some(n) if !runs_cem => eprintln!(
            "note: --cem-iterations {n} changes no result: none of --methods {} is a cem-* \
             method (it is recorded in the results' settings: a resume gives it again)",
            args.methods
        ),
        _ => {}
    }
    if methods
        .iter()
        .all(|m| matches!(m, Method::Lmp | Method::ChainLmp { .. }))
    {
        // (The goal samples too: their goals are the chain's scripted ones.)
        let goals = args.models.goals.is_some().then_some("--goals");
        for flag in args.planner.given_planner_flags().into_iter().chain(goals) {
            eprintln!(
                "note: {flag} changes no result: lmp and chain-lmp run the policy towards the \
                 chain's scripted goals without a planner (it is recorded in the results' \
                 settings: a resume gives it again)"
            );
        }
    }
    // `belt-task` and `belt-task:tdc64` are one method: the names say so.
    let mut names: Vec<String> = methods.iter().map(Method::name).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        bail!(
            "--methods names {} twice (after defaults such as :tdc64 are filled in); give each \
             method once",
            w[0]
        );
    }
    let count = match args.chains.as_str() {
        "all" => None,
        n => Some(
            n.parse::<usize>()
                .with_context(|| format!("--chains {n}: give a number of chains or `all`"))?,
        ),
    };
    if count == Some(0) {
        bail!("--chains 0 runs nothing; give at least 1, or `all`");
    }
    let shard = parse_shard(&args.shard)?;
    if args.replays == 0 {
        bail!("--replays 0 runs nothing; give at least 1");
    }
    let need_tdc = methods.iter().any(|m| {
        matches!(
            m,
            Method::Belt {
                selector: SelectorKind::Tdc { .. },
                ..
            }
        )
    });
    let learned: Vec<ModelKind> = methods
        .iter()
        .filter_map(|m| match m {
            Method::Belt { model, .. } | Method::Cem { model, .. } => Some(*model),
            Method::Lmp | Method::ChainLmp { .. } => None,
        })
        .collect();
    // The results file (and the planner settings) are checked by the evaluation itself.
    crate::check_output_file("--out", &args.out, &[] as &[(&str, &Path)], None)?;
    let models = args
        .models
        .load(need_tdc, &learned, &args.planner.config().durations)?;
    crate::chains::check_length(args.length)?;
    let chains = select_chains(args.length, count, args.seed);
    if chains.is_empty() {
        bail!("there are no valid chains of length {}", args.length);
    }
    if shard.0 >= chains.len() {
        bail!(
            "--shard {}: shard k of n takes the chains at positions k, k + n, …, so this one \
             takes none of the {} chains; give k below {}",
            args.shard,
            chains.len(),
            chains.len()
        );
    }
    if count.is_some_and(|n| n > chains.len()) {
        eprintln!(
            "note: --chains {} asks for more Chain-{} chains than there are; running all {}",
            args.chains,
            args.length,
            chains.len()
        );
    }

    let cfg = EvalConfig {
        planner: args.planner.config(),
        replays: args.replays,
        seed: args.seed,
        cem_iterations: args
            .cem_iterations
            .unwrap_or(EvalConfig::default().cem_iterations),
        ..EvalConfig::default()
    };
    let total = methods.len()
        * chains
            .iter()
            .enumerate()
            .filter(|(p, _)| p % shard.1 == shard.0)
            .count();
    let bar = ProgressBar::new(total as u64);
    bar.set_style(crate::bar_style(
        "eval [{bar:40}] {pos}/{len} ({elapsed}<{eta}) {msg}",
    )?);
    let summary = run_eval(&methods, &chains, shard, &models, &cfg, &args.out, &|r| {
        bar.inc(1);
        bar.set_message(format!("{} {}", r.method, r.chain));
    })?;
    bar.finish_and_clear();
    if summary.cut_bytes > 0 {
        eprintln!(
            "{}: cut a partly written last line ({} bytes, left by an interrupted run) before appending",
            args.out.display(),
            summary.cut_bytes
        );
    }
    if summary.unchecked > 0 {
        eprintln!(
            "{}: {} of its records were written before records carried their run's settings; \
             they were taken to match this run's",
            args.out.display(),
            summary.unchecked
        );
    }
    if summary.partly_checked > 0 {
        eprintln!(
            "{}: {} of its records were written before records named their {}; those were \
             taken to match this run's",
            args.out.display(),
            summary.partly_checked,
            summary.unrecorded.join(", ")
        );
    }
    let rate = summary.pairs_per_hour().map_or(String::new(), |r| {
        format!(
            " in {:.1} s on {} thread{} ({r:.0} pairs per hour)",
            summary.seconds,
            summary.threads,
            if summary.threads == 1 { "" } else { "s" }
        )
    });
    println!(
        "{} (method, chain) pairs run{rate}, {} already in {}",
        summary.ran,
        summary.skipped,
        args.out.display()
    );
    Ok(())
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || anyhow::anyhow!("--shard {s}: give k/n with 0 <= k < n, e.g. 0/4");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (k.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
    if n == 0 || k >= n {
        return Err(bad());
    }
    Ok((k, n))
}

/// Arguments of `belt report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Result files from `belt eval` (shards are merged).
    #[arg(required = true)]
    results: Vec<PathBuf>,
    /// Output folder: report.md, report.json, bias.png and bias.svg.
    #[arg(long)]
    out: PathBuf,
    /// Print the report JSON as the last line.
    #[arg(long)]
    json: bool,
}

/// Run `belt report`.
pub fn report_cmd(args: &ReportArgs) -> Result<()> {
    // The notes head the report (report.md, report.json and what is printed).
    let (records, notes) = read_records_noting(&args.results)?;
    if records.is_empty() {
        bail!("no records in the result files; run `belt eval` first");
    }
    let rep = Report {
        notes,
        ..report(&records)?
    };
    let [md_path, json_path, png, svg] =
        ["report.md", "report.json", "bias.png", "bias.svg"].map(|f| args.out.join(f));
    let inputs: Vec<(&str, &PathBuf)> =
        args.results.iter().map(|r| ("a results file", r)).collect();
    for out in [&md_path, &json_path, &png, &svg] {
        crate::refuse_writing_over_inputs("--out", out, &inputs)?;
    }
    crate::check_output_folder("--out", &args.out)?;
    let md = rep.markdown();
    crate::write_output(&md_path, md.as_bytes())?;
    write_json(&json_path, &rep)?;
    belt_eval::report::bias_figure(&rep, &png)?;
    belt_eval::report::bias_figure(&rep, &svg)?;
    print!("{md}");
    if args.json {
        println!("{}", serde_json::to_string(&rep)?);
    }
    Ok(())
}
