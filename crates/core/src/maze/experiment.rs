//! Plan the maze's A-B-C-D chain over many seeds and summarise, for the example, the tests and
//! the benchmarks.

use super::{GoalSampler, LampChain, MazeSim, MazeState, MazeTaskModel, MazeTdc, World};
use crate::{
    Belt, ConfigError, NearestL2, PlanError, PlanRng, PlannerConfig, Propagator, Selector,
    SelectorKind, TdcCutoff, Uniform, check_trajectory,
};
use rand::{Rng, SeedableRng};
use std::sync::Arc;
use std::time::Instant;

/// Which propagator grows the tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PropagatorKind {
    /// [`MazeSim`]: every step simulated with noise.
    Sim,
    /// [`MazeTaskModel`]: one jump per edge; the plan is then executed in the simulator.
    Task,
}

impl std::str::FromStr for PropagatorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sim" => Ok(Self::Sim),
            "task" => Ok(Self::Task),
            other => Err(format!("unknown propagator '{other}'; accepted: sim, task")),
        }
    }
}

/// What to run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ExperimentConfig {
    /// Number of seeds (plans).
    pub seeds: u64,
    /// First seed; seeds are `first_seed .. first_seed + seeds`.
    pub first_seed: u64,
    /// Node selection.
    pub selector: SelectorKind,
    /// Edge propagation.
    pub propagator: PropagatorKind,
    /// Planner parameters (samples, durations).
    pub planner: PlannerConfig,
    /// Play episodes collected per seed for the goal samples.
    pub play_episodes: usize,
    /// Edges per play episode.
    pub play_edges: usize,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        Self {
            seeds: 50,
            first_seed: 0,
            selector: SelectorKind::Tdc { d_cutoff: 64.0 },
            propagator: PropagatorKind::Sim,
            planner: PlannerConfig::default(),
            play_episodes: 64,
            play_edges: 48,
        }
    }
}

/// One seed's plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SeedOutcome {
    /// The seed.
    pub seed: u64,
    /// Whether the planner found a successful trajectory.
    pub solved: bool,
    /// Its cost in control steps.
    pub cost: Option<u64>,
    /// Chain progress of the returned path (lamps of the chain lit in order, 0 to 4).
    pub progress: u8,
    /// Reference cost: the noise-free shortest tour through the region centres, in steps.
    pub reference_cost: f64,
    /// For a solved plan: whether re-checking the planned trajectory as a whole (simulator) or
    /// executing the plan once in the simulator (task model) succeeds.
    pub verified: Option<bool>,
    /// Planning wall time in milliseconds.
    pub plan_ms: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Tree size.
    pub nodes: usize,
    /// The plan's goal states (x, y, lamps S, A, B, C, D).
    pub goals: Vec<[f32; 7]>,
    /// The plan's edge durations.
    pub durations: Vec<u32>,
}

/// Aggregate over seeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExperimentSummary {
    /// Selector name.
    pub selector: String,
    /// Propagator.
    pub propagator: PropagatorKind,
    /// Planner samples per plan.
    pub samples: usize,
    /// Number of seeds.
    pub seeds: u64,
    /// Seeds solved.
    pub solved: u64,
    /// `solved / seeds`.
    pub solve_rate: f64,
    /// Mean cost of solved plans, in control steps.
    pub mean_cost: Option<f64>,
    /// Mean of cost / reference cost over solved plans.
    pub mean_cost_ratio: Option<f64>,
    /// Fraction of solved plans that verified (see [`SeedOutcome::verified`]).
    pub verified_rate: Option<f64>,
    /// Mean planning time in milliseconds.
    pub mean_plan_ms: f64,
}

fn make_selector(kind: SelectorKind, world: &Arc<World>) -> Result<Box<dyn Selector>, ConfigError> {
    Ok(match kind {
        // The maze's TDC is computed from the maze's own geometry and rules, so it is also
        // the maze's oracle distance.
        SelectorKind::Tdc { d_cutoff } | SelectorKind::Oracle { d_cutoff } => {
            Box::new(TdcCutoff::new(MazeTdc::new(world.clone()), d_cutoff)?)
        }
        SelectorKind::L2 => Box::new(NearestL2::new()),
        SelectorKind::Uniform => Box::new(Uniform::new()),
    })
}

