//! `belt-core`: the environment-agnostic BELT planner (Ichter, Sermanet, Lynch, CoRL 2020,
//! Algorithm 1).
//!
//! BELT grows an RRT-like tree whose edges are rollouts of a task-conditioned local policy.
//! Each iteration samples a task (for goal-conditioned policies: a goal state), selects the
//! tree node to expand, rolls the policy out for a duration drawn from a small set, and checks
//! the new trajectory with a black-box success detector. The core knows nothing about MuJoCo or
//! neural networks: it defines one trait per role and the search loop that wires them.
//!
//! | role | trait | implementations here |
//! |---|---|---|
//! | task space | [`TaskSampler`] | (domain crates; [`maze`]) |
//! | edge rollout | [`Propagator`] | (domain crates; [`maze`]) |
//! | node selection | [`Selector`] | [`TdcCutoff`], [`NearestL2`], [`Uniform`] |
//! | temporal distance | [`TemporalDistance`] | (learned TDC in `belt-learn`; [`maze`]) |
//! | success | [`SuccessDetector`] | (chain detector in `belt-playground`; [`maze`]) |
//!
//! [`maze`] is a complete small domain with a known answer (a point robot in a walled world
//! with a switch-locked doorway). It is used by the tests, the benchmarks and the
//! `point_maze` example, and doubles as a worked example of implementing every trait.
//! [`extending`] is the guide to plugging in your own environment and policy, with a complete
//! domain in one compiled example.
#![warn(missing_docs)]

mod error;
pub mod extending;
mod kdtree;
pub mod maze;
mod planner;
mod propagator;
mod selector;
mod success;
mod task;
mod temporal;
mod tree;

pub use error::{BoxError, ConfigError, PlanError, SelectError};
pub use planner::{
    Belt, MAX_DURATION, PAPER_DURATIONS, PhaseTimes, PlanResult, PlanStats, PlanStatus,
    PlannerConfig, Solution, StopReason, selection_cost,
};
pub use propagator::{Edge, EdgeKind, Propagator};
pub use selector::{NearestL2, Selector, SelectorKind, TdcCutoff, Uniform};
pub use success::{SuccessDetector, check_trajectory};
pub use task::TaskSampler;
pub use temporal::{NUM_BINS, TemporalBins, TemporalDistance};
pub use tree::{Node, NodeId, Tree};
/// The `rand` and `rand_chacha` this crate's [`PlanRng`] comes from: a domain built on another
/// version of `rand` would not get `Rng`/`SeedableRng` for it, so use these (or depend on the
/// same versions, rand 0.9 and rand_chacha 0.9).
pub use {rand, rand_chacha};

/// The random number generator every stochastic entry point takes. ChaCha8 is fast, portable
/// and gives the same stream on every platform, so a seed fully determines a plan.
pub type PlanRng = rand_chacha::ChaCha8Rng;

/// Access to the observation vector of a node state.
///
/// Selectors, the temporal distance model and (usually) the success detector see states only
/// through this accessor. A simulator state may carry physics internals beside it (MuJoCo's
/// integration state, so an edge can branch from any node); those stay invisible to the planner.
pub trait Observation {
    /// The observation vector of this state.
    fn observation(&self) -> &[f32];
}

impl Observation for Vec<f32> {
    fn observation(&self) -> &[f32] {
        self
    }
}

impl<const N: usize> Observation for [f32; N] {
    fn observation(&self) -> &[f32] {
        self
    }
}
