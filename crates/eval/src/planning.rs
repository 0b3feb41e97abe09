//! BELT on the playground: the planner core's traits realised with the MuJoCo scene, the
//! learned policy and the learned models (paper Algorithm 1).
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
    Belt, BoxError, Edge, NearestL2, NodeId, Observation as CoreObservation, PlanRng, PlanStatus,
    PlannerConfig, Propagator, Selector, SelectorKind, SuccessDetector, TaskSampler, TdcCutoff,
    Uniform,
};
use belt_learn::{Actor, PlayData, Policy, RolloutData, Tdc};
use belt_playground::detect::{ChainDetector, ChainProgress, Thresholds, completion_index};
use belt_playground::layout::{OBS_DIM, Observation, idx};
use belt_playground::skills::start_pose_for;
use belt_playground::symbolic::{self, StartSpec, SymState};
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
    /// A composed task ([`PgTask::composed`], not in the paper): which of the objects that
    /// the goal has elsewhere than the edge's start the edge is to move (this number modulo
    /// their count). `None`: the goal as drawn (the paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compose: Option<u32>,
}

/// The objects of the scene as ranges of the observation, for [`PgTask::composed`]: drawer,
/// sliding door, the three buttons with their lights, the block.
const OBJECTS: [&[usize]; 6] = [
    &[idx::DRAWER],
    &[idx::DOOR],
    &[idx::BUTTONS, idx::LIGHTS],
    &[idx::BUTTONS + 1, idx::LIGHTS + 1],
    &[idx::BUTTONS + 2, idx::LIGHTS + 2],
    &[
        idx::BLOCK_POS,
        idx::BLOCK_POS + 1,
        idx::BLOCK_POS + 2,
        idx::BLOCK_ROT6,
        idx::BLOCK_ROT6 + 1,
        idx::BLOCK_ROT6 + 2,
        idx::BLOCK_ROT6 + 3,
        idx::BLOCK_ROT6 + 4,
        idx::BLOCK_ROT6 + 5,
    ],
];

/// How far an object's entries must differ for it to count as elsewhere (m for positions, the
/// unit for lights and rotation entries; a button's depth alone never differs by this).
const OBJECT_MOVED: f32 = 0.03;

impl PgTask {
    /// The task with the goal this edge gives the policy from `start`. A composed task keeps
    /// `start`'s objects except one that the drawn goal has elsewhere (chosen by `compose`
    /// among those: [`PgTask::object`]), which it takes from the goal with the goal's gripper;
    /// so each edge asks the policy for one object's change, as a subtask goal does. Where the
    /// goal has every object where `start` has it, the edge moves the gripper only.
    /// Uncomposed tasks are returned as they are.
    pub fn composed(&self, start: &[f32]) -> PgTask {
        if self.compose.is_none() {
            return self.clone();
        }
        self.with_object(start, self.object(start))
    }

    /// The object (an index into the scene's objects: drawer, door, red, green and blue
    /// button, block) a composed task moves from `start`; `None` for an uncomposed task or
    /// where the goal has every object where `start` has it.
    pub fn object(&self, start: &[f32]) -> Option<usize> {
        let pick = self.compose? as usize;
        let moved: Vec<usize> = (0..OBJECTS.len())
            .filter(|&k| {
                OBJECTS[k].iter().any(|&i| {
                    let (g, s) = (self.goal.get(i), start.get(i));
                    (g.copied().unwrap_or(0.0) - s.copied().unwrap_or(0.0)).abs() > OBJECT_MOVED
                })
            })
            .collect();
        (!moved.is_empty()).then(|| moved[pick % moved.len()])
    }

    /// The task composed at `start` with a given object (as [`PgTask::composed`] would with
    /// that choice): `start` with the goal's gripper and, if any, the goal's `object`.
    pub fn with_object(&self, start: &[f32], object: Option<usize>) -> PgTask {
        let mut goal = start.to_vec();
        goal.resize(self.goal.len(), 0.0);
        let taken = object.map_or(&[][..], |k| OBJECTS.get(k).copied().unwrap_or(&[]));
        for i in (idx::EE_POS..=idx::GRIPPER_OPENING).chain(taken.iter().copied()) {
            if let (Some(d), Some(&v)) = (goal.get_mut(i), self.goal.get(i)) {
                *d = v;
            }
        }
        PgTask {
            goal,
            noise: self.noise.clone(),
            compose: None,
        }
    }
}

/// A propagator whose tasks are [`PgTask::composed`] at each edge's start before `inner` runs
/// them.
pub struct ComposingPropagator {
    inner: Box<dyn Propagator<PgState, PgTask>>,
}

impl Propagator<PgState, PgTask> for ComposingPropagator {
    fn propagate(
        &mut self,
        from: &PgState,
        task: &PgTask,
        steps: u32,
        rng: &mut PlanRng,
    ) -> std::result::Result<Edge<PgState>, BoxError> {
        self.inner
            .propagate(from, &task.composed(&from.obs32), steps, rng)
    }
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
    /// Whether the samples were drawn from task completions only
    /// ([`GoalBank::draw_completions`]; written only when true).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub completions: bool,
}

impl GoalBank {
    /// A hash of the goal states (FNV-1a over their `f32` bits, 16 hex digits): two banks
    /// with the same source path and seed but other states differ here.
    pub fn hash(&self) -> String {
        let bits: Vec<u8> = self
            .goals
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        belt_learn::data::fnv1a64_hex(&bits)
    }