/// Plan one seed: a start in room 0, goal samples from play data, the A-B-C-D chain.
pub fn run_seed(cfg: &ExperimentConfig, seed: u64) -> Result<SeedOutcome, PlanError> {
    let world = Arc::new(World::default());
    // Independent streams: play data and the start (1), planning (0), execution (2).
    let mut data_rng = PlanRng::seed_from_u64(seed);
    data_rng.set_stream(1);
    let sampler = GoalSampler::from_play(&world, cfg.play_episodes, cfg.play_edges, &mut data_rng);
    let start_pos = [
        data_rng.random_range(0.3..2.5f32),
        data_rng.random_range(0.3..2.5f32),
    ];
    let start = MazeState::at(start_pos[0], start_pos[1]);
    let detector = LampChain::abcd();
    let reference = f64::from(world.reference_tour(start_pos, detector.order()) / world.speed);

    let selector = make_selector(cfg.selector, &world)?;
    let propagator: Box<dyn Propagator<MazeState, super::MazeTask>> = match cfg.propagator {
        PropagatorKind::Sim => Box::new(MazeSim::new(world.clone())),
        PropagatorKind::Task => Box::new(MazeTaskModel::new(world.clone())),
    };
    let mut belt = Belt::new(
        cfg.planner.clone(),
        sampler,
        propagator,
        selector,
        detector.clone(),
    )?;
    let mut rng = PlanRng::seed_from_u64(seed);
    let t = Instant::now();
    let result = belt.plan(start, &mut rng)?;
    let plan_ms = t.elapsed().as_secs_f64() * 1e3;

    let solved = result.solved();
    let verified = solved.then(|| match cfg.propagator {
        PropagatorKind::Sim => {
            let end = *result.solution.nodes.last().expect("path has the root");
            let states: Vec<MazeState> = result
                .tree
                .trajectory_to(end)
                .into_iter()
                .copied()
                .collect();
            check_trajectory(&detector, &states)
        }
        PropagatorKind::Task => {
            let mut exec_rng = PlanRng::seed_from_u64(seed);
            exec_rng.set_stream(2);
            let mut sim = MazeSim::new(world.clone());
            let mut states = vec![start];
            for (task, &steps) in result.solution.tasks.iter().zip(&result.solution.durations) {
                let from = *states.last().expect("non-empty");
                match sim.propagate(&from, task, steps, &mut exec_rng) {
                    Ok(edge) => states.extend(edge.states),
                    Err(_) => return false,
                }
            }
            check_trajectory(&detector, &states)
        }
    });
    Ok(SeedOutcome {
        seed,
        solved,
        cost: solved.then_some(result.solution.cost),
        progress: result.tree[*result.solution.nodes.last().expect("path has the root")]
            .progress
            .done,
        reference_cost: reference,
        verified,
        plan_ms,
        iterations: result.stats.iterations,
        nodes: result.stats.nodes,
        goals: if solved {
            result.solution.tasks.iter().map(|t| t.goal.0).collect()
        } else {
            Vec::new()
        },
        durations: if solved {
            result.solution.durations.clone()
        } else {
            Vec::new()
        },
    })
}

/// Plan every seed of `cfg` (calling `each` after each one) and summarise.
pub fn run_experiment(
    cfg: &ExperimentConfig,
    mut each: impl FnMut(&SeedOutcome),
) -> Result<(ExperimentSummary, Vec<SeedOutcome>), PlanError> {
    cfg.planner.validate()?;
    let mut outcomes = Vec::with_capacity(cfg.seeds as usize);
    for seed in cfg.first_seed..cfg.first_seed + cfg.seeds {
        let o = run_seed(cfg, seed)?;
        each(&o);
        outcomes.push(o);
    }
    let solved: Vec<&SeedOutcome> = outcomes.iter().filter(|o| o.solved).collect();
    let n = solved.len() as f64;
    let mean = |f: &dyn Fn(&SeedOutcome) -> f64| {
        (!solved.is_empty()).then(|| solved.iter().map(|o| f(o)).sum::<f64>() / n)
    };
    let summary = ExperimentSummary {
        selector: cfg.selector.name().to_string(),
        propagator: cfg.propagator,
        samples: cfg.planner.samples,
        seeds: cfg.seeds,
        solved: solved.len() as u64,
        solve_rate: if cfg.seeds == 0 {
            0.0
        } else {
            n / cfg.seeds as f64
        },
        mean_cost: mean(&|o| o.cost.unwrap_or(0) as f64),
        mean_cost_ratio: mean(&|o| o.cost.unwrap_or(0) as f64 / o.reference_cost),
        verified_rate: mean(&|o| f64::from(u8::from(o.verified == Some(true)))),
        mean_plan_ms: if outcomes.is_empty() {
            0.0
        } else {
            outcomes.iter().map(|o| o.plan_ms).sum::<f64>() / outcomes.len() as f64
        },
    };
    Ok((summary, outcomes))
}
