//! The Learning-from-Play goal-reaching benchmark: for each of the 18 tasks, a scripted
//! execution provides the goal state; the policy, given only that goal, must do the task as
//! judged by the task's detector.

use crate::PolicyStepper;
use crate::{EvalError, Result};
use belt_learn::{Actor, Policy};
use belt_playground::Playground;
use belt_playground::detect::{detect, goal_index};
use belt_playground::skills::{DEFAULT_MAX_STEPS, run_skill, start_pose_for};
use belt_playground::symbolic::{self, SymState};
use belt_playground::task::Task;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Settings of [`policy_check`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalReachingConfig {
    /// Trials per task.
    pub trials: usize,
    /// Seed; task `k` uses its own stream, so results do not depend on thread count.
    pub seed: u64,
    /// Minimum rollout length in control steps; a task whose scripted execution took longer
    /// gets that long (its natural length).
    pub min_steps: usize,
    /// Redraw the latent plan from the plan proposal every this many steps (LfP replans).
    pub replan_every: usize,
    /// Scripted executions tried per trial to obtain a goal the task's detector accepts.
    pub goal_tries: usize,
    /// How actions are drawn from the policy's mixture head.
    pub action: ActionMode,
}

/// How an action is drawn from the policy's discretized-logistic mixture.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// Sample the mixture (as Learning from Play does).
    #[default]
    Sample,
    /// The mean of the most probable component, per action entry (no sampling noise).
    Greedy,
}

impl Default for GoalReachingConfig {
    fn default() -> Self {
        Self {
            trials: 20,
            seed: 1,
            min_steps: 96,
            replan_every: 32,
            goal_tries: 5,
            action: ActionMode::Sample,
        }
    }
}

/// Result per task.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskResult {
    /// Trials run.
    pub trials: usize,
    /// Success rate.
    pub success: f64,
}

/// Result of [`policy_check`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalReachingReport {
    /// Architecture name of the checkpoint ("lmp" or "gcbc").
    pub arch: String,
    /// Per-task results, by task name.
    pub tasks: BTreeMap<String, TaskResult>,
    /// Mean success over tasks.
    pub mean: f64,
}

/// One trial of the benchmark as [`policy_trace`] records it: what the policy was given and
/// what it did, step by step.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrialTrace {
    /// Task name.
    pub task: String,
    /// Trial index within the task (the same trial as in [`policy_check`] with this seed).
    pub trial: usize,
    /// The task's detector accepted the policy's states.
    pub success: bool,
    /// The simulation turned unstable and the rollout ended early (counted as a failure).
    pub unstable: bool,
    /// Steps the policy was given: max(`min_steps`, `scripted_steps`).
    pub horizon: usize,
    /// Length of the scripted execution that provided the goal.
    pub scripted_steps: usize,
    /// Start observation.
    pub start: Vec<f32>,
    /// Goal observation (from the scripted execution; [`goal_index`]).
    pub goal: Vec<f32>,
    /// Observation after each step.
    pub states: Vec<Vec<f32>>,
    /// Action of each step, in the environment's units ([`crate::layout::ACTION_NAMES`]).
    pub actions: Vec<Vec<f32>>,
}

impl TrialTrace {
    /// Closest Euclidean distance, over the start and every state, between the entries `a` of
    /// the state and the entries `b` of the goal (e.g. the gripper's position and the goal's).
    pub fn closest_to_goal(&self, a: &[usize], b: &[usize]) -> f64 {
        self.closest(a, b, |_| &self.goal)
    }

    /// Closest Euclidean distance, over the start and every state, between the entries `a`
    /// and `b` of the same state (e.g. the gripper's position and the block's).
    pub fn closest_within(&self, a: &[usize], b: &[usize]) -> f64 {
        self.closest(a, b, |x| x)
    }

