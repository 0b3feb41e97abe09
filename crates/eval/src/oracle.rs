//! The oracle temporal distance: what a TDC that counts the playground's tasks exactly would
//! tell the selector. Not in the paper; a diagnostic (`belt-task:oracle64`): how far
//! BELT's selection rule gets when the distance it is given counts the tasks exactly.

use std::collections::VecDeque;

use belt_core::{BoxError, NUM_BINS, TemporalDistance};
use belt_playground::Observation;
use belt_playground::detect::{Thresholds, planar_angle};
use belt_playground::play::nearest_symbolic_state;
use belt_playground::symbolic::{Block, Pose, SymState};
use belt_playground::task::Task;

use crate::planning::PgState;

/// The class given to a goal that needs no task from a node: the bin holding 16-31 steps.
/// Each further task moves the distance one bin (a doubling) up, to the last class, so under
/// the paper's cutoff of 64 a node is eligible exactly when the goal needs at most one task
/// from it, under 128 at most two, and under 32 none.
pub const ORACLE_FIRST_BIN: usize = 5;

/// The temporal distance from a node to a goal, from the number of the playground's tasks
/// that take the node's scene to the goal's: `k` tasks put all the probability in class
/// `ORACLE_FIRST_BIN + k`. Four tasks or more share the last class with the goals that no
/// sequence of tasks reaches. The selector's fallback (no node eligible) then takes a node
/// that needs the fewest tasks, up to three.
///
/// The count ([`TaskOracle::tasks_between`]) is the shortest path between the two scenes'
/// symbolic states ([`nearest_symbolic_state`]) over the tasks' preconditions and effects,
/// plus one press for each light on in the goal but not at the node (the transient tasks),
/// one grasp where the goal holds the block lifted and the symbolic states are the same, and
/// the quarter turns between the two blocks' headings where both lie flat on the desk (as
/// the rotation detectors count them: a half turn is two). It judges tasks only:
/// two scenes that differ by no task (the arm elsewhere, the block nudged) are as close as
/// two equal ones, however far the arm must travel.
#[derive(Debug, Clone)]
pub struct TaskOracle {
    th: Thresholds,
    states: Vec<SymState>,
    /// `hops[a * n + b]`: tasks on a shortest path from symbolic state `a` to `b`
    /// ([`u8::MAX`]: none).
    hops: Vec<u8>,
    nodes: Vec<Scene>,
}

#[derive(Debug, Clone)]
struct Scene {
    obs: Observation,
    /// Index of the nearest symbolic state in [`TaskOracle::states`].
    sym: Option<usize>,
}

impl Default for TaskOracle {
    fn default() -> Self {
        Self::new()
    }
}

impl TaskOracle {
    /// An oracle with the detectors' default thresholds and no node.
    pub fn new() -> Self {
        let states = SymState::all();
        let n = states.len();
        let mut hops = vec![u8::MAX; n * n];
        for a in 0..n {
            hops[a * n + a] = 0;
            let mut queue = VecDeque::from([a]);
            while let Some(s) = queue.pop_front() {
                let d = hops[a * n + s];
                for t in Task::ALL {
                    let Ok(next) = t.apply(&states[s]) else {
                        continue;
                    };
                    // `SymState::all` lists every symbolic state, so `next` is found.
                    let Some(b) = states.iter().position(|x| *x == next) else {
                        debug_assert!(false, "{next} is not in SymState::all");
                        continue;
                    };
                    if hops[a * n + b] == u8::MAX {
                        hops[a * n + b] = d + 1;
                        queue.push_back(b);
                    }
                }
            }
        }
        Self {
            th: Thresholds::default(),
            states,
            hops,
            nodes: Vec::new(),
        }
    }

    fn scene(&self, obs: Observation) -> Scene {
        let sym = nearest_symbolic_state(&obs, &self.th)
            .and_then(|s| self.states.iter().position(|x| *x == s));
        Scene { obs, sym }
    }

    /// The tasks that take the scene `from` to the scene `to`, or `None` where no sequence
    /// of tasks does (a block off the desk, drawer and shelf; a state no task leads to).
    pub fn tasks_between(&self, from: &Observation, to: &Observation) -> Option<usize> {
        self.count(&self.scene(*from), &self.scene(*to))
    }