    /// Draws `count` states uniformly from the rows of a D_π folder (or of play data).
    pub fn draw(dir: &Path, count: usize, seed: u64) -> Result<Self> {
        Self::draw_from(dir, count, seed, false)
    }

    /// Draws `count` states uniformly from the task completions of a D_π folder (not in the
    /// paper): in every rollout (episode), the state at which each task's detector fires on
    /// the rollout from its start, so a goal shows one task just done with the gripper where
    /// it did it, as a subtask goal of a scripted execution does.
    pub fn draw_completions(dir: &Path, count: usize, seed: u64) -> Result<Self> {
        Self::draw_from(dir, count, seed, true)
    }

    fn draw_from(dir: &Path, count: usize, seed: u64, completions: bool) -> Result<Self> {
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
        let goals = if completions {
            let rows = completion_rows(&play);
            if rows.is_empty() {
                return Err(EvalError::Parameter {
                    name: "data",
                    value: dir.display().to_string(),
                    accepted: "rollouts of which at least one completes a task",
                });
            }
            (0..count)
                .map(|_| play.state(rows[rng.random_range(0..rows.len())]).to_vec())
                .collect()
        } else {
            (0..count)
                .map(|_| play.state(rng.random_range(0..rows)).to_vec())
                .collect()
        };
        Ok(Self {
            layout_hash: play.sidecar.meta.layout.hash.clone(),
            source: dir.display().to_string(),
            seed,
            goals,
            completions,
        })
    }

    /// Reads a bank written by [`GoalBank::save`], checking its layout.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::read_input(path)?;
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
        let bad = |reason: String| EvalError::Format {
            path: path.to_path_buf(),
            reason,
        };
        if bank.goals.is_empty() {
            return Err(bad("it has no goals; give at least one".into()));
        }
        for (k, g) in bank.goals.iter().enumerate() {
            if g.len() != OBS_DIM {
                return Err(bad(format!(
                    "goal {k} has {} entries; every goal is a state of {OBS_DIM}",
                    g.len()
                )));
            }
            if let Some(why) = implausible_entry(g) {
                return Err(bad(format!("goal {k}'s {why}")));
            }
        }
        Ok(bank)
    }

    /// Writes the bank as JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string(self).map_err(|e| EvalError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        // A killed run leaves the old bank whole.
        Ok(belt_learn::data::write_atomic(path, text.as_bytes())?)
    }
}

/// The rows at which a task completes on its episode from the episode's first state, every
/// (episode, task) once, in episode and [`Task::ALL`] order.
fn completion_rows(play: &PlayData) -> Vec<usize> {
    let th = Thresholds::default();
    let mut rows = Vec::new();
    for ep in &play.episodes {
        let states: Vec<Vec<f64>> = ep
            .clone()
            .map(|r| play.state(r).iter().map(|&v| f64::from(v)).collect())
            .collect();
        let Some((start, rest)) = states.split_first() else {
            continue;
        };
        for task in Task::ALL {
            if let Some(i) = completion_index(task, &th, start, rest) {
                rows.push(ep.start + 1 + i);
            }
        }
    }
    rows
}

/// Samples BELT tasks: a goal from the bank, fresh latent noise (and, composing, the pick of
/// the object to move).
#[derive(Debug, Clone)]
pub struct BankSampler {
    bank: Arc<GoalBank>,
    latent_dim: usize,
    compose: bool,
}

impl BankSampler {
    /// A sampler over `bank` for a policy with `latent_dim` latent entries.
    pub fn new(bank: Arc<GoalBank>, latent_dim: usize) -> Self {
        Self {
            bank,
            latent_dim,
            compose: false,
        }
    }

    /// A sampler of composed tasks ([`PgTask::composed`]).
    pub fn composing(bank: Arc<GoalBank>, latent_dim: usize) -> Self {
        Self {
            compose: true,
            ..Self::new(bank, latent_dim)
        }
    }

    /// Draws one task.
    pub fn draw(&self, rng: &mut impl Rng) -> PgTask {
        let goal = self.bank.goals[rng.random_range(0..self.bank.goals.len())].clone();
        let noise = (0..self.latent_dim)
            .map(|_| rng.sample(StandardNormal))
            .collect();
        let compose = self.compose.then(|| rng.random());
        PgTask {
            goal,
            noise,
            compose,
        }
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
        Self::from_start(tasks, &StartSpec::seeded(seed))
    }

