//! Scripted skills: one closed-loop controller per task, the "teleoperator" that produces play
//! data and oracle goals.
//!
//! A skill reads the observation (and the commanded gripper pose) and emits [`Action`]s
//! through [`Playground::step`] only: it never teleports an object or edits the simulation.
//! Each run draws a speed factor, small action noise and randomised targets from the
//! [`ChaCha8Rng`] it is given, so runs differ but replay exactly for a seed. Waypoints are
//! computed from the observation at the moment a phase begins (where the block, the handle or
//! the door is now), and tracked closed loop.
//!
//! The sweeps push the block along the desk, as in the paper: the pads, closed or spread to
//! the block's width, go down behind the block at block height and move along the desk (sweep
//! object first lines the block up with the drawer, then pushes it off the desk's front edge
//! into the open drawer). The sweep detectors reject a carried block.
//!
//! [`skills_check`] and [`chains_check`] run the skills from random valid starts and judge them
//! with the task and chain detectors of [`crate::detect`](mod@crate::detect), never by the skill's own word.

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::detect::{ChainDetector, detect};
use crate::env::{Action, MAX_STEP_TRANSLATION, MAX_STEP_YAW, Playground};
use crate::error::Result;
use crate::layout::Observation;
use crate::scene::{
    BLOCK_HALF_EXTENTS, BUTTON_XY, DESK_HALF_EXTENTS, DRAWER_CLOSED_POS, LEFT_COMPARTMENT,
    MAX_GRIPPER_OPENING, RIGHT_COMPARTMENT,
};
use crate::scene_config::{BlockPlacement, DoorState, DrawerState, StartPose, SymbolicStart};
use crate::symbolic::{self, Block, DeskSpot, Door, Drawer, Pose, SymState};
use crate::task::Task;

/// What a skill run produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkillOutcome {
    /// The observation after each step, in order (the start observation is not included).
    pub states: Vec<Observation>,
    /// The action of each step.
    pub actions: Vec<Action>,
    /// Number of steps taken.
    pub steps: usize,
    /// Whether the skill finished its script within the step budget (not a success verdict).
    pub skill_says_done: bool,
}

/// Safe travel height for the grasp centre (m): clears an upright block and the drawer handle.
const SAFE_Z: f64 = 0.15;

/// Runs out of step budget.
struct OutOfSteps;

type Flow = std::result::Result<(), Stop>;

enum Stop {
    Budget(OutOfSteps),
    Env(crate::error::PlaygroundError),
}

impl From<crate::error::PlaygroundError> for Stop {
    fn from(e: crate::error::PlaygroundError) -> Self {
        Stop::Env(e)
    }
}

struct Ctl<'a> {
    env: &'a mut Playground,
    rng: &'a mut ChaCha8Rng,
    speed: f64,
    noise: f64,
    max_steps: usize,
    out: SkillOutcome,
    obs: Observation,
}

fn wrap_pi(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a < -PI {
        a += 2.0 * PI;
    }
    a
}

/// The representative of `angle` modulo a half turn lying in [-pi/2, pi/2].
fn half_turn_rep(angle: f64) -> f64 {
    let mut a = wrap_pi(angle);
    if a > FRAC_PI_2 {
        a -= PI;
    } else if a < -FRAC_PI_2 {
        a += PI;
    }
    a
}

