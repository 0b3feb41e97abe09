//! BELT on the playground with the committed models: plans are deterministic, executions are
//! judged by the chain detector, and a killed evaluation resumes without losing or redoing
//! work.

use std::path::PathBuf;
use std::sync::Arc;

use belt_core::{PlannerConfig, SelectorKind, SuccessDetector};
use belt_eval::baselines::{CemConfig, CemRefit, cem, scripted_goals};
use belt_eval::evaluate::{
    EvalConfig, EvalRecord, Method, read_records, read_records_noting, run_eval, select_chains,
};
use belt_eval::layout::layout_info;
use belt_eval::planning::{
    ChainProblem, GoalBank, ModelKind, Models, PgState, PgTask, PlanEdge, PlanSettings, Replanner,
    SimPropagator, aims_at_next_task, execute, execute_replanning, execute_traced, plan_chain,
};
use belt_eval::report::report;
use belt_learn::{Policy, Tdc};
use belt_playground::symbolic;
use belt_playground::task::Task;

fn models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

fn models() -> Models {
    let dir = models_dir();
    let layout = layout_info();
    Models {
        policy: Arc::new(Policy::load_for_layout(dir.join("policy"), &layout).expect("policy")),
        tdc: Some(Arc::new(
            Tdc::load_for_layout(dir.join("tdc"), &layout).expect("tdc"),
        )),
        goals: Arc::new(GoalBank::load(&dir.join("goals.json")).expect("goals")),
        learned: None,
    }
}

fn small_planner() -> PlannerConfig {
    PlannerConfig {
        samples: 24,
        ..PlannerConfig::default()
    }
}

#[test]
fn sim_plans_are_deterministic_and_execute_from_the_start() {
    let m = models();
    let problem = ChainProblem::new(vec![Task::OpenDrawer, Task::PushRed], 3).unwrap();
    let settings = PlanSettings {
        model: ModelKind::Sim,
        selector: SelectorKind::Tdc { d_cutoff: 64.0 },
        compose: false,
        shortcut: false,
        planner: small_planner(),
        seed: 5,
    };
    let a = plan_chain(&problem, &m, &settings).unwrap();
    let b = plan_chain(&problem, &m, &settings).unwrap();
    assert_eq!(a.edges, b.edges);
    assert_eq!(a.states, b.states);
    assert_eq!(a.nodes, 25);
    // The path's states start at the problem's start and follow its edges.
    assert_eq!(a.states.len(), a.edges.len() + 1);
    let cost: u64 = a.edges.iter().map(|e| u64::from(e.steps)).sum();
    assert_eq!(cost, a.cost);
    let v1 = execute(&problem, &m.policy, &a.edges, 1, 2, 9).unwrap();
    let v2 = execute(&problem, &m.policy, &a.edges, 1, 2, 9).unwrap();
    assert_eq!(v1, v2);
    assert_eq!(v1.len(), 2);
}

/// The oracle selector plans without a TDC, deterministically, and not as uniform selection
/// does; the TDC selector without a TDC is an error that names what it needs.
#[test]
fn oracle_plans_need_no_tdc_and_are_deterministic() {
    let mut m = models();
    m.tdc = None;
    let problem = ChainProblem::new(vec![Task::OpenDrawer, Task::PushRed], 3).unwrap();
    let settings = |selector| PlanSettings {
        model: ModelKind::Sim,
        selector,
        compose: false,
        shortcut: false,
        planner: small_planner(),
        seed: 5,
    };
    let oracle = settings(SelectorKind::Oracle { d_cutoff: 64.0 });
    let a = plan_chain(&problem, &m, &oracle).unwrap();
    let b = plan_chain(&problem, &m, &oracle).unwrap();
    assert_eq!(a.edges, b.edges);
    assert_eq!(a.states, b.states);
    assert_eq!(a.nodes, 25);
    // The oracle, not a fallback, chose the nodes: the same seed with uniform selection
    // returns another path.
    let uniform = plan_chain(&problem, &m, &settings(SelectorKind::Uniform)).unwrap();
    assert_ne!(a.edges, uniform.edges);
    let e = plan_chain(
        &problem,
        &m,
        &settings(SelectorKind::Tdc { d_cutoff: 64.0 }),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("TDC model"), "{e}");
}

#[test]
fn scripted_goals_complete_the_chain_and_cem_spends_its_budget() {
    let m = models();
    let problem = ChainProblem::new(vec![Task::OpenDrawer, Task::CloseDrawer], 1).unwrap();
    let sg = scripted_goals(&problem, 1, 5)
        .unwrap()
        .expect("the skills do this chain");
    assert_eq!(sg.goals.len(), 2);
    // The drawer is open at the first goal and closed at the second.
    assert!(sg.goals[0][6] > 0.1, "drawer at goal 1: {}", sg.goals[0][6]);
    assert!(
        sg.goals[1][6] < 0.05,
        "drawer at goal 2: {}",
        sg.goals[1][6]
    );
    let mut prop = SimPropagator::new(m.policy.clone()).unwrap();
    let cfg = CemConfig::with_budget(16, 2, 2, belt_core::PAPER_DURATIONS.to_vec(), 3);
    let out = cem(&problem, &m.policy, &m.goals, &mut prop, &cfg).unwrap();
    assert_eq!(out.edges_rolled, 16);
    assert_eq!(out.edges.len(), 2);
    assert!(out.tasks_done <= 2);
}

