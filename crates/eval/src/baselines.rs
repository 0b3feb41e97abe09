//! The paper's baselines, with the same policy as BELT (paper §4 "Baselines"):
//!
//! - [`chain_lmp`]: the Chain-LMP oracle, given the chain's four subtask goals in order (taken
//!   from a scripted execution of the chain that the chain detector accepts).
//! - [`single_goal_lmp`]: LMP given one goal state that satisfies every subtask, where such a
//!   state exists (the scripted execution's final state, if each subtask's detector accepts
//!   the jump from the start to it).
//! - [`cem`]: the cross-entropy method in task space: a sequence of one task (goal + latent
//!   noise + duration) per chain stage, rolled out with the simulator or a learned model,
//!   the sampling distribution refit to the elite sequences; the same budget of edge
//!   rollouts as BELT.

use belt_core::{PlanRng, Propagator, SuccessDetector};
use belt_learn::Policy;
use belt_playground::Playground;
use belt_playground::detect::{ChainDetector, detect, goal_index};
use belt_playground::layout::OBS_DIM;
use belt_playground::skills::{DEFAULT_MAX_STEPS, run_skill};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::planning::{
    ChainProblem, GoalBank, PgState, PgTask, PlanEdge, aims_at_next_task, replay, run_policy, track,
};
use crate::{EvalError, Result};

/// Subtask goals of a chain from a scripted execution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScriptedGoals {
    /// The goal state of each subtask's scripted segment (its end, or for a button press the
    /// last state with the light on: [`goal_index`]).
    pub goals: Vec<Vec<f32>>,
    /// Control steps of each subtask's scripted segment.
    pub steps: Vec<usize>,
}

/// Runs the chain's skills from the problem's start until the chain detector accepts an
/// execution (at most `tries`), and returns its subtask end states; `None` if none did.
pub fn scripted_goals(
    problem: &ChainProblem,
    seed: u64,
    tries: usize,
) -> Result<Option<ScriptedGoals>> {
    let mut env = Playground::new()?;
    let detector = problem.detector();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..tries {
        let root = problem.reset(&mut env)?;
        let mut traj = vec![root.obs.to_vec()];
        let mut goals = Vec::new();
        let mut steps = Vec::new();
        let mut ok = true;
        for &task in &problem.tasks {
            match run_skill(&mut env, task, &mut rng, DEFAULT_MAX_STEPS) {
                Ok(out) => {
                    let Some(g) = goal_index(task, &out.states) else {
                        ok = false;
                        break;
                    };
                    goals.push(out.states[g].as_slice().iter().map(|&v| v as f32).collect());
                    steps.push(out.steps);
                    traj.extend(out.states.iter().map(|o| o.as_slice().to_vec()));
                }
                Err(belt_playground::PlaygroundError::Unstable { .. }) => {
                    ok = false;
                    break;
                }
                Err(e) => return Err(e.into()),
            }
        }
        if ok && detector.check_whole(&traj) {
            return Ok(Some(ScriptedGoals { goals, steps }));
        }
    }
    Ok(None)
}

/// Settings of the goal-conditioned baselines' control loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalRunConfig {
    /// Smallest number of steps given to one goal; a subtask whose scripted segment took longer
    /// gets that long.
    pub min_steps: usize,
    /// Redraw the latent plan from the plan proposal every this many steps.
    pub replan_every: usize,
    /// Scripted executions tried to obtain the goals.
    pub goal_tries: usize,
    /// 1: each goal runs its steps. Above 1 (the Chain-LMP oracle only): a goal that would
    /// complete the chain's next task runs until the detector sees that task done, for at most
    /// `hold` times its steps.
    #[serde(default = "one")]
    pub hold: usize,
}

fn one() -> usize {
    1
}

impl Default for GoalRunConfig {
    fn default() -> Self {
        Self {
            min_steps: 96,
            replan_every: 32,
            goal_tries: 5,
            hold: 1,
        }
    }
}

