//! `belt train task-model|action-model`, `belt task-model check`, `belt action-model check`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use belt_eval::layout::{layout_info, load_action_model, load_policy};
use belt_eval::model_checks::{
    FRESH_FILE, FreshData, FreshStage, action_model_check, fresh_check_data, task_model_check,
};
use belt_learn::{
    DynamicsConfig, DynamicsTrainReport, PlayData, Policy, RolloutData, TaskModel, progress_bar,
    train_action_model, train_task_model,
};
use clap::{Args, Subcommand};
use indicatif::ProgressBar;

use crate::learn::TrainCommon;
use crate::plan::DEFAULT_POLICY;

/// Which model `belt train` trains here.
pub enum Which<'a> {
    /// The task model on one D_π rollout folder.
    Task(&'a Path),
    /// The action model on play and/or rollout folders.
    Action(&'a [PathBuf]),
}

/// Run `belt train task-model` / `belt train action-model`.
pub fn train(which: Which<'_>, common: &TrainCommon) -> Result<()> {
    let cfg: DynamicsConfig = common.config(|c: &mut DynamicsConfig, seed, steps| {
        c.seed = seed.unwrap_or(c.seed);
        c.steps = steps.unwrap_or(c.steps);
    })?;
    let out = &common.out;
    let report = match which {
        Which::Task(data) => train_task_model(&cfg, data, out, progress_bar(cfg.steps))
            .with_context(|| {
                format!(
                    "training a task model on {} into {}",
                    data.display(),
                    out.display()
                )
            })?,
        Which::Action(data) => {
            let dirs: Vec<&Path> = data.iter().map(PathBuf::as_path).collect();
            train_action_model(&cfg, &dirs, out, progress_bar(cfg.steps))
                .with_context(|| format!("training an action model into {}", out.display()))?
        }
    };
    common.report(&report, || summary(&report, cfg.steps))
}

fn summary(r: &DynamicsTrainReport, asked: usize) -> String {
    use crate::learn::{metric, trained};
    format!(
        "{} in {:.0} s on {} pairs ({} held out): train loss {}, validation loss {}, validation RMSE {}; model in {}",
        trained(r.steps, r.resumed_from, asked),
        r.wall_s,
        r.train_pairs,
        r.val_pairs,
        metric(r.final_train_loss),
        metric(r.final_val_loss),
        metric(r.final_val_rmse),
        r.model_dir.display()
    )
}

/// Where a check's data comes from when no `--data` is given: fresh play and rollouts.
#[derive(Debug, Args)]
pub(crate) struct FreshArgs {
    /// Policy that collects the fresh rollouts (for the task model: the one it was trained on).
    #[arg(long, default_value = DEFAULT_POLICY)]
    policy: PathBuf,
    /// Minutes of fresh play to draw starts and goals from.
    #[arg(long, default_value_t = FreshData::default().play_minutes)]
    play_minutes: f64,
    /// Fresh rollouts to collect.
    #[arg(long, default_value_t = FreshData::default().rollouts)]
    rollouts: usize,
    /// Seed of the fresh data (the default models were trained on seed-0 data).
    #[arg(long, default_value_t = FreshData::default().seed)]
    pub(crate) seed: u64,
    /// Keep the fresh data in this folder (default: a temporary folder, removed afterwards). A
    /// later check with the same fresh-data settings and policy uses it and makes none, or
    /// finishes what an interrupted one left.
    #[arg(long)]
    work: Option<PathBuf>,
}

impl FreshArgs {
    /// Notes each fresh-data flag given (not at its default) that a check on `--data` does
    /// not read; `seed_read`: the check draws from its data with `--seed`.
    pub(crate) fn note_unused_with_data(&self, seed_read: bool) {
        let paper = FreshData::default();
        let given = [
            ("--policy", self.policy != Path::new(DEFAULT_POLICY)),
            ("--play-minutes", self.play_minutes != paper.play_minutes),
            ("--rollouts", self.rollouts != paper.rollouts),
            ("--seed", !seed_read && self.seed != paper.seed),
            ("--work", self.work.is_some()),
        ];
        for (flag, _) in given.iter().filter(|(_, given)| *given) {
            eprintln!(
                "note: {flag} is not read: it sets the fresh data a check makes without --data, \
                 and --data is given"
            );
        }
    }

    /// Makes the fresh data and hands its (play, rollouts) folders to `f`.
    pub(crate) fn with_data<T>(
        &self,
        check_policy: impl FnOnce(&Policy) -> Result<()>,
        f: impl FnOnce(&Path, &Path) -> Result<T>,
    ) -> Result<T> {
        if self.rollouts == 0 {
            anyhow::bail!("--rollouts 0 checks on nothing; give at least 1");
        }
        if !(self.play_minutes.is_finite() && self.play_minutes > 0.0) {
            anyhow::bail!(
                "--play-minutes {} is invalid; give a positive number of minutes",
                self.play_minutes
            );
        }
        let policy = load_policy(&self.policy)
            .with_context(|| format!("loading the policy in {}", self.policy.display()))?;
        check_policy(&policy)?;
        if let Some(w) = &self.work {
            crate::check_output_folder("--work", w)?;
        }
        // Without --work, a new temporary folder, removed when `temporary` is dropped.
        let temporary;
        let work = match &self.work {
            Some(w) => w.clone(),
            None => {
                temporary = tempfile::Builder::new()
                    .prefix("belt-model-check-")
                    .tempdir()
                    .context("making a temporary folder for the fresh check data")?;
                temporary.path().to_path_buf()
            }
        };
        let fresh = FreshData {
            play_minutes: self.play_minutes,
            rollouts: self.rollouts,
            seed: self.seed,
        };
        eprintln!(
            "fresh data: {} min of play and {} rollouts (seed {}) in {}",
            fresh.play_minutes,
            fresh.rollouts,
            fresh.seed,
            work.display()
        );
        let bar = ProgressBar::new(0);
        let play_style =
            crate::bar_style("fresh play [{bar:40}] {pos}/{len} steps ({elapsed}<{eta})")?;
        let rollouts_style =
            crate::bar_style("fresh rollouts [{bar:40}] {pos}/{len} ({elapsed}<{eta})")?;
        let mut shown = None;
        let made = fresh_check_data(&policy, &fresh, &work, |stage, done, total| {
            if shown != Some(stage) {
                shown = Some(stage);
                bar.set_style(match stage {
                    FreshStage::Play => play_style.clone(),
                    FreshStage::Rollouts => rollouts_style.clone(),
                });
                bar.reset();
                // The elapsed time goes on between the rollouts' batches.
                bar.enable_steady_tick(std::time::Duration::from_millis(500));
            }
            bar.set_length(total);
            bar.set_position(done);
        })
        .context("making fresh check data");
        bar.finish_and_clear();
        if let Ok(m) = &made
            && m.reused
        {
            eprintln!(
                "using the fresh data made before in {} ({} matches)",
                work.display(),
                FRESH_FILE
            );
        }
        made.and_then(|m| f(&m.play, &m.rollouts))
    }
}

/// Arguments of `belt task-model`.
#[derive(Debug, Args)]
pub struct TaskModelArgs {
    #[command(subcommand)]
    what: TaskModelWhat,
}

#[derive(Debug, Subcommand)]
enum TaskModelWhat {
    /// RMSE of the predicted end states and detector agreement on held-out D_π rollouts.
    Check {
        /// Task-model folder.
        #[arg(long)]
        model: PathBuf,
        /// A D_π rollout folder to check on (its held-out rollouts if the model was trained on
        /// it); default: fresh rollouts.
        #[arg(long, value_parser = crate::one_folder)]
        data: Option<PathBuf>,
        #[command(flatten)]
        fresh: FreshArgs,
        /// Print `{"rmse":E,"detector_agreement":G,...}` as the last line.
        #[arg(long)]
        json: bool,
    },
}

/// Run `belt task-model`.
pub fn task_model(args: &TaskModelArgs) -> Result<()> {
    let TaskModelWhat::Check {
        model,
        data,
        fresh,
        json,
    } = &args.what;
    let tm = TaskModel::load_for_layout(model, &layout_info())
        .with_context(|| format!("loading the task model in {}", model.display()))?;
    let check = |dir: &Path| -> Result<_> {
        let d = RolloutData::load(dir)
            .with_context(|| format!("loading rollouts from {}", dir.display()))?;
        task_model_check(&tm, &d).with_context(|| format!("checking {}", model.display()))
    };
    let report = match data {
        Some(d) => {
            fresh.note_unused_with_data(false);
            check(d)?
        }
        None => fresh.with_data(
            |p| {
                let want = tm.config().policy_weights_hash.as_deref();
                if want != Some(p.config().weights_hash.as_str()) {
                    bail!(
                        "the task model in {} models the policy with weights hash {}, but {} has {}: give its --policy",
                        model.display(),
                        want.unwrap_or("none"),
                        fresh.policy.display(),
                        p.config().weights_hash
                    );
                }
                Ok(())
            },
            |_, rollouts| check(rollouts),
        )?,
    };
    if *json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "task model on {} rollouts ({} pairs): RMSE {:.4} (copying the start: {:.4}); detector agreement {:.3} (copying the start: {:.3}; on the {} rollouts where a task fired: {:.3})",
            report.rollouts,
            report.pairs,
            report.rmse,
            report.copy_rmse,
            report.detector_agreement,
            report.copy_detector_agreement,
            report.rollouts_with_a_task,
            report.agreement_with_a_task
        );
        for (t, e) in &report.rmse_by_horizon {
            println!("  T = {t:>3}: RMSE {e:.4}");
        }
    }
    Ok(())
}

