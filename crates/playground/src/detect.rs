//! Task detectors: for each of the 18 tasks, a pure function of a segment (the observation the
//! segment starts from and the observations after it) saying whether the task was done in it,
//! and a chain detector ([`ChainDetector`]) for "these k tasks, in this order".
//!
//! Every detector is a small state machine ([`TaskTracker`]) fed one observation at a time, so
//! the same code judges a whole segment ([`detect`]) and, incrementally, a growing one (the
//! chain detector carries the tracker in its progress). A task *completes* at the first
//! observation at which its goal holds while its path constraints have held so far; a chain's
//! next task starts from that observation.
//!
//! All thresholds live in [`Thresholds`]. Observations are slices in the [`crate::layout`]
//! order; a slice of the wrong length never makes a detector fire (and never panics).

use belt_core::SuccessDetector;
use serde::{Deserialize, Serialize};

use crate::layout::{OBS_DIM, Observation};
use crate::scene::{
    DESK_HALF_EXTENTS, DRAWER_CLOSED_POS, DRAWER_INTERIOR, LEFT_COMPARTMENT, RIGHT_COMPARTMENT,
};
use crate::task::Task;

/// Every detector threshold, in one place. Lengths in metres, angles in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Drawer opening below which it counts as closed (m).
    pub drawer_closed: f64,
    /// Drawer opening above which it counts as open (m).
    pub drawer_open: f64,
    /// Door position below which it counts as left / closed (m).
    pub door_left: f64,
    /// Door position above which it counts as right / open (m).
    pub door_right: f64,
    /// |z component of the block's long axis| below which the block is flat (1).
    pub flat_tilt: f64,
    /// |z component of the block's long axis| above which the block is upright (1).
    pub upright_tilt: f64,
    /// Highest block-centre height that still counts as resting on the desk (m); an upright
    /// block's centre rests at 5 cm, a flat one's at 2 to 2.5 cm.
    pub desk_rest_z: f64,
    /// Highest block-centre height of a flat block resting on the desk (m).
    pub flat_rest_z: f64,
    /// How far the grasp tasks must lift the block above its start height (m).
    pub lift_height: f64,
    /// Largest grasp-centre to block-centre distance at which the block counts as held (m).
    pub hold_distance: f64,
    /// The rotation the rotate tasks must achieve (rad, counter-clockwise positive).
    pub rotate_angle: f64,
    /// Tolerance on that rotation (rad).
    pub rotate_tolerance: f64,
    /// Highest block-centre height allowed during a rotation (m): the block stays at the desk.
    pub rotate_max_z: f64,
    /// How far the sweep-left/right tasks must move the block along x (m).
    pub sweep_distance: f64,
    /// Highest block-centre height allowed during a sweep (m).
    pub sweep_max_z: f64,
    /// How far the block's centre may rise above its height at the sweep's start (m): a swept
    /// block is pushed along the desk, never lifted (a carried one rises by centimetres).
    pub sweep_lift: f64,
    /// Largest horizontal grasp-centre to block-centre distance at which the block counts as
    /// grasped between the pads (m). A pad pushing the block from behind keeps its grasp
    /// centre at least half the block's depth plus half a pad (3 cm) away.
    pub grasp_distance: f64,
    /// Largest vertical grasp-centre to block-centre distance of a grasp (m).
    pub grasp_height: f64,
    /// Largest pad opening of a grasp (m): the pads are closed on the 4 or 5 cm block.
    pub grasp_max_opening: f64,
    /// Drawer opening the block must be in (for sweep object) (m).
    pub drawer_open_for_block: f64,
    /// Highest block-centre height (above the compartment floor) that counts as in the shelf (m).
    pub shelf_rest_z: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            drawer_closed: 0.03,
            drawer_open: 0.15,
            door_left: 0.10,
            door_right: 0.40,
            flat_tilt: 0.3,
            upright_tilt: 0.8,
            desk_rest_z: 0.065,
            flat_rest_z: 0.04,
            lift_height: 0.05,
            hold_distance: 0.05,
            rotate_angle: std::f64::consts::FRAC_PI_2,
            rotate_tolerance: 0.35,
            rotate_max_z: 0.12,
            sweep_distance: 0.10,
            sweep_max_z: 0.08,
            sweep_lift: 0.008,
            grasp_distance: 0.022,
            grasp_height: 0.04,
            grasp_max_opening: 0.07,
            drawer_open_for_block: 0.10,
            shelf_rest_z: 0.06,
        }
    }
}