impl Ctl<'_> {
    fn step(&mut self, target: [f64; 3], yaw: f64, grip: f64) -> Flow {
        if self.out.steps >= self.max_steps {
            return Err(Stop::Budget(OutOfSteps));
        }
        let p = self.env.commanded_position();
        let lim = self.speed * MAX_STEP_TRANSLATION;
        let mut dpos = [0.0; 3];
        for k in 0..3 {
            let n = self.noise * MAX_STEP_TRANSLATION * self.rng.random_range(-1.0..1.0);
            dpos[k] = (target[k] - p[k]).clamp(-lim, lim) + n;
        }
        let ylim = self.speed * MAX_STEP_YAW;
        let dyaw = (yaw.clamp(-PI, PI) - self.env.commanded_yaw()).clamp(-ylim, ylim);
        let action = Action {
            dpos,
            dyaw,
            gripper: grip,
        };
        self.obs = self.env.step(&action)?;
        self.out.states.push(self.obs);
        self.out.actions.push(action);
        self.out.steps += 1;
        Ok(())
    }

    /// Moves to `target`/`yaw` (giving up after 90 steps, or twice the steps the distance
    /// needs at this speed if that is more), then holds `hold` steps.
    fn go(&mut self, target: [f64; 3], yaw: f64, grip: f64, hold: usize) -> Flow {
        let e = self.obs.ee_pos();
        let dist = (0..3).map(|k| (e[k] - target[k]).abs()).fold(0.0, f64::max);
        let need = dist / (self.speed * MAX_STEP_TRANSLATION);
        let limit = 90.max(2 * need.ceil() as usize + 20);
        for _ in 0..limit {
            let e = self.obs.ee_pos();
            let err = (0..3)
                .map(|k| (e[k] - target[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            let yerr = (self.env.commanded_yaw() - yaw.clamp(-PI, PI)).abs();
            if err < 0.006 && yerr < 0.03 {
                break;
            }
            self.step(target, yaw, grip)?;
        }
        for _ in 0..hold {
            self.step(target, yaw, grip)?;
        }
        Ok(())
    }

    fn yaw(&self) -> f64 {
        self.env.commanded_yaw()
    }

    /// Rises to the safe height where the gripper is.
    fn rise(&mut self, grip: f64) -> Flow {
        let e = self.obs.ee_pos();
        let yaw = self.yaw();
        self.go([e[0], e[1], e[2].max(SAFE_Z)], yaw, grip, 0)
    }

    /// Travels at the safe height to above `xy`, turning to `yaw` on the way.
    fn travel(&mut self, xy: [f64; 2], yaw: f64, grip: f64) -> Flow {
        self.rise(grip)?;
        self.go([xy[0], xy[1], SAFE_Z], yaw, grip, 0)
    }

    fn jitter(&mut self, r: f64) -> f64 {
        self.rng.random_range(-r..r)
    }
}

/// Whether the block is flat, by its long axis.
fn block_flat(o: &Observation) -> bool {
    o.block_x_axis()[2].abs() < 0.5
}

/// Gripper yaw that grasps the block across a short side, as close as possible to `current`.
fn grasp_yaw(o: &Observation) -> f64 {
    if block_flat(o) {
        // Pads close along the gripper's y axis: align the gripper x with the long axis.
        let [x, y, _] = o.block_x_axis();
        half_turn_rep(y.atan2(x))
    } else {
        // Upright: squeeze along the block's horizontal y axis (4 cm).
        let [x, y, _] = o.block_y_axis();
        half_turn_rep(y.atan2(x) - FRAC_PI_2)
    }
}

/// If the block is held in the air (a previous grasp skill), puts it down where it is.
fn settle_block(c: &mut Ctl<'_>) -> Flow {
    let o = c.obs;
    let b = o.block_pos();
    let e = o.ee_pos();
    let near = (0..3).map(|k| (e[k] - b[k]).powi(2)).sum::<f64>().sqrt() < 0.06;
    if near && b[2] > 0.07 && b[1] < 0.1 && b[1] > -0.33 {
        let rest = if block_flat(&o) { 0.026 } else { 0.051 };
        let yaw = c.yaw();
        c.go([e[0], e[1], e[2] - (b[2] - rest) + 0.005], yaw, -1.0, 3)?;
        let e = c.obs.ee_pos();
        c.go(e, yaw, 1.0, 6)?;
        c.rise(1.0)?;
    }
    Ok(())
}

/// Grasps the block where it is; returns the grasp yaw. Leaves the block held at grasp height.
fn grasp(c: &mut Ctl<'_>) -> std::result::Result<f64, Stop> {
    let o = c.obs;
    let b = o.block_pos();
    let yaw = grasp_yaw(&o);
    let dz = if block_flat(&o) { 0.013 } else { 0.02 };
    let z = (b[2] + dz).max(-0.10);
    c.travel([b[0], b[1]], yaw, 1.0)?;
    c.go([b[0], b[1], z + 0.06], yaw, 1.0, 0)?;
    let b = c.obs.block_pos();
    c.go([b[0], b[1], z], yaw, 1.0, 2)?;
    let e = c.obs.ee_pos();
    c.go(e, yaw, -1.0, 10)?;
    Ok(yaw)
}

/// Lowers the held block to `z`, lets go and rises.
fn place(c: &mut Ctl<'_>, xy: [f64; 2], z: f64, yaw: f64) -> Flow {
    c.go([xy[0], xy[1], z], yaw, -1.0, 3)?;
    c.go([xy[0], xy[1], z], yaw, 1.0, 8)?;
    c.rise(1.0)
}

/// Half the block's extent along the horizontal unit direction `d` (m).
fn block_half_extent(o: &Observation, d: [f64; 2]) -> f64 {
    [o.block_x_axis(), o.block_y_axis(), o.block_z_axis()]
        .iter()
        .zip(BLOCK_HALF_EXTENTS)
        .map(|(a, h)| h * (a[0] * d[0] + a[1] * d[1]).abs())
        .sum()
}

/// Half a pad's depth along the gripper x axis (m): the pushing face is this far ahead of the
/// grasp centre.
const PAD_HALF_DEPTH: f64 = 0.01;
/// Grasp-centre height while pushing (m): the pads (7 cm tall) then reach from 3 mm above the
/// desk to above a flat block.
const PUSH_Z: f64 = 0.038;

fn dot2(a: [f64; 3], d: [f64; 2]) -> f64 {
    a[0] * d[0] + a[1] * d[1]
}

/// Pushes the block along the desk in the horizontal unit direction `dir` until its centre has
/// moved `dist` (or it falls off the desk, or the push runs out of travel). The pads go down
/// behind the block at block height, closed or spread to (a little less than) the block's
/// width across the push, and follow its centre line closed loop; they never close on it.
/// Ends with the gripper backed off and raised.
fn push(c: &mut Ctl<'_>, dir: [f64; 2], dist: f64, follow: bool) -> Flow {
    let o = c.obs;
    let b = o.block_pos();
    let across = [-dir[1], dir[0]];
    let depth = block_half_extent(&o, dir);
    let width = 2.0 * block_half_extent(&o, across);
    let opening = (width - 0.035).clamp(0.0, 0.065);
    let grip = 2.0 * opening / MAX_GRIPPER_OPENING - 1.0;
    let yaw = half_turn_rep(dir[1].atan2(dir[0]));
    let gap = depth + PAD_HALF_DEPTH + 0.025;
    let p0 = [b[0] - gap * dir[0], b[1] - gap * dir[1]];
    let z = PUSH_Z + c.jitter(0.003);
    c.travel(p0, yaw, grip)?;
    c.go([p0[0], p0[1], z], yaw, grip, 0)?;
    let saved = c.speed;
    c.speed = saved.min(0.6);
    let result = push_leg(c, dir, dist, z, yaw, grip, follow);
    c.speed = saved;
    result?;
    let e = c.obs.ee_pos();
    c.go(
        [e[0] - 0.03 * dir[0], e[1] - 0.03 * dir[1], z + 0.01],
        yaw,
        grip,
        0,
    )?;
    c.rise(grip)
}

/// The contact part of [`push`]: from behind the block, move along `dir` at height `z`,
/// steering across the push towards the block's centre line.
fn push_leg(
    c: &mut Ctl<'_>,
    dir: [f64; 2],
    dist: f64,
    z: f64,
    yaw: f64,
    grip: f64,
    follow: bool,
) -> Flow {
    let across = [-dir[1], dir[0]];
    let line = dot2(c.obs.ee_pos(), across);
    let start = dot2(c.obs.block_pos(), dir);
    let e0 = dot2(c.obs.ee_pos(), dir);
    let travel_max = dist + 0.12;
    for _ in 0..200 {
        let b = c.obs.block_pos();
        let e = c.obs.ee_pos();
        if dot2(b, dir) - start >= dist || b[2] < -0.06 || dot2(e, dir) - e0 > travel_max {
            break;
        }
        let aim = if follow { dot2(b, across) } else { line };
        let lateral = (aim - dot2(e, across)).clamp(-0.01, 0.01) * 0.5;
        let target = [
            e[0] + 0.03 * dir[0] + lateral * across[0],
            e[1] + 0.03 * dir[1] + lateral * across[1],
            z,
        ];
        c.step(target, yaw, grip)?;
    }
    Ok(())
}

fn script(c: &mut Ctl<'_>, task: Task) -> Flow {
    match task {
        Task::PushRed | Task::PushGreen | Task::PushBlue => {
            let i = match task {
                Task::PushRed => 0,
                Task::PushGreen => 1,
                _ => 2,
            };
            let [x, y] = BUTTON_XY[i];
            let (x, y) = (x + c.jitter(0.006), y + c.jitter(0.006));
            let yaw = c.jitter(0.3);
            settle_block(c)?;
            c.travel([x, y], yaw, -1.0)?;
            c.go([x, y, 0.05], yaw, -1.0, 0)?;
            c.go([x, y, -0.005], yaw, -1.0, 4)?;
            c.go([x, y, 0.08], yaw, -1.0, 0)?;
        }
        Task::OpenDrawer => {
            settle_block(c)?;
            let d = c.obs.drawer_opening();
            let hx = DRAWER_CLOSED_POS[0] + c.jitter(0.01);
            let hy = -0.40 - d;
            c.travel([hx, hy], FRAC_PI_2, 1.0)?;
            c.go([hx, hy, -0.10], FRAC_PI_2, 1.0, 0)?;
            c.go([hx, hy, -0.10], FRAC_PI_2, -1.0, 8)?;
            let pull = c.rng.random_range(0.19..0.23);
            c.go([hx, -0.40 - pull, -0.10], FRAC_PI_2, -1.0, 3)?;
            let e = c.obs.ee_pos();
            c.go(e, FRAC_PI_2, 1.0, 5)?;
            c.rise(1.0)?;
        }
        Task::CloseDrawer => {
            settle_block(c)?;
            let d = c.obs.drawer_opening();
            let hx = DRAWER_CLOSED_POS[0] + c.jitter(0.01);
            let y0 = (-0.47 - d).max(-0.70);
            c.rise(-1.0)?;
            c.go([hx, y0, SAFE_Z], FRAC_PI_2, -1.0, 0)?;
            c.go([hx, y0, -0.10], FRAC_PI_2, -1.0, 0)?;
            let end = -0.43 + c.jitter(0.005);
            c.go([hx, end, -0.10], FRAC_PI_2, -1.0, 4)?;
            c.go([hx, end - 0.05, -0.05], FRAC_PI_2, -1.0, 0)?;
            c.rise(-1.0)?;
        }
        Task::OpenSliding | Task::CloseSliding => {
            let hx = -0.055 + c.obs.door_position();
            let z = 0.15 + c.jitter(0.01);
            let (x0, x1) = if task == Task::OpenSliding {
                (hx - 0.055, 0.49 + c.jitter(0.01))
            } else {
                (hx + 0.045, -0.10 + c.jitter(0.01))
            };
            settle_block(c)?;
            c.travel([x0, -0.05], FRAC_PI_2, -1.0)?;
            c.go([x0, -0.05, z], FRAC_PI_2, -1.0, 0)?;
            c.go([x0, 0.075, z], FRAC_PI_2, -1.0, 0)?;
            c.go([x1, 0.075, z], FRAC_PI_2, -1.0, 3)?;
            c.go([x1, -0.05, z], FRAC_PI_2, -1.0, 0)?;
        }
        Task::GraspFlat | Task::GraspUpright => {
            settle_block(c)?;
            let yaw = grasp(c)?;
            let lift = c.rng.random_range(0.08..0.12);
            let e = c.obs.ee_pos();
            c.go([e[0], e[1], e[2] + lift], yaw, -1.0, 6)?;
        }
        Task::RotateLeft | Task::RotateRight => {
            settle_block(c)?;
            let yaw = grasp(c)?;
            let e = c.obs.ee_pos();
            c.go([e[0], e[1], e[2] + 0.03], yaw, -1.0, 0)?;
            let turn = if task == Task::RotateLeft {
                FRAC_PI_2
            } else {
                -FRAC_PI_2
            } + c.jitter(0.05);
            c.go([e[0], e[1], e[2] + 0.03], yaw + turn, -1.0, 6)?;
            place(c, [e[0], e[1]], e[2] + 0.003, yaw + turn)?;
        }
        Task::SweepLeft | Task::SweepRight => {
            settle_block(c)?;
            let dist = c.rng.random_range(0.13..0.16);
            let dir = if task == Task::SweepLeft { -1.0 } else { 1.0 };
            push(c, [dir, 0.0], dist, true)?;
        }
        Task::KnockObject => {
            settle_block(c)?;
            let o = c.obs;
            let b = o.block_pos();
            let [ax, ay, _] = o.block_y_axis();
            let n = ax.hypot(ay).max(1e-9);
            let mut d = [ax / n, ay / n];
            // Topple towards the middle of the desk, away from the cabinet and the edges.
            if d[0] * (0.15 - b[0]) + d[1] * (-0.15 - b[1]) < 0.0 {
                d = [-d[0], -d[1]];
            }
            let yaw = half_turn_rep(d[1].atan2(d[0]) + FRAC_PI_2);
            let p0 = [b[0] - 0.08 * d[0], b[1] - 0.08 * d[1]];
            let p1 = [b[0] + 0.06 * d[0], b[1] + 0.06 * d[1]];
            let z = 0.085 + c.jitter(0.005);
            c.travel(p0, yaw, -1.0)?;
            c.go([p0[0], p0[1], z], yaw, -1.0, 0)?;
            c.go([p1[0], p1[1], z], yaw, -1.0, 10)?;
            c.rise(-1.0)?;
        }
        Task::SweepObject => {
            settle_block(c)?;
            // Line the block up with the drawer (push it sideways), then push it towards the
            // robot off the desk's front edge, into the open drawer below.
            let tx = DRAWER_CLOSED_POS[0] + c.jitter(0.04);
            let bx = c.obs.block_pos()[0];
            if (bx - tx).abs() > 0.02 {
                push(c, [(tx - bx).signum(), 0.0], (tx - bx).abs(), true)?;
            }
            // Push until the block's rear end is past the edge, so that it drops in whole
            // instead of tipping over the edge and jamming the drawer.
            let by = c.obs.block_pos()[1];
            let depth = block_half_extent(&c.obs, [0.0, 1.0]);
            let edge = -DESK_HALF_EXTENTS[1] - depth - 0.015 + c.jitter(0.01);
            push(c, [0.0, -1.0], (by - edge).max(0.05), false)?;
        }
        Task::GraspLift => {
            let yaw = grasp(c)?;
            let e = c.obs.ee_pos();
            c.go([e[0], e[1], SAFE_Z], yaw, -1.0, 0)?;
            let xy = [c.rng.random_range(0.0..0.3), c.rng.random_range(-0.2..-0.1)];
            c.go([xy[0], xy[1], SAFE_Z], yaw, -1.0, 0)?;
            place(c, xy, 0.04, yaw)?;
        }
        Task::PutInShelf => {
            settle_block(c)?;
            let comp = if c.obs.door_position() > 0.25 {
                LEFT_COMPARTMENT
            } else {
                RIGHT_COMPARTMENT
            };
            let cx = 0.5 * (comp[0][0] + comp[0][1]) + c.jitter(0.05);
            let yaw = grasp(c)?;
            let e = c.obs.ee_pos();
            c.go([e[0], e[1], 0.10], yaw, -1.0, 0)?;
            c.go([cx, -0.03, 0.10], yaw, -1.0, 0)?;
            c.go([cx, -0.03, 0.06], yaw, -1.0, 0)?;
            let depth = 0.21 + c.jitter(0.02);
            c.go([cx, depth, 0.06], yaw, -1.0, 0)?;
            c.go([cx, depth, 0.04], yaw, -1.0, 2)?;
            c.go([cx, depth, 0.04], yaw, 1.0, 8)?;
            // Lift the pads clear of the block before backing out: the rear pad would drag
            // it out of the compartment.
            c.go([cx, depth, 0.11], yaw, 1.0, 0)?;
            c.go([cx, -0.05, 0.11], yaw, 1.0, 0)?;
            c.rise(1.0)?;
        }
        Task::PullOutOfShelf => {
            let o = c.obs;
            let b = o.block_pos();
            let yaw = grasp_yaw(&o);
            c.travel([b[0], -0.03], yaw, 1.0)?;
            c.go([b[0], -0.03, 0.10], yaw, 1.0, 0)?;
            c.go([b[0], b[1], 0.10], yaw, 1.0, 0)?;
            let b = c.obs.block_pos();
            c.go([b[0], b[1], b[2] + 0.013], yaw, 1.0, 2)?;
            let e = c.obs.ee_pos();
            c.go(e, yaw, -1.0, 10)?;
            c.go([e[0], e[1], 0.07], yaw, -1.0, 0)?;
            let x = e[0].clamp(-0.05, 0.35) + c.jitter(0.03);
            let y = -0.08 + c.jitter(0.03);
            c.go([e[0], y, 0.07], yaw, -1.0, 0)?;
            c.go([x, y, 0.07], yaw, -1.0, 0)?;
            place(c, [x, y], 0.04, yaw)?;
        }
    }
    Ok(())
}

/// Runs the scripted skill for `task` from the environment's current state, for at most
/// `max_steps` control steps.
///
/// An unstable simulation step is returned as an error; running out of steps is not (the
/// outcome then says `skill_says_done: false`).
pub fn run_skill(
    env: &mut Playground,
    task: Task,
    rng: &mut ChaCha8Rng,
    max_steps: usize,
) -> Result<SkillOutcome> {
    run_skill_noisy(env, task, rng, max_steps, 0.1)
}

/// [`run_skill`] with the largest action noise drawn for the run given: each step's commanded
/// translation gets uniform noise of up to `noise` × [`MAX_STEP_TRANSLATION`] per axis, the
/// bound itself drawn uniformly from [0, `noise`) per run. `run_skill` uses 0.1. A `noise`
/// that is not a positive finite number means none.
pub fn run_skill_noisy(
    env: &mut Playground,
    task: Task,
    rng: &mut ChaCha8Rng,
    max_steps: usize,
    noise: f64,
) -> Result<SkillOutcome> {
    let speed = rng.random_range(0.5..1.0);
    let noise = if noise.is_finite() && noise > 0.0 {
        rng.random_range(0.0..noise)
    } else {
        0.0
    };
    let obs = env.observation();
    let mut c = Ctl {
        env,
        rng,
        speed,
        noise,
        max_steps,
        out: SkillOutcome {
            states: Vec::new(),
            actions: Vec::new(),
            steps: 0,
            skill_says_done: false,
        },
        obs,
    };
    match script(&mut c, task) {
        Ok(()) => c.out.skill_says_done = true,
        Err(Stop::Budget(OutOfSteps)) => {}
        Err(Stop::Env(e)) => return Err(e),
    }
    Ok(c.out)
}

/// Default step budget of one skill run (30 s at 30 Hz).
pub const DEFAULT_MAX_STEPS: usize = 900;

/// Per-task results of [`skills_check`]: task -> (trials, successes).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SkillsReport {
    /// (trials, successes) per task.
    pub per_task: BTreeMap<Task, (usize, usize)>,
}

impl SkillsReport {
    /// Success rate of one task (0 when it had no trials).
    pub fn rate(&self, task: Task) -> f64 {
        match self.per_task.get(&task) {
            Some(&(n, k)) if n > 0 => k as f64 / n as f64,
            _ => 0.0,
        }
    }
}

impl fmt::Display for SkillsReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (task, (n, k)) in &self.per_task {
            writeln!(
                f,
                "{:<18} {k:>3}/{n:<3} {:.2}",
                task.name(),
                self.rate(*task)
            )?;
        }
        Ok(())
    }
}

