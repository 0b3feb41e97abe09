//! The BELT search loop (paper Algorithm 1).

use crate::{
    ConfigError, Edge, EdgeKind, Node, NodeId, Observation, PlanError, PlanRng, Propagator,
    Selector, SuccessDetector, TaskSampler, Tree,
};
use rand::Rng;
use std::time::{Duration, Instant};

/// The longest edge duration a configuration accepts, in control steps (an hour at 30 Hz):
/// an edge's states are kept in memory, so a mistyped duration must not exhaust it.
pub const MAX_DURATION: u32 = 108_000;

/// The paper's edge durations T (control steps), the planner's by default.
pub const PAPER_DURATIONS: [u32; 3] = [32, 64, 96];

/// Planner parameters. Defaults are the paper's: 2500 samples, durations {32, 64, 96}.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PlannerConfig {
    /// Number of iterations (samples), each adding one edge. 0 means "until the time budget".
    pub samples: usize,
    /// Edge durations in control steps; each edge draws one uniformly.
    pub durations: Vec<u32>,
    /// Optional wall-clock budget. A plan that stops on time is not reproducible by seed.
    pub time_budget: Option<Duration>,
    /// Stop at the first solution instead of using every sample to find a cheaper one.
    pub stop_at_first_solution: bool,
    /// Whether solution nodes are offered to the selector for further expansion. Off by
    /// default: every descendant of a solution is a costlier solution.
    pub expand_solutions: bool,
    /// Offer nodes to the selector ordered by how much of the task their path has done (the
    /// detector's [`SuccessDetector::score`]) before cost-to-come: among the nodes a
    /// cost-aware selector ([`crate::TdcCutoff`]) finds eligible, the most advanced wins and
    /// cost-to-come breaks ties. Off by default, as in the paper, whose selection is by
    /// cost-to-come alone and whose detector is a binary black box. Where the task's
    /// progress is invisible in the state (a transient event such as a button press), nodes
    /// that have done it look like their cheaper parents and are almost never expanded;
    /// this makes the search go on from them. Selectors that ignore cost are unaffected.
    pub progress_first: bool,
    /// Goals drawn per iteration at most: while the selector finds no node fit to expand
    /// towards the drawn goal ([`Selector::select_eligible`]: for [`crate::TdcCutoff`], no
    /// node within the cutoff), the task is drawn again, up to this many times; the last
    /// draw takes the selector's fallback choice. 1 (the default) expands towards every
    /// drawn goal. The paper does not say what happens when no node is within the cutoff;
    /// a goal far from every node asks the model for an edge it was never trained on
    /// (docs/results.md measures both).
    pub goal_draws: u32,
    /// Tasks drawn per iteration at most for the selected node (selected once, for the first
    /// draw) until one aims at the task's next step from there, as [`Belt::plan_aimed`]'s
    /// `aims` judges it (a cheap test before any rollout, e.g. the detector fed the goal);
    /// that one is expanded, or where none aims the first, so the tree still explores. 1 (the
    /// default, the paper, which does not goal-bias) expands towards every drawn goal;
    /// [`Belt::plan`] never judges aim.
    pub aim_draws: u32,
}

/// `score` if it is a valid [`SuccessDetector::score`], in [0, 1].
fn checked_score(score: f64, iteration: usize) -> Result<f64, PlanError> {
    if (0.0..=1.0).contains(&score) {
        Ok(score)
    } else {
        Err(PlanError::BadScore {
            iteration,
            value: score,
        })
    }
}

/// The cost a node is offered to the selector with: its cost-to-come, or with
/// `progress_first` its score's shortfall from 1 first (in 2^20 steps) and its cost-to-come
/// (capped at 2^40 - 1 control steps) second, packed so that integer order is that order.
pub fn selection_cost(progress_first: bool, score: f64, cost: u64) -> u64 {
    const COST_BITS: u32 = 40;
    if !progress_first {
        return cost;
    }
    let shortfall = ((1.0 - score).clamp(0.0, 1.0) * f64::from(1u32 << 20)).round() as u64;
    (shortfall << COST_BITS) | cost.min((1u64 << COST_BITS) - 1)
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            samples: 2500,
            durations: PAPER_DURATIONS.to_vec(),
            time_budget: None,
            stop_at_first_solution: false,
            expand_solutions: false,
            progress_first: false,
            goal_draws: 1,
            aim_draws: 1,
        }
    }
}

