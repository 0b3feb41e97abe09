//! An analytic temporal distance for the maze, with the per-node caching a learned TDC uses.

use super::{Lamp, World, dist};
use crate::{BoxError, NUM_BINS, TemporalDistance};
use rayon::prelude::*;
use std::sync::Arc;

/// Below this many nodes the batched call runs on one thread (rayon's fork costs more).
const PARALLEL_MIN_NODES: usize = 2048;

/// Per-node work done once at insertion.
#[derive(Debug, Clone, Copy)]
struct NodeCache {
    pos: [f32; 2],
    room: u8,
    lamps: u8,
    /// Distance to each door centre, and the lamps the straight segment there would light.
    to_door: [(f32, u8); 3],
}

/// Temporal distance from the maze's geometry, for the maze's controller.
///
/// The controller ignores the goal's lamps: it follows the route through the open doorways to
/// the goal's position. So the goal state is reachable exactly when that route lights the lamps
/// the goal has and the node lacks, and no other (lamps never go out); then the estimate is the
/// route's length over the controller's speed, inflated by a slack for the action noise.
/// Otherwise the goal is unreachable. The estimate becomes a probability vector over the
/// paper's bins through a log-normal spread, standing in for a classifier's uncertainty.
///
/// Like a two-tower TDC, node-side work (distances and lamps to every door) is cached at
/// insertion and goal-side work (the same from every door) is done once per batched call, so a
/// node-goal pair costs a few table look-ups.
#[derive(Debug, Clone)]
pub struct MazeTdc {
    world: Arc<World>,
    sigma: f32,
    slack: f32,
    nodes: Vec<NodeCache>,
    /// `door_to_door[a][b]`: distance and lamps of the segment between two door centres.
    door_to_door: [[(f32, u8); 3]; 3],
    cdf: NormalCdf,
}

/// Lamps whose regions the segment `a → b` crosses.
fn lamps_on_segment(world: &World, a: [f32; 2], b: [f32; 2]) -> u8 {
    Lamp::ALL
        .iter()
        .filter(|l| world.regions[**l as usize].intersects_segment(a, b))
        .fold(0, |m, l| m | l.bit())
}

impl MazeTdc {
    /// A temporal distance for `world` with the default spread (σ = 0.35 in log-steps) and
    /// slack (1.15).
    pub fn new(world: Arc<World>) -> Self {
        let mut door_to_door = [[(0.0f32, 0u8); 3]; 3];
        for (a, row) in door_to_door.iter_mut().enumerate() {
            for (b, cell) in row.iter_mut().enumerate() {
                let (ca, cb) = (
                    world.doors[a].center(world.wall),
                    world.doors[b].center(world.wall),
                );
                *cell = (dist(ca, cb), lamps_on_segment(&world, ca, cb));
            }
        }
        Self {
            world,
            sigma: 0.35,
            slack: 1.15,
            nodes: Vec::new(),
            door_to_door,
            cdf: NormalCdf::new(),
        }
    }

    fn door_segments(&self, p: [f32; 2]) -> [(f32, u8); 3] {
        let w = &*self.world;
        let mut out = [(0.0, 0); 3];
        for (d, o) in out.iter_mut().enumerate() {
            let c = w.doors[d].center(w.wall);
            *o = (dist(p, c), lamps_on_segment(w, p, c));
        }
        out
    }

    fn cache(&self, o: &[f32]) -> NodeCache {
        let pos = [o[0], o[1]];
        NodeCache {
            pos,
            room: self.world.room(pos) as u8,
            lamps: lamps_of(o),
            to_door: self.door_segments(pos),
        }
    }

    /// Estimated steps from a cached node to the goal (infinite if unreachable).
    fn steps(&self, n: &NodeCache, goal: &GoalCache) -> f32 {
        if n.lamps & !goal.lamps != 0 {
            return f32::INFINITY;
        }
        let switch = n.lamps & Lamp::S.bit() != 0;
        let Some(route) = self.world.route(n.room as usize, goal.room, switch) else {
            return f32::INFINITY;
        };
        let (length, lit) = match (route.first(), route.last()) {
            (Some(&first), Some(&last)) => {
                let (mut d, mut lit) = n.to_door[first];
                for w in route.windows(2) {
                    let (dd, l) = self.door_to_door[w[0]][w[1]];
                    d += dd;
                    lit |= l;
                }
                let (dg, lg) = goal.from_door[last];
                (d + dg, lit | lg)
            }
            _ => (
                dist(n.pos, goal.pos),
                lamps_on_segment(&self.world, n.pos, goal.pos),
            ),
        };
        if n.lamps | lit != goal.lamps {
            return f32::INFINITY;
        }
        length / self.world.speed * self.slack
    }
    fn probabilities(&self, steps: f32, out: &mut [f32; NUM_BINS]) {
        *out = [0.0; NUM_BINS];
        if !steps.is_finite() {
            out[NUM_BINS - 1] = 1.0;
            return;
        }
        let ln_m = steps.max(0.25).ln();
        let mut prev = 0.0f32;
        for (k, o) in out.iter_mut().enumerate().take(NUM_BINS - 1) {
            // Upper edge of bin k is 2^k.
            let z = (k as f32 * std::f32::consts::LN_2 - ln_m) / self.sigma;
            let c = self.cdf.eval(z);
            *o = c - prev;
            prev = c;
        }
        out[NUM_BINS - 1] = 1.0 - prev;
    }
}

