//! Recording play data: the playground's play generator written through `belt-learn`'s
//! Parquet writer, with the layout and action bounds in the sidecar.

use crate::Result;
use crate::layout::play_meta;
use belt_learn::{PlaySidecar, PlayWriter};
use belt_playground::play::{PlayConfig, PlayGenerator, PlayStats};
use belt_playground::scene::CONTROL_HZ;
use std::path::Path;

/// Record `minutes` of play (simulated time at 30 Hz) with `config` into `out`
/// (`play.parquet` + `play.json`). `progress(steps_done, steps_total)` is called as it goes.
pub fn record_play(
    minutes: f64,
    config: PlayConfig,
    out: &Path,
    mut progress: impl FnMut(u64, u64),
) -> Result<(PlaySidecar, PlayStats)> {
    if !(minutes.is_finite() && minutes > 0.0) {
        return Err(crate::EvalError::Parameter {
            name: "minutes",
            value: minutes.to_string(),
            accepted: "a positive number of minutes",
        });
    }
    let total = (minutes * 60.0 * CONTROL_HZ).round() as u64;
    let meta = belt_learn::PlayMeta {
        generator: serde_json::to_value(config).ok(),
        ..play_meta(config.seed)
    };
    let mut writer = PlayWriter::create(out, meta)?;
    let mut generator = PlayGenerator::new(config)?;
    let mut episode = None;
    let mut done = 0u64;
    let mut learn_error = None;
    let stats = generator.run(total, |step| {
        if episode != Some(step.episode) {
            writer.begin_episode();
            episode = Some(step.episode);
        }
        if let Err(e) = writer.push_step_f64(step.obs.as_slice(), &step.action.to_array()) {
            learn_error = Some(e);
            return Err(belt_playground::PlaygroundError::Sink(
                "the play-data writer failed".into(),
            ));
        }
        done += 1;
        if done.is_multiple_of(1024) || done == total {
            progress(done, total);
        }
        Ok(())
    });
    if let Some(e) = learn_error {
        return Err(e.into());
    }
    let stats = stats?;
    let sidecar = writer.finish()?;
    Ok((sidecar, stats))
}
