//! Integration tests of the search loop on small domains with known answers.

use belt_core::maze::{
    ChainProgress, ExperimentConfig, GoalSampler, LampChain, MazeSim, MazeState, MazeTask,
    MazeTaskModel, MazeTdc, PropagatorKind, World, run_experiment,
};
use belt_core::*;
use proptest::prelude::*;
use rand::SeedableRng;
use std::sync::Arc;

/// A 1-D line: the task is a step size, the propagator moves deterministically, success is
/// reaching x ≥ 10. Small enough to check every invariant against the whole tree.
#[derive(Clone)]
struct LineSampler;
impl TaskSampler for LineSampler {
    type Task = f32;
    fn sample(&mut self, rng: &mut PlanRng) -> f32 {
        use rand::Rng;
        rng.random_range(-0.5..1.0)
    }
}
struct LineProp;
impl Propagator<[f32; 1], f32> for LineProp {
    fn propagate(
        &mut self,
        from: &[f32; 1],
        v: &f32,
        steps: u32,
        _: &mut PlanRng,
    ) -> Result<Edge<[f32; 1]>, BoxError> {
        Ok(Edge::trajectory(
            (1..=steps).map(|k| [from[0] + v * k as f32]).collect(),
        ))
    }
}
struct Reach(f32);
impl SuccessDetector<[f32; 1]> for Reach {
    type Progress = bool;
    fn start(&self, root: &[f32; 1]) -> bool {
        root[0] >= self.0
    }
    fn advance(&self, p: &bool, _: &[f32; 1], states: &[[f32; 1]]) -> bool {
        *p || states.iter().any(|s| s[0] >= self.0)
    }
    fn is_success(&self, p: &bool) -> bool {
        *p
    }
}

fn line_planner(samples: usize) -> Belt<LineSampler, LineProp, Uniform, Reach> {
    let cfg = PlannerConfig {
        samples,
        durations: vec![1, 2, 3],
        ..PlannerConfig::default()
    };
    Belt::new(cfg, LineSampler, LineProp, Uniform::new(), Reach(10.0)).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// The returned solution is the cheapest successful node of the tree, its path is consistent,
    /// and the incremental detector agrees with a whole-trajectory check on every node.
    #[test]
    fn solution_is_the_cheapest_success(seed in 0u64..10_000) {
        let mut belt = line_planner(400);
        let r = belt.plan([0.0f32], &mut PlanRng::seed_from_u64(seed)).unwrap();
        let det = Reach(10.0);
        let mut cheapest: Option<u64> = None;
        for (i, n) in r.tree.nodes().iter().enumerate() {
            let traj: Vec<[f32; 1]> = r.tree.trajectory_to(NodeId(i as u32)).into_iter().copied().collect();
            prop_assert_eq!(check_trajectory(&det, &traj), n.progress);
            if n.progress {
                cheapest = Some(cheapest.map_or(n.cost, |c| c.min(n.cost)));
            }
        }
        prop_assert_eq!(r.solved(), cheapest.is_some());
        if let Some(c) = cheapest {
            prop_assert_eq!(r.solution.cost, c);
        }
        let s = &r.solution;
        prop_assert_eq!(s.nodes.len(), s.tasks.len() + 1);
        prop_assert_eq!(s.durations.iter().map(|&d| u64::from(d)).sum::<u64>(), s.cost);
        prop_assert_eq!(r.stats.iterations, 400);
        prop_assert_eq!(r.stats.nodes, 401);
    }
}

#[test]
fn invalid_configuration_is_a_typed_error() {
    let make = |cfg: PlannerConfig| {
        Belt::new(cfg, LineSampler, LineProp, Uniform::new(), Reach(1.0)).err()
    };
    assert_eq!(
        make(PlannerConfig {
            durations: vec![],
            ..Default::default()
        }),
        Some(ConfigError::EmptyDurations)
    );
    assert_eq!(
        make(PlannerConfig {
            durations: vec![32, 0],
            ..Default::default()
        }),
        Some(ConfigError::ZeroDuration)
    );
    assert_eq!(
        make(PlannerConfig {
            samples: 0,
            ..Default::default()
        }),
        Some(ConfigError::ZeroSamples)
    );
    assert_eq!(
        make(PlannerConfig {
            time_budget: Some(std::time::Duration::ZERO),
            ..Default::default()
        }),
        Some(ConfigError::ZeroTimeBudget)
    );
    assert!(matches!(
        TdcCutoff::new(MazeTdc::new(Arc::new(World::default())), 0.0),
        Err(ConfigError::BadCutoff(_))
    ));
    assert!(matches!(
        SelectorKind::parse("nearest", 64.0),
        Err(ConfigError::UnknownSelector(_))
    ));
    assert_eq!(
        SelectorKind::parse("oracle", 32.0).unwrap(),
        SelectorKind::Oracle { d_cutoff: 32.0 }
    );
    assert_eq!(SelectorKind::Oracle { d_cutoff: 32.0 }.name(), "oracle");
}