/// Goal-side work of one batched call.
struct GoalCache {
    pos: [f32; 2],
    room: usize,
    lamps: u8,
    from_door: [(f32, u8); 3],
}

fn lamps_of(o: &[f32]) -> u8 {
    Lamp::ALL
        .iter()
        .filter(|l| o[l.obs_index()] > 0.5)
        .fold(0, |m, l| m | l.bit())
}

impl TemporalDistance for MazeTdc {
    fn clear(&mut self) {
        self.nodes.clear();
    }

    fn insert(&mut self, observation: &[f32]) -> Result<(), BoxError> {
        if observation.len() != super::OBS_DIM {
            return Err(format!(
                "maze observation must have {} entries, got {}",
                super::OBS_DIM,
                observation.len()
            )
            .into());
        }
        let c = self.cache(observation);
        self.nodes.push(c);
        Ok(())
    }

    fn len(&self) -> usize {
        self.nodes.len()
    }

    fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
        let goal = self.goal_cache(goal)?;
        let one = |(n, o): (&NodeCache, &mut [f32; NUM_BINS])| {
            self.probabilities(self.steps(n, &goal), o);
        };
        if self.nodes.len() >= PARALLEL_MIN_NODES {
            self.nodes
                .par_iter()
                .zip(out.par_iter_mut())
                .with_min_len(512)
                .for_each(one);
        } else {
            self.nodes.iter().zip(out.iter_mut()).for_each(one);
        }
        Ok(())
    }

    fn predict_ordered(
        &self,
        goal: &[f32],
        order: &[u32],
        visit: &mut dyn FnMut(usize, &[f32; NUM_BINS]) -> bool,
    ) -> Result<(), BoxError> {
        let goal = self.goal_cache(goal)?;
        let mut p = [0.0; NUM_BINS];
        for &i in order {
            let n = self
                .nodes
                .get(i as usize)
                .ok_or_else(|| format!("node {i} of {} inserted", self.nodes.len()))?;
            self.probabilities(self.steps(n, &goal), &mut p);
            if !visit(i as usize, &p) {
                break;
            }
        }
        Ok(())
    }
}

impl MazeTdc {
    /// The goal side of a prediction.
    fn goal_cache(&self, goal: &[f32]) -> Result<GoalCache, BoxError> {
        if goal.len() != super::OBS_DIM {
            return Err(format!(
                "maze goal must have {} entries, got {}",
                super::OBS_DIM,
                goal.len()
            )
            .into());
        }
        let pos = [goal[0], goal[1]];
        Ok(GoalCache {
            pos,
            room: self.world.room(pos),
            lamps: lamps_of(goal),
            from_door: self.door_segments(pos),
        })
    }
}

/// The standard normal CDF from a table with linear interpolation (|error| < 1e-5), because the
/// exact `erf` would dominate the batched call.
#[derive(Debug, Clone)]
struct NormalCdf {
    table: Vec<f32>,
}

const CDF_RANGE: f32 = 6.0;
const CDF_POINTS: usize = 4097;

impl NormalCdf {
    fn new() -> Self {
        let table = (0..CDF_POINTS)
            .map(|i| {
                let z = -CDF_RANGE + 2.0 * CDF_RANGE * i as f32 / (CDF_POINTS - 1) as f32;
                (0.5 * (1.0 + erf(f64::from(z) / std::f64::consts::SQRT_2))) as f32
            })
            .collect();
        Self { table }
    }

    fn eval(&self, z: f32) -> f32 {
        if z <= -CDF_RANGE {
            return 0.0;
        }
        if z >= CDF_RANGE {
            return 1.0;
        }
        let x = (z + CDF_RANGE) / (2.0 * CDF_RANGE) * (CDF_POINTS - 1) as f32;
        let i = (x as usize).min(CDF_POINTS - 2);
        let f = x - i as f32;
        self.table[i] * (1.0 - f) + self.table[i + 1] * f
    }
}