/// What a goal-conditioned baseline did on one chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineOutcome {
    /// Whether the baseline applies (a single goal state exists, scripted goals were found).
    pub applicable: bool,
    /// Chain-detector verdict of each execution (empty when not applicable).
    pub replays: Vec<bool>,
}

/// Runs the policy towards each of `goals` in turn (`steps[i]` steps for goal `i`), redrawing
/// the latent every `replan_every` steps; the whole trajectory, root first. With `hold` above
/// 1, a goal that would complete the chain's next task is held until the detector sees that
/// task done, for at most `hold` times its steps (as [`crate::planning::execute_traced`]).
fn run_goals(
    env: &mut Playground,
    problem: &ChainProblem,
    detector: &ChainDetector,
    policy: &Policy,
    goals: &[(Vec<f32>, usize)],
    cfg: &GoalRunConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Option<Vec<[f64; OBS_DIM]>>> {
    let root = problem.reset(env)?;
    let mut traj = vec![root.obs];
    let mut progress = detector.start(&root.obs);
    for (goal, steps) in goals {
        let before = progress.next;
        let last = traj.last().copied().unwrap_or(root.obs);
        let aims = cfg.hold > 1 && aims_at_next_task(detector, &progress, &last, goal);
        let mut left = if aims {
            steps.saturating_mul(cfg.hold)
        } else {
            *steps
        };
        while left > 0 {
            let chunk = if cfg.replan_every == 0 {
                left
            } else {
                left.min(cfg.replan_every)
            }
            .min(u32::MAX as usize);
            let last = traj.last().copied().unwrap_or(root.obs);
            let start: Vec<f32> = last.iter().map(|&v| v as f32).collect();
            let z = policy.sample_z(&start, goal, rng)?;
            let mut played = 0;
            let ok = run_policy(env, policy, &start, goal, &z, chunk as u32, rng, |o| {
                played += 1;
                let done = track(detector, &mut progress, &mut traj, o);
                !(aims && done > before)
            })?;
            if !ok {
                return Ok(None);
            }
            left -= played;
            if aims && progress.next > before {
                break;
            }
        }
    }
    Ok(Some(traj))
}

fn replay_goals(
    problem: &ChainProblem,
    policy: &Policy,
    goals: &[(Vec<f32>, usize)],
    cfg: &GoalRunConfig,
    replays: usize,
    seed: u64,
) -> Result<Vec<bool>> {
    replay(problem, replays, seed, |env, detector, rng| {
        Ok(run_goals(env, problem, detector, policy, goals, cfg, rng)?
            .is_some_and(|t| detector.check_whole(&t)))
    })
}

/// The Chain-LMP oracle: the policy given the chain's subtask goals one after another.
pub fn chain_lmp(
    problem: &ChainProblem,
    policy: &Policy,
    cfg: &GoalRunConfig,
    replays: usize,
    seed: u64,
) -> Result<BaselineOutcome> {
    let Some(sg) = scripted_goals(problem, seed, cfg.goal_tries)? else {
        return Ok(BaselineOutcome {
            applicable: false,
            replays: Vec::new(),
        });
    };
    let goals: Vec<(Vec<f32>, usize)> = sg
        .goals
        .into_iter()
        .zip(sg.steps)
        .map(|(g, s)| (g, s.max(cfg.min_steps)))
        .collect();
    Ok(BaselineOutcome {
        applicable: true,
        replays: replay_goals(problem, policy, &goals, cfg, replays, seed)?,
    })
}

/// LMP given a single goal state satisfying the whole chain, where one exists: the final state
/// of a scripted execution, if every subtask's detector accepts the jump from the start to it.
pub fn single_goal_lmp(
    problem: &ChainProblem,
    policy: &Policy,
    cfg: &GoalRunConfig,
    replays: usize,
    seed: u64,
) -> Result<BaselineOutcome> {
    let none = BaselineOutcome {
        applicable: false,
        replays: Vec::new(),
    };
    let Some(sg) = scripted_goals(problem, seed, cfg.goal_tries)? else {
        return Ok(none);
    };
    let Some(last) = sg.goals.last() else {
        return Ok(none);
    };
    let mut env = Playground::new()?;
    let root = problem.reset(&mut env)?;
    let end: Vec<f64> = last.iter().map(|&v| f64::from(v)).collect();
    let satisfies_all = problem
        .tasks
        .iter()
        .all(|&t| detect(t, &root.obs, [end.as_slice()]));
    if !satisfies_all {
        return Ok(none);
    }
    let steps: usize = sg.steps.iter().map(|&s| s.max(cfg.min_steps)).sum();
    let goals = vec![(last.clone(), steps)];
    // Its one goal completes every task: it runs its steps (holding it would end at the first).
    let open = GoalRunConfig { hold: 1, ..*cfg };
    Ok(BaselineOutcome {
        applicable: true,
        replays: replay_goals(problem, policy, &goals, &open, replays, seed)?,
    })
}

/// Settings of [`cem`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CemConfig {
    /// Refit iterations.
    pub iterations: usize,
    /// Sequences per iteration.
    pub population: usize,
    /// Elite sequences the distribution is refit to.
    pub elites: usize,
    /// Edge durations to choose from (control steps).
    pub durations: Vec<u32>,
    /// Floor on the refit standard deviations (normalised units), so the search keeps
    /// exploring.
    pub min_std: f32,
    /// Which sequences the distribution is refit to.
    #[serde(default)]
    pub refit: CemRefit,
    /// Seed.
    pub seed: u64,
}

