//! Tables and the bias figure from evaluation records (paper Table 1, Table 2, appendix
//! "Biasing the Search").
//!
//! Rates follow the paper's Table 1 caption: "plan robustness is measured by the percent of
//! solutions executed successfully (success rate) and if there was at least one successful in
//! nine attempts (feasible)". *Solution found*: applicable chains whose planned path the
//! planner's detector accepts. For a planner, *success rate* and *feasible* are over its found
//! plans (only those are executed): accepted executions over all executions of found plans,
//! and found plans with at least one accepted execution. For a method without a planning step
//! (the LMP baselines) they are over the applicable chains. *Feasible, of chains* is the
//! per-chain figure for every method: applicable chains with at least one accepted execution
//! (for a planner, solution found × feasible).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use belt_playground::task::{Task, TaskFamily};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use belt_core::SelectorKind;

use crate::evaluate::{EvalRecord, Method};
use crate::planning::{EdgeCounts, TreeShape};
use crate::{EvalError, Result};

/// One method's row of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodRow {
    /// Method name.
    pub method: String,
    /// Chains evaluated.
    pub chains: usize,
    /// Chains the method applies to.
    pub applicable: usize,
    /// Fraction of applicable chains with a plan found (planners only).
    pub solution_found: Option<f64>,
    /// Fraction of executions accepted: of found plans' executions for a planner, of all
    /// executions otherwise. `None` when nothing was executed.
    pub success_rate: Option<f64>,
    /// Fraction with at least one accepted execution: of found plans for a planner, of
    /// applicable chains otherwise. `None` when nothing was executed.
    pub feasible: Option<f64>,
    /// Fraction of applicable chains with at least one accepted execution.
    pub feasible_of_chains: f64,
    /// Mean planning time (s), planners only.
    pub plan_seconds: Option<f64>,
    /// Mean cost of found plans (control steps), planners only.
    pub mean_cost: Option<f64>,
    /// Mean wall time of one (method, chain) pair (s), planning and executions, over the
    /// records that carry it ([`EvalRecord::seconds`]); `None` when none does.
    #[serde(default)]
    pub chain_seconds: Option<f64>,
    /// Records with a pair's wall time.
    #[serde(default)]
    pub chains_timed: usize,
}

/// Rates of one method on a subset of chains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    /// Chains in the subset.
    pub chains: usize,
    /// Solution found (1 for a method without a planning step).
    pub solution_found: f64,
    /// Success rate (over found plans' executions for a planner); `None`: nothing executed.
    pub success_rate: Option<f64>,
    /// Feasible (over found plans for a planner); `None`: nothing executed.
    pub feasible: Option<f64>,
    /// Chains with at least one accepted execution, over all chains of the subset.
    pub feasible_of_chains: f64,
}

/// One row of Table 2: chains containing a task of one family.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FamilyRow {
    /// Task family.
    pub family: String,
    /// BELT with the simulator.
    pub sim: Option<Rates>,
    /// BELT with the task model.
    pub task: Option<Rates>,
    /// Task-model solution found over simulator solution found (the paper's first ratio).
    pub found_ratio: Option<f64>,
    /// Task-model feasible over simulator feasible (the paper's second ratio).
    pub feasible_ratio: Option<f64>,
    /// Task-model success rate over simulator success rate.
    pub success_ratio: Option<f64>,
}

/// `task / sim` where both exist and `sim` is above 0 (the paper's "--" otherwise).
fn ratio(sim: Option<f64>, task: Option<f64>) -> Option<f64> {
    match (sim, task) {
        (Some(a), Some(b)) if a > 0.0 => Some(b / a),
        _ => None,
    }
}

/// One point of the bias figure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BiasPoint {
    /// Propagator ("sim", "task", "action").
    pub model: String,
    /// Selector ("tdc", "l2", "uniform").
    pub selector: String,
    /// TDC cutoff (tdc only).
    pub d_cutoff: Option<f64>,
    /// Chains.
    pub chains: usize,
    /// Fraction solved.
    pub solve_rate: f64,
    /// Mean cost of the solved chains.
    pub mean_cost: Option<f64>,
}

/// How far one planner got along the chains: its best paths and, for BELT, its trees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProgressRow {
    /// Method name.
    pub method: String,
    /// Applicable chains with a recorded best path.
    pub chains: usize,
    /// Entry `k`: chains whose best path (the found plan, or the path with the most progress)
    /// completes `k` of the chain's tasks, `k = 0..=length`.
    pub best_path: Vec<usize>,
    /// Mean tasks completed by the best path.
    pub mean_tasks_done: f64,
    /// Entry `k`: the fraction of all tree nodes over the chains whose path has done `k` tasks
    /// (BELT records that carry their tree's counts; `None` otherwise).
    pub tree_nodes: Option<Vec<f64>>,
    /// Of all edges over the chains, the fraction grown from the root (BELT records with a
    /// tree shape; `None` otherwise).
    pub root_share: Option<f64>,
    /// Mean over the chains of the tree's mean node depth (edges from the root).
    pub mean_depth: Option<f64>,
    /// Mean over the chains of the tree's deepest node's depth.
    pub max_depth: Option<f64>,
    /// Entry `k`: the fraction of all edges over the chains grown from a node whose path had
    /// done `k` tasks, i.e. where the selector grew the trees (BELT records that carry edge
    /// counts; `None` otherwise, and in reports written before the field existed).
    #[serde(default)]
    pub edge_share: Option<Vec<f64>>,
    /// Entry `k < length`: of the edges grown from nodes with `k` done, the fraction that did
    /// the chain's next task (`None` where there were none), pooled over the chains.
    #[serde(default)]
    pub advance_rate: Option<Vec<Option<f64>>>,
    /// Entry `k < length`: of those edges, the fraction whose goal asked for the next task.
    #[serde(default)]
    pub ask_rate: Option<Vec<Option<f64>>>,
    /// Entry `k < length`: of the edges whose goal asked for the next task, the fraction that
    /// did it.
    #[serde(default)]
    pub advance_if_asked: Option<Vec<Option<f64>>>,
    /// Entry `k < length`: of the other edges, the fraction that did it anyway.
    #[serde(default)]
    pub advance_if_unasked: Option<Vec<Option<f64>>>,
}

/// Where one planner's chains stop: per task, of the chains whose best path reached it (every
/// task before it done), how many got past it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskStops {
    /// Method name.
    pub method: String,
    /// Entry `p`: of the chains whose best path reached position `p` (0-based), the fraction
    /// that completed the task there (`None` where none reached it).
    pub by_position: Vec<Option<f64>>,
    /// One entry per task that some chain reached, in [`Task::ALL`] order.
    pub tasks: Vec<TaskStop>,
}

