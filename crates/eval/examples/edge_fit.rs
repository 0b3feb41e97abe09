//! What the policy does in MuJoCo with one BELT edge towards a bank goal that asks for the
//! chain's next task, by how far (in tasks) that goal lies from the edge's start.
//!
//! For each chain, the nodes after 0 / 1 / 2 / 3 tasks are those of `goal_fit`: the start,
//! then the Chain-LMP oracle's scripted subgoals, each re-simulated from its observation
//! (`rollouts::pose_from_observation`, as D_π's starts are; a node that cannot be is left
//! out and counted). At each node, up to `--edges` bank goals that ask for the next task (its
//! detector, started at the node, fires on the goal) are drawn, and each is given to the
//! policy for one edge of T steps (drawn from `--horizons`, default 32, 64, 96) from the
//! node's saved state, twice:
//! - the goal as drawn (the paper's edge);
//! - the goal reduced to the next task's object (`PgTask::with_object`: the node's scene with
//!   the goal's gripper and that object), the subtask goal a composed edge would give.
//!
//! An edge does the task when the task's detector, started at the node, fires on the edge's
//! states. Another column counts the drawn edges that did some other task instead (some
//! task's detector fired, this one's not). The last column is the task model's prediction
//! for the drawn edge: its end state, fed to the same detector, as BELT-task judges an edge.
//! The rows split the edges by the node's tasks done, by the goal's distance from the node
//! in tasks (`TaskOracle::tasks_between`), by T and by task.
//!
//! `cargo run --release -p belt-eval --example edge_fit -- --help` lists the flags; the
//! defaults are the 100 Chain-4 chains of `belt eval --seed 1` and the shipped models. A
//! diagnostic: docs/results.md, 2026-12-22 (second session).

use std::error::Error;
use std::path::PathBuf;
use std::sync::Arc;

use belt_core::SuccessDetector;
use belt_eval::oracle::TaskOracle;
use belt_eval::planning::{PgState, PgTask, aims_at_next_task, roll_policy};
use belt_eval::rollouts::pose_from_observation;
use belt_learn::Policy;
use belt_learn::dynamics::TaskModel;
use belt_playground::Playground;
use belt_playground::detect::{ChainDetector, fired};
use belt_playground::task::Task;
use belt_playground::{Observation, layout::OBS_DIM};
use clap::Parser;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

mod common;

/// One edge in MuJoCo towards bank goals that ask for the next task, on `belt eval`'s
/// scripted chains.
#[derive(Parser)]
struct Args {
    /// Tasks per chain (1 to 4).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u8).range(1..=4))]
    length: u8,
    /// Chains of `belt eval --seed S`.
    #[arg(long, default_value_t = 100)]
    chains: usize,
    /// `belt eval`'s seed, which picks the chains and their starts; it also seeds the draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Asked goals drawn per node.
    #[arg(long, default_value_t = 20)]
    edges: usize,
    /// Edge durations T in steps, one drawn per edge.
    #[arg(long, value_delimiter = ',', default_value = "32,64,96",
          value_parser = clap::value_parser!(u32).range(1..))]
    horizons: Vec<u32>,
    /// The goal bank.
    #[arg(long, default_value = "models/goals.json")]
    goals: PathBuf,
    /// The policy.
    #[arg(long, default_value = "models/policy-gcbc")]
    policy: PathBuf,
    /// The task model.
    #[arg(long, default_value = "models/task-model")]
    task_model: PathBuf,
}

/// The scene object ([`PgTask::with_object`]'s index) that `task` changes.
fn object_of(task: Task) -> usize {
    match task {
        Task::OpenDrawer | Task::CloseDrawer => 0,
        Task::OpenSliding | Task::CloseSliding => 1,
        Task::PushRed => 2,
        Task::PushGreen => 3,
        Task::PushBlue => 4,
        Task::GraspLift
        | Task::GraspUpright
        | Task::GraspFlat
        | Task::SweepObject
        | Task::KnockObject
        | Task::RotateLeft
        | Task::RotateRight
        | Task::SweepLeft
        | Task::SweepRight
        | Task::PutInShelf
        | Task::PullOutOfShelf => 5,
    }
}

/// What one edge did: in MuJoCo as drawn, reduced to the task's object, and as the task model
/// predicts the drawn edge; and whether the drawn edge in MuJoCo did some other task but not
/// this one.
#[derive(Default, Clone, Copy)]
struct Outcome {
    drawn: bool,
    other: bool,
    reduced: bool,
    model: bool,
}

/// Edges, and how many of them did each [`Outcome`].
#[derive(Default, Clone, Copy)]
struct Tally {
    edges: usize,
    drawn: usize,
    other: usize,
    reduced: usize,
    model: usize,
}

impl Tally {
    fn add(&mut self, o: Outcome) {
        self.edges += 1;
        self.drawn += usize::from(o.drawn);
        self.other += usize::from(o.other);
        self.reduced += usize::from(o.reduced);
        self.model += usize::from(o.model);
    }

    fn row(&self, label: &str) -> String {
        let pct = |x: usize| {
            if self.edges == 0 {
                "--".to_string()
            } else {
                format!("{:.1}%", 100.0 * x as f64 / self.edges as f64)
            }
        };
        format!(
            "| {label} | {} | {} | {} | {} | {} |",
            self.edges,
            pct(self.drawn),
            pct(self.other),
            pct(self.reduced),
            pct(self.model)
        )
    }
}

fn main() {
    common::exit_on_error(run);
}

