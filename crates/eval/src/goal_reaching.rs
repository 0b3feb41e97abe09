//! The Learning-from-Play goal-reaching benchmark: for each of the 18 tasks, a scripted
//! execution provides the goal state; the policy, given only that goal, must do the task as
//! judged by the task's detector.

use crate::PolicyStepper;
use crate::{EvalError, Result};
use belt_learn::{Actor, Policy};
use belt_playground::Playground;
use belt_playground::detect::{Thresholds, completion_index, detect, goal_index};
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

/// The edge lengths at which [`TaskResult::success_within`] counts the successes: BELT's
/// default edge durations T (the paper's 32, 64 and 96 control steps).
pub const WITHIN_STEPS: [usize; 3] = [32, 64, 96];

/// Result per task.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskResult {
    /// Trials run.
    pub trials: usize,
    /// Success rate.
    pub success: f64,
    /// Share of the trials done within each of [`WITHIN_STEPS`] policy steps: the success
    /// rate of one BELT edge of that length towards this goal.
    #[serde(default)]
    pub success_within: BTreeMap<usize, f64>,
    /// Mean policy steps until the task's detector fired, over the successful trials (`None`
    /// without one).
    #[serde(default)]
    pub mean_steps_to_success: Option<f64>,
    /// Mean length of the scripted executions that provided the goals.
    #[serde(default)]
    pub mean_scripted_steps: f64,
}

impl TaskResult {
    /// The figures of a task's trials.
    pub fn of(trials: &[TrialTrace]) -> Self {
        let n = trials.len().max(1) as f64;
        let done: Vec<usize> = trials.iter().filter_map(|t| t.steps_to_success).collect();
        let success_within = WITHIN_STEPS
            .iter()
            .map(|&k| (k, done.iter().filter(|&&d| d <= k).count() as f64 / n))
            .collect();
        Self {
            trials: trials.len(),
            success: done.len() as f64 / n,
            success_within,
            mean_steps_to_success: (!done.is_empty())
                .then(|| done.iter().sum::<usize>() as f64 / done.len() as f64),
            mean_scripted_steps: trials.iter().map(|t| t.scripted_steps as f64).sum::<f64>() / n,
        }
    }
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
    /// Mean over tasks of [`TaskResult::success_within`].
    #[serde(default)]
    pub mean_within: BTreeMap<usize, f64>,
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
    /// Policy steps until the detector fired (`None` on failure).
    #[serde(default)]
    pub steps_to_success: Option<usize>,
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
        let steps_to_success = if rolled.stable {
            completion_index(
                task,
                &Thresholds::default(),
                start.as_slice(),
                &rolled.states,
            )
            .map(|i| i + 1)
        } else {
            None
        };
        return Ok(TrialTrace {
            task: task.name().to_string(),
            trial: 0,
            success: steps_to_success.is_some(),
            steps_to_success,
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

/// The trials of one task, on the task's own random stream: `record` decides whether each
/// trial's states and actions are kept in its trace.
fn run_task(
    policy: &Policy,
    task: Task,
    cfg: &GoalReachingConfig,
    record: bool,
) -> Result<Vec<TrialTrace>> {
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
    let mut traces = Vec::with_capacity(cfg.trials);
    for k in 0..cfg.trials {
        let mut t = trial(&mut env, policy, task, &starts, cfg, record, &mut rng)?;
        t.trial = k;
        traces.push(t);
    }
    Ok(traces)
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
        .map(|&task| run_task(policy, task, cfg, true))
        .collect::<Result<_>>()?;
    Ok(per_task.into_iter().flatten().collect())
}

/// Run the benchmark for every task (in parallel over tasks; deterministic per seed).
pub fn policy_check(policy: &Policy, cfg: &GoalReachingConfig) -> Result<GoalReachingReport> {
    check_trials(cfg)?;
    let tasks: BTreeMap<String, TaskResult> = Task::ALL
        .par_iter()
        .map(|&task| {
            run_task(policy, task, cfg, false)
                .map(|traces| (task.name().to_string(), TaskResult::of(&traces)))
        })
        .collect::<Result<_>>()?;
    let n = tasks.len() as f64;
    let mean = tasks.values().map(|r| r.success).sum::<f64>() / n;
    let mean_within = WITHIN_STEPS
        .iter()
        .map(|k| {
            (
                *k,
                tasks.values().map(|r| r.success_within[k]).sum::<f64>() / n,
            )
        })
        .collect();
    let arch = match policy.config().train.arch {
        belt_learn::Arch::Lmp => "lmp",
        belt_learn::Arch::Gcbc => "gcbc",
    };
    Ok(GoalReachingReport {
        arch: arch.to_string(),
        tasks,
        mean,
        mean_within,
    })
}
