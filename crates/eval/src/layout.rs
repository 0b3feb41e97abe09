//! The playground's observation layout and action bounds, in `belt-learn`'s terms.

use std::path::Path;

use belt_learn::checkpoint::check_action_bounds;
use belt_learn::data::{LayoutInfo, PlayMeta};
use belt_learn::dynamics::ActionModel;
use belt_learn::policy::Policy;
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

/// Loads the policy in `dir` for this playground: same layout, same action bounds (a policy
/// trained at another control rate or action scale is refused, naming both).
pub fn load_policy(dir: &Path) -> belt_learn::Result<Policy> {
    let policy = Policy::load_for_layout(dir, &layout_info())?;
    let (low, high) = action_bounds();
    let c = policy.config();
    check_action_bounds(dir, (&c.action_low, &c.action_high), (&low, &high))?;
    Ok(policy)
}

/// Loads the action model in `dir` for this playground, with [`load_policy`]'s checks.
pub fn load_action_model(dir: &Path) -> belt_learn::Result<ActionModel> {
    let model = ActionModel::load_for_layout(dir, &layout_info())?;
    let (low, high) = action_bounds();
    let c = model.config();
    check_action_bounds(dir, (&c.action_low, &c.action_high), (&low, &high))?;
    Ok(model)
}