/// Where the block is, coarsely.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Region {
    /// Resting on (or just above) the desk top, in front of the cabinet.
    Desk,
    /// Inside the drawer (wherever the drawer is).
    Drawer,
    /// Inside one of the cabinet compartments, low (resting on its floor).
    Shelf,
    /// Anywhere else (held up in the air, on the cabinet roof, fallen off).
    Elsewhere,
}

fn obs_of(s: &[f64]) -> Option<Observation> {
    let arr: [f64; OBS_DIM] = s.try_into().ok()?;
    arr.iter()
        .all(|v| v.is_finite())
        .then_some(Observation(arr))
}

impl Thresholds {
    /// The block's coarse region in an observation.
    pub fn region(&self, o: &Observation) -> Region {
        let [x, y, z] = o.block_pos();
        if self.over_desk(o) && z < self.desk_rest_z {
            return Region::Desk;
        }
        let dy = DRAWER_CLOSED_POS[1] - o.drawer_opening();
        let in_drawer_xy = x > DRAWER_CLOSED_POS[0] + DRAWER_INTERIOR[0][0]
            && x < DRAWER_CLOSED_POS[0] + DRAWER_INTERIOR[0][1]
            && y > dy + DRAWER_INTERIOR[1][0]
            && y < dy + DRAWER_INTERIOR[1][1];
        if in_drawer_xy && z < 0.0 && z > DRAWER_CLOSED_POS[2] - 0.06 {
            return Region::Drawer;
        }
        for c in [LEFT_COMPARTMENT, RIGHT_COMPARTMENT] {
            let inside = x > c[0][0] && x < c[0][1] && y > c[1][0] && y < c[1][1];
            if inside && z > c[2][0] && z < c[2][0] + self.shelf_rest_z {
                return Region::Shelf;
            }
        }
        Region::Elsewhere
    }

    /// Whether the block's centre is over the desk's free surface (in front of the shelf), at
    /// any height above it: resting there ([`Region::Desk`]), held or falling.
    pub fn over_desk(&self, o: &Observation) -> bool {
        let [x, y, z] = o.block_pos();
        x.abs() < DESK_HALF_EXTENTS[0]
            && y > -DESK_HALF_EXTENTS[1]
            && y < LEFT_COMPARTMENT[1][0] - 0.02
            && z > 0.0
    }

    /// Whether the block's long axis is horizontal.
    pub fn is_flat(&self, o: &Observation) -> bool {
        o.block_x_axis()[2].abs() < self.flat_tilt
    }

    /// Whether the block's long axis is vertical.
    pub fn is_upright(&self, o: &Observation) -> bool {
        o.block_x_axis()[2].abs() > self.upright_tilt
    }

    /// Block lying flat and resting on the desk.
    pub fn flat_on_desk(&self, o: &Observation) -> bool {
        self.region(o) == Region::Desk && self.is_flat(o) && o.block_pos()[2] < self.flat_rest_z
    }

    /// Block standing upright on the desk.
    pub fn upright_on_desk(&self, o: &Observation) -> bool {
        self.region(o) == Region::Desk && self.is_upright(o)
    }

    /// Whether the grasp centre is close enough to the block to be holding it.
    pub fn held(&self, o: &Observation) -> bool {
        let e = o.ee_pos();
        let b = o.block_pos();
        let d = (0..3).map(|k| (e[k] - b[k]).powi(2)).sum::<f64>().sqrt();
        d < self.hold_distance
    }