#[test]
fn cem_in_an_evaluation_draws_the_evaluations_durations() {
    // BELT and CEM are compared with the same edge durations: a run's `--durations` is
    // CEM's choice too, as its records say.
    let m = models();
    let chains = select_chains(2, Some(1), 2);
    let cfg = EvalConfig {
        planner: PlannerConfig {
            samples: 8,
            durations: vec![16],
            ..PlannerConfig::default()
        },
        replays: 1,
        cem_iterations: 2,
        ..EvalConfig::default()
    };
    let (index, tasks) = &chains[0];
    let method = Method::parse("cem-sim", 64.0).unwrap();
    let rec = belt_eval::evaluate::run_one(&method, *index, tasks, &m, &cfg).unwrap();
    assert_eq!(rec.cost, Some(16 * tasks.len() as u64), "{rec:?}");
    // Records from before, which drew 32, 64 and 96 whatever the run's durations, are not
    // resumed into at other durations; at those durations they are CEM's now, and resume.
    let dir = tempfile::tempdir().unwrap();
    for (durations, resumes) in [(vec![16], false), (vec![32, 64, 96], true)] {
        let cfg = EvalConfig {
            planner: PlannerConfig {
                durations,
                ..cfg.planner.clone()
            },
            ..cfg.clone()
        };
        let out = dir.path().join(format!("{resumes}.jsonl"));
        run_eval(&[method], &chains, (0, 1), &m, &cfg, &out, &|_| {}).unwrap();
        let old = without_setting(&std::fs::read_to_string(&out).unwrap(), "cem_durations");
        std::fs::write(&out, &old).unwrap();
        let r = run_eval(&[method], &chains, (0, 1), &m, &cfg, &out, &|_| {});
        match r {
            Ok(s) => {
                assert!(resumes);
                assert_eq!((s.skipped, s.ran, s.partly_checked), (1, 0, 0));
            }
            Err(e) => {
                assert!(!resumes, "{e}");
                let e = e.to_string();
                assert!(
                    e.contains("drew its edges from 32, 64 and 96") && e.contains("[16]"),
                    "{e}"
                );
                assert_eq!(std::fs::read_to_string(&out).unwrap(), old);
            }
        }
    }
}

/// A propagator whose edge ends at its task's goal (`jump`) or where it started, and which
/// records every goal it is given, in order.
struct Recording {
    jump: bool,
    goals: Vec<Vec<f32>>,
}

impl belt_core::Propagator<PgState, PgTask> for Recording {
    fn propagate(
        &mut self,
        from: &PgState,
        task: &PgTask,
        _steps: u32,
        _rng: &mut belt_core::PlanRng,
    ) -> Result<belt_core::Edge<PgState>, belt_core::BoxError> {
        self.goals.push(task.goal.clone());
        let end = if self.jump {
            PgState::from_f32(&task.goal)?
        } else {
            from.clone()
        };
        Ok(belt_core::Edge::end_only(end))
    }
}

#[test]
fn cem_refits_to_successful_sequences_by_default_and_to_progress_on_request() {
    let m = models();
    let problem = ChainProblem::new(vec![Task::OpenDrawer], 1).unwrap();
    let in_bank = |g: &Vec<f32>| m.goals.goals.contains(g);
    let run = |jump: bool, refit: CemRefit| {
        let mut prop = Recording {
            jump,
            goals: Vec::new(),
        };
        let cfg = CemConfig {
            refit,
            ..CemConfig::with_budget(300, 1, 3, belt_core::PAPER_DURATIONS.to_vec(), 7)
        };
        let out = cem(&problem, &m.policy, &m.goals, &mut prop, &cfg).unwrap();
        assert_eq!(prop.goals.len(), 300);
        let (first, later) = prop.goals.split_at(100);
        assert!(first.iter().all(in_bank), "iteration 0 draws from the bank");
        // The share of goals with the drawer open (entry 6 above 0.1), first iteration and
        // later ones.
        let open =
            |gs: &[Vec<f32>]| gs.iter().filter(|g| g[6] > 0.1).count() as f64 / gs.len() as f64;
        let shares = (open(first), open(later));
        (out, later.iter().filter(|g| in_bank(g)).count(), shares)
    };
    // No sequence succeeds: the paper's rule has nothing to refit to and keeps drawing from
    // the bank; the progress rule refits to its elites anyway and draws around them.
    let (out, from_bank, _) = run(false, CemRefit::Successful);
    assert!(!out.solved);
    assert_eq!(from_bank, 200);
    let (_, from_bank, _) = run(false, CemRefit::Progress);
    assert_eq!(from_bank, 0);
    // Edges that reach their goals: goals with the drawer open succeed, and the paper's rule
    // refits to those alone, so later iterations ask for an open drawer far more often.
    let (out, from_bank, (first, later)) = run(true, CemRefit::Successful);
    assert!(out.solved);
    assert_eq!(from_bank, 0);
    assert!(
        later > 0.9 && later > first + 0.3,
        "drawer open: {first} then {later}"
    );
}

