//! The play -> train -> goal-reaching pipeline on real playground data, at tiny sizes.

use belt_eval::goal_reaching::{GoalReachingConfig, policy_check};
use belt_eval::layout::layout_info;
use belt_eval::play::record_play;
use belt_learn::{Arch, LayoutInfo, PlayData, Policy, TrainConfig, train_policy};
use belt_playground::play::PlayConfig;

#[test]
fn play_train_and_check_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let (data_dir, out_dir) = (dir.path().join("play"), dir.path().join("train"));
    let mut calls = 0;
    let belt_eval::play::PlayRecording { sidecar, stats, .. } = record_play(
        2.0,
        PlayConfig {
            seed: 5,
            ..PlayConfig::default()
        },
        &data_dir,
        |_, _| {
            calls += 1;
            std::ops::ControlFlow::Continue(())
        },
    )
    .unwrap();
    assert_eq!(sidecar.rows, 3600);
    assert_eq!(stats.steps, 3600);
    assert!(calls > 0);
    let data = PlayData::load(&data_dir).unwrap();
    assert_eq!(data.state_dim(), 23);
    assert_eq!(data.action_dim(), 5);
    assert_eq!(data.sidecar.meta.layout, layout_info());
    // The sidecar records the generator's settings, not only its seed.
    let generator: PlayConfig = serde_json::from_value(
        data.sidecar
            .meta
            .generator
            .clone()
            .expect("generator settings"),
    )
    .unwrap();
    assert_eq!(generator.seed, 5);
    assert_eq!(
        generator.reach_probability,
        PlayConfig::default().reach_probability
    );

    let cfg = TrainConfig {
        arch: Arch::Gcbc,
        hidden: 32,
        mixtures: 2,
        window_min: 8,
        window_max: 16,
        batch: 8,
        steps_per_window: 2,
        steps: 10,
        val_fraction: 0.2,
        val_batches: 1,
        eval_every: 5,
        checkpoint_every: 5,
        ..TrainConfig::default()
    };
    let report = train_policy(&cfg, &data_dir, &out_dir, |_| {
        std::ops::ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(report.steps, 10);
    let policy = Policy::load_for_layout(&report.policy_dir, &layout_info()).unwrap();

    // A policy trained on another layout is refused.
    let other = LayoutInfo {
        hash: "0000000000000000".into(),
        ..layout_info()
    };
    assert!(Policy::load_for_layout(&report.policy_dir, &other).is_err());

    let check = GoalReachingConfig {
        trials: 1,
        seed: 3,
        ..GoalReachingConfig::default()
    };
    let r = policy_check(&policy, &check).unwrap();
    assert_eq!(r.arch, "gcbc");
    assert_eq!(r.tasks.len(), 18);
    assert!(
        r.tasks
            .values()
            .all(|t| t.trials == 1 && (0.0..=1.0).contains(&t.success))
    );
    assert!((0.0..=1.0).contains(&r.mean));
    // Deterministic per seed, whatever the thread count.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    assert_eq!(one.install(|| policy_check(&policy, &check).unwrap()), r);
}