    /// Whether the block is grasped: between the pads (horizontally within
    /// [`Thresholds::grasp_distance`] of the grasp centre, vertically within
    /// [`Thresholds::grasp_height`]) with the pads closed on it. Stricter than
    /// [`Thresholds::held`], which a pad pushing the block also satisfies.
    pub fn grasped(&self, o: &Observation) -> bool {
        let e = o.ee_pos();
        let b = o.block_pos();
        (e[0] - b[0]).hypot(e[1] - b[1]) < self.grasp_distance
            && (e[2] - b[2]).abs() < self.grasp_height
            && o.gripper_opening() < self.grasp_max_opening
    }
}

/// Signed angle (rad) from the horizontal projection of `a` to that of `b`, in (-pi, pi].
pub fn planar_angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let cross = a[0] * b[1] - a[1] * b[0];
    let dot = a[0] * b[0] + a[1] * b[1];
    cross.atan2(dot)
}

/// One task's detector as a state machine over a segment: built from the segment's start
/// observation, fed the following observations one at a time.
///
/// The tracker *arms* at the first observation (the start included) that satisfies the task's
/// start condition (e.g. "drawer closed" for open drawer); displacements, lift heights and the
/// rotation are measured from that observation. A broken path constraint (e.g. the block
/// lifted too high during a rotation) disarms it until the start condition holds again.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskTracker {
    task: Task,
    th: Thresholds,
    /// The observation the tracker armed at.
    armed: Option<Observation>,
    /// The last observation fed (for the continuous yaw integral).
    prev: Option<Observation>,
    /// Block rotation about z accumulated since arming, without wrapping (rad).
    yaw_travel: f64,
    /// Whether the task has completed.
    done: bool,
}

impl TaskTracker {
    /// A tracker for `task` over a segment starting at `start`.
    pub fn new(task: Task, th: Thresholds, start: &[f64]) -> Self {
        let mut t = Self {
            task,
            th,
            armed: None,
            prev: None,
            yaw_travel: 0.0,
            done: false,
        };
        if let Some(o) = obs_of(start) {
            t.arm_if_ready(&o);
            t.prev = Some(o);
        }
        t
    }

    /// The task tracked.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Whether the task has completed.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Whether the start condition has been met (and not broken since).
    pub fn is_armed(&self) -> bool {
        self.armed.is_some()
    }

    fn arm_if_ready(&mut self, o: &Observation) {
        if start_ok(self.task, &self.th, o) {
            self.armed = Some(*o);
            self.yaw_travel = 0.0;
        }
    }

    /// Feeds the next observation; returns whether the task is complete (now or before).
    /// An observation of the wrong length or with non-finite entries is skipped.
    pub fn feed(&mut self, state: &[f64]) -> bool {
        if self.done {
            return true;
        }
        let Some(o) = obs_of(state) else {
            return false;
        };
        if let Some(p) = self.prev {
            self.yaw_travel += planar_angle(p.block_x_axis(), o.block_x_axis());
        }
        self.prev = Some(o);
        let Some(start) = self.armed else {
            self.arm_if_ready(&o);
            return false;
        };
        if !path_holds(self.task, &self.th, &start, &o) {
            self.armed = None;
            self.arm_if_ready(&o);
            return false;
        }
        if goal_holds(self.task, &self.th, &start, &o, self.yaw_travel) {
            self.done = true;
        }
        self.done
    }
}

/// What the segment's start observation must satisfy.
fn start_ok(task: Task, th: &Thresholds, s: &Observation) -> bool {
    match task {
        Task::OpenDrawer => s.drawer_opening() < th.drawer_closed,
        Task::CloseDrawer => s.drawer_opening() > th.drawer_open,
        Task::OpenSliding => s.door_position() < th.door_left,
        Task::CloseSliding => s.door_position() > th.door_right,
        // A push is a rising edge: the light must have been off.
        Task::PushRed => !s.light_on(0),
        Task::PushGreen => !s.light_on(1),
        Task::PushBlue => !s.light_on(2),
        Task::GraspLift => th.region(s) == Region::Drawer,
        Task::GraspUpright | Task::KnockObject => th.upright_on_desk(s),
        Task::GraspFlat
        | Task::RotateLeft
        | Task::RotateRight
        | Task::SweepLeft
        | Task::SweepRight
        | Task::PutInShelf => th.flat_on_desk(s),
        Task::SweepObject => th.region(s) == Region::Desk,
        Task::PullOutOfShelf => th.region(s) == Region::Shelf,
    }
}

