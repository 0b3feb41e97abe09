//! The symbolic model of the playground: a small discrete state, each task's precondition and
//! effect on it, the reset distribution's symbolic start states, and the enumeration of Chain-k
//! (every valid sequence of k tasks).
//!
//! # The symbolic state
//!
//! [`SymState`] holds only what decides which tasks can run:
//!
//! * the drawer, [`Drawer::Open`] or [`Drawer::Closed`];
//! * the sliding door, [`Door::Left`] or [`Door::Right`]. The paper opens the door "from left to
//!   right" and closes it "from right to left", so `Left` is closed and `Right` is open. The
//!   cabinet has one shelf compartment for the block, and it sits behind the door's closed
//!   (left) position: the shelf is reachable only while the door is on the right (open). Opening
//!   the door is what gives the shelf tasks a prerequisite, as opening the drawer does for
//!   sweeping and grasp-lift;
//! * the block ([`Block`]): in the drawer, in the shelf, or on the desk, where it also has a pose
//!   ([`Pose::Flat`] or [`Pose::Upright`]) and a coarse position along the desk
//!   ([`DeskSpot`]: left, centre or right third of the span the block may occupy). The spot
//!   exists only for sweep left / sweep right, which move the block "a set distance": the block
//!   must not be swept off the desk or into the cabinet wall, so sweeping left needs room on the
//!   left. Orientation about the vertical axis is not tracked: a rectangular block lying flat can
//!   always be turned 90° either way.
//!
//! The buttons are not in the state. Their lights are on only while they are pressed, so
//! pushing one changes nothing that lasts; the buttons sit where the sliding door never covers
//! them, so pushing one has no precondition either (the scene must keep it that way).
//!
//! Every combination of the fields is physically possible (a closed drawer may hold the block,
//! the door may cover a shelf with the block in it), so [`SymState::all`] is the whole
//! 2 × 2 × 8 = 32-state space and every task's effect stays inside it.
//!
//! # The tasks
//!
//! Each task has a list of [`Requirement`]s (its precondition, [`Task::requirements`]) and an
//! effect ([`Task::effect`]). Where the paper's one-line descriptions say what a task needs, the
//! model follows them literally:
//!
//! | task | needs | effect |
//! |---|---|---|
//! | `grasp_lift` | block in drawer, drawer open | block flat on the desk, centre |
//! | `grasp_upright` | block upright on the desk | none (see below) |
//! | `grasp_flat` | block flat on the desk | none (see below) |
//! | `open_sliding` | door left (closed) | door right |
//! | `close_sliding` | door right (open) | door left |
//! | `open_drawer` | drawer closed | drawer open |
//! | `close_drawer` | drawer open (a block inside is fine) | drawer closed |
//! | `sweep_object` | block on the desk (any pose), drawer open | block in drawer |
//! | `knock_object` | block upright on the desk | block flat, same spot |
//! | `push_red/green/blue` | nothing | none (transient) |
//! | `rotate_left/right` | block flat on the desk | none (yaw is not tracked) |
//! | `sweep_left` | block flat on the desk, not at the left end | one spot to the left |
//! | `sweep_right` | block flat on the desk, not at the right end | one spot to the right |
//! | `put_in_shelf` | block flat on the desk, shelf reachable (door right) | block in shelf |
//! | `pull_out_of_shelf` | block in shelf, shelf reachable (door right) | block flat on the desk, centre |
//!
//! The grasp tasks "grasp a block … and lift it to a desired position": the paper gives them a
//! precondition on the block's pose (upright / flat) but no lasting effect. The block ends the
//! task held above the spot it came from, in the pose it had, and the next task's controller
//! sets it down first; symbolically nothing changes. (In particular `grasp_upright` needs an
//! upright block and `grasp_flat` a flat one; neither changes the pose. Only the reset makes a
//! block upright, only `knock_object` makes it flat again.) `sweep_object` says "a block from
//! the desk" without "lying flat" (unlike sweep left/right and put into shelf), so an upright
//! block may be swept too. Where a task puts the block down somewhere new (`grasp_lift`,
//! `pull_out_of_shelf`) it lands flat in the centre of the desk.
//!
//! # Chains
//!
//! A chain is a sequence of tasks whose preconditions hold in turn, starting from a state of the
//! reset distribution ([`reset_states`]). [`chains`] enumerates Chain-k: every such sequence of
//! k tasks that at least one reset state admits, together with the reset states that admit it,
//! in lexicographic order of [`Task::ALL`].
//!
//! The paper: "multi-stage tasks are constructed by considering all valid N-stage transitions
//! between a set of 18 core short-horizon manipulation tasks … Chain-4 … results in 925 unique
//! task chains", "sequences of chained short-horizon tasks generated in a feasible order". It
//! does not say whether a task may occur twice, which start states count, or how "valid" is
//! decided. [`Repetition`] covers the first question; [`Repetition::Distinct`] (each task at
//! most once per chain) is the one [`chains`] uses, because a chain is a sequence of
//! *transitions between* tasks and "unique task chains" reads as sequences of different tasks;
//! it also drops degenerate chains such as four button pushes or drawer open/close/open/close.
//!
//! Counts for k = 1, 2, 3, 4 with this model and the 32 reset states:
//!
//! | repetition | k = 1 | k = 2 | k = 3 | k = 4 |
//! |---|---|---|---|---|
//! | [`Repetition::Distinct`] (used by [`chains`]) | 18 | 243 | 2 746 | 27 007 |
//! | [`Repetition::NoImmediateRepeat`] | 18 | 243 | 2 867 | 31 351 |
//! | [`Repetition::Any`] | 18 | 252 | 3 123 | 36 179 |
//!
//! None of these is the paper's 925, and no reasonable variant of the model gets close. With
//! distinct tasks, Chain-4 has 28 944 chains if the shelf is reachable whatever the door;
//! 22 447 if the buttons can be reached only with the door open; 26 687 if the reset never puts
//! the block in a closed drawer (or never behind the closed door), 26 367 if neither; 26 792 if
//! `sweep_object` needs a flat block; 27 007 without desk spots (with distinct tasks the spots
//! change which starts admit a chain, never whether one does); 14 118 if the tasks of a chain
//! must come from different Table 2 families; 6 120 if they must touch different objects. A
//! single fixed start state gives anything from 499 (drawer and door closed, block in the
//! drawer) to 8 890 (drawer and door open, block flat in the centre of the desk). The buttons
//! alone rule 925 out: they have no precondition and no effect, so each of the 1 147
//! button-free three-task chains yields 12 four-task chains with one button push (13 764), and
//! the 15 other tasks by themselves already form 7 591 four-task chains. 925 ≈ 5.5⁴, about 5.5
//! admissible next tasks per step, which needs a far sparser transition relation than the
//! physics gives, most likely the task-to-task transitions of Lynch et al.'s play data or of
//! their per-task evaluation start states, which the paper does not list. The difference is
//! one of *definition*, not a modelling error: this crate's Chain-4 is the physically feasible
//! one. An evaluation that wants a set of the paper's size should draw a seeded sample of 925
//! chains from [`chains`]`(4)` (stratified by [`TaskFamily`] if Table 2 is to be reproduced).

