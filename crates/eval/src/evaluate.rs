//! The Chain-4 evaluation (paper Table 1, Table 2 and the bias figure).
//!
//! Every (method, chain) pair gives one [`EvalRecord`], appended to a JSONL file and flushed
//! as soon as it is done, so a killed run loses at most the pairs in flight: [`run_eval`] reads
//! the file first, drops a partly written last line, refuses records made with another policy,
//! chain length or settings ([`run_settings`]), and skips every pair already recorded.
//! `shard = (k, n)` keeps the chains at positions `p` with `p % n == k`, for job arrays;
//! shards write separate files and [`read_records`] merges any number of them.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::OpenOptions;
use std::io::Write;
use std::path::Path;
use std::sync::Mutex;

use belt_core::{PlannerConfig, SelectorKind};
use belt_playground::symbolic;
use belt_playground::task::Task;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::baselines::{CemConfig, CemRefit, GoalRunConfig, cem, chain_lmp, single_goal_lmp};
use crate::planning::{
    ChainProblem, EdgeCounts, ModelKind, Models, PlanSettings, Replanner, TreeShape, execute,
    execute_replanning, plan_chain,
};
use crate::run_lock::RunLock;
use crate::{EvalError, Result};

/// A method of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Method {
    /// BELT with a propagator and a selector.
    Belt {
        /// Propagator.
        model: ModelKind,
        /// Node selector.
        selector: SelectorKind,
        /// [`PlannerConfig::progress_first`] (name suffix `+progress`).
        #[serde(default)]
        progress_first: bool,
        /// [`PlannerConfig::goal_draws`] (name suffix `+draws<n>` when above 1).
        #[serde(default = "one")]
        goal_draws: u32,
        /// [`PlannerConfig::aim_draws`] (name suffix `+aim<n>` when above 1).
        #[serde(default = "one")]
        aim_draws: u32,
        /// [`PlanSettings::compose`] (name suffix `+compose`).
        #[serde(default)]
        compose: bool,
        /// [`PlanSettings::shortcut`] (name suffix `+shortcut`).
        #[serde(default)]
        shortcut: bool,
        /// Replans per execution at most ([`crate::planning::execute_replanning`]; name suffix
        /// `+replan<r>` when above 0; 0 is the paper's single plan).
        #[serde(default)]
        replans: u32,
        /// How the found plan is executed: [`crate::planning::execute_traced`]'s `hold`
        /// (name suffix `+hold<h>` when above 1; 1 is the paper's open-loop execution).
        #[serde(default = "one")]
        hold: u32,
    },
    /// CEM in task space with a propagator.
    Cem {
        /// Propagator.
        model: ModelKind,
        /// Refit to the sequences that complete the most chain tasks
        /// ([`CemRefit::Progress`], name suffix `+progress`) instead of the paper's successful
        /// sequences only.
        #[serde(default)]
        progress: bool,
        /// As BELT's `hold` (name suffix `+hold<h>` when above 1).
        #[serde(default = "one")]
        hold: u32,
    },
    /// LMP given one goal state satisfying the chain.
    Lmp,
    /// The Chain-LMP oracle.
    ChainLmp {
        /// As BELT's `hold` (name suffix `+hold<h>` when above 1).
        #[serde(default = "one")]
        hold: u32,
    },
}

fn one() -> u32 {
    1
}

fn hold_suffix(hold: u32) -> String {
    if hold > 1 {
        format!("+hold{hold}")
    } else {
        String::new()
    }
}

