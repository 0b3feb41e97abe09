//! Hindsight relabeling: windows of play, goal = the window's last state.
//!
//! A window never crosses an episode boundary. Its length is drawn uniformly from
//! `window_min..=window_max`, then its start uniformly over every position of the selected
//! episodes where a window of that length fits, so each step of the stream is equally likely
//! to start a window.
//!
//! [`GoalMix`] optionally gives a share of the goals other objects' states (not in Learning
//! from Play): see its documentation.

use std::ops::Range;

use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};

/// Splits episode indices `0..n` into (train, validation) by a seeded shuffle. At least one
/// episode goes to each side when `n ≥ 2` and `val_fraction > 0`. Both lists come back sorted.
pub fn split_episodes(n: usize, val_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut idx: Vec<usize> = (0..n).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ SPLIT_SALT);
    idx.shuffle(&mut rng);
    let mut n_val = (n as f64 * val_fraction.clamp(0.0, 1.0)).round() as usize;
    if val_fraction > 0.0 && n >= 2 {
        n_val = n_val.clamp(1, n - 1);
    }
    let mut val = idx[..n_val].to_vec();
    let mut train = idx[n_val..].to_vec();
    val.sort_unstable();
    train.sort_unstable();
    (train, val)
}

// A fixed salt so the split stream differs from the other streams drawn from the same seed.
const SPLIT_SALT: u64 = 0x5eed_5911_7000_0001;

/// One relabeled window: rows `start..start + len` of the play stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// First row.
    pub start: usize,
    /// Number of rows; the goal is row `start + len - 1`.
    pub len: usize,
    /// First row of the episode the window lies in (rows before it belong to another).
    pub episode_start: usize,
}

impl Window {
    /// Row of the goal state (the window's last state).
    pub fn goal_row(&self) -> usize {
        self.start + self.len - 1
    }
}

/// Samples windows from a set of episodes.
#[derive(Clone, Debug)]
pub struct WindowSampler {
    episodes: Vec<Range<usize>>,
    window_min: usize,
    window_max: usize,
}

impl WindowSampler {
    /// A sampler over the given episodes (row ranges). Fails if no window of
    /// `window_min` steps fits in any of them, or if the bounds are not `2 ≤ min ≤ max`.
    pub fn new(episodes: Vec<Range<usize>>, window_min: usize, window_max: usize) -> Result<Self> {
        if window_min < 2 || window_min > window_max {
            return Err(LearnError::Config(format!(
                "window lengths {window_min}..={window_max}: need 2 <= window_min <= window_max"
            )));
        }
        let longest = episodes.iter().map(|e| e.len()).max().unwrap_or(0);
        if longest < window_min {
            return Err(LearnError::NoWindows {
                window_min,
                window_max,
                episodes: episodes.len(),
                longest,
            });
        }
        // Lengths above the longest episode could never be placed; cap them.
        Ok(Self {
            episodes,
            window_min,
            window_max: window_max.min(longest),
        })
    }

    /// Shortest window length.
    pub fn window_min(&self) -> usize {
        self.window_min
    }

    /// Longest window length (capped at the longest episode).
    pub fn window_max(&self) -> usize {
        self.window_max
    }

    /// Draws a window length uniformly from `window_min..=window_max`.
    pub fn sample_len(&self, rng: &mut impl Rng) -> usize {
        rng.random_range(self.window_min..=self.window_max)
    }

    /// Draws a window of exactly `len` steps, uniform over all positions where it fits.
    /// `len` must be within `window_min..=window_max`.
    pub fn sample_with_len(&self, len: usize, rng: &mut impl Rng) -> Window {
        let total: usize = self.episodes.iter().map(|e| fits(e, len)).sum();
        debug_assert!(total > 0, "sampler was built so the longest episode fits");
        let mut k = rng.random_range(0..total.max(1));
        for e in &self.episodes {
            let c = fits(e, len);
            if k < c {
                return Window {
                    start: e.start + k,
                    len,
                    episode_start: e.start,
                };
            }
            k -= c;
        }
        // Unreachable by construction; fall back to the longest episode's start.
        let e = self
            .episodes
            .iter()
            .max_by_key(|e| e.len())
            .cloned()
            .unwrap_or(0..len);
        Window {
            start: e.start,
            len: len.min(e.len()),
            episode_start: e.start,
        }
    }