    /// A problem for `tasks` from a start that admits the chain and matches `spec`, the start
    /// and its pose drawn from `spec.seed` (with no field fixed, [`ChainProblem::new`]).
    pub fn from_start(tasks: Vec<Task>, spec: &StartSpec) -> Result<Self> {
        let admitting = symbolic::admitting_starts(&tasks);
        if tasks.is_empty() || admitting.is_empty() {
            return Err(EvalError::Parameter {
                name: "chain",
                value: Task::join_names(&tasks),
                accepted: "a non-empty chain that some reset state admits (see `belt chains`)",
            });
        }
        let starts: Vec<SymState> = admitting
            .iter()
            .copied()
            .filter(|s| spec.admits(s))
            .collect();
        if starts.is_empty() {
            return Err(EvalError::Start {
                start: spec.to_string(),
                chain: Task::join_names(&tasks),
                admitting: admitting
                    .iter()
                    .map(SymState::to_string)
                    .collect::<Vec<_>>()
                    .join("; "),
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let start = starts[rng.random_range(0..starts.len())];
        let pose = start_pose_for(&start, &mut rng);
        Ok(Self { tasks, start, pose })
    }

    /// Task names joined by commas.
    pub fn name(&self) -> String {
        Task::join_names(&self.tasks)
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

    /// The weights hash of the loaded `kind` model, which `belt eval` records with each result
    /// so that a rerun with other weights into the same file is refused; `None` (the default)
    /// where no such model was loaded or it has no hash.
    fn weights_hash(&self, kind: ModelKind) -> Option<String> {
        let _ = kind;
        None
    }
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
    /// Composed tasks ([`PgTask::composed`]; not in the paper, off by default): each edge
    /// moves one object of its drawn goal and keeps the others where its start has them.
    #[serde(default)]
    pub compose: bool,
    /// Shorten a found plan (not in the paper, off by default): drop edges while the
    /// propagator's prediction of the rest still completes the chain.
    #[serde(default)]
    pub shortcut: bool,
}

/// One edge of a plan: the task, its duration and the latent it was planned with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanEdge {
    /// The task (goal + latent noise).
    pub task: PgTask,
    /// Control steps.
    pub steps: u32,
    /// The latent plan `z` at the planned parent state (for a composed task, of the goal
    /// composed there; execution composes the task, and draws its latent, where the edge
    /// really starts).
    pub z: Vec<f32>,
    /// For a composed task, the object it moves ([`PgTask::object`] at the planned parent
    /// state); `None` otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<usize>,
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
    /// Edges the shortcut removed from the found path ([`PlanSettings::shortcut`]).
    #[serde(default)]
    pub shortcut_removed: usize,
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
    /// The tree's edges by the number of chain tasks their start node's path had done: where
    /// the selector grew the tree, and how often an edge advanced the chain.
    #[serde(default)]
    pub edges_by_tasks_done: EdgeCounts,
    /// The tree's shape: how deep it grew and how often the root was expanded.
    #[serde(default)]
    pub shape: TreeShape,
    /// Goals drawn again because no node was fit to expand towards the one before
    /// ([`PlannerConfig::goal_draws`]).
    #[serde(default)]
    pub goal_redraws: usize,
    /// Planner iterations whose edge aims at the chain's next task from its node
    /// ([`PlannerConfig::aim_draws`]).
    #[serde(default)]
    pub aimed_edges: usize,
    /// Wall time of the plan (s).
    pub seconds: f64,
    /// The weights hash of the policy the plan was made with: its edges are tasks for that
    /// policy, so an execution with another is refused (`belt execute`). `None` in plans
    /// written before plans carried it.
    #[serde(default)]
    pub policy: Option<String>,
    /// The folder that policy was loaded from, where the caller knows it (`belt plan` records
    /// its `--policy`; [`plan_chain`] leaves it `None`): `belt execute`'s default policy.
    #[serde(default)]
    pub policy_dir: Option<std::path::PathBuf>,
    /// The other models the plan was made with, by hash; `belt execute --replan` says which
    /// of them the models it replans with differ from. Empty in plans written before.
    #[serde(default)]
    pub models: ModelHashes,
}

impl PlanOutput {
    /// Checks what a plan read from a file must hold for an execution to mean anything, and
    /// says what does not: a chain its start admits (non-empty, every task able to run in
    /// turn), a start pose in range, valid planner settings, edges of 1 to
    /// [`belt_core::MAX_DURATION`] steps with goals of the layout's size, a solved plan with edges, its predicted states (one per
    /// node of the path, each of the layout's size) and at most the chain's tasks done.
    pub fn check(&self) -> std::result::Result<(), String> {
        let tasks = &self.problem.tasks;
        if tasks.is_empty() {
            return Err("its chain has no tasks".into());
        }
        if let Err(e) = symbolic::validate_chain(tasks, &self.problem.start) {
            return Err(format!(
                "its chain {} cannot run from its start {}: {e}",
                self.problem.name(),
                self.problem.start
            ));
        }
        self.problem
            .pose
            .validate()
            .map_err(|e| format!("its start pose is invalid: {e}"))?;
        self.settings
            .planner
            .validate()
            .map_err(|e| format!("its planner settings are invalid: {e}"))?;
        let max = belt_core::MAX_DURATION;
        for (k, e) in self.edges.iter().enumerate() {
            if e.steps == 0 || e.steps > max {
                return Err(format!(
                    "edge {k} runs {} steps; an edge runs 1 to {max}",
                    e.steps
                ));
            }
            if e.task.goal.len() != OBS_DIM {
                return Err(format!(
                    "edge {k}'s goal has {} entries; the layout has {OBS_DIM}",
                    e.task.goal.len()
                ));
            }
            if let Some(why) = implausible_entry(&e.task.goal) {
                return Err(format!("edge {k}'s goal {why}"));
            }
            if let Some(j) = e.z.iter().position(|z| !z.is_finite()) {
                return Err(format!(
                    "edge {k}'s latent plan entry {j} is {}, not a number",
                    e.z[j]
                ));
            }
            if let Some(j) = e.task.noise.iter().position(|z| !z.is_finite()) {
                return Err(format!(
                    "edge {k}'s latent plan noise entry {j} is {}, not a number",
                    e.task.noise[j]
                ));
            }
        }
        if self.solved && self.edges.is_empty() {
            return Err("it is marked solved but has no edges".into());
        }
        if self.states.len() != self.edges.len() + 1 {
            return Err(format!(
                "it has {} predicted states for {} edges; a path has one more state than edges",
                self.states.len(),
                self.edges.len()
            ));
        }
        if let Some((k, x)) = self
            .states
            .iter()
            .enumerate()
            .find(|(_, x)| x.len() != OBS_DIM)
        {
            return Err(format!(
                "its predicted state {k} has {} entries; the layout has {OBS_DIM}",
                x.len()
            ));
        }
        if self.tasks_done > tasks.len() {
            return Err(format!(
                "it says {} tasks done of a chain of {}",
                self.tasks_done,
                tasks.len()
            ));
        }
        Ok(())
    }
}

/// The first entry of the playground state `x` that no playground state has, said as "entry
/// J (name) is V, which no playground state has": every entry is a position, angle or light
/// level, well inside ±1000.
fn implausible_entry(x: &[f32]) -> Option<String> {
    let (j, v) = x
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite() || v.abs() > 1e3)?;
    let name = crate::layout::layout_info().names[j].clone();
    Some(format!(
        "entry {j} ({name}) is {v}, which no playground state has"
    ))
}

/// The hashes of the models a plan uses beside its policy (`None`: not used, or not known).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ModelHashes {
    /// The TDC's weights hash (the TDC-cutoff selector).
    pub tdc: Option<String>,
    /// The goal samples' [`GoalBank::hash`].
    pub goals: Option<String>,
    /// The learned propagator's weights hash (task or action model).
    pub propagator: Option<String>,
}

impl ModelHashes {
    /// The hashes of `models` that a plan of `settings` uses.
    pub fn of(models: &Models, settings: &PlanSettings) -> Self {
        Self {
            tdc: matches!(settings.selector, SelectorKind::Tdc { .. })
                .then(|| models.tdc.as_ref().map(|t| t.config().weights_hash.clone()))
                .flatten(),
            goals: Some(models.goals.hash()),
            propagator: models
                .learned
                .as_ref()
                .and_then(|l| l.weights_hash(settings.model)),
        }
    }