/// One task's entry of [`TaskStops`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskStop {
    /// The task.
    pub task: String,
    /// Chains whose best path reached the task (it was the next one).
    pub reached: usize,
    /// Of those, the chains whose best path completed it.
    pub passed: usize,
    /// How many would have completed it had it passed at the planner's rate for the
    /// positions it was reached at ([`TaskStops::by_position`]). `passed / expected` compares
    /// the task with the planner's other tasks at the same depth: the later a task stands in
    /// a chain, the smaller the tree that reaches it.
    pub expected: f64,
}

/// Everything `belt report` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Chain length of the records.
    pub length: usize,
    /// Table 1, one row per method.
    pub table1: Vec<MethodRow>,
    /// The BELT methods Table 2 compares (simulator, task model).
    pub table2_methods: (Option<String>, Option<String>),
    /// Table 2, one row per task family.
    pub table2: Vec<FamilyRow>,
    /// The bias figure's points.
    pub bias: Vec<BiasPoint>,
    /// How far each planner got (absent in reports written before the field existed).
    #[serde(default)]
    pub progress: Vec<ProgressRow>,
    /// Where each planner's chains stop, per task (absent in reports written before the field
    /// existed).
    #[serde(default)]
    pub stops: Vec<TaskStops>,
    /// What reading the results files passed over or found mixed
    /// ([`crate::evaluate::read_records_noting`]'s notes), printed before the tables.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

