//! BELT on the playground: the planner core's traits realised with the MuJoCo scene, the
//! learned policy and the learned models (paper Algorithm 1, DESIGN §6).
//!
//! - [`PgState`]: a tree node's state — the observation (f64 for the detectors, f32 for the
//!   networks) and, where the node came from the simulator, its saved [`SimState`] so an edge
//!   can branch from it.
//! - [`PgTask`]: a task in BELT's task space — a goal observation from D_π and the
//!   standard-normal noise of the latent plan. The latent itself is `mu + sigma * noise` of the
//!   plan proposal p(z | x, goal) at whichever state the task starts in
//!   ([`Policy::z_from_noise`]), so a task means the same thing in planning and in execution.
//! - [`GoalBank`] / [`BankSampler`]: BELT's goal samples, states drawn from D_π.
//! - [`SimPropagator`]: edges are policy rollouts in the simulator, restored from the parent's
//!   saved state (full trajectories).
//! - [`ChainProblem`]: a chain of tasks and the start it is planned from.
//! - [`plan_chain`] and [`execute`]: one plan, and its replays by the policy in the simulator.

use std::path::Path;
use std::sync::Arc;

use belt_core::{
    Belt, Edge, NearestL2, NodeId, Observation as CoreObservation, PlanRng, PlanStatus,
    PlannerConfig, Propagator, Selector, SelectorKind, SuccessDetector, TaskSampler, TdcCutoff,
    Uniform,
};
use belt_learn::{Actor, PlayData, Policy, RolloutData, Tdc};
use belt_playground::detect::{ChainDetector, ChainProgress};
use belt_playground::layout::{OBS_DIM, Observation};
use belt_playground::skills::start_pose_for;
use belt_playground::symbolic::{self, SymState};
use belt_playground::task::Task;
use belt_playground::{Playground, SimState, StartPose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::PolicyStepper;
use crate::{EvalError, Result};

/// A node state of BELT on the playground.
#[derive(Debug, Clone)]
pub struct PgState {
    /// The observation, as the detectors read it.
    pub obs: [f64; OBS_DIM],
    /// The same observation in f32, as the networks and selectors read it.
    pub obs32: [f32; OBS_DIM],
    /// The simulator state at this node, where the node came from the simulator and edges may
    /// branch from it (intermediate edge states and model predictions carry none).
    pub sim: Option<Arc<SimState>>,
}

impl PgState {
    /// A state from an observation vector.
    pub fn new(obs: [f64; OBS_DIM], sim: Option<Arc<SimState>>) -> Self {
        let mut obs32 = [0f32; OBS_DIM];
        for (o, &v) in obs32.iter_mut().zip(&obs) {
            *o = v as f32;
        }
        Self { obs, obs32, sim }
    }

    /// A state from an f32 vector (a model prediction).
    pub fn from_f32(obs32: &[f32]) -> Result<Self> {
        if obs32.len() != OBS_DIM {
            return Err(EvalError::Parameter {
                name: "state",
                value: format!("{} entries", obs32.len()),
                accepted: "the playground's 23-entry observation",
            });
        }
        let mut obs = [0f64; OBS_DIM];
        for (o, &v) in obs.iter_mut().zip(obs32) {
            *o = f64::from(v);
        }
        Ok(Self::new(obs, None))
    }

    /// A state from a playground observation.
    pub fn from_observation(o: &Observation, sim: Option<Arc<SimState>>) -> Self {
        let mut obs = [0f64; OBS_DIM];
        obs.copy_from_slice(o.as_slice());
        Self::new(obs, sim)
    }
}

impl CoreObservation for PgState {
    fn observation(&self) -> &[f32] {
        &self.obs32
    }
}

impl AsRef<[f64]> for PgState {
    fn as_ref(&self) -> &[f64] {
        &self.obs
    }
}

/// A task of BELT's task space: a goal observation and the latent plan's noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PgTask {
    /// Goal observation (layout v1, 23 entries).
    pub goal: Vec<f32>,
    /// Standard-normal noise of the latent plan (the policy's latent size; empty for GCBC).
    pub noise: Vec<f32>,
}