    /// The models of `now` that differ from these (a plan's), as "name: plan's, now" lines;
    /// a model either side does not know is not compared.
    pub fn differing(&self, now: &Self) -> Vec<String> {
        [
            ("TDC", &self.tdc, &now.tdc),
            ("goal samples", &self.goals, &now.goals),
            ("propagator model", &self.propagator, &now.propagator),
        ]
        .into_iter()
        .filter_map(|(name, a, b)| match (a, b) {
            (Some(a), Some(b)) if a != b => Some(format!("{name}: {a} in the plan, {b} now")),
            _ => None,
        })
        .collect()
    }
}

/// Plans `problem` with BELT.
pub fn plan_chain(
    problem: &ChainProblem,
    models: &Models,
    settings: &PlanSettings,
) -> Result<PlanOutput> {
    let mut env = Playground::new()?;
    let root = problem.reset(&mut env)?;
    let progress = problem.detector().start(&root);
    plan_chain_from(problem, models, settings, root, progress)
}

/// Plans the rest of `problem` from `root`, a state whose trajectory from the problem's start
/// has made `progress` (the chain detector's, over that whole trajectory): a replan in the
/// middle of an execution ([`execute_replanning`]). The plan's states start at `root`; its
/// success is the whole chain's.
pub fn plan_chain_from(
    problem: &ChainProblem,
    models: &Models,
    settings: &PlanSettings,
    root: PgState,
    progress: ChainProgress,
) -> Result<PlanOutput> {
    let policy = models.policy.clone();
    let mut propagator = models.propagator(settings.model)?;
    let sampler = if settings.compose {
        propagator = Box::new(ComposingPropagator { inner: propagator });
        BankSampler::composing(models.goals.clone(), policy.latent_dim())
    } else {
        BankSampler::new(models.goals.clone(), policy.latent_dim())
    };
    let selector: Box<dyn Selector> = match settings.selector {
        SelectorKind::Tdc { d_cutoff } => {
            let tdc = models.tdc.as_ref().ok_or(EvalError::Parameter {
                name: "selector",
                value: "tdc".into(),
                accepted: "l2, uniform or oracle, or tdc with a TDC model loaded",
            })?;
            Box::new(TdcCutoff::new((**tdc).clone(), d_cutoff)?)
        }
        SelectorKind::Oracle { d_cutoff } => {
            Box::new(TdcCutoff::new(crate::oracle::TaskOracle::new(), d_cutoff)?)
        }
        SelectorKind::L2 => Box::new(NearestL2::new()),
        SelectorKind::Uniform => Box::new(Uniform::new()),
    };
    let mut rng = PlanRng::seed_from_u64(settings.seed);
    // The goal bias (`aim_draws` > 1): the edge's goal as the policy would get it there, fed
    // to the chain detector after the node's state.
    let detector = problem.detector();
    let result = Belt::new(
        settings.planner.clone(),
        sampler,
        propagator,
        selector,
        problem.detector(),
    )?
    .plan_aimed_from(
        root,
        progress,
        &mut rng,
        |s: &PgState, progress, task: &PgTask| {
            aims_at_next_task(&detector, progress, &s.obs, &task.composed(&s.obs32).goal)
        },
    )?;
    let end = *result.solution.nodes.last().unwrap_or(&NodeId::ROOT);
    let tasks_done = result.tree[end].progress.next;
    let tree = &result.tree;
    let progress = TreeProgress::of(
        tree.nodes().iter().map(|n| {
            // Whether the edge's goal, as the policy got it at the parent, asks for the
            // chain's next task there (the aim test of `aim_draws`).
            let asked = n.parent.zip(n.task.as_ref()).is_some_and(|(p, task)| {
                let from = &tree[p];
                let goal = task.composed(&from.state.obs32).goal;
                aims_at_next_task(&detector, &from.progress, &from.state.obs, &goal)
            });
            (n.parent, n.progress.next, asked)
        }),
        problem.tasks.len(),
    );
    let shape = TreeShape::of(result.tree.nodes().iter().map(|n| n.parent));
    let solution = result.solution;
    let mut edges = Vec::with_capacity(solution.tasks.len());
    for (k, (task, &steps)) in solution.tasks.iter().zip(&solution.durations).enumerate() {
        let parent = &solution.states[k];
        // A composed task stays as drawn, with the object it moves from the planned start:
        // execution composes it with that object where the edge really starts.
        let mut edge = PlanEdge {
            task: task.clone(),
            steps,
            z: Vec::new(),
            object: task.object(&parent.obs32),
        };
        let planned = edge_task(&edge, &parent.obs32);
        edge.z = policy.z_from_noise(&parent.obs32, &planned.goal, &planned.noise)?;
        edges.push(edge);
    }
    let solved = result.status == PlanStatus::Exact;
    let mut states: Vec<PgState> = solution.states.clone();
    let mut cost = solution.cost;
    let mut seconds = result.stats.total.as_secs_f64();
    let mut shortcut_removed = 0;
    if settings.shortcut && solved {
        let t0 = std::time::Instant::now();
        let mut prop = models.propagator(settings.model)?;
        let before = edges.len();
        (edges, states) = shortcut(
            problem,
            &policy,
            prop.as_mut(),
            (edges, states),
            settings.seed,
        )?;
        shortcut_removed = before - edges.len();
        cost = edges.iter().map(|e| u64::from(e.steps)).sum();
        seconds += t0.elapsed().as_secs_f64();
    }
    Ok(PlanOutput {
        problem: problem.clone(),
        settings: settings.clone(),
        solved,
        edges,
        states: states.iter().map(|s| s.obs.to_vec()).collect(),
        cost,
        shortcut_removed,
        tasks_done,
        goal_redraws: result.stats.goal_redraws,
        aimed_edges: result.stats.aimed_edges,
        iterations: result.stats.iterations,
        nodes: result.stats.nodes,
        nodes_by_tasks_done: progress.nodes,
        edges_by_tasks_done: progress.edges,
        shape,
        seconds,
        policy: Some(models.policy.config().weights_hash.clone()),
        policy_dir: None,
        models: ModelHashes::of(models, settings),
    })
}

/// A BELT tree's edges by how many chain tasks their start node's path had done (entry k,
/// k = 0..=length): where the selector grew the tree, how often an edge did the chain's next
/// task, and whether its goal asked for it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EdgeCounts {
    /// Edges grown from nodes with k done.
    pub grown: Vec<usize>,
    /// Of those, the edges whose end has done more than k (they did the chain's next task).
    pub advanced: Vec<usize>,
    /// Of the grown edges, those whose goal asks for the chain's next task: fed to the chain
    /// detector after the start node's state, the goal completes it.
    pub asked: Vec<usize>,
    /// Of the asked edges, those that advanced.
    pub asked_advanced: Vec<usize>,
}

