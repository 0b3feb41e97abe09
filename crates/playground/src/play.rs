//! Play data: long unsegmented streams of scripted behaviour, the stand-in for the paper's
//! hours of teleoperated play.
//!
//! A [`PlayGenerator`] runs episodes, each from a random reset state ([`symbolic::reset_states`],
//! realised by [`start_pose_for`]) and lasting [`PlayConfig::episode_minutes`]. Within an
//! episode it picks, again and again, one of:
//!
//! * a **skill** whose symbolic precondition holds in the current state, the state being
//!   re-derived from the observation ([`symbolic_state`]) so it never drifts from the scene;
//! * **free reaching**: the gripper moves to a random workspace point with a random yaw and
//!   gripper command;
//! * a **pause**: the gripper holds still (with jitter) for a second or two.
//!
//! Every action carries noise, so the data covers the state space around the skills. Each
//! skill attempt is judged by its task's detector on the steps it produced, and counted in
//! [`PlayStats`]. An unstable simulation step ends the episode cleanly (the next one starts
//! from a fresh reset); nothing here panics. The stream is a pure function of the seed.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::detect::{Region, Thresholds, detect_with};
use crate::env::{Action, MAX_STEP_TRANSLATION, MAX_STEP_YAW, Playground};
use crate::error::{PlaygroundError, Result};
use crate::layout::Observation;
use crate::scene::CONTROL_HZ;
use crate::skills::{DEFAULT_MAX_STEPS, desk_spot, run_skill_noisy, start_pose_for};
use crate::symbolic::{self, Block, Door, Drawer, Pose, SymState};
use crate::task::Task;

/// Settings of a [`PlayGenerator`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlayConfig {
    /// Seed of everything random in the stream.
    pub seed: u64,
    /// Length of one episode (minutes of simulated time at 30 Hz) before the next reset.
    pub episode_minutes: f64,
    /// Probability that the next activity is free reaching. Free reaches (at 0.3-1.0 of full
    /// speed, each with a fresh gripper command) teach a policy to wander and to shut its
    /// gripper in mid-air: 0.05 gives a better policy than 0.2 (docs/policy.md).
    pub reach_probability: f64,
    /// Probability that the next activity is a pause (0.03 by default; 0.1 before, with 0.2
    /// reaches).
    pub pause_probability: f64,
    /// Action noise, as a fraction of [`MAX_STEP_TRANSLATION`]: the per-run noise bound of
    /// skills is drawn below it, and reaching and pauses jitter by up to it per step.
    pub action_noise: f64,
    /// Step budget of one skill attempt.
    pub max_skill_steps: usize,
    /// Free reaching and pauses command the gripper fully open or fully shut (as the skills
    /// do, and as a teleoperator's gripper button does) instead of a uniform random opening.
    /// A policy imitating uniform openings samples half-open grippers that the skills never
    /// show, and then has no data for what to do (docs/policy.md). Records made before this
    /// setting existed used uniform openings.
    #[serde(default)]
    pub binary_gripper: bool,
}

impl Default for PlayConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            episode_minutes: 1.0,
            reach_probability: 0.05,
            pause_probability: 0.03,
            action_noise: 0.15,
            max_skill_steps: DEFAULT_MAX_STEPS,
            binary_gripper: true,
        }
    }
}

/// One step of the stream, as handed to the sink.
#[derive(Debug, Clone, Copy)]
pub struct PlayStep<'a> {
    /// Episode index (0-based; one per reset).
    pub episode: u32,
    /// Step index within the episode (0-based).
    pub t: u32,
    /// The observation the action was taken in.
    pub obs: &'a Observation,
    /// The action (as commanded, before the environment clamps it).
    pub action: &'a Action,
    /// The observation after the action.
    pub next: &'a Observation,
}