impl Method {
    /// Parses `belt-sim`, `belt-task`, `belt-action` (optionally `:tdc<d>`, `:oracle<d>`
    /// (the task oracle of [`crate::oracle`] in place of the TDC), `:l2`, `:uniform`;
    /// default `:tdc<default_cutoff>`; then optionally `+progress`, the planner's
    /// [`PlannerConfig::progress_first`], `+draws<n>`, its [`PlannerConfig::goal_draws`],
    /// `+aim<n>`, its [`PlannerConfig::aim_draws`], `+replan<r>`, replans per execution,
    /// `+compose`, [`PlanSettings::compose`], `+shortcut`, [`PlanSettings::shortcut`], and
    /// `+hold<h>`, the execution's hold), `cem-sim`, `cem-task` (optionally `+progress`,
    /// [`CemRefit::Progress`], and `+hold<h>`), `lmp`, `chain-lmp`.
    pub fn parse(s: &str, default_cutoff: f64) -> Result<Self> {
        let bad = || EvalError::Parameter {
            name: "method",
            value: s.to_string(),
            accepted: "belt-sim|belt-task|belt-action[:tdc<d>|:oracle<d>|:l2|:uniform][+progress][+draws<n>][+aim<n>][+compose][+shortcut][+replan<r>][+hold<h>], \
                       cem-sim|cem-task[+progress][+hold<h>], lmp, chain-lmp[+hold<h>] (d > 0; n, h, r >= 1)",
        };
        let mut parts = s.split('+');
        let body = parts.next().unwrap_or_default();
        let (mut progress_first, mut draws, mut aim, mut hold) = (false, None, None, None);
        let mut replan = None;
        let (mut compose, mut shortcut) = (false, false);
        let count = |suffix: &str, name: &str| {
            suffix
                .strip_prefix(name)
                .and_then(|n| n.parse::<u32>().ok())
                .filter(|&n| n >= 1)
        };
        for suffix in parts {
            let belt = body.starts_with("belt-");
            let cem = body.starts_with("cem-");
            if !belt && !cem && body != "chain-lmp" {
                return Err(bad());
            }
            if suffix == "progress" && (belt || cem) && !progress_first {
                progress_first = true;
            } else if suffix == "compose" && belt && !compose {
                compose = true;
            } else if suffix == "shortcut" && belt && !shortcut {
                shortcut = true;
            } else if let (Some(n), true, None) = (count(suffix, "draws"), belt, draws) {
                draws = Some(n);
            } else if let (Some(n), true, None) = (count(suffix, "aim"), belt, aim) {
                aim = Some(n);
            } else if let (Some(n), true, None) = (count(suffix, "replan"), belt, replan) {
                replan = Some(n);
            } else if let (Some(h), None) = (count(suffix, "hold"), hold) {
                hold = Some(h);
            } else {
                return Err(bad());
            }
        }
        let goal_draws = draws.unwrap_or(1);
        let aim_draws = aim.unwrap_or(1);
        let hold = hold.unwrap_or(1);
        let (head, sel) = match body.split_once(':') {
            Some((h, sel)) => (h, Some(sel)),
            None => (body, None),
        };
        let selector = match sel {
            None => SelectorKind::Tdc {
                d_cutoff: default_cutoff,
            },
            Some("l2") => SelectorKind::L2,
            Some("uniform") => SelectorKind::Uniform,
            Some(t) => {
                let cutoff = |prefix: &str| {
                    t.strip_prefix(prefix)
                        .and_then(|d| d.parse::<f64>().ok())
                        .filter(|d| d.is_finite() && *d > 0.0)
                };
                if let Some(d_cutoff) = cutoff("tdc") {
                    SelectorKind::Tdc { d_cutoff }
                } else if let Some(d_cutoff) = cutoff("oracle") {
                    SelectorKind::Oracle { d_cutoff }
                } else {
                    return Err(bad());
                }
            }
        };
        match head {
            "lmp" if sel.is_none() => Ok(Self::Lmp),
            "chain-lmp" if sel.is_none() => Ok(Self::ChainLmp { hold }),
            _ => {
                if let Some(m) = head.strip_prefix("belt-") {
                    Ok(Self::Belt {
                        model: ModelKind::parse(m).map_err(|_| bad())?,
                        selector,
                        progress_first,
                        goal_draws,
                        aim_draws,
                        compose,
                        shortcut,
                        replans: replan.unwrap_or(0),
                        hold,
                    })
                } else if let (Some(m), None) = (head.strip_prefix("cem-"), sel) {
                    Ok(Self::Cem {
                        model: ModelKind::parse(m).map_err(|_| bad())?,
                        progress: progress_first,
                        hold,
                    })
                } else {
                    Err(bad())
                }
            }
        }
    }

    /// The canonical name (what [`Method::parse`] reads, selector spelled out for BELT).
    pub fn name(&self) -> String {
        match self {
            Self::Belt {
                model,
                selector,
                progress_first,
                goal_draws,
                aim_draws,
                compose,
                shortcut,
                replans,
                hold,
            } => {
                let sel = match selector {
                    SelectorKind::Tdc { d_cutoff } => format!("tdc{d_cutoff}"),
                    SelectorKind::Oracle { d_cutoff } => format!("oracle{d_cutoff}"),
                    SelectorKind::L2 => "l2".into(),
                    SelectorKind::Uniform => "uniform".into(),
                };
                let progress = if *progress_first { "+progress" } else { "" };
                let draws = if *goal_draws > 1 {
                    format!("+draws{goal_draws}")
                } else {
                    String::new()
                };
                let aim = if *aim_draws > 1 {
                    format!("+aim{aim_draws}")
                } else {
                    String::new()
                };
                let compose = if *compose { "+compose" } else { "" };
                let shortcut = if *shortcut { "+shortcut" } else { "" };
                let replan = if *replans > 0 {
                    format!("+replan{replans}")
                } else {
                    String::new()
                };
                format!(
                    "belt-{}:{sel}{progress}{draws}{aim}{compose}{shortcut}{replan}{}",
                    model.name(),
                    hold_suffix(*hold)
                )
            }
            Self::Cem {
                model,
                progress,
                hold,
            } => format!(
                "cem-{}{}{}",
                model.name(),
                if *progress { "+progress" } else { "" },
                hold_suffix(*hold)
            ),
            Self::Lmp => "lmp".into(),
            Self::ChainLmp { hold } => format!("chain-lmp{}", hold_suffix(*hold)),
        }
    }
}

/// Whether `r` is a CEM record without `+progress` written when plain CEM refit to the
/// sequences that did the most chain tasks (before records named its rule, [`CEM_REFIT`]).
fn refit_to_progress_as_plain_cem(r: &EvalRecord) -> bool {
    let plain = matches!(
        Method::parse(&r.method, 64.0),
        Ok(Method::Cem {
            progress: false,
            ..
        })
    );
    plain
        && r.settings
            .as_ref()
            .is_none_or(|s| s.get(CEM_REFIT).is_none())
}

/// The [`run_settings`] field naming what CEM without `+progress` refits to.
const CEM_REFIT: &str = "cem_refit";

/// The [`run_settings`] field saying that CEM draws the planner's edge durations; records
/// written before it drew 32, 64 and 96 whatever the run's durations were.
const CEM_DURATIONS: &str = "cem_durations";