/// The scene's symbolic start for a symbolic state (the desk spot is handled by
/// [`start_pose_for`]).
pub fn symbolic_start(s: &SymState) -> SymbolicStart {
    SymbolicStart {
        drawer: match s.drawer {
            Drawer::Open => DrawerState::Open,
            Drawer::Closed => DrawerState::Closed,
        },
        door: match s.door {
            Door::Left => DoorState::Left,
            Door::Right => DoorState::Right,
        },
        block: match s.block {
            Block::OnDesk {
                pose: Pose::Flat, ..
            } => BlockPlacement::DeskFlat,
            Block::OnDesk {
                pose: Pose::Upright,
                ..
            } => BlockPlacement::DeskUpright,
            Block::InDrawer => BlockPlacement::InDrawer,
            Block::InShelf => BlockPlacement::InShelf,
        },
    }
}

/// The desk spot of a block x coordinate: thirds of the reset's x span [-0.10, 0.40] m.
pub fn desk_spot(x: f64) -> DeskSpot {
    if x < 0.0667 {
        DeskSpot::Left
    } else if x < 0.2333 {
        DeskSpot::Center
    } else {
        DeskSpot::Right
    }
}

/// Draws a start pose realising `s`, including its desk spot (by rejection, 64 tries at most;
/// the last draw is returned if none matched).
pub fn start_pose_for<R: Rng + ?Sized>(s: &SymState, rng: &mut R) -> StartPose {
    let start = symbolic_start(s);
    let mut pose = start.sample_pose(rng);
    if let Some(spot) = s.block.spot() {
        for _ in 0..64 {
            if desk_spot(pose.block_pos[0]) == spot {
                break;
            }
            pose = start.sample_pose(rng);
        }
    }
    pose
}

