//! The recipe of docs/extending.md ("Learned components for your environment") done end to
//! end for an environment that is not the playground: the guide's point robot lighting three
//! pads in order. Its play is recorded with `PlayWriter` under a layout of its own; a GCBC is
//! trained on it; D_π is collected with that policy in the robot's simulator and written with
//! `RolloutWriter`; the TDC is trained on play and D_π, the task model on D_π. BELT then plans
//! with the learned TDC's cutoff rule and the learned policy as its local policy, through the
//! simulator and through the task model, and every plan found is executed nine times by the
//! policy and judged by the detector.

use std::ops::ControlFlow;
use std::path::Path;

use belt_core::{
    Belt, BoxError, Edge, PlanRng, PlannerConfig, Propagator, Selector, SuccessDetector,
    TaskSampler, TdcCutoff, Uniform, check_trajectory,
};
use belt_learn::{
    Actor, Arch, DynamicsConfig, LayoutInfo, PlayData, PlayMeta, PlayWriter, Policy, RolloutData,
    RolloutInfo, RolloutSidecar, RolloutWriter, Sampling, TaskModel, Tdc, TdcConfig, TrainConfig,
    configure_sampling, tdc_check, train_policy, train_task_model, train_tdc,
};
use rand::{Rng, SeedableRng};

/// `[x, y, lit]`: the position and how many pads are lit (in order; they stay lit).
type State = [f32; 3];

const PADS: [[f32; 2]; 3] = [[0.15, 0.15], [0.85, 0.85], [0.15, 0.85]];
const PAD_RADIUS: f32 = 0.1;
/// The largest move per axis and control step: the table is 100 steps across.
const SPEED: f32 = 0.01;

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The simulator's control step: the action moves the robot (clamped to the bounds and the
/// table), and the next pad lights when the robot is on it.
fn step(x: State, action: &[f32]) -> State {
    let mut next = x;
    for i in 0..2 {
        next[i] = (x[i] + action[i].clamp(-SPEED, SPEED)).clamp(0.0, 1.0);
    }
    let lit = next[2] as usize;
    if lit < PADS.len() && dist([next[0], next[1]], PADS[lit]) < PAD_RADIUS {
        next[2] += 1.0;
    }
    next
}

/// The pad world's state layout, which every checkpoint trained on its data records.
fn layout() -> LayoutInfo {
    LayoutInfo {
        version: 1,
        hash: "00000000000ad5a1".into(),
        names: vec!["x".into(), "y".into(), "lit".into()],
    }
}

/// Play: a scripted operator heading for random targets at up to full speed, with noise,
/// and waiting at each until the next is drawn (2% a step); episodes start at random
/// positions with random pads lit.
fn record_play(dir: &Path, episodes: usize, steps: usize, seed: u64) {
    let meta = PlayMeta {
        layout: layout(),
        action_low: vec![-SPEED; 2],
        action_high: vec![SPEED; 2],
        env_version: "pads-test".into(),
        seed,
        control_hz: 10.0,
        generator: None,
    };
    let mut rng = PlanRng::seed_from_u64(seed);
    let mut w = PlayWriter::create(dir, meta).unwrap();
    for _ in 0..episodes {
        w.begin_episode();
        let mut x: State = [rng.random(), rng.random(), rng.random_range(0..=3) as f32];
        let mut target = [x[0], x[1]];
        for _ in 0..steps {
            if rng.random::<f32>() < 0.02 {
                target = [rng.random(), rng.random()];
            }
            let a: Vec<f32> = (0..2)
                .map(|i| {
                    let noise = rng.random_range(-0.001..0.001);
                    ((target[i] - x[i]) * 0.5 + noise).clamp(-SPEED, SPEED)
                })
                .collect();
            w.push_step(&x, &a).unwrap();
            x = step(x, &a);
        }
    }
    w.finish().unwrap();
}