impl EdgeCounts {
    /// All counts zero, entries 0..=`length`.
    pub fn zeros(length: usize) -> Self {
        let z = vec![0; length + 1];
        Self {
            grown: z.clone(),
            advanced: z.clone(),
            asked: z.clone(),
            asked_advanced: z,
        }
    }
}

/// A tree's nodes and edges by how many chain tasks their paths have done (entry k: k done,
/// k = 0..=length): how far the search got, and [`EdgeCounts`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TreeProgress {
    /// Nodes whose path has done k tasks.
    pub nodes: Vec<usize>,
    /// The edges, by their start node's count.
    pub edges: EdgeCounts,
}

impl TreeProgress {
    /// The counts of a tree given each node's parent, tasks done and whether its incoming
    /// edge's goal asked for the next task, in insertion order (every parent before its
    /// children; the root has no parent). Counts above `length` go to entry `length`.
    pub fn of(nodes: impl Iterator<Item = (Option<NodeId>, usize, bool)>, length: usize) -> Self {
        let mut done: Vec<usize> = Vec::new();
        let mut counts = Self {
            nodes: vec![0; length + 1],
            edges: EdgeCounts::zeros(length),
        };
        for (parent, d, asked) in nodes {
            let d = d.min(length);
            counts.nodes[d] += 1;
            if let Some(&p) = parent.and_then(|p| done.get(p.index())) {
                let e = &mut counts.edges;
                let advanced = usize::from(d > p);
                e.grown[p] += 1;
                e.advanced[p] += advanced;
                if asked {
                    e.asked[p] += 1;
                    e.asked_advanced[p] += advanced;
                }
            }
            done.push(d);
        }
        counts
    }
}

/// The shape of a planner's tree: where the search spent its iterations.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TreeShape {
    /// Edges grown from the root (the cheapest node, which lowest-cost-to-come selection takes
    /// whenever it is eligible).
    pub root_children: usize,
    /// Mean depth (edges from the root) over the nodes other than the root.
    pub mean_depth: f64,
    /// The deepest node's depth.
    pub max_depth: usize,
}

impl TreeShape {
    /// The shape of a tree given each node's parent, in insertion order (every parent before
    /// its children, as [`belt_core::Tree`] stores them; the root has none).
    pub fn of(parents: impl Iterator<Item = Option<NodeId>>) -> Self {
        let mut depth: Vec<usize> = Vec::new();
        let mut shape = Self::default();
        let mut total = 0usize;
        for parent in parents {
            let d = match parent {
                None => 0,
                Some(p) => {
                    if p == NodeId::ROOT {
                        shape.root_children += 1;
                    }
                    depth.get(p.index()).map_or(1, |&d| d + 1)
                }
            };
            total += d;
            shape.max_depth = shape.max_depth.max(d);
            depth.push(d);
        }
        if depth.len() > 1 {
            shape.mean_depth = total as f64 / (depth.len() - 1) as f64;
        }
        shape
    }
}