use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::task::{Task, TaskFamily};

/// The number of Chain-4 chains the paper reports (Section 4, "Long-horizon evaluation").
pub const PAPER_CHAIN4_COUNT: usize = 925;

/// The longest chains [`chains`] is asked to enumerate from the command line: Chain-6 has
/// millions of chains, and every length beyond multiplies them by about ten.
pub const MAX_ENUMERATED_LENGTH: usize = 6;

/// The desk drawer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Drawer {
    /// Pulled out: the block can be swept in or lifted out.
    Open,
    /// Pushed in (it may still hold the block).
    Closed,
}

/// The sliding door of the cabinet.
///
/// `Left` is closed: the door covers the shelf compartment. `Right` is open: the shelf is
/// reachable. (The paper opens the door "from left to right".)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Door {
    /// Slid to the left: closed, covering the shelf.
    Left,
    /// Slid to the right: open, the shelf is reachable.
    Right,
}

impl Door {
    /// Whether the block's shelf compartment can be reached past the door.
    pub const fn shelf_reachable(self) -> bool {
        matches!(self, Door::Right)
    }
}

/// How the block rests on the desk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pose {
    /// Lying on one of its large faces.
    Flat,
    /// Standing on one of its small faces.
    Upright,
}

/// A coarse position of the block along the desk's left-right axis: which third of the span the
/// block may occupy its centre is in. Sweep left / right move it by one third.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeskSpot {
    /// The left third: no room to sweep further left.
    Left,
    /// The middle third.
    Center,
    /// The right third: no room to sweep further right.
    Right,
}

impl DeskSpot {
    /// Every spot, left to right.
    pub const ALL: [DeskSpot; 3] = [DeskSpot::Left, DeskSpot::Center, DeskSpot::Right];

    /// The next spot to the left, if there is room.
    pub const fn left_of(self) -> Option<DeskSpot> {
        match self {
            DeskSpot::Left => None,
            DeskSpot::Center => Some(DeskSpot::Left),
            DeskSpot::Right => Some(DeskSpot::Center),
        }
    }

    /// The next spot to the right, if there is room.
    pub const fn right_of(self) -> Option<DeskSpot> {
        match self {
            DeskSpot::Left => Some(DeskSpot::Center),
            DeskSpot::Center => Some(DeskSpot::Right),
            DeskSpot::Right => None,
        }
    }

    const fn name(self) -> &'static str {
        match self {
            DeskSpot::Left => "left",
            DeskSpot::Center => "centre",
            DeskSpot::Right => "right",
        }
    }
}

/// Where the block is, without its pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockPlace {
    /// On the desk surface.
    Desk,
    /// Inside the drawer (open or closed).
    Drawer,
    /// Inside the shelf compartment behind the sliding door.
    Shelf,
}

/// The block's symbolic state. Pose and spot only mean something on the desk, so they live in
/// that variant alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Block {
    /// On the desk surface.
    OnDesk {
        /// Flat or upright.
        pose: Pose,
        /// Which third of the desk it is in.
        spot: DeskSpot,
    },
    /// Inside the drawer.
    InDrawer,
    /// Inside the shelf compartment.
    InShelf,
}

impl Block {
    /// Every block state: on the desk in each pose and spot, then in the drawer, in the shelf.
    pub const ALL: [Block; 8] = [
        Block::OnDesk {
            pose: Pose::Flat,
            spot: DeskSpot::Left,
        },
        Block::OnDesk {
            pose: Pose::Flat,
            spot: DeskSpot::Center,
        },
        Block::OnDesk {
            pose: Pose::Flat,
            spot: DeskSpot::Right,
        },
        Block::OnDesk {
            pose: Pose::Upright,
            spot: DeskSpot::Left,
        },
        Block::OnDesk {
            pose: Pose::Upright,
            spot: DeskSpot::Center,
        },
        Block::OnDesk {
            pose: Pose::Upright,
            spot: DeskSpot::Right,
        },
        Block::InDrawer,
        Block::InShelf,
    ];

    /// Where the block is.
    pub const fn place(self) -> BlockPlace {
        match self {
            Block::OnDesk { .. } => BlockPlace::Desk,
            Block::InDrawer => BlockPlace::Drawer,
            Block::InShelf => BlockPlace::Shelf,
        }
    }

    /// The block's pose if it is on the desk.
    pub const fn pose(self) -> Option<Pose> {
        match self {
            Block::OnDesk { pose, .. } => Some(pose),
            Block::InDrawer | Block::InShelf => None,
        }
    }

    /// The block's spot if it is on the desk.
    pub const fn spot(self) -> Option<DeskSpot> {
        match self {
            Block::OnDesk { spot, .. } => Some(spot),
            Block::InDrawer | Block::InShelf => None,
        }
    }
}

impl fmt::Display for Block {
    /// E.g. "lying flat on the desk (centre)", "in the drawer".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Block::OnDesk {
                pose: Pose::Flat,
                spot,
            } => write!(f, "lying flat on the desk ({})", spot.name()),
            Block::OnDesk {
                pose: Pose::Upright,
                spot,
            } => write!(f, "standing upright on the desk ({})", spot.name()),
            Block::InDrawer => f.write_str("in the drawer"),
            Block::InShelf => f.write_str("in the shelf"),
        }
    }
}

/// The symbolic state of the scene: everything that decides which tasks can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SymState {
    /// The drawer.
    pub drawer: Drawer,
    /// The sliding door.
    pub door: Door,
    /// The block.
    pub block: Block,
}

impl SymState {
    /// A state from its parts.
    pub const fn new(drawer: Drawer, door: Door, block: Block) -> Self {
        SymState {
            drawer,
            door,
            block,
        }
    }

    /// The whole symbolic state space (32 states), drawer-major, then door, then
    /// [`Block::ALL`] order.
    pub fn all() -> Vec<SymState> {
        let mut states = Vec::with_capacity(32);
        for drawer in [Drawer::Open, Drawer::Closed] {
            for door in [Door::Left, Door::Right] {
                for block in Block::ALL {
                    states.push(SymState::new(drawer, door, block));
                }
            }
        }
        states
    }

    /// Whether the shelf can be reached past the sliding door.
    pub const fn shelf_reachable(&self) -> bool {
        self.door.shelf_reachable()
    }

    /// Whether `task`'s precondition holds here.
    pub fn admits(&self, task: Task) -> bool {
        task.precondition(self).is_ok()
    }
}

impl fmt::Display for SymState {
    /// E.g. "drawer closed, door left (closed), block lying flat on the desk (centre)".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let drawer = match self.drawer {
            Drawer::Open => "open",
            Drawer::Closed => "closed",
        };
        let door = match self.door {
            Door::Left => "left (closed)",
            Door::Right => "right (open)",
        };
        write!(f, "drawer {drawer}, door {door}, block {}", self.block)
    }
}