/// BELT's goal samples: observations drawn from D_π (the policy's own rollouts), as the paper's
/// "2500 samples drawn from demonstration data of the policy rollouts".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalBank {
    /// Layout hash of the observations (16 hex digits).
    pub layout_hash: String,
    /// Where the samples came from.
    pub source: String,
    /// Seed of the draw.
    pub seed: u64,
    /// The goal observations.
    pub goals: Vec<Vec<f32>>,
}

impl GoalBank {
    /// Draws `count` states uniformly from the rows of a D_π folder (or of play data).
    pub fn draw(dir: &Path, count: usize, seed: u64) -> Result<Self> {
        if count == 0 {
            return Err(EvalError::Parameter {
                name: "count",
                value: "0".into(),
                accepted: "at least 1 goal sample",
            });
        }
        let play: PlayData = match RolloutData::load(dir) {
            Ok(r) => r.play,
            Err(_) => PlayData::load(dir)?,
        };
        let layout = crate::layout::layout_info();
        if play.sidecar.meta.layout.hash != layout.hash {
            return Err(EvalError::Layout {
                what: dir.display().to_string(),
                found: play.sidecar.meta.layout.hash.clone(),
                expected: layout.hash,
            });
        }
        let rows = play.rows();
        if rows == 0 {
            return Err(EvalError::Parameter {
                name: "data",
                value: dir.display().to_string(),
                accepted: "a folder with at least one row",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let goals = (0..count)
            .map(|_| play.state(rng.random_range(0..rows)).to_vec())
            .collect();
        Ok(Self {
            layout_hash: play.sidecar.meta.layout.hash.clone(),
            source: dir.display().to_string(),
            seed,
            goals,
        })
    }

    /// Reads a bank written by [`GoalBank::save`], checking its layout.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let bank: Self = serde_json::from_str(&text).map_err(|e| EvalError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let expected = crate::layout::layout_info().hash;
        if bank.layout_hash != expected {
            return Err(EvalError::Layout {
                what: path.display().to_string(),
                found: bank.layout_hash,
                expected,
            });
        }
        if bank.goals.is_empty() || bank.goals.iter().any(|g| g.len() != OBS_DIM) {
            return Err(EvalError::Format {
                path: path.to_path_buf(),
                reason: format!("needs at least one goal of {OBS_DIM} entries each"),
            });
        }
        Ok(bank)
    }

    /// Writes the bank as JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string(self).map_err(|e| EvalError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        std::fs::write(path, text).map_err(|source| EvalError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// Samples BELT tasks: a goal from the bank, fresh latent noise.
#[derive(Debug, Clone)]
pub struct BankSampler {
    bank: Arc<GoalBank>,
    latent_dim: usize,
}

impl BankSampler {
    /// A sampler over `bank` for a policy with `latent_dim` latent entries.
    pub fn new(bank: Arc<GoalBank>, latent_dim: usize) -> Self {
        Self { bank, latent_dim }
    }

    /// Draws one task.
    pub fn draw(&self, rng: &mut impl Rng) -> PgTask {
        let goal = self.bank.goals[rng.random_range(0..self.bank.goals.len())].clone();
        let noise = (0..self.latent_dim)
            .map(|_| rng.sample(StandardNormal))
            .collect();
        PgTask { goal, noise }
    }
}

impl TaskSampler for BankSampler {
    type Task = PgTask;

    fn sample(&mut self, rng: &mut PlanRng) -> PgTask {
        self.draw(rng)
    }

    fn goal<'a>(&self, task: &'a PgTask) -> Option<&'a [f32]> {
        Some(&task.goal)
    }
}

/// Runs the policy towards `task` for `steps` steps from the environment's current state,
/// calling `each` with every observation. An unstable simulation ends the rollout early
/// (`Ok(false)`): that is the policy's failure, not an error.
pub fn roll_policy(
    env: &mut Playground,
    policy: &Policy,
    start: &[f32],
    task: &PgTask,
    steps: u32,
    rng: &mut impl Rng,
    mut each: impl FnMut(&Observation),
) -> Result<bool> {
    let z = policy.z_from_noise(start, &task.goal, &task.noise)?;
    run_policy(env, policy, start, &task.goal, &z, steps, rng, |o| {
        each(o);
        true
    })
}

/// Edges by the simulator: the policy rolled out in MuJoCo from the parent's saved state.
pub struct SimPropagator {
    env: Playground,
    policy: Arc<Policy>,
}

impl SimPropagator {
    /// A propagator with its own scene.
    pub fn new(policy: Arc<Policy>) -> Result<Self> {
        Ok(Self {
            env: Playground::new()?,
            policy,
        })
    }
}

impl Propagator<PgState, PgTask> for SimPropagator {
    fn propagate(
        &mut self,
        from: &PgState,
        task: &PgTask,
        steps: u32,
        rng: &mut PlanRng,
    ) -> std::result::Result<Edge<PgState>, belt_core::BoxError> {
        let sim = from
            .sim
            .as_ref()
            .ok_or("the simulator propagator needs a node with a saved simulator state")?;
        self.env.restore(sim)?;
        let mut states = Vec::with_capacity(steps as usize);
        let ok = roll_policy(
            &mut self.env,
            &self.policy,
            &from.obs32,
            task,
            steps,
            rng,
            |o| states.push(PgState::from_observation(o, None)),
        )?;
        if !ok || states.is_empty() {
            // The policy made the simulation unstable: the edge leaves the scene where the
            // parent had it (an edge that achieved nothing), so the search goes on.
            return Ok(Edge::trajectory(vec![from.clone()]));
        }
        if let Some(last) = states.last_mut() {
            last.sim = Some(Arc::new(self.env.save()));
        }
        Ok(Edge::trajectory(states))
    }
}

/// A chain to plan and the start it is planned from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainProblem {
    /// The chain's tasks, in order.
    pub tasks: Vec<Task>,
    /// The symbolic start state (one of the reset states admitting the chain).
    pub start: SymState,
    /// The explicit start pose the scene is reset to.
    pub pose: StartPose,
}

