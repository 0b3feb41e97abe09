//! D_π collection from a real policy checkpoint and play data (opt-in, for measured numbers):
//!
//! ```text
//! BELT_POLICY_DIR=out/train-lmp/policy BELT_PLAY_DIR=out/play60 BELT_ROLLOUTS=2000 \
//! BELT_ROLLOUT_OUT=out/rollouts cargo test --release -p belt-eval --test rollouts_play \
//!   -- --ignored --nocapture
//! ```

use std::path::PathBuf;
use std::time::Instant;

use belt_eval::rollouts::collect_rollouts;
use belt_learn::Policy;

#[test]
#[ignore = "needs BELT_POLICY_DIR, BELT_PLAY_DIR and minutes of CPU"]
fn rollouts_from_real_policy() {
    let (Ok(policy), Ok(play)) = (
        std::env::var("BELT_POLICY_DIR"),
        std::env::var("BELT_PLAY_DIR"),
    ) else {
        eprintln!("BELT_POLICY_DIR / BELT_PLAY_DIR not set; skipping");
        return;
    };
    let count = std::env::var("BELT_ROLLOUTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000);
    let tmp = tempfile::tempdir().unwrap();
    let out = std::env::var("BELT_ROLLOUT_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|_| tmp.path().join("rollouts"));
    let policy = Policy::load(&policy).unwrap();
    let t = Instant::now();
    let report = collect_rollouts(
        &policy,
        PathBuf::from(play).as_path(),
        count,
        0,
        &out,
        |d, n| {
            eprintln!("{d}/{n} rollouts");
            std::ops::ControlFlow::Continue(())
        },
    )
    .unwrap();
    let s = t.elapsed().as_secs_f64();
    println!(
        "{} rollouts, {} rows in {s:.1} s ({:.0} steps/s); fresh starts {}, unstable redraws {}",
        report.rollouts,
        report.rows,
        report.rows as f64 / s,
        report.fresh_starts,
        report.unstable_redraws
    );
}
