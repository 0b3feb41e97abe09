//! The pad world: a small environment that is not the playground, with BELT's whole learned
//! recipe run on it in seconds (docs/extending.md, "Learned components for your
//! environment").
//!
//! A point robot on a unit table lights three pads by touching them in order; a pad stays
//! lit. The state is `[x, y, lit]`, the action a move of at most [`SPEED`] per axis and
//! control step (the table is 100 steps across). [`run`] records scripted play, trains a
//! GCBC on it, collects D_π with that policy, trains a TDC and a task model, and plans with
//! BELT through the simulator and through the task model, executing every plan found with
//! the policy. `crates/learn/tests/own_environment.rs` asserts what it gives, and the
//! `pad_world` example runs it with other settings: a laboratory for the learned models'
//! failure modes that the MuJoCo playground takes hours of data to show.

use std::ops::ControlFlow;
use std::path::Path;

use belt_core::{
    Belt, BoxError, Edge, PlanRng, PlannerConfig, Propagator, Selector, SuccessDetector,
    TaskSampler, TdcCutoff, Uniform, check_trajectory,
};
use rand::{Rng, SeedableRng};

use crate::data::{
    LayoutInfo, PlayData, PlayMeta, PlaySidecar, PlayWriter, RolloutData, RolloutInfo,
    RolloutSidecar, RolloutWriter,
};
use crate::dynamics::{DynamicsConfig, DynamicsScratch, TaskModel, train_task_model};
use crate::error::{LearnError, Result};
use crate::model::Arch;
use crate::policy::{Actor, Policy};
use crate::tdc::{Tdc, TdcConfig, tdc_check, train_tdc};
use crate::train::{TrainConfig, TrainProgress, train_policy};
use crate::{Sampling, configure_sampling};

/// A state: the robot's position and how many pads are lit.
pub type State = [f32; 3];

/// The pads' centres, in the order they light.
pub const PADS: [[f32; 2]; 3] = [[0.15, 0.15], [0.85, 0.85], [0.15, 0.85]];
/// A pad lights when the robot is nearer its centre than this, by default.
pub const PAD_RADIUS: f32 = 0.1;
/// The largest move per axis and control step.
pub const SPEED: f32 = 0.01;
/// Where every plan starts: the table's centre, no pad lit.
pub const START: State = [0.5, 0.5, 0.0];

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The pad world's state layout, which every checkpoint trained on its data records.
pub fn layout() -> LayoutInfo {
    LayoutInfo {
        version: 1,
        hash: "00000000000ad5a1".into(),
        names: vec!["x".into(), "y".into(), "lit".into()],
    }
}

/// The number of pads lit in a state (a task model's prediction rounds to the nearest).
pub fn lit(x: &State) -> usize {
    x[2].round().clamp(0.0, PADS.len() as f32) as usize
}

/// What can differ between pad worlds: the pads' size. Smaller pads are harder for a policy
/// to touch on its way to a goal, so fewer of BELT's edges do the next task.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct World {
    /// A pad lights when the robot is nearer its centre than this.
    pub pad_radius: f32,
}

impl Default for World {
    fn default() -> Self {
        Self {
            pad_radius: PAD_RADIUS,
        }
    }
}

impl World {
    /// Check the world: the pads must have a positive radius and not cover each other.
    pub fn validate(&self) -> Result<()> {
        if !(self.pad_radius > 0.0 && self.pad_radius <= 0.3) {
            return Err(LearnError::Config(format!(
                "pad_radius must be in (0, 0.3] (the pads are 0.7 apart), got {}",
                self.pad_radius
            )));
        }
        Ok(())
    }

    /// The simulator's control step: the action moves the robot (clamped to the bounds and
    /// the table), and the next pad lights when the robot is on it.
    pub fn step(&self, x: State, action: &[f32]) -> State {
        let mut next = x;
        for i in 0..2 {
            next[i] = (x[i] + action[i].clamp(-SPEED, SPEED)).clamp(0.0, 1.0);
        }
        let done = next[2] as usize;
        if done < PADS.len() && dist([next[0], next[1]], PADS[done]) < self.pad_radius {
            next[2] += 1.0;
        }
        next
    }
}

