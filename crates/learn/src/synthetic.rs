//! A toy goal-reaching system for tests, examples and benchmarks.
//!
//! The state is a point `p ∈ [-1, 1]^3` plus one constant entry; play moves the point toward
//! a random target (changed every `segment` steps) with a bounded, slightly noisy action, so
//! a relabeled goal is reachable and the right action points from the state to the goal.

use std::path::Path;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::data::{LayoutInfo, PlayMeta, PlaySidecar, PlayWriter};
use crate::error::Result;

/// Largest per-axis step of the toy system.
pub const MAX_STEP: f32 = 0.1;

/// The toy system's layout.
pub fn layout() -> LayoutInfo {
    LayoutInfo {
        version: 1,
        hash: "00000000c0ffee01".into(),
        names: vec!["px".into(), "py".into(), "pz".into(), "const".into()],
    }
}

/// The toy system's recording metadata.
pub fn meta(seed: u64) -> PlayMeta {
    PlayMeta {
        layout: layout(),
        action_low: vec![-MAX_STEP; 3],
        action_high: vec![MAX_STEP; 3],
        env_version: "toy-reach 1".into(),
        seed,
        control_hz: 30.0,
        generator: None,
    }
}

/// Writes `episodes` episodes of `steps` steps of toy play into `dir`.
pub fn write_reaching_play(
    dir: &Path,
    episodes: usize,
    steps: usize,
    segment: usize,
    seed: u64,
) -> Result<PlaySidecar> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut w = PlayWriter::create(dir, meta(seed))?;
    for _ in 0..episodes {
        w.begin_episode();
        let mut p: [f32; 3] = std::array::from_fn(|_| rng.random_range(-0.8..0.8));
        let mut target = p;
        for t in 0..steps {
            if t % segment.max(1) == 0 {
                target = std::array::from_fn(|_| rng.random_range(-0.9..0.9));
            }
            let a: [f32; 3] = std::array::from_fn(|i| {
                let noise = rng.random_range(-0.002..0.002);
                (0.15 * (target[i] - p[i]) + noise).clamp(-MAX_STEP, MAX_STEP)
            });
            w.push_step(&[p[0], p[1], p[2], 1.0], &a)?;
            for i in 0..3 {
                p[i] = (p[i] + a[i]).clamp(-1.0, 1.0);
            }
        }
    }
    w.finish()
}
