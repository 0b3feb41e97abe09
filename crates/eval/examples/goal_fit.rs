//! What each selection rule needs of the goal bank, measured on scripted chains.
//!
//! For each chain, the scripted skills run the chain from its start, and the start and the
//! subtask goals the Chain-LMP oracle is given (each subtask's end; for a button press, the
//! last state with its light on) stand for the tree's nodes after 0, 1, 2 and 3 tasks. The
//! next task's detector is started afresh at each of them. For each level and bank goal it
//! asks:
//! - does the goal ask for the chain's next task (the task's detector, started at the state,
//!   fires on the goal)? Uniform selection needs only that;
//! - does it also lie within one task of the state (`TaskOracle`)? The paper's rule with an
//!   exact distance pairs a goal with a node only then;
//! - does it lie within one task of an earlier level's state as well? Then that cheaper node
//!   takes it under the paper's rule.
//!
//! `cargo run --release -p belt-eval --example goal_fit -- [--chains N] [--seed S] [--goals PATH]`
//! (defaults: the 100 chains, starts and scripted runs of `belt eval --seed 1`'s Chain-LMP
//! oracle, `models/goals.json`).
//! A diagnostic: docs/results.md, 2026-12-22.

use std::error::Error;
use std::path::PathBuf;

use belt_core::SuccessDetector;
use belt_eval::oracle::TaskOracle;
use belt_eval::planning::aims_at_next_task;
use belt_playground::Observation;
use belt_playground::Playground;
use belt_playground::detect::ChainDetector;
use belt_playground::layout::OBS_DIM;
use clap::Parser;

mod common;

const LENGTH: usize = 4;

/// What each selection rule needs of the goal bank, on `belt eval`'s scripted chains.
#[derive(Parser)]
struct Args {
    /// Chains of `belt eval --seed S` (Chain-4).
    #[arg(long, default_value_t = 100)]
    chains: usize,
    /// `belt eval`'s seed, which picks the chains and their starts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The goal bank.
    #[arg(long, default_value = "models/goals.json")]
    goals: PathBuf,
}

/// Per level, summed over chains: shares of the bank that ask, ask within one task, and ask
/// within one task of an earlier level too; and the bank's distances in tasks.
#[derive(Default)]
struct Level {
    chains: usize,
    ask: f64,
    near: f64,
    earlier: f64,
    /// Goals 0 / 1 / 2 / 3 / 4 or more tasks away, and out of reach.
    distance: [usize; 6],
}

fn main() {
    common::exit_on_error(run);
}

fn run() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    let goals = common::load_goals(&args.goals)?;
    let oracle = TaskOracle::new();
    let mut env = Playground::new()?;
    let mut levels: Vec<Level> = (0..LENGTH).map(|_| Level::default()).collect();
    let (chains, skipped) = common::scripted_chains(LENGTH, args.chains, args.seed)?;
    for chain in &chains {
        let tasks = &chain.tasks;
        let root = chain
            .problem
            .reset(&mut env)
            .map_err(|e| format!("chain {} ({tasks:?}): {e}", chain.index))?;
        let mut states = vec![Observation(root.obs)];
        states.extend(chain.goals.iter().map(|g| Observation(g.obs)));
        for (k, level) in levels.iter_mut().enumerate() {
            let node = &states[k];
            let detector = ChainDetector::new(vec![tasks[k]]);
            let start = SuccessDetector::<[f64; OBS_DIM]>::start(&detector, &node.0);
            let (mut ask, mut near, mut earlier) = (0usize, 0usize, 0usize);
            for goal in &goals {
                let g = &Observation(goal.obs);
                let d = oracle.tasks_between(node, g);
                level.distance[d.map_or(5, |d| d.min(4))] += 1;
                if !aims_at_next_task(&detector, &start, &node.0, &goal.obs32) {
                    continue;
                }
                ask += 1;
                if d.is_some_and(|d| d <= 1) {
                    near += 1;
                    let cheaper = states[..k]
                        .iter()
                        .any(|s| oracle.tasks_between(s, g).is_some_and(|d| d <= 1));
                    earlier += usize::from(cheaper);
                }
            }
            let m = goals.len() as f64;
            level.chains += 1;
            level.ask += ask as f64 / m;
            level.near += near as f64 / m;
            level.earlier += earlier as f64 / m;
        }
    }
    let chains = levels[0].chains;
    println!(
        "{chains} Chain-{LENGTH} chains (seed {}; {skipped} without a scripted execution left out), {} goals ({})",
        args.seed,
        goals.len(),
        args.goals.display()
    );
    println!(
        "| tasks done | goal asks for the next task | and is within one task | and within one task of an earlier level |"
    );
    println!("|---|---|---|---|");
    let pct = |x: f64, n: usize| format!("{:.2}%", 100.0 * x / n.max(1) as f64);
    for (k, l) in levels.iter().enumerate() {
        println!(
            "| {k} | {} | {} | {} |",
            pct(l.ask, l.chains),
            pct(l.near, l.chains),
            pct(l.earlier, l.chains)
        );
    }
    println!("\n| tasks done | goals 0 / 1 / 2 / 3 / 4+ tasks away / out of reach |");
    println!("|---|---|");
    for (k, l) in levels.iter().enumerate() {
        let n: usize = l.distance.iter().sum();
        let shares: Vec<String> = l
            .distance
            .iter()
            .map(|&c| format!("{:.1}%", 100.0 * c as f64 / n.max(1) as f64))
            .collect();
        println!("| {k} | {} |", shares.join(" / "));
    }
    Ok(())
}