    fn count(&self, from: &Scene, to: &Scene) -> Option<usize> {
        let (a, b) = (from.sym?, to.sym?);
        let hops = self.hops[a * self.states.len() + b];
        if hops == u8::MAX {
            return None;
        }
        let (f, t) = (&from.obs, &to.obs);
        let presses = (0..3).filter(|&i| t.light_on(i) && !f.light_on(i)).count();
        // A grasp that leaves the symbolic state as it was (grasp flat / upright: the goal
        // holds the block lifted above where the node has it, as their detectors ask). A
        // goal that holds the block where a move put it (lifted out of the drawer) counts
        // that move only.
        let lifted = t.block_pos()[2] > f.block_pos()[2] + self.th.lift_height
            && self.th.held(t)
            && !self.th.held(f);
        let grasp = usize::from(hops == 0 && lifted);
        let flat = |s: &SymState| {
            matches!(
                s.block,
                Block::OnDesk {
                    pose: Pose::Flat,
                    ..
                }
            )
        };
        let turns = if flat(&self.states[a]) && flat(&self.states[b]) {
            let turn = planar_angle(f.block_x_axis(), t.block_x_axis()).abs();
            (turn / self.th.rotate_angle).round() as usize
        } else {
            0
        };
        Some(usize::from(hops) + presses + grasp + turns)
    }

    fn class(&self, from: &Scene, to: &Scene) -> usize {
        self.count(from, to)
            .map_or(NUM_BINS - 1, |k| (ORACLE_FIRST_BIN + k).min(NUM_BINS - 1))
    }

    /// A node's or goal's observation, checked as a planner state is.
    fn observation(v: &[f32]) -> Result<Observation, BoxError> {
        Ok(Observation(PgState::from_f32(v)?.obs))
    }

    fn one_hot(class: usize) -> [f32; NUM_BINS] {
        let mut p = [0.0; NUM_BINS];
        p[class] = 1.0;
        p
    }
}

impl TemporalDistance for TaskOracle {
    fn clear(&mut self) {
        self.nodes.clear();
    }

    fn insert(&mut self, observation: &[f32]) -> Result<(), BoxError> {
        let o = Self::observation(observation)?;
        self.nodes.push(self.scene(o));
        Ok(())
    }

    fn len(&self) -> usize {
        self.nodes.len()
    }