impl PlannerConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.durations.is_empty() {
            return Err(ConfigError::EmptyDurations);
        }
        if self.durations.contains(&0) {
            return Err(ConfigError::ZeroDuration);
        }
        if let Some(&d) = self.durations.iter().find(|&&d| d > MAX_DURATION) {
            return Err(ConfigError::LongDuration(d));
        }
        if self.goal_draws == 0 {
            return Err(ConfigError::ZeroGoalDraws);
        }
        if self.aim_draws == 0 {
            return Err(ConfigError::ZeroAimDraws);
        }
        match self.time_budget {
            Some(t) if t.is_zero() => return Err(ConfigError::ZeroTimeBudget),
            None if self.samples == 0 => return Err(ConfigError::ZeroSamples),
            _ => {}
        }
        Ok(())
    }
}

/// How a plan ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// At least one successful trajectory was found; the solution is the cheapest.
    Exact,
    /// No success; the solution is the path to the node with the best partial progress.
    Approximate,
}

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// All samples were used.
    Samples,
    /// The time budget ran out.
    TimeBudget,
    /// A solution was found and `stop_at_first_solution` was set.
    FirstSolution,
    /// No node could be expanded: the root is already a success (and
    /// `expand_solutions` is off, so no path could be cheaper), or no continuation of it can
    /// succeed ([`SuccessDetector::is_dead`]). The loop ran no iteration.
    NothingToExpand,
}

/// Wall time spent in each phase of the loop.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhaseTimes {
    /// Drawing tasks.
    pub sample: Duration,
    /// Selecting nodes (includes the temporal distance model's batched call).
    pub select: Duration,
    /// Rolling out edges.
    pub propagate: Duration,
    /// Advancing the success detector.
    pub detect: Duration,
    /// Inserting nodes into the tree and the selector.
    pub insert: Duration,
}

/// Counters of one plan.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanStats {
    /// Iterations run.
    pub iterations: usize,
    /// Nodes in the tree, root included.
    pub nodes: usize,
    /// Number of solution nodes found.
    pub solutions: usize,
    /// Iteration at which the first solution was found.
    pub first_solution_iteration: Option<usize>,
    /// Goals drawn again because no node was fit to expand towards the one before
    /// ([`PlannerConfig::goal_draws`]).
    #[serde(default)]
    pub goal_redraws: usize,
    /// Iterations whose edge aims at the next step from its node, with
    /// [`PlannerConfig::aim_draws`] above 1 (0 otherwise).
    #[serde(default)]
    pub aimed_edges: usize,
    /// Time per phase.
    pub phases: PhaseTimes,
    /// Total wall time of the plan.
    pub total: Duration,
}

/// A path through the tree, root first.
#[derive(Debug, Clone)]
pub struct Solution<S, Z> {
    /// Node ids from the root to the end.
    pub nodes: Vec<NodeId>,
    /// Each edge's task (one fewer than `nodes`).
    pub tasks: Vec<Z>,
    /// Each edge's duration in control steps.
    pub durations: Vec<u32>,
    /// The node states along the path, root first (edge intermediate states are in the tree).
    pub states: Vec<S>,
    /// Total duration in control steps.
    pub cost: u64,
}

/// The outcome of [`Belt::plan`].
#[derive(Debug, Clone)]
pub struct PlanResult<S, Z, P> {
    /// Exact or approximate.
    pub status: PlanStatus,
    /// The cheapest successful path, or the best approximate one.
    pub solution: Solution<S, Z>,
    /// Why the loop stopped.
    pub stop: StopReason,
    /// The whole search tree.
    pub tree: Tree<S, Z, P>,
    /// Counters and timings.
    pub stats: PlanStats,
}

impl<S, Z, P> PlanResult<S, Z, P> {
    /// Whether a successful trajectory was found.
    pub fn solved(&self) -> bool {
        self.status == PlanStatus::Exact
    }
}

/// The BELT planner: a task sampler, a propagator, a selector and a success detector.
#[derive(Debug, Clone)]
pub struct Belt<T, P, Sel, D> {
    config: PlannerConfig,
    sampler: T,
    propagator: P,
    selector: Sel,
    detector: D,
}

fn first_non_finite(obs: &[f32]) -> Option<(usize, f32)> {
    obs.iter().position(|v| !v.is_finite()).map(|i| (i, obs[i]))
}

