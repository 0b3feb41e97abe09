//! Learning layer of BELT in Rust: play data, hindsight relabeling, Play-LMP and Play-GCBC
//! policies (candle for training, plain `f32` for inference), checkpoints.
//!
//! The crate sees state and action vectors plus a [`LayoutInfo`]; it knows nothing of the
//! simulator.
//!
//! - [`data`]: [`PlayWriter`] / [`PlayData`]: Parquet + `play.json` sidecar.
//! - [`relabel`]: windows of play, goal = last state; episode-level train/validation split.
//! - [`model`]: the candle networks and the mixture-of-discretised-logistics loss.
//! - [`train`]: [`train_policy`] with checkpoints, resume, loss CSV and NaN stop.
//! - [`policy`]: [`Policy`], the plain-`f32` inference path over the same safetensors.
//! - [`tdc`]: the temporal distance classifier ([`train_tdc`], [`Tdc`], [`tdc_check`]).
//! - [`dynamics`]: the task model and the action model ([`train_task_model`],
//!   [`train_action_model`], [`TaskModel`], [`ActionModel`]).
//! - [`pads`]: the pad world, an environment that is not the playground, and BELT's whole
//!   learned recipe run on it in seconds.
#![warn(missing_docs)]

pub mod checkpoint;
pub mod data;
pub mod dynamics;
pub mod error;
pub mod model;
pub mod pads;
pub mod policy;
pub mod relabel;
pub mod synthetic;
pub mod tdc;
pub mod train;
mod train_loop;

pub use checkpoint::{CheckpointConfig, Sampling, configure_sampling};
pub use data::{
    LayoutInfo, PlayData, PlayMeta, PlaySidecar, PlayWriter, RolloutData, RolloutInfo,
    RolloutSidecar, RolloutWriter,
};
pub use dynamics::{
    ActionModel, DynamicsCheckpointConfig, DynamicsConfig, DynamicsDims, DynamicsKind,
    DynamicsScratch, DynamicsTrainReport, TaskModel, train_action_model, train_task_model,
};
pub use error::{LearnError, Result};
pub use model::{Arch, ModelDims};
pub use policy::{Actor, Policy, Scratch};
pub use relabel::{GoalMix, GoalMixer, Window, WindowSampler, split_episodes};
pub use tdc::{
    Tdc, TdcCheckReport, TdcCheckpointConfig, TdcConfig, TdcDims, TdcTrainReport, tdc_check,
    train_tdc,
};
pub use train::{
    TrainConfig, TrainProgress, TrainReport, progress_bar, train_on_data, train_policy,
};