/// Records play into `dir`: a scripted operator heading for random targets at up to full
/// speed, with noise, and waiting at each until the next is drawn (2% a step); episodes start
/// at random positions with random pads lit.
pub fn record_play(
    world: &World,
    dir: &Path,
    episodes: usize,
    steps: usize,
    seed: u64,
) -> Result<PlaySidecar> {
    let meta = PlayMeta {
        layout: layout(),
        action_low: vec![-SPEED; 2],
        action_high: vec![SPEED; 2],
        env_version: "pad-world-1".into(),
        seed,
        control_hz: 10.0,
        generator: Some(serde_json::json!({ "pad_radius": world.pad_radius })),
    };
    let mut rng = PlanRng::seed_from_u64(seed);
    let mut w = PlayWriter::create(dir, meta)?;
    for _ in 0..episodes {
        w.begin_episode();
        let mut x: State = [rng.random(), rng.random(), rng.random_range(0..=3) as f32];
        let mut target = [x[0], x[1]];
        for _ in 0..steps {
            if rng.random::<f32>() < 0.02 {
                target = [rng.random(), rng.random()];
            }
            let a: [f32; 2] = std::array::from_fn(|i| {
                let noise = rng.random_range(-0.001..0.001);
                ((target[i] - x[i]) * 0.5 + noise).clamp(-SPEED, SPEED)
            });
            w.push_step(&x, &a)?;
            x = world.step(x, &a);
        }
    }
    w.finish()
}

/// One rollout of a policy (a GCBC: no latent) in the simulator, through an [`Actor`]: the
/// states after the start and the actions, row-major.
pub fn roll(
    world: &World,
    policy: &Policy,
    from: State,
    goal: &State,
    steps: u32,
    rng: &mut PlanRng,
) -> Result<(Vec<State>, Vec<f32>)> {
    let mut actor = Actor::new();
    let (mut x, mut a) = (from, [0f32; 2]);
    let mut states = Vec::with_capacity(steps as usize);
    let mut actions = Vec::with_capacity(2 * steps as usize);
    for _ in 0..steps {
        actor.act(policy, &x, goal, &[], rng, &mut a)?;
        actions.extend(a);
        x = world.step(x, &a);
        states.push(x);
    }
    Ok((states, actions))
}

/// How D_π is collected.
#[derive(Debug, Clone)]
pub struct RolloutSettings {
    /// Rollouts.
    pub count: usize,
    /// Fraction whose goal is any play row instead of one 32-96 steps ahead of the start in
    /// the same episode (as `belt rollouts --any-goal-fraction`).
    pub any_goal_fraction: f64,
    /// Seed of the collection.
    pub seed: u64,
}

impl RolloutSettings {
    /// Check the settings.
    pub fn validate(&self) -> Result<()> {
        if self.count == 0 {
            return Err(LearnError::Config(
                "the rollout count is 0; give at least one rollout".into(),
            ));
        }
        if !(0.0..=1.0).contains(&self.any_goal_fraction) {
            return Err(LearnError::Config(format!(
                "any_goal_fraction must be in [0, 1], got {}",
                self.any_goal_fraction
            )));
        }
        Ok(())
    }
}

