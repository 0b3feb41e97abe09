//! Recording play data: the playground's play generator written through `belt-learn`'s
//! Parquet writer, with the layout and action bounds in the sidecar.
//!
//! Resumable: before an episode's reset (see `PlayGenerator::run_from`), once at least
//! [`SEGMENT_STEPS`] steps have been recorded since the last save, the steps are saved as a
//! segment under `<out>/partial/` together with the generator's [`PlayCheckpoint`] (see
//! [`crate::resume`]). A rerun of a
//! killed or stopped recording feeds the saved segments to the writer and goes on from the
//! last checkpoint; the folder is then the same, byte for byte, as an uninterrupted run's.
//! Segments end only with episodes, so episodes much longer than a segment give fewer points
//! to resume from.

use std::ops::ControlFlow;
use std::path::Path;

use belt_learn::{PlaySidecar, PlayWriter};
use belt_playground::env::ACTION_DIM;
use belt_playground::layout::OBS_DIM;
use belt_playground::play::{PlayCheckpoint, PlayConfig, PlayEvent, PlayGenerator, PlayStats};
use belt_playground::scene::CONTROL_HZ;
use serde::{Deserialize, Serialize};

use crate::layout::play_meta;
use crate::resume::PartialDir;
use crate::{EvalError, Result};

/// Steps recorded between two saved segments, at least (a segment ends with an episode).
pub const SEGMENT_STEPS: usize = 1 << 15;

/// One recorded step as the play data stores it (`f32`).
#[derive(Serialize, Deserialize)]
struct Row {
    episode: u32,
    state: [f32; OBS_DIM],
    action: [f32; ACTION_DIM],
}

/// Saved steps and where the generator stood after them.
#[derive(Serialize, Deserialize)]
struct Segment {
    rows: Vec<Row>,
    next: PlayCheckpoint,
}

fn segment_name(i: usize) -> String {
    format!("segment-{i:06}.bin")
}

/// Keeps `e` for [`record_play`] to return and stops the generator, whose sink error can
/// only carry `what`.
fn halt(failure: &mut Option<EvalError>, e: EvalError, what: &str) -> belt_playground::Result<()> {
    *failure = Some(e);
    Err(belt_playground::PlaygroundError::Sink(what.into()))
}

/// What [`record_play`] recorded.
#[derive(Debug, Clone)]
pub struct PlayRecording {
    /// The folder's sidecar.
    pub sidecar: PlaySidecar,
    /// The stream's statistics (the whole stream's, also when resumed).
    pub stats: PlayStats,
    /// Steps read back from an interrupted earlier run's segments, not simulated again.
    pub resumed_steps: u64,
}

/// Hands rows to the writer, starting a new episode where the generator did.
struct Feed {
    writer: PlayWriter,
    episode: Option<u32>,
}

impl Feed {
    fn push(&mut self, row: &Row) -> Result<()> {
        if self.episode != Some(row.episode) {
            self.writer.begin_episode();
            self.episode = Some(row.episode);
        }
        Ok(self.writer.push_step(&row.state, &row.action)?)
    }
}

/// Record `minutes` of play (simulated time at 30 Hz) with `config` into `out`
/// (`play.parquet` + `play.json`). `progress(steps_done, steps_total)` is called as it goes;
/// [`ControlFlow::Break`] stops the recording with [`EvalError::Interrupted`] (its `done`: the
/// steps saved, which a rerun reads back), keeping the saved segments. A rerun with the same
/// arguments resumes (see the module docs).
pub fn record_play(
    minutes: f64,
    config: PlayConfig,
    out: &Path,
    progress: impl FnMut(u64, u64) -> ControlFlow<()>,
) -> Result<PlayRecording> {
    record_play_segmented(minutes, config, SEGMENT_STEPS, out, progress)
}

/// [`record_play`] saving a segment every `segment_steps` steps at least (the
/// [`SEGMENT_STEPS`] there); a rerun must give the same number.
pub fn record_play_segmented(
    minutes: f64,
    config: PlayConfig,
    segment_steps: usize,
    out: &Path,
    mut progress: impl FnMut(u64, u64) -> ControlFlow<()>,
) -> Result<PlayRecording> {
    let segment_steps = segment_steps.max(1);
    if !(minutes.is_finite() && minutes > 0.0) {
        return Err(EvalError::Parameter {
            name: "minutes",
            value: minutes.to_string(),
            accepted: "a positive number of minutes",
        });
    }
    let total = (minutes * 60.0 * CONTROL_HZ).round() as u64;
    if total == 0 {
        return Err(EvalError::Parameter {
            name: "minutes",
            value: minutes.to_string(),
            accepted: "at least one control step's worth of minutes (1/1800 at 30 Hz)",
        });
    }
    let job = serde_json::json!({
        "kind": "belt play",
        "config": config,
        "steps": total,
    });
    let partial = PartialDir::open(out, &job)?;
    let interrupted = |done: u64| EvalError::Interrupted {
        done: done as usize,
        count: total as usize,
        dir: partial.dir().to_path_buf(),
    };
    let meta = belt_learn::PlayMeta {
        generator: serde_json::to_value(config).ok(),
        ..play_meta(config.seed)
    };
    let mut feed = Feed {
        writer: PlayWriter::create(out, meta)?,
        episode: None,
    };
    let mut from = PlayCheckpoint::default();
    let mut segments = 0;
    while partial.has(&segment_name(segments)) {
        let segment: Segment = partial.load(&segment_name(segments))?;
        if segment.next.emitted != from.emitted + segment.rows.len() as u64 {
            let reason = format!(
                "{} steps after step {}, but it ends at step {}",
                segment.rows.len(),
                from.emitted,
                segment.next.emitted
            );
            return Err(partial.damaged(&segment_name(segments), reason));
        }
        for row in &segment.rows {
            feed.push(row)?;
        }
        from = segment.next;
        segments += 1;
    }
    let resumed_steps = from.emitted;
    if resumed_steps > 0 && progress(resumed_steps, total).is_break() {
        return Err(interrupted(resumed_steps));
    }

    let mut generator = PlayGenerator::new(config)?;
    let mut rows: Vec<Row> = Vec::new();
    let mut done = resumed_steps;
    let mut saved = resumed_steps;
    let mut failure = None;
    let stats = generator.run_from(&from, total, |event| {
        let step = match event {
            PlayEvent::Step(step) => step,
            PlayEvent::Checkpoint(next) => {
                if rows.len() >= segment_steps {
                    let segment = Segment {
                        rows: std::mem::take(&mut rows),
                        next: next.clone(),
                    };
                    if let Err(e) = partial.save(&segment_name(segments), &segment) {
                        return halt(&mut failure, e, "saving a segment failed");
                    }
                    segments += 1;
                    saved = next.emitted;
                }
                return Ok(());
            }
        };
        let row = Row {
            episode: step.episode,
            state: step.obs.0.map(|v| v as f32),
            action: step.action.to_array().map(|v| v as f32),
        };
        if let Err(e) = feed.push(&row) {
            return halt(&mut failure, e, "the play-data writer failed");
        }
        rows.push(row);
        done += 1;
        if (done.is_multiple_of(1024) || done == total)
            && progress(done, total).is_break()
            && done < total
        {
            return halt(&mut failure, interrupted(saved), "stopped");
        }
        Ok(())
    });
    if let Some(e) = failure {
        return Err(e);
    }
    let stats = stats?;
    let sidecar = feed.writer.finish()?;
    partial.finish()?;
    Ok(PlayRecording {
        sidecar,
        stats,
        resumed_steps,
    })
}
