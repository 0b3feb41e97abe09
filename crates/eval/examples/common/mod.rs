//! What the diagnostics `goal_fit` and `edge_fit` share: the goal bank read as planner
//! states, and `belt eval`'s chains with the Chain-LMP oracle's scripted subgoals.

use std::error::Error;
use std::path::Path;

use belt_eval::baselines::scripted_goals;
use belt_eval::evaluate::{chain_seed, select_chains};
use belt_eval::planning::{ChainProblem, GoalBank, PgState};
use belt_playground::task::Task;

/// Runs `run`, printing its error and exiting with status 1 if it fails.
pub fn exit_on_error(run: impl FnOnce() -> Result<(), Box<dyn Error>>) {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

/// The bank's goals, each checked as a planner state is; an error names the file.
pub fn load_goals(path: &Path) -> Result<Vec<PgState>, String> {
    let bank = GoalBank::load(path).map_err(|e| e.to_string())?;
    let goals = bank
        .goals
        .iter()
        .map(|g| PgState::from_f32(g))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if goals.is_empty() {
        return Err(format!("{}: no goals", path.display()));
    }
    Ok(goals)
}

/// One chain of `belt eval --seed S`, with its start and the scripted subgoals the Chain-LMP
/// oracle is given (each subtask's end; for a button press, the last state with its light
/// on).
pub struct ScriptedChain {
    /// The chain's index in `symbolic::chains(length)`.
    pub index: usize,
    pub tasks: Vec<Task>,
    pub problem: ChainProblem,
    pub goals: Vec<PgState>,
}

/// The first `count` chains of `length` tasks that `belt eval --seed seed` plans, each with
/// the oracle's scripted run (up to 5 tries until one passes the chain detector), and how
/// many chains had no passing run and are left out.
pub fn scripted_chains(
    length: usize,
    count: usize,
    seed: u64,
) -> Result<(Vec<ScriptedChain>, usize), String> {
    let mut chains = Vec::new();
    let mut skipped = 0;
    for (index, tasks) in select_chains(length, Some(count), seed) {
        let seed = chain_seed(seed, index);
        let context = |e: belt_eval::EvalError| format!("chain {index} ({tasks:?}): {e}");
        let problem = ChainProblem::new(tasks.clone(), seed).map_err(context)?;
        let Some(scripted) = scripted_goals(&problem, seed, 5).map_err(context)? else {
            skipped += 1;
            continue;
        };
        let goals = scripted
            .goals
            .iter()
            .map(|g| PgState::from_f32(g))
            .collect::<Result<Vec<_>, _>>()
            .map_err(context)?;
        chains.push(ScriptedChain {
            index,
            tasks,
            problem,
            goals,
        });
    }
    Ok((chains, skipped))
}