fn mean(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

fn rates(recs: &[&EvalRecord], replays: usize) -> Rates {
    let n = recs.len().max(1) as f64;
    // A planner executes only its found plans; the other methods execute every chain.
    let executed: Vec<&EvalRecord> = recs
        .iter()
        .copied()
        .filter(|r| r.solution_found.unwrap_or(true))
        .collect();
    let m = executed.len();
    let succ: usize = executed.iter().map(|r| r.successes).sum();
    let feasible = executed.iter().filter(|r| r.feasible()).count();
    Rates {
        chains: recs.len(),
        solution_found: m as f64 / n,
        success_rate: (m > 0).then(|| succ as f64 / (m * replays.max(1)) as f64),
        feasible: (m > 0).then(|| feasible as f64 / m as f64),
        feasible_of_chains: feasible as f64 / n,
    }
}

/// The number of executions per plan in `recs` (the largest seen).
fn replays_of(recs: &[&EvalRecord]) -> usize {
    recs.iter().map(|r| r.replays).max().unwrap_or(0).max(1)
}

/// Builds the tables and the bias figure's points; the records must share one chain length.
pub fn report(records: &[EvalRecord]) -> Result<Report> {
    let mut lengths: Vec<usize> = records.iter().map(|r| r.length).collect();
    lengths.sort_unstable();
    lengths.dedup();
    if lengths.len() > 1 {
        return Err(EvalError::Parameter {
            name: "records",
            value: format!("chain lengths {lengths:?}"),
            accepted: "records of one chain length; report each length separately",
        });
    }
    // Last record wins for a repeated (method, chain) (merged shards may overlap).
    let mut by: BTreeMap<String, BTreeMap<usize, &EvalRecord>> = BTreeMap::new();
    for r in records {
        by.entry(r.method.clone())
            .or_default()
            .insert(r.chain_index, r);
    }
    let length = lengths.first().copied().unwrap_or(4);
    let mut table1 = Vec::new();
    let mut progress = Vec::new();
    let mut stops = Vec::new();
    for (method, chains) in &by {
        let all: Vec<&EvalRecord> = chains.values().copied().collect();
        let app: Vec<&EvalRecord> = all.iter().copied().filter(|r| r.applicable).collect();
        let reps = replays_of(&app);
        let r = rates(&app, reps);
        let planner = app.iter().any(|r| r.solution_found.is_some());
        table1.push(MethodRow {
            method: method.clone(),
            chains: all.len(),
            applicable: app.len(),
            solution_found: planner.then_some(r.solution_found),
            success_rate: r.success_rate,
            feasible: r.feasible,
            feasible_of_chains: r.feasible_of_chains,
            plan_seconds: mean(app.iter().filter_map(|r| r.plan_seconds)),
            mean_cost: mean(
                app.iter()
                    .filter(|r| r.solution_found == Some(true))
                    .filter_map(|r| r.cost.map(|c| c as f64)),
            ),
            chain_seconds: mean(all.iter().filter_map(|r| r.seconds)),
            chains_timed: all.iter().filter(|r| r.seconds.is_some()).count(),
        });
        if let Some(row) = progress_row(method, &app, length) {
            progress.push(row);
        }
        if let Some(row) = task_stops(method, &app, length) {
            stops.push(row);
        }
    }
    let pick = |prefix: &str| -> Option<String> {
        let default = format!("{prefix}:tdc64");
        if by.contains_key(&default) {
            return Some(default);
        }
        by.keys()
            .find(|k| k.starts_with(&format!("{prefix}:tdc")))
            .cloned()
    };
    let (sim_m, task_m) = (pick("belt-sim"), pick("belt-task"));
    // Chains containing a task of the family (`None`: every chain, the paper's "overall").
    let family_rates = |m: &Option<String>, fam: Option<TaskFamily>| -> Option<Rates> {
        let chains = by.get(m.as_ref()?)?;
        let recs: Vec<&EvalRecord> = chains
            .values()
            .copied()
            .filter(|r| {
                fam.is_none_or(|fam| {
                    r.chain
                        .split(',')
                        .filter_map(|n| n.parse::<Task>().ok())
                        .any(|t| t.family() == fam)
                })
            })
            .collect();
        (!recs.is_empty()).then(|| rates(&recs, replays_of(&recs)))
    };
    let table2 = std::iter::once(None)
        .chain(TaskFamily::ALL.iter().map(|&f| Some(f)))
        .map(|fam| {
            let sim = family_rates(&sim_m, fam);
            let task = family_rates(&task_m, fam);
            let of = |r: &Option<Rates>, f: fn(&Rates) -> Option<f64>| r.as_ref().and_then(f);
            FamilyRow {
                family: fam.map_or_else(|| "overall".to_string(), |f| f.to_string()),
                found_ratio: ratio(
                    of(&sim, |r| Some(r.solution_found)),
                    of(&task, |r| Some(r.solution_found)),
                ),
                feasible_ratio: ratio(of(&sim, |r| r.feasible), of(&task, |r| r.feasible)),
                success_ratio: ratio(of(&sim, |r| r.success_rate), of(&task, |r| r.success_rate)),
                sim,
                task,
            }
        })
        .collect();
    let mut bias = Vec::new();
    for (method, chains) in &by {
        // The bias figure compares the paper's selection rules: BELT with none of the options
        // that are not in the paper (`+progress`, `+aim<n>`, `+compose`, `+hold<h>`, ...) and
        // a learned or no distance (not `:oracle<d>`). Record names spell their selector out,
        // so the parse's default cutoff is never used.
        let Ok(Method::Belt {
            model,
            selector,
            progress_first: false,
            goal_draws: 1,
            aim_draws: 1,
            compose: false,
            shortcut: false,
            replans: 0,
            hold: 1,
        }) = Method::parse(method, 64.0)
        else {
            continue;
        };
        let (selector, d_cutoff) = match selector {
            SelectorKind::Tdc { d_cutoff } => ("tdc".to_string(), Some(d_cutoff)),
            SelectorKind::L2 | SelectorKind::Uniform => (selector.name().to_string(), None),
            SelectorKind::Oracle { .. } => continue,
        };
        let model = model.name();
        let recs: Vec<&EvalRecord> = chains.values().copied().collect();
        let solved: Vec<&&EvalRecord> = recs
            .iter()
            .filter(|r| r.solution_found == Some(true))
            .collect();
        bias.push(BiasPoint {
            model: model.to_string(),
            selector,
            d_cutoff,
            chains: recs.len(),
            solve_rate: solved.len() as f64 / recs.len().max(1) as f64,
            mean_cost: mean(solved.iter().filter_map(|r| r.cost.map(|c| c as f64))),
        });
    }
    // The figure's order: per propagator, the TDC cutoffs from small to large, then the other
    // selectors (the method names' order would put tdc128 before tdc16).
    bias.sort_by(|a, b| {
        (&a.model, a.d_cutoff.is_none(), &a.selector)
            .cmp(&(&b.model, b.d_cutoff.is_none(), &b.selector))
            .then(
                a.d_cutoff
                    .unwrap_or(0.0)
                    .total_cmp(&b.d_cutoff.unwrap_or(0.0)),
            )
    });
    Ok(Report {
        length,
        table1,
        table2_methods: (sim_m, task_m),
        table2,
        bias,
        progress,
        stops,
        notes: Vec::new(),
    })
}

/// A task name's place in [`Task::ALL`] (the paper's order); other names after every task.
fn task_order(name: &str) -> usize {
    name.parse::<Task>()
        .ok()
        .and_then(|t| Task::ALL.iter().position(|&a| a == t))
        .unwrap_or(usize::MAX)
}

/// A planner's [`TaskStops`] over its applicable records with a best path (`None` for a
/// method that records none).
fn task_stops(method: &str, recs: &[&EvalRecord], length: usize) -> Option<TaskStops> {
    // (tasks of the chain, tasks its best path completed).
    let chains: Vec<(Vec<&str>, usize)> = recs
        .iter()
        .filter_map(|r| Some((r.chain.split(',').collect(), r.tasks_done?)))
        .collect();
    if chains.is_empty() {
        return None;
    }
    let mut reached = vec![0usize; length];
    let mut passed = vec![0usize; length];
    for (tasks, done) in &chains {
        for p in 0..tasks.len().min(length).min(done + 1) {
            reached[p] += 1;
            passed[p] += usize::from(p < *done);
        }
    }
    let by_position: Vec<Option<f64>> = reached
        .iter()
        .zip(&passed)
        .map(|(&r, &p)| (r > 0).then(|| p as f64 / r as f64))
        .collect();
    let mut per_task: BTreeMap<(usize, &str), TaskStop> = BTreeMap::new();
    for (tasks, done) in &chains {
        for (p, &name) in tasks.iter().enumerate().take(length.min(done + 1)) {
            let e = per_task
                .entry((task_order(name), name))
                .or_insert_with(|| TaskStop {
                    task: name.to_string(),
                    reached: 0,
                    passed: 0,
                    expected: 0.0,
                });
            e.reached += 1;
            e.passed += usize::from(p < *done);
            e.expected += by_position[p].unwrap_or(0.0);
        }
    }
    Some(TaskStops {
        method: method.to_string(),
        by_position,
        tasks: per_task.into_values().collect(),
    })
}

/// A planner's [`ProgressRow`] over its applicable records (`None` for a method that records
/// no best path, e.g. the oracle).
fn progress_row(method: &str, recs: &[&EvalRecord], length: usize) -> Option<ProgressRow> {
    let done: Vec<usize> = recs.iter().filter_map(|r| r.tasks_done).collect();
    if done.is_empty() {
        return None;
    }
    let mut best_path = vec![0; length + 1];
    for &d in &done {
        best_path[d.min(length)] += 1;
    }
    let mut nodes = vec![0usize; length + 1];
    let mut any = false;
    for counts in recs.iter().filter_map(|r| r.nodes_by_tasks_done.as_ref()) {
        any = true;
        add_counts(&mut nodes, counts);
    }
    let total: usize = nodes.iter().sum();
    let pooled = pool_edges(recs, length);
    // Per level below `length`: part / whole, `None` where whole is 0.
    let ratio = |part: fn(&EdgeCounts, usize) -> usize, whole: fn(&EdgeCounts, usize) -> usize| {
        pooled.as_ref().map(|e| {
            (0..length)
                .map(|k| (whole(e, k) > 0).then(|| part(e, k) as f64 / whole(e, k) as f64))
                .collect()
        })
    };
    let shapes: Vec<(usize, &TreeShape)> = recs
        .iter()
        .filter_map(|r| Some((r.search_size?, r.tree_shape.as_ref()?)))
        .collect();
    let edges: usize = shapes.iter().map(|(n, _)| n.saturating_sub(1)).sum();
    let root: usize = shapes.iter().map(|(_, s)| s.root_children).sum();
    Some(ProgressRow {
        root_share: (edges > 0).then(|| root as f64 / edges as f64),
        mean_depth: mean(shapes.iter().map(|(_, s)| s.mean_depth)),
        max_depth: mean(shapes.iter().map(|(_, s)| s.max_depth as f64)),
        method: method.to_string(),
        chains: done.len(),
        mean_tasks_done: done.iter().sum::<usize>() as f64 / done.len() as f64,
        best_path,
        tree_nodes: (any && total > 0)
            .then(|| nodes.iter().map(|&c| c as f64 / total as f64).collect()),
        edge_share: pooled.as_ref().and_then(|e| {
            let n: usize = e.grown.iter().sum();
            (n > 0).then(|| e.grown.iter().map(|&c| c as f64 / n as f64).collect())
        }),
        advance_rate: ratio(|e, k| e.advanced[k], |e, k| e.grown[k]),
        ask_rate: ratio(|e, k| e.asked[k], |e, k| e.grown[k]),
        advance_if_asked: ratio(|e, k| e.asked_advanced[k], |e, k| e.asked[k]),
        advance_if_unasked: ratio(
            |e, k| e.advanced[k] - e.asked_advanced[k],
            |e, k| e.grown[k] - e.asked[k],
        ),
    })
}

/// The records' [`EdgeCounts`] summed entry by entry (`None` where no record carries them).
fn pool_edges(recs: &[&EvalRecord], length: usize) -> Option<EdgeCounts> {
    let mut total: Option<EdgeCounts> = None;
    for e in recs.iter().filter_map(|r| r.edges_by_tasks_done.as_ref()) {
        let t = total.get_or_insert_with(|| EdgeCounts::zeros(length));
        add_counts(&mut t.grown, &e.grown);
        add_counts(&mut t.advanced, &e.advanced);
        add_counts(&mut t.asked, &e.asked);
        add_counts(&mut t.asked_advanced, &e.asked_advanced);
    }
    total
}

/// Adds counts by tasks done into `into`; entries past its end go to its last entry (the
/// chain's length).
fn add_counts(into: &mut [usize], from: &[usize]) {
    let last = into.len() - 1;
    for (k, &c) in from.iter().enumerate() {
        into[k.min(last)] += c;
    }
}

/// Fractions as "12.5% / 3.0% / ..." ("--" for a missing one).
fn shares(xs: impl Iterator<Item = Option<f64>>) -> String {
    xs.map(|x| opt(x, |x| format!("{:.1}%", 100.0 * x)))
        .collect::<Vec<_>>()
        .join(" / ")
}

fn pct(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

fn opt<T>(x: Option<T>, f: impl Fn(T) -> String) -> String {
    x.map_or_else(|| "--".to_string(), f)
}

impl Report {
    /// The tables as Markdown.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        if !self.notes.is_empty() {
            let _ = writeln!(s, "## Notes on the results files\n");
            for n in &self.notes {
                let _ = writeln!(s, "- {n}");
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s, "## Table 1: Chain-{}\n", self.length);
        let _ = writeln!(
            s,
            "| method | chains | applicable | solution found | success rate | feasible | feasible, of chains | plan time (s) | mean cost |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        for r in &self.table1 {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.method,
                r.chains,
                r.applicable,
                opt(r.solution_found, pct),
                opt(r.success_rate, pct),
                opt(r.feasible, pct),
                pct(r.feasible_of_chains),
                opt(r.plan_seconds, |t| format!("{t:.2}")),
                opt(r.mean_cost, |c| format!("{c:.0}")),
            );
        }
        if self.table1.iter().any(|r| r.chains_timed > 0) {
            let _ = writeln!(
                s,
                "\n## Time per chain\n\nWall time of one (method, chain) pair, its plan and every execution included, as `belt eval` ran it (pairs side by side, one per thread); chains per hour are one thread's.\n"
            );
            let _ = writeln!(
                s,
                "| method | chains timed | plan time (s) | plan and executions (s) | chains per hour, one thread |"
            );
            let _ = writeln!(s, "|---|---|---|---|---|");
            for r in self.table1.iter().filter(|r| r.chains_timed > 0) {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} |",
                    r.method,
                    r.chains_timed,
                    opt(r.plan_seconds, |t| format!("{t:.2}")),
                    opt(r.chain_seconds, |t| format!("{t:.2}")),
                    opt(r.chain_seconds.filter(|&t| t > 0.0), |t| format!(
                        "{:.0}",
                        3600.0 / t
                    )),
                );
            }
        }
        let (sm, tm) = &self.table2_methods;
        let _ = writeln!(
            s,
            "\n## Table 2: by task family (chains containing the family)\n\nsimulator: {}, task model: {}\n",
            sm.as_deref().unwrap_or("--"),
            tm.as_deref().unwrap_or("--")
        );
        // The paper's columns (solution found and feasible, each with its task/sim ratio),
        // then the success rates it leaves out.
        let _ = writeln!(
            s,
            "| chain contains | chains (sim / task) | sim found | task found | found ratio | sim feasible | task feasible | feasible ratio | sim success | task success | success ratio |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
        for r in &self.table2 {
            let n = |x: &Option<Rates>| x.as_ref().map_or(0, |x| x.chains);
            let rate =
                |x: &Option<Rates>, f: fn(&Rates) -> Option<f64>| opt(x.as_ref().and_then(f), pct);
            let found = |r: &Rates| Some(r.solution_found);
            let feasible = |r: &Rates| r.feasible;
            let success = |r: &Rates| r.success_rate;
            let x = |v: Option<f64>| opt(v, |x| format!("{x:.2}"));
            let _ = writeln!(
                s,
                "| {} | {} / {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.family,
                n(&r.sim),
                n(&r.task),
                rate(&r.sim, found),
                rate(&r.task, found),
                x(r.found_ratio),
                rate(&r.sim, feasible),
                rate(&r.task, feasible),
                x(r.feasible_ratio),
                rate(&r.sim, success),
                rate(&r.task, success),
                x(r.success_ratio),
            );
        }
        if !self.progress.is_empty() {
            let ks: Vec<String> = (0..=self.length).map(|k| k.to_string()).collect();
            let _ = writeln!(
                s,
                "\n## How far the planners get\n\nBest path: chains whose best path completes 0 / 1 / ... / {len} of the chain's tasks. Tree: the share of all tree nodes whose path has done that many; root: the share of edges grown from the root; depth: edges from the root, the tree's mean and deepest (BELT).\n",
                len = self.length
            );
            let _ = writeln!(
                s,
                "| method | chains | best path, tasks done {k} | mean tasks done | tree nodes, tasks done {k} | root | depth, mean / max |",
                k = ks.join(" / ")
            );
            let _ = writeln!(s, "|---|---|---|---|---|---|---|");
            for r in &self.progress {
                let counts: Vec<String> = r.best_path.iter().map(|c| c.to_string()).collect();
                let tree = opt(r.tree_nodes.as_ref(), |t| {
                    shares(t.iter().copied().map(Some))
                });
                let depth = match (r.mean_depth, r.max_depth) {
                    (Some(a), Some(b)) => format!("{a:.1} / {b:.1}"),
                    _ => "--".into(),
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {:.2} | {} | {} | {} |",
                    r.method,
                    r.chains,
                    counts.join(" / "),
                    r.mean_tasks_done,
                    tree,
                    opt(r.root_share, |x| format!("{:.1}%", 100.0 * x)),
                    depth,
                );
            }
            let grown: Vec<&ProgressRow> = self
                .progress
                .iter()
                .filter(|r| r.edge_share.is_some())
                .collect();
            if !grown.is_empty() {
                let _ = writeln!(
                    s,
                    "\nWhere the trees grow: the share of all edges grown from nodes whose path had done 0 / 1 / ... / {len} tasks; of those edges, the share that did the chain's next task, the share whose goal asked for it (fed to the chain detector after the edge's start, the goal completes it), and the share that did it when asked and when not (BELT).\n",
                    len = self.length
                );
                let _ = writeln!(
                    s,
                    "| method | edges from nodes with tasks done {k} | next task done {k1} | goal asks for it {k1} | done when asked {k1} | done when not asked {k1} |",
                    k = ks.join(" / "),
                    k1 = ks[..self.length].join(" / ")
                );
                let _ = writeln!(s, "|---|---|---|---|---|---|");
                let rates =
                    |t: &Option<Vec<Option<f64>>>| opt(t.as_ref(), |t| shares(t.iter().copied()));
                for r in grown {
                    let share = opt(r.edge_share.as_ref(), |t| {
                        shares(t.iter().copied().map(Some))
                    });
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {} | {} |",
                        r.method,
                        share,
                        rates(&r.advance_rate),
                        rates(&r.ask_rate),
                        rates(&r.advance_if_asked),
                        rates(&r.advance_if_unasked),
                    );
                }
            }
        }
        if !self.stops.is_empty() {
            let _ = writeln!(
                s,
                "\n## Where the chains stop\n\nPer task, of the chains whose best path reached it (every task before it done): the share that completed it, of how many, and that share over the planner's share at the same positions (below 1: the task stops the planner's chains more often than its other tasks at that depth). First row: the share completed at each position 1 / ... / {len}.\n",
                len = self.length
            );
            let heads: Vec<&str> = self.stops.iter().map(|t| t.method.as_str()).collect();
            let _ = writeln!(s, "| task | {} |", heads.join(" | "));
            let _ = writeln!(s, "|---|{}", "---|".repeat(heads.len()));
            let positions: Vec<String> = self
                .stops
                .iter()
                .map(|t| shares(t.by_position.iter().copied()))
                .collect();
            let _ = writeln!(s, "| by position | {} |", positions.join(" | "));
            let mut names: Vec<&str> = Vec::new();
            for t in self.stops.iter().flat_map(|t| &t.tasks) {
                if !names.contains(&t.task.as_str()) {
                    names.push(&t.task);
                }
            }
            // The paper's task order across methods that reached different tasks.
            names.sort_by_key(|n| task_order(n));
            for name in names {
                let cells: Vec<String> = self
                    .stops
                    .iter()
                    .map(|t| match t.tasks.iter().find(|e| e.task == name) {
                        Some(e) => format!(
                            "{} of {}, {}",
                            pct(e.passed as f64 / e.reached as f64),
                            e.reached,
                            if e.expected > 0.0 {
                                format!("{:.2}x", e.passed as f64 / e.expected)
                            } else {
                                "--".into()
                            }
                        ),
                        _ => "--".into(),
                    })
                    .collect();
                let _ = writeln!(s, "| {} | {} |", name, cells.join(" | "));
            }
        }
        let _ = writeln!(s, "\n## Bias of the search\n");
        let _ = writeln!(
            s,
            "| model | selector | d_cutoff | chains | solved | mean cost |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for b in &self.bias {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} |",
                b.model,
                b.selector,
                opt(b.d_cutoff, |d| format!("{d}")),
                b.chains,
                pct(b.solve_rate),
                opt(b.mean_cost, |c| format!("{c:.0}")),
            );
        }
        s
    }
}