impl ChainProblem {
    /// A problem for `tasks`: a start admitting the chain and its pose, drawn from `seed`.
    pub fn new(tasks: Vec<Task>, seed: u64) -> Result<Self> {
        let starts = symbolic::admitting_starts(&tasks);
        if tasks.is_empty() || starts.is_empty() {
            return Err(EvalError::Parameter {
                name: "chain",
                value: tasks.iter().map(|t| t.name()).collect::<Vec<_>>().join(","),
                accepted: "a non-empty chain that some reset state admits (see `belt chains`)",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let start = starts[rng.random_range(0..starts.len())];
        let pose = start_pose_for(&start, &mut rng);
        Ok(Self { tasks, start, pose })
    }

    /// Task names joined by commas.
    pub fn name(&self) -> String {
        self.tasks
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(",")
    }

    /// The chain detector.
    pub fn detector(&self) -> ChainDetector {
        ChainDetector::new(self.tasks.clone())
    }

    /// Resets `env` to the start and returns the root state (with its simulator state).
    pub fn reset(&self, env: &mut Playground) -> Result<PgState> {
        let o = env.reset_to_pose(&self.pose)?;
        Ok(PgState::from_observation(&o, Some(Arc::new(env.save()))))
    }
}

/// Which propagator BELT grows edges with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// The policy in the simulator.
    Sim,
    /// The learned task model, one jump per edge.
    Task,
    /// The learned action model, rolled out step by step.
    Action,
}

impl ModelKind {
    /// Parses "sim", "task" or "action".
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "sim" => Ok(Self::Sim),
            "task" => Ok(Self::Task),
            "action" => Ok(Self::Action),
            other => Err(EvalError::Parameter {
                name: "model",
                value: other.to_string(),
                accepted: "sim, task or action",
            }),
        }
    }

