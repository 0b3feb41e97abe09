//! TDC training on toy play data: it learns, resumes exactly, and refuses foreign checkpoints.

use std::ops::ControlFlow;
use std::path::Path;

mod common;

use belt_core::{NUM_BINS, TemporalDistance};
use belt_learn::{LearnError, Tdc, TdcConfig, synthetic, tdc_check, train_tdc};

fn cfg(steps: usize) -> TdcConfig {
    TdcConfig {
        hidden: 32,
        layers: 1,
        embed: 16,
        pair_hidden: 32,
        batch: 64,
        steps,
        lr: 3e-3,
        val_fraction: 0.2,
        val_batches: 2,
        eval_every: 50,
        checkpoint_every: 50,
        ..TdcConfig::default()
    }
}

#[test]
fn learns_better_than_chance_on_toy_play() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("play");
    synthetic::write_reaching_play(&d, 10, 300, 40, 5).unwrap();
    let rep = train_tdc(&cfg(300), &[d.as_path()], &tmp.path().join("o"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(rep.steps, 300);
    let csv = std::fs::read_to_string(tmp.path().join("o/losses.csv")).unwrap();
    assert!(csv.starts_with("step,train_loss,train_acc,val_loss,val_acc"));
    assert_eq!(csv.lines().count(), 1 + 6);
    let check = tdc_check(&rep.tdc_dir, &[d.as_path()], 2_000, 1).unwrap();
    assert!(check.held_out);
    let e = train_tdc(
        &cfg(1),
        &[d.as_path(), d.as_path()],
        &tmp.path().join("twice"),
        |_| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("hold the same data"), "{e}");
    let e = tdc_check(&rep.tdc_dir, &[d.as_path(), d.as_path()], 2_000, 1).unwrap_err();
    assert!(e.to_string().contains("hold the same data"), "{e}");
    assert_eq!(check.unseen_folders, 0);
    // A folder it was not trained on is known by its hash, whatever its place in the list:
    // every episode of it is used, and the training folder still gives its held-out ones.
    let other = tmp.path().join("other");
    synthetic::write_reaching_play(&other, 10, 300, 40, 6).unwrap();
    let mixed = tdc_check(&rep.tdc_dir, &[other.as_path(), d.as_path()], 2_000, 1).unwrap();
    assert_eq!((mixed.unseen_folders, mixed.held_out), (1, true));
    let unseen = tdc_check(&rep.tdc_dir, &[other.as_path()], 2_000, 1).unwrap();
    assert_eq!((unseen.unseen_folders, unseen.held_out), (1, true));
    assert_eq!(check.confusion.len(), NUM_BINS);
    assert_eq!(
        check.confusion.iter().flatten().sum::<u64>(),
        2_000,
        "{check:?}"
    );
    // Chance is 1/10 (within one bin: 0.28). The toy state is a position only, so short gaps
    // near a reached target are ambiguous; the bar is "clearly learns", not the paper's 82%.
    assert!(check.accuracy > 0.15, "{check:?}");
    assert!(check.within_one > 0.4, "{check:?}");
    let mut tdc = Tdc::load(&rep.tdc_dir).unwrap();
    tdc.insert(&[0.0, 0.0, 0.0, 1.0]).unwrap();
    let mut out = [[0f32; NUM_BINS]; 1];
    tdc.predict(&[0.0, 0.0, 0.0, 1.0], &mut out).unwrap();
    let far = tdc
        .probs(&[0.0, 0.0, 0.0, 1.0], &[0.9, -0.9, 0.9, 1.0])
        .unwrap();
    // Same state: mass on the short bins; a far state: on the long ones.
    let short = |p: &[f32; NUM_BINS]| p[..4].iter().sum::<f32>();
    assert!(short(&out[0]) > short(&far), "{out:?} vs {far:?}");
}

fn weights(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("tdc.safetensors")).unwrap()
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("play");
    synthetic::write_reaching_play(&d, 4, 120, 20, 6).unwrap();
    let c = TdcConfig {
        checkpoint_every: 3,
        // Evaluations at 2, 4, 6: the run stopped at 3 resumes between two of them.
        eval_every: 2,
        ..cfg(6)
    };
    let full = train_tdc(&c, &[d.as_path()], &tmp.path().join("a"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let part = train_tdc(&c, &[d.as_path()], &tmp.path().join("b"), |p| {
        if p.step == 3 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert!(part.interrupted);
    let rest = train_tdc(&c, &[d.as_path()], &tmp.path().join("b"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(rest.resumed_from, Some(3));
    assert_eq!(weights(&full.tdc_dir), weights(&rest.tdc_dir));
    let a = std::fs::read_to_string(tmp.path().join("a/losses.csv")).unwrap();
    let b = std::fs::read_to_string(tmp.path().join("b/losses.csv")).unwrap();
    let strip = |s: &str| {
        s.lines()
            .map(|l| {
                l.rsplit_once(',')
                    .map(|x| x.0.to_string())
                    .unwrap_or_default()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&a), strip(&b));
    // Killed (not stopped) during the last save: the rerun resumes from step 3 and ends with
    // the same weights and losses.
    let torn =
        common::kill_during_last_save(&tmp.path().join("b"), "tdc.safetensors", &rest.tdc_dir);
    let killed = train_tdc(&c, &[d.as_path()], &tmp.path().join("b"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(killed.resumed_from, Some(3));
    assert!(!torn.exists(), "the torn folder is replaced");
    assert_eq!(weights(&full.tdc_dir), weights(&killed.tdc_dir));
    assert_eq!(
        common::losses_without_wall(&tmp.path().join("a")),
        common::losses_without_wall(&tmp.path().join("b"))
    );
    // Rerunning the finished run trains nothing and reports its final metrics.
    let again = train_tdc(&c, &[d.as_path()], &tmp.path().join("b"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!((again.resumed_from, again.steps), (Some(6), 6));
    assert!(rest.final_val_accuracy.is_some());
    assert_eq!(again.final_val_accuracy, rest.final_val_accuracy);
    assert_eq!(again.final_val_loss, rest.final_val_loss);
    assert_eq!(weights(&again.tdc_dir), weights(&rest.tdc_dir));

    // Another configuration in the same folder is refused, naming the field.
    let other = TdcConfig { lr: 1e-4, ..c };
    let e = train_tdc(&other, &[d.as_path()], &tmp.path().join("b"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(
        matches!(&e, LearnError::ResumeMismatch { field, .. } if field.contains("config")),
        "{e}"
    );
    assert!(e.to_string().contains("lr: 0.003 there, 0.0001 now"), "{e}");

    // With its checkpoints gone, a fresh run into the folder would replace the finished TDC:
    // refused, naming the folder, and the model left as it was.
    let before = weights(&rest.tdc_dir);
    std::fs::remove_dir_all(tmp.path().join("b/checkpoints")).unwrap();
    let e = train_tdc(&c, &[d.as_path()], &tmp.path().join("b"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(matches!(&e, LearnError::FinishedModel { .. }), "{e}");
    assert!(e.to_string().contains("already holds a trained TDC"), "{e}");
    assert_eq!(weights(&rest.tdc_dir), before);

    // A trained model's own folder given as --out (its files, not a training run's) is
    // refused before anything is written: its losses.csv stays as it was.
    let model = tmp.path().join("b/tdc");
    let csv = model.join("losses.csv");
    std::fs::write(&csv, "step,train_loss\n1,2.0\n").unwrap();
    let e = train_tdc(&c, &[d.as_path()], &model, |_| ControlFlow::Continue(())).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(&e, LearnError::OutFolder { .. })
            && msg.contains(
                "it holds tdc.json, tdc.safetensors, which training the TDC does not write"
            ),
        "{msg}"
    );
    assert!(msg.contains("give a new or empty folder"), "{msg}");
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        "step,train_loss\n1,2.0\n"
    );
    assert!(!model.join("checkpoints").exists());
    assert_eq!(weights(&rest.tdc_dir), before);
}

#[test]
fn folders_with_different_layouts_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("play");
    synthetic::write_reaching_play(&d, 2, 50, 10, 6).unwrap();
    let mut meta = synthetic::meta(1);
    meta.layout.hash = "another".into();
    let other = tmp.path().join("other");
    let mut w = belt_learn::PlayWriter::create(&other, meta).unwrap();
    for _ in 0..10 {
        w.push_step(&[0.0; 4], &[0.0; 3]).unwrap();
    }
    w.finish().unwrap();
    let e = train_tdc(
        &cfg(1),
        &[d.as_path(), other.as_path()],
        &tmp.path().join("o"),
        |_| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(matches!(e, LearnError::LayoutMismatch { .. }), "{e}");
    let e = train_tdc(&cfg(1), &[], &tmp.path().join("o"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(e.to_string().contains("at least one data folder"), "{e}");
}
