//! Corrective play on the real playground at tiny sizes: deterministic across thread counts,
//! readable as play data, pooled with the play stream for policy training.

use std::ops::ControlFlow;

use belt_eval::EvalError;
use belt_eval::corrective::{CorrectionConfig, CorrectionReport, record_corrections};
use belt_eval::play::record_play;
use belt_learn::{Arch, PlayData, Policy, TrainConfig, train_on_data, train_policy};
use belt_playground::play::PlayConfig;

fn tiny(chunk: usize) -> TrainConfig {
    TrainConfig {
        arch: Arch::Gcbc,
        hidden: 16,
        mixtures: 2,
        chunk,
        window_min: 8,
        window_max: 16,
        batch: 4,
        steps_per_window: 2,
        steps: 2,
        val_fraction: 0.0,
        ..TrainConfig::default()
    }
}

#[test]
fn corrections_are_deterministic_play_data_and_pool_with_play() {
    let dir = tempfile::tempdir().unwrap();
    let play_dir = dir.path().join("play");
    record_play(
        0.5,
        PlayConfig {
            seed: 4,
            episode_minutes: 0.25,
            ..PlayConfig::default()
        },
        &play_dir,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    let rep = train_policy(&tiny(2), &play_dir, dir.path().join("policy"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let policy = Policy::load(&rep.policy_dir).unwrap();
    let cfg = CorrectionConfig {
        seed: 7,
        max_policy_steps: 24,
        batch: 4,
        ..CorrectionConfig::default()
    };
    let run = |threads: usize, name: &str| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let out = dir.path().join(name);
        let (_, report) = pool
            .install(|| {
                record_corrections(&policy, 6, &cfg, &out, |_, _| ControlFlow::Continue(()))
            })
            .unwrap();
        (report, out)
    };
    let (report, one) = run(1, "c1");
    let (report2, two) = run(2, "c2");
    assert_eq!(report, report2);
    assert_eq!(
        std::fs::read(one.join("play.parquet")).unwrap(),
        std::fs::read(two.join("play.parquet")).unwrap(),
        "same seed, other thread count: same bytes"
    );
    assert_eq!(report.episodes, 6);
    assert!(!one.join("partial").exists());

    // Stopped after its first batch (4 episodes), then run again: the same bytes and counts.
    let stopped = dir.path().join("stopped");
    let e =
        record_corrections(&policy, 6, &cfg, &stopped, |_, _| ControlFlow::Break(())).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::Interrupted {
                done: 4,
                count: 6,
                ..
            }
        ),
        "{e:?}"
    );
    let (_, resumed) =
        record_corrections(&policy, 6, &cfg, &stopped, |_, _| ControlFlow::Continue(())).unwrap();
    assert_eq!(resumed.resumed, 4);
    assert_eq!(
        CorrectionReport {
            resumed: 0,
            ..resumed
        },
        report
    );
    for f in ["play.parquet", "play.json"] {
        assert_eq!(
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(stopped.join(f)).unwrap(),
            "{f} differs after resuming"
        );
    }
    assert!(!stopped.join("partial").exists());
    let per_task: u64 = report.per_task.values().map(|c| c.episodes).sum();
    assert_eq!(per_task, 6);
    assert!(
        report.policy_steps > 0,
        "the policy ran before the takeovers"
    );

    let data = PlayData::load(&one).unwrap();
    assert_eq!(data.episodes.len(), 6);
    assert_eq!(data.rows() as u64, report.rows);
    for e in &data.episodes {
        // The skill's steps, then the pause and the final row: still, gripper held.
        assert!(e.len() > cfg.pause_steps + 1, "episode of {} rows", e.len());
        for r in e.end - cfg.pause_steps - 1..e.end {
            assert_eq!(&data.action(r)[..4], &[0.0; 4], "row {r} holds still");
        }
        assert!(
            (e.start..e.end - cfg.pause_steps - 1).any(|r| data.action(r)[..3] != [0.0; 3]),
            "the skill moves"
        );
    }
    let meta = data.sidecar.meta.generator.as_ref().unwrap();
    assert_eq!(meta["kind"], "corrective play");

    // Pooled with the play stream: episodes of both, in folder order, one data hash each.
    let play = PlayData::load(&play_dir).unwrap();
    let pooled = PlayData::load_many(&[play_dir.as_path(), one.as_path()]).unwrap();
    assert_eq!(pooled.episodes.len(), play.episodes.len() + 6);
    assert_eq!(pooled.rows(), play.rows() + data.rows());
    assert_eq!(
        pooled.state(play.rows()),
        data.state(0),
        "corrections follow the play rows"
    );
    assert!(pooled.sidecar.data_hash.contains('+'));
    train_on_data(&tiny(1), &pooled, &dir.path().join("pooled"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();

    // Bad input: no episodes, no folders.
    assert!(
        record_corrections(&policy, 0, &cfg, &dir.path().join("none"), |_, _| {
            ControlFlow::Continue(())
        })
        .is_err()
    );
    assert!(PlayData::load_many(&[]).is_err());
}