/// The planner durations of `r`'s run where `r` is a CEM record drawn from 32, 64 and 96
/// and they were others: a record of other edges than CEM now draws in that run.
fn cem_at_other_durations(r: &EvalRecord) -> Option<&serde_json::Value> {
    if !matches!(Method::parse(&r.method, 64.0), Ok(Method::Cem { .. })) {
        return None;
    }
    let s = r
        .settings
        .as_ref()
        .filter(|s| s.get(CEM_DURATIONS).is_none())?;
    let durations = &s["planner"]["durations"];
    (*durations != serde_json::json!(belt_core::PAPER_DURATIONS)).then_some(durations)
}

/// Settings shared by every method of one evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// Planner settings of BELT (samples = the edge budget of CEM too, and durations the
    /// edges CEM draws from).
    pub planner: PlannerConfig,
    /// Executions of each plan.
    pub replays: usize,
    /// Seed; chain `i`'s start and plan use seeds derived from it and `i`.
    pub seed: u64,
    /// CEM refit iterations.
    pub cem_iterations: usize,
    /// The goal-conditioned baselines' control loop.
    pub goal_run: GoalRunConfig,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            planner: PlannerConfig::default(),
            replays: 9,
            seed: 1,
            cem_iterations: 5,
            goal_run: GoalRunConfig::default(),
        }
    }
}

/// One (method, chain) result: one JSONL line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRecord {
    /// Method name ([`Method::name`]).
    pub method: String,
    /// Chain length (records written before the field existed are Chain-4).
    #[serde(default = "chain4")]
    pub length: usize,
    /// Index of the chain in `symbolic::chains(length)` order.
    pub chain_index: usize,
    /// The chain's task names, comma-separated.
    pub chain: String,
    /// The symbolic start.
    pub start: String,
    /// Whether the method applies to the chain (LMP needs a single goal state; the oracle a
    /// scripted execution).
    pub applicable: bool,
    /// For planners: whether the plan was found (the detector accepts the planned path).
    pub solution_found: Option<bool>,
    /// For planners: chain tasks the planned path completes.
    pub tasks_done: Option<usize>,
    /// Executions run.
    pub replays: usize,
    /// Executions the chain detector accepted.
    pub successes: usize,
    /// Planning wall time (s), planners only.
    pub plan_seconds: Option<f64>,
    /// Wall time of the whole pair (s): planning and every execution (absent in records
    /// written before the field existed). Pairs run side by side, one per thread.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// Planned cost (control steps), planners only.
    pub cost: Option<u64>,
    /// Tree nodes (BELT) or edge rollouts (CEM).
    pub search_size: Option<usize>,
    /// Weights hash of the policy that produced the record (absent in records written before
    /// the field existed). A rerun into the same file must use the same policy.
    #[serde(default)]
    pub policy: Option<String>,
    /// The run's settings ([`run_settings`]: seed, replays, planner and baseline settings,
    /// the TDC, task and action models and goal samples used; absent in records written before the field existed).
    /// A rerun into the same file must use the same settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settings: Option<serde_json::Value>,
    /// Mean replans per execution, for a method that replans (`+replan<r>`; written only
    /// there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replans: Option<f64>,
    /// BELT only: the tree's nodes by how many chain tasks their path has done (entry `k`:
    /// nodes with `k` done, `0..=length`), where the search stops making progress (absent in
    /// records written before the field existed and for the other methods).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nodes_by_tasks_done: Option<Vec<usize>>,
    /// BELT only: the tree's edges by how many chain tasks their start node's path had done,
    /// and of those the ones that did the chain's next task and whose goal asked for it
    /// ([`EdgeCounts`]), absent as above.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges_by_tasks_done: Option<EdgeCounts>,
    /// BELT only: the tree's shape (root expansions, depth), absent as above.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tree_shape: Option<TreeShape>,
}

fn chain4() -> usize {
    4
}

impl EvalRecord {
    /// Whether at least one execution succeeded.
    pub fn feasible(&self) -> bool {
        self.successes > 0
    }

    /// Fraction of executions that succeeded (0 when none ran).
    pub fn success_rate(&self) -> f64 {
        if self.replays == 0 {
            0.0
        } else {
            self.successes as f64 / self.replays as f64
        }
    }
}

/// The chains of an evaluation: `count` of Chain-`length` drawn without replacement by `seed`
/// (`None`: all of them, in order), as `(index in chains(length), tasks)`.
pub fn select_chains(length: usize, count: Option<usize>, seed: u64) -> Vec<(usize, Vec<Task>)> {
    let all = symbolic::chains(length);
    let mut idx: Vec<usize> = (0..all.len()).collect();
    if let Some(n) = count {
        idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        idx.truncate(n);
    }
    idx.into_iter().map(|i| (i, all[i].tasks.clone())).collect()
}

/// The seed of one chain's problem, plan and executions in an evaluation run with `seed`.
pub fn chain_seed(seed: u64, chain_index: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(chain_index as u64)
}

