//! Measures training throughput at the default network sizes on random 23-D/5-D play.
//!
//! `cargo run --release -p belt-learn --example train_speed [steps]`

use std::ops::ControlFlow;

use belt_learn::{Arch, LayoutInfo, PlayMeta, PlayWriter, TrainConfig, train_policy};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let tmp = tempfile::tempdir()?;
    let data = tmp.path().join("data");
    let (s, a) = (23, 5);
    let meta = PlayMeta {
        layout: LayoutInfo {
            version: 1,
            hash: "speed".into(),
            names: (0..s).map(|i| format!("s{i}")).collect(),
        },
        action_low: vec![-1.0; a],
        action_high: vec![1.0; a],
        env_version: "speed".into(),
        seed: 0,
        control_hz: 30.0,
        generator: None,
    };
    let mut w = PlayWriter::create(&data, meta)?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for _ in 0..20 {
        w.begin_episode();
        for _ in 0..500 {
            let st: Vec<f32> = (0..s).map(|_| rng.random_range(-1.0..1.0)).collect();
            let ac: Vec<f32> = (0..a).map(|_| rng.random_range(-1.0..1.0)).collect();
            w.push_step(&st, &ac)?;
        }
    }
    w.finish()?;
    for arch in [Arch::Gcbc, Arch::Lmp] {
        let cfg = TrainConfig {
            arch,
            steps,
            eval_every: steps,
            checkpoint_every: steps,
            ..TrainConfig::default()
        };
        let rep = train_policy(&cfg, &data, tmp.path().join(format!("{arch:?}")), |_| {
            ControlFlow::Continue(())
        })?;
        println!(
            "{arch:?}: {steps} steps in {:.2} s = {:.1} steps/s, {:.0} decoder samples/s (batch {} windows x {} samples; includes data load, {} val batches, checkpoint)",
            rep.wall_s,
            steps as f64 / rep.wall_s,
            rep.samples_per_s,
            cfg.batch,
            cfg.steps_per_window,
            cfg.val_batches
        );
    }
    Ok(())
}