/// The symbolic states the environment's reset produces.
///
/// All 32 states of [`SymState::all`]: drawer open or closed × door left or right × block flat
/// or upright on the desk in each third, in the drawer, or in the shelf. The block is put in the
/// drawer with the drawer closed too (so that "open the drawer, lift the block out" is a chain)
/// and in the shelf with the door closed (so that "open the door, pull the block out" is). The
/// reset must therefore be able to place the block inside a closed drawer and behind a closed
/// door; if it cannot, drop those states here and the counts in the module docs change
/// (the block never in a closed drawer: Chain-4 has 26 687 chains instead of 27 007).
pub fn reset_states() -> Vec<SymState> {
    SymState::all()
}

/// Which reset states a start is drawn from, and the seed of the draw: what `belt plan
/// --start` reads ([`StartSpec::from_str`](std::str::FromStr)). A field left out matches every
/// value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StartSpec {
    /// The drawer, if fixed.
    pub drawer: Option<Drawer>,
    /// The door, if fixed.
    pub door: Option<Door>,
    /// The block, if fixed.
    pub block: Option<BlockSpec>,
    /// Seeds the draw among the matching reset states and the continuous pose.
    pub seed: u64,
}

/// The block part of a [`StartSpec`]: one [`Block`] state, or every desk state of one pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockSpec {
    /// Exactly this block state.
    Exactly(Block),
    /// On the desk in this pose, in any spot.
    OnDesk(Pose),
}

/// The names `block=` takes, with what each matches.
const BLOCK_NAMES: [(&str, BlockSpec); 10] = {
    use BlockSpec::{Exactly, OnDesk};
    const fn desk(pose: Pose, spot: DeskSpot) -> BlockSpec {
        Exactly(Block::OnDesk { pose, spot })
    }
    [
        ("flat", OnDesk(Pose::Flat)),
        ("flat_left", desk(Pose::Flat, DeskSpot::Left)),
        ("flat_center", desk(Pose::Flat, DeskSpot::Center)),
        ("flat_right", desk(Pose::Flat, DeskSpot::Right)),
        ("upright", OnDesk(Pose::Upright)),
        ("upright_left", desk(Pose::Upright, DeskSpot::Left)),
        ("upright_center", desk(Pose::Upright, DeskSpot::Center)),
        ("upright_right", desk(Pose::Upright, DeskSpot::Right)),
        ("in_drawer", Exactly(Block::InDrawer)),
        ("in_shelf", Exactly(Block::InShelf)),
    ]
};

/// The names `drawer=` takes.
const DRAWER_NAMES: [(&str, Drawer); 2] = [("open", Drawer::Open), ("closed", Drawer::Closed)];
/// The names `door=` takes.
const DOOR_NAMES: [(&str, Door); 2] = [("left", Door::Left), ("right", Door::Right)];

/// The value `name` names in `table`.
fn by_name<T: Copy>(table: &[(&str, T)], name: &str) -> Option<T> {
    table.iter().find(|(n, _)| *n == name).map(|&(_, x)| x)
}

/// The name of `x` in `table`.
fn name_of<T: PartialEq>(table: &[(&'static str, T)], x: &T) -> &'static str {
    table.iter().find(|(_, y)| y == x).map_or("?", |(n, _)| n)
}

impl StartSpec {
    /// Every reset state, drawn with `seed`.
    pub const fn seeded(seed: u64) -> Self {
        StartSpec {
            drawer: None,
            door: None,
            block: None,
            seed,
        }
    }

    /// Whether `state` matches every field given.
    pub fn admits(&self, state: &SymState) -> bool {
        self.drawer.is_none_or(|d| d == state.drawer)
            && self.door.is_none_or(|d| d == state.door)
            && self.block.is_none_or(|b| match b {
                BlockSpec::Exactly(block) => block == state.block,
                BlockSpec::OnDesk(pose) => {
                    matches!(state.block, Block::OnDesk { pose: p, .. } if p == pose)
                }
            })
    }
}

impl fmt::Display for StartSpec {
    /// The form [`StartSpec::from_str`](std::str::FromStr) reads: the bare seed when no field
    /// is fixed, else e.g. `drawer=closed,block=in_drawer,seed=3`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if let Some(d) = self.drawer {
            parts.push(format!("drawer={}", name_of(&DRAWER_NAMES, &d)));
        }
        if let Some(d) = self.door {
            parts.push(format!("door={}", name_of(&DOOR_NAMES, &d)));
        }
        if let Some(b) = self.block {
            parts.push(format!("block={}", name_of(&BLOCK_NAMES, &b)));
        }
        if parts.is_empty() {
            return write!(f, "{}", self.seed);
        }
        parts.push(format!("seed={}", self.seed));
        f.write_str(&parts.join(","))
    }
}

/// A `--start` that is neither a seed nor a start description.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error(
    "invalid start {spec:?}: {reason}; accepted: a seed (e.g. 2), or key=value pairs joined by \
     commas, each key at most once: drawer=open|closed, door=left|right (left is closed), \
     block={} (flat or upright alone: any of its three desk spots), seed=N (the draw among \
     the matching reset states, and the pose); e.g. drawer=closed,block=in_drawer,seed=3",
    block_names()
)]
pub struct BadStartSpec {
    /// What was given.
    pub spec: String,
    /// What is wrong with it.
    pub reason: String,
}

fn block_names() -> String {
    BLOCK_NAMES.map(|(name, _)| name).join("|")
}

impl std::str::FromStr for StartSpec {
    type Err = BadStartSpec;

    /// A bare number is a seed over every reset state ([`StartSpec::seeded`]); otherwise
    /// `key=value` pairs, e.g. `drawer=open,door=right,block=flat,seed=4`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |reason: String| BadStartSpec {
            spec: s.to_owned(),
            reason,
        };
        let s = s.trim();
        if let Ok(seed) = s.parse::<u64>() {
            return Ok(StartSpec::seeded(seed));
        }
        if !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad(format!("seed {s} is above {}", u64::MAX)));
        }
        let mut spec = StartSpec::default();
        let mut seen: Vec<&str> = Vec::new();
        for part in s.split(',').map(str::trim) {
            if part.is_empty() {
                return Err(bad(if s.is_empty() {
                    "it is empty".into()
                } else {
                    "it has an empty part (a comma too many?)".into()
                }));
            }
            let Some((key, value)) = part.split_once('=').map(|(k, v)| (k.trim(), v.trim())) else {
                return Err(bad(format!("{part:?} is not a seed or a key=value pair")));
            };
            if seen.contains(&key) {
                return Err(bad(format!("{key} is given twice")));
            }
            seen.push(key);
            let unknown = |what: &str| bad(format!("unknown {key} {value:?}; {what}"));
            match key {
                "drawer" => {
                    spec.drawer = Some(
                        by_name(&DRAWER_NAMES, value)
                            .ok_or_else(|| unknown("the drawer is open or closed"))?,
                    );
                }
                "door" => {
                    spec.door = Some(
                        by_name(&DOOR_NAMES, value)
                            .ok_or_else(|| unknown("the door is left or right"))?,
                    );
                }
                "block" => {
                    spec.block = Some(
                        by_name(&BLOCK_NAMES, value)
                            .ok_or_else(|| unknown("see the block names"))?,
                    );
                }
                "seed" => {
                    spec.seed = value.parse().map_err(|_| {
                        bad(format!(
                            "seed {value:?} is not a whole number from 0 to {}",
                            u64::MAX
                        ))
                    })?;
                }
                _ => return Err(bad(format!("unknown key {key:?}"))),
            }
        }
        Ok(spec)
    }
}