/// Where a play stream stands before an episode's reset is drawn: everything
/// [`PlayGenerator::run_from`] needs to go on from there and produce the same steps as an
/// uninterrupted run (the environment is fully reset at every episode, so it carries nothing).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlayCheckpoint {
    /// The generator's random stream position (ChaCha8 words drawn from the seed's stream).
    pub word_pos: u128,
    /// The next episode's index.
    pub episode: u32,
    /// Control steps emitted before it.
    pub emitted: u64,
    /// The statistics so far (the skill choice depends on the attempts counted).
    pub stats: PlayStats,
}

/// What [`PlayGenerator::run_from`] hands its sink: a control step, or the checkpoint before
/// an episode's reset is drawn.
#[derive(Debug, Clone, Copy)]
pub enum PlayEvent<'a> {
    /// One control step.
    Step(PlayStep<'a>),
    /// An episode's reset is about to be drawn from here (again, after a reset that turned
    /// the simulation unstable).
    Checkpoint(&'a PlayCheckpoint),
}

/// Attempts and detector-judged successes of one task in a stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskCounts {
    /// Skill runs started for the task.
    pub attempted: u64,
    /// Runs whose steps the task's detector accepted.
    pub succeeded: u64,
}

/// What a [`PlayGenerator::run`] produced.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlayStats {
    /// Control steps emitted.
    pub steps: u64,
    /// Episodes started.
    pub episodes: u32,
    /// Episodes ended early by an unstable simulation step.
    pub unstable: u32,
    /// Free-reaching segments.
    pub reaches: u64,
    /// Pauses.
    pub pauses: u64,
    /// Per task: attempts and successes.
    pub per_task: BTreeMap<Task, TaskCounts>,
}

impl PlayStats {
    /// Simulated minutes of play (at the 30 Hz control rate).
    pub fn minutes(&self) -> f64 {
        self.steps as f64 / CONTROL_HZ / 60.0
    }
}

/// The symbolic state an observation shows, or `None` where something is in between (the
/// drawer half open, the door midway, the block held in the air or fallen off the desk).
pub fn symbolic_state(o: &Observation, th: &Thresholds) -> Option<SymState> {
    Some(SymState::new(
        drawer_of(o, th)?,
        door_of(o, th)?,
        block_of(o, th)?,
    ))
}

/// The symbolic state nearest to what an observation shows: [`symbolic_state`] where that is
/// defined; otherwise a drawer or door between its two thresholds counts as at the end
/// whose threshold is nearer, and a
/// block held or tilted over the desk as on the desk in its third (upright if its long axis
/// is vertical, else flat). `None` where the block is in none of the regions and not over
/// the desk (fallen off the furniture, or lifted above the drawer or the shelf).
pub fn nearest_symbolic_state(o: &Observation, th: &Thresholds) -> Option<SymState> {
    if let Some(s) = symbolic_state(o, th) {
        return Some(s);
    }
    let drawer = drawer_of(o, th).unwrap_or(
        if o.drawer_opening() > 0.5 * (th.drawer_open + th.drawer_closed) {
            Drawer::Open
        } else {
            Drawer::Closed
        },
    );
    let door = door_of(o, th).unwrap_or(
        if o.door_position() > 0.5 * (th.door_left + th.door_right) {
            Door::Right
        } else {
            Door::Left
        },
    );
    let block = match block_of(o, th) {
        Some(b) => b,
        None if th.over_desk(o) => Block::OnDesk {
            pose: if th.is_upright(o) {
                Pose::Upright
            } else {
                Pose::Flat
            },
            spot: desk_spot(o.block_pos()[0]),
        },
        None => return None,
    };
    Some(SymState::new(drawer, door, block))
}

fn drawer_of(o: &Observation, th: &Thresholds) -> Option<Drawer> {
    let d = o.drawer_opening();
    if d > th.drawer_open {
        Some(Drawer::Open)
    } else if d < th.drawer_closed {
        Some(Drawer::Closed)
    } else {
        None
    }
}