    /// Draws `n` windows that share one length (so they stack into one tensor).
    pub fn sample_batch(&self, n: usize, rng: &mut impl Rng) -> Vec<Window> {
        let len = self.sample_len(rng);
        let len = self.placeable_len(len);
        (0..n).map(|_| self.sample_with_len(len, rng)).collect()
    }

    fn placeable_len(&self, len: usize) -> usize {
        // window_max is capped at the longest episode, so every length in range fits.
        len.clamp(self.window_min, self.window_max)
    }

    /// Draws one row uniformly over every row of the sampler's episodes (including those too
    /// short to hold a window).
    pub fn sample_row(&self, rng: &mut impl Rng) -> usize {
        let total: usize = self.episodes.iter().map(|e| e.len()).sum();
        let mut k = rng.random_range(0..total.max(1));
        for e in &self.episodes {
            if k < e.len() {
                return e.start + k;
            }
            k -= e.len();
        }
        // Unreachable: the sampler was built so its longest episode holds a window.
        self.episodes.first().map_or(0, |e| e.start)
    }
}

/// The index of the state field `name` in `names`; a name the layout lacks is refused as
/// `{what} `name` is not in the data's state layout`, listing the fields.
pub(crate) fn field_index(names: &[String], name: &str, what: &str) -> Result<usize> {
    names.iter().position(|m| m == name).ok_or_else(|| {
        LearnError::Config(format!(
            "{what} `{name}` is not in the data's state layout (fields: {})",
            names.join(", ")
        ))
    })
}

/// Goals that also differ in objects the window left alone (a training option, not in
/// Learning from Play).
///
/// A relabeled goal is the window's last state, so apart from the object the window moved it
/// equals the window's start. A planner's goals do not: a goal drawn from other rollouts also
/// differs in objects that the policy should leave for later edges. With this option, a share
/// `probability` of the windows get a goal in which every object that did not change over the
/// window (no entry of it, in any row, further than `unchanged_below` from the window's first
/// row, in the data's units) takes its state from a row drawn uniformly from the same split's
/// episodes. The actions to learn stay the window's: act on the change the window made while
/// the goal differs elsewhere too. A window that changed no object (the arm only moved) is
/// left as it is unless `idle_windows` is set: mixed, it would teach the policy to follow the
/// goal's arm and pass over every object its goal moves. Entries that belong to no object
/// (e.g. the arm's) are never replaced. Validation batches are mixed the same way, so a
/// run's validation loss is comparable with runs of the same `goal_mix` only. The mixing
/// draws from a stream of its own: a run with the option samples the same windows, time
/// steps and noise as one without.
///
/// ```toml
/// [goal_mix]
/// probability = 0.5
/// objects = [["drawer_opening"], ["button_depth.red", "light.red"]]
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalMix {
    /// Share of the windows whose goal is mixed, in `[0, 1]`.
    pub probability: f64,
    /// An object is unchanged over a window when each of its entries changes by less than
    /// this (in the data's units, before normalisation).
    #[serde(default = "default_unchanged_below")]
    pub unchanged_below: f32,
    /// Also mix the windows that changed no object (`false` by default).
    #[serde(default)]
    pub idle_windows: bool,
    /// The objects, each a list of state field names that are replaced together (e.g. a
    /// button with its light, a block's position with its orientation).
    pub objects: Vec<Vec<String>>,
}

fn default_unchanged_below() -> f32 {
    0.01
}

impl GoalMix {
    /// The option with its field names resolved against the data's state fields `names`;
    /// an unknown name, an empty object, a field in two objects, or a probability or
    /// threshold out of range is refused, naming what is accepted.
    pub fn resolve(&self, names: &[String]) -> Result<GoalMixer> {
        let bad = |m: String| Err(LearnError::Config(format!("goal_mix: {m}")));
        if !(0.0..=1.0).contains(&self.probability) {
            return bad(format!(
                "probability must be a share of the windows in [0, 1], got {}",
                self.probability
            ));
        }
        if !(self.unchanged_below.is_finite() && self.unchanged_below > 0.0) {
            return bad(format!(
                "unchanged_below must be a positive change in the data's units, got {}",
                self.unchanged_below
            ));
        }
        if self.objects.is_empty() {
            return bad("objects is empty: list each object's state fields, e.g. \
                 [[\"drawer_opening\"], [\"button_depth.red\", \"light.red\"]]"
                .into());
        }
        let mut owner: Vec<Option<usize>> = vec![None; names.len()];
        let mut objects = Vec::with_capacity(self.objects.len());
        for (o, fields) in self.objects.iter().enumerate() {
            if fields.is_empty() {
                return bad(format!("object {o} names no state field"));
            }
            let mut idx = Vec::with_capacity(fields.len());
            for f in fields {
                let i = field_index(names, f, "goal_mix: field")?;
                if let Some(prev) = owner[i] {
                    let wher = if prev == o {
                        format!("twice in object {o}")
                    } else {
                        format!("in object {prev} and object {o}")
                    };
                    return bad(format!(
                        "field `{f}` is {wher}; each field belongs to at most one object"
                    ));
                }
                owner[i] = Some(o);
                idx.push(i);
            }
            objects.push(idx);
        }
        Ok(GoalMixer {
            probability: self.probability,
            unchanged_below: self.unchanged_below,
            idle_windows: self.idle_windows,
            objects,
        })
    }
}