/// One rollout of the learned policy in the simulator, through an `Actor` (one per rollout,
/// as belt-eval's are): the states after the start and the actions, row-major.
fn roll(
    policy: &Policy,
    from: State,
    goal: &State,
    steps: u32,
    rng: &mut PlanRng,
) -> (Vec<State>, Vec<f32>) {
    let mut actor = Actor::new();
    let (mut x, mut a) = (from, [0f32; 2]);
    let mut actions = Vec::new();
    let states = (0..steps)
        .map(|_| {
            actor.act(policy, &x, goal, &[], rng, &mut a).unwrap();
            actions.extend(a);
            x = step(x, &a);
            x
        })
        .collect();
    (states, actions)
}

struct Sim<'a>(&'a Policy);

impl Propagator<State, State> for Sim<'_> {
    fn propagate(
        &mut self,
        from: &State,
        goal: &State,
        steps: u32,
        rng: &mut PlanRng,
    ) -> Result<Edge<State>, BoxError> {
        Ok(Edge::trajectory(roll(self.0, *from, goal, steps, rng).0))
    }
}

/// D_π: rollouts of the policy from play states towards the play state 32-96 steps ahead in
/// the same episode, for T ∈ {32, 64, 96} steps, written as a rollout folder. Returns the
/// rollouts' end states, BELT's goal samples.
fn collect_rollouts(
    policy: &Policy,
    play: &PlayData,
    dir: &Path,
    rollouts: usize,
    seed: u64,
) -> Vec<State> {
    let info = RolloutSidecar {
        format_version: 1,
        rollouts: 0,
        latent_dim: 0,
        source_data_hash: play.sidecar.data_hash.clone(),
        policy_weights_hash: policy.config().weights_hash.clone(),
        seed,
        start_mode: "play state".into(),
        any_goal_fraction: Some(0.0),
        horizons: Some(vec![32, 64, 96]),
        goal_ahead: Some([32, 96]),
        data_hash: String::new(),
    };
    let mut w = RolloutWriter::create(dir, play.sidecar.meta.clone(), info).unwrap();
    let mut rng = PlanRng::seed_from_u64(seed);
    let mut ends = Vec::new();
    while ends.len() < rollouts {
        let episode = &play.episodes[rng.random_range(0..play.episodes.len())];
        let ahead = rng.random_range(32..=96);
        if episode.len() <= ahead {
            continue;
        }
        let row = rng.random_range(episode.start..episode.end - ahead);
        let goal_row = row + ahead;
        let start: State = play.state(row).try_into().unwrap();
        let goal: State = play.state(goal_row).try_into().unwrap();
        let horizon = [32, 64, 96][rng.random_range(0..3)];
        let (path, actions) = roll(policy, start, &goal, horizon, &mut rng);
        let mut states = start.to_vec();
        states.extend(path.iter().flatten());
        let info = RolloutInfo {
            play_row: row as u32,
            goal_row: goal_row as u32,
            horizon,
            goal: goal.to_vec(),
            z: Vec::new(),
        };
        w.push_rollout(info, &states, &actions).unwrap();
        ends.push(*path.last().unwrap());
    }
    w.finish().unwrap();
    ends
}

struct Goals(Vec<State>);

impl TaskSampler for Goals {
    type Task = State;

    fn sample(&mut self, rng: &mut PlanRng) -> State {
        self.0[rng.random_range(0..self.0.len())]
    }

    fn goal<'a>(&self, task: &'a State) -> Option<&'a [f32]> {
        Some(task)
    }
}

/// The task model as a propagator: one jump to the edge's end.
struct Jump(TaskModel);

impl Propagator<State, State> for Jump {
    fn propagate(
        &mut self,
        from: &State,
        goal: &State,
        steps: u32,
        _rng: &mut PlanRng,
    ) -> Result<Edge<State>, BoxError> {
        let mut end = [0f32; 3];
        self.0.predict(from, goal, &[], steps, &mut end)?;
        Ok(Edge::end_only(end))
    }
}