/// Arguments of `belt action-model`.
#[derive(Debug, Args)]
pub struct ActionModelArgs {
    #[command(subcommand)]
    what: ActionModelWhat,
}

#[derive(Debug, Subcommand)]
enum ActionModelWhat {
    /// One-step and 32-step recursive RMSE on held-out windows of play and D_π.
    Check {
        /// Action-model folder.
        #[arg(long)]
        model: PathBuf,
        /// Play or rollout folders to check on, comma separated (their held-out episodes if
        /// the model was trained on them); default: fresh play and rollouts.
        #[arg(long, value_delimiter = ',', value_parser = crate::data_folder)]
        data: Vec<PathBuf>,
        /// Most windows per data folder.
        #[arg(long, default_value_t = 2_000)]
        windows: usize,
        #[command(flatten)]
        fresh: FreshArgs,
        /// Print `{"rmse_1":E1,"rmse_32":E32,...}` as the last line.
        #[arg(long)]
        json: bool,
    },
}

/// Run `belt action-model`.
pub fn action_model(args: &ActionModelArgs) -> Result<()> {
    let ActionModelWhat::Check {
        model,
        data,
        windows,
        fresh,
        json,
    } = &args.what;
    if *windows == 0 {
        bail!("--windows 0 checks nothing; give at least 1 (default 2000)");
    }
    let am = load_action_model(model)
        .with_context(|| format!("loading the action model in {}", model.display()))?;
    let check = |dirs: &[&Path]| -> Result<_> {
        let folders = PlayData::load_each(dirs, "an action-model check", true)?;
        action_model_check(&am, &folders, *windows, fresh.seed)
            .with_context(|| format!("checking {}", model.display()))
    };
    let report = if data.is_empty() {
        fresh.with_data(|_| Ok(()), |play, rollouts| check(&[play, rollouts]))?
    } else {
        fresh.note_unused_with_data(true);
        let dirs: Vec<&Path> = data.iter().map(PathBuf::as_path).collect();
        check(&dirs)?
    };
    if report.folders.iter().all(|f| f.windows == 0) {
        bail!(
            "the data has no window of 32 steps to check the action model on (its episodes, or \
             the held-out ones of a folder it was trained on, are too short or none); give play \
             or rollout folders with longer episodes"
        );
    }
    if *json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "action model: RMSE after 1 step {:.5}, after 32 recursive steps {:.4} (copying the start: {:.4})",
            report.rmse_1, report.rmse_32, report.copy_rmse_32
        );
        for (i, f) in report.folders.iter().enumerate() {
            println!(
                "  folder {i}: {} windows, RMSE by steps {:?}, worse than copying after 32 steps {:.3}, non-finite {:.3}",
                f.windows, f.rmse_by_steps, f.worse_than_copy_32, f.non_finite
            );
        }
    }
    Ok(())
}
