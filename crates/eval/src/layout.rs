//! The playground's observation layout and action bounds, in `belt-learn`'s terms.

use belt_learn::data::{LayoutInfo, PlayMeta};
use belt_playground::LAYOUT;
use belt_playground::env::{MAX_STEP_TRANSLATION, MAX_STEP_YAW};
use belt_playground::scene::{CONTROL_HZ, SCENE_VERSION};

/// The layout descriptor (version, hash, names) that every dataset and checkpoint carries.
pub fn layout_info() -> LayoutInfo {
    let d = LAYOUT.descriptor();
    LayoutInfo {
        version: d.version,
        hash: d.hash,
        names: d.fields.into_iter().map(|f| f.name).collect(),
    }
}

/// Names of the action entries, in order (the bounds of [`action_bounds`]).
pub const ACTION_NAMES: [&str; 5] = ["dx", "dy", "dz", "dyaw", "gripper"];

/// Action bounds: relative end-effector motion (m), relative yaw (rad), gripper command.
pub fn action_bounds() -> (Vec<f32>, Vec<f32>) {
    let (t, y) = (MAX_STEP_TRANSLATION as f32, MAX_STEP_YAW as f32);
    (vec![-t, -t, -t, -y, -1.0], vec![t, t, t, y, 1.0])
}

/// The environment version string stored with data and checkpoints.
pub fn env_version() -> String {
    format!(
        "belt-playground {} scene v{SCENE_VERSION}",
        env!("CARGO_PKG_VERSION")
    )
}

/// What a play recording declares before writing.
pub fn play_meta(seed: u64) -> PlayMeta {
    let (action_low, action_high) = action_bounds();
    PlayMeta {
        layout: layout_info(),
        action_low,
        action_high,
        env_version: env_version(),
        seed,
        control_hz: CONTROL_HZ,
        generator: None,
    }
}