/// D_π: rollouts of `policy` from play states towards the play state 32-96 steps ahead in the
/// same episode (or, for `any_goal_fraction` of them, any play row), for T ∈ {32, 64, 96}
/// steps, written to `dir` as a rollout folder. Returns the rollouts' end states, BELT's goal
/// samples.
pub fn collect_rollouts(
    world: &World,
    policy: &Policy,
    play: &PlayData,
    dir: &Path,
    settings: &RolloutSettings,
) -> Result<Vec<State>> {
    settings.validate()?;
    if !play.episodes.iter().any(|e| e.len() > 96) {
        return Err(LearnError::Config(
            "the play data has no episode longer than 96 steps to draw D_π's starts and goals from"
                .into(),
        ));
    }
    let info = RolloutSidecar {
        format_version: 1,
        rollouts: 0,
        latent_dim: 0,
        source_data_hash: play.sidecar.data_hash.clone(),
        policy_weights_hash: policy.config().weights_hash.clone(),
        seed: settings.seed,
        start_mode: "play state".into(),
        any_goal_fraction: Some(settings.any_goal_fraction),
        horizons: Some(vec![32, 64, 96]),
        goal_ahead: Some([32, 96]),
        reset_start_fraction: None,
        data_hash: String::new(),
    };
    let mut w = RolloutWriter::create(dir, play.sidecar.meta.clone(), info)?;
    let mut rng = PlanRng::seed_from_u64(settings.seed);
    let mut ends = Vec::with_capacity(settings.count);
    while ends.len() < settings.count {
        let episode = &play.episodes[rng.random_range(0..play.episodes.len())];
        let ahead = rng.random_range(32..=96);
        if episode.len() <= ahead {
            continue;
        }
        let row = rng.random_range(episode.start..episode.end - ahead);
        let goal_row = if rng.random::<f64>() < settings.any_goal_fraction {
            rng.random_range(0..play.rows())
        } else {
            row + ahead
        };
        let start = state_of(play, row)?;
        let goal = state_of(play, goal_row)?;
        let horizon = [32, 64, 96][rng.random_range(0..3)];
        let (path, actions) = roll(world, policy, start, &goal, horizon, &mut rng)?;
        let mut states = start.to_vec();
        states.extend(path.iter().flatten());
        let info = RolloutInfo {
            play_row: row as u32,
            goal_row: goal_row as u32,
            horizon,
            goal: goal.to_vec(),
            z: Vec::new(),
        };
        w.push_rollout(info, &states, &actions)?;
        ends.push(*path.last().expect("a horizon is at least 32 steps"));
    }
    w.finish()?;
    Ok(ends)
}

fn state_of(play: &PlayData, row: usize) -> Result<State> {
    play.state(row).try_into().map_err(|_| LearnError::Shape {
        what: "pad world state".into(),
        expected: "3".into(),
        actual: play.state_dim().to_string(),
    })
}

/// BELT's task sampler over D_π's end states.
#[derive(Debug, Clone)]
pub struct Goals(pub Vec<State>);

impl TaskSampler for Goals {
    type Task = State;

    fn sample(&mut self, rng: &mut PlanRng) -> State {
        self.0[rng.random_range(0..self.0.len())]
    }

    fn goal<'a>(&self, task: &'a State) -> Option<&'a [f32]> {
        Some(task)
    }
}

/// The policy in the simulator as a propagator: every state returned.
pub struct Sim<'a> {
    /// The world the policy acts in.
    pub world: World,
    /// The policy.
    pub policy: &'a Policy,
}

impl Propagator<State, State> for Sim<'_> {
    fn propagate(
        &mut self,
        from: &State,
        goal: &State,
        steps: u32,
        rng: &mut PlanRng,
    ) -> std::result::Result<Edge<State>, BoxError> {
        let (states, _) = roll(&self.world, self.policy, *from, goal, steps, rng)?;
        Ok(Edge::trajectory(states))
    }
}

/// The task model as a propagator: one jump to the edge's end.
pub struct Jump<'a> {
    model: &'a TaskModel,
    scratch: DynamicsScratch,
}

impl<'a> Jump<'a> {
    /// Edges predicted by `model`.
    pub fn new(model: &'a TaskModel) -> Self {
        Self {
            model,
            scratch: DynamicsScratch::default(),
        }
    }
}