impl CemConfig {
    /// A configuration spending `edges` edge rollouts of the `durations` on a chain of
    /// `stages` tasks, in `iterations` rounds (the BELT comparison: `edges` and `durations`
    /// are BELT's samples and durations).
    pub fn with_budget(
        edges: usize,
        stages: usize,
        iterations: usize,
        durations: Vec<u32>,
        seed: u64,
    ) -> Self {
        let population = (edges / (stages.max(1) * iterations.max(1))).max(2);
        Self {
            iterations: iterations.max(1),
            population,
            elites: (population / 10).max(2),
            durations,
            min_std: 0.05,
            refit: CemRefit::Successful,
            seed,
        }
    }
}

/// Which sequences of an iteration [`cem`] refits its distribution to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CemRefit {
    /// The paper's: every sequence that completes the chain (as the propagator predicts it);
    /// after an iteration with none the distribution stays as it was, so until a first success
    /// CEM draws as its first iteration does.
    #[default]
    Successful,
    /// The [`CemConfig::elites`] sequences with the most chain tasks done, then the lowest
    /// cost: the chain detector's partial progress, which the paper's binary success check
    /// does not give, steers the search before any sequence succeeds.
    Progress,
}

/// The outcome of [`cem`]: the best sequence found and its bookkeeping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CemOutcome {
    /// Whether some evaluated sequence completed the chain (by the model's prediction).
    pub solved: bool,
    /// The best sequence (cheapest solved one, else the one with most tasks done).
    pub edges: Vec<PlanEdge>,
    /// Chain tasks the best sequence completes (as predicted).
    pub tasks_done: usize,
    /// Its cost (control steps).
    pub cost: u64,
    /// Edge rollouts spent.
    pub edges_rolled: usize,
}

/// One stage's sampling distribution.
#[derive(Debug, Clone)]
struct StageDist {
    goal_mean: Vec<f32>,
    goal_std: Vec<f32>,
    noise_mean: Vec<f32>,
    noise_std: Vec<f32>,
    duration_p: Vec<f64>,
}

/// One evaluated sequence.
#[derive(Clone)]
struct Candidate {
    tasks: Vec<(PgTask, u32)>,
    done: usize,
    cost: u64,
    zs: Vec<Vec<f32>>,
}