/// Writes the bias figure, solve rate (left) and mean cost of solved chains (right) against
/// the TDC cutoff (log scale), one line per propagator, L2 and uniform as flat lines, with
/// plotters: PNG when `path` ends in `.png`, SVG otherwise.
pub fn bias_figure(rep: &Report, path: &Path) -> Result<()> {
    let size = (960u32, 360u32);
    let png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    let drawn = if png {
        let mut rgb = vec![255u8; size.0 as usize * size.1 as usize * 3];
        let drawn = draw_bias(
            rep,
            BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area(),
        );
        drawn.and_then(|()| {
            let mut pixmap = tiny_skia::Pixmap::new(size.0, size.1)
                .ok_or_else(|| "an empty picture".to_string())?;
            for (px, c) in pixmap
                .data_mut()
                .chunks_exact_mut(4)
                .zip(rgb.chunks_exact(3))
            {
                px[..3].copy_from_slice(c);
                px[3] = 255;
            }
            pixmap.save_png(path).map_err(|e| e.to_string())
        })
    } else {
        draw_bias(rep, SVGBackend::new(path, size).into_drawing_area())
    };
    drawn.map_err(|e| EvalError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })
}

/// The text's font: DejaVu Sans, embedded (plotters' ab_glyph text has no system fonts).
fn register_figure_font() -> std::result::Result<(), String> {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *FONT.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    ok.then_some(())
        .ok_or_else(|| "the embedded DejaVu Sans font did not load".to_string())
}