/// The task an edge of a plan gives the policy from `start`: a composed task composed there
/// with the plan's object, any other task as it is.
fn edge_task(e: &PlanEdge, start: &[f32]) -> PgTask {
    if e.task.compose.is_some() {
        e.task.with_object(start, e.object)
    } else {
        e.task.clone()
    }
}

/// Predicts a sequence of edges from `root` with `prop`; the node states (root first) and
/// the edges with their latents drawn at the predicted starts, if the chain detector accepts
/// the predicted path, else `None`.
fn predict_path(
    problem: &ChainProblem,
    policy: &Policy,
    prop: &mut dyn Propagator<PgState, PgTask>,
    root: &PgState,
    edges: &[PlanEdge],
    rng: &mut PlanRng,
) -> Result<Option<(Vec<PlanEdge>, Vec<PgState>)>> {
    let detector = problem.detector();
    let mut progress = detector.start(root);
    let mut states = vec![root.clone()];
    let mut out = Vec::with_capacity(edges.len());
    for e in edges {
        let from = states.last().cloned().unwrap_or_else(|| root.clone());
        let task = edge_task(e, &from.obs32);
        let z = policy.z_from_noise(&from.obs32, &task.goal, &task.noise)?;
        let edge = prop
            .propagate(&from, &task, e.steps, rng)
            .map_err(|err| EvalError::Propagate(err.to_string()))?;
        progress = detector.advance(&progress, &from, &edge.states);
        let Some(end) = edge.states.into_iter().last() else {
            return Ok(None);
        };
        states.push(end);
        out.push(PlanEdge { z, ..e.clone() });
    }
    let done = progress.next >= problem.tasks.len();
    Ok(done.then_some((out, states)))
}

/// Shortens a solved plan (not in the paper): drops one edge at a time, first to last and
/// again until none can go, while the propagator's prediction of the remaining edges from the
/// root still completes the chain (a composed edge keeps its object). Returns the edges and
/// the predicted node states, root first (`planned` as it is if its own edges do not complete
/// the chain when predicted again).
fn shortcut(
    problem: &ChainProblem,
    policy: &Policy,
    prop: &mut dyn Propagator<PgState, PgTask>,
    planned: (Vec<PlanEdge>, Vec<PgState>),
    seed: u64,
) -> Result<(Vec<PlanEdge>, Vec<PgState>)> {
    let mut rng = PlanRng::seed_from_u64(seed);
    let Some(root) = planned.1.first().cloned() else {
        return Ok(planned);
    };
    let root = &root;
    let Some((mut edges, mut states)) =
        predict_path(problem, policy, prop, root, &planned.0, &mut rng)?
    else {
        // The path does not replay in prediction (a stochastic propagator): left as planned.
        return Ok(planned);
    };
    let mut k = 0;
    while k < edges.len() {
        let mut trial = edges.clone();
        trial.remove(k);
        match predict_path(problem, policy, prop, root, &trial, &mut rng)? {
            Some((e, s)) => {
                (edges, states) = (e, s);
                k = 0;
            }
            None => k += 1,
        }
    }
    Ok((edges, states))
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
    /// when the simulation became unstable; with replanning, of the edges as executed).
    pub edge_ends: Vec<usize>,
    /// Replans during the execution ([`execute_replanning`]; 0 otherwise).
    pub replans: usize,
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
    run_plan(problem, policy, edges, hold, None, replays, seed)
}

/// How [`execute_replanning`] plans again: with these models and settings, at most `replans`
/// times per execution.
#[derive(Clone, Copy)]
pub struct Replanner<'a> {
    /// The models of the plan.
    pub models: &'a Models,
    /// The plan's settings (each replan draws its own seed; replans never shortcut).
    pub settings: &'a PlanSettings,
    /// Replans per execution at most.
    pub replans: usize,
}

/// [`execute_traced`] closed loop in plans (not in the paper, which executes its plan open
/// loop): where an edge aimed at the chain's next task ends without it done, or the plan's
/// edges run out before the chain is done, BELT plans the rest of the chain again from where
/// the execution stands ([`plan_chain_from`], the chain detector's progress carried over),
/// at most `replanner.replans` times per execution, and the execution goes on with the new
/// plan (a replan that finds no solution leaves the old edges in place). Each replan's seed is
/// drawn from the execution's own random stream, so executions stay reproducible.
pub fn execute_replanning(
    problem: &ChainProblem,
    edges: &[PlanEdge],
    hold: u32,
    replanner: Replanner<'_>,
    replays: usize,
    seed: u64,
) -> Result<Vec<Executed>> {
    let policy = replanner.models.policy.clone();
    run_plan(
        problem,
        &policy,
        edges,
        hold,
        Some(replanner),
        replays,
        seed,
    )
}