/// Runs one method on one chain.
pub fn run_one(
    method: &Method,
    chain_index: usize,
    tasks: &[Task],
    models: &Models,
    cfg: &EvalConfig,
) -> Result<EvalRecord> {
    let t_pair = std::time::Instant::now();
    let seed = chain_seed(cfg.seed, chain_index);
    let problem = ChainProblem::new(tasks.to_vec(), seed)?;
    let mut rec = EvalRecord {
        method: method.name(),
        length: tasks.len(),
        chain_index,
        chain: problem.name(),
        start: problem.start.to_string(),
        applicable: true,
        solution_found: None,
        tasks_done: None,
        replays: 0,
        successes: 0,
        plan_seconds: None,
        seconds: None,
        cost: None,
        search_size: None,
        replans: None,
        nodes_by_tasks_done: None,
        edges_by_tasks_done: None,
        tree_shape: None,
        policy: Some(models.policy.config().weights_hash.clone()),
        settings: Some(run_settings(models, cfg)),
    };
    let policy = &models.policy;
    match *method {
        Method::Belt {
            model,
            selector,
            progress_first,
            goal_draws,
            aim_draws,
            compose,
            shortcut,
            replans,
            hold,
        } => {
            let settings = PlanSettings {
                model,
                selector,
                compose,
                shortcut,
                planner: PlannerConfig {
                    progress_first,
                    goal_draws,
                    aim_draws,
                    ..cfg.planner.clone()
                },
                seed,
            };
            let mut plan = plan_chain(&problem, models, &settings)?;
            rec.solution_found = Some(plan.solved);
            rec.tasks_done = Some(plan.tasks_done);
            rec.plan_seconds = Some(plan.seconds);
            rec.cost = Some(plan.cost);
            rec.search_size = Some(plan.nodes);
            rec.nodes_by_tasks_done = Some(std::mem::take(&mut plan.nodes_by_tasks_done));
            rec.edges_by_tasks_done = Some(std::mem::take(&mut plan.edges_by_tasks_done));
            rec.tree_shape = Some(plan.shape);
            if plan.solved {
                let v = if replans > 0 {
                    let replanner = Replanner {
                        models,
                        settings: &settings,
                        replans: replans as usize,
                    };
                    let x = execute_replanning(
                        &problem,
                        &plan.edges,
                        hold,
                        replanner,
                        cfg.replays,
                        seed,
                    )?;
                    let total: usize = x.iter().map(|e| e.replans).sum();
                    rec.replans = Some(total as f64 / x.len().max(1) as f64);
                    x.into_iter().map(|e| e.success).collect()
                } else {
                    execute(&problem, policy, &plan.edges, hold, cfg.replays, seed)?
                };
                rec.replays = v.len();
                rec.successes = v.iter().filter(|&&b| b).count();
            }
        }
        Method::Cem {
            model,
            progress,
            hold,
        } => {
            let t0 = std::time::Instant::now();
            let mut prop = models.propagator(model)?;
            let ccfg = CemConfig {
                refit: if progress {
                    CemRefit::Progress
                } else {
                    CemRefit::Successful
                },
                // BELT's budget and durations: the same edges to choose from as the planner
                // it is compared with.
                ..CemConfig::with_budget(
                    cfg.planner.samples,
                    tasks.len(),
                    cfg.cem_iterations,
                    cfg.planner.durations.clone(),
                    seed,
                )
            };
            let out = cem(&problem, policy, &models.goals, prop.as_mut(), &ccfg)?;
            rec.plan_seconds = Some(t0.elapsed().as_secs_f64());
            rec.solution_found = Some(out.solved);
            rec.tasks_done = Some(out.tasks_done);
            rec.cost = Some(out.cost);
            rec.search_size = Some(out.edges_rolled);
            if out.solved {
                let v = execute(&problem, policy, &out.edges, hold, cfg.replays, seed)?;
                rec.replays = v.len();
                rec.successes = v.iter().filter(|&&b| b).count();
            }
        }
        Method::Lmp | Method::ChainLmp { .. } => {
            let out = if let Method::ChainLmp { hold } = *method {
                let run = GoalRunConfig {
                    hold: hold as usize,
                    ..cfg.goal_run
                };
                chain_lmp(&problem, policy, &run, cfg.replays, seed)?
            } else {
                single_goal_lmp(&problem, policy, &cfg.goal_run, cfg.replays, seed)?
            };
            rec.applicable = out.applicable;
            rec.replays = out.replays.len();
            rec.successes = out.replays.iter().filter(|&&b| b).count();
        }
    }
    rec.seconds = Some(t_pair.elapsed().as_secs_f64());
    Ok(rec)
}

/// Reads the records of one or more JSONL files (shards merge by concatenation). A partly
/// written last line (the start of a record a killed run left) is ignored; any other
/// malformed line is an error, and so are records of other runs side by side (another
/// policy, or other settings: [`read_records_noting`]).
pub fn read_records(paths: &[impl AsRef<Path>]) -> Result<Vec<EvalRecord>> {
    Ok(read_records_noting(paths)?.0)
}

/// [`read_records`], with notes on what it passed over: a partly written last line, a file a
/// `belt eval` is still writing (its lock is held).
pub fn read_records_noting(paths: &[impl AsRef<Path>]) -> Result<(Vec<EvalRecord>, Vec<String>)> {
    let mut out: Vec<EvalRecord> = Vec::new();
    let mut notes = Vec::new();
    // The records of one method must come from one run; methods of other runs side by side
    // are noted once.
    let mut by_method: BTreeMap<String, RunSeen> = BTreeMap::new();
    let mut all = RunSeen::default();
    let mut across = None;
    for p in paths {
        let p = p.as_ref();
        let (records, last) = read_results(p, "")?;
        if let LastLine::Torn { keep } = last {
            notes.push(format!(
                "{}: a partly written last line was left out (after byte {keep})",
                p.display()
            ));
        }
        if RunLock::held(&lock_path(p)) {
            notes.push(format!(
                "{}: a `belt eval` is still writing it (its lock is held); the report has what \
                 was written so far",
                p.display()
            ));
        }
        let old_cem = records
            .iter()
            .filter(|r| refit_to_progress_as_plain_cem(r))
            .count();
        if old_cem > 0 {
            notes.push(format!(
                "{}: {old_cem} of its CEM records were made when CEM without +progress refit \
                 to the sequences that did the most chain tasks (what +progress does now), not \
                 to the successful ones",
                p.display()
            ));
        }
        for r in &records {
            let differs = by_method.entry(r.method.clone()).or_default().see(r, p);
            if let Some(why) = differs {
                return Err(EvalError::OtherRun {
                    path: p.to_path_buf(),
                    reason: format!(
                        "its {} record on chain {} {why}; report one run's results of a method \
                         at a time",
                        r.method, r.chain_index
                    ),
                });
            }
            if let (Some(why), None) = (all.see(r, p), &across) {
                across = Some(format!(
                    "{}: its {} records {why}: the report's rows compare methods run otherwise",
                    p.display(),
                    r.method
                ));
            }
        }
        out.extend(records);
    }
    notes.extend(across);
    notes.extend(conflicting_repeats(&out));
    Ok((out, notes))
}

