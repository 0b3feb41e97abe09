//! D_π collection on real playground play data at tiny sizes: deterministic across thread
//! counts, readable as play data and as rollouts, and usable for TDC training.

use std::ops::ControlFlow;

use belt_eval::EvalError;
use belt_eval::play::record_play;
use belt_eval::rollouts::{
    RolloutConfig, RolloutReport, collect_rollouts, collect_rollouts_with, pose_from_observation,
};
use belt_learn::{
    Arch, PlayData, Policy, RolloutData, TdcConfig, TrainConfig, train_policy, train_tdc,
};
use belt_playground::play::PlayConfig;

#[test]
fn rollouts_are_deterministic_and_readable() {
    let dir = tempfile::tempdir().unwrap();
    let play_dir = dir.path().join("play");
    record_play(
        0.5,
        PlayConfig {
            seed: 3,
            episode_minutes: 0.25,
            ..PlayConfig::default()
        },
        &play_dir,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    let cfg = TrainConfig {
        arch: Arch::Lmp,
        hidden: 16,
        latent_dim: 4,
        mixtures: 2,
        enc_channels: 8,
        window_min: 8,
        window_max: 16,
        batch: 4,
        steps_per_window: 2,
        steps: 2,
        val_fraction: 0.0,
        ..TrainConfig::default()
    };
    let rep = train_policy(&cfg, &play_dir, dir.path().join("policy"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let policy = Policy::load(&rep.policy_dir).unwrap();
    let play = PlayData::load(&play_dir).unwrap();

    // Every play observation gives a start pose; it is valid unless the block has left the
    // scene's block range (swept off the desk onto the floor), which `one_rollout` redraws.
    let (mut valid, mut total) = (0, 0);
    for r in (0..play.rows()).step_by(37) {
        let pose = pose_from_observation(play.state(r)).unwrap();
        total += 1;
        match pose.validate() {
            Ok(()) => valid += 1,
            Err(belt_playground::PlaygroundError::StartOutOfRange { field, .. }) => {
                assert!(
                    field.starts_with("block_pos"),
                    "row {r}: {field} out of range"
                )
            }
            Err(e) => panic!("row {r}: {e}"),
        }
    }
    assert!(valid * 10 >= total * 7, "{valid} of {total} valid");

    let run = |threads: usize, out: &str, any_goal_fraction: f64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let out = dir.path().join(out);
        let report = pool
            .install(|| {
                collect_rollouts_with(
                    &policy,
                    &play_dir,
                    5,
                    &RolloutConfig {
                        seed: 9,
                        batch: 3,
                        any_goal_fraction,
                        ..RolloutConfig::default()
                    },
                    &out,
                    |_, _| ControlFlow::Continue(()),
                )
            })
            .unwrap();
        (report, out)
    };
    let (r1, a) = run(1, "a", 0.0);
    let (r2, b) = run(2, "b", 0.0);
    assert_eq!(r1, r2);
    assert_eq!(r1.rollouts, 5);
    for f in ["play.parquet", "rollouts.parquet"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs between 1 and 2 threads"
        );
    }
    assert!(
        !a.join("partial").exists(),
        "the finished batches go once the folder is complete"
    );

    // Stopped after its first batch, then run again: the stored batch is read back, the rest
    // simulated, and the folder is the uninterrupted run's to the byte.
    let stopped = dir.path().join("stopped");
    let cfg = RolloutConfig {
        seed: 9,
        batch: 3,
        ..RolloutConfig::default()
    };
    let e = collect_rollouts_with(&policy, &play_dir, 5, &cfg, &stopped, |_, _| {
        ControlFlow::Break(())
    })
    .unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::Interrupted {
                done: 3,
                count: 5,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("resume"), "{e}");
    // Another seed into the same folder is refused, naming what differs.
    let other = RolloutConfig {
        seed: 10,
        ..cfg.clone()
    };
    let e = collect_rollouts_with(&policy, &play_dir, 5, &other, &stopped, |_, _| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(
        e.to_string().contains("settings.seed: 9 there, 10 now"),
        "{e}"
    );
    let mut first = None;
    let resumed = collect_rollouts_with(&policy, &play_dir, 5, &cfg, &stopped, |done, _| {
        first.get_or_insert(done);
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(resumed.resumed, 3);
    assert_eq!(first, Some(3), "progress starts from the stored batch");
    assert_eq!(
        RolloutReport {
            resumed: 0,
            ..resumed
        },
        r1,
        "the same counts as the uninterrupted run"
    );
    for f in [
        "play.parquet",
        "rollouts.parquet",
        "play.json",
        "rollouts.json",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(stopped.join(f)).unwrap(),
            "{f} differs after resuming"
        );
    }
    assert!(!stopped.join("partial").exists());

    let data = RolloutData::load(&a).unwrap();
    assert_eq!(data.infos.len(), 5);
    assert_eq!(data.play.rows() as u64, r1.rows);
    for (info, ep) in data.infos.iter().zip(&data.play.episodes) {
        assert!([32, 64, 96].contains(&info.horizon));
        assert_eq!(ep.len(), info.horizon as usize + 1);
        assert_eq!(info.z.len(), 4);
        let dt = (info.goal_row - info.play_row) as usize;
        assert!((1..=96).contains(&dt), "{info:?}");
        assert_eq!(info.goal.as_slice(), play.state(info.goal_row as usize));
    }
    assert_eq!(data.sidecar.any_goal_fraction, Some(0.0));
    assert_eq!(data.sidecar.horizons, Some(vec![32, 64, 96]));
    assert_eq!(data.sidecar.goal_ahead, Some([32, 96]));

    // Other edge durations and goal offsets: used and recorded.
    let long = dir.path().join("long");
    collect_rollouts_with(
        &policy,
        &play_dir,
        4,
        &RolloutConfig {
            seed: 9,
            horizons: vec![40, 120],
            dt_min: 100,
            dt_max: 150,
            ..RolloutConfig::default()
        },
        &long,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    let data = RolloutData::load(&long).unwrap();
    assert_eq!(data.sidecar.horizons, Some(vec![40, 120]));
    assert_eq!(data.sidecar.goal_ahead, Some([100, 150]));
    for info in &data.infos {
        assert!([40, 120].contains(&info.horizon), "{info:?}");
        let dt = (info.goal_row - info.play_row) as usize;
        assert!((100..=150).contains(&dt), "{info:?}");
    }

    // Goals from anywhere in the stream (as BELT samples them): recorded, and not only ahead.
    let (_, anywhere) = run(2, "anywhere", 1.0);
    let data = RolloutData::load(&anywhere).unwrap();
    assert_eq!(data.sidecar.any_goal_fraction, Some(1.0));
    let ahead = |info: &belt_learn::RolloutInfo| {
        (info.play_row + 1..=info.play_row + 96).contains(&info.goal_row)
    };
    assert!(data.infos.iter().any(|i| !ahead(i)), "{:?}", data.infos);
    for info in &data.infos {
        assert_eq!(info.goal.as_slice(), play.state(info.goal_row as usize));
    }
    let e = collect_rollouts_with(
        &policy,
        &play_dir,
        1,
        &RolloutConfig {
            any_goal_fraction: 1.5,
            ..RolloutConfig::default()
        },
        &dir.path().join("bad"),
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("any_goal_fraction"), "{e}");

    // Starts from fresh resets: every rollout, recorded as such; the default settings do not
    // name the option, so records made before it read the same.
    let resets = dir.path().join("resets");
    let report = collect_rollouts_with(
        &policy,
        &play_dir,
        3,
        &RolloutConfig {
            reset_start_fraction: 1.0,
            ..RolloutConfig::default()
        },
        &resets,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    assert_eq!(report.fresh_starts, 3);
    let data = RolloutData::load(&resets).unwrap();
    assert!(
        data.sidecar
            .start_mode
            .starts_with("a fraction 1 from a fresh symbolic reset"),
        "{}",
        data.sidecar.start_mode
    );
    assert_eq!(data.sidecar.reset_start_fraction, Some(1.0));
    let default_sidecar = std::fs::read_to_string(dir.path().join("long/rollouts.json")).unwrap();
    assert!(
        !default_sidecar.contains("reset_start"),
        "{default_sidecar}"
    );
    let settings = serde_json::to_string(&RolloutConfig::default()).unwrap();
    assert!(!settings.contains("reset_start_fraction"), "{settings}");
    let e = collect_rollouts_with(
        &policy,
        &play_dir,
        1,
        &RolloutConfig {
            reset_start_fraction: -0.5,
            ..RolloutConfig::default()
        },
        &dir.path().join("bad-resets"),
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("reset_start_fraction"), "{e}");

    // The default entry point and the TDC accept the rollout folder as play data.
    let c = dir.path().join("c");
    collect_rollouts(&policy, &play_dir, 2, 1, &c, |_, _| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let tdc_cfg = TdcConfig {
        hidden: 16,
        layers: 1,
        embed: 8,
        pair_hidden: 8,
        batch: 16,
        steps: 2,
        val_fraction: 0.0,
        ..TdcConfig::default()
    };
    train_tdc(
        &tdc_cfg,
        &[a.as_path(), play_dir.as_path()],
        &dir.path().join("tdc"),
        |_| ControlFlow::Continue(()),
    )
    .unwrap();

    let e = collect_rollouts(&policy, &play_dir, 0, 1, &c, |_, _| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(e.to_string().contains("count"), "{e}");
}