#[test]
fn nan_start_and_nan_edges_are_errors() {
    let mut belt = line_planner(10);
    let err = belt
        .plan([f32::NAN], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    assert!(
        matches!(err, PlanError::InvalidStart { index: 0, .. }),
        "{err}"
    );

    struct NanProp;
    impl Propagator<[f32; 1], f32> for NanProp {
        fn propagate(
            &mut self,
            _: &[f32; 1],
            _: &f32,
            _: u32,
            _: &mut PlanRng,
        ) -> Result<Edge<[f32; 1]>, BoxError> {
            Ok(Edge::end_only([f32::NAN]))
        }
    }
    let mut belt = Belt::new(
        PlannerConfig::default(),
        LineSampler,
        NanProp,
        Uniform::new(),
        Reach(1.0),
    )
    .unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    assert!(
        matches!(err, PlanError::NonFiniteState { iteration: 0, .. }),
        "{err}"
    );
}

#[test]
fn propagator_failures_carry_their_cause() {
    struct Failing;
    impl Propagator<[f32; 1], f32> for Failing {
        fn propagate(
            &mut self,
            _: &[f32; 1],
            _: &f32,
            _: u32,
            _: &mut PlanRng,
        ) -> Result<Edge<[f32; 1]>, BoxError> {
            Err("simulator diverged".into())
        }
    }
    let mut belt = Belt::new(
        PlannerConfig::default(),
        LineSampler,
        Failing,
        Uniform::new(),
        Reach(1.0),
    )
    .unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    let source = std::error::Error::source(&err).map(|s| s.to_string());
    assert_eq!(source.as_deref(), Some("simulator diverged"));
}

#[test]
fn selectors_that_need_a_goal_say_so() {
    let cfg = PlannerConfig::default();
    let mut belt = Belt::new(cfg, LineSampler, LineProp, NearestL2::new(), Reach(1.0)).unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    assert!(err.to_string().contains("node selection failed"), "{err}");
}

#[test]
fn stop_conditions() {
    let cfg = PlannerConfig {
        stop_at_first_solution: true,
        ..PlannerConfig::default()
    };
    let mut belt = Belt::new(cfg, LineSampler, LineProp, Uniform::new(), Reach(3.0)).unwrap();
    let r = belt.plan([0.0], &mut PlanRng::seed_from_u64(1)).unwrap();
    assert_eq!(r.stop, StopReason::FirstSolution);
    assert_eq!(r.stats.solutions, 1);

    let cfg = PlannerConfig {
        samples: 0,
        time_budget: Some(std::time::Duration::from_millis(20)),
        ..PlannerConfig::default()
    };
    let mut belt = Belt::new(cfg, LineSampler, LineProp, Uniform::new(), Reach(1e9)).unwrap();
    let r = belt.plan([0.0], &mut PlanRng::seed_from_u64(1)).unwrap();
    assert_eq!(r.stop, StopReason::TimeBudget);
    assert_eq!(r.status, PlanStatus::Approximate);
    // (How many iterations fit is the machine's: a test thread paused past the budget by
    // others on a busy machine plans none.)
}

/// Success is reaching `goal`; a path that ever falls below `floor` first is dead.
struct ReachAboveFloor {
    goal: f32,
    floor: f32,
}
impl SuccessDetector<[f32; 1]> for ReachAboveFloor {
    /// (reached, fell below the floor before reaching)
    type Progress = (bool, bool);
    fn start(&self, root: &[f32; 1]) -> (bool, bool) {
        (root[0] >= self.goal, root[0] < self.floor)
    }
    fn advance(&self, p: &(bool, bool), _: &[f32; 1], states: &[[f32; 1]]) -> (bool, bool) {
        states.iter().fold(*p, |(reached, fell), s| {
            if reached || fell {
                (reached, fell)
            } else {
                (s[0] >= self.goal, s[0] < self.floor)
            }
        })
    }
    fn is_success(&self, p: &(bool, bool)) -> bool {
        p.0
    }
    fn is_dead(&self, p: &(bool, bool)) -> bool {
        p.1
    }
}

#[test]
fn a_solved_or_dead_root_is_not_expanded() {
    let plan = |start: f32, expand_solutions: bool| {
        let cfg = PlannerConfig {
            samples: 50,
            durations: vec![1, 2, 3],
            expand_solutions,
            ..PlannerConfig::default()
        };
        let detector = ReachAboveFloor {
            goal: 10.0,
            floor: -5.0,
        };
        Belt::new(cfg, LineSampler, LineProp, Uniform::new(), detector)
            .unwrap()
            .plan([start], &mut PlanRng::seed_from_u64(3))
            .unwrap()
    };
    // Solved at the root: the empty path at cost 0, and no edge is grown.
    let r = plan(12.0, false);
    assert_eq!(r.stop, StopReason::NothingToExpand);
    assert_eq!(r.status, PlanStatus::Exact);
    assert_eq!(
        (r.stats.iterations, r.stats.nodes, r.solution.cost),
        (0, 1, 0)
    );
    assert!(r.solution.tasks.is_empty());
    // Asked to expand solutions, it does, and the root stays the cheapest.
    let r = plan(12.0, true);
    assert_eq!(r.stop, StopReason::Samples);
    assert_eq!((r.stats.iterations, r.stats.nodes), (50, 51));
    assert_eq!(r.solution.cost, 0);
    // Dead at the root: nothing can succeed, so nothing is tried.
    let r = plan(-8.0, false);
    assert_eq!(r.stop, StopReason::NothingToExpand);
    assert_eq!(r.status, PlanStatus::Approximate);
    assert_eq!((r.stats.iterations, r.stats.nodes), (0, 1));
    // A live root is searched as before.
    let r = plan(0.0, false);
    assert_eq!(r.stop, StopReason::Samples);
    assert_eq!(r.stats.iterations, 50);
}

fn maze_config(selector: SelectorKind, propagator: PropagatorKind, seeds: u64) -> ExperimentConfig {
    ExperimentConfig {
        seeds,
        selector,
        propagator,
        ..ExperimentConfig::default()
    }
}

/// The maze's known answer: TDC-cutoff solves the chain, every solution re-checks as a whole
/// trajectory, and no plan beats the geometric lower bound.
#[test]
fn tdc_solves_the_maze_chain() {
    let cfg = maze_config(SelectorKind::Tdc { d_cutoff: 64.0 }, PropagatorKind::Sim, 6);
    let world = World::default();
    let (summary, outcomes) = run_experiment(&cfg, |_| {}).unwrap();
    assert!(summary.solved >= 5, "{summary:?}");
    for o in outcomes.iter().filter(|o| o.solved) {
        assert_eq!(o.verified, Some(true), "seed {}", o.seed);
        // Lower bound: the reference tour may cut each of its 5 region visits short by at most
        // a region's half-diagonal on arrival and departure, at the controller's top speed.
        let slack = 5.0 * 2.0 * 0.5 * std::f64::consts::SQRT_2 / f64::from(world.speed);
        let bound = (o.reference_cost - slack) / 1.5;
        assert!(
            o.cost.unwrap() as f64 >= bound,
            "seed {}: cost {:?} < bound {bound}",
            o.seed,
            o.cost
        );
    }
}

/// L2 distance misleads in the maze (the nearest nodes to goals beyond the locked door are on
/// the wrong side of it); TDC-cutoff does much better on the same seeds.
#[test]
fn tdc_beats_l2_and_uniform_on_the_same_seeds() {
    let run = |sel| {
        run_experiment(&maze_config(sel, PropagatorKind::Task, 6), |_| {})
            .unwrap()
            .0
    };
    let tdc = run(SelectorKind::Tdc { d_cutoff: 64.0 });
    let l2 = run(SelectorKind::L2);
    let uniform = run(SelectorKind::Uniform);
    assert!(tdc.solved >= 5, "{tdc:?}");
    assert!(l2.solved + 3 <= tdc.solved, "{l2:?} vs {tdc:?}");
    assert!(uniform.solved + 3 <= tdc.solved, "{uniform:?} vs {tdc:?}");
}

/// The maze TDC without its ordered pass: the selector then gets every node's probabilities
/// from the batched `predict`, which runs in parallel from 2,048 nodes.
struct Batched(MazeTdc);
impl TemporalDistance for Batched {
    fn clear(&mut self) {
        self.0.clear()
    }
    fn insert(&mut self, observation: &[f32]) -> Result<(), BoxError> {
        self.0.insert(observation)
    }
    fn len(&self) -> usize {
        self.0.len()
    }
    fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
        self.0.predict(goal, out)
    }
}

