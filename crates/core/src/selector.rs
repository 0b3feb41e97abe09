//! Node selection: which tree node the next edge grows from.
//!
//! Three strategies (paper §3.2 and appendix "Biasing the Search"):
//! - [`TdcCutoff`]: nodes predicted to reach the sampled goal within `d_cutoff` steps are
//!   eligible; among them the lowest cost-to-come wins (BELT's bias towards cheap paths).
//! - [`NearestL2`]: the classic RRT Voronoi bias, nearest node to the goal in observation
//!   space, through an incremental k-d tree.
//! - [`Uniform`]: a node uniformly at random.

use crate::kdtree::KdTree;
use crate::{ConfigError, NUM_BINS, NodeId, PlanRng, SelectError, TemporalBins, TemporalDistance};
use rand::Rng;

/// Chooses the node to expand.
///
/// The planner tells the selector about every expandable node as it is inserted (with its
/// observation and cost-to-come), so a selector keeps whatever index it needs (a k-d tree, a
/// temporal-distance cache) and never scans the tree itself.
pub trait Selector {
    /// A short name for logs and reports ("tdc", "l2", "uniform").
    fn name(&self) -> &'static str;

    /// Forget every node (called at the start of each plan).
    fn clear(&mut self);

    /// Make a node available for expansion. `cost` orders nodes for a cost-aware selector
    /// (lower is preferred): the cost-to-come, or with [`crate::PlannerConfig::progress_first`]
    /// the packed [`crate::selection_cost`].
    fn insert(&mut self, id: NodeId, observation: &[f32], cost: u64) -> Result<(), SelectError>;

    /// Pick the node to expand towards `goal` (the sampled task's goal observation, if any).
    fn select(&mut self, goal: Option<&[f32]>, rng: &mut PlanRng) -> Result<NodeId, SelectError>;

    /// Like [`Selector::select`], but `None` where the selector's own criterion finds no node
    /// fit to expand towards `goal` (a [`TdcCutoff`] with no node within its cutoff), instead
    /// of a fallback choice. Selectors without such a criterion always pick (the default).
    fn select_eligible(
        &mut self,
        goal: Option<&[f32]>,
        rng: &mut PlanRng,
    ) -> Result<Option<NodeId>, SelectError> {
        self.select(goal, rng).map(Some)
    }
}

impl<T: Selector + ?Sized> Selector for Box<T> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn clear(&mut self) {
        (**self).clear()
    }
    fn insert(&mut self, id: NodeId, observation: &[f32], cost: u64) -> Result<(), SelectError> {
        (**self).insert(id, observation, cost)
    }
    fn select(&mut self, goal: Option<&[f32]>, rng: &mut PlanRng) -> Result<NodeId, SelectError> {
        (**self).select(goal, rng)
    }
    fn select_eligible(
        &mut self,
        goal: Option<&[f32]>,
        rng: &mut PlanRng,
    ) -> Result<Option<NodeId>, SelectError> {
        (**self).select_eligible(goal, rng)
    }
}

/// A selector chosen by name, e.g. from a command line.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelectorKind {
    /// [`TdcCutoff`] with this cutoff in control steps.
    Tdc {
        /// The cutoff `d_cutoff`, in control steps.
        d_cutoff: f64,
    },
    /// [`NearestL2`].
    L2,
    /// [`Uniform`].
    Uniform,
    /// [`TdcCutoff`] with this cutoff over a distance the environment computes from what it
    /// knows (an oracle, not a learned TDC): how far a TDC that is never wrong about the
    /// environment's tasks would take the search. For diagnosis; not in the paper.
    Oracle {
        /// The cutoff `d_cutoff`, in control steps.
        d_cutoff: f64,
    },
}

impl SelectorKind {
    /// Parse "tdc", "l2", "uniform" or "oracle"; `d_cutoff` is used for "tdc" and "oracle".
    pub fn parse(name: &str, d_cutoff: f64) -> Result<Self, ConfigError> {
        match name {
            "tdc" => Ok(Self::Tdc { d_cutoff }),
            "oracle" => Ok(Self::Oracle { d_cutoff }),
            "l2" => Ok(Self::L2),
            "uniform" => Ok(Self::Uniform),
            other => Err(ConfigError::UnknownSelector(other.to_string())),
        }
    }

