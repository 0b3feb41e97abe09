//! An incremental k-d tree over `f32` points of a runtime dimension, for [`crate::NearestL2`].
//!
//! Why not a crate: kiddo (the usual choice) stores points in buckets and panics when more
//! points than a bucket holds share one coordinate, which planner observations do all the time
//! (flags, closed drawers, unpressed buttons are exactly 0.0 in thousands of nodes). This tree
//! keeps one point per node and sends ties to the right, so duplicates are harmless, and it
//! takes the dimension at run time, so any observation length works without const generics.

/// A k-d tree with one point per node; split axis = depth mod dimension.
#[derive(Debug, Clone, Default)]
pub struct KdTree {
    dim: usize,
    /// Flat point storage: point `i` is `points[i*dim..(i+1)*dim]`.
    points: Vec<f32>,
    /// Children of node `i` (`u32::MAX` = none): `[left, right]`.
    children: Vec<[u32; 2]>,
    /// Split axis of node `i`.
    axis: Vec<u16>,
}

const NONE: u32 = u32::MAX;

impl KdTree {
    /// An empty tree for points of `dim` coordinates.
    pub fn new(dim: usize) -> Self {
        Self {
            dim,
            ..Self::default()
        }
    }

    /// Point dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Whether the tree is empty.
    pub fn is_empty(&self) -> bool {
        self.children.is_empty()
    }

    fn point(&self, i: u32) -> &[f32] {
        let i = i as usize * self.dim;
        &self.points[i..i + self.dim]
    }

    /// Insert a point (`p.len() == dim`); returns its index (insertion order).
    pub fn insert(&mut self, p: &[f32]) -> u32 {
        debug_assert_eq!(p.len(), self.dim);
        let id = self.children.len() as u32;
        let mut depth = 0usize;
        if id > 0 {
            let mut cur = 0u32;
            loop {
                let a = self.axis[cur as usize] as usize;
                let side = usize::from(p[a] >= self.point(cur)[a]);
                let next = self.children[cur as usize][side];
                depth += 1;
                if next == NONE {
                    self.children[cur as usize][side] = id;
                    break;
                }
                cur = next;
            }
        }
        self.points.extend_from_slice(p);
        self.children.push([NONE, NONE]);
        self.axis.push((depth % self.dim.max(1)) as u16);
        id
    }

    /// The index of the point nearest to `q` (squared Euclidean), ties to the lower index, and
    /// its squared distance. `None` when empty, or when no distance compares (a NaN in `q`).
    pub fn nearest(&self, q: &[f32]) -> Option<(u32, f32)> {
        if self.is_empty() {
            return None;
        }
        let mut best = (NONE, f32::INFINITY);
        // Explicit stack of (node, lower bound on squared distance to its region).
        let mut stack: Vec<(u32, f32)> = Vec::with_capacity(64);
        stack.push((0, 0.0));
        while let Some((node, bound)) = stack.pop() {
            if bound > best.1 {
                continue;
            }
            let p = self.point(node);
            let d: f32 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.1 || (d == best.1 && node < best.0) {
                best = (node, d);
            }
            let a = self.axis[node as usize] as usize;
            let diff = q[a] - p[a];
            let [left, right] = self.children[node as usize];
            let (near, far) = if diff >= 0.0 {
                (right, left)
            } else {
                (left, right)
            };
            // Far side first on the stack so the near side is explored first.
            if far != NONE {
                let fb = bound.max(diff * diff);
                if fb <= best.1 {
                    stack.push((far, fb));
                }
            }
            if near != NONE {
                stack.push((near, bound));
            }
        }
        (best.0 != NONE).then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(points: &[Vec<f32>], q: &[f32]) -> (u32, f32) {
        let mut best = (u32::MAX, f32::INFINITY);
        for (i, p) in points.iter().enumerate() {
            let d: f32 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.1 {
                best = (i as u32, d);
            }
        }
        best
    }

    proptest! {
        #[test]
        fn nearest_matches_brute_force(
            points in prop::collection::vec(prop::collection::vec(-3i8..3, 3), 1..300),
            q in prop::collection::vec(-40i8..40, 3),
        ) {
            // Small integer grids force many exact duplicates and ties.
            let points: Vec<Vec<f32>> =
                points.iter().map(|p| p.iter().map(|&v| f32::from(v)).collect()).collect();
            let q: Vec<f32> = q.iter().map(|&v| f32::from(v) / 10.0).collect();
            let mut t = KdTree::new(3);
            for p in &points {
                t.insert(p);
            }
            let got = t.nearest(&q).unwrap();
            let want = brute(&points, &q);
            prop_assert_eq!(got.1, want.1);
            prop_assert_eq!(got.0, want.0);
        }
    }
}
