//! What the benches share: the committed models and BELT's goal samples (real D_π states).

use std::path::Path;

/// The committed models folder.
pub fn models() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models"))
}

/// BELT's goal samples: real D_π states.
pub fn goal_states() -> Vec<Vec<f32>> {
    let path = models().join("goals.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    serde_json::from_value(v["goals"].clone()).unwrap()
}