    /// The selector's short name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Tdc { .. } => "tdc",
            Self::L2 => "l2",
            Self::Uniform => "uniform",
            Self::Oracle { .. } => "oracle",
        }
    }
}

/// BELT's selector: temporal-distance cutoff, then lowest cost-to-come.
///
/// Eligible nodes are those with `P(Δt < d_cutoff) ≥ 0.5` under the temporal distance model.
/// The eligible node with the lowest cost-to-come is chosen (ties: lower expected Δt, then
/// the older node). If no node is eligible, the node with the lowest expected Δt is chosen
/// (exact ties: uniformly at random).
///
/// Nodes are visited in order of cost (then age), so the search stops at the first node
/// costlier than the best eligible one: the model is asked about those nodes only
/// ([`TemporalDistance::predict_ordered`]).
#[derive(Debug, Clone)]
pub struct TdcCutoff<T> {
    model: T,
    d_cutoff: f64,
    below: [f32; NUM_BINS],
    representative: [f32; NUM_BINS],
    ids: Vec<NodeId>,
    costs: Vec<u64>,
    /// Insertion indices sorted by (cost, index).
    by_cost: Vec<u32>,
    /// Expected Δt of each node at the last selection (all of them when none was eligible).
    expected: Vec<f32>,
}

impl<T: TemporalDistance> TdcCutoff<T> {
    /// A TDC-cutoff selector over `model`; `d_cutoff` is in control steps (paper: 64).
    pub fn new(model: T, d_cutoff: f64) -> Result<Self, ConfigError> {
        if !(d_cutoff.is_finite() && d_cutoff > 0.0) {
            return Err(ConfigError::BadCutoff(d_cutoff));
        }
        let mut representative = [0.0f32; NUM_BINS];
        for (k, r) in representative.iter_mut().enumerate() {
            *r = TemporalBins::representative(k) as f32;
        }
        Ok(Self {
            model,
            d_cutoff,
            below: TemporalBins::below_weights(d_cutoff),
            representative,
            ids: Vec::new(),
            costs: Vec::new(),
            by_cost: Vec::new(),
            expected: Vec::new(),
        })
    }

    /// The cutoff in control steps.
    pub fn d_cutoff(&self) -> f64 {
        self.d_cutoff
    }

    /// The temporal distance model.
    pub fn model(&self) -> &T {
        &self.model
    }

    /// The insertion index of the cheapest eligible node (ties: lower expected Δt, then the
    /// older node), or `None` when no node is eligible (then every node was visited and its
    /// expected Δt recorded for [`Self::fallback`]).
    fn best_eligible(&mut self, goal: Option<&[f32]>) -> Result<Option<usize>, SelectError> {
        let goal = goal.ok_or(SelectError::GoalRequired("tdc"))?;
        let n = self.ids.len();
        if n == 0 {
            return Err(SelectError::Empty);
        }
        if self.model.len() != n {
            return Err(SelectError::BadModel {
                selector: "tdc",
                problem: format!(
                    "it holds {} nodes and the selector {n} (does its clear() forget the last \
                     plan's, and its insert() keep every node?)",
                    self.model.len()
                ),
            });
        }
        // Best eligible: (cost, expected, index), over the nodes in (cost, index) order up to
        // the first one costlier than the best so far.
        let Self {
            model,
            below,
            representative,
            costs,
            by_cost,
            expected: expected_of,
            ..
        } = self;
        expected_of.resize(n, 0.0);
        let mut eligible: Option<(u64, f32, usize)> = None;
        let mut bad: Option<String> = None;
        model
            .predict_ordered(goal, by_cost, &mut |i, p| {
                let Some(&cost) = costs.get(i) else {
                    bad = Some(format!("it answered for node {i} of {n}"));
                    return false;
                };
                if eligible.is_some_and(|e| cost > e.0) {
                    return false;
                }
                let mut within = 0.0f32;
                let mut expected = 0.0f32;
                for ((pk, bk), rk) in p.iter().zip(below.iter()).zip(representative.iter()) {
                    within += bk * pk;
                    expected += rk * pk;
                }
                if !(within.is_finite() && expected.is_finite()) {
                    bad = Some(format!(
                        "its class probabilities for node {i} are not finite ({p:?})"
                    ));
                    return false;
                }
                expected_of[i] = expected;
                if within >= 0.5 && eligible.is_none_or(|e| (cost, expected) < (e.0, e.1)) {
                    eligible = Some((cost, expected, i));
                }
                true
            })
            .map_err(SelectError::Model)?;
        if let Some(problem) = bad {
            return Err(SelectError::BadModel {
                selector: "tdc",
                problem,
            });
        }
        Ok(eligible.map(|e| e.2))
    }