    fn predict(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<(), BoxError> {
        let g = self.scene(Self::observation(goal)?);
        for (o, n) in out.iter_mut().zip(&self.nodes) {
            *o = Self::one_hot(self.class(n, &g));
        }
        Ok(())
    }

    fn predict_ordered(
        &self,
        goal: &[f32],
        order: &[u32],
        visit: &mut dyn FnMut(usize, &[f32; NUM_BINS]) -> bool,
    ) -> Result<(), BoxError> {
        let g = self.scene(Self::observation(goal)?);
        for &i in order {
            let n = self
                .nodes
                .get(i as usize)
                .ok_or_else(|| format!("node {i} of {} inserted", self.nodes.len()))?;
            if !visit(i as usize, &Self::one_hot(self.class(n, &g))) {
                break;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use belt_core::{NodeId, PlanRng, Selector, TdcCutoff, TemporalBins};
    use belt_playground::layout::{OBS_DIM, idx};
    use belt_playground::play::symbolic_state;
    use rand::SeedableRng;

    /// A scene with the drawer at `drawer` (m), the red light on or off, and the block flat
    /// in the desk's middle third at heading `yaw`.
    fn scene(drawer: f64, red: bool, yaw: f64) -> [f32; OBS_DIM] {
        let mut o = [0f32; OBS_DIM];
        o[idx::EE_POS..idx::EE_POS + 3].copy_from_slice(&[0.0, -0.3, 0.2]);
        o[idx::GRIPPER_OPENING] = 0.08;
        o[idx::BLOCK_POS..idx::BLOCK_POS + 3].copy_from_slice(&[0.15, -0.1, 0.025]);
        let (s, c) = (yaw as f32).sin_cos();
        o[idx::BLOCK_ROT6..idx::BLOCK_ROT6 + 6].copy_from_slice(&[c, s, 0.0, -s, c, 0.0]);
        o[idx::DRAWER] = drawer as f32;
        if red {
            o[idx::LIGHTS] = 1.0;
        }
        o
    }

    fn obs(v: &[f32; OBS_DIM]) -> Observation {
        TaskOracle::observation(v).unwrap()
    }

    fn open() -> f64 {
        Thresholds::default().drawer_open + 0.05
    }

    #[test]
    fn the_count_is_the_tasks_between_the_scenes() {
        let o = TaskOracle::new();
        let closed = obs(&scene(0.0, false, 0.0));
        let open_red = obs(&scene(open(), true, 0.0));
        // Open the drawer, push red; nothing the other way but closing it (a light going out
        // is no task).
        assert_eq!(o.tasks_between(&closed, &open_red), Some(2));
        assert_eq!(o.tasks_between(&open_red, &closed), Some(1));
        assert_eq!(o.tasks_between(&closed, &closed), Some(0));
        // A drawer in between its thresholds counts as at the end whose threshold is nearer.
        let th = Thresholds::default();
        let ajar = obs(&scene(0.8 * th.drawer_open, false, 0.0));
        assert_eq!(symbolic_state(&ajar, &th), None);
        assert_eq!(o.tasks_between(&closed, &ajar), Some(1));
        let shut = obs(&scene(1.2 * th.drawer_closed, false, 0.0));
        assert_eq!(symbolic_state(&shut, &th), None);
        assert_eq!(o.tasks_between(&closed, &shut), Some(0));
        // A grasp: the goal holds the block lifted where the node has it resting.
        let mut held = closed;
        held.0[idx::BLOCK_POS + 2] += 2.0 * th.lift_height;
        let block = held.block_pos();
        held.0[idx::EE_POS..idx::EE_POS + 3].copy_from_slice(&block);
        assert_eq!(o.tasks_between(&closed, &held), Some(1));
        assert_eq!(o.tasks_between(&held, &closed), Some(0));
        // Quarter turns: one for 90 degrees, two for 180, none for a nudge.
        let turned = |yaw: f64| obs(&scene(0.0, false, yaw));
        assert_eq!(o.tasks_between(&closed, &turned(1.5)), Some(1));
        assert_eq!(o.tasks_between(&closed, &turned(-3.0)), Some(2));
        assert_eq!(o.tasks_between(&closed, &turned(0.3)), Some(0));
        // A block off the desk, drawer and shelf: no sequence of tasks.
        let mut fallen = closed;
        fallen.0[idx::BLOCK_POS + 2] = -0.5;
        fallen.0[idx::BLOCK_POS] = 2.0;
        assert_eq!(o.tasks_between(&closed, &fallen), None);
        // The symbolic graph: from the block in the shelf behind the closed door to the block
        // on the desk, door closed: open the door, pull the block out, close the door.
        let n = o.states.len();
        let desk = SymState::all()
            .into_iter()
            .position(|s| s == nearest_symbolic_state(&closed, &Thresholds::default()).unwrap())
            .unwrap();
        let shelf = o
            .states
            .iter()
            .position(|s| {
                s.block == Block::InShelf
                    && s.door == belt_playground::symbolic::Door::Left
                    && s.drawer == o.states[desk].drawer
            })
            .unwrap();
        assert_eq!(o.hops[shelf * n + desk], 3);
        // No task stands the block up, so only the upright scenes are out of reach, and only
        // from other scenes.
        for (a, sa) in o.states.iter().enumerate() {
            for (b, sb) in o.states.iter().enumerate() {
                let upright = |s: &SymState| {
                    matches!(
                        s.block,
                        Block::OnDesk {
                            pose: Pose::Upright,
                            ..
                        }
                    )
                };
                if !upright(sb) || a == b {
                    assert!(o.hops[a * n + b] < u8::MAX, "{sa} to {sb}");
                }
                if upright(sb) && !upright(sa) {
                    assert_eq!(o.hops[a * n + b], u8::MAX, "{sa} to {sb}");
                }
            }
        }
    }

    #[test]
    fn predictions_are_one_hot_at_the_counted_class_and_bad_lengths_are_errors() {
        let closed = scene(0.0, false, 0.0);
        let open_red = scene(open(), true, 0.0);
        let mut oracle = TaskOracle::new();
        oracle.insert(&closed).unwrap();
        oracle.insert(&scene(open(), false, 0.0)).unwrap();
        let mut out = [[0.0; NUM_BINS]; 2];
        oracle.predict(&open_red, &mut out).unwrap();
        assert_eq!(out[0], TaskOracle::one_hot(ORACLE_FIRST_BIN + 2));
        assert_eq!(out[1], TaskOracle::one_hot(ORACLE_FIRST_BIN + 1));
        assert!(TemporalBins::upper(ORACLE_FIRST_BIN + 1) <= 64.0);
        assert!(oracle.insert(&closed[..3]).is_err());
        assert!(oracle.predict(&closed[..3], &mut out).is_err());
    }

    /// Under the paper's cutoff the selector takes the cheapest node at most one task from the
    /// goal: the open-drawer node for "drawer open, red on", though the root is cheaper.
    #[test]
    fn the_cutoff_selector_expands_the_node_one_task_away() {
        let closed = scene(0.0, false, 0.0);
        let open_plain = scene(open(), false, 0.0);
        let open_red = scene(open(), true, 0.0);
        let mut sel = TdcCutoff::new(TaskOracle::new(), 64.0).unwrap();
        sel.insert(NodeId::ROOT, &closed, 0).unwrap();
        sel.insert(NodeId(1), &open_plain, 64).unwrap();
        let mut rng = PlanRng::seed_from_u64(0);
        assert_eq!(sel.select(Some(&open_red), &mut rng).unwrap(), NodeId(1));
        assert_eq!(
            sel.select(Some(&open_plain), &mut rng).unwrap(),
            NodeId::ROOT
        );
    }
}
