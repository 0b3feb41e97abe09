//! Temporal distance: how many control steps the policy needs from one state to another.

use crate::BoxError;

/// Number of temporal-distance classes: the paper's nine exponential bins
/// `[0,1), [1,2), [2,4), …, [128,256)` plus one class for "≥ 256 steps or unreachable".
pub const NUM_BINS: usize = 10;

/// The paper's exponential temporal-distance bins (after Aytar et al.), in control steps.
#[derive(Debug, Clone, Copy, Default)]
pub struct TemporalBins;

impl TemporalBins {
    /// Lower edge of bin `k` (`k < NUM_BINS`); the last class starts at 256.
    pub const fn lower(k: usize) -> f64 {
        if k == 0 {
            0.0
        } else {
            (1u64 << (k - 1)) as f64
        }
    }

    /// Upper edge of bin `k`; infinite for the last ("≥ 256 / unreachable") class.
    pub fn upper(k: usize) -> f64 {
        if k + 1 >= NUM_BINS {
            f64::INFINITY
        } else {
            (1u64 << k) as f64
        }
    }

    /// The bin index of a temporal distance of `dt` steps (non-finite or ≥ 256: last class).
    pub fn bin_of(dt: f64) -> usize {
        if !dt.is_finite() || dt >= 256.0 {
            return NUM_BINS - 1;
        }
        if dt < 1.0 {
            return 0;
        }
        // dt in [2^(k-1), 2^k) -> bin k.
        ((dt.log2().floor() as usize) + 1).min(NUM_BINS - 1)
    }

    /// A representative distance of each class, for expected values: the geometric middle of
    /// the bin (0.5 for the first) and 512 for the "≥ 256 / unreachable" class.
    pub fn representative(k: usize) -> f64 {
        match k {
            0 => 0.5,
            k if k + 1 >= NUM_BINS => 512.0,
            k => (Self::lower(k) * Self::upper(k)).sqrt(),
        }
    }

    /// Weights `w_k` with `P(Δt < cutoff) = Σ w_k p_k`: 1 for bins wholly below the cutoff,
    /// the log-uniform fraction of the bin that straddles it (linear in the first bin), 0 above.
    pub fn below_weights(cutoff: f64) -> [f32; NUM_BINS] {
        let mut w = [0.0f32; NUM_BINS];
        for (k, wk) in w.iter_mut().enumerate().take(NUM_BINS - 1) {
            let (lo, hi) = (Self::lower(k), Self::upper(k));
            *wk = if cutoff >= hi {
                1.0
            } else if cutoff <= lo {
                0.0
            } else if k == 0 {
                (cutoff / hi) as f32
            } else {
                ((cutoff.ln() - lo.ln()) / (hi.ln() - lo.ln())) as f32
            };
        }
        w
    }
}

/// A temporal distance model (the paper's TDC) with a batched call over the tree's nodes.
///
/// BELT evaluates the distance from every tree node to the sampled goal at every iteration, so
/// the model keeps a per-node cache filled once at insertion (a two-tower embedding, a cached
/// first layer, or an analytic precomputation) and answers one goal against all nodes at once.
/// Nodes are identified by insertion order: the `i`-th call to [`TemporalDistance::insert`] is
/// row `i` of [`TemporalDistance::predict`]'s output.
pub trait TemporalDistance {
    /// Forget every inserted node.
    fn clear(&mut self);

    /// Cache a node's observation; it becomes row `len()` of later predictions.
    fn insert(&mut self, observation: &[f32]) -> Result<(), BoxError>;

    /// Number of inserted nodes.
    fn len(&self) -> usize;

    /// Whether no node is inserted.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// For every inserted node `i`, write into `out[i]` the class probabilities of the
    /// temporal distance from that node to `goal` (classes as in [`TemporalBins`]).
    /// `out.len()` equals `len()`.
    fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError>;

    /// The class probabilities from the nodes `order` lists (insertion indices) to `goal`,
    /// handed to `visit(node, probabilities)` in that order until `visit` returns `false`.
    /// The probabilities are those [`TemporalDistance::predict`] gives. A model that can
    /// evaluate one node at a time overrides this to skip the nodes never visited (the
    /// TDC-cutoff selector stops at the first cost above its best eligible node's); the
    /// default predicts every node first.
    fn predict_ordered(
        &self,
        goal: &[f32],
        order: &[u32],
        visit: &mut dyn FnMut(usize, &[f32; NUM_BINS]) -> bool,
    ) -> Result<(), BoxError> {
        let mut all = vec![[0.0; NUM_BINS]; self.len()];
        self.predict(goal, &mut all)?;
        for &i in order {
            if !visit(i as usize, &all[i as usize]) {
                break;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_match_the_paper() {
        assert_eq!(TemporalBins::bin_of(0.0), 0);
        assert_eq!(TemporalBins::bin_of(0.99), 0);
        assert_eq!(TemporalBins::bin_of(1.0), 1);
        assert_eq!(TemporalBins::bin_of(3.9), 2);
        assert_eq!(TemporalBins::bin_of(4.0), 3);
        assert_eq!(TemporalBins::bin_of(255.9), 8);
        assert_eq!(TemporalBins::bin_of(256.0), 9);
        assert_eq!(TemporalBins::bin_of(f64::INFINITY), 9);
        for k in 0..NUM_BINS - 1 {
            assert_eq!(TemporalBins::bin_of(TemporalBins::lower(k)), k);
            assert_eq!(TemporalBins::bin_of(TemporalBins::representative(k)), k);
        }
    }

    #[test]
    fn below_weights_at_power_of_two_are_whole_bins() {
        let w = TemporalBins::below_weights(64.0);
        assert_eq!(&w[..7], &[1.0; 7]);
        assert_eq!(&w[7..], &[0.0; 3]);
        let w = TemporalBins::below_weights(48.0);
        assert!(w[6] > 0.5 && w[6] < 0.7, "{w:?}");
    }
}
