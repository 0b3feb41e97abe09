//! `belt play` resumes: a recording stopped part way, rerun with the same arguments, reads its
//! saved segments back and gives the uninterrupted run's folder to the byte.

use std::ops::ControlFlow;

use belt_eval::EvalError;
use belt_eval::play::{PlayRecording, record_play_segmented};
use belt_playground::play::PlayConfig;

fn config(seed: u64) -> PlayConfig {
    PlayConfig {
        seed,
        episode_minutes: 0.1,
        ..PlayConfig::default()
    }
}

#[test]
fn a_stopped_play_recording_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, stopped) = (dir.path().join("whole"), dir.path().join("stopped"));
    // 1 minute: 10 episodes of 180 steps; a segment every 400 steps or more (every third
    // episode).
    let go = |_, _| ControlFlow::Continue(());
    let a = record_play_segmented(1.0, config(4), 400, &whole, go).unwrap();
    assert_eq!(a.sidecar.rows, 1800);
    assert_eq!(a.resumed_steps, 0);
    assert!(
        !whole.join("partial").exists(),
        "the segments go once the folder is complete"
    );

    let e = record_play_segmented(1.0, config(4), 400, &stopped, |done, _| {
        if done >= 1000 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::Interrupted {
                done: 540,
                count: 1800,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("resume"), "{e}");
    assert!(
        !stopped.join("play.json").exists(),
        "no sidecar for an unfinished folder"
    );
    // The data written so far keeps a name of its own, so no `play.parquet` is left that is
    // not whole, and loading the folder says what to do.
    assert!(!stopped.join("play.parquet").exists());
    assert!(stopped.join("play.parquet.partial").is_file());
    let e = belt_learn::PlayData::load(&stopped)
        .unwrap_err()
        .to_string();
    assert!(e.contains("partial/") && e.contains("rerun"), "{e}");
    // Other settings into the same folder are refused, naming what differs.
    let e = record_play_segmented(1.0, config(5), 400, &stopped, go).unwrap_err();
    assert!(e.to_string().contains("config.seed: 4 there, 5 now"), "{e}");

    let mut first = None;
    let b: PlayRecording = record_play_segmented(1.0, config(4), 400, &stopped, |done, _| {
        first.get_or_insert(done);
        ControlFlow::Continue(())
    })
    .unwrap();
    // Progress comes every 1,024 steps, so it stopped at 1,024, in episode 6; saved (and
    // reported) was the segment of episodes 0-2 (540 steps), the next would have ended at
    // 1,080.
    assert_eq!(b.resumed_steps, 540);
    assert_eq!(first, Some(540), "progress starts from the saved segment");
    assert_eq!(b.stats, a.stats, "the whole stream's statistics");
    for f in ["play.parquet", "play.json"] {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(stopped.join(f)).unwrap(),
            "{f} differs after resuming"
        );
    }
    assert!(!stopped.join("partial").exists());
    assert!(!stopped.join("play.parquet.partial").exists());
}