    /// The name [`ModelKind::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sim => "sim",
            Self::Task => "task",
            Self::Action => "action",
        }
    }
}

/// The learned pieces a plan needs.
#[derive(Clone)]
pub struct Models {
    /// The local policy.
    pub policy: Arc<Policy>,
    /// The temporal distance classifier (for the TDC-cutoff selector).
    pub tdc: Option<Arc<Tdc>>,
    /// BELT's goal samples.
    pub goals: Arc<GoalBank>,
    /// Edge propagators by learned model, built on demand.
    pub learned: Option<Arc<dyn LearnedEdges>>,
}

impl Models {
    /// The propagator for `kind`: the policy in the simulator, or a learned model.
    pub fn propagator(&self, kind: ModelKind) -> Result<Box<dyn Propagator<PgState, PgTask>>> {
        match kind {
            ModelKind::Sim => Ok(Box::new(SimPropagator::new(self.policy.clone())?)),
            kind => self
                .learned
                .as_ref()
                .ok_or(EvalError::Parameter {
                    name: "model",
                    value: kind.name().into(),
                    accepted: "sim, or task/action with the learned models loaded",
                })?
                .propagator(kind, self.policy.clone()),
        }
    }
}

/// A learned propagator factory (the task and action models live in `crate::edges`).
pub trait LearnedEdges: Send + Sync {
    /// A propagator for `kind` (`Task` or `Action`), or an error naming what is missing.
    fn propagator(
        &self,
        kind: ModelKind,
        policy: Arc<Policy>,
    ) -> Result<Box<dyn Propagator<PgState, PgTask>>>;
}

/// Settings of one BELT plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanSettings {
    /// Propagator.
    pub model: ModelKind,
    /// Node selector.
    pub selector: SelectorKind,
    /// Planner settings (samples, durations, ...).
    pub planner: PlannerConfig,
    /// Seed of the plan.
    pub seed: u64,
}

/// One edge of a plan: the task, its duration and the latent it was planned with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanEdge {
    /// The task (goal + latent noise).
    pub task: PgTask,
    /// Control steps.
    pub steps: u32,
    /// The latent plan `z` at the planned parent state.
    pub z: Vec<f32>,
}

/// A plan as written by `belt plan`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanOutput {
    /// The chain and its start.
    pub problem: ChainProblem,
    /// How it was planned.
    pub settings: PlanSettings,
    /// Whether the detector accepts the planned path.
    pub solved: bool,
    /// The path's edges (the best approximate path when unsolved).
    pub edges: Vec<PlanEdge>,
    /// Predicted node states along the path, root first.
    pub states: Vec<Vec<f64>>,
    /// Cost-to-come of the path (control steps).
    pub cost: u64,
    /// Chain tasks the planned path completes.
    pub tasks_done: usize,
    /// Planner iterations.
    pub iterations: usize,
    /// Tree nodes.
    pub nodes: usize,
    /// Tree nodes by the number of chain tasks their path completes (entry k: k tasks done,
    /// k = 0..=chain length): how far the search got, beyond the best path.
    #[serde(default)]
    pub nodes_by_tasks_done: Vec<usize>,
    /// Goals drawn again because no node was fit to expand towards the one before
    /// ([`PlannerConfig::goal_draws`]).
    #[serde(default)]
    pub goal_redraws: usize,
    /// Wall time of the plan (s).
    pub seconds: f64,
}