/// A note on the (method, chain) pairs that have more than one record with different
/// outcomes (merged shards that overlap give the same ones; records of another run, or
/// a file edited by hand, need not), of which the report takes the last.
fn conflicting_repeats(records: &[EvalRecord]) -> Option<String> {
    type Outcome = (bool, Option<bool>, Option<usize>, usize, usize, Option<u64>);
    let outcome = |r: &EvalRecord| -> Outcome {
        (
            r.applicable,
            r.solution_found,
            r.tasks_done,
            r.replays,
            r.successes,
            r.cost,
        )
    };
    let mut first: BTreeMap<(&str, usize, usize), Outcome> = BTreeMap::new();
    let mut conflicting = BTreeSet::new();
    for r in records {
        let key = (r.method.as_str(), r.length, r.chain_index);
        let o = outcome(r);
        if *first.entry(key).or_insert(o) != o {
            conflicting.insert(key);
        }
    }
    let (method, length, chain) = *conflicting.first()?;
    Some(format!(
        "{} (method, chain) pairs have records with different outcomes (the first: {method} on \
         Chain-{length} chain {chain}); the report takes the last record of each, and the same \
         run gives one outcome per pair: these records may come from different runs",
        conflicting.len()
    ))
}

/// What the records read so far say about the run that made them: the policy and the
/// settings, merged field by field (a model one record did not load, `null`, is taken from
/// another that did), each with the file it was first seen in.
#[derive(Default)]
struct RunSeen {
    policy: Option<(String, std::path::PathBuf)>,
    /// A JSON object, the merged settings.
    settings: serde_json::Value,
    settings_from: Option<std::path::PathBuf>,
}

impl RunSeen {
    /// Adds `r`, read from `path`; says how it differs from what was seen, if it does.
    fn see(&mut self, r: &EvalRecord, path: &Path) -> Option<String> {
        if let Some(have) = &r.policy {
            match &self.policy {
                None => self.policy = Some((have.clone(), path.to_path_buf())),
                Some((first, from)) if first != have => {
                    return Some(format!(
                        "comes from the policy of weights hash {have}, and {}'s from {first}",
                        from.display()
                    ));
                }
                Some(_) => {}
            }
        }
        let have_value = r.settings.as_ref().filter(|s| s.is_object())?;
        if let Some(from) = &self.settings_from {
            if let Some(which) = settings_differ(&self.settings, have_value) {
                return Some(format!(
                    "was made with other settings than {}'s ({which}; \"now\" is this file's)",
                    from.display()
                ));
            }
        } else {
            self.settings_from = Some(path.to_path_buf());
        }
        if !self.settings.is_object() {
            self.settings = serde_json::Value::Object(Default::default());
        }
        let seen = self.settings.as_object_mut()?;
        for (k, v) in have_value.as_object()? {
            if !v.is_null() && seen.get(k).is_none_or(|x| x.is_null()) {
                seen.insert(k.clone(), v.clone());
            }
        }
        None
    }
}

/// The settings a record is made with, beyond its method and chain: a rerun into the same
/// results file must match them, or its records would mix runs (a smoke test's 50 samples
/// with the real run's 2,500, another task model). The policy is checked by its own field.
/// A model a run did not load (`null`: chain-lmp needs no TDC) and a field older records
/// lack are not compared.
pub fn run_settings(models: &Models, cfg: &EvalConfig) -> serde_json::Value {
    let learned = |kind| models.learned.as_ref().and_then(|l| l.weights_hash(kind));
    serde_json::json!({
        "task_model": learned(ModelKind::Task),
        "action_model": learned(ModelKind::Action),
        "goals_hash": models.goals.hash(),
        "seed": cfg.seed,
        "replays": cfg.replays,
        "cem_iterations": cfg.cem_iterations,
        // What a CEM method without `+progress` refits to (records before it was the paper's
        // rule lack the field; see `check_resumable`).
        "cem_refit": CemRefit::Successful,
        // That CEM draws the planner's durations (records before drew 32, 64 and 96).
        "cem_durations": "planner",
        "planner": cfg.planner,
        "goal_run": cfg.goal_run,
        "tdc": models.tdc.as_ref().map(|t| t.config().weights_hash.clone()),
        "goals": {
            "source": models.goals.source,
            "seed": models.goals.seed,
            "count": models.goals.goals.len(),
            "completions": models.goals.completions,
        },
    })
}

/// Whether `line` is the start of a line [`run_eval`] writes (serde writes `method` first),
/// however early it was cut.
fn starts_like_a_record(line: &[u8]) -> bool {
    const START: &[u8] = b"{\"method\":";
    line.starts_with(START) || START.starts_with(line)
}

