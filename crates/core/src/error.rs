//! Error types of the planner core. Every variant carries the input that was wrong.

use crate::NodeId;

/// A boxed error from a user-supplied component (propagator, temporal distance model, …).
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Invalid planner or selector configuration.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ConfigError {
    /// The set of edge durations is empty.
    #[error(
        "the edge duration set is empty; give at least one duration in control steps (e.g. 32, 64, 96)"
    )]
    EmptyDurations,
    /// An edge duration of zero steps.
    #[error("edge duration 0 is not allowed; durations are positive numbers of control steps")]
    ZeroDuration,
    /// An edge duration beyond [`crate::MAX_DURATION`] steps.
    #[error(
        "edge duration {0} is too long; durations are 1 to {max} control steps (the paper: 32, 64, 96)",
        max = crate::MAX_DURATION
    )]
    LongDuration(u32),
    /// `goal_draws` of zero: every iteration draws at least one goal.
    #[error("goal_draws = 0 is not allowed; give 1 (expand towards every drawn goal) or more")]
    ZeroGoalDraws,
    /// `aim_draws` of zero: every iteration draws at least one goal.
    #[error("aim_draws = 0 is not allowed; give 1 (no goal bias) or more")]
    ZeroAimDraws,
    /// Neither an iteration count nor a time budget bounds the search.
    #[error(
        "the search is unbounded: samples is 0 and no time budget is set; give samples > 0 or a time budget"
    )]
    ZeroSamples,
    /// A time budget of zero.
    #[error("the time budget is zero; give a positive duration or none")]
    ZeroTimeBudget,
    /// A temporal-distance cutoff that is not a positive finite number.
    #[error(
        "d_cutoff = {0} is invalid; it must be a positive finite number of control steps (e.g. 64)"
    )]
    BadCutoff(f64),
    /// A selector name that is not known.
    #[error("unknown selector '{0}'; accepted: tdc, l2, uniform, oracle")]
    UnknownSelector(String),
}

/// Failure of a selector to pick a node.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SelectError {
    /// The selector holds no node.
    #[error("the selector holds no expandable node")]
    Empty,
    /// The selector needs a goal observation but the task has none.
    #[error("selector '{0}' needs a goal observation, but the sampled task has none")]
    GoalRequired(&'static str),
    /// An observation whose length differs from what the selector was built for.
    #[error("observation has {got} entries, but selector '{selector}' expects {expected}")]
    Dimension {
        /// Selector name.
        selector: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// The temporal distance model failed.
    #[error("temporal distance model failed")]
    Model(#[source] BoxError),
    /// The temporal distance model answered something unusable: rows for nodes it was not
    /// given, a non-finite probability, or a node count that differs from the selector's.
    #[error("temporal distance model '{selector}': {problem}")]
    BadModel {
        /// Selector name.
        selector: &'static str,
        /// What was wrong.
        problem: String,
    },
    /// An observation with no entries, which a distance cannot be computed on.
    #[error("selector '{0}' needs observations with at least one entry")]
    EmptyObservation(&'static str),
}

/// Failure of a planning run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The planner configuration is invalid.
    #[error("invalid planner configuration")]
    Config(#[from] ConfigError),
    /// The start state's observation contains NaN or infinity.
    #[error("the start state is invalid: observation entry {index} is {value}")]
    InvalidStart {
        /// Index in the observation vector.
        index: usize,
        /// The offending value.
        value: f32,
    },
    /// A propagated state's observation contains NaN or infinity.
    #[error(
        "iteration {iteration}: the edge from node {parent} produced a non-finite observation (entry {index} = {value})"
    )]
    NonFiniteState {
        /// Iteration number (0-based).
        iteration: usize,
        /// Node the edge started from.
        parent: NodeId,
        /// Index in the observation vector.
        index: usize,
        /// The offending value.
        value: f32,
    },
    /// A sampled task's goal observation contains NaN or infinity.
    #[error(
        "iteration {iteration}: the sampled task's goal is not finite (entry {index} = {value})"
    )]
    NonFiniteGoal {
        /// Iteration number (0-based).
        iteration: usize,
        /// Index in the goal observation.
        index: usize,
        /// The offending value.
        value: f32,
    },
    /// The success detector scored a node outside [0, 1] (or NaN).
    #[error(
        "iteration {iteration}: the success detector scored a node {value}; scores are in [0, 1] (the fraction of the task done)"
    )]
    BadScore {
        /// Iteration number (0-based; the root's score is checked at 0).
        iteration: usize,
        /// The offending score.
        value: f64,
    },
    /// The selector returned a node the tree does not hold.
    #[error(
        "iteration {iteration}: the selector returned node {node}, but the tree has {nodes} nodes (does its clear() forget the last plan's?)"
    )]
    UnknownNode {
        /// Iteration number (0-based).
        iteration: usize,
        /// The node returned.
        node: NodeId,
        /// Nodes in the tree.
        nodes: usize,
    },
    /// A propagator returned an edge without states.
    #[error(
        "iteration {iteration}: the propagator returned an edge without states from node {parent}"
    )]
    EmptyEdge {
        /// Iteration number (0-based).
        iteration: usize,
        /// Node the edge started from.
        parent: NodeId,
    },
    /// The propagator failed.
    #[error("iteration {iteration}: propagating from node {parent} failed")]
    Propagate {
        /// Iteration number (0-based).
        iteration: usize,
        /// Node the edge started from.
        parent: NodeId,
        /// The propagator's error.
        #[source]
        source: BoxError,
    },
    /// The selector failed.
    #[error("iteration {iteration}: node selection failed")]
    Select {
        /// Iteration number (0-based).
        iteration: usize,
        /// The selector's error.
        #[source]
        source: SelectError,
    },
}