/// Same seed, same plan, whatever the number of threads the TDC's batched pass runs on, and
/// the same plan from the ordered pass (serial, stopping early) as from the batched one.
/// BELT-task on the maze with `tdc` in the selector, planned on a pool of `threads`.
fn plan_maze_with<T: TemporalDistance + Send + Sync + 'static>(
    tdc: T,
    threads: usize,
) -> PlanResult<MazeState, MazeTask, ChainProgress> {
    let world = Arc::new(World::default());
    let mut data_rng = PlanRng::seed_from_u64(3);
    let sampler = GoalSampler::from_play(&world, 40, 40, &mut data_rng);
    let mut belt = Belt::new(
        PlannerConfig::default(),
        sampler,
        MazeTaskModel::new(world),
        TdcCutoff::new(tdc, 64.0).unwrap(),
        LampChain::abcd(),
    )
    .unwrap();
    let mut rng = PlanRng::seed_from_u64(3);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| belt.plan(MazeState::at(1.0, 1.0), &mut rng).unwrap())
}

#[test]
fn plans_are_deterministic_across_thread_counts() {
    let world = Arc::new(World::default());
    let batched = |threads| plan_maze_with(Batched(MazeTdc::new(world.clone())), threads);
    let a = batched(1);
    assert!(
        a.tree.nodes().len() > 2048,
        "the parallel path must be exercised: {} nodes",
        a.tree.nodes().len()
    );
    assert!(!a.solution.tasks.is_empty(), "a path to compare");
    let ordered = plan_maze_with(MazeTdc::new(world.clone()), 2);
    for o in [&batched(2), &batched(2), &ordered] {
        assert_eq!(a.solution.tasks, o.solution.tasks);
        assert_eq!(a.solution.durations, o.solution.durations);
        assert_eq!(a.solution.cost, o.solution.cost);
        assert_eq!(a.tree.nodes().len(), o.tree.nodes().len());
    }
}