#[test]
fn holding_an_edge_runs_it_until_its_task_is_done_or_its_time_is_up() {
    let dir = models_dir();
    let policy =
        Policy::load_for_layout(dir.join("policy-gcbc"), &layout_info()).expect("policy-gcbc");
    let problem = ChainProblem::new(vec![Task::OpenDrawer, Task::CloseDrawer], 1).unwrap();
    let sg = scripted_goals(&problem, 1, 5)
        .unwrap()
        .expect("the skills do this chain");
    let start: Vec<f32> = {
        let mut env = belt_playground::Playground::new().unwrap();
        let root = problem.reset(&mut env).unwrap();
        root.obs.iter().map(|&v| v as f32).collect()
    };
    let edge = |goal: &[f32], steps| PlanEdge {
        task: PgTask {
            goal: goal.to_vec(),
            noise: Vec::new(),
            compose: None,
        },
        steps,
        z: Vec::new(),
        object: None,
    };
    // A transit edge back to the start (it completes no task), then one edge per subtask goal.
    let edges = [
        edge(&start, 8),
        edge(&sg.goals[0], 40),
        edge(&sg.goals[1], 40),
    ];
    let open = execute_traced(&problem, &policy, &edges, 1, 3, 2).unwrap();
    for x in &open {
        assert_eq!(x.edge_ends, [8, 48, 88]);
        assert_eq!(x.states.len(), 89);
    }
    let detector = problem.detector();
    let held = execute_traced(&problem, &policy, &edges, 4, 3, 2).unwrap();
    for x in &held {
        // The transit edge keeps its duration; each subtask's edge ends the step its task is
        // seen done, or after 4 times its duration with the task still undone.
        assert_eq!(x.edge_ends[0], 8);
        let mut from = 8;
        for (k, &end) in x.edge_ends.iter().enumerate().skip(1) {
            let done = detector.tasks_done_whole(&x.states[..=end]);
            let before = detector.tasks_done_whole(&x.states[..end]);
            if detector.tasks_done_whole(&x.states[..=from]) + 1 != k {
                // The previous subtask is undone: this goal does not complete the next task.
                assert_eq!(end - from, 40);
            } else if end - from < 160 {
                assert_eq!((before, done), (k - 1, k), "edge {k} ended at {end} undone");
            } else {
                assert_eq!(end - from, 160);
                assert!(done < k, "edge {k} ran on past its task");
            }
            from = end;
        }
        assert_eq!(x.success, detector.check_whole(&x.states));
    }
    assert!(execute_traced(&problem, &policy, &edges, 0, 1, 2).is_err());
}

#[test]
fn aimed_plans_expand_goals_that_would_complete_the_next_task() {
    let m = models();
    let problem = ChainProblem::new(vec![Task::OpenDrawer, Task::PushRed], 3).unwrap();
    let settings = |aim_draws| PlanSettings {
        model: ModelKind::Sim,
        selector: SelectorKind::Tdc { d_cutoff: 64.0 },
        compose: true,
        shortcut: false,
        planner: PlannerConfig {
            aim_draws,
            ..small_planner()
        },
        seed: 5,
    };
    assert_eq!(
        plan_chain(&problem, &m, &settings(1)).unwrap().aimed_edges,
        0
    );
    // A composed goal opens the drawer for a few percent of the bank's goals: 400 draws find
    // one for every node (the drawer is closed at this start).
    let plan = plan_chain(&problem, &m, &settings(400)).unwrap();
    assert_eq!(plan.aimed_edges, plan.iterations);
    let detector = problem.detector();
    let mut root = [0f64; belt_playground::layout::OBS_DIM];
    root.copy_from_slice(&plan.states[0]);
    let start: Vec<f32> = root.iter().map(|&v| v as f32).collect();
    let first = &plan.edges[0];
    let goal = first.task.with_object(&start, first.object).goal;
    assert!(aims_at_next_task(
        &detector,
        &detector.start(&root),
        &root,
        &goal
    ));
}