/// Plans `problem` with BELT.
pub fn plan_chain(
    problem: &ChainProblem,
    models: &Models,
    settings: &PlanSettings,
) -> Result<PlanOutput> {
    let policy = models.policy.clone();
    let mut env = Playground::new()?;
    let root = problem.reset(&mut env)?;
    let propagator = models.propagator(settings.model)?;
    let sampler = BankSampler::new(models.goals.clone(), policy.latent_dim());
    let selector: Box<dyn Selector> = match settings.selector {
        SelectorKind::Tdc { d_cutoff } => {
            let tdc = models.tdc.as_ref().ok_or(EvalError::Parameter {
                name: "selector",
                value: "tdc".into(),
                accepted: "l2 or uniform, or tdc with a TDC model loaded",
            })?;
            Box::new(TdcCutoff::new((**tdc).clone(), d_cutoff)?)
        }
        SelectorKind::L2 => Box::new(NearestL2::new()),
        SelectorKind::Uniform => Box::new(Uniform::new()),
    };
    let mut rng = PlanRng::seed_from_u64(settings.seed);
    let result = Belt::new(
        settings.planner.clone(),
        sampler,
        propagator,
        selector,
        problem.detector(),
    )?
    .plan(root, &mut rng)?;
    let end = *result.solution.nodes.last().unwrap_or(&NodeId::ROOT);
    let tasks_done = result.tree[end].progress.next;
    let mut nodes_by_tasks_done = vec![0; problem.tasks.len() + 1];
    for node in result.tree.nodes() {
        nodes_by_tasks_done[node.progress.next.min(problem.tasks.len())] += 1;
    }
    let solution = result.solution;
    let mut edges = Vec::with_capacity(solution.tasks.len());
    for (k, (task, &steps)) in solution.tasks.iter().zip(&solution.durations).enumerate() {
        let parent = &solution.states[k];
        let z = policy.z_from_noise(&parent.obs32, &task.goal, &task.noise)?;
        edges.push(PlanEdge {
            task: task.clone(),
            steps,
            z,
        });
    }
    Ok(PlanOutput {
        problem: problem.clone(),
        settings: settings.clone(),
        solved: result.status == PlanStatus::Exact,
        edges,
        states: solution.states.iter().map(|s| s.obs.to_vec()).collect(),
        cost: solution.cost,
        tasks_done,
        goal_redraws: result.stats.goal_redraws,
        iterations: result.stats.iterations,
        nodes: result.stats.nodes,
        nodes_by_tasks_done,
        seconds: result.stats.total.as_secs_f64(),
    })
}

/// Executes a sequence of `(task, steps)` edges with the policy in the simulator from the
/// problem's start, `replays` times, each with its own random stream of `seed`; returns the
/// chain detector's verdict on each execution's whole trajectory. `hold` times the edges
/// ([`execute_traced`]); 1 is the paper's open-loop execution.
pub fn execute(
    problem: &ChainProblem,
    policy: &Policy,
    edges: &[PlanEdge],
    hold: u32,
    replays: usize,
    seed: u64,
) -> Result<Vec<bool>> {
    Ok(execute_traced(problem, policy, edges, hold, replays, seed)?
        .into_iter()
        .map(|x| x.success)
        .collect())
}

/// One execution of a plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Executed {
    /// The chain detector's verdict on the whole trajectory.
    pub success: bool,
    /// The trajectory, root first.
    pub states: Vec<[f64; OBS_DIM]>,
    /// The index in `states` of each executed edge's end state (fewer than the plan's edges
    /// when the simulation became unstable).
    pub edge_ends: Vec<usize>,
}

