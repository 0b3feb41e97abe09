//! Black-box success over whole trajectories, evaluated incrementally along tree edges.

/// Judges whether the trajectory from the root to a node is a success.
///
/// The detector is a black box over the whole trajectory (paper §3), made incremental for speed:
/// a [`SuccessDetector::Progress`] value is carried per node (e.g. how many chain tasks are done
/// and where the current one started) and advanced over each new edge's states. For any
/// trajectory, advancing edge by edge must give the same verdict as advancing over it at once;
/// [`check_trajectory`] does the latter.
pub trait SuccessDetector<S> {
    /// Progress carried per node.
    type Progress: Clone + std::fmt::Debug;

    /// Progress at the root, before any motion.
    fn start(&self, root: &S) -> Self::Progress;

    /// Progress after the states of one edge (the states after the edge's start, in order;
    /// the last is the edge's end). `prev` is the state the edge started from.
    fn advance(&self, progress: &Self::Progress, prev: &S, states: &[S]) -> Self::Progress;

    /// Whether this progress is a success.
    fn is_success(&self, progress: &Self::Progress) -> bool;

    /// Whether no continuation of this trajectory can succeed (e.g. a chain task done out of
    /// order that cannot be undone). The planner keeps such nodes in the tree but never expands
    /// them, like states a validity checker rejects; a dead root ends the plan at once
    /// ([`crate::StopReason::NothingToExpand`]). The default, `false`, keeps the detector a
    /// pure black box.
    fn is_dead(&self, progress: &Self::Progress) -> bool {
        let _ = progress;
        false
    }

    /// A score for partial progress in [0, 1] (higher is closer to success; e.g. the fraction
    /// of a chain's tasks done), used to return the best approximate path when no solution was
    /// found and by [`crate::PlannerConfig::progress_first`]. The planner stops with
    /// [`crate::PlanError::BadScore`] on a score outside [0, 1] or NaN.
    fn score(&self, progress: &Self::Progress) -> f64 {
        if self.is_success(progress) { 1.0 } else { 0.0 }
    }
}

/// Judge a whole trajectory (root first) in one pass.
pub fn check_trajectory<S, D: SuccessDetector<S>>(detector: &D, trajectory: &[S]) -> bool {
    let Some((root, rest)) = trajectory.split_first() else {
        return false;
    };
    let progress = detector.start(root);
    let progress = if rest.is_empty() {
        progress
    } else {
        detector.advance(&progress, root, rest)
    };
    detector.is_success(&progress)
}