/// The cross-entropy method in task space (paper §4: "CEM was implemented in the task space to
/// select four sequential tasks ... rolled out with the simulator and task-model ... refit to
/// successful trajectories").
///
/// Iteration 0 draws each stage's goal from the goal bank (the same samples as BELT) and its
/// latent noise from N(0, I); later iterations draw from per-stage diagonal Gaussians (goal in
/// units of the bank's spread, latent noise) and duration categoricals refit to the sequences
/// [`CemConfig::refit`] names: by default the successful ones, as the paper says.
pub fn cem(
    problem: &ChainProblem,
    policy: &Policy,
    bank: &GoalBank,
    propagator: &mut dyn Propagator<PgState, PgTask>,
    cfg: &CemConfig,
) -> Result<CemOutcome> {
    if cfg.durations.is_empty() || cfg.population == 0 || cfg.elites == 0 {
        return Err(EvalError::Parameter {
            name: "cem",
            value: format!(
                "population {}, elites {}, {} durations",
                cfg.population,
                cfg.elites,
                cfg.durations.len()
            ),
            accepted: "a positive population and elite count and at least one duration",
        });
    }
    let stages = problem.tasks.len();
    let zdim = policy.latent_dim();
    let bank_std = bank_spread(bank);
    let mut env = Playground::new()?;
    let root = problem.reset(&mut env)?;
    let detector = problem.detector();
    let mut rng = PlanRng::seed_from_u64(cfg.seed);
    let mut dists: Option<Vec<StageDist>> = None;
    let mut best: Option<Candidate> = None;
    let mut rolled = 0usize;
    for _ in 0..cfg.iterations {
        let mut pop = Vec::with_capacity(cfg.population);
        for _ in 0..cfg.population {
            let tasks: Vec<(PgTask, u32)> = (0..stages)
                .map(|s| draw_stage(dists.as_ref().map(|d| &d[s]), bank, cfg, zdim, &mut rng))
                .collect();
            // Roll the sequence out, stage after stage, tracking the chain detector.
            let mut state = root.clone();
            let mut progress = detector.start(&root);
            let mut cost = 0u64;
            let mut zs = Vec::with_capacity(stages);
            for (task, steps) in &tasks {
                zs.push(policy.z_from_noise(&state.obs32, &task.goal, &task.noise)?);
                let edge = propagator
                    .propagate(&state, task, *steps, &mut rng)
                    .map_err(|e| EvalError::Propagate(e.to_string()))?;
                rolled += 1;
                cost += u64::from(*steps);
                progress = detector.advance(&progress, &state, &edge.states);
                match edge.states.into_iter().last() {
                    Some(s) => state = s,
                    None => break,
                }
            }
            pop.push(Candidate {
                tasks,
                done: progress.next,
                cost,
                zs,
            });
        }
        pop.sort_by(|a, b| b.done.cmp(&a.done).then(a.cost.cmp(&b.cost)));
        if best.as_ref().is_none_or(|b| {
            (pop[0].done, std::cmp::Reverse(pop[0].cost)) > (b.done, std::cmp::Reverse(b.cost))
        }) {
            best = Some(pop[0].clone());
        }
        // `pop` is sorted by tasks done, so the successful sequences come first.
        let elites = match cfg.refit {
            CemRefit::Successful => &pop[..pop.iter().take_while(|c| c.done >= stages).count()],
            CemRefit::Progress => &pop[..cfg.elites.min(pop.len())],
        };
        if !elites.is_empty() {
            dists = Some(
                (0..stages)
                    .map(|s| refit(elites, s, &bank_std, cfg))
                    .collect(),
            );
        }
    }
    let best = best.ok_or(EvalError::Parameter {
        name: "cem",
        value: "0 iterations".into(),
        accepted: "at least one iteration",
    })?;
    let edges = best
        .tasks
        .iter()
        .zip(best.zs)
        .map(|((task, steps), z)| PlanEdge {
            task: task.clone(),
            steps: *steps,
            z,
            object: None,
        })
        .collect();
    Ok(CemOutcome {
        solved: best.done >= stages,
        edges,
        tasks_done: best.done,
        cost: best.cost,
        edges_rolled: rolled,
    })
}