#[test]
fn replanning_executions_plan_again_where_the_plan_runs_out() {
    let m = models();
    let problem = ChainProblem::new(vec![Task::OpenDrawer], 3).unwrap();
    let settings = PlanSettings {
        model: ModelKind::Sim,
        selector: SelectorKind::Tdc { d_cutoff: 64.0 },
        compose: true,
        shortcut: false,
        planner: PlannerConfig {
            aim_draws: 400,
            ..small_planner()
        },
        seed: 5,
    };
    let replanner = |replans| Replanner {
        models: &m,
        settings: &settings,
        replans,
    };
    // No replans: the execution of an empty plan is the start alone, as without a replanner.
    let none = execute_replanning(&problem, &[], 3, replanner(0), 2, 7).unwrap();
    let plain = execute_traced(&problem, &m.policy, &[], 3, 2, 7).unwrap();
    assert_eq!(none, plain);
    assert!(none.iter().all(|x| x.states.len() == 1 && x.replans == 0));
    // An empty plan runs out at once: every execution plans from the start, at most twice,
    // and moves once a replan solves the chain.
    let a = execute_replanning(&problem, &[], 3, replanner(2), 2, 7).unwrap();
    let b = execute_replanning(&problem, &[], 3, replanner(2), 2, 7).unwrap();
    assert_eq!(a, b);
    for x in &a {
        assert!((1..=2).contains(&x.replans), "{} replans", x.replans);
        let detector = problem.detector();
        assert_eq!(x.success, detector.check_whole(&x.states));
    }
    assert!(a.iter().any(|x| x.states.len() > 1), "no replan moved");
}

#[test]
fn method_names_round_trip_and_bad_ones_are_refused() {
    for s in [
        "belt-sim:tdc64",
        "belt-task:l2",
        "belt-action:uniform",
        "belt-task:tdc64+progress",
        "belt-task:tdc64+progress+draws16",
        "belt-sim:l2+draws4",
        "belt-task:tdc64+progress+hold3",
        "belt-sim:tdc32+compose",
        "belt-task:tdc64+progress+draws4+compose+hold3",
        "belt-task:tdc64+compose+shortcut+hold2",
        "belt-task:tdc64+progress+aim100+compose+hold16",
        "belt-sim:l2+draws4+aim8",
        "belt-task:oracle64",
        "belt-task:oracle32+progress",
        "belt-task:tdc64+progress+aim100+compose+replan4+hold16",
        "cem-task+hold2",
        "cem-task+progress",
        "cem-sim+progress+hold2",
        "chain-lmp+hold3",
        "cem-sim",
        "cem-task",
        "lmp",
        "chain-lmp",
    ] {
        assert_eq!(Method::parse(s, 64.0).unwrap().name(), s);
    }
    assert_eq!(
        Method::parse("belt-sim", 32.0).unwrap().name(),
        "belt-sim:tdc32"
    );
    for bad in [
        "belt",
        "belt-gpu",
        "cem-sim:l2",
        "lmp:tdc4",
        "belt-sim:tdcx",
        "belt-sim:tdc0",
        "belt-task:oracle-4",
        "belt-task:tdcNaN",
        "belt-sim:oracle",
        "cem-task:oracle64",
        "cem-task+progress+progress",
        "belt-task+progress:l2",
        "belt-task+draws0",
        "belt-task+draws",
        "belt-task+draws4+draws8",
        "belt-task+draws1+draws4",
        "belt-task+progress+progress",
        "cem-sim+draws4",
        "belt-task+hold0",
        "belt-task+hold2+hold3",
        "lmp+hold2",
        "chain-lmp+progress",
        "cem-task+compose",
        "belt-task+compose+compose",
        "chain-lmp+draws2",
        "belt-task+aim0",
        "belt-task+aim4+aim8",
        "cem-task+aim4",
        "chain-lmp+aim2",
        "belt-task+replan0",
        "cem-task+replan2",
    ] {
        let e = Method::parse(bad, 64.0).unwrap_err().to_string();
        assert!(e.contains("belt-sim"), "{bad}: {e}");
    }
}

/// A small evaluation: the small planner, `replays` executions per plan, seed 4.
fn small_eval(replays: usize) -> EvalConfig {
    EvalConfig {
        planner: small_planner(),
        replays,
        seed: 4,
        ..EvalConfig::default()
    }
}

/// A results file's lines with `field` removed from every record's settings, as records
/// written before the field was recorded have them.
fn without_setting(text: &str, field: &str) -> String {
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let settings = v["settings"].as_object_mut().unwrap();
            settings.remove(field).expect("records carry the field");
            format!("{v}\n")
        })
        .collect()
}