impl Propagator<State, State> for Jump<'_> {
    fn propagate(
        &mut self,
        from: &State,
        goal: &State,
        steps: u32,
        _rng: &mut PlanRng,
    ) -> std::result::Result<Edge<State>, BoxError> {
        let mut end = [0f32; 3];
        self.model
            .predict_with(from, goal, &[], steps, &mut self.scratch, &mut end)?;
        Ok(Edge::end_only(end))
    }
}

/// Success: all three pads lit, read from the lights as the playground's detectors read the
/// objects' states, so that it works on a task model's predicted end states too. The lights
/// only ever light in order, so progress is their count.
#[derive(Debug, Clone, Copy)]
pub struct PadsLit;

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

/// What one propagator and selector did over the plan seeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Row {
    /// Plans found.
    pub found: u64,
    /// Executions of the found plans that the detector accepts.
    pub successes: u64,
    /// Executions run (`replays` per plan found).
    pub executions: u64,
}

/// Plans from [`START`] with each of `seeds` plan seeds at the paper's settings (2500
/// samples, T ∈ {32, 64, 96}), then executes each plan found `replays` times with the policy
/// in the simulator (its goals and durations, fresh noise).
pub fn plan_and_replay<P: Propagator<State, State>>(
    world: &World,
    policy: &Policy,
    goals: &[State],
    mut propagator: impl FnMut() -> P,
    mut selector: impl FnMut() -> std::result::Result<Box<dyn Selector>, BoxError>,
    seeds: u64,
    replays: u64,
) -> std::result::Result<Row, BoxError> {
    let mut row = Row {
        found: 0,
        successes: 0,
        executions: 0,
    };
    for seed in 0..seeds {
        let config = PlannerConfig::default();
        let goals = Goals(goals.to_vec());
        let mut belt = Belt::new(config, goals, propagator(), selector()?, PadsLit)?;
        let plan = belt.plan(START, &mut PlanRng::seed_from_u64(seed))?;
        if !plan.solved() {
            continue;
        }
        row.found += 1;
        let mut rng = PlanRng::seed_from_u64(1_000 + seed);
        for _ in 0..replays {
            let mut trajectory = vec![START];
            for (goal, &steps) in plan.solution.tasks.iter().zip(&plan.solution.durations) {
                let from = *trajectory.last().expect("starts with START");
                trajectory.extend(roll(world, policy, from, goal, steps, &mut rng)?.0);
            }
            row.executions += 1;
            row.successes += u64::from(check_trajectory(&PadsLit, &trajectory));
        }
    }
    Ok(row)
}

/// Settings of [`run`].
#[derive(Debug, Clone)]
pub struct LabConfig {
    /// The world.
    pub world: World,
    /// Play episodes (of `play_steps` steps each).
    pub play_episodes: usize,
    /// Steps per play episode.
    pub play_steps: usize,
    /// The GCBC's training.
    pub gcbc: TrainConfig,
    /// The noise scale the GCBC draws actions with (the shipped policies use 0.25).
    pub noise_scale: f32,
    /// D_π.
    pub rollouts: RolloutSettings,
    /// Whether the TDC is trained on play as well as D_π (as the project's) or on D_π alone.
    pub tdc_on_play: bool,
    /// The TDC's training.
    pub tdc: TdcConfig,
    /// The task model's training.
    pub task_model: DynamicsConfig,
    /// The TDC cutoff in control steps.
    pub d_cutoff: f64,
    /// Plan seeds per row.
    pub seeds: u64,
    /// Executions per plan found.
    pub replays: u64,
}

impl Default for LabConfig {
    /// The settings `crates/learn/tests/own_environment.rs` asserts on.
    fn default() -> Self {
        Self {
            world: World::default(),
            play_episodes: 40,
            play_steps: 1_000,
            gcbc: TrainConfig {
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
            },
            noise_scale: 0.25,
            rollouts: RolloutSettings {
                count: 5_000,
                any_goal_fraction: 0.0,
                seed: 5,
            },
            tdc_on_play: true,
            tdc: TdcConfig {
                hidden: 64,
                layers: 1,
                embed: 16,
                pair_hidden: 32,
                batch: 128,
                steps: 5_000,
                lr: 3e-3,
                seed: 1,
                ..TdcConfig::default()
            },
            task_model: DynamicsConfig {
                hidden: 64,
                layers: 2,
                components: 3,
                batch: 64,
                steps: 3_000,
                lr: 3e-3,
                seed: 1,
                ..DynamicsConfig::default()
            },
            d_cutoff: 64.0,
            seeds: 8,
            replays: 9,
        }
    }
}