/// Both propagator code paths: end-only edges store no intermediate states.
#[test]
fn task_model_edges_store_only_their_end() {
    let world = Arc::new(World::default());
    let mut rng = PlanRng::seed_from_u64(9);
    let sampler = GoalSampler::from_play(&world, 8, 8, &mut rng);
    let sel = TdcCutoff::new(MazeTdc::new(world.clone()), 64.0).unwrap();
    let cfg = PlannerConfig {
        samples: 200,
        ..PlannerConfig::default()
    };
    let mut belt = Belt::new(
        cfg.clone(),
        sampler.clone(),
        MazeTaskModel::new(world.clone()),
        sel,
        LampChain::abcd(),
    )
    .unwrap();
    let r = belt.plan(MazeState::at(1.0, 1.0), &mut rng).unwrap();
    assert!(r.tree.nodes().iter().all(|n| n.edge_states.is_empty()));
    let sel = TdcCutoff::new(MazeTdc::new(world.clone()), 64.0).unwrap();
    let mut belt = Belt::new(cfg, sampler, MazeSim::new(world), sel, LampChain::abcd()).unwrap();
    let r = belt.plan(MazeState::at(1.0, 1.0), &mut rng).unwrap();
    assert!(
        r.tree
            .nodes()
            .iter()
            .skip(1)
            .all(|n| n.edge_states.len() + 1 == n.steps as usize)
    );
    let _: Option<&MazeTask> = r.tree.nodes()[1].task.as_ref();
}