/// Constraints every observation of the segment (up to completion) must satisfy.
///
/// A sweep pushes the block: it is never grasped and never rises more than
/// [`Thresholds::sweep_lift`] above its height at the start (sweep object's block may fall
/// into the drawer at the end, which only lowers it).
fn path_holds(task: Task, th: &Thresholds, s: &Observation, o: &Observation) -> bool {
    let [x, y, z] = o.block_pos();
    let over_desk = x.abs() < DESK_HALF_EXTENTS[0] && y.abs() < DESK_HALF_EXTENTS[1];
    let pushed = !th.grasped(o) && z < s.block_pos()[2] + th.sweep_lift;
    match task {
        Task::RotateLeft | Task::RotateRight => over_desk && z < th.rotate_max_z && th.is_flat(o),
        Task::SweepLeft | Task::SweepRight => over_desk && z < th.sweep_max_z && pushed,
        Task::SweepObject => pushed,
        _ => true,
    }
}

/// The goal condition at an observation `o` of a segment that started at `s`.
fn goal_holds(task: Task, th: &Thresholds, s: &Observation, o: &Observation, yaw: f64) -> bool {
    let lifted = o.block_pos()[2] > s.block_pos()[2] + th.lift_height && th.held(o);
    match task {
        Task::OpenDrawer => o.drawer_opening() > th.drawer_open,
        Task::CloseDrawer => o.drawer_opening() < th.drawer_closed,
        Task::OpenSliding => o.door_position() > th.door_right,
        Task::CloseSliding => o.door_position() < th.door_left,
        Task::PushRed => o.light_on(0),
        Task::PushGreen => o.light_on(1),
        Task::PushBlue => o.light_on(2),
        Task::GraspLift => th.region(o) == Region::Desk,
        Task::GraspUpright => lifted && th.is_upright(o),
        Task::GraspFlat => lifted && th.is_flat(o),
        Task::KnockObject => th.flat_on_desk(o),
        Task::SweepObject => {
            th.region(o) == Region::Drawer && o.drawer_opening() > th.drawer_open_for_block
        }
        Task::RotateLeft => {
            th.flat_on_desk(o) && (yaw - th.rotate_angle).abs() < th.rotate_tolerance
        }
        Task::RotateRight => {
            th.flat_on_desk(o) && (yaw + th.rotate_angle).abs() < th.rotate_tolerance
        }
        Task::SweepLeft => {
            th.flat_on_desk(o) && o.block_pos()[0] < s.block_pos()[0] - th.sweep_distance
        }
        Task::SweepRight => {
            th.flat_on_desk(o) && o.block_pos()[0] > s.block_pos()[0] + th.sweep_distance
        }
        Task::PutInShelf => th.region(o) == Region::Shelf,
        Task::PullOutOfShelf => th.region(o) == Region::Desk,
    }
}

/// Index (into `states`) of the observation at which `task` completes in the segment starting
/// at `start`, or `None` if it does not.
pub fn completion_index<S: AsRef<[f64]>>(
    task: Task,
    th: &Thresholds,
    start: &[f64],
    states: impl IntoIterator<Item = S>,
) -> Option<usize> {
    let mut tracker = TaskTracker::new(task, *th, start);
    for (i, s) in states.into_iter().enumerate() {
        if tracker.feed(s.as_ref()) {
            return Some(i);
        }
    }
    None
}

/// Index (into `states`) of the observation that shows a scripted execution of `task` done:
/// its goal state. For a lasting task that is the last state; for a transient one (a button
/// press, whose light goes out when the button is released) the last state in which the goal
/// condition still holds, since the end of the segment no longer shows it. `None` for an
/// empty segment or a transient task whose condition never held.
pub fn goal_index<S: AsRef<[f64]>>(task: Task, states: &[S]) -> Option<usize> {
    let last = states.len().checked_sub(1)?;
    if !task.is_transient() {
        return Some(last);
    }
    let th = Thresholds::default();
    states
        .iter()
        .rposition(|o| obs_of(o.as_ref()).is_some_and(|o| goal_holds(task, &th, &o, &o, 0.0)))
}