impl LabConfig {
    /// Check what the lab's own settings decide before anything is trained (the training
    /// configurations are checked by their trainers).
    pub fn validate(&self) -> Result<()> {
        self.world.validate()?;
        self.rollouts.validate()?;
        if self.play_episodes == 0 || self.play_steps <= 96 {
            return Err(LearnError::Config(format!(
                "play of {} episodes of {} steps is too little: D_π draws a start and a goal up \
                 to 96 steps ahead in one episode, so give at least one episode of more than \
                 96 steps",
                self.play_episodes, self.play_steps
            )));
        }
        if !(self.d_cutoff.is_finite() && self.d_cutoff > 0.0) {
            return Err(LearnError::Config(format!(
                "d_cutoff must be a positive number of control steps, got {}",
                self.d_cutoff
            )));
        }
        if self.seeds == 0 || self.replays == 0 {
            return Err(LearnError::Config(format!(
                "seeds ({}) and replays ({}) must both be at least 1",
                self.seeds, self.replays
            )));
        }
        if !(self.noise_scale.is_finite() && self.noise_scale >= 0.0) {
            return Err(LearnError::Config(format!(
                "noise_scale must be 0 or more, got {}",
                self.noise_scale
            )));
        }
        Ok(())
    }
}

/// What [`run`] measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LabReport {
    /// Share of D_π's rollouts whose goal has more pads lit than their start.
    pub d_pi_asked: f64,
    /// Share of D_π's rollouts that light a pad.
    pub d_pi_lit: f64,
    /// The TDC's held-out accuracy over the ten classes (chance 0.1).
    pub tdc_accuracy: f64,
    /// The TDC's held-out share within one class.
    pub tdc_within_one: f64,
    /// Simulator, TDC cutoff.
    pub sim_tdc: Row,
    /// Simulator, uniform selection.
    pub sim_uniform: Row,
    /// Task model, TDC cutoff.
    pub task_tdc: Row,
    /// Task model, uniform selection.
    pub task_uniform: Row,
}

