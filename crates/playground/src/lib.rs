//! The playground: a MuJoCo tabletop with the paper's 18 tasks, their detectors, the symbolic
//! model that enumerates Chain-k task chains, and scripted skills.
//!
//! The simulation side: [`scene`] (the embedded MJCF and its constants), [`env`](mod@env) (the
//! [`Playground`] environment: reset, 30 Hz step, observation, save/restore), [`layout`] (the
//! versioned observation layout and its hash) and [`scene_config`] (symbolic and explicit
//! start configurations). The task side: [`task`], [`symbolic`], [`detect`](mod@detect) (the 18 task
//! detectors and the chain detector) and [`skills`] (scripted closed-loop controllers).
#![warn(missing_docs)]

pub mod detect;
pub mod env;
pub mod error;
pub mod layout;
pub mod play;
pub mod render;
pub mod scene;
pub mod scene_config;
pub mod skills;
pub mod symbolic;
pub mod task;

/// The exact mujoco-rs this crate is built against (its layouts match libmujoco 3.17.0), for
/// renderers and tools that need the raw model and data.
pub use mujoco_rs;

pub use detect::{ChainDetector, Thresholds, detect};
pub use env::{Action, Playground, PlaygroundModel, SimState};
pub use error::{PlaygroundError, Result};
pub use layout::{LAYOUT, Observation, StateLayout};
pub use scene_config::{BlockPlacement, DoorState, DrawerState, StartPose, SymbolicStart};