/// Goals on a line: the task is a goal position, the edge moves towards it one unit per
/// step, and the temporal distance is exact (|goal - x| steps).
#[derive(Clone)]
struct GoalOnLine;
impl TaskSampler for GoalOnLine {
    type Task = [f32; 1];
    fn sample(&mut self, rng: &mut PlanRng) -> [f32; 1] {
        use rand::Rng;
        [rng.random_range(-200.0..200.0f32).round()]
    }
    fn goal<'a>(&self, task: &'a [f32; 1]) -> Option<&'a [f32]> {
        Some(task)
    }
}
struct TowardsGoal;
impl Propagator<[f32; 1], [f32; 1]> for TowardsGoal {
    fn propagate(
        &mut self,
        from: &[f32; 1],
        goal: &[f32; 1],
        steps: u32,
        _: &mut PlanRng,
    ) -> Result<Edge<[f32; 1]>, BoxError> {
        let d = (goal[0] - from[0]).clamp(-(steps as f32), steps as f32);
        Ok(Edge::end_only([from[0] + d]))
    }
}
#[derive(Default)]
struct ExactLine(Vec<f32>);
impl TemporalDistance for ExactLine {
    fn clear(&mut self) {
        self.0.clear();
    }
    fn insert(&mut self, o: &[f32]) -> Result<(), BoxError> {
        self.0.push(o[0]);
        Ok(())
    }
    fn len(&self) -> usize {
        self.0.len()
    }
    fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
        for (x, o) in self.0.iter().zip(out.iter_mut()) {
            *o = [0.0; NUM_BINS];
            o[TemporalBins::bin_of(f64::from((goal[0] - x).abs()))] = 1.0;
        }
        Ok(())
    }
}

/// With `goal_draws`, a goal no node is within the cutoff of is drawn again: every edge but
/// those of the (rare) last-draw fallbacks heads for a goal within the cutoff of its parent,
/// where with one draw most edges head for a far goal.
#[test]
fn goal_draws_redraw_goals_no_node_is_within_the_cutoff_of() {
    let far_edges = |draws: u32| {
        let cfg = PlannerConfig {
            samples: 300,
            durations: vec![4],
            goal_draws: draws,
            ..PlannerConfig::default()
        };
        let selector = TdcCutoff::new(ExactLine::default(), 8.0).unwrap();
        let mut planner = Belt::new(cfg, GoalOnLine, TowardsGoal, selector, Reach(150.0)).unwrap();
        let r = planner.plan([0.0], &mut PlanRng::seed_from_u64(3)).unwrap();
        let far = r
            .tree
            .nodes()
            .iter()
            .filter_map(|n| {
                let parent = &r.tree[n.parent?];
                let goal = n.task.as_ref()?;
                Some((goal[0] - parent.state[0]).abs() >= 8.0)
            })
            .filter(|&far| far)
            .count();
        (far, r.stats.goal_redraws)
    };
    let (far_1, redraws_1) = far_edges(1);
    let (far_64, redraws_64) = far_edges(64);
    assert_eq!(redraws_1, 0);
    assert!(
        far_1 > 150,
        "one draw: {far_1} of 300 edges head for far goals"
    );
    assert!(redraws_64 > 300, "{redraws_64} redraws");
    assert!(
        far_64 < far_1 / 4,
        "64 draws: {far_64} far edges, one draw: {far_1}"
    );
}

#[test]
fn zero_goal_draws_is_a_typed_error() {
    let cfg = PlannerConfig {
        goal_draws: 0,
        ..PlannerConfig::default()
    };
    assert_eq!(
        Belt::new(cfg, LineSampler, LineProp, Uniform::new(), Reach(1.0)).err(),
        Some(ConfigError::ZeroGoalDraws)
    );
    assert!(
        ConfigError::ZeroGoalDraws
            .to_string()
            .contains("goal_draws")
    );
}