impl<T, P, Sel, D> Belt<T, P, Sel, D>
where
    T: TaskSampler,
    Sel: Selector,
{
    /// A planner; the configuration is validated here.
    pub fn new(
        config: PlannerConfig,
        sampler: T,
        propagator: P,
        selector: Sel,
        detector: D,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            config,
            sampler,
            propagator,
            selector,
            detector,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The selector (e.g. to read its model after planning).
    pub fn selector(&self) -> &Sel {
        &self.selector
    }

    /// The propagator.
    pub fn propagator_mut(&mut self) -> &mut P {
        &mut self.propagator
    }

    /// Plan from `start`. With a fixed sample count, the same `rng` seed gives the same tree
    /// and solution, whatever the number of threads the components use.
    pub fn plan<S>(
        &mut self,
        start: S,
        rng: &mut PlanRng,
    ) -> Result<PlanResult<S, T::Task, D::Progress>, PlanError>
    where
        S: Observation + Clone,
        P: Propagator<S, T::Task>,
        D: SuccessDetector<S>,
    {
        self.plan_aimed(start, rng, |_, _, _| true)
    }

    /// [`Belt::plan`] with a goal bias (not in the paper): `aims(state, progress, task)` says
    /// whether `task`, expanded from a node with that state and detector progress, aims at the
    /// next step of the task (for a chain: whether its goal would complete the next subtask).
    /// Each iteration draws up to [`PlannerConfig::aim_draws`] tasks for its node and expands
    /// the first that aims, or the first drawn where none does. With `aim_draws` 1, `aims` is
    /// never called and this is [`Belt::plan`].
    pub fn plan_aimed<S>(
        &mut self,
        start: S,
        rng: &mut PlanRng,
        aims: impl FnMut(&S, &D::Progress, &T::Task) -> bool,
    ) -> Result<PlanResult<S, T::Task, D::Progress>, PlanError>
    where
        S: Observation + Clone,
        P: Propagator<S, T::Task>,
        D: SuccessDetector<S>,
    {
        let progress = self.detector.start(&start);
        self.plan_aimed_from(start, progress, rng, aims)
    }

    /// [`Belt::plan_aimed`] from a start whose trajectory so far has made `progress` (the
    /// detector's progress there, e.g. to replan in the middle of an execution: the root is
    /// where the execution stands, and the tree goes on judging the whole trajectory).
    pub fn plan_aimed_from<S>(
        &mut self,
        start: S,
        progress: D::Progress,
        rng: &mut PlanRng,
        mut aims: impl FnMut(&S, &D::Progress, &T::Task) -> bool,
    ) -> Result<PlanResult<S, T::Task, D::Progress>, PlanError>
    where
        S: Observation + Clone,
        P: Propagator<S, T::Task>,
        D: SuccessDetector<S>,
    {
        let t_plan = Instant::now();
        if let Some((index, value)) = first_non_finite(start.observation()) {
            return Err(PlanError::InvalidStart { index, value });
        }
        let mut phases = PhaseTimes::default();
        let root_progress = progress;
        let root_solved = self.detector.is_success(&root_progress);
        // A root no edge can improve on: solved at cost 0, or dead. It is never offered to the
        // selector, as no other such node is, and the loop does not start.
        let root_final = if root_solved {
            !self.config.expand_solutions
        } else {
            self.detector.is_dead(&root_progress)
        };
        let mut tree = Tree::new(start, root_progress);
        self.selector.clear();
        let root_score = checked_score(self.detector.score(&tree[NodeId::ROOT].progress), 0)?;
        if !root_final {
            let root_cost = selection_cost(self.config.progress_first, root_score, 0);
            self.selector
                .insert(
                    NodeId::ROOT,
                    tree[NodeId::ROOT].state.observation(),
                    root_cost,
                )
                .map_err(|source| PlanError::Select {
                    iteration: 0,
                    source,
                })?;
        }

        // best solution: (cost, node); best approximate: (score, -cost) maximised.
        let mut best: Option<(u64, NodeId)> = root_solved.then_some((0, NodeId::ROOT));
        let mut best_partial = (root_score, NodeId::ROOT);
        let mut solutions = usize::from(root_solved);
        let mut first_solution_iteration = root_solved.then_some(0);
        // A budget past what the clock can represent is no deadline.
        let deadline = self.config.time_budget.and_then(|b| t_plan.checked_add(b));
        let mut stop = if root_final {
            StopReason::NothingToExpand
        } else {
            StopReason::Samples
        };
        let mut iteration = 0usize;
        let mut goal_redraws = 0usize;
        let mut aimed_edges = 0usize;

        loop {
            if root_final || (self.config.samples > 0 && iteration >= self.config.samples) {
                break;
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                stop = StopReason::TimeBudget;
                break;
            }
            if self.config.stop_at_first_solution && best.is_some() {
                stop = StopReason::FirstSolution;
                break;
            }

            let (mut sample_time, mut select_time) = (Duration::ZERO, Duration::ZERO);
            let mut draw = 1;
            let (mut task, steps, parent) = loop {
                let t0 = Instant::now();
                let task = self.sampler.sample(rng);
                let steps = self.config.durations[rng.random_range(0..self.config.durations.len())];
                let ts = Instant::now();
                let goal = self.sampler.goal(&task);
                if let Some((index, value)) = goal.and_then(first_non_finite) {
                    return Err(PlanError::NonFiniteGoal {
                        iteration,
                        index,
                        value,
                    });
                }
                let parent = if draw < self.config.goal_draws {
                    self.selector.select_eligible(goal, rng)
                } else {
                    self.selector.select(goal, rng).map(Some)
                }
                .map_err(|source| PlanError::Select { iteration, source })?;
                sample_time += ts - t0;
                select_time += ts.elapsed();
                match parent {
                    Some(parent) if parent.index() >= tree.len() => {
                        return Err(PlanError::UnknownNode {
                            iteration,
                            node: parent,
                            nodes: tree.len(),
                        });
                    }
                    Some(parent) => break (task, steps, parent),
                    None => {
                        goal_redraws += 1;
                        draw += 1;
                    }
                }
            };
            // The goal bias: more tasks drawn for the selected node until one aims at its next
            // step (no selection per draw: the aim test is cheap, a selection is not).
            if self.config.aim_draws > 1 {
                let t1 = Instant::now();
                let node = &tree[parent];
                if aims(&node.state, &node.progress, &task) {
                    aimed_edges += 1;
                } else {
                    for _ in 1..self.config.aim_draws {
                        let other = self.sampler.sample(rng);
                        if aims(&node.state, &node.progress, &other) {
                            task = other;
                            aimed_edges += 1;
                            break;
                        }
                    }
                }
                sample_time += t1.elapsed();
            }
            let t2 = Instant::now();
            let parent_node = &tree[parent];
            let edge: Edge<S> = self
                .propagator
                .propagate(&parent_node.state, &task, steps, rng)
                .map_err(|source| PlanError::Propagate {
                    iteration,
                    parent,
                    source,
                })?;
            let t3 = Instant::now();
            if edge.states.is_empty() {
                return Err(PlanError::EmptyEdge { iteration, parent });
            }
            for s in &edge.states {
                if let Some((index, value)) = first_non_finite(s.observation()) {
                    return Err(PlanError::NonFiniteState {
                        iteration,
                        parent,
                        index,
                        value,
                    });
                }
            }
            let progress =
                self.detector
                    .advance(&parent_node.progress, &parent_node.state, &edge.states);
            let solved = self.detector.is_success(&progress);
            let dead = !solved && self.detector.is_dead(&progress);
            let score = checked_score(self.detector.score(&progress), iteration)?;
            let t4 = Instant::now();

            let cost = parent_node.cost + u64::from(steps);
            let mut states = edge.states;
            let state = states.pop().expect("checked non-empty above");
            let edge_states = match edge.kind {
                EdgeKind::Trajectory => states,
                EdgeKind::EndOnly => Vec::new(),
            };
            let id = tree.push(Node {
                state,
                parent: Some(parent),
                task: Some(task),
                steps,
                cost,
                progress,
                edge_states,
            });
            if solved {
                solutions += 1;
                first_solution_iteration.get_or_insert(iteration);
                if best.is_none_or(|(c, _)| cost < c) {
                    best = Some((cost, id));
                }
            } else if score > best_partial.0
                || (score == best_partial.0 && cost < tree[best_partial.1].cost)
            {
                best_partial = (score, id);
            }
            if !dead && (!solved || self.config.expand_solutions) {
                self.selector
                    .insert(
                        id,
                        tree[id].state.observation(),
                        selection_cost(self.config.progress_first, score, cost),
                    )
                    .map_err(|source| PlanError::Select { iteration, source })?;
            }
            let t5 = Instant::now();

            phases.sample += sample_time;
            phases.select += select_time;
            phases.propagate += t3 - t2;
            phases.detect += t4 - t3;
            phases.insert += t5 - t4;
            iteration += 1;
        }

        let (status, end) = match best {
            Some((_, id)) => (PlanStatus::Exact, id),
            None => (PlanStatus::Approximate, best_partial.1),
        };
        let solution = extract_solution(&tree, end);
        let stats = PlanStats {
            iterations: iteration,
            nodes: tree.len(),
            solutions,
            first_solution_iteration,
            goal_redraws,
            aimed_edges,
            phases,
            total: t_plan.elapsed(),
        };
        Ok(PlanResult {
            status,
            solution,
            stop,
            tree,
            stats,
        })
    }
}

fn extract_solution<S: Clone, Z: Clone, P>(tree: &Tree<S, Z, P>, end: NodeId) -> Solution<S, Z> {
    let nodes = tree.path_to(end);
    let mut tasks = Vec::with_capacity(nodes.len().saturating_sub(1));
    let mut durations = Vec::with_capacity(tasks.capacity());
    let mut states = Vec::with_capacity(nodes.len());
    for &id in &nodes {
        let node = &tree[id];
        if let Some(task) = &node.task {
            tasks.push(task.clone());
            durations.push(node.steps);
        }
        states.push(node.state.clone());
    }
    Solution {
        nodes,
        tasks,
        durations,
        states,
        cost: tree[end].cost,
    }
}