    /// When no node is eligible: the lowest expected Δt, ties broken uniformly at random
    /// (reservoir sampling): a goal that every node is equally far from, typically
    /// unreachable from all, says nothing about where to grow, and a fixed tie-break would
    /// re-expand the root every time.
    fn fallback(&self, rng: &mut PlanRng) -> Result<usize, SelectError> {
        let mut fallback: Option<(f32, usize)> = None;
        let mut ties = 0u32;
        for (i, &expected) in self.expected.iter().enumerate().take(self.ids.len()) {
            match fallback {
                Some((best, _)) if expected > best => {}
                Some((best, _)) if expected == best => {
                    ties += 1;
                    if rng.random_range(0..ties) == 0 {
                        fallback = Some((expected, i));
                    }
                }
                _ => {
                    fallback = Some((expected, i));
                    ties = 1;
                }
            }
        }
        fallback.map(|f| f.1).ok_or(SelectError::Empty)
    }
}

impl<T: TemporalDistance> Selector for TdcCutoff<T> {
    fn name(&self) -> &'static str {
        "tdc"
    }

    fn clear(&mut self) {
        self.model.clear();
        self.ids.clear();
        self.costs.clear();
        self.by_cost.clear();
    }

    fn insert(&mut self, id: NodeId, observation: &[f32], cost: u64) -> Result<(), SelectError> {
        let index = u32::try_from(self.ids.len())
            .map_err(|_| SelectError::Model("more than u32::MAX nodes".into()))?;
        self.model.insert(observation).map_err(SelectError::Model)?;
        let costs = &self.costs;
        let at = self.by_cost.partition_point(|&j| costs[j as usize] <= cost);
        self.by_cost.insert(at, index);
        self.ids.push(id);
        self.costs.push(cost);
        Ok(())
    }

    fn select(&mut self, goal: Option<&[f32]>, rng: &mut PlanRng) -> Result<NodeId, SelectError> {
        let index = match self.best_eligible(goal)? {
            Some(i) => i,
            None => self.fallback(rng)?,
        };
        Ok(self.ids[index])
    }

    fn select_eligible(
        &mut self,
        goal: Option<&[f32]>,
        _rng: &mut PlanRng,
    ) -> Result<Option<NodeId>, SelectError> {
        Ok(self.best_eligible(goal)?.map(|i| self.ids[i]))
    }
}

/// Classic RRT selection: the node nearest (Euclidean) to the goal observation, through an
/// incremental k-d tree. The observation length is fixed by the first inserted node.
#[derive(Debug, Clone, Default)]
pub struct NearestL2 {
    index: Option<KdTree>,
    ids: Vec<NodeId>,
}

impl NearestL2 {
    /// An empty nearest-neighbour selector.
    pub fn new() -> Self {
        Self::default()
    }

    fn check(&self, observation: &[f32]) -> Result<(), SelectError> {
        if observation.is_empty() {
            return Err(SelectError::EmptyObservation("l2"));
        }
        match &self.index {
            Some(t) if t.dim() != observation.len() => Err(SelectError::Dimension {
                selector: "l2",
                expected: t.dim(),
                got: observation.len(),
            }),
            _ => Ok(()),
        }
    }
}