/// What [`read_for_append`] found at the end of a results file, to mend before appending.
enum LastLine {
    /// The file ends with a newline (or is empty).
    Complete,
    /// A whole record without its newline: the newline is added.
    NoNewline,
    /// The start of a record that a killed run left half written: the file is cut to `keep`
    /// bytes.
    Torn { keep: usize },
}

/// What makes a parsed record one that `belt eval` cannot have written, if anything: a method
/// it does not know, a chain that is not `length` known tasks, more successes than executions,
/// a chain that is not the one its index names in Chain-k. `chains` holds Chain-k by length,
/// enumerated once per length met.
fn record_problem(
    r: &EvalRecord,
    chains: &mut BTreeMap<usize, Vec<symbolic::Chain>>,
) -> Option<String> {
    if let Err(e) = Method::parse(&r.method, 64.0) {
        return Some(e.to_string());
    }
    let tasks: Vec<_> = r.chain.split(',').map(str::parse::<Task>).collect();
    if tasks.iter().any(|t| t.is_err()) || tasks.len() != r.length {
        return Some(format!(
            "chain {:?} is not {} task names",
            r.chain, r.length
        ));
    }
    if r.successes > r.replays {
        return Some(format!(
            "{} successes of {} executions",
            r.successes, r.replays
        ));
    }
    let max = symbolic::MAX_ENUMERATED_LENGTH;
    if r.length == 0 || r.length > max {
        return Some(format!(
            "Chain-{}: no run has chains of that length (1 to {max})",
            r.length
        ));
    }
    let all = chains
        .entry(r.length)
        .or_insert_with(|| symbolic::chains(r.length));
    match all.get(r.chain_index) {
        None => Some(format!(
            "chain index {} is past the {} chains of Chain-{}",
            r.chain_index,
            all.len(),
            r.length
        )),
        Some(c) => {
            let named = Task::join_names(&c.tasks);
            (named != r.chain).then(|| {
                format!(
                    "chain index {} of Chain-{} is {named}, not {}",
                    r.chain_index, r.length, r.chain
                )
            })
        }
    }
}

/// Parses the text of a results file: the records of its complete lines, and what its last
/// line without a newline is. A complete line that is not a record, or a last line that is
/// neither a record nor the start of one, is an error (`line N: why`).
fn parse_results(text: &str) -> std::result::Result<(Vec<EvalRecord>, LastLine), String> {
    let keep = if text.is_empty() || text.ends_with('\n') {
        text.len()
    } else {
        text.rfind('\n').map_or(0, |i| i + 1)
    };
    let mut records = Vec::new();
    let mut chains = BTreeMap::new();
    for (i, line) in text[..keep].lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let r =
            serde_json::from_str::<EvalRecord>(line).map_err(|e| format!("line {}: {e}", i + 1))?;
        if let Some(why) = record_problem(&r, &mut chains) {
            return Err(format!("line {}: {why}", i + 1));
        }
        records.push(r);
    }
    let last = &text[keep..];
    let last = if last.trim().is_empty() {
        LastLine::Complete
    } else if let Ok(r) = serde_json::from_str::<EvalRecord>(last) {
        if let Some(why) = record_problem(&r, &mut chains) {
            return Err(format!("line {}: {why}", text[..keep].lines().count() + 1));
        }
        records.push(r);
        LastLine::NoNewline
    } else if starts_like_a_record(last.as_bytes())
        && serde_json::from_str::<serde_json::Value>(last).is_err()
    {
        LastLine::Torn { keep }
    } else {
        return Err(format!(
            "line {} is neither a record nor the start of one",
            text[..keep].lines().count() + 1
        ));
    };
    Ok((records, last))
}

/// Reads `path`, an existing results file, for appending, changing nothing: its records and
/// what its last line needs.
///
/// Every complete line must be a record, or the file is refused (it is not a results file, or
/// it is damaged). A last line without its newline is either a whole record or the start of
/// one that a killed run left half written; anything else is refused.
fn read_for_append(path: &Path) -> Result<(Vec<EvalRecord>, LastLine)> {
    read_results(path, ", and was left as it is: give another --out")
}

/// Reads and parses the results file `path` ([`parse_results`]); a file that is not one (not
/// UTF-8, or a line that is no record) is an error ending with `advice`.
fn read_results(path: &Path, advice: &str) -> Result<(Vec<EvalRecord>, LastLine)> {
    let bytes = match crate::read_input_bytes(path) {
        // A folder or a device: said once, with the advice.
        Err(EvalError::Format { path, reason }) => {
            let reason = format!("{reason}{advice}");
            return Err(EvalError::Format { path, reason });
        }
        other => other?,
    };
    let not_results = |reason: String| EvalError::Format {
        path: path.to_path_buf(),
        reason: format!(
            "{reason}; it is not a results file of `belt eval` (one JSON record per line){advice}"
        ),
    };
    let text = String::from_utf8(bytes).map_err(|e| not_results(e.to_string()))?;
    parse_results(&text).map_err(not_results)
}

/// Mends the end of `path` as [`read_for_append`] found it; returns the bytes cut.
fn mend_last_line(path: &Path, last: LastLine) -> Result<usize> {
    let io = |source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    };
    match last {
        LastLine::Complete => Ok(0),
        LastLine::NoNewline => {
            let mut f = OpenOptions::new().append(true).open(path).map_err(io)?;
            f.write_all(b"\n").map_err(io)?;
            Ok(0)
        }
        LastLine::Torn { keep } => {
            let len = std::fs::metadata(path).map_err(io)?.len();
            let f = OpenOptions::new().write(true).open(path).map_err(io)?;
            f.set_len(keep as u64).map_err(io)?;
            Ok(len as usize - keep)
        }
    }
}

