//! Edge rollouts: the task-conditioned policy run through a model of the world.

use crate::{BoxError, PlanRng};

/// What an edge's state list holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EdgeKind {
    /// Every state after the start, one per control step; the last one is the edge's end.
    /// A simulator or a recursively applied action model returns this. A rollout may end
    /// short of its `steps` (e.g. one stopped where the simulation went unstable: the
    /// playground's simulator edge then holds only its start state again, an edge that did
    /// nothing); the planner judges the states given and still charges the edge its `steps`
    /// of cost.
    Trajectory,
    /// Only the end state. A task model that jumps `steps` control steps at once returns this.
    EndOnly,
}

/// The result of one policy rollout.
#[derive(Debug, Clone)]
pub struct Edge<S> {
    /// The states after the start state, in order; never empty; the last is the end state.
    pub states: Vec<S>,
    /// Whether `states` is the full trajectory or just the end.
    pub kind: EdgeKind,
}

impl<S> Edge<S> {
    /// A full trajectory edge.
    pub fn trajectory(states: Vec<S>) -> Self {
        Self {
            states,
            kind: EdgeKind::Trajectory,
        }
    }

    /// An edge that knows only its end state.
    pub fn end_only(end: S) -> Self {
        Self {
            states: vec![end],
            kind: EdgeKind::EndOnly,
        }
    }

    /// The end state, if the edge has any state.
    pub fn end(&self) -> Option<&S> {
        self.states.last()
    }
}

/// Rolls the task-conditioned policy out from a state for a number of control steps.
///
/// Three kinds are expected (paper §3.3): the simulator (returns every state), an action model
/// applied recursively (every state) and a task model (only the end state).
pub trait Propagator<S, Z> {
    /// Roll out `task` from `from` for `steps` control steps.
    fn propagate(
        &mut self,
        from: &S,
        task: &Z,
        steps: u32,
        rng: &mut PlanRng,
    ) -> Result<Edge<S>, BoxError>;
}

impl<S, Z, T: Propagator<S, Z> + ?Sized> Propagator<S, Z> for Box<T> {
    fn propagate(
        &mut self,
        from: &S,
        task: &Z,
        steps: u32,
        rng: &mut PlanRng,
    ) -> Result<Edge<S>, BoxError> {
        (**self).propagate(from, task, steps, rng)
    }
}