    fn closest<'a>(
        &'a self,
        a: &[usize],
        b: &[usize],
        other: impl Fn(&'a [f32]) -> &'a [f32],
    ) -> f64 {
        std::iter::once(&self.start)
            .chain(&self.states)
            .map(|x| {
                let y = other(x);
                a.iter()
                    .zip(b)
                    .map(|(&i, &j)| f64::from(x[i] - y[j]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

fn to_f32(o: &[f64]) -> Vec<f32> {
    o.iter().map(|&v| v as f32).collect()
}

/// One trial: start admitting `task`, goal from a scripted execution, policy rollout. The
/// per-step `states` and `actions` are recorded only if `record` (a check needs the verdict
/// alone).
fn trial(
    env: &mut Playground,
    policy: &Policy,
    task: Task,
    starts: &[SymState],
    cfg: &GoalReachingConfig,
    record: bool,
    rng: &mut ChaCha8Rng,
) -> Result<TrialTrace> {
    for _ in 0..cfg.goal_tries {
        let s = starts[rng.random_range(0..starts.len())];
        let start = env.reset_to_pose(&start_pose_for(&s, rng))?;
        let saved = env.save();
        let scripted = run_skill(env, task, rng, DEFAULT_MAX_STEPS)?;
        if !detect(task, start.as_slice(), &scripted.states) {
            continue;
        }
        let Some(g) = goal_index(task, &scripted.states) else {
            continue;
        };
        let goal = to_f32(scripted.states[g].as_slice());
        let horizon = cfg.min_steps.max(scripted.steps);
        env.restore(&saved)?;
        let actor = match cfg.action {
            ActionMode::Sample => Actor::new(),
            ActionMode::Greedy => Actor::greedy(),
        };
        let obs = to_f32(start.as_slice());
        let rolled = roll(
            env,
            policy,
            actor,
            &obs,
            &goal,
            horizon,
            cfg.replan_every,
            rng,
        )?;
        // An unstable simulation is the policy's failure, not the benchmark's.
        let success = rolled.stable && detect(task, start.as_slice(), &rolled.states);
        return Ok(TrialTrace {
            task: task.name().to_string(),
            trial: 0,
            success,
            unstable: !rolled.stable,
            horizon,
            scripted_steps: scripted.steps,
            start: obs,
            goal,
            states: if record {
                rolled.states.iter().map(|o| to_f32(o.as_slice())).collect()
            } else {
                Vec::new()
            },
            actions: if record { rolled.actions } else { Vec::new() },
        });
    }
    Err(EvalError::NoGoal {
        task: task.name().to_string(),
        tries: cfg.goal_tries,
    })
}

/// A policy rollout: the observation and the action of every step until the horizon or the
/// step that made the simulation unstable (`stable` false; that step is not included).
pub(crate) struct Rolled {
    pub(crate) states: Vec<belt_playground::Observation>,
    pub(crate) actions: Vec<Vec<f32>>,
    pub(crate) stable: bool,
}

/// The policy towards `goal` for `steps` steps from `start` (the environment's current
/// state), the latent drawn from the plan proposal at the start and redrawn every
/// `replan_every` steps (0: never), the actor reset with it.
#[allow(clippy::too_many_arguments)]
pub(crate) fn roll(
    env: &mut Playground,
    policy: &Policy,
    actor: Actor,
    start: &[f32],
    goal: &[f32],
    steps: usize,
    replan_every: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Rolled> {
    let mut obs = start.to_vec();
    let mut z = policy.sample_z(&obs, goal, rng)?;
    let mut stepper = PolicyStepper::new(policy, actor);
    let mut states = Vec::with_capacity(steps);
    let mut actions = Vec::with_capacity(steps);
    for t in 0..steps {
        if t > 0 && replan_every > 0 && t.is_multiple_of(replan_every) {
            z = policy.sample_z(&obs, goal, rng)?;
            stepper.reset();
        }
        let Some(next) = stepper.step(env, policy, &obs, goal, &z, rng)? else {
            return Ok(Rolled {
                states,
                actions,
                stable: false,
            });
        };
        obs = to_f32(next.as_slice());
        states.push(next);
        actions.push(stepper.action.clone());
    }
    Ok(Rolled {
        states,
        actions,
        stable: true,
    })
}

/// The trials of one task, on the task's own random stream: `keep` decides whether each
/// trial's trace is returned (the count of successes always is).
fn run_task(
    policy: &Policy,
    task: Task,
    cfg: &GoalReachingConfig,
    keep: bool,
) -> Result<(usize, Vec<TrialTrace>)> {
    let starts: Vec<SymState> = symbolic::reset_states()
        .into_iter()
        .filter(|s| s.admits(task))
        .collect();
    if starts.is_empty() {
        return Err(EvalError::NoStart(task.name().to_string()));
    }
    let mut env = Playground::new()?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(task.index() as u64 + 1);
    let mut ok = 0;
    let mut kept = Vec::new();
    for k in 0..cfg.trials {
        let mut t = trial(&mut env, policy, task, &starts, cfg, keep, &mut rng)?;
        ok += usize::from(t.success);
        if keep {
            t.trial = k;
            kept.push(t);
        }
    }
    Ok((ok, kept))
}

fn check_trials(cfg: &GoalReachingConfig) -> Result<()> {
    if cfg.trials == 0 {
        return Err(EvalError::Parameter {
            name: "trials",
            value: "0".into(),
            accepted: "at least 1",
        });
    }
    Ok(())
}

/// The benchmark's trials of `tasks`, recorded step by step: trial `k` of a task is trial `k`
/// of [`policy_check`] with the same settings (the same start, goal and random draws), so a
/// failure seen in the check can be looked at here. In parallel over tasks, in `tasks` order.
pub fn policy_trace(
    policy: &Policy,
    cfg: &GoalReachingConfig,
    tasks: &[Task],
) -> Result<Vec<TrialTrace>> {
    check_trials(cfg)?;
    let per_task: Vec<Vec<TrialTrace>> = tasks
        .par_iter()
        .map(|&task| run_task(policy, task, cfg, true).map(|r| r.1))
        .collect::<Result<_>>()?;
    Ok(per_task.into_iter().flatten().collect())
}

/// Run the benchmark for every task (in parallel over tasks; deterministic per seed).
pub fn policy_check(policy: &Policy, cfg: &GoalReachingConfig) -> Result<GoalReachingReport> {
    check_trials(cfg)?;
    let results: Vec<(Task, usize)> = Task::ALL
        .par_iter()
        .map(|&task| run_task(policy, task, cfg, false).map(|r| (task, r.0)))
        .collect::<Result<_>>()?;
    let tasks: BTreeMap<String, TaskResult> = results
        .iter()
        .map(|&(t, ok)| {
            (
                t.name().to_string(),
                TaskResult {
                    trials: cfg.trials,
                    success: ok as f64 / cfg.trials as f64,
                },
            )
        })
        .collect();
    let mean = tasks.values().map(|r| r.success).sum::<f64>() / tasks.len() as f64;
    let arch = match policy.config().train.arch {
        belt_learn::Arch::Lmp => "lmp",
        belt_learn::Arch::Gcbc => "gcbc",
    };
    Ok(GoalReachingReport {
        arch: arch.to_string(),
        tasks,
        mean,
    })
}