/// One condition of a task's precondition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Requirement {
    /// The drawer is open.
    DrawerOpen,
    /// The drawer is closed.
    DrawerClosed,
    /// The sliding door is on the left (closed).
    DoorLeft,
    /// The sliding door is on the right (open).
    DoorRight,
    /// The shelf is reachable: the sliding door is on the right.
    ShelfReachable,
    /// The block is on the desk, in any pose.
    BlockOnDesk,
    /// The block lies flat on the desk.
    BlockFlatOnDesk,
    /// The block stands upright on the desk.
    BlockUprightOnDesk,
    /// The block is in the drawer.
    BlockInDrawer,
    /// The block is in the shelf.
    BlockInShelf,
    /// The block (on the desk) has room to be swept to the left.
    RoomOnTheLeft,
    /// The block (on the desk) has room to be swept to the right.
    RoomOnTheRight,
}

impl Requirement {
    /// Whether the requirement holds in `state`.
    pub fn is_met(self, state: &SymState) -> bool {
        match self {
            Requirement::DrawerOpen => state.drawer == Drawer::Open,
            Requirement::DrawerClosed => state.drawer == Drawer::Closed,
            Requirement::DoorLeft => state.door == Door::Left,
            Requirement::DoorRight => state.door == Door::Right,
            Requirement::ShelfReachable => state.shelf_reachable(),
            Requirement::BlockOnDesk => state.block.place() == BlockPlace::Desk,
            Requirement::BlockFlatOnDesk => state.block.pose() == Some(Pose::Flat),
            Requirement::BlockUprightOnDesk => state.block.pose() == Some(Pose::Upright),
            Requirement::BlockInDrawer => state.block == Block::InDrawer,
            Requirement::BlockInShelf => state.block == Block::InShelf,
            Requirement::RoomOnTheLeft => state.block.spot().is_some_and(|s| s != DeskSpot::Left),
            Requirement::RoomOnTheRight => state.block.spot().is_some_and(|s| s != DeskSpot::Right),
        }
    }

    /// What is required, as the object of "needs …".
    pub const fn description(self) -> &'static str {
        match self {
            Requirement::DrawerOpen => "the drawer open",
            Requirement::DrawerClosed => "the drawer closed",
            Requirement::DoorLeft => "the sliding door on the left (closed)",
            Requirement::DoorRight => "the sliding door on the right (open)",
            Requirement::ShelfReachable => {
                "the shelf reachable, i.e. the sliding door on the right (open)"
            }
            Requirement::BlockOnDesk => "the block on the desk",
            Requirement::BlockFlatOnDesk => "the block lying flat on the desk",
            Requirement::BlockUprightOnDesk => "the block standing upright on the desk",
            Requirement::BlockInDrawer => "the block in the drawer",
            Requirement::BlockInShelf => "the block in the shelf",
            Requirement::RoomOnTheLeft => "room on the desk to the left of the block",
            Requirement::RoomOnTheRight => "room on the desk to the right of the block",
        }
    }

    /// What `state` has instead, as a clause after "but …" (meaningful when the requirement is
    /// not met).
    pub fn observed(self, state: &SymState) -> String {
        match self {
            Requirement::DrawerOpen | Requirement::DrawerClosed => match state.drawer {
                Drawer::Open => "the drawer is open".to_owned(),
                Drawer::Closed => "the drawer is closed".to_owned(),
            },
            Requirement::DoorLeft | Requirement::DoorRight => match state.door {
                Door::Left => "the sliding door is on the left (closed)".to_owned(),
                Door::Right => "the sliding door is on the right (open)".to_owned(),
            },
            Requirement::ShelfReachable => match state.door {
                Door::Left => "the sliding door is on the left, covering the shelf".to_owned(),
                Door::Right => "the sliding door is on the right (open)".to_owned(),
            },
            Requirement::RoomOnTheLeft | Requirement::RoomOnTheRight => match state.block {
                Block::OnDesk {
                    spot: DeskSpot::Left,
                    ..
                } if self == Requirement::RoomOnTheLeft => {
                    "the block is already at the left end of the desk".to_owned()
                }
                Block::OnDesk {
                    spot: DeskSpot::Right,
                    ..
                } if self == Requirement::RoomOnTheRight => {
                    "the block is already at the right end of the desk".to_owned()
                }
                block => format!("the block is {block}"),
            },
            Requirement::BlockOnDesk
            | Requirement::BlockFlatOnDesk
            | Requirement::BlockUprightOnDesk
            | Requirement::BlockInDrawer
            | Requirement::BlockInShelf => format!("the block is {}", state.block),
        }
    }
}

impl fmt::Display for Requirement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.description())
    }
}

/// A task's precondition does not hold: which task, which requirement, and in what state.
///
/// Displays as e.g. "sweep_object needs the drawer open, but the drawer is closed".
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{task} needs {requirement}, but {}", .requirement.observed(.state))]
pub struct PreconditionError {
    /// The task that cannot run.
    pub task: Task,
    /// The first of its requirements that fails.
    pub requirement: Requirement,
    /// The state it was asked to run in.
    pub state: SymState,
}

