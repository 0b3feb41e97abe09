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
use belt_eval::baselines::scripted_goals;
use belt_eval::evaluate::{chain_seed, select_chains};
use belt_eval::oracle::TaskOracle;
use belt_eval::planning::{ChainProblem, GoalBank, PgState};
use belt_playground::Observation;
use belt_playground::Playground;
use belt_playground::detect::ChainDetector;
use belt_playground::layout::OBS_DIM;

const LENGTH: usize = 4;
const USAGE: &str = "usage: goal_fit [--chains N] [--seed S] [--goals PATH]";

struct Args {
    chains: usize,
    seed: u64,
    goals: PathBuf,
}

fn parse_args() -> Result<Option<Args>, String> {
    let mut args = Args {
        chains: 100,
        seed: 1,
        goals: PathBuf::from("models/goals.json"),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--help" || flag == "-h" {
            return Ok(None);
        }
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--chains" => {
                args.chains = value
                    .parse()
                    .map_err(|_| format!("--chains {value}: expected a count of chains"))?
            }
            "--seed" => {
                args.seed = value
                    .parse()
                    .map_err(|_| format!("--seed {value}: expected an unsigned integer"))?
            }
            "--goals" => args.goals = PathBuf::from(value),
            other => {
                return Err(format!("unknown argument {other}; {USAGE}"));
            }
        }
    }
    Ok(Some(args))
}

/// A bank goal or scripted state, checked as a planner state is.
fn observation(v: &[f32]) -> Result<Observation, belt_eval::EvalError> {
    Ok(Observation(PgState::from_f32(v)?.obs))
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
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn Error>> {
    let Some(args) = parse_args()? else {
        println!("{USAGE}");
        return Ok(());
    };
    let bank = GoalBank::load(&args.goals)?;
    let goals = bank
        .goals
        .iter()
        .map(|g| observation(g))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("{}: {e}", args.goals.display()))?;
    if goals.is_empty() {
        return Err(format!("{}: no goals", args.goals.display()).into());
    }
    let oracle = TaskOracle::new();
    let mut env = Playground::new()?;
    let mut levels: Vec<Level> = (0..LENGTH).map(|_| Level::default()).collect();
    let mut skipped = 0;
    for (index, tasks) in select_chains(LENGTH, Some(args.chains), args.seed) {
        let seed = chain_seed(args.seed, index);
        let context = |e: belt_eval::EvalError| format!("chain {index} ({tasks:?}): {e}");
        let problem = ChainProblem::new(tasks.clone(), seed).map_err(context)?;
        // As the Chain-LMP oracle: up to 5 scripted runs until one passes the chain detector.
        let Some(scripted) = scripted_goals(&problem, seed, 5).map_err(context)? else {
            skipped += 1;
            continue;
        };
        let root = problem.reset(&mut env).map_err(context)?;
        let mut states = vec![Observation(root.obs)];
        for g in &scripted.goals {
            states.push(observation(g).map_err(context)?);
        }
        for (k, level) in levels.iter_mut().enumerate() {
            let node = &states[k];
            let detector = ChainDetector::new(vec![tasks[k]]);
            let start = SuccessDetector::<[f64; OBS_DIM]>::start(&detector, &node.0);
            let (mut ask, mut near, mut earlier) = (0usize, 0usize, 0usize);
            for g in &goals {
                let d = oracle.tasks_between(node, g);
                level.distance[d.map_or(5, |d| d.min(4))] += 1;
                let asked = detector.advance(&start, &node.0, &[g.0]).next > 0;
                if !asked {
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