/// For each task, `trials` runs from random starts admitting it (symbolic preconditions), each
/// judged by that task's detector on the recorded states. An unstable run counts as a failure.
pub fn skills_check(trials: usize, seed: u64) -> Result<SkillsReport> {
    let mut env = Playground::new()?;
    let mut report = SkillsReport::default();
    for task in Task::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (task.index() as u64).wrapping_mul(0x9e37));
        let starts: Vec<SymState> = symbolic::reset_states()
            .into_iter()
            .filter(|s| s.admits(task))
            .collect();
        let mut ok = 0;
        for _ in 0..trials {
            if starts.is_empty() {
                break;
            }
            let s = starts[rng.random_range(0..starts.len())];
            let pose = start_pose_for(&s, &mut rng);
            let start = env.reset_to_pose(&pose)?;
            let run = run_skill(&mut env, task, &mut rng, DEFAULT_MAX_STEPS);
            if run.is_ok_and(|out| detect(task, start.as_slice(), &out.states)) {
                ok += 1;
            }
        }
        report.per_task.insert(task, (trials, ok));
    }
    Ok(report)
}

/// Result of [`chains_check`].
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ChainsReport {
    /// Chains run.
    pub trials: usize,
    /// Chains the chain detector judged a success.
    pub successes: usize,
    /// The failed chains (task names joined by " -> ").
    pub failures: Vec<String>,
}

/// Runs `count` random chains of `length` tasks (from [`symbolic::chains`]), skill after skill
/// from a random admitting start, judged by [`ChainDetector`] over the whole trajectory.
pub fn chains_check(count: usize, length: usize, seed: u64) -> Result<ChainsReport> {
    let mut env = Playground::new()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let all = symbolic::chains(length);
    let mut report = ChainsReport::default();
    if all.is_empty() {
        return Ok(report);
    }
    for _ in 0..count {
        let chain = &all[rng.random_range(0..all.len())];
        let s = chain.starts[rng.random_range(0..chain.starts.len())];
        let pose = start_pose_for(&s, &mut rng);
        let start = env.reset_to_pose(&pose)?;
        let mut traj = vec![start];
        let mut stable = true;
        for &task in &chain.tasks {
            match run_skill(&mut env, task, &mut rng, DEFAULT_MAX_STEPS) {
                Ok(out) => traj.extend(out.states),
                Err(_) => {
                    stable = false;
                    break;
                }
            }
        }
        report.trials += 1;
        if stable && ChainDetector::new(chain.tasks.clone()).check_whole(&traj) {
            report.successes += 1;
        } else {
            report.failures.push(chain.to_string());
        }
    }
    Ok(report)
}