fn go(_: &TrainProgress) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// The whole recipe in `work` (an empty folder it writes play, runs and D_π into): record
/// play, train the GCBC, collect D_π, train the TDC and the task model, and plan and execute
/// with each propagator and selector.
pub fn run(cfg: &LabConfig, work: &Path) -> std::result::Result<LabReport, BoxError> {
    cfg.validate()?;
    let play_dir = work.join("play");
    let world = &cfg.world;
    record_play(world, &play_dir, cfg.play_episodes, cfg.play_steps, 3)?;
    let play = PlayData::load(&play_dir)?;

    let report = train_policy(&cfg.gcbc, &play_dir, work.join("gcbc"), go)?;
    configure_sampling(
        &report.policy_dir,
        Sampling {
            noise_scale: cfg.noise_scale,
        },
    )?;
    let policy = Policy::load_for_layout(&report.policy_dir, &layout())?;

    let rollouts = work.join("rollouts");
    let goals = collect_rollouts(world, &policy, &play, &rollouts, &cfg.rollouts)?;
    let d_pi = RolloutData::load(&rollouts)?;
    let (mut asked, mut lights) = (0usize, 0usize);
    for (episode, info) in d_pi.play.episodes.iter().zip(&d_pi.infos) {
        let start = state_of(&d_pi.play, episode.start)?;
        let end = state_of(&d_pi.play, episode.end - 1)?;
        asked += usize::from(info.goal[2] > start[2]);
        lights += usize::from(end[2] > start[2]);
    }

    let tdc_data: Vec<&Path> = if cfg.tdc_on_play {
        vec![play_dir.as_path(), rollouts.as_path()]
    } else {
        vec![rollouts.as_path()]
    };
    let tdc_dir = train_tdc(&cfg.tdc, &tdc_data, &work.join("tdc"), go)?.tdc_dir;
    let check = tdc_check(&tdc_dir, &tdc_data, 2_000, 1)?;
    let task_dir = train_task_model(&cfg.task_model, &rollouts, &work.join("tm"), go)?.model_dir;
    let task_model = TaskModel::load_for_layout(&task_dir, &layout())?;

    let tdc_model = Tdc::load_for_layout(&tdc_dir, &layout())?;
    let tdc = || -> std::result::Result<Box<dyn Selector>, BoxError> {
        Ok(Box::new(TdcCutoff::new(tdc_model.clone(), cfg.d_cutoff)?))
    };
    let uniform =
        || -> std::result::Result<Box<dyn Selector>, BoxError> { Ok(Box::new(Uniform::new())) };
    let sim = || Sim {
        world: *world,
        policy: &policy,
    };
    let jump = || Jump::new(&task_model);
    let (seeds, replays) = (cfg.seeds, cfg.replays);
    Ok(LabReport {
        d_pi_asked: asked as f64 / goals.len() as f64,
        d_pi_lit: lights as f64 / goals.len() as f64,
        tdc_accuracy: check.accuracy,
        tdc_within_one: check.within_one,
        sim_tdc: plan_and_replay(world, &policy, &goals, sim, tdc, seeds, replays)?,
        sim_uniform: plan_and_replay(world, &policy, &goals, sim, uniform, seeds, replays)?,
        task_tdc: plan_and_replay(world, &policy, &goals, jump, tdc, seeds, replays)?,
        task_uniform: plan_and_replay(world, &policy, &goals, jump, uniform, seeds, replays)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pads_light_only_in_order_and_stay_lit() {
        let w = World::default();
        let still = [0.0, 0.0];
        // On the second pad with none lit: nothing lights.
        assert_eq!(w.step([0.85, 0.85, 0.0], &still)[2], 0.0);
        // On the first pad: it lights; on the second after it: that lights too.
        assert_eq!(w.step([0.15, 0.15, 0.0], &still)[2], 1.0);
        assert_eq!(w.step([0.85, 0.85, 1.0], &still)[2], 2.0);
        // Off every pad the lights stay; moves are clamped to SPEED and to the table.
        let x = w.step([0.5, 0.5, 2.0], &[1.0, -1.0]);
        assert_eq!(x, [0.5 + SPEED, 0.5 - SPEED, 2.0]);
        assert_eq!(w.step([0.999, 0.0, 3.0], &[SPEED, -SPEED]), [1.0, 0.0, 3.0]);
        // The detector counts the lights, rounding a prediction.
        assert_eq!(
            PadsLit.advance(&0, &START, &[[0.2, 0.2, 0.6], [0.3, 0.3, 0.4]]),
            1
        );
        assert!(PadsLit.is_success(&3));
    }

    #[test]
    fn bad_lab_settings_are_refused_before_training() {
        let bad = |edit: fn(&mut LabConfig), needle: &str| {
            let mut cfg = LabConfig::default();
            edit(&mut cfg);
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        };
        bad(|c| c.rollouts.any_goal_fraction = 1.5, "any_goal_fraction");
        bad(|c| c.rollouts.count = 0, "rollout count");
        bad(|c| c.play_steps = 96, "96 steps");
        bad(|c| c.d_cutoff = 0.0, "d_cutoff");
        bad(|c| c.seeds = 0, "seeds");
        bad(|c| c.noise_scale = f32::NAN, "noise_scale");
        bad(|c| c.world.pad_radius = 0.0, "pad_radius");
        assert!(LabConfig::default().validate().is_ok());
    }
}