impl Selector for NearestL2 {
    fn name(&self) -> &'static str {
        "l2"
    }

    fn clear(&mut self) {
        self.index = None;
        self.ids.clear();
    }

    fn insert(&mut self, id: NodeId, observation: &[f32], _cost: u64) -> Result<(), SelectError> {
        self.check(observation)?;
        self.index
            .get_or_insert_with(|| KdTree::new(observation.len()))
            .insert(observation);
        self.ids.push(id);
        Ok(())
    }

    fn select(&mut self, goal: Option<&[f32]>, _rng: &mut PlanRng) -> Result<NodeId, SelectError> {
        let goal = goal.ok_or(SelectError::GoalRequired("l2"))?;
        self.check(goal)?;
        let (i, _) = self
            .index
            .as_ref()
            .and_then(|t| t.nearest(goal))
            .ok_or(SelectError::Empty)?;
        Ok(self.ids[i as usize])
    }
}

/// A node uniformly at random.
#[derive(Debug, Clone, Default)]
pub struct Uniform {
    ids: Vec<NodeId>,
}

impl Uniform {
    /// An empty uniform selector.
    pub fn new() -> Self {
        Self::default()
    }
}

impl Selector for Uniform {
    fn name(&self) -> &'static str {
        "uniform"
    }

    fn clear(&mut self) {
        self.ids.clear();
    }

    fn insert(&mut self, id: NodeId, _observation: &[f32], _cost: u64) -> Result<(), SelectError> {
        self.ids.push(id);
        Ok(())
    }

    fn select(&mut self, _goal: Option<&[f32]>, rng: &mut PlanRng) -> Result<NodeId, SelectError> {
        if self.ids.is_empty() {
            return Err(SelectError::Empty);
        }
        Ok(self.ids[rng.random_range(0..self.ids.len())])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BoxError;
    use rand::SeedableRng;

    /// A temporal distance that is exact for points on a line moving one unit per step.
    struct LineDistance {
        xs: Vec<f32>,
    }

    impl TemporalDistance for LineDistance {
        fn clear(&mut self) {
            self.xs.clear();
        }
        fn insert(&mut self, o: &[f32]) -> Result<(), BoxError> {
            self.xs.push(o[0]);
            Ok(())
        }
        fn len(&self) -> usize {
            self.xs.len()
        }
        fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
            for (x, o) in self.xs.iter().zip(out.iter_mut()) {
                *o = [0.0; NUM_BINS];
                o[TemporalBins::bin_of(f64::from((goal[0] - x).abs()))] = 1.0;
            }
            Ok(())
        }
    }

    fn rng() -> PlanRng {
        PlanRng::seed_from_u64(7)
    }

    /// [`LineDistance`] answering one node at a time, counting the nodes it was asked about.
    struct CountingLine {
        line: LineDistance,
        asked: std::cell::Cell<usize>,
    }

    impl TemporalDistance for CountingLine {
        fn clear(&mut self) {
            self.line.clear();
        }
        fn insert(&mut self, o: &[f32]) -> Result<(), BoxError> {
            self.line.insert(o)
        }
        fn len(&self) -> usize {
            self.line.len()
        }
        fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
            self.line.predict(goal, out)
        }
        fn predict_ordered(
            &self,
            goal: &[f32],
            order: &[u32],
            visit: &mut dyn FnMut(usize, &[f32; NUM_BINS]) -> bool,
        ) -> Result<(), BoxError> {
            self.line.predict_ordered(goal, order, &mut |i, p| {
                self.asked.set(self.asked.get() + 1);
                visit(i, p)
            })
        }
    }

    /// The selection rule computed over every node in insertion order: the nodes it may pick
    /// (one, or every node of the lowest expected Δt when none is eligible).
    fn brute_force(xs: &[f32], costs: &[u64], goal: f32, cutoff: f64) -> Vec<usize> {
        let below = TemporalBins::below_weights(cutoff);
        let key = |i: usize| {
            let mut p = [0.0f32; NUM_BINS];
            p[TemporalBins::bin_of(f64::from((goal - xs[i]).abs()))] = 1.0;
            let within: f32 = p.iter().zip(&below).map(|(a, b)| a * b).sum();
            let expected: f32 = (0..NUM_BINS)
                .map(|k| p[k] * TemporalBins::representative(k) as f32)
                .sum();
            (within, expected)
        };
        let eligible = (0..xs.len()).filter(|&i| key(i).0 >= 0.5).min_by(|&a, &b| {
            (costs[a], key(a).1)
                .partial_cmp(&(costs[b], key(b).1))
                .unwrap()
        });
        if let Some(e) = eligible {
            return vec![e];
        }
        let best = (0..xs.len())
            .map(|i| key(i).1)
            .fold(f32::INFINITY, f32::min);
        (0..xs.len()).filter(|&i| key(i).1 == best).collect()
    }

    #[test]
    fn tdc_selection_in_cost_order_is_the_rule_over_all_nodes() {
        let mut r = PlanRng::seed_from_u64(3);
        let mut skipped = 0;
        for trial in 0..200 {
            let n = r.random_range(1..300);
            let mut xs: Vec<f32> = (0..n).map(|i| (i * 40) as f32).collect();
            for i in (1..n).rev() {
                xs.swap(i, r.random_range(0..=i));
            }
            let costs: Vec<u64> = (0..n).map(|_| r.random_range(0..20) * 32).collect();
            let goal = r.random_range(-200.0..(n as f32 * 40.0 + 200.0));
            let cutoff = [8.0, 64.0, 128.0][trial % 3];
            for counted in [false, true] {
                let line = LineDistance { xs: vec![] };
                let pick = if counted {
                    let mut s = TdcCutoff::new(
                        CountingLine {
                            line,
                            asked: 0.into(),
                        },
                        cutoff,
                    )
                    .unwrap();
                    for (i, (x, &c)) in xs.iter().zip(&costs).enumerate() {
                        s.insert(NodeId(i as u32), &[*x], c).unwrap();
                    }
                    let pick = s.select(Some(&[goal]), &mut rng()).unwrap();
                    skipped += n - s.model().asked.get();
                    pick
                } else {
                    let mut s = TdcCutoff::new(line, cutoff).unwrap();
                    for (i, (x, &c)) in xs.iter().zip(&costs).enumerate() {
                        s.insert(NodeId(i as u32), &[*x], c).unwrap();
                    }
                    s.select(Some(&[goal]), &mut rng()).unwrap()
                };
                let allowed = brute_force(&xs, &costs, goal, cutoff);
                assert!(
                    allowed.contains(&(pick.0 as usize)),
                    "{trial}: {pick:?} {allowed:?}"
                );
            }
        }
        // Nodes costlier than the best eligible one are not asked about.
        assert!(skipped > 0);
    }

    #[test]
    fn tdc_prefers_cheap_eligible_node_over_nearest() {
        // Paper Fig. 3a: node 1 is closer to the goal, node 3 has a lower cost-to-come.
        let mut s = TdcCutoff::new(LineDistance { xs: vec![] }, 64.0).unwrap();
        s.insert(NodeId(1), &[99.0], 500).unwrap();
        s.insert(NodeId(3), &[60.0], 100).unwrap();
        s.insert(NodeId(4), &[-100.0], 0).unwrap(); // cheap but too far
        assert_eq!(s.select(Some(&[100.0]), &mut rng()).unwrap(), NodeId(3));
    }

    #[test]
    fn tdc_ties_on_cost_go_to_the_nearer_node() {
        let mut s = TdcCutoff::new(LineDistance { xs: vec![] }, 64.0).unwrap();
        s.insert(NodeId(1), &[70.0], 64).unwrap();
        s.insert(NodeId(2), &[98.0], 64).unwrap();
        assert_eq!(s.select(Some(&[100.0]), &mut rng()).unwrap(), NodeId(2));
    }

    #[test]
    fn tdc_without_eligible_nodes_takes_the_nearest() {
        let mut s = TdcCutoff::new(LineDistance { xs: vec![] }, 8.0).unwrap();
        s.insert(NodeId(1), &[0.0], 0).unwrap();
        s.insert(NodeId(2), &[50.0], 900).unwrap();
        assert_eq!(s.select(Some(&[100.0]), &mut rng()).unwrap(), NodeId(2));
    }

    #[test]
    fn tdc_select_eligible_declines_where_no_node_is_within_the_cutoff() {
        let mut s = TdcCutoff::new(LineDistance { xs: vec![] }, 8.0).unwrap();
        s.insert(NodeId(1), &[0.0], 0).unwrap();
        s.insert(NodeId(2), &[50.0], 900).unwrap();
        assert_eq!(s.select_eligible(Some(&[100.0]), &mut rng()).unwrap(), None);
        assert_eq!(
            s.select_eligible(Some(&[47.0]), &mut rng()).unwrap(),
            Some(NodeId(2))
        );
        // Selectors without a criterion always pick.
        let mut u = Uniform::new();
        u.insert(NodeId(1), &[0.0], 0).unwrap();
        assert_eq!(
            u.select_eligible(Some(&[100.0]), &mut rng()).unwrap(),
            Some(NodeId(1))
        );
    }

    #[test]
    fn bad_cutoffs_are_errors() {
        for c in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(TdcCutoff::new(LineDistance { xs: vec![] }, c).is_err());
        }
    }

    #[test]
    fn l2_finds_nearest_and_checks_dimension() {
        let mut s = NearestL2::new();
        s.insert(NodeId(0), &[0.0, 0.0], 0).unwrap();
        s.insert(NodeId(1), &[5.0, 5.0], 0).unwrap();
        s.insert(NodeId(2), &[9.0, 1.0], 0).unwrap();
        assert_eq!(s.select(Some(&[8.0, 2.0]), &mut rng()).unwrap(), NodeId(2));
        assert!(matches!(
            s.insert(NodeId(3), &[1.0], 0),
            Err(SelectError::Dimension { .. })
        ));
        assert!(matches!(
            s.select(None, &mut rng()),
            Err(SelectError::GoalRequired("l2"))
        ));
    }

    #[test]
    fn l2_survives_many_identical_coordinates() {
        // Flags in observations repeat exactly; the k-d tree must not choke on them.
        let mut s = NearestL2::new();
        for i in 0..5000u32 {
            s.insert(NodeId(i), &[(i % 97) as f32, 0.0, 1.0], 0)
                .unwrap();
        }
        assert_eq!(
            s.select(Some(&[3.2, 0.0, 1.0]), &mut rng()).unwrap().0 % 97,
            3
        );
    }

    #[test]
    fn uniform_needs_a_node() {
        let mut s = Uniform::new();
        assert!(matches!(
            s.select(None, &mut rng()),
            Err(SelectError::Empty)
        ));
        s.insert(NodeId(5), &[], 0).unwrap();
        assert_eq!(s.select(None, &mut rng()).unwrap(), NodeId(5));
    }

    #[test]
    fn progress_first_costs_prefer_the_more_advanced_eligible_node() {
        use crate::selection_cost;
        // Integer order of the packed cost is (shortfall, cost-to-come).
        assert!(selection_cost(true, 0.5, 10_000) < selection_cost(true, 0.25, 0));
        assert!(selection_cost(true, 0.5, 32) < selection_cost(true, 0.5, 64));
        assert_eq!(selection_cost(false, 0.9, 96), 96);
        assert_eq!(selection_cost(true, 1.0, 7), 7);
        // Two eligible nodes: the root (nothing done, cost 0) and a node one task further
        // (half done, cost 500); the goal is within the cutoff of both.
        for (progress_first, want) in [(false, NodeId::ROOT), (true, NodeId(1))] {
            let mut sel = TdcCutoff::new(LineDistance { xs: Vec::new() }, 64.0).unwrap();
            sel.insert(NodeId::ROOT, &[0.0], selection_cost(progress_first, 0.0, 0))
                .unwrap();
            sel.insert(NodeId(1), &[1.0], selection_cost(progress_first, 0.5, 500))
                .unwrap();
            assert_eq!(sel.select(Some(&[2.0]), &mut rng()).unwrap(), want);
        }
    }
}