#[test]
fn cem_records_from_before_the_papers_refit_rule_are_not_resumed_into() {
    let m = models();
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_eval(1);
    let chains = select_chains(4, Some(1), 4);
    for (name, refused) in [("cem-sim", true), ("cem-sim+progress", false)] {
        let out = dir.path().join(format!("{name}.jsonl"));
        let methods = [Method::parse(name, 64.0).unwrap()];
        run_eval(&methods, &chains, (0, 1), &m, &cfg, &out, &|_| {}).unwrap();
        let text = std::fs::read_to_string(&out).unwrap();
        std::fs::write(&out, without_setting(&text, "cem_refit")).unwrap();
        let rerun = run_eval(&methods, &chains, (0, 1), &m, &cfg, &out, &|_| {});
        if refused {
            // Written when plain CEM refit to its best partial sequences: that is now
            // `+progress`, and the rerun says so.
            let e = rerun.unwrap_err().to_string();
            assert!(e.contains("now cem-sim+progress"), "{e}");
            // A report of them says so.
            let (_, notes) = read_records_noting(&[&out]).unwrap();
            assert!(
                notes.len() == 1 && notes[0].contains("1 of its CEM records"),
                "{notes:?}"
            );
        } else {
            let s = rerun.unwrap();
            assert_eq!((s.skipped, s.ran, s.partly_checked), (1, 0, 0));
        }
    }
}

#[test]
fn an_evaluation_writes_the_same_records_on_one_thread_and_on_two() {
    let m = models();
    let dir = tempfile::tempdir().unwrap();
    let methods = [
        Method::parse("belt-sim:l2", 64.0).unwrap(),
        Method::parse("cem-sim", 64.0).unwrap(),
        Method::parse("chain-lmp", 64.0).unwrap(),
    ];
    let cfg = EvalConfig {
        cem_iterations: 2,
        ..small_eval(2)
    };
    let chains = select_chains(4, Some(3), 7);
    let records = |threads: usize| {
        let out = dir.path().join(format!("threads-{threads}.jsonl"));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let s = pool
            .install(|| run_eval(&methods, &chains, (0, 1), &m, &cfg, &out, &|_| {}))
            .unwrap();
        assert_eq!((s.ran, s.threads), (9, threads));
        // Lines come in the order the pairs finished; wall times differ from run to run.
        let mut lines: Vec<serde_json::Value> = std::fs::read_to_string(&out)
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                let o = v.as_object_mut().unwrap();
                o.remove("seconds");
                o.remove("plan_seconds");
                v
            })
            .collect();
        lines.sort_by_key(|v| (v["method"].to_string(), v["chain_index"].as_u64()));
        lines
    };
    let one = records(1);
    assert_eq!(one.len(), 9);
    assert_eq!(one, records(2));
}