fn run_plan(
    problem: &ChainProblem,
    policy: &Policy,
    edges: &[PlanEdge],
    hold: u32,
    replanner: Option<Replanner<'_>>,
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
    let judge_aim = hold > 1 || replanner.is_some();
    replay(problem, replays, seed, |env, detector, rng| {
        let root = problem.reset(env)?;
        let mut traj = vec![root.obs];
        let mut progress = detector.start(&root.obs);
        let mut edge_ends = Vec::with_capacity(edges.len());
        let mut plan = edges.to_vec();
        let (mut k, mut replans, mut stuck) = (0, 0, false);
        loop {
            let last = traj.last().copied().unwrap_or(root.obs);
            let unfinished = progress.next < problem.tasks.len();
            if let Some(r) = replanner
                .filter(|r| replans < r.replans && unfinished && (stuck || k >= plan.len()))
            {
                replans += 1;
                let here = PgState::new(last, Some(Arc::new(env.save())));
                let settings = PlanSettings {
                    seed: rng.random(),
                    shortcut: false,
                    ..r.settings.clone()
                };
                let again = plan_chain_from(problem, r.models, &settings, here, progress.clone())?;
                if again.solved {
                    (plan, k) = (again.edges, 0);
                }
            }
            let Some(e) = plan.get(k) else { break };
            k += 1;
            let start: Vec<f32> = last.iter().map(|&v| v as f32).collect();
            let before = progress.next;
            // A composed task is composed where the edge really starts, its latent drawn there.
            let (goal, z) = if e.task.compose.is_some() {
                let t = edge_task(e, &start);
                let z = policy.z_from_noise(&start, &t.goal, &t.noise)?;
                (t.goal, z)
            } else {
                (e.task.goal.clone(), e.z.clone())
            };
            let aims = judge_aim && aims_at_next_task(detector, &progress, &last, &goal);
            let steps = if aims {
                e.steps.saturating_mul(hold)
            } else {
                e.steps
            };
            let ok = run_policy(env, policy, &start, &goal, &z, steps, rng, |o| {
                let a = track(detector, &mut progress, &mut traj, o);
                !(aims && a > before)
            })?;
            if !ok {
                return Ok(Executed {
                    success: false,
                    states: traj,
                    edge_ends,
                    replans,
                });
            }
            edge_ends.push(traj.len() - 1);
            stuck = aims && progress.next == before;
        }
        Ok(Executed {
            success: detector.check_whole(&traj),
            states: traj,
            edge_ends,
            replans,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_described_start_is_drawn_among_the_matching_admitting_states() {
        use belt_playground::symbolic::{Block, Door};
        let chain = vec![Task::OpenDrawer, Task::PushRed];
        // A bare seed draws the starts that seeds drew before descriptions existed (these are
        // `belt plan --start S` at 9874c73 for S = 0..8).
        let drawn: Vec<String> = (0..8)
            .map(|seed| {
                ChainProblem::new(chain.clone(), seed)
                    .unwrap()
                    .start
                    .to_string()
            })
            .collect();
        let closed = "drawer closed, door left (closed), block";
        let open = "drawer closed, door right (open), block";
        assert_eq!(
            drawn,
            [
                format!("{open} lying flat on the desk (right)"),
                format!("{open} lying flat on the desk (left)"),
                format!("{closed} standing upright on the desk (left)"),
                format!("{closed} lying flat on the desk (centre)"),
                format!("{open} in the shelf"),
                format!("{closed} standing upright on the desk (left)"),
                format!("{closed} standing upright on the desk (centre)"),
                format!("{closed} lying flat on the desk (right)"),
            ]
        );
        for seed in 0..8 {
            let spec = StartSpec {
                door: Some(Door::Right),
                seed,
                ..StartSpec::default()
            };
            let p = ChainProblem::from_start(chain.clone(), &spec).unwrap();
            assert_eq!(p.start.door, Door::Right);
            assert!(symbolic::admitting_starts(&chain).contains(&p.start));
        }
        let shelf: StartSpec = "block=in_shelf,door=left".parse().unwrap();
        let p = ChainProblem::from_start(chain.clone(), &shelf).unwrap();
        assert_eq!((p.start.block, p.start.door), (Block::InShelf, Door::Left));
        // A description no admitting state matches names the ones that admit the chain.
        let open: StartSpec = "drawer=open".parse().unwrap();
        let err = ChainProblem::from_start(chain, &open)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("admits the chain open_drawer,push_red"),
            "{err}"
        );
        assert!(
            err.contains("drawer closed, door right (open), block in the drawer"),
            "{err}"
        );
    }

    #[test]
    fn tree_shape_counts_root_children_and_depths() {
        // root <- 1, root <- 2, 1 <- 3, 3 <- 4: depths 1, 1, 2, 3.
        let parents = [None, Some(0), Some(0), Some(1), Some(3)];
        let shape = TreeShape::of(parents.iter().map(|p| p.map(NodeId)));
        assert_eq!(shape.root_children, 2);
        assert_eq!(shape.max_depth, 3);
        assert_eq!(shape.mean_depth, 7.0 / 4.0);
        // A lone root has depth 0 and no children.
        assert_eq!(TreeShape::of([None].into_iter()), TreeShape::default());
    }

    #[test]
    fn tree_progress_counts_nodes_edges_advances_and_asks_by_tasks_done() {
        // Chain of 2: root (0) <- 1 (0), root <- 2 (1), 2 <- 3 (1), 2 <- 4 (2), 4 <- 5 (3,
        // counted as 2), 1 <- 6 (2: two tasks in one edge). Edges 1, 2 and 3 asked for the
        // next task; nothing asks past the chain's end, and a root's flag is ignored.
        let nodes = [
            (None, 0, true),
            (Some(0), 0, true),
            (Some(0), 1, true),
            (Some(2), 1, true),
            (Some(2), 2, false),
            (Some(4), 3, false),
            (Some(1), 2, false),
        ];
        let p = TreeProgress::of(nodes.iter().map(|&(q, d, a)| (q.map(NodeId), d, a)), 2);
        assert_eq!(p.nodes, vec![2, 2, 3]);
        // Edges from 0-done nodes: 1, 2, 6; from 1-done: 3, 4; from 2-done: 5.
        assert_eq!(p.edges.grown, vec![3, 2, 1]);
        // Advancing: 2 and 6 from 0-done, 4 from 1-done; none from the finished node.
        assert_eq!(p.edges.advanced, vec![2, 1, 0]);
        assert_eq!(p.edges.asked, vec![2, 1, 0]);
        // Asked and advanced: 2 (from 0-done); 3 asked but stayed at 1, 4 advanced unasked.
        assert_eq!(p.edges.asked_advanced, vec![1, 0, 0]);
        assert_eq!(p.edges.grown.iter().sum::<usize>(), nodes.len() - 1);
    }

    /// Edges that land exactly on their goal.
    struct Jump;

    impl Propagator<PgState, PgTask> for Jump {
        fn propagate(
            &mut self,
            _from: &PgState,
            task: &PgTask,
            _steps: u32,
            _rng: &mut PlanRng,
        ) -> std::result::Result<Edge<PgState>, BoxError> {
            Ok(Edge::end_only(PgState::from_f32(&task.goal)?))
        }
    }

    #[test]
    fn the_shortcut_drops_the_edges_the_chain_does_not_need() {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models");
        let policy = Policy::load(dir.join("policy-gcbc")).unwrap();
        let problem = ChainProblem::new(vec![Task::OpenDrawer], 1).unwrap();
        let root = problem.reset(&mut Playground::new().unwrap()).unwrap();
        let edge = |f: &dyn Fn(&mut Vec<f32>), steps| {
            let mut goal = root.obs32.to_vec();
            f(&mut goal);
            PlanEdge {
                task: PgTask {
                    goal,
                    noise: Vec::new(),
                    compose: None,
                },
                steps,
                z: Vec::new(),
                object: None,
            }
        };
        let open = |g: &mut Vec<f32>| g[idx::DRAWER] = 0.2;
        let edges = vec![
            edge(&|g| g[idx::EE_POS] += 0.1, 32),
            edge(&open, 64),
            edge(&|g| (open(g), g[idx::DOOR] = 0.3).1, 96),
        ];
        let states: Vec<PgState> = vec![root.clone(); 4];
        let (short, predicted) =
            shortcut(&problem, &policy, &mut Jump, (edges.clone(), states), 0).unwrap();
        // First to last: the gripper's move goes, then the first opening (the last edge opens
        // the drawer too).
        assert_eq!(short, vec![edges[2].clone()]);
        assert_eq!(predicted.len(), 2);
        assert!((predicted[1].obs[idx::DRAWER] - 0.2).abs() < 1e-6);
        // A path whose prediction does not complete the chain is left as it was.
        let idle = vec![edges[0].clone()];
        let (kept, _) = shortcut(
            &problem,
            &policy,
            &mut Jump,
            (idle.clone(), vec![root.clone(); 2]),
            0,
        )
        .unwrap();
        assert_eq!(kept, idle);
    }

    fn task(goal: &[f32], compose: Option<u32>) -> PgTask {
        PgTask {
            goal: goal.to_vec(),
            noise: vec![0.5],
            compose,
        }
    }

    #[test]
    fn a_composed_task_moves_one_object_of_its_goal_and_keeps_the_rest_of_the_start() {
        let start = vec![0.1f32; OBS_DIM];
        let mut goal = vec![0.3f32; OBS_DIM];
        // The goal has the drawer and the block elsewhere; the door, buttons and lights as
        // the start has them (within the tolerance).
        goal[idx::DOOR] = 0.11;
        goal[idx::BUTTONS..idx::BLOCK_POS].fill(0.1);
        let arm = idx::EE_POS..=idx::GRIPPER_OPENING;
        let drawer = task(&goal, Some(0)).composed(&start);
        let block = task(&goal, Some(1)).composed(&start);
        assert_eq!(task(&goal, Some(0)).object(&start), Some(0));
        assert_eq!(task(&goal, Some(1)).object(&start), Some(5));
        assert_eq!(task(&goal, None).object(&start), None);
        assert_eq!(task(&goal, Some(9)).with_object(&start, Some(0)), drawer);
        assert_eq!(
            task(&goal, Some(2)).composed(&start),
            drawer,
            "picks wrap around"
        );
        for (k, (d, b)) in drawer.goal.iter().zip(&block.goal).enumerate() {
            let (want_d, want_b) = if arm.contains(&k) {
                (0.3, 0.3)
            } else if k == idx::DRAWER {
                (0.3, 0.1)
            } else if k >= idx::BLOCK_POS {
                (0.1, 0.3)
            } else {
                (0.1, 0.1)
            };
            assert_eq!((*d, *b), (want_d, want_b), "entry {k}");
        }
        assert_eq!(drawer.noise, vec![0.5]);
        assert_eq!(drawer.compose, None);
        // Nothing elsewhere: the gripper alone moves.
        let mut still = start.clone();
        for i in arm.clone() {
            still[i] = 0.3;
        }
        assert_eq!(task(&still, Some(7)).composed(&start).goal, still);
        assert_eq!(task(&still, Some(7)).object(&start), None);
        assert_eq!(
            task(&goal, Some(1)).with_object(&start, None).goal[idx::BLOCK_POS],
            0.1
        );
        // Uncomposed tasks are the goal as drawn.
        assert_eq!(task(&goal, None).composed(&start), task(&goal, None));
    }
}
