//! The training loop every trainer runs (the policy, the TDC, the task and the action
//! model): a step, the check that its loss is finite, the interval's figures, evaluation and
//! its `losses.csv` row, the progress callback, checkpoints, and the final model. Each trainer
//! gives what differs (its batch and loss, its validation figures and CSV columns, what its
//! files hold) as a [`Trainee`]; [`Checkpoints`] decides when to evaluate and write.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::checkpoint::{Checkpoints, Interval};
use crate::error::{LearnError, Result};
use crate::train::{Csv, TrainProgress};

/// One trainer's part of [`run`].
pub(crate) trait Trainee {
    /// A step's loss as the network computed it, kept for [`Trainee::update`].
    type Loss;

    /// The loss of training step `step` (0 for the first) on its batch, and its value.
    fn loss(&mut self, step: usize) -> Result<(f32, Self::Loss)>;

    /// Backpropagates `loss` (of step `step`, whose value is finite) and steps the optimiser.
    /// Returns the figures the interval sums (the loss first).
    fn update(&mut self, step: usize, value: f32, loss: Self::Loss) -> Result<Vec<f64>>;

    /// Evaluates after the steps of `interval` (since the last evaluation): records the
    /// training loss and the validation figures. Returns the validation loss (`None` without
    /// validation data) and the `losses.csv` columns between the step and the wall time.
    fn evaluate(&mut self, interval: &Interval) -> Result<(Option<f32>, String)>;

    /// Writes `step` into `dir`, `wall_s` being the run's wall time so far: a training
    /// checkpoint, with the optimiser's state and the `interval` since the last evaluation,
    /// or, with `interval` `None`, the final model.
    fn write(
        &mut self,
        dir: &Path,
        step: usize,
        wall_s: f64,
        interval: Option<&Interval>,
    ) -> Result<()>;
}

/// The settings of one [`run`] that are not the trainee's.
pub(crate) struct Run<'a> {
    /// The run's total steps.
    pub steps: usize,
    /// The step it starts at (where it resumed, else 0).
    pub start_step: usize,
    /// Training samples per step, for the progress callback's rate.
    pub samples_per_step: usize,
    /// Test hook: the step (counted from 1) whose loss is taken to be NaN.
    pub debug_nan_at_step: Option<usize>,
    /// When this run began, and the wall time of the runs it resumed.
    pub start: Instant,
    pub prior_wall: f64,
    /// The loss CSV, opened at `start_step`.
    pub csv: &'a Csv,
    /// The final model's folder and its (weights, config) file names.
    pub model: (PathBuf, (&'a str, &'a str)),
}

/// How a [`run`] ended.
pub(crate) struct Ended {
    /// Steps done in total.
    pub step: usize,
    /// Whether the progress callback stopped it before its last step.
    pub interrupted: bool,
    /// The run's model: the final one, or the last checkpoint of an interrupted run.
    pub model_dir: PathBuf,
    /// This run's wall time.
    pub wall_s: f64,
}

impl Ended {
    /// Training samples per second in this run.
    pub(crate) fn samples_per_s(&self, run_start_step: usize, samples_per_step: usize) -> f64 {
        ((self.step - run_start_step) * samples_per_step) as f64 / self.wall_s.max(1e-9)
    }
}

/// Trains `trainee` from `run.start_step` to `run.steps`, summing into `interval` (the one
/// resumed, or empty), calling `progress` after every step: a `Break` checkpoints and stops.
/// A NaN or infinite loss stops with [`LearnError::NonFiniteLoss`] before the optimiser
/// steps, leaving the last good checkpoint as it is.
pub(crate) fn run<T: Trainee>(
    trainee: &mut T,
    run: Run<'_>,
    mut checkpoints: Checkpoints,
    mut interval: Interval,
    mut progress: impl FnMut(&TrainProgress) -> ControlFlow<()>,
) -> Result<Ended> {
    let wall = || run.prior_wall + run.start.elapsed().as_secs_f64();
    let mut step = run.start_step;
    while step < run.steps {
        let (mut value, loss) = trainee.loss(step)?;
        if run.debug_nan_at_step == Some(step + 1) {
            value = f32::NAN;
        }
        if !value.is_finite() {
            return Err(LearnError::NonFiniteLoss {
                step: step + 1,
                loss: value,
                last_good: checkpoints.last_good().map(Path::to_path_buf),
            });
        }
        interval.add(&trainee.update(step, value, loss)?);
        step += 1;

        let mut val_now = None;
        if checkpoints.eval_due(step) {
            let (val, columns) = trainee.evaluate(&interval)?;
            val_now = val;
            run.csv.append(&format!("{step},{columns},{:.3}", wall()))?;
            interval = Interval::default();
        }
        let elapsed = run.start.elapsed().as_secs_f64();
        let flow = progress(&TrainProgress {
            step,
            steps: run.steps,
            loss: value,
            val_loss: val_now,
            elapsed_s: elapsed,
            samples_per_s: ((step - run.start_step) * run.samples_per_step) as f64
                / elapsed.max(1e-9),
        });
        let stop = flow.is_break();
        checkpoints.after_step(step, stop, |dir| {
            trainee.write(dir, step, wall(), Some(&interval))
        })?;
        if stop {
            break;
        }
    }
    let interrupted = checkpoints.interrupted(step);
    let (dir, files) = run.model;
    let model_dir = checkpoints.model_dir(step, dir, files, |dir| {
        trainee.write(dir, step, wall(), None)
    })?;
    Ok(Ended {
        step,
        interrupted,
        model_dir,
        wall_s: run.start.elapsed().as_secs_f64(),
    })
}