fn draw_bias<DB: DrawingBackend>(
    rep: &Report,
    root: DrawingArea<DB, plotters::coord::Shift>,
) -> std::result::Result<(), String> {
    register_figure_font()?;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let cutoffs: Vec<f64> = rep.bias.iter().filter_map(|b| b.d_cutoff).collect();
    let lo = cutoffs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = cutoffs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo.log2(), hi.log2())
    } else {
        (2.0, 7.0)
    };
    let max_cost = rep
        .bias
        .iter()
        .filter_map(|b| b.mean_cost)
        .fold(0.0f64, f64::max);
    // No solved chain, no cost: an empty axis of a round height rather than 0..1 steps.
    let cost_top = if max_cost > 0.0 {
        max_cost * 1.1
    } else {
        100.0
    };
    let colors = [
        ("sim", RGBColor(0x1f, 0x77, 0xb4)),
        ("task", RGBColor(0xd6, 0x27, 0x28)),
        ("action", RGBColor(0x2c, 0xa0, 0x2c)),
    ];
    let panels = root.split_evenly((1, 2));
    for (panel, area) in panels.iter().enumerate() {
        let solve = panel == 0;
        let (title, y_max) = if solve {
            ("solve rate", 1.0)
        } else {
            ("mean cost of solved chains (steps)", cost_top)
        };
        let value = |b: &BiasPoint| {
            if solve {
                Some(b.solve_rate)
            } else {
                b.mean_cost
            }
        };
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(lo - 0.25..hi + 0.25, 0.0..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("d_cutoff (TDC selector)")
            .x_labels((hi - lo).round() as usize + 1)
            .x_label_formatter(&|v| format!("{:.0}", v.exp2()))
            .y_label_formatter(&|v| {
                if solve {
                    format!("{:.0}%", 100.0 * v)
                } else {
                    format!("{v:.0}")
                }
            })
            .draw()
            .map_err(err)?;
        let mut labelled = false;
        for (model, color) in colors {
            let mut pts: Vec<(f64, f64)> = rep
                .bias
                .iter()
                .filter(|b| b.model == model && b.selector == "tdc")
                .filter_map(|b| Some((b.d_cutoff?.log2(), value(b)?)))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            if !pts.is_empty() {
                let style = color.stroke_width(2);
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), style))
                    .map_err(err)?
                    .label(format!("{model} tdc"))
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                    .map_err(err)?;
                labelled = true;
            }
            for (sel, dash) in [("l2", 8), ("uniform", 3)] {
                let Some(v) = rep
                    .bias
                    .iter()
                    .find(|b| b.model == model && b.selector == sel)
                    .and_then(value)
                else {
                    continue;
                };
                let style = color.stroke_width(1);
                let flat = [(lo - 0.25, v), (hi + 0.25, v)];
                chart
                    .draw_series(DashedLineSeries::new(flat, dash, 4, style))
                    .map_err(err)?
                    .label(format!("{model} {sel}"))
                    .legend(move |(x, y)| {
                        plotters::element::DashedPathElement::new(
                            [(x, y), (x + 20, y)],
                            dash,
                            4,
                            style,
                        )
                    });
                labelled = true;
            }
        }
        if labelled {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(method: &str, chain: usize, found: Option<bool>, successes: usize) -> EvalRecord {
        let executed = found.unwrap_or(true);
        EvalRecord {
            method: method.into(),
            length: 2,
            chain_index: chain,
            chain: "open_drawer,push_red".into(),
            start: String::new(),
            applicable: true,
            solution_found: found,
            tasks_done: None,
            replays: if executed { 9 } else { 0 },
            successes,
            plan_seconds: found.map(|_| 0.1),
            seconds: None,
            cost: None,
            search_size: None,
            policy: None,
            settings: None,
            replans: None,
            nodes_by_tasks_done: None,
            edges_by_tasks_done: None,
            tree_shape: None,
        }
    }

    #[test]
    fn planner_rates_are_over_found_plans_and_oracle_rates_over_chains() {
        // A planner: 4 chains, 2 plans found, one of them executed 3 times out of 9.
        let mut recs = vec![
            rec("belt-task", 0, Some(true), 3),
            rec("belt-task", 1, Some(true), 0),
            rec("belt-task", 2, Some(false), 0),
            rec("belt-task", 3, Some(false), 0),
        ];
        // An execution-only method: 4 chains, 2 feasible, 1 + 9 accepted executions.
        recs.extend([
            rec("chain-lmp", 0, None, 1),
            rec("chain-lmp", 1, None, 9),
            rec("chain-lmp", 2, None, 0),
            rec("chain-lmp", 3, None, 0),
        ]);
        // A planner that finds nothing has no success rate.
        recs.push(rec("cem-task", 0, Some(false), 0));
        let rep = report(&recs).unwrap();
        let row = |m: &str| rep.table1.iter().find(|r| r.method == m).unwrap().clone();
        let belt = row("belt-task");
        assert_eq!(belt.solution_found, Some(0.5));
        assert_eq!(belt.success_rate, Some(3.0 / 18.0));
        assert_eq!(belt.feasible, Some(0.5));
        assert_eq!(belt.feasible_of_chains, 0.25);
        let oracle = row("chain-lmp");
        assert_eq!(oracle.solution_found, None);
        assert_eq!(oracle.success_rate, Some(10.0 / 36.0));
        assert_eq!(oracle.feasible, Some(0.5));
        assert_eq!(oracle.feasible_of_chains, 0.5);
        let cem = row("cem-task");
        assert_eq!((cem.success_rate, cem.feasible), (None, None));
        assert_eq!(cem.feasible_of_chains, 0.0);
        assert!(
            rep.markdown()
                .contains("| cem-task | 1 | 1 | 0% | -- | -- | 0% |")
        );
    }

    #[test]
    fn table2_gives_the_papers_ratios_by_family_and_overall() {
        let on =
            |method: &str, chain: usize, tasks: &str, found: bool, successes: usize| EvalRecord {
                chain: tasks.into(),
                ..rec(method, chain, Some(found), successes)
            };
        // Chain 0 has a drawer task and a button, chain 1 a block and a button, chain 2 the
        // door and a button.
        let (a, b, c) = (
            "open_drawer,push_red",
            "rotate_left,push_blue",
            "open_sliding,push_green",
        );
        let recs = vec![
            on("belt-sim:tdc64", 0, a, true, 2),
            on("belt-sim:tdc64", 1, b, true, 0),
            on("belt-sim:tdc64", 2, c, true, 0),
            on("belt-task:tdc64", 0, a, true, 9),
            on("belt-task:tdc64", 1, b, false, 0),
            on("belt-task:tdc64", 2, c, true, 9),
        ];
        let rep = report(&recs).unwrap();
        let row = |f: &str| rep.table2.iter().find(|r| r.family == f).unwrap().clone();
        let near = |x: Option<f64>, want: f64| x.is_some_and(|x| (x - want).abs() < 1e-12);
        // Overall: sim found 3/3 with 1 of 3 feasible; task found 2/3, feasible 2 of 2.
        let all = row("overall");
        assert_eq!(rep.table2[0].family, "overall");
        assert!(near(all.found_ratio, 2.0 / 3.0), "{all:?}");
        assert!(near(all.feasible_ratio, 3.0), "{all:?}");
        assert!(near(all.success_ratio, 1.0 / (2.0 / 27.0)), "{all:?}");
        // The door's chain: both found, the simulator's plan never feasible, the task
        // model's always: no feasible ratio ("--"), as the paper's rotate-left row.
        let slider = row("slider");
        assert_eq!(slider.found_ratio, Some(1.0));
        assert_eq!(slider.task.as_ref().unwrap().feasible, Some(1.0));
        assert_eq!(slider.feasible_ratio, None);
        // The drawer family holds chain 0 only: both found, both feasible.
        let drawer = rep
            .table2
            .iter()
            .find(|r| r.family.contains("drawer"))
            .unwrap();
        assert_eq!(drawer.sim.as_ref().unwrap().chains, 1);
        assert_eq!(
            (drawer.found_ratio, drawer.feasible_ratio),
            (Some(1.0), Some(1.0))
        );
        // A family whose simulator plans are never feasible has no feasible ratio ("--").
        let rotate = rep
            .table2
            .iter()
            .find(|r| r.family.contains("rotate") && r.task.is_some())
            .unwrap();
        assert_eq!(rotate.found_ratio, Some(0.0));
        assert_eq!(rotate.feasible_ratio, None);
        let md = rep.markdown();
        assert!(
            md.contains("| overall | 3 / 3 | 100% | 67% | 0.67 | 33% | 100% | 3.00 |"),
            "{md}"
        );
    }

    #[test]
    fn time_per_chain_is_the_mean_pair_wall_time_of_the_records_that_carry_it() {
        let timed = |method: &str, chain: usize, seconds: Option<f64>| EvalRecord {
            seconds,
            ..rec(method, chain, Some(false), 0)
        };
        let recs = vec![
            timed("belt-task", 0, Some(2.0)),
            timed("belt-task", 1, Some(4.0)),
            // Written before records carried their wall time: not counted.
            timed("belt-task", 2, None),
            timed("cem-task", 0, None),
        ];
        let rep = report(&recs).unwrap();
        let belt = &rep.table1[0];
        assert_eq!((belt.chains_timed, belt.chain_seconds), (2, Some(3.0)));
        let cem = &rep.table1[1];
        assert_eq!((cem.chains_timed, cem.chain_seconds), (0, None));
        let md = rep.markdown();
        assert!(
            md.contains("| belt-task | 2 | 0.10 | 3.00 | 1200 |"),
            "{md}"
        );
        assert!(!md.contains("| cem-task | 0 |"), "{md}");
        // Records without any wall time give no such table.
        let old = report(&[timed("belt-task", 0, None)]).unwrap().markdown();
        assert!(!old.contains("## Time per chain"), "{old}");
    }

    #[test]
    fn task_stops_count_reached_and_passed_tasks_against_their_positions() {
        let with = |method: &str, chain: usize, tasks: &str, done: usize| EvalRecord {
            chain: tasks.into(),
            tasks_done: Some(done),
            ..rec(method, chain, Some(done >= 2), 0)
        };
        // close_drawer is seen first and sorts first by name; grasp_lift comes first in
        // Task::ALL, the order the table keeps.
        let recs = vec![
            with("belt-task", 0, "close_drawer,grasp_lift", 2),
            with("belt-task", 1, "close_drawer,grasp_lift", 1),
            with("belt-task", 2, "grasp_lift,close_drawer", 0),
            with("belt-task", 3, "grasp_lift,close_drawer", 1),
            // A name that is no task sorts last; a best path longer than the records' length
            // counts as the whole chain done.
            with("belt-task:uniform", 0, "my_task,close_drawer", 1),
            with("belt-task:uniform", 1, "close_drawer,grasp_lift", 3),
            // No best path: no column for this method.
            rec("chain-lmp", 0, None, 1),
        ];
        let rep = report(&recs).unwrap();
        let methods: Vec<&str> = rep.stops.iter().map(|t| t.method.as_str()).collect();
        assert_eq!(methods, ["belt-task", "belt-task:uniform"]);
        let stops = &rep.stops[0];
        // Position 0: 3 of 4 chains passed; position 1: 1 of the 3 that reached it.
        assert_eq!(stops.by_position, vec![Some(0.75), Some(1.0 / 3.0)]);
        let names: Vec<&str> = stops.tasks.iter().map(|t| t.task.as_str()).collect();
        assert_eq!(names, ["grasp_lift", "close_drawer"]);
        let lift = &stops.tasks[0];
        assert_eq!((lift.reached, lift.passed), (4, 2));
        assert!((lift.expected - (2.0 / 3.0 + 1.5)).abs() < 1e-12);
        let close = &stops.tasks[1];
        assert_eq!((close.reached, close.passed), (3, 2));
        assert!((close.expected - (0.75 + 0.75 + 1.0 / 3.0)).abs() < 1e-12);
        let uniform = &rep.stops[1];
        assert_eq!(uniform.by_position, vec![Some(1.0), Some(0.5)]);
        let names: Vec<&str> = uniform.tasks.iter().map(|t| t.task.as_str()).collect();
        assert_eq!(names, ["grasp_lift", "close_drawer", "my_task"]);
        let md = rep.markdown();
        let rows = [
            "| task | belt-task | belt-task:uniform |",
            "| by position | 75.0% / 33.3% | 100.0% / 50.0% |",
            "| grasp_lift | 50% of 4, 0.92x | 100% of 1, 2.00x |",
            "| close_drawer | 67% of 3, 1.09x | 50% of 2, 0.67x |",
            "| my_task | -- | 100% of 1, 1.00x |",
        ];
        let at: Vec<usize> = rows
            .iter()
            .map(|r| md.find(r).unwrap_or_else(|| panic!("{r} not in\n{md}")))
            .collect();
        assert!(
            at.windows(2).all(|w| w[0] < w[1]),
            "rows out of order:\n{md}"
        );
    }

    #[test]
    fn progress_rows_count_best_paths_and_pool_tree_nodes() {
        let with = |chain: usize, done: usize, nodes: Option<Vec<usize>>| EvalRecord {
            tasks_done: Some(done),
            search_size: nodes.as_ref().map(|n| n.iter().sum()),
            tree_shape: nodes.as_ref().map(|_| TreeShape {
                root_children: chain + 1,
                mean_depth: chain as f64,
                max_depth: 2 * chain,
            }),
            nodes_by_tasks_done: nodes,
            ..rec("belt-task:tdc64", chain, Some(done == 2), 0)
        };
        let mut recs = vec![
            with(0, 0, Some(vec![10, 0, 0])),
            with(1, 1, Some(vec![6, 4, 0])),
            with(2, 1, Some(vec![2, 6, 2])),
            with(3, 2, None),
        ];
        // Edges (9 per tree) by their start's tasks done, those that advanced, those whose
        // goal asked for the next task, and those asked that advanced.
        for (r, grown, advanced, asked, asked_advanced) in [
            (0, [9, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0]),
            (1, [7, 2, 0], [3, 0, 0], [3, 1, 0], [2, 0, 0]),
            (2, [3, 5, 1], [2, 2, 0], [1, 4, 0], [1, 2, 0]),
        ] {
            recs[r].edges_by_tasks_done = Some(EdgeCounts {
                grown: grown.to_vec(),
                advanced: advanced.to_vec(),
                asked: asked.to_vec(),
                asked_advanced: asked_advanced.to_vec(),
            });
        }
        // CEM records a best path but no tree; the oracle records neither.
        recs.push(EvalRecord {
            tasks_done: Some(1),
            ..rec("cem-task", 0, Some(false), 0)
        });
        recs.push(rec("chain-lmp", 0, None, 3));
        let rep = report(&recs).unwrap();
        assert_eq!(rep.progress.len(), 2);
        let belt = &rep.progress[0];
        assert_eq!(belt.method, "belt-task:tdc64");
        assert_eq!((belt.chains, belt.best_path.clone()), (4, vec![1, 2, 1]));
        assert_eq!(belt.mean_tasks_done, 1.0);
        // 30 nodes over the three records that carry counts: 18 / 10 / 2.
        let tree = belt.tree_nodes.clone().unwrap();
        assert_eq!(tree, vec![18.0 / 30.0, 10.0 / 30.0, 2.0 / 30.0]);
        let cem = &rep.progress[1];
        assert_eq!(
            (cem.method.as_str(), cem.tree_nodes.clone()),
            ("cem-task", None)
        );
        let md = rep.markdown();
        // Root children 1 + 2 + 3 of 9 + 9 + 9 edges; depths 0, 1, 2 (max 0, 2, 4).
        assert_eq!(belt.root_share, Some(6.0 / 27.0));
        assert_eq!((belt.mean_depth, belt.max_depth), (Some(1.0), Some(2.0)));
        assert!(md.contains(
            "| belt-task:tdc64 | 4 | 1 / 2 / 1 | 1.00 | 60.0% / 33.3% / 6.7% | 22.2% | 1.0 / 2.0 |"
        ));
        assert!(md.contains("| cem-task | 1 | 0 / 1 / 0 | 1.00 | -- | -- | -- |"));
        // Pooled edges 19 / 7 / 1 of 27; advancing 5 of 19 and 2 of 7 (none from the end).
        assert_eq!(
            belt.edge_share,
            Some(vec![19.0 / 27.0, 7.0 / 27.0, 1.0 / 27.0])
        );
        assert_eq!(
            belt.advance_rate,
            Some(vec![Some(5.0 / 19.0), Some(2.0 / 7.0)])
        );
        // Asked 5 of 19 and 5 of 7; done when asked 3 of 5 and 2 of 5; when not, 2 of 14
        // and 0 of 2.
        assert_eq!(belt.ask_rate, Some(vec![Some(5.0 / 19.0), Some(5.0 / 7.0)]));
        assert_eq!(belt.advance_if_asked, Some(vec![Some(0.6), Some(0.4)]));
        assert_eq!(
            belt.advance_if_unasked,
            Some(vec![Some(2.0 / 14.0), Some(0.0)])
        );
        assert!(md.contains(
            "| belt-task:tdc64 | 70.4% / 25.9% / 3.7% | 26.3% / 28.6% | 26.3% / 71.4% | 60.0% / 40.0% | 14.3% / 0.0% |"
        ));
        assert_eq!(
            (cem.edge_share.clone(), cem.advance_rate.clone()),
            (None, None)
        );
        assert!(!md.contains("| cem-task | --"));
        // A report written before the field existed still reads.
        let mut json: serde_json::Value = serde_json::to_value(&rep).unwrap();
        json.as_object_mut().unwrap().remove("progress");
        let old: Report = serde_json::from_value(json).unwrap();
        assert!(old.progress.is_empty());
    }

    #[test]
    fn the_bias_figure_is_a_png_and_an_svg_with_its_text() {
        let mut recs = Vec::new();
        for (k, m) in [
            "belt-task:tdc4",
            "belt-task:tdc64",
            "belt-task:l2",
            "belt-task:uniform",
        ]
        .iter()
        .enumerate()
        {
            recs.push(rec(m, 0, Some(k % 2 == 0), 1));
            recs.push(rec(m, 1, Some(true), 0));
        }
        let rep = report(&recs).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("bias.png");
        bias_figure(&rep, &png).unwrap();
        let picture = tiny_skia::Pixmap::load_png(&png).unwrap();
        assert_eq!((picture.width(), picture.height()), (960, 360));
        // Not blank: the lines, points and text put colours other than white on it.
        let coloured = picture
            .data()
            .chunks_exact(4)
            .filter(|p| p[..3] != [255, 255, 255])
            .count();
        assert!(coloured > 2_000, "{coloured} coloured pixels");
        // The task model's line and points are there in its colour, not only the grid.
        let task_red = picture
            .data()
            .chunks_exact(4)
            .filter(|p| p[..3] == [0xd6, 0x27, 0x28])
            .count();
        assert!(
            task_red > 100,
            "{task_red} pixels of the task model's colour"
        );
        let svg = dir.path().join("bias.svg");
        bias_figure(&rep, &svg).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg"), "{}", &text[..40.min(text.len())]);
        for label in [
            "solve rate",
            "task tdc",
            "task l2",
            "task uniform",
            "d_cutoff",
        ] {
            assert!(text.contains(label), "no `{label}` in the SVG");
        }
        // A folder that does not exist is a clear error naming the path.
        let bad = dir.path().join("missing/bias.png");
        let e = bias_figure(&rep, &bad).unwrap_err().to_string();
        assert!(e.contains("missing"), "{e}");
    }

    #[test]
    fn the_bias_figure_keeps_the_papers_selection_rules_only() {
        let recs: Vec<EvalRecord> = [
            "belt-task:tdc16",
            "belt-task:l2",
            "belt-task:uniform",
            "belt-task:tdc128",
            "belt-task:tdc4",
            "belt-task:tdc64+progress",
            "belt-task:tdc64+progress+aim100+compose+hold16",
            "belt-task:tdc64+hold3",
            "chain-lmp",
        ]
        .iter()
        .map(|m| rec(m, 0, Some(true), 1))
        .collect();
        let rep = report(&recs).unwrap();
        let points: Vec<(&str, Option<f64>)> = rep
            .bias
            .iter()
            .map(|b| (b.selector.as_str(), b.d_cutoff))
            .collect();
        // The cutoffs in numeric order, then the other selectors.
        assert_eq!(
            points,
            [
                ("tdc", Some(4.0)),
                ("tdc", Some(16.0)),
                ("tdc", Some(128.0)),
                ("l2", None),
                ("uniform", None)
            ]
        );
        // Every method still has its Table 1 row.
        assert_eq!(rep.table1.len(), 9);
    }
}