#[test]
fn a_killed_evaluation_resumes_without_losing_or_redoing_pairs() {
    let m = models();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results.jsonl");
    let methods = [
        Method::parse("belt-sim:l2", 64.0).unwrap(),
        Method::parse("chain-lmp", 64.0).unwrap(),
    ];
    let cfg = small_eval(2);
    let chains = select_chains(4, Some(3), 4);
    // Bad planner settings are refused before the results file is made (or a lock taken).
    let mut bad = cfg.clone();
    bad.planner.durations = vec![32, 0];
    let e = run_eval(&methods, &chains, (0, 1), &m, &bad, &out, &|_| {}).unwrap_err();
    assert!(
        e.to_string().contains("edge duration 0 is not allowed"),
        "{e}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "a refused run left {left:?}");
    // First run: two of the three chains, then a kill in the middle of writing a line.
    run_eval(&methods, &chains[..2], (0, 1), &m, &cfg, &out, &|_| {}).unwrap();
    let first = std::fs::read_to_string(&out).unwrap();
    assert_eq!(first.lines().count(), 4);
    let torn = &first.lines().next().unwrap()[..20];
    std::fs::write(&out, format!("{first}{torn}")).unwrap();
    // The rerun skips the four recorded pairs, drops the torn line and runs the rest.
    let s = run_eval(&methods, &chains, (0, 1), &m, &cfg, &out, &|_| {}).unwrap();
    assert_eq!((s.skipped, s.ran, s.cut_bytes), (4, 2, torn.len()));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with(&first), "recorded lines were rewritten");
    let recs = read_records(&[&out]).unwrap();
    assert_eq!(recs.len(), 6);
    let mut keys: Vec<_> = recs
        .iter()
        .map(|r| (r.method.clone(), r.chain_index))
        .collect();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), 6);
    // A third run does nothing.
    let s = run_eval(&methods, &chains, (0, 1), &m, &cfg, &out, &|_| {}).unwrap();
    assert_eq!((s.skipped, s.ran), (6, 0));
    // Records of another policy are not resumed into: a clear error, the file untouched.
    let other = text.replace(
        &format!("\"policy\":\"{}\"", m.policy.config().weights_hash),
        "\"policy\":\"0000000000000000\"",
    );
    assert_ne!(other, text, "records carry the policy's weights hash");
    let stale = dir.path().join("stale.jsonl");
    std::fs::write(&stale, &other).unwrap();
    let e = run_eval(&methods, &chains, (0, 1), &m, &cfg, &stale, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("another policy"), "{e}");
    assert_eq!(std::fs::read_to_string(&stale).unwrap(), other);
    // Nor records made with other settings (a smoke test's into the real run's file), or of
    // another chain length: the error names what differs, the file is untouched.
    let more = EvalConfig {
        replays: 3,
        ..cfg.clone()
    };
    let e = run_eval(&methods, &chains, (0, 1), &m, &more, &out, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("replays: 2 there, 3 now"), "{e}");
    let longer = select_chains(3, Some(1), 4);
    let e = run_eval(&methods, &longer, (0, 1), &m, &cfg, &out, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("Chain-4") && e.contains("length 3"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), text);
    // Records written before they carried their settings are taken to match, and counted.
    let legacy = dir.path().join("legacy.jsonl");
    let old: String = text
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("settings").unwrap();
            format!("{v}\n")
        })
        .collect();
    std::fs::write(&legacy, &old).unwrap();
    let s = run_eval(&methods, &chains, (0, 1), &m, &cfg, &legacy, &|_| {}).unwrap();
    assert_eq!((s.skipped, s.ran, s.unchecked), (6, 0, 6));
    // Records whose settings lack a field this run records (written before it was recorded)
    // are checked on the rest, and counted with the fields they lack.
    let partial = dir.path().join("partial.jsonl");
    std::fs::write(&partial, without_setting(&text, "goals_hash")).unwrap();
    let s = run_eval(&methods, &chains, (0, 1), &m, &cfg, &partial, &|_| {}).unwrap();
    assert_eq!((s.skipped, s.unchecked, s.partly_checked), (6, 0, 6));
    assert_eq!(s.unrecorded, ["goals_hash"]);
    // While another run holds the file's lock, a run is refused and the file left as it is.
    // A lock file that no process holds (a killed run's) is taken over, and removed when the
    // run ends.
    let lock = dir.path().join("results.jsonl.lock");
    let holder = std::fs::File::create(&lock).unwrap();
    std::fs::write(&lock, "4242").unwrap();
    holder.try_lock().unwrap();
    let e = run_eval(&methods, &chains, (0, 1), &m, &cfg, &out, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("another `belt eval` (process 4242)"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), text);
    let (records_held, notes) = read_records_noting(&[&out]).unwrap();
    assert_eq!(records_held.len(), 6);
    assert!(
        notes.iter().any(|n| n.contains("still writing it")),
        "{notes:?}"
    );
    drop(holder);
    assert!(lock.exists(), "a killed run leaves its lock file");
    let (_, notes) = read_records_noting(&[&out]).unwrap();
    assert!(
        !notes.iter().any(|n| n.contains("still writing it")),
        "{notes:?}"
    );
    let s = run_eval(&methods, &chains, (0, 1), &m, &cfg, &out, &|_| {}).unwrap();
    assert_eq!((s.skipped, s.ran), (6, 0));
    assert!(!lock.exists(), "the lock goes with the run");
    // A whole last record without its newline is kept (the newline is added), not cut.
    let unended = dir.path().join("unended.jsonl");
    std::fs::write(&unended, text.trim_end()).unwrap();
    let s = run_eval(&methods, &chains, (0, 1), &m, &cfg, &unended, &|_| {}).unwrap();
    assert_eq!((s.skipped, s.ran, s.cut_bytes), (6, 0, 0));
    assert_eq!(std::fs::read_to_string(&unended).unwrap(), text);
    // A file that is not a results file (a plan given as --out by mistake) is refused as it
    // is, not cut.
    let plan = dir.path().join("plan.json");
    let plan_text = "{\n  \"chain\": \"open_drawer\",\n  \"cost\": 96\n}";
    std::fs::write(&plan, plan_text).unwrap();
    let e = run_eval(&methods, &chains, (0, 1), &m, &cfg, &plan, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a results file"), "{e}");
    assert_eq!(std::fs::read_to_string(&plan).unwrap(), plan_text);
    let one_line = dir.path().join("one-line.json");
    std::fs::write(&one_line, "{\"chain\":\"open_drawer\"}").unwrap();
    let e = run_eval(&methods, &chains, (0, 1), &m, &cfg, &one_line, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a results file"), "{e}");
    assert_eq!(
        std::fs::read_to_string(&one_line).unwrap(),
        "{\"chain\":\"open_drawer\"}"
    );
    // `belt report` reads by the same rules: the start of a record that a killed run left is
    // ignored, a last line that is neither a record nor the start of one is an error.
    let torn_file = dir.path().join("torn.jsonl");
    std::fs::write(&torn_file, format!("{first}{torn}")).unwrap();
    assert_eq!(read_records(&[&torn_file]).unwrap().len(), 4);
    std::fs::write(&torn_file, format!("{first}{{\"met")).unwrap();
    assert_eq!(read_records(&[&torn_file]).unwrap().len(), 4);
    let binary = dir.path().join("binary.jsonl");
    std::fs::write(&binary, [0xff, 0xfe, b'\n']).unwrap();
    let e = read_records(&[&binary]).unwrap_err().to_string();
    assert!(e.contains("not a results file"), "{e}");
    let e = read_records(&[&one_line]).unwrap_err().to_string();
    assert!(
        e.contains("line 1 is neither a record nor the start of one"),
        "{e}"
    );
    // Shards partition the chains.
    let a = dir.path().join("a.jsonl");
    let b = dir.path().join("b.jsonl");
    let only = [methods[1]];
    run_eval(&only, &chains, (0, 2), &m, &cfg, &a, &|_| {}).unwrap();
    run_eval(&only, &chains, (1, 2), &m, &cfg, &b, &|_| {}).unwrap();
    let merged = read_records(&[&a, &b]).unwrap();
    let mut idx: Vec<usize> = merged.iter().map(|r| r.chain_index).collect();
    idx.sort();
    let mut want: Vec<usize> = chains.iter().map(|c| c.0).collect();
    want.sort();
    assert_eq!(idx, want);
    // ... and say what they left out; files of other runs side by side are refused, and so
    // is a record that no run writes (more successes than executions), or a device.
    let (_, notes) = read_records_noting(&[&a, &torn_file]).unwrap();
    assert!(
        notes.len() == 1 && notes[0].contains("partly written last line"),
        "{notes:?}"
    );
    // Overlapping shards repeat records with the same outcomes, silently; a repeated pair
    // whose outcome differs is noted.
    let (_, notes) = read_records_noting(&[&a, &b, &a]).unwrap();
    assert!(notes.is_empty(), "{notes:?}");
    // A record that ran executions (a plan BELT did not find has none, and no other count
    // of successes), whichever line it is on: records are written in the order they end.
    let r: EvalRecord = text
        .lines()
        .map(|l| serde_json::from_str::<EvalRecord>(l).unwrap())
        .find(|r| r.replays > 0)
        .expect("a record that ran its executions (chain-lmp's, where its skills did a task)");
    let mut other = r.clone();
    other.successes = (r.successes + 1) % (r.replays + 1);
    assert_ne!(other.successes, r.successes);
    let changed = dir.path().join("changed.jsonl");
    std::fs::write(&changed, serde_json::to_string(&other).unwrap() + "\n").unwrap();
    let (_, notes) = read_records_noting(&[&out, &changed]).unwrap();
    assert!(
        notes.len() == 1
            && notes[0].contains("1 (method, chain) pairs have records with different outcomes")
            && notes[0].contains(&format!(
                "{} on Chain-{} chain {}",
                r.method, r.length, r.chain_index
            )),
        "{notes:?}"
    );
    let reseeded = dir.path().join("reseeded.jsonl");
    std::fs::write(&reseeded, text.replace("\"seed\":4", "\"seed\":5")).unwrap();
    let e = read_records(&[&out, &reseeded]).unwrap_err().to_string();
    assert!(
        e.contains("other settings") && e.contains("seed: 4 there, 5 now"),
        "{e}"
    );
    let repolicied = dir.path().join("repolicied.jsonl");
    let hash = m.policy.config().weights_hash.clone();
    std::fs::write(&repolicied, text.replace(&hash, "0000000000000000")).unwrap();
    let e = read_records(&[&out, &repolicied]).unwrap_err().to_string();
    assert!(e.contains("policy of weights hash 0000000000000000"), "{e}");
    // A file whose run did not load the TDC (null) listed first does not hide two others
    // that loaded different ones: what each record knows is merged.
    let set_tdc = |tdc: serde_json::Value| -> String {
        text.lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v["settings"]["tdc"] = tdc.clone();
                format!("{v}\n")
            })
            .collect()
    };
    let (no_tdc, other_tdc) = (
        dir.path().join("no-tdc.jsonl"),
        dir.path().join("tdc2.jsonl"),
    );
    std::fs::write(&no_tdc, set_tdc(serde_json::Value::Null)).unwrap();
    std::fs::write(&other_tdc, set_tdc("ffffffffffffffff".into())).unwrap();
    let e = read_records(&[&no_tdc, &out, &other_tdc])
        .unwrap_err()
        .to_string();
    assert!(e.contains("other settings") && e.contains("tdc"), "{e}");
    // Different methods from runs of other settings side by side are read, with a note.
    let only = |method: &str, text: &str| -> String {
        text.lines()
            .filter(|l| l.contains(&format!("\"method\":\"{method}\"")))
            .map(|l| format!("{l}\n"))
            .collect()
    };
    let (sim, oracle) = (
        dir.path().join("sim.jsonl"),
        dir.path().join("oracle.jsonl"),
    );
    std::fs::write(&sim, only("belt-sim:l2", &text)).unwrap();
    std::fs::write(
        &oracle,
        only("chain-lmp", &std::fs::read_to_string(&reseeded).unwrap()),
    )
    .unwrap();
    let (recs, notes) = read_records_noting(&[&sim, &oracle]).unwrap();
    assert_eq!(recs.len(), 6);
    assert!(
        notes.len() == 1 && notes[0].contains("compare methods run otherwise"),
        "{notes:?}"
    );
    let inflated = dir.path().join("inflated.jsonl");
    // (A chain-lmp record that ran its 2 executions: its skills can fail to reach a state
    // that completes a task, and then it runs none. Lines are in the order the pairs
    // finished, which varies.)
    let line = text
        .lines()
        .find(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["method"] == "chain-lmp" && v["replays"] == 2
        })
        .expect("a chain-lmp record with 2 executions");
    let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
    v["successes"] = 50.into();
    std::fs::write(&inflated, format!("{v}\n")).unwrap();
    let e = read_records(&[&inflated]).unwrap_err().to_string();
    assert!(e.contains("line 1: 50 successes of 2 executions"), "{e}");
    // A record's chain is the one its index names in Chain-k, and the index is within it.
    let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
    let index = v["chain_index"].as_u64().unwrap() as usize;
    let all = symbolic::chains(v["length"].as_u64().unwrap() as usize);
    let next = (index + 1) % all.len();
    let other_name: Vec<_> = all[next].tasks.iter().map(|t| t.name()).collect();
    v["chain_index"] = next.into();
    std::fs::write(&inflated, format!("{v}\n")).unwrap();
    let e = read_records(&[&inflated]).unwrap_err().to_string();
    let named = format!(
        "line 1: chain index {} of Chain-{} is {}, not {}",
        next,
        v["length"],
        other_name.join(","),
        v["chain"].as_str().unwrap()
    );
    assert!(e.contains(&named), "{e}");
    v["chain_index"] = 1_000_000.into();
    std::fs::write(&inflated, format!("{v}\n")).unwrap();
    let e = read_records(&[&inflated]).unwrap_err().to_string();
    assert!(e.contains("chain index 1000000 is past the"), "{e}");
    let e = read_records(&[std::path::Path::new("/dev/zero")])
        .unwrap_err()
        .to_string();
    assert!(e.contains("a folder or a device, not a file"), "{e}");
    // BELT records carry their tree: node counts by tasks done over every node, the best
    // path's count among them, and the tree's shape; the oracle records neither.
    for r in &recs {
        if r.method == "chain-lmp" {
            assert!(r.nodes_by_tasks_done.is_none() && r.tree_shape.is_none());
            continue;
        }
        let counts = r
            .nodes_by_tasks_done
            .as_ref()
            .expect("a BELT record's tree counts");
        assert_eq!(counts.len(), 5);
        assert_eq!(Some(counts.iter().sum::<usize>()), r.search_size);
        assert!(counts[r.tasks_done.unwrap()] > 0, "{counts:?}");
        let shape = r.tree_shape.expect("a BELT record's tree shape");
        let edges = r.search_size.unwrap() - 1;
        assert!((1..=edges).contains(&shape.root_children), "{shape:?}");
        assert!(shape.mean_depth >= 1.0 && shape.max_depth as f64 >= shape.mean_depth);
        // Every edge is counted once, by its start node's tasks done; an edge advances the
        // chain only from a node that has not finished it, and each node with k > 0 done
        // descends from an advancing edge into some level at or below k.
        let e = r.edges_by_tasks_done.as_ref().expect("edge counts");
        assert_eq!(e.grown.iter().sum::<usize>(), edges, "{e:?}");
        for k in 0..5 {
            assert!(
                e.advanced[k] <= e.grown[k] && e.asked[k] <= e.grown[k],
                "{e:?}"
            );
            assert!(
                e.asked_advanced[k] <= e.asked[k].min(e.advanced[k]),
                "{e:?}"
            );
        }
        assert_eq!((e.advanced[4], e.asked[4]), (0, 0), "{e:?}");
        let advancing: usize = e.advanced.iter().sum();
        assert_eq!(advancing > 0, counts[1..].iter().any(|&c| c > 0), "{e:?}");
    }
    // The report has a row per method, and a progress row for the planner only.
    let rep = report(&recs).unwrap();
    assert_eq!(rep.table1.len(), 2);
    assert!(rep.markdown().contains("| chain-lmp |"));
    let rows: Vec<&str> = rep.progress.iter().map(|r| r.method.as_str()).collect();
    assert_eq!(rows, ["belt-sim:l2"]);
    assert_eq!(rep.progress[0].chains, 3);
    let share = rep.progress[0].edge_share.clone().expect("edge shares");
    assert!((share.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{share:?}");
    assert!(rep.markdown().contains("Where the trees grow"));
}