/// Success: all three pads lit, read from the lights as the playground's detectors read the
/// objects' states, so that it works on a task model's predicted end states too (which round
/// to the nearest count). The lights only ever light in order, so progress is their count.
struct PadsLit;

impl SuccessDetector<State> for PadsLit {
    type Progress = usize;

    fn start(&self, root: &State) -> usize {
        lit(root)
    }

    fn advance(&self, done: &usize, _prev: &State, states: &[State]) -> usize {
        states.iter().map(lit).fold(*done, usize::max)
    }

    fn is_success(&self, done: &usize) -> bool {
        *done == PADS.len()
    }

    fn score(&self, done: &usize) -> f64 {
        *done as f64 / PADS.len() as f64
    }
}

fn lit(x: &State) -> usize {
    x[2].round().clamp(0.0, PADS.len() as f32) as usize
}

fn go<T>() -> impl FnMut(&T) -> ControlFlow<()> {
    |_| ControlFlow::Continue(())
}

fn gcbc_config() -> TrainConfig {
    TrainConfig {
        arch: Arch::Gcbc,
        hidden: 64,
        mixtures: 3,
        window_min: 8,
        window_max: 48,
        batch: 32,
        steps: 3_000,
        lr: 3e-3,
        seed: 1,
        ..TrainConfig::default()
    }
}

fn tdc_config() -> TdcConfig {
    TdcConfig {
        hidden: 64,
        layers: 1,
        embed: 16,
        pair_hidden: 32,
        batch: 128,
        steps: 5_000,
        lr: 3e-3,
        seed: 1,
        ..TdcConfig::default()
    }
}

fn task_model_config() -> DynamicsConfig {
    DynamicsConfig {
        hidden: 64,
        layers: 2,
        components: 3,
        batch: 64,
        steps: 3_000,
        lr: 3e-3,
        seed: 1,
        ..DynamicsConfig::default()
    }
}

/// What one propagator and selector did over the plan seeds.
#[derive(Debug, Clone, Copy)]
struct Row {
    /// Plans found.
    found: u64,
    /// Executions of the found plans that the detector accepts.
    successes: u64,
}

const SEEDS: u64 = 8;
/// Executions per found plan, as in the paper.
const REPLAYS: u64 = 9;

/// Plans from the table's centre for each seed, then executes each plan found `REPLAYS` times
/// with the policy in the simulator (its goals and durations, fresh noise).
fn plan_and_replay<P: Propagator<State, State>>(
    policy: &Policy,
    goals: &[State],
    propagator: impl Fn() -> P,
    selector: impl Fn() -> Box<dyn Selector>,
) -> Row {
    let start = [0.5, 0.5, 0.0];
    let mut row = Row {
        found: 0,
        successes: 0,
    };
    for seed in 0..SEEDS {
        let config = PlannerConfig::default();
        let goals = Goals(goals.to_vec());
        let mut belt = Belt::new(config, goals, propagator(), selector(), PadsLit).unwrap();
        let plan = belt.plan(start, &mut PlanRng::seed_from_u64(seed)).unwrap();
        if !plan.solved() {
            continue;
        }
        row.found += 1;
        let mut rng = PlanRng::seed_from_u64(1_000 + seed);
        for _ in 0..REPLAYS {
            let mut trajectory = vec![start];
            for (goal, &steps) in plan.solution.tasks.iter().zip(&plan.solution.durations) {
                let from = *trajectory.last().unwrap();
                trajectory.extend(roll(policy, from, goal, steps, &mut rng).0);
            }
            row.successes += u64::from(check_trajectory(&PadsLit, &trajectory));
        }
    }
    row
}