fn door_of(o: &Observation, th: &Thresholds) -> Option<Door> {
    let d = o.door_position();
    if d > th.door_right {
        Some(Door::Right)
    } else if d < th.door_left {
        Some(Door::Left)
    } else {
        None
    }
}

fn block_of(o: &Observation, th: &Thresholds) -> Option<Block> {
    let spot = desk_spot(o.block_pos()[0]);
    if th.flat_on_desk(o) {
        Some(Block::OnDesk {
            pose: Pose::Flat,
            spot,
        })
    } else if th.upright_on_desk(o) {
        Some(Block::OnDesk {
            pose: Pose::Upright,
            spot,
        })
    } else {
        match th.region(o) {
            Region::Drawer => Some(Block::InDrawer),
            Region::Shelf => Some(Block::InShelf),
            Region::Desk | Region::Elsewhere => None,
        }
    }
}

/// The tasks whose preconditions hold in what `o` shows. Where the block's state is unknown
/// only tasks that do not need the block qualify; an unknown drawer or door rules out its
/// tasks.
pub fn feasible_tasks(o: &Observation, th: &Thresholds) -> Vec<Task> {
    let drawer = drawer_of(o, th);
    let door = door_of(o, th);
    let block = block_of(o, th);
    Task::ALL
        .into_iter()
        .filter(|&t| {
            let needs_block = !matches!(
                t,
                Task::PushRed
                    | Task::PushGreen
                    | Task::PushBlue
                    | Task::OpenDrawer
                    | Task::CloseDrawer
                    | Task::OpenSliding
                    | Task::CloseSliding
            );
            if needs_block && block.is_none() {
                return false;
            }
            let needs_drawer = matches!(
                t,
                Task::OpenDrawer | Task::CloseDrawer | Task::SweepObject | Task::GraspLift
            );
            let needs_door = matches!(
                t,
                Task::OpenSliding | Task::CloseSliding | Task::PutInShelf | Task::PullOutOfShelf
            );
            if (needs_drawer && drawer.is_none()) || (needs_door && door.is_none()) {
                return false;
            }
            // Unknown parts the task does not look at get any value.
            let s = SymState::new(
                drawer.unwrap_or(Drawer::Closed),
                door.unwrap_or(Door::Left),
                block.unwrap_or(Block::InShelf),
            );
            s.admits(t)
        })
        .collect()
}

/// Generator of play streams (see the module docs).
pub struct PlayGenerator {
    config: PlayConfig,
    env: Playground,
    rng: ChaCha8Rng,
    thresholds: Thresholds,
}

/// The sink's answer or an unstable step, kept apart so instability ends only the episode.
enum Halt {
    Unstable,
    Error(PlaygroundError),
}

impl From<PlaygroundError> for Halt {
    fn from(e: PlaygroundError) -> Self {
        match e {
            PlaygroundError::Unstable { .. } => Halt::Unstable,
            other => Halt::Error(other),
        }
    }
}

/// Where a run stands: the episode, its step counter, and the totals.
struct Cursor {
    episode: u32,
    t: u32,
    emitted: u64,
    total: u64,
}

