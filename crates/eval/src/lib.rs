//! `belt-eval`: what needs both the environment and the networks (DESIGN §2).
//!
//! - [`baselines`]: CEM in task space, single-goal LMP and the Chain-LMP oracle.
//! - [`edges`]: task-model and action-model propagators.
//! - [`evaluate`]: the Chain-4 evaluation: methods, resumable JSONL records, shards.
//! - [`layout`]: the playground's layout and action bounds as `belt-learn` sees them.
//! - [`play`]: recording play data (the playground's play generator into `belt-learn`'s
//!   Parquet writer).
//! - [`goal_reaching`]: the Learning-from-Play 18-task goal-reaching benchmark of a policy.
//! - [`model_checks`]: held-out checks of the task and action models.
//! - [`report`]: Table 1, Table 2 and the bias figure from evaluation records.
//! - [`rollouts`]: D_π, policy rollouts towards play goals ([`rollouts::collect_rollouts`]).
//! - [`planning`]: BELT on the playground: node states, tasks, goal samples, the simulator
//!   propagator, [`planning::plan_chain`] and [`planning::execute`].
#![warn(missing_docs)]

pub mod baselines;
pub mod edges;
pub mod evaluate;
pub mod goal_reaching;
pub mod layout;
pub mod model_checks;
pub mod planning;
pub mod play;
pub mod report;
pub mod rollouts;

mod error;
pub use error::{EvalError, Result};