/// A [`GoalMix`] resolved to state indices.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalMixer {
    probability: f64,
    unchanged_below: f32,
    idle_windows: bool,
    objects: Vec<Vec<usize>>,
}

impl GoalMixer {
    /// Gives `goal` the state in `donor` of every object that stays unchanged over `window`
    /// (its states one after the other, first row to goal row): each of its entries within
    /// `unchanged_below` of the first row's value in every row, so an object moved and put
    /// back within the window keeps its goal. A window in which every object is unchanged is
    /// left as it is unless the option's `idle_windows` is set. Whether a window is mixed at
    /// all is [`GoalMixer::draw`]'s.
    pub fn mix(&self, window: &[f32], donor: &[f32], goal: &mut [f32]) {
        let s = goal.len();
        let Some(first) = window.get(..s) else {
            return;
        };
        let unchanged = |obj: &[usize]| {
            window.chunks_exact(s).all(|row| {
                obj.iter()
                    .all(|&i| (row[i] - first[i]).abs() < self.unchanged_below)
            })
        };
        if !self.idle_windows && self.objects.iter().all(|obj| unchanged(obj)) {
            return;
        }
        for obj in self.objects.iter().filter(|obj| unchanged(obj)) {
            for &i in obj {
                goal[i] = donor[i];
            }
        }
    }

    /// Whether this window's goal is mixed: one draw from `rng`, none at probability 0.
    pub fn draw(&self, rng: &mut impl Rng) -> bool {
        self.probability > 0.0 && rng.random::<f64>() < self.probability
    }
}

fn fits(e: &Range<usize>, len: usize) -> usize {
    (e.len() + 1).saturating_sub(len)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_deterministic_and_disjoint() {
        let (a, b) = split_episodes(10, 0.2, 7);
        let (c, d) = split_episodes(10, 0.2, 7);
        assert_eq!((a.clone(), b.clone()), (c, d));
        assert_eq!(b.len(), 2);
        assert_eq!(a.len() + b.len(), 10);
        assert!(a.iter().all(|x| !b.contains(x)));
        let (_, v) = split_episodes(3, 0.01, 1);
        assert_eq!(v.len(), 1);
    }

    #[test]
    fn windows_stay_inside_episodes_and_cover_uniformly() {
        let eps = vec![0..10, 10..13, 13..40];
        let s = WindowSampler::new(eps.clone(), 4, 6).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut starts = vec![0usize; 40];
        for _ in 0..20_000 {
            let w = s.sample_with_len(4, &mut rng);
            let e = eps.iter().find(|e| e.contains(&w.start)).unwrap();
            assert!(w.start + w.len <= e.end);
            starts[w.start] += 1;
        }
        // episode 1 (3 rows) can hold no window of 4
        assert_eq!(starts[10..13].iter().sum::<usize>(), 0);
        // valid starts: 0..=6 and 13..=36: 7 + 24 = 31 positions, ~645 each
        for (i, &c) in starts.iter().enumerate() {
            if (0..=6).contains(&i) || (13..=36).contains(&i) {
                assert!((500..800).contains(&c), "start {i}: {c}");
            } else {
                assert_eq!(c, 0, "start {i}");
            }
        }
    }

    #[test]
    fn too_short_episodes_are_an_error() {
        let err = WindowSampler::new(std::iter::once(0..5).collect(), 8, 10).unwrap_err();
        assert!(matches!(err, LearnError::NoWindows { longest: 5, .. }));
    }
}