impl Task {
    /// The conditions this task needs, checked in this order (see the module docs' table).
    pub const fn requirements(self) -> &'static [Requirement] {
        use Requirement as R;
        match self {
            Task::GraspLift => &[R::BlockInDrawer, R::DrawerOpen],
            Task::GraspUpright => &[R::BlockUprightOnDesk],
            Task::GraspFlat => &[R::BlockFlatOnDesk],
            Task::OpenSliding => &[R::DoorLeft],
            Task::CloseSliding => &[R::DoorRight],
            Task::OpenDrawer => &[R::DrawerClosed],
            Task::CloseDrawer => &[R::DrawerOpen],
            Task::SweepObject => &[R::BlockOnDesk, R::DrawerOpen],
            Task::KnockObject => &[R::BlockUprightOnDesk],
            Task::PushRed | Task::PushGreen | Task::PushBlue => &[],
            Task::RotateLeft | Task::RotateRight => &[R::BlockFlatOnDesk],
            Task::SweepLeft => &[R::BlockFlatOnDesk, R::RoomOnTheLeft],
            Task::SweepRight => &[R::BlockFlatOnDesk, R::RoomOnTheRight],
            Task::PutInShelf => &[R::BlockFlatOnDesk, R::ShelfReachable],
            Task::PullOutOfShelf => &[R::BlockInShelf, R::ShelfReachable],
        }
    }

    /// Checks this task's precondition in `state`; the error names the first unmet requirement.
    pub fn precondition(self, state: &SymState) -> Result<(), PreconditionError> {
        match self
            .requirements()
            .iter()
            .find(|requirement| !requirement.is_met(state))
        {
            None => Ok(()),
            Some(&requirement) => Err(PreconditionError {
                task: self,
                requirement,
                state: *state,
            }),
        }
    }

    /// The state after this task succeeds in `state`.
    ///
    /// Defined for states where [`Task::precondition`] holds; elsewhere the task cannot have
    /// succeeded and the state is returned unchanged. Use [`Task::apply`] to check and apply.
    pub fn effect(self, state: &SymState) -> SymState {
        if self.precondition(state).is_err() {
            return *state;
        }
        let mut next = *state;
        let on_desk_flat_centre = Block::OnDesk {
            pose: Pose::Flat,
            spot: DeskSpot::Center,
        };
        match self {
            Task::GraspLift | Task::PullOutOfShelf => next.block = on_desk_flat_centre,
            Task::OpenSliding => next.door = Door::Right,
            Task::CloseSliding => next.door = Door::Left,
            Task::OpenDrawer => next.drawer = Drawer::Open,
            Task::CloseDrawer => next.drawer = Drawer::Closed,
            Task::SweepObject => next.block = Block::InDrawer,
            Task::PutInShelf => next.block = Block::InShelf,
            Task::KnockObject => {
                if let Block::OnDesk { spot, .. } = state.block {
                    next.block = Block::OnDesk {
                        pose: Pose::Flat,
                        spot,
                    };
                }
            }
            Task::SweepLeft | Task::SweepRight => {
                if let Block::OnDesk { pose, spot } = state.block {
                    let moved = if self == Task::SweepLeft {
                        spot.left_of()
                    } else {
                        spot.right_of()
                    };
                    // The precondition guarantees room; `unwrap_or` only keeps this total.
                    next.block = Block::OnDesk {
                        pose,
                        spot: moved.unwrap_or(spot),
                    };
                }
            }
            Task::GraspUpright
            | Task::GraspFlat
            | Task::PushRed
            | Task::PushGreen
            | Task::PushBlue
            | Task::RotateLeft
            | Task::RotateRight => {}
        }
        next
    }

    /// Checks the precondition, then applies the effect.
    pub fn apply(self, state: &SymState) -> Result<SymState, PreconditionError> {
        self.precondition(state)?;
        Ok(self.effect(state))
    }
}

/// Which repetitions of a task a chain may contain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Repetition {
    /// Each task at most once per chain (what [`chains`] uses).
    #[default]
    Distinct,
    /// A task may recur, but not twice in a row.
    NoImmediateRepeat,
    /// No restriction beyond the preconditions.
    Any,
}

impl Repetition {
    /// Whether `next` may follow `prefix` under this rule.
    pub fn permits(self, prefix: &[Task], next: Task) -> bool {
        match self {
            Repetition::Distinct => !prefix.contains(&next),
            Repetition::NoImmediateRepeat => prefix.last() != Some(&next),
            Repetition::Any => true,
        }
    }
}

/// One task chain and the reset states that admit it.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Chain {
    /// The tasks, in execution order.
    pub tasks: Vec<Task>,
    /// Every state of [`reset_states`] from which the whole chain is executable, in
    /// [`reset_states`] order (never empty for an enumerated chain).
    pub starts: Vec<SymState>,
}

impl Chain {
    /// The number of tasks.
    pub fn len(&self) -> usize {
        self.tasks.len()
    }

    /// Whether the chain has no tasks.
    pub fn is_empty(&self) -> bool {
        self.tasks.is_empty()
    }

    /// Whether the chain contains a task of `family` (the grouping of the paper's Table 2).
    pub fn contains_family(&self, family: TaskFamily) -> bool {
        self.tasks.iter().any(|task| task.family() == family)
    }

    /// Runs the chain from `start`: the final state, or which step fails and why.
    pub fn validate(&self, start: &SymState) -> Result<SymState, ChainError> {
        validate_chain(&self.tasks, start)
    }
}

impl fmt::Display for Chain {
    /// The task names joined by " -> ".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, task) in self.tasks.iter().enumerate() {
            if i > 0 {
                f.write_str(" -> ")?;
            }
            f.write_str(task.name())?;
        }
        Ok(())
    }
}

/// A chain is not executable: the step (0-based) whose precondition fails, and why.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("chain step {index} ({task}) cannot run: {reason}")]
pub struct ChainError {
    /// The 0-based position of the failing task in the chain.
    pub index: usize,
    /// The failing task.
    pub task: Task,
    /// Why it cannot run, in the state the earlier steps left.
    pub reason: PreconditionError,
}

/// Runs `tasks` in turn from `start`, checking each precondition: the final state, or the first
/// step that cannot run. An empty chain returns `start`.
pub fn validate_chain(tasks: &[Task], start: &SymState) -> Result<SymState, ChainError> {
    tasks
        .iter()
        .enumerate()
        .try_fold(*start, |state, (index, &task)| {
            task.apply(&state).map_err(|reason| ChainError {
                index,
                task,
                reason,
            })
        })
}

/// The reset states from which `tasks` is executable, in [`reset_states`] order.
pub fn admitting_starts(tasks: &[Task]) -> Vec<SymState> {
    reset_states()
        .into_iter()
        .filter(|start| validate_chain(tasks, start).is_ok())
        .collect()
}

/// Chain-k: every sequence of `k` distinct tasks executable from at least one reset state, each
/// with the reset states that admit it, in lexicographic [`Task::ALL`] order.
/// `chains(4).len()` is 27 007 (the paper reports 925; see the module docs for why they differ).
/// `chains(0)` is the one empty chain, admitted by every reset state.
pub fn chains(k: usize) -> Vec<Chain> {
    chains_with(k, Repetition::Distinct)
}

/// Like [`chains`], under a given [`Repetition`] rule.
pub fn chains_with(k: usize, repetition: Repetition) -> Vec<Chain> {
    let starts = reset_states();
    // Each live branch: (index into `starts`, the state it has reached).
    let live: Vec<(usize, SymState)> = starts.iter().copied().enumerate().collect();
    let mut out = Vec::new();
    let mut prefix = Vec::with_capacity(k);
    extend(k, repetition, &starts, &live, &mut prefix, &mut out);
    out
}