#[test]
fn aim_draws_redraw_tasks_that_miss_the_next_step_for_the_selected_node() {
    let cfg = |aim_draws: u32| PlannerConfig {
        samples: 300,
        durations: vec![1, 2, 3],
        aim_draws,
        ..PlannerConfig::default()
    };
    // "Aims": the step heads forward by more than 0.5 per control step (a third of draws).
    let plan = |aim_draws: u32, calls: &mut usize| {
        let mut belt = Belt::new(
            cfg(aim_draws),
            LineSampler,
            LineProp,
            Uniform::new(),
            Reach(1e9),
        )
        .unwrap();
        belt.plan_aimed([0.0f32], &mut PlanRng::seed_from_u64(5), |s, p, v| {
            *calls += 1;
            assert!(s[0].is_finite() && !*p);
            *v > 0.5
        })
        .unwrap()
    };
    let slow = |r: &PlanResult<[f32; 1], f32, bool>| {
        r.tree
            .nodes()
            .iter()
            .filter(|n| n.task.is_some_and(|v| v <= 0.5))
            .count()
    };
    let tasks = |r: &PlanResult<[f32; 1], f32, bool>| -> Vec<Option<f32>> {
        r.tree.nodes().iter().map(|n| n.task).collect()
    };
    // One draw: the test is never asked, and the tree is plan()'s.
    let mut calls = 0;
    let one = plan(1, &mut calls);
    assert_eq!((calls, one.stats.aimed_edges), (0, 0));
    let mut plain = Belt::new(cfg(1), LineSampler, LineProp, Uniform::new(), Reach(1e9)).unwrap();
    let reference = plain
        .plan([0.0f32], &mut PlanRng::seed_from_u64(5))
        .unwrap();
    assert_eq!(tasks(&one), tasks(&reference));
    assert!(slow(&one) > 150, "{} of 300 edges miss", slow(&one));
    // 32 draws: a miss survives only when all 32 draws miss ((2/3)^32 per iteration), and the
    // draws stop at the first that aims.
    let mut calls = 0;
    let aimed = plan(32, &mut calls);
    assert_eq!(slow(&aimed), 0);
    assert_eq!(aimed.stats.aimed_edges, 300);
    assert!((300..300 * 32).contains(&calls), "{calls} aim tests");
    assert_eq!(aimed.stats.iterations, 300);
    // Where nothing aims, every draw is tested and the first drawn is expanded.
    let mut belt = Belt::new(cfg(4), LineSampler, LineProp, Uniform::new(), Reach(1e9)).unwrap();
    let (mut tested, mut firsts) = (Vec::new(), Vec::new());
    let none = belt
        .plan_aimed([0.0f32], &mut PlanRng::seed_from_u64(5), |_, _, v| {
            if tested.len() % 4 == 0 {
                firsts.push(*v);
            }
            tested.push(*v);
            false
        })
        .unwrap();
    assert_eq!((none.stats.aimed_edges, tested.len()), (0, 300 * 4));
    let expanded: Vec<f32> = none.tree.nodes().iter().filter_map(|n| n.task).collect();
    assert_eq!(expanded, firsts);
}

#[test]
fn zero_aim_draws_is_a_typed_error() {
    let cfg = PlannerConfig {
        aim_draws: 0,
        ..PlannerConfig::default()
    };
    assert_eq!(
        Belt::new(cfg, LineSampler, LineProp, Uniform::new(), Reach(1.0)).err(),
        Some(ConfigError::ZeroAimDraws)
    );
    assert!(ConfigError::ZeroAimDraws.to_string().contains("aim_draws"));
}