#[test]
fn belt_plans_with_networks_learned_on_another_environment() {
    let t0 = std::time::Instant::now();
    let tmp = tempfile::tempdir().unwrap();
    let play_dir = tmp.path().join("play");
    record_play(&play_dir, 40, 1_000, 3);
    let play = PlayData::load(&play_dir).unwrap();

    let report = train_policy(&gcbc_config(), &play_dir, tmp.path().join("gcbc"), go()).unwrap();
    // As the shipped policies do, draw actions with a quarter of the learned noise.
    configure_sampling(&report.policy_dir, Sampling { noise_scale: 0.25 }).unwrap();
    let policy = Policy::load_for_layout(&report.policy_dir, &layout()).unwrap();

    let rollouts = tmp.path().join("rollouts");
    let goals = collect_rollouts(&policy, &play, &rollouts, 5_000, 5);

    let d_pi = RolloutData::load(&rollouts).unwrap();
    let (mut asked, mut lights) = (0, 0);
    for (episode, info) in d_pi.play.episodes.iter().zip(&d_pi.infos) {
        let start: State = d_pi.play.state(episode.start).try_into().unwrap();
        let end: State = d_pi.play.state(episode.end - 1).try_into().unwrap();
        asked += usize::from(info.goal[2] > start[2]);
        lights += usize::from(end[2] > start[2]);
    }
    eprintln!(
        "D_π: {:.1}% of the rollouts head for a goal with more pads lit, {:.1}% light one",
        100.0 * asked as f64 / goals.len() as f64,
        100.0 * lights as f64 / goals.len() as f64
    );

    let dirs = [play_dir.as_path(), rollouts.as_path()];
    let tdc_dir = train_tdc(&tdc_config(), &dirs, &tmp.path().join("tdc"), go())
        .unwrap()
        .tdc_dir;
    let check = tdc_check(&tdc_dir, &dirs, 2_000, 1).unwrap();
    eprintln!(
        "held-out TDC: accuracy {:.3}, within one bin {:.3}",
        check.accuracy, check.within_one
    );
    // Chance is 0.1.
    assert!(check.accuracy > 0.2, "{check:?}");
    let task_dir = train_task_model(
        &task_model_config(),
        &rollouts,
        &tmp.path().join("tm"),
        go(),
    )
    .unwrap()
    .model_dir;
    let task_model = TaskModel::load_for_layout(&task_dir, &layout()).unwrap();
    eprintln!("trained in {:?}", t0.elapsed());
    let tdc = || -> Box<dyn Selector> {
        let tdc = Tdc::load_for_layout(&tdc_dir, &layout()).unwrap();
        Box::new(TdcCutoff::new(tdc, 64.0).unwrap())
    };
    let uniform = || -> Box<dyn Selector> { Box::new(Uniform::new()) };
    let sim = || Sim(&policy);
    let jump = || Jump(task_model.clone());
    let rows = [
        ("sim, tdc64", plan_and_replay(&policy, &goals, sim, tdc)),
        (
            "sim, uniform",
            plan_and_replay(&policy, &goals, sim, uniform),
        ),
        (
            "task model, tdc64",
            plan_and_replay(&policy, &goals, jump, tdc),
        ),
        (
            "task model, uniform",
            plan_and_replay(&policy, &goals, jump, uniform),
        ),
    ];
    for (name, row) in rows {
        eprintln!(
            "{name}: {} of {SEEDS} plans found, {} of their {} executions succeed",
            row.found,
            row.successes,
            row.found * REPLAYS
        );
    }
    eprintln!("whole test {:?}", t0.elapsed());
    // Through the simulator, the learned cutoff rule finds plans, and most of their
    // executions succeed; uniform selection finds fewer.
    let sim_tdc = rows[0].1;
    assert!(sim_tdc.found >= 6, "{rows:?}");
    assert!(2 * sim_tdc.successes > sim_tdc.found * REPLAYS, "{rows:?}");
    assert!(rows[1].1.found < sim_tdc.found, "{rows:?}");
    // The task model's plans are found (asserted) but, as on the playground, seldom replay
    // (printed, not asserted): the planner pairs nodes with goals that have more pads lit
    // from places where D_π rarely starts such a rollout, and the model predicts the goal's
    // lights there.
    assert!(rows[2].1.found >= 1, "{rows:?}");
}