fn extend(
    k: usize,
    repetition: Repetition,
    starts: &[SymState],
    live: &[(usize, SymState)],
    prefix: &mut Vec<Task>,
    out: &mut Vec<Chain>,
) {
    if prefix.len() == k {
        out.push(Chain {
            tasks: prefix.clone(),
            starts: live.iter().map(|&(i, _)| starts[i]).collect(),
        });
        return;
    }
    for task in Task::ALL {
        if !repetition.permits(prefix, task) {
            continue;
        }
        let next: Vec<(usize, SymState)> = live
            .iter()
            .filter_map(|&(i, state)| task.apply(&state).ok().map(|s| (i, s)))
            .collect();
        if next.is_empty() {
            continue;
        }
        prefix.push(task);
        extend(k, repetition, starts, &next, prefix, out);
        prefix.pop();
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;

    const FLAT_CENTRE: Block = Block::OnDesk {
        pose: Pose::Flat,
        spot: DeskSpot::Center,
    };
    const FLAT_LEFT: Block = Block::OnDesk {
        pose: Pose::Flat,
        spot: DeskSpot::Left,
    };
    const FLAT_RIGHT: Block = Block::OnDesk {
        pose: Pose::Flat,
        spot: DeskSpot::Right,
    };
    const UPRIGHT_RIGHT: Block = Block::OnDesk {
        pose: Pose::Upright,
        spot: DeskSpot::Right,
    };

    fn st(drawer: Drawer, door: Door, block: Block) -> SymState {
        SymState::new(drawer, door, block)
    }

    /// Asserts `task` fails in `state` on `requirement`, and that the message names the task.
    fn fails(task: Task, state: SymState, requirement: Requirement) {
        let err = task.precondition(&state).unwrap_err();
        assert_eq!(err.task, task);
        assert_eq!(err.requirement, requirement, "{err}");
        assert!(err.to_string().starts_with(task.name()), "{err}");
        assert_eq!(task.effect(&state), state, "a failed task changes nothing");
    }

    fn succeeds(task: Task, state: SymState, expected: SymState) {
        assert_eq!(task.apply(&state), Ok(expected), "{task} in {state}");
    }

    #[test]
    fn state_space_is_32_distinct_states_and_resets_cover_it() {
        let all = SymState::all();
        assert_eq!(all.len(), 32);
        assert_eq!(all.iter().collect::<HashSet<_>>().len(), 32);
        assert_eq!(reset_states(), all);
    }

    #[test]
    fn effects_stay_in_the_state_space_and_change_only_what_they_should() {
        let all: HashSet<_> = SymState::all().into_iter().collect();
        for state in &all {
            for task in Task::ALL {
                let Ok(next) = task.apply(state) else {
                    continue;
                };
                assert!(all.contains(&next));
                let door_task = matches!(task, Task::OpenSliding | Task::CloseSliding);
                let drawer_task = matches!(task, Task::OpenDrawer | Task::CloseDrawer);
                if !door_task {
                    assert_eq!(next.door, state.door, "{task} moved the door");
                }
                if !drawer_task {
                    assert_eq!(next.drawer, state.drawer, "{task} moved the drawer");
                }
                if door_task || drawer_task || task.is_transient() {
                    assert_eq!(next.block, state.block, "{task} moved the block");
                }
                // A block that stands upright got that way only at reset.
                if next.block.pose() == Some(Pose::Upright) {
                    assert_eq!(next.block, state.block);
                }
            }
        }
    }

    #[test]
    fn every_state_is_reachable_and_every_task_runs_somewhere() {
        let mut seen: HashSet<SymState> = [st(Drawer::Closed, Door::Left, FLAT_CENTRE)].into();
        let mut frontier: Vec<SymState> = seen.iter().copied().collect();
        while let Some(state) = frontier.pop() {
            for task in Task::ALL {
                if let Ok(next) = task.apply(&state)
                    && seen.insert(next)
                {
                    frontier.push(next);
                }
            }
        }
        // Upright states are reachable only by reset; every other state by tasks.
        let flat_or_stored = SymState::all()
            .into_iter()
            .filter(|s| s.block.pose() != Some(Pose::Upright))
            .count();
        assert_eq!(seen.len(), flat_or_stored);
        for task in Task::ALL {
            assert!(
                SymState::all().iter().any(|s| s.admits(task)),
                "{task} never runs"
            );
        }
    }

    #[test]
    fn buttons_always_run_and_change_nothing() {
        for state in SymState::all() {
            for task in [Task::PushRed, Task::PushGreen, Task::PushBlue] {
                assert_eq!(task.apply(&state), Ok(state));
            }
        }
    }

    #[test]
    fn drawer_tasks() {
        use Drawer::*;
        succeeds(
            Task::OpenDrawer,
            st(Closed, Door::Left, Block::InDrawer),
            st(Open, Door::Left, Block::InDrawer),
        );
        fails(
            Task::OpenDrawer,
            st(Open, Door::Left, FLAT_CENTRE),
            Requirement::DrawerClosed,
        );
        // Closing the drawer over the block is fine.
        succeeds(
            Task::CloseDrawer,
            st(Open, Door::Right, Block::InDrawer),
            st(Closed, Door::Right, Block::InDrawer),
        );
        fails(
            Task::CloseDrawer,
            st(Closed, Door::Left, FLAT_CENTRE),
            Requirement::DrawerOpen,
        );
    }

    #[test]
    fn sliding_door_tasks() {
        succeeds(
            Task::OpenSliding,
            st(Drawer::Open, Door::Left, Block::InShelf),
            st(Drawer::Open, Door::Right, Block::InShelf),
        );
        fails(
            Task::OpenSliding,
            st(Drawer::Open, Door::Right, FLAT_CENTRE),
            Requirement::DoorLeft,
        );
        succeeds(
            Task::CloseSliding,
            st(Drawer::Closed, Door::Right, Block::InShelf),
            st(Drawer::Closed, Door::Left, Block::InShelf),
        );
        fails(
            Task::CloseSliding,
            st(Drawer::Closed, Door::Left, FLAT_CENTRE),
            Requirement::DoorRight,
        );
    }

    #[test]
    fn grasp_tasks() {
        succeeds(
            Task::GraspLift,
            st(Drawer::Open, Door::Left, Block::InDrawer),
            st(Drawer::Open, Door::Left, FLAT_CENTRE),
        );
        fails(
            Task::GraspLift,
            st(Drawer::Closed, Door::Left, Block::InDrawer),
            Requirement::DrawerOpen,
        );
        fails(
            Task::GraspLift,
            st(Drawer::Open, Door::Left, FLAT_CENTRE),
            Requirement::BlockInDrawer,
        );
        let upright = st(Drawer::Closed, Door::Left, UPRIGHT_RIGHT);
        let flat = st(Drawer::Closed, Door::Left, FLAT_RIGHT);
        succeeds(Task::GraspUpright, upright, upright);
        fails(Task::GraspUpright, flat, Requirement::BlockUprightOnDesk);
        succeeds(Task::GraspFlat, flat, flat);
        fails(Task::GraspFlat, upright, Requirement::BlockFlatOnDesk);
        fails(
            Task::GraspFlat,
            st(Drawer::Open, Door::Right, Block::InShelf),
            Requirement::BlockFlatOnDesk,
        );
    }

    #[test]
    fn sweep_object_and_knock() {
        succeeds(
            Task::SweepObject,
            st(Drawer::Open, Door::Left, FLAT_LEFT),
            st(Drawer::Open, Door::Left, Block::InDrawer),
        );
        // An upright block may be swept too (the paper does not ask for "lying flat").
        succeeds(
            Task::SweepObject,
            st(Drawer::Open, Door::Left, UPRIGHT_RIGHT),
            st(Drawer::Open, Door::Left, Block::InDrawer),
        );
        fails(
            Task::SweepObject,
            st(Drawer::Closed, Door::Left, FLAT_LEFT),
            Requirement::DrawerOpen,
        );
        fails(
            Task::SweepObject,
            st(Drawer::Open, Door::Right, Block::InShelf),
            Requirement::BlockOnDesk,
        );
        succeeds(
            Task::KnockObject,
            st(Drawer::Open, Door::Left, UPRIGHT_RIGHT),
            st(Drawer::Open, Door::Left, FLAT_RIGHT),
        );
        fails(
            Task::KnockObject,
            st(Drawer::Open, Door::Left, FLAT_RIGHT),
            Requirement::BlockUprightOnDesk,
        );
    }

    #[test]
    fn rotate_and_sweep_sideways() {
        let centre = st(Drawer::Closed, Door::Left, FLAT_CENTRE);
        let left = st(Drawer::Closed, Door::Left, FLAT_LEFT);
        let right = st(Drawer::Closed, Door::Left, FLAT_RIGHT);
        for task in [Task::RotateLeft, Task::RotateRight] {
            succeeds(task, left, left);
            fails(
                task,
                st(Drawer::Closed, Door::Left, UPRIGHT_RIGHT),
                Requirement::BlockFlatOnDesk,
            );
            fails(
                task,
                st(Drawer::Open, Door::Left, Block::InDrawer),
                Requirement::BlockFlatOnDesk,
            );
        }
        succeeds(Task::SweepLeft, centre, left);
        succeeds(Task::SweepLeft, right, centre);
        fails(Task::SweepLeft, left, Requirement::RoomOnTheLeft);
        succeeds(Task::SweepRight, centre, right);
        succeeds(Task::SweepRight, left, centre);
        fails(Task::SweepRight, right, Requirement::RoomOnTheRight);
        fails(
            Task::SweepRight,
            st(Drawer::Closed, Door::Left, UPRIGHT_RIGHT),
            Requirement::BlockFlatOnDesk,
        );
    }

    #[test]
    fn shelf_tasks() {
        succeeds(
            Task::PutInShelf,
            st(Drawer::Closed, Door::Right, FLAT_LEFT),
            st(Drawer::Closed, Door::Right, Block::InShelf),
        );
        fails(
            Task::PutInShelf,
            st(Drawer::Closed, Door::Left, FLAT_LEFT),
            Requirement::ShelfReachable,
        );
        fails(
            Task::PutInShelf,
            st(Drawer::Closed, Door::Right, UPRIGHT_RIGHT),
            Requirement::BlockFlatOnDesk,
        );
        succeeds(
            Task::PullOutOfShelf,
            st(Drawer::Open, Door::Right, Block::InShelf),
            st(Drawer::Open, Door::Right, FLAT_CENTRE),
        );
        fails(
            Task::PullOutOfShelf,
            st(Drawer::Open, Door::Left, Block::InShelf),
            Requirement::ShelfReachable,
        );
        fails(
            Task::PullOutOfShelf,
            st(Drawer::Open, Door::Right, Block::InDrawer),
            Requirement::BlockInShelf,
        );
    }

    #[test]
    fn precondition_messages_say_why_in_plain_words() {
        let closed = st(Drawer::Closed, Door::Left, FLAT_CENTRE);
        assert_eq!(
            Task::SweepObject
                .precondition(&closed)
                .unwrap_err()
                .to_string(),
            "sweep_object needs the drawer open, but the drawer is closed"
        );
        assert_eq!(
            Task::PutInShelf
                .precondition(&closed)
                .unwrap_err()
                .to_string(),
            "put_in_shelf needs the shelf reachable, i.e. the sliding door on the right (open), \
             but the sliding door is on the left, covering the shelf"
        );
        assert_eq!(
            Task::SweepLeft
                .precondition(&st(Drawer::Closed, Door::Left, FLAT_LEFT))
                .unwrap_err()
                .to_string(),
            "sweep_left needs room on the desk to the left of the block, \
             but the block is already at the left end of the desk"
        );
        assert_eq!(
            Task::KnockObject
                .precondition(&st(Drawer::Open, Door::Left, Block::InDrawer))
                .unwrap_err()
                .to_string(),
            "knock_object needs the block standing upright on the desk, \
             but the block is in the drawer"
        );
    }

    #[test]
    fn every_failed_precondition_names_its_task_and_an_unmet_requirement() {
        for state in SymState::all() {
            for task in Task::ALL {
                if let Err(err) = task.precondition(&state) {
                    assert!(!err.requirement.is_met(&state));
                    assert!(task.requirements().contains(&err.requirement));
                    let msg = err.to_string();
                    assert!(msg.starts_with(&format!("{task} needs ")), "{msg}");
                    assert!(msg.contains(", but "), "{msg}");
                }
            }
        }
    }

    #[test]
    fn validate_chain_reports_the_failing_step() {
        let start = st(Drawer::Closed, Door::Left, FLAT_CENTRE);
        let ok = [
            Task::OpenDrawer,
            Task::SweepObject,
            Task::CloseDrawer,
            Task::PushGreen,
        ];
        assert_eq!(
            validate_chain(&ok, &start),
            Ok(st(Drawer::Closed, Door::Left, Block::InDrawer))
        );
        let bad = [Task::OpenDrawer, Task::CloseDrawer, Task::SweepObject];
        let err = validate_chain(&bad, &start).unwrap_err();
        assert_eq!(err.index, 2);
        assert_eq!(err.task, Task::SweepObject);
        assert_eq!(err.reason.requirement, Requirement::DrawerOpen);
        assert_eq!(
            err.to_string(),
            "chain step 2 (sweep_object) cannot run: \
             sweep_object needs the drawer open, but the drawer is closed"
        );
        assert_eq!(validate_chain(&[], &start), Ok(start));
    }

    #[test]
    fn admitting_starts_of_a_dependent_chain() {
        // The paper's introduction: open the drawer, lift the block out, ... The block must start
        // in the closed drawer; door position is free.
        let starts = admitting_starts(&[Task::OpenDrawer, Task::GraspLift]);
        assert_eq!(
            starts,
            [
                st(Drawer::Closed, Door::Left, Block::InDrawer),
                st(Drawer::Closed, Door::Right, Block::InDrawer),
            ]
        );
        assert!(admitting_starts(&[Task::KnockObject, Task::KnockObject]).is_empty());
    }

    #[test]
    fn chain_counts_are_pinned() {
        let counts = |rep| {
            (1..=4)
                .map(|k| chains_with(k, rep).len())
                .collect::<Vec<_>>()
        };
        assert_eq!(counts(Repetition::Distinct), [18, 243, 2746, 27007]);
        assert_eq!(
            counts(Repetition::NoImmediateRepeat),
            [18, 243, 2867, 31351]
        );
        assert_eq!(counts(Repetition::Any), [18, 252, 3123, 36179]);
        assert_eq!(chains(4).len(), 27007);
        assert_ne!(chains(4).len(), PAPER_CHAIN4_COUNT, "see the module docs");
        assert_eq!(chains(0).len(), 1);
        assert_eq!(chains(0)[0].starts, reset_states());
    }

    #[test]
    fn enumerated_chains_validate_exactly_from_their_starts() {
        let resets = reset_states();
        for k in 1..=3 {
            for chain in chains(k) {
                assert_eq!(chain.len(), k);
                assert!(!chain.starts.is_empty(), "{chain}");
                assert_eq!(chain.starts, admitting_starts(&chain.tasks), "{chain}");
                for start in &resets {
                    let admitted = chain.starts.contains(start);
                    assert_eq!(
                        chain.validate(start).is_ok(),
                        admitted,
                        "{chain} from {start}"
                    );
                }
            }
        }
    }

    #[test]
    fn chain4_is_sorted_distinct_and_each_chain_validates() {
        let all = chains(4);
        assert!(
            all.windows(2).all(|w| w[0].tasks < w[1].tasks),
            "sorted, no duplicates"
        );
        for chain in &all {
            let mut tasks = chain.tasks.clone();
            tasks.sort();
            tasks.dedup();
            assert_eq!(tasks.len(), 4, "{chain} repeats a task");
            for start in &chain.starts {
                assert!(chain.validate(start).is_ok(), "{chain} from {start}");
            }
        }
        // Exhaustive completeness: every executable 4-sequence of distinct tasks is listed.
        let listed: HashSet<Vec<Task>> = all.iter().map(|c| c.tasks.clone()).collect();
        let resets = reset_states();
        let mut executable = 0;
        for a in Task::ALL {
            for b in Task::ALL {
                for c in Task::ALL {
                    for d in Task::ALL {
                        let seq = vec![a, b, c, d];
                        let distinct = seq.iter().collect::<HashSet<_>>().len() == 4;
                        let runs = resets.iter().any(|s| validate_chain(&seq, s).is_ok());
                        if distinct && runs {
                            executable += 1;
                            assert!(listed.contains(&seq));
                        }
                    }
                }
            }
        }
        assert_eq!(executable, all.len());
    }

    #[test]
    fn chains_cover_every_family_and_the_paper_example() {
        let all = chains(4);
        for family in TaskFamily::ALL {
            assert!(all.iter().any(|c| c.contains_family(family)), "{family}");
        }
        // The paper's example of a transient chain ("open drawer, push green, close drawer").
        let three = chains(3);
        let example = [Task::OpenDrawer, Task::PushGreen, Task::CloseDrawer];
        let chain = three.iter().find(|c| c.tasks == example).unwrap();
        assert_eq!(
            chain.to_string(),
            "open_drawer -> push_green -> close_drawer"
        );
        assert!(chain.starts.iter().all(|s| s.drawer == Drawer::Closed));
        assert_eq!(chain.starts.len(), 16);
    }

    #[test]
    fn repetition_rules() {
        let prefix = [Task::PushRed, Task::RotateLeft];
        assert!(!Repetition::Distinct.permits(&prefix, Task::PushRed));
        assert!(Repetition::NoImmediateRepeat.permits(&prefix, Task::PushRed));
        assert!(!Repetition::NoImmediateRepeat.permits(&prefix, Task::RotateLeft));
        assert!(Repetition::Any.permits(&prefix, Task::RotateLeft));
        assert_eq!(Repetition::default(), Repetition::Distinct);
    }

    #[test]
    fn serde_roundtrips_states_and_chains() {
        for state in SymState::all() {
            let json = serde_json::to_string(&state).unwrap();
            assert_eq!(serde_json::from_str::<SymState>(&json).unwrap(), state);
        }
        let json = serde_json::to_string(&st(Drawer::Open, Door::Right, FLAT_LEFT)).unwrap();
        assert_eq!(
            json,
            r#"{"drawer":"open","door":"right","block":{"on_desk":{"pose":"flat","spot":"left"}}}"#
        );
        let chain = &chains(2)[0];
        let json = serde_json::to_string(chain).unwrap();
        assert_eq!(&serde_json::from_str::<Chain>(&json).unwrap(), chain);
    }

    #[test]
    fn start_specs_parse_every_name_and_refuse_what_they_do_not_name() {
        assert_eq!("7".parse::<StartSpec>().unwrap(), StartSpec::seeded(7));
        let spec: StartSpec = " drawer=closed, door=left ,block=in_drawer,seed=3"
            .parse()
            .unwrap();
        let want = SymState::new(Drawer::Closed, Door::Left, Block::InDrawer);
        assert_eq!(spec.seed, 3);
        let matched: Vec<SymState> = SymState::all()
            .into_iter()
            .filter(|s| spec.admits(s))
            .collect();
        assert_eq!(matched, [want]);
        // Each block name matches what it says: one state, or a pose's three desk spots.
        for (name, block) in BLOCK_NAMES {
            let spec: StartSpec = format!("block={name}").parse().unwrap();
            assert_eq!(spec.block, Some(block));
            let blocks: HashSet<Block> = SymState::all()
                .into_iter()
                .filter(|s| spec.admits(s))
                .map(|s| s.block)
                .collect();
            let want = if matches!(block, BlockSpec::OnDesk(_)) {
                3
            } else {
                1
            };
            assert_eq!(blocks.len(), want, "{name}");
        }
        // Display writes what parsing reads.
        for text in [
            "5",
            "drawer=open,seed=0",
            "door=right,block=upright_left,seed=9",
            "block=flat,seed=2",
        ] {
            let spec: StartSpec = text.parse().unwrap();
            assert_eq!(spec.to_string(), text);
        }
        let flat: StartSpec = "block=flat".parse().unwrap();
        assert!(flat.admits(&SymState::new(Drawer::Open, Door::Right, FLAT_RIGHT)));
        assert!(!flat.admits(&SymState::new(Drawer::Open, Door::Right, UPRIGHT_RIGHT)));
        assert_eq!(
            SymState::all()
                .iter()
                .filter(|s| StartSpec::default().admits(s))
                .count(),
            32
        );
        for (bad, why) in [
            ("", "it is empty"),
            ("drawer=open,", "an empty part (a comma too many?)"),
            ("99999999999999999999", "seed 99999999999999999999 is above"),
            ("open", "\"open\" is not a seed or a key=value pair"),
            ("-1", "\"-1\" is not a seed"),
            ("drawer=ajar", "unknown drawer \"ajar\""),
            ("door=up", "unknown door \"up\""),
            ("block=on_top", "unknown block \"on_top\""),
            ("seed=x", "seed \"x\" is not a whole number"),
            ("door=left,door=right", "door is given twice"),
            ("colour=red", "unknown key \"colour\""),
        ] {
            let err = bad.parse::<StartSpec>().unwrap_err().to_string();
            assert!(err.contains(why), "{bad}: {err}");
            assert!(err.contains("block=flat|flat_left|"), "{bad}: {err}");
        }
    }
}