/// [`execute`], also returning each execution's trajectory (root first; an execution that
/// made the simulation unstable stops there and fails).
///
/// With `hold` 1 each edge runs for its planned duration, open loop, as in the paper. With
/// `hold` h > 1 an edge whose goal would complete the chain's next task (the chain detector fed
/// the goal after the states so far) runs until the detector sees that task done, for at most
/// h times its duration, and the next edge starts there; every other edge runs its duration.
/// The plan is unchanged: its goals, latents and order.
pub fn execute_traced(
    problem: &ChainProblem,
    policy: &Policy,
    edges: &[PlanEdge],
    hold: u32,
    replays: usize,
    seed: u64,
) -> Result<Vec<Executed>> {
    if hold == 0 {
        return Err(EvalError::Parameter {
            name: "hold",
            value: "0".into(),
            accepted: "an integer >= 1 (1: each edge runs its planned duration)",
        });
    }
    replay(problem, replays, seed, |env, detector, rng| {
        let root = problem.reset(env)?;
        let mut traj = vec![root.obs];
        let mut progress = detector.start(&root.obs);
        let mut edge_ends = Vec::with_capacity(edges.len());
        for e in edges {
            let last = traj.last().copied().unwrap_or(root.obs);
            let start: Vec<f32> = last.iter().map(|&v| v as f32).collect();
            let before = progress.next;
            let aims = hold > 1 && aims_at_next_task(detector, &progress, &last, &e.task.goal);
            let steps = if aims { e.steps * hold } else { e.steps };
            let ok = run_policy(env, policy, &start, &e.task.goal, &e.z, steps, rng, |o| {
                let a = track(detector, &mut progress, &mut traj, o);
                !(aims && a > before)
            })?;
            if !ok {
                return Ok(Executed {
                    success: false,
                    states: traj,
                    edge_ends,
                });
            }
            edge_ends.push(traj.len() - 1);
        }
        Ok(Executed {
            success: detector.check_whole(&traj),
            states: traj,
            edge_ends,
        })
    })
}

/// Whether `goal` would complete the chain's next task: the detector fed the goal after `last`
/// (the state the edge starts from) at `progress`.
pub fn aims_at_next_task(
    detector: &ChainDetector,
    progress: &ChainProgress,
    last: &[f64; OBS_DIM],
    goal: &[f32],
) -> bool {
    let mut g = [0f64; OBS_DIM];
    for (d, &v) in g.iter_mut().zip(goal) {
        *d = f64::from(v);
    }
    detector.advance(progress, last, &[g]).next > progress.next
}

/// Appends an observation to an executed trajectory and feeds it to the chain detector;
/// returns the number of chain tasks done.
pub fn track(
    detector: &ChainDetector,
    progress: &mut ChainProgress,
    traj: &mut Vec<[f64; OBS_DIM]>,
    o: &Observation,
) -> usize {
    let mut a = [0f64; OBS_DIM];
    a.copy_from_slice(o.as_slice());
    let prev = traj.last().copied().unwrap_or(a);
    *progress = detector.advance(progress, &prev, &[a]);
    traj.push(a);
    progress.next
}

/// Runs `one` for each of `replays` executions of `problem`, each with a fresh scene (reset by
/// `one`), the chain detector and its own random stream `k + 1` of `seed`.
pub fn replay<T>(
    problem: &ChainProblem,
    replays: usize,
    seed: u64,
    mut one: impl FnMut(&mut Playground, &ChainDetector, &mut ChaCha8Rng) -> Result<T>,
) -> Result<Vec<T>> {
    let mut env = Playground::new()?;
    let detector = problem.detector();
    (0..replays)
        .map(|k| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(k as u64 + 1);
            one(&mut env, &detector, &mut rng)
        })
        .collect()
}

/// The policy's control loop: `steps` actions towards `goal` with latent `z`, calling `each`
/// with every observation; it stops early once `each` returns `false` (still `Ok(true)`: the
/// loop ended as asked). An unstable simulation ends it with `Ok(false)`.
#[allow(clippy::too_many_arguments)]
pub fn run_policy(
    env: &mut Playground,
    policy: &Policy,
    start: &[f32],
    goal: &[f32],
    z: &[f32],
    steps: u32,
    rng: &mut impl Rng,
    mut each: impl FnMut(&Observation) -> bool,
) -> Result<bool> {
    let mut obs: Vec<f32> = start.to_vec();
    let mut stepper = PolicyStepper::new(policy, Actor::new());
    for _ in 0..steps {
        let Some(next) = stepper.step(env, policy, &obs, goal, z, rng)? else {
            return Ok(false);
        };
        for (d, &s) in obs.iter_mut().zip(next.as_slice()) {
            *d = s as f32;
        }
        if !each(&next) {
            break;
        }
    }
    Ok(true)
}