fn run() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    let length = usize::from(args.length);
    let goals = common::load_goals(&args.goals)?;
    let policy = Arc::new(
        Policy::load(&args.policy).map_err(|e| format!("{}: {e}", args.policy.display()))?,
    );
    let model = TaskModel::load(&args.task_model)
        .map_err(|e| format!("{}: {e}", args.task_model.display()))?;
    let mut predicted = [0f32; OBS_DIM];
    let oracle = TaskOracle::new();
    let mut env = Playground::new()?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    // By level, and by the goal's distance: 0 / 1 / 2 / 3 / 4+ tasks, out of reach.
    let mut by_level = vec![Tally::default(); length];
    let mut by_distance = [Tally::default(); 6];
    let mut by_horizon = vec![Tally::default(); args.horizons.len()];
    let mut by_task = [Tally::default(); Task::ALL.len()];
    let (chains, skipped) = common::scripted_chains(length, args.chains, args.seed)?;
    let (mut unsimulated, mut unstable) = (0, 0);
    for chain in &chains {
        let tasks = &chain.tasks;
        for (k, level) in by_level.iter_mut().enumerate() {
            let node = if k == 0 {
                chain
                    .problem
                    .reset(&mut env)
                    .map_err(|e| format!("chain {} ({tasks:?}): {e}", chain.index))?
            } else {
                let pose = pose_from_observation(&chain.goals[k - 1].obs32);
                let Some(o) = pose.and_then(|p| env.reset_to_pose(&p).ok()) else {
                    unsimulated += 1;
                    continue;
                };
                PgState::from_observation(&o, Some(Arc::new(env.save())))
            };
            let Some(sim) = node.sim.clone() else {
                unsimulated += 1;
                continue;
            };
            let detector = ChainDetector::new(vec![tasks[k]]);
            let start = SuccessDetector::<[f64; OBS_DIM]>::start(&detector, &node.obs);
            let done =
                |states: &[[f64; OBS_DIM]]| detector.advance(&start, &node.obs, states).next > 0;
            let mut asked: Vec<usize> = (0..goals.len())
                .filter(|&i| aims_at_next_task(&detector, &start, &node.obs, &goals[i].obs32))
                .collect();
            asked.shuffle(&mut rng);
            asked.truncate(args.edges);
            for i in asked {
                let goal = &goals[i];
                let distance = oracle
                    .tasks_between(&Observation(node.obs), &Observation(goal.obs))
                    .map_or(5, |d| d.min(4));
                let h = rng.random_range(0..args.horizons.len());
                let steps = args.horizons[h];
                let noise: Vec<f32> = (0..policy.latent_dim())
                    .map(|_| rng.sample(StandardNormal))
                    .collect();
                let task = PgTask {
                    goal: goal.obs32.to_vec(),
                    noise,
                    compose: None,
                };
                let reduced = task.with_object(&node.obs32, Some(object_of(tasks[k])));
                // An edge that turns the simulation unstable does nothing, as the simulator
                // propagator makes it (the edge stays at its start); such edges are counted.
                let mut run = |t: &PgTask| -> Result<Vec<[f64; OBS_DIM]>, Box<dyn Error>> {
                    env.restore(&sim)?;
                    let mut states = Vec::with_capacity(steps as usize);
                    let stable =
                        roll_policy(&mut env, &policy, &node.obs32, t, steps, &mut rng, |s| {
                            states.push(s.0)
                        })?;
                    if !stable {
                        unstable += 1;
                        states.clear();
                    }
                    Ok(states)
                };
                let drawn = run(&task)?;
                let reduced = run(&reduced)?;
                let z = policy.z_from_noise(&node.obs32, &task.goal, &task.noise)?;
                model.predict(&node.obs32, &task.goal, &z, steps, &mut predicted)?;
                let end = PgState::from_f32(&predicted)?;
                let did = |states: &[[f64; OBS_DIM]]| !states.is_empty() && done(states);
                let outcome = Outcome {
                    drawn: did(&drawn),
                    other: !did(&drawn) && !fired(&node.obs, &drawn).is_empty(),
                    reduced: did(&reduced),
                    model: done(&[end.obs]),
                };
                level.add(outcome);
                by_distance[distance].add(outcome);
                by_horizon[h].add(outcome);
                if let Some(t) = Task::ALL.iter().position(|&t| t == tasks[k]) {
                    by_task[t].add(outcome);
                }
            }
        }
    }
    println!(
        "{} Chain-{} chains (seed {}; {skipped} without a scripted execution left out, \
         {unsimulated} nodes not re-simulated, {unstable} unstable runs), up to {} asked goals per node from {} ({} goals), T in {:?}, policy {}, task model {}",
        chains.len(),
        args.length,
        args.seed,
        args.edges,
        args.goals.display(),
        goals.len(),
        args.horizons,
        args.policy.display(),
        args.task_model.display()
    );
    println!(
        "\n| edges | count | did the task in MuJoCo, goal as drawn | did another task instead | \
         did the task, goal reduced to its object | task model's prediction, as drawn |"
    );
    println!("|---|---|---|---|---|---|");
    for (k, t) in by_level.iter().enumerate() {
        println!("{}", t.row(&format!("from nodes with {k} tasks done")));
    }
    let distances = [
        "goal 0 tasks away",
        "goal 1 tasks away",
        "goal 2 tasks away",
        "goal 3 tasks away",
        "goal 4+ tasks away",
        "goal out of reach",
    ];
    for (label, t) in distances.iter().zip(&by_distance) {
        println!("{}", t.row(label));
    }
    for (h, t) in args.horizons.iter().zip(&by_horizon) {
        println!("{}", t.row(&format!("T = {h}")));
    }
    for (task, t) in Task::ALL.iter().zip(&by_task) {
        println!("{}", t.row(task.name()));
    }
    Ok(())
}