/// Per-entry standard deviation of the bank's goals (at least 1e-3).
fn bank_spread(bank: &GoalBank) -> Vec<f32> {
    let n = bank.goals.len().max(1) as f64;
    let mut mean = vec![0f64; OBS_DIM];
    for g in &bank.goals {
        for (m, &v) in mean.iter_mut().zip(g) {
            *m += f64::from(v) / n;
        }
    }
    let mut var = [0f64; OBS_DIM];
    for g in &bank.goals {
        for ((s, &v), &m) in var.iter_mut().zip(g).zip(&mean) {
            *s += (f64::from(v) - m).powi(2) / n;
        }
    }
    var.iter().map(|&v| (v.sqrt() as f32).max(1e-3)).collect()
}

fn draw_stage(
    dist: Option<&StageDist>,
    bank: &GoalBank,
    cfg: &CemConfig,
    zdim: usize,
    rng: &mut PlanRng,
) -> (PgTask, u32) {
    let normal = |rng: &mut PlanRng| -> f32 { rng.sample(StandardNormal) };
    match dist {
        None => {
            let goal = bank.goals[rng.random_range(0..bank.goals.len())].clone();
            let noise = (0..zdim).map(|_| normal(rng)).collect();
            let steps = cfg.durations[rng.random_range(0..cfg.durations.len())];
            (
                PgTask {
                    goal,
                    noise,
                    compose: None,
                },
                steps,
            )
        }
        Some(d) => {
            let goal = d
                .goal_mean
                .iter()
                .zip(&d.goal_std)
                .map(|(&m, &s)| m + s * normal(rng))
                .collect();
            let noise = d
                .noise_mean
                .iter()
                .zip(&d.noise_std)
                .map(|(&m, &s)| m + s * normal(rng))
                .collect();
            let u: f64 = rng.random();
            let mut acc = 0.0;
            let mut k = d.duration_p.len() - 1;
            for (i, &p) in d.duration_p.iter().enumerate() {
                acc += p;
                if u < acc {
                    k = i;
                    break;
                }
            }
            (
                PgTask {
                    goal,
                    noise,
                    compose: None,
                },
                cfg.durations[k],
            )
        }
    }
}

/// Diagonal Gaussian (the goal's spread floored at a fraction of the bank's) and duration frequencies of stage
/// `s` over the elites.
fn refit(elites: &[Candidate], s: usize, bank_std: &[f32], cfg: &CemConfig) -> StageDist {
    let n = elites.len().max(1) as f32;
    let moments = |get: &dyn Fn(&Candidate) -> &[f32], dim: usize| {
        let mut mean = vec![0f32; dim];
        for c in elites {
            for (m, &v) in mean.iter_mut().zip(get(c)) {
                *m += v / n;
            }
        }
        let mut var = vec![0f32; dim];
        for c in elites {
            for ((q, &v), &m) in var.iter_mut().zip(get(c)).zip(&mean) {
                *q += (v - m) * (v - m) / n;
            }
        }
        (mean, var)
    };
    let (goal_mean, goal_var) = moments(&|c| &c.tasks[s].0.goal, OBS_DIM);
    let zdim = elites.first().map_or(0, |c| c.tasks[s].0.noise.len());
    let (noise_mean, noise_var) = moments(&|c| &c.tasks[s].0.noise, zdim);
    let goal_std = goal_var
        .iter()
        .zip(bank_std)
        .map(|(&v, &b)| v.sqrt().max(cfg.min_std * b))
        .collect();
    let noise_std = noise_var
        .iter()
        .map(|&v| v.sqrt().max(cfg.min_std))
        .collect();
    let mut duration_p = vec![0.0; cfg.durations.len()];
    for c in elites {
        if let Some(k) = cfg.durations.iter().position(|&d| d == c.tasks[s].1) {
            duration_p[k] += 1.0;
        }
    }
    // A little mass on every duration keeps each one reachable.
    let total: f64 = duration_p.iter().sum::<f64>() + 0.1 * duration_p.len() as f64;
    for p in &mut duration_p {
        *p = (*p + 0.1) / total;
    }
    StageDist {
        goal_mean,
        goal_std,
        noise_mean,
        noise_std,
        duration_p,
    }
}