/// erf by its Maclaurin series (|x| small) or the continued-fraction-free complementary
/// asymptotic form; accurate to ~1e-12 over the table's range.
fn erf(x: f64) -> f64 {
    if x.abs() < 3.0 {
        // Series: erf x = 2/sqrt(pi) * sum (-1)^n x^(2n+1) / (n! (2n+1)).
        let mut sum = 0.0;
        let mut term = x;
        let mut n = 0.0;
        while term.abs() > 1e-17 {
            sum += term / (2.0 * n + 1.0);
            n += 1.0;
            term *= -x * x / n;
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else {
        // erfc x ~ exp(-x^2)/(x sqrt(pi)) * (1 - 1/(2x^2) + 3/(4x^4) - 15/(8x^6)).
        let ax = x.abs();
        let x2 = ax * ax;
        let tail = (-x2).exp() / (ax * std::f64::consts::PI.sqrt())
            * (1.0 - 1.0 / (2.0 * x2) + 3.0 / (4.0 * x2 * x2) - 15.0 / (8.0 * x2 * x2 * x2));
        (1.0 - tail).copysign(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TemporalBins;
    use crate::maze::MazeState;

    fn predict_one(tdc: &mut MazeTdc, node: &MazeState, goal: &MazeState) -> [f32; NUM_BINS] {
        tdc.clear();
        tdc.insert(&node.0).unwrap();
        let mut out = [[0.0; NUM_BINS]];
        tdc.predict(&goal.0, &mut out).unwrap();
        out[0]
    }

    #[test]
    fn the_ordered_pass_gives_the_batched_probabilities_and_stops() {
        let mut tdc = MazeTdc::new(Arc::new(World::default()));
        let nodes: Vec<MazeState> = (0..40)
            .map(|i| MazeState::at(0.5 + (i % 8) as f32, 0.5 + (i / 8) as f32))
            .collect();
        for n in &nodes {
            tdc.insert(&n.0).unwrap();
        }
        let goal = MazeState::at(3.0, 2.0);
        let mut all = vec![[0.0; NUM_BINS]; nodes.len()];
        tdc.predict(&goal.0, &mut all).unwrap();
        let order: Vec<u32> = (0..nodes.len() as u32).rev().collect();
        let mut seen = Vec::new();
        tdc.predict_ordered(&goal.0, &order, &mut |i, p| {
            assert_eq!(*p, all[i], "node {i}");
            seen.push(i);
            seen.len() < 25
        })
        .unwrap();
        assert_eq!(seen, (15..40).rev().collect::<Vec<_>>());
        let e = tdc
            .predict_ordered(&goal.0, &[40], &mut |_, _| true)
            .unwrap_err();
        assert!(e.to_string().contains("node 40 of 40"), "{e}");
    }

    #[test]
    fn probabilities_sum_to_one_and_peak_at_the_estimate() {
        let world = World::default();
        let expected_steps = 3.0 / world.speed * 1.15;
        let mut tdc = MazeTdc::new(Arc::new(world));
        let p = predict_one(&mut tdc, &MazeState::at(1.0, 1.0), &MazeState::at(4.0, 1.0));
        let sum: f32 = p.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4);
        // 3 units straight, at the controller's speed, with the noise slack.
        let argmax = (0..NUM_BINS)
            .max_by(|&a, &b| p[a].total_cmp(&p[b]))
            .unwrap();
        assert_eq!(argmax, TemporalBins::bin_of(f64::from(expected_steps)));
    }

    #[test]
    fn lamps_never_go_out_and_the_switch_is_a_detour() {
        let mut tdc = MazeTdc::new(Arc::new(World::default()));
        let mut lit = MazeState::at(1.0, 1.0);
        lit.0[Lamp::A.obs_index()] = 1.0;
        let p = predict_one(&mut tdc, &lit, &MazeState::at(1.0, 2.0));
        assert!(p[NUM_BINS - 1] > 0.999);
        // Just below the locked door, a goal just above it is far: via the switch.
        let below = MazeState::at(1.4, 4.8);
        let mut above = MazeState::at(1.4, 5.3);
        above.0[Lamp::S.obs_index()] = 1.0;
        let p = predict_one(&mut tdc, &below, &above);
        let near: f32 = p[..7].iter().sum();
        assert!(near < 0.01, "{p:?}");
    }

    #[test]
    fn erf_is_accurate() {
        for (x, want) in [
            (0.5, 0.520_499_877_8),
            (1.0, 0.842_700_792_9),
            (2.5, 0.999_593_047_98),
            (3.5, 0.999_999_256_9),
        ] {
            assert!((erf(x) - want).abs() < 1e-8, "{x}");
            assert!((erf(-x) + want).abs() < 1e-8);
        }
    }
}