/// Whether `task` was done in the segment that starts at `start` and goes through `states`
/// (default thresholds).
pub fn detect<S: AsRef<[f64]>>(
    task: Task,
    start: &[f64],
    states: impl IntoIterator<Item = S>,
) -> bool {
    detect_with(task, &Thresholds::default(), start, states)
}

/// [`detect`] with explicit thresholds.
pub fn detect_with<S: AsRef<[f64]>>(
    task: Task,
    th: &Thresholds,
    start: &[f64],
    states: impl IntoIterator<Item = S>,
) -> bool {
    completion_index(task, th, start, states).is_some()
}

/// The tasks whose detectors fire on a segment (default thresholds), in [`Task::ALL`] order.
pub fn fired<S: AsRef<[f64]>>(start: &[f64], states: &[S]) -> Vec<Task> {
    Task::ALL
        .into_iter()
        .filter(|&t| detect(t, start, states.iter().map(AsRef::as_ref)))
        .collect()
}

/// "These tasks, in this order, each completing after the previous one": a
/// [`SuccessDetector`] over observation vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainDetector {
    /// The chain's tasks, in order.
    pub tasks: Vec<Task>,
    /// Detector thresholds.
    pub thresholds: Thresholds,
}

/// A chain detector's progress: how many tasks are done, and the tracker of the current one
/// (which holds the observation its segment started from).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainProgress {
    /// Index of the next task to complete (= the number done).
    pub next: usize,
    /// The observation the current task's segment started from.
    pub segment_start: Vec<f64>,
    /// The current task's detector state (`None` once every task is done).
    pub tracker: Option<TaskTracker>,
}

impl ChainDetector {
    /// A chain detector with default thresholds.
    pub fn new(tasks: Vec<Task>) -> Self {
        Self {
            tasks,
            thresholds: Thresholds::default(),
        }
    }

    fn begin(&self, next: usize, start: &[f64]) -> ChainProgress {
        ChainProgress {
            next,
            segment_start: start.to_vec(),
            tracker: self
                .tasks
                .get(next)
                .map(|&t| TaskTracker::new(t, self.thresholds, start)),
        }
    }

    /// Feeds one observation.
    fn step(&self, p: &mut ChainProgress, state: &[f64]) {
        let Some(tracker) = p.tracker.as_mut() else {
            return;
        };
        if tracker.feed(state) {
            *p = self.begin(p.next + 1, state);
        }
    }

    /// Judges a whole trajectory (root first) without going through edges.
    pub fn check_whole<S: AsRef<[f64]>>(&self, trajectory: &[S]) -> bool {
        !trajectory.is_empty() && self.tasks_done_whole(trajectory) >= self.tasks.len()
    }

    /// How many of the chain's tasks a whole trajectory (root first) completes in order.
    pub fn tasks_done_whole<S: AsRef<[f64]>>(&self, trajectory: &[S]) -> usize {
        let Some((root, rest)) = trajectory.split_first() else {
            return 0;
        };
        let mut p = self.begin(0, root.as_ref());
        for s in rest {
            self.step(&mut p, s.as_ref());
        }
        p.next
    }
}

impl<S: AsRef<[f64]>> SuccessDetector<S> for ChainDetector {
    type Progress = ChainProgress;

    fn start(&self, root: &S) -> ChainProgress {
        self.begin(0, root.as_ref())
    }

    fn advance(&self, progress: &ChainProgress, _prev: &S, states: &[S]) -> ChainProgress {
        let mut p = progress.clone();
        for s in states {
            if p.tracker.is_none() {
                break;
            }
            self.step(&mut p, s.as_ref());
        }
        p
    }

    fn is_success(&self, progress: &ChainProgress) -> bool {
        progress.next >= self.tasks.len()
    }

    fn score(&self, progress: &ChainProgress) -> f64 {
        if self.tasks.is_empty() {
            1.0
        } else {
            progress.next as f64 / self.tasks.len() as f64
        }
    }
}