/// Refuses to resume into records made otherwise than this run would make them; returns how
/// far the records could be checked ([`Unchecked`]).
fn check_resumable(
    path: &Path,
    records: &[EvalRecord],
    models: &Models,
    cfg: &EvalConfig,
    chains: &[(usize, Vec<Task>)],
) -> Result<Unchecked> {
    let refuse = |reason: String| EvalError::OtherRun {
        path: path.to_path_buf(),
        reason: format!("{reason}; resuming would mix runs: give another --out or remove the file"),
    };
    let hash = &models.policy.config().weights_hash;
    if let Some(r) = records.iter().find(|r| r.policy.as_ref() != Some(hash)) {
        return Err(refuse(format!(
            "its results come from another policy (weights hash {}, this run's {hash})",
            r.policy.as_deref().unwrap_or("not recorded")
        )));
    }
    let lengths: BTreeSet<usize> = chains.iter().map(|(_, t)| t.len()).collect();
    if let Some(r) = records.iter().find(|r| !lengths.contains(&r.length)) {
        return Err(refuse(format!(
            "it holds Chain-{} results and this run's chains have length {} (one length per \
             results file)",
            r.length,
            lengths
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    // CEM without `+progress` refit to the sequences with most tasks done until records named
    // its rule; it now refits to successful sequences only, as the paper does.
    if let Some(r) = records.iter().find(|r| refit_to_progress_as_plain_cem(r)) {
        return Err(refuse(format!(
            "its {m} records were written when {m} refit to the sequences that did the most \
             chain tasks (now {m}+progress); {m} now refits to successful sequences only, as \
             the paper does",
            m = r.method
        )));
    }
    if let Some((method, durations)) = records
        .iter()
        .find_map(|r| Some((&r.method, cem_at_other_durations(r)?)))
    {
        return Err(refuse(format!(
            "its {method} records were written when CEM drew its edges from 32, 64 and 96 \
             steps whatever the run's durations ({durations} there); CEM now draws the run's"
        )));
    }
    let want = run_settings(models, cfg);
    let mut unchecked = Unchecked::default();
    for r in records {
        match &r.settings {
            None => unchecked.records += 1,
            Some(have) => {
                if let Some(which) = settings_differ(have, &want) {
                    return Err(refuse(format!(
                        "its results were made with other settings ({which})"
                    )));
                }
                let absent: Vec<String> = want
                    .as_object()
                    .into_iter()
                    .flatten()
                    .filter(|(k, v)| {
                        !v.is_null()
                            && have.get(k.as_str()).is_none()
                            && ![CEM_REFIT, CEM_DURATIONS].contains(&k.as_str())
                    })
                    .map(|(k, _)| k.clone())
                    .collect();
                unchecked.partly += usize::from(!absent.is_empty());
                unchecked.fields.extend(absent);
            }
        }
    }
    Ok(unchecked)
}

/// What [`check_resumable`] could not check: records written before records carried their
/// settings, and records whose settings lack some of this run's fields.
#[derive(Debug, Default)]
struct Unchecked {
    records: usize,
    partly: usize,
    fields: BTreeSet<String>,
}

/// How the settings a record was made with (`have`) differ from this run's (`want`), both
/// from [`run_settings`], or `None` when they agree on every field both carry: a field older
/// records lack, and a model one of the two runs did not load (`null`), are not compared.
fn settings_differ(have: &serde_json::Value, want: &serde_json::Value) -> Option<String> {
    let (Some(h), Some(w)) = (have.as_object(), want.as_object()) else {
        return (have != want).then(|| crate::resume::differing_fields(have, want));
    };
    // The common case, agreement, is decided without copying either side.
    let known = |v: &serde_json::Value| !v.is_null();
    let agree = h
        .iter()
        .all(|(k, v)| !known(v) || w.get(k).is_none_or(|x| !known(x) || x == v));
    if agree {
        return None;
    }
    let mut have = h.clone();
    let mut want = w.clone();
    have.retain(|k, v| !v.is_null() && w.get(k).is_some_and(|x| !x.is_null()));
    want.retain(|k, _| have.contains_key(k));
    let (have, want) = (
        serde_json::Value::Object(have),
        serde_json::Value::Object(want),
    );
    (have != want).then(|| crate::resume::differing_fields(&have, &want))
}

/// `<results>.lock`, held ([`RunLock`]) while [`run_eval`] appends: two runs into one file
/// would both run the missing pairs and write them twice.
fn lock_path(results: &Path) -> std::path::PathBuf {
    let mut name = results.as_os_str().to_owned();
    name.push(".lock");
    std::path::PathBuf::from(name)
}

/// What [`run_eval`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Pairs already in the file and skipped.
    pub skipped: usize,
    /// Pairs run now.
    pub ran: usize,
    /// Bytes of a partly written last line (a killed run's) cut off the file before appending.
    #[serde(default)]
    pub cut_bytes: usize,
    /// Records skipped whose settings could not be checked against this run's: written
    /// before records carried them ([`EvalRecord::settings`]).
    #[serde(default)]
    pub unchecked: usize,
    /// Records skipped whose settings lack some of the fields this run records (written
    /// before records carried them: [`EvalSummary::unrecorded`]); the rest were checked.
    #[serde(default)]
    pub partly_checked: usize,
    /// The fields those records lack (e.g. `task_model`).
    #[serde(default)]
    pub unrecorded: Vec<String>,
    /// Wall time of the pairs run now (s), reading and checking the file aside.
    #[serde(default)]
    pub seconds: f64,
    /// Threads the pairs ran on (one pair per thread at a time).
    #[serde(default)]
    pub threads: usize,
}

impl EvalSummary {
    /// Pairs run per hour of wall time, the run's throughput on its threads (`None` when
    /// nothing ran).
    pub fn pairs_per_hour(&self) -> Option<f64> {
        (self.ran > 0 && self.seconds > 0.0).then(|| self.ran as f64 * 3600.0 / self.seconds)
    }
}

/// Runs every (method, chain) pair of the shard not yet in `out`, in parallel, appending one
/// flushed line per pair; `on_done` is called after each line is written.
pub fn run_eval(
    methods: &[Method],
    chains: &[(usize, Vec<Task>)],
    shard: (usize, usize),
    models: &Models,
    cfg: &EvalConfig,
    out: &Path,
    on_done: &(dyn Fn(&EvalRecord) + Sync),
) -> Result<EvalSummary> {
    let (k, n) = shard;
    if n == 0 || k >= n {
        return Err(EvalError::Parameter {
            name: "shard",
            value: format!("{k}/{n}"),
            accepted: "k/n with 0 <= k < n",
        });
    }
    // Bad settings are named before the results file is made or compared with them.
    cfg.planner.validate()?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    // Held until the run ends: a second run into the same file would append the same pairs.
    let lock = lock_path(out);
    let _lock = RunLock::acquire(&lock, |holder| EvalError::OtherRun {
        path: out.to_path_buf(),
        reason: format!(
            "another `belt eval`{holder} is writing it (it holds the lock on {}); wait for it \
             to finish or give another --out",
            lock.display()
        ),
    })?;
    let (mut cut_bytes, mut unchecked) = (0, Unchecked::default());
    let done: BTreeSet<(String, usize, usize)> = if out.exists() {
        let (records, last) = read_for_append(out)?;
        unchecked = check_resumable(out, &records, models, cfg, chains)?;
        cut_bytes = mend_last_line(out, last)?;
        records
            .into_iter()
            .map(|r| (r.method, r.length, r.chain_index))
            .collect()
    } else {
        BTreeSet::new()
    };
    let mut jobs = Vec::new();
    let mut skipped = 0;
    for m in methods {
        for (pos, (index, tasks)) in chains.iter().enumerate() {
            if pos % n != k {
                continue;
            }
            if done.contains(&(m.name(), tasks.len(), *index)) {
                skipped += 1;
            } else {
                jobs.push((*m, *index, tasks.clone()));
            }
        }
    }
    let file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(out)
        .map_err(|source| EvalError::Io {
            path: out.to_path_buf(),
            source,
        })?;
    let writer = Mutex::new(file);
    let ran = jobs.len();
    let t_run = std::time::Instant::now();
    jobs.par_iter()
        .try_for_each(|(m, index, tasks)| -> Result<()> {
            let rec = run_one(m, *index, tasks, models, cfg)?;
            let mut line = serde_json::to_string(&rec).map_err(|e| EvalError::Format {
                path: out.to_path_buf(),
                reason: e.to_string(),
            })?;
            line.push('\n');
            {
                let mut f = writer.lock().unwrap_or_else(|p| p.into_inner());
                f.write_all(line.as_bytes())
                    .and_then(|()| f.flush())
                    .map_err(|source| EvalError::Io {
                        path: out.to_path_buf(),
                        source,
                    })?;
            }
            on_done(&rec);
            Ok(())
        })?;
    Ok(EvalSummary {
        skipped,
        ran,
        cut_bytes,
        unchecked: unchecked.records,
        partly_checked: unchecked.partly,
        unrecorded: unchecked.fields.into_iter().collect(),
        seconds: t_run.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
    })
}

#[cfg(test)]
mod tests {
    use super::settings_differ;
    use serde_json::json;

    #[test]
    fn settings_compare_the_fields_both_runs_carry() {
        let now = json!({"seed": 1, "tdc": "aa", "task_model": "bb", "goals_hash": "cc"});
        assert_eq!(settings_differ(&now, &now), None);
        // A run that loaded no TDC (chain-lmp alone), and a record written before the task
        // model and goals were recorded, agree with it.
        let no_tdc = json!({"seed": 1, "tdc": null, "task_model": "bb", "goals_hash": "cc"});
        assert_eq!(settings_differ(&no_tdc, &now), None);
        assert_eq!(settings_differ(&now, &no_tdc), None);
        let older = json!({"seed": 1, "tdc": "aa"});
        assert_eq!(settings_differ(&older, &now), None);
        // Another task model, goal bank or seed does not.
        let other = json!({"seed": 1, "tdc": "aa", "task_model": "dd", "goals_hash": "cc"});
        let why = settings_differ(&other, &now).expect("another task model");
        assert!(
            why.contains("task_model: \"dd\" there, \"bb\" now"),
            "{why}"
        );
        let other = json!({"seed": 2, "tdc": "aa", "goals_hash": "ee"});
        let why = settings_differ(&other, &now).expect("another seed and bank");
        assert!(
            why.contains("seed: 2 there, 1 now") && why.contains("goals_hash"),
            "{why}"
        );
    }
}