impl PlayGenerator {
    /// A generator with its own environment. Fails only if the scene cannot be loaded.
    pub fn new(config: PlayConfig) -> Result<Self> {
        Ok(Self {
            config,
            env: Playground::new()?,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            thresholds: Thresholds::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &PlayConfig {
        &self.config
    }

    /// Runs `total_steps` control steps of play from the start of the seed's stream, handing
    /// each to `sink` in order, and returns the stream's statistics. An error from the sink
    /// stops the run and is returned; an unstable simulation ends the current episode only.
    pub fn run(
        &mut self,
        total_steps: u64,
        mut sink: impl FnMut(PlayStep<'_>) -> Result<()>,
    ) -> Result<PlayStats> {
        self.run_from(
            &PlayCheckpoint::default(),
            total_steps,
            |event| match event {
                PlayEvent::Step(step) => sink(step),
                PlayEvent::Checkpoint(_) => Ok(()),
            },
        )
    }

    /// [`PlayGenerator::run`] from `from` (the [`PlayCheckpoint::default`] is the stream's
    /// start), handing the sink every step and, before every episode, the checkpoint to go on
    /// from there. A run from a checkpoint a run of the same settings handed out gives the
    /// rest of that run's steps, the same to the bit, and its statistics. `from.emitted` counts
    /// towards `total_steps`.
    pub fn run_from(
        &mut self,
        from: &PlayCheckpoint,
        total_steps: u64,
        mut sink: impl FnMut(PlayEvent<'_>) -> Result<()>,
    ) -> Result<PlayStats> {
        self.rng = ChaCha8Rng::seed_from_u64(self.config.seed);
        self.rng.set_word_pos(from.word_pos);
        let mut stats = from.stats.clone();
        let episode_len = (self.config.episode_minutes.max(0.0) * 60.0 * CONTROL_HZ) as u64;
        let episode_len = episode_len.max(1);
        let mut cur = Cursor {
            episode: from.episode,
            t: 0,
            emitted: from.emitted,
            total: total_steps,
        };
        let resets = symbolic::reset_states();
        while cur.emitted < cur.total {
            sink(PlayEvent::Checkpoint(&PlayCheckpoint {
                word_pos: self.rng.get_word_pos(),
                episode: cur.episode,
                emitted: cur.emitted,
                stats: PlayStats {
                    steps: cur.emitted,
                    ..stats.clone()
                },
            }))?;
            // A new episode.
            let s = resets[self.rng.random_range(0..resets.len())];
            let pose = start_pose_for(&s, &mut self.rng);
            let mut obs = match self.env.reset_to_pose(&pose) {
                Ok(o) => o,
                Err(PlaygroundError::Unstable { .. }) => {
                    stats.unstable += 1;
                    continue;
                }
                Err(e) => return Err(e),
            };
            stats.episodes += 1;
            cur.t = 0;
            while cur.emitted < cur.total && u64::from(cur.t) < episode_len {
                let left = (cur.total - cur.emitted).min(episode_len - u64::from(cur.t));
                let left = usize::try_from(left).unwrap_or(usize::MAX);
                match self.activity(&mut obs, left, &mut cur, &mut stats, &mut sink) {
                    Ok(()) => {}
                    Err(Halt::Unstable) => {
                        stats.unstable += 1;
                        break;
                    }
                    Err(Halt::Error(e)) => return Err(e),
                }
            }
            cur.episode += 1;
        }
        stats.steps = cur.emitted;
        Ok(stats)
    }

    fn emit(
        cur: &mut Cursor,
        sink: &mut impl FnMut(PlayEvent<'_>) -> Result<()>,
        obs: &Observation,
        action: &Action,
        next: &Observation,
    ) -> std::result::Result<(), Halt> {
        sink(PlayEvent::Step(PlayStep {
            episode: cur.episode,
            t: cur.t,
            obs,
            action,
            next,
        }))
        .map_err(Halt::Error)?;
        cur.t += 1;
        cur.emitted += 1;
        Ok(())
    }

    /// One activity (skill, reach or pause) of at most `left` steps from `obs`, which it
    /// leaves at the last observation.
    fn activity(
        &mut self,
        obs: &mut Observation,
        left: usize,
        cur: &mut Cursor,
        stats: &mut PlayStats,
        sink: &mut impl FnMut(PlayEvent<'_>) -> Result<()>,
    ) -> std::result::Result<(), Halt> {
        let r: f64 = self.rng.random();
        let c = self.config;
        let tasks = feasible_tasks(obs, &self.thresholds);
        if r < c.pause_probability || (tasks.is_empty() && r < 0.5) {
            stats.pauses += 1;
            let n = self.rng.random_range(10..60usize).min(left);
            let grip = self.gripper_command();
            for _ in 0..n {
                let a = Action {
                    dpos: std::array::from_fn(|_| self.jitter()),
                    dyaw: 0.0,
                    gripper: grip,
                };
                let next = self.env.step(&a)?;
                Self::emit(cur, sink, obs, &a, &next)?;
                *obs = next;
            }
            return Ok(());
        }
        if r < c.pause_probability + c.reach_probability || tasks.is_empty() {
            stats.reaches += 1;
            return self.reach(obs, left, cur, sink);
        }
        // Like a teleoperator covering everything, favour the tasks done least so far: weight
        // 1 / (1 + attempts). Uniform choice let the always-feasible buttons fill the stream.
        let weights: Vec<f64> = tasks
            .iter()
            .map(|t| 1.0 / (1.0 + stats.per_task.get(t).map_or(0, |c| c.attempted) as f64))
            .collect();
        let mut pick = self.rng.random::<f64>() * weights.iter().sum::<f64>();
        let mut task = tasks[tasks.len() - 1];
        for (t, w) in tasks.iter().zip(&weights) {
            if pick < *w {
                task = *t;
                break;
            }
            pick -= w;
        }
        let start = *obs;
        let max = c.max_skill_steps.min(left);
        let out = run_skill_noisy(&mut self.env, task, &mut self.rng, max, c.action_noise);
        let counts = stats.per_task.entry(task).or_default();
        counts.attempted += 1;
        let out = out?;
        for (a, next) in out.actions.iter().zip(&out.states) {
            Self::emit(cur, sink, obs, a, next)?;
            *obs = *next;
        }
        if detect_with(task, &self.thresholds, start.as_slice(), &out.states) {
            counts.succeeded += 1;
        }
        Ok(())
    }

    fn jitter(&mut self) -> f64 {
        let n = self.config.action_noise.abs().min(1.0) * MAX_STEP_TRANSLATION;
        if n > 0.0 {
            self.rng.random_range(-n..n)
        } else {
            0.0
        }
    }

    /// A random gripper command for reaching and pauses: +-1 with [`PlayConfig::binary_gripper`],
    /// else uniform in [-1, 1].
    fn gripper_command(&mut self) -> f64 {
        if self.config.binary_gripper {
            if self.rng.random_bool(0.5) { 1.0 } else { -1.0 }
        } else {
            self.rng.random_range(-1.0..1.0)
        }
    }

    /// Free reaching: to a random point over the desk, drawer or shelf front, with a random
    /// yaw and gripper command, at a random speed.
    fn reach(
        &mut self,
        obs: &mut Observation,
        left: usize,
        cur: &mut Cursor,
        sink: &mut impl FnMut(PlayEvent<'_>) -> Result<()>,
    ) -> std::result::Result<(), Halt> {
        let target = [
            self.rng.random_range(-0.5..0.5),
            self.rng.random_range(-0.6..0.1),
            self.rng.random_range(0.03..0.35),
        ];
        let yaw = self.rng.random_range(-2.5..2.5);
        let grip = self.gripper_command();
        let speed = self.rng.random_range(0.3..1.0);
        let n = self.rng.random_range(20..120usize).min(left);
        for _ in 0..n {
            let p = self.env.commanded_position();
            let lim = speed * MAX_STEP_TRANSLATION;
            let dpos: [f64; 3] =
                std::array::from_fn(|k| (target[k] - p[k]).clamp(-lim, lim) + self.jitter());
            let ylim = speed * MAX_STEP_YAW;
            let a = Action {
                dpos,
                dyaw: (yaw - self.env.commanded_yaw()).clamp(-ylim, ylim),
                gripper: grip,
            };
            let next = self.env.step(&a)?;
            Self::emit(cur, sink, obs, &a, &next)?;
            *obs = next;
        }
        Ok(())
    }
}