/// What a user's imperfect components or settings do: a typed error naming the fault, never a
/// panic or a silently wrong plan.
#[test]
fn faulty_user_components_are_typed_errors() {
    let cfg = || PlannerConfig {
        samples: 20,
        ..PlannerConfig::default()
    };
    // A goal with a NaN (NearestL2 would otherwise index past its nodes).
    #[derive(Clone)]
    struct NanGoal;
    impl TaskSampler for NanGoal {
        type Task = [f32; 1];
        fn sample(&mut self, _: &mut PlanRng) -> [f32; 1] {
            [f32::NAN]
        }
        fn goal<'a>(&self, task: &'a [f32; 1]) -> Option<&'a [f32]> {
            Some(task)
        }
    }
    let mut belt = Belt::new(cfg(), NanGoal, TowardsGoal, NearestL2::new(), Reach(1.0)).unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    assert!(
        matches!(err, PlanError::NonFiniteGoal { index: 0, .. }),
        "{err}"
    );

    // A score outside [0, 1].
    struct Counts;
    impl SuccessDetector<[f32; 1]> for Counts {
        type Progress = u32;
        fn start(&self, _: &[f32; 1]) -> u32 {
            0
        }
        fn advance(&self, p: &u32, _: &[f32; 1], _: &[[f32; 1]]) -> u32 {
            p + 1
        }
        fn is_success(&self, p: &u32) -> bool {
            *p >= 5
        }
        fn score(&self, p: &u32) -> f64 {
            f64::from(*p)
        }
    }
    let mut belt = Belt::new(cfg(), LineSampler, LineProp, Uniform::new(), Counts).unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    assert!(
        matches!(err, PlanError::BadScore { iteration: 1, .. }),
        "{err}"
    );

    // A selector that returns a node the tree does not hold.
    struct Stale;
    impl Selector for Stale {
        fn name(&self) -> &'static str {
            "stale"
        }
        fn clear(&mut self) {}
        fn insert(&mut self, _: NodeId, _: &[f32], _: u64) -> Result<(), SelectError> {
            Ok(())
        }
        fn select(&mut self, _: Option<&[f32]>, _: &mut PlanRng) -> Result<NodeId, SelectError> {
            Ok(NodeId(99))
        }
    }
    let mut belt = Belt::new(cfg(), LineSampler, LineProp, Stale, Reach(1e9)).unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    assert!(
        matches!(err, PlanError::UnknownNode { nodes: 1, .. }),
        "{err}"
    );

    // Nearest-L2 on observations with no entries.
    struct Nothing;
    impl Propagator<[f32; 0], f32> for Nothing {
        fn propagate(
            &mut self,
            _: &[f32; 0],
            _: &f32,
            _: u32,
            _: &mut PlanRng,
        ) -> Result<Edge<[f32; 0]>, BoxError> {
            Ok(Edge::end_only([]))
        }
    }
    struct Never;
    impl SuccessDetector<[f32; 0]> for Never {
        type Progress = ();
        fn start(&self, _: &[f32; 0]) {}
        fn advance(&self, _: &(), _: &[f32; 0], _: &[[f32; 0]]) {}
        fn is_success(&self, _: &()) -> bool {
            false
        }
    }
    let mut belt = Belt::new(cfg(), LineSampler, Nothing, NearestL2::new(), Never).unwrap();
    let err = belt.plan([], &mut PlanRng::seed_from_u64(0)).unwrap_err();
    let source = std::error::Error::source(&err).map(|s| s.to_string());
    assert!(
        source.is_some_and(|s| s.contains("at least one entry")),
        "{err}"
    );

    // A temporal distance with NaN probabilities, and one whose clear() forgets nothing.
    #[derive(Default)]
    struct NanTdc(usize);
    impl TemporalDistance for NanTdc {
        fn clear(&mut self) {
            self.0 = 0;
        }
        fn insert(&mut self, _: &[f32]) -> Result<(), BoxError> {
            self.0 += 1;
            Ok(())
        }
        fn len(&self) -> usize {
            self.0
        }
        fn predict(&self, _: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
            out.iter_mut().for_each(|o| *o = [f32::NAN; NUM_BINS]);
            Ok(())
        }
    }
    let tdc = TdcCutoff::new(NanTdc::default(), 64.0).unwrap();
    let mut belt = Belt::new(cfg(), GoalOnLine, TowardsGoal, tdc, Reach(1e9)).unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    let source = std::error::Error::source(&err).map(|s| s.to_string());
    assert!(source.is_some_and(|s| s.contains("not finite")), "{err}");

    struct Forgetful(ExactLine);
    impl TemporalDistance for Forgetful {
        fn clear(&mut self) {}
        fn insert(&mut self, o: &[f32]) -> Result<(), BoxError> {
            self.0.insert(o)
        }
        fn len(&self) -> usize {
            self.0.len()
        }
        fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
            self.0.predict(goal, out)
        }
    }
    let tdc = TdcCutoff::new(Forgetful(ExactLine::default()), 64.0).unwrap();
    let mut belt = Belt::new(cfg(), GoalOnLine, TowardsGoal, tdc, Reach(1e9)).unwrap();
    belt.plan([0.0], &mut PlanRng::seed_from_u64(0)).unwrap();
    let err = belt
        .plan([0.0], &mut PlanRng::seed_from_u64(0))
        .unwrap_err();
    let source = std::error::Error::source(&err).map(|s| s.to_string());
    assert!(source.is_some_and(|s| s.contains("clear()")), "{err}");

    // A time budget past what the clock can hold is no deadline.
    let cfg = PlannerConfig {
        samples: 5,
        time_budget: Some(std::time::Duration::MAX),
        ..PlannerConfig::default()
    };
    let mut belt = Belt::new(cfg, LineSampler, LineProp, Uniform::new(), Reach(1e9)).unwrap();
    let r = belt.plan([0.0], &mut PlanRng::seed_from_u64(0)).unwrap();
    assert_eq!(r.stats.iterations, 5);
}
