//! Held-out checks of the learned world models (`belt task-model check`,
//! `belt action-model check`).
//!
//! **Data.** Either folders given by the caller (then the model's own held-out split is used
//! when a folder is its training data, and every episode otherwise), or fresh data made by
//! [`fresh_check_data`]: new play with another seed and new D_π rollouts of the policy from it,
//! which the models have never seen.
//!
//! **Task model.** For every rollout `(x_0, x_g, z, T)` and every training horizon `t ≤ T`:
//! the error of the predicted `x_t` (RMSE over entries and pairs, in state units, next to the
//! "copy the start" baseline). For the rollout's own `T`: whether every task detector gives the
//! same verdict on `(x_0, [predicted x_T])` as on `(x_0, [true x_T])`. Detectors judge a
//! segment; with one end state the path constraints are checked on that state only.
//!
//! **Action model.** Windows of 32 recorded steps: the model applied recursively to the
//! recorded actions from the window's first state; RMSE after 1, 2, 4, … 32 steps.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use belt_learn::dynamics::{action_model_held_out, task_model_held_out};
use belt_learn::{ActionModel, PlayData, Policy, RolloutData, TaskModel};
use belt_playground::detect::detect;
use belt_playground::play::PlayConfig;
use belt_playground::task::Task;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::play::record_play;
use crate::rollouts::{RolloutConfig, collect_rollouts_with};
use crate::run_lock::RunLock;
use crate::{EvalError, Result};

/// Steps of the action model's recursive check.
pub const ROLLOUT_CHECK_STEPS: usize = 32;
/// Steps after which the action model's recursive error is reported.
const CHECKPOINTS: [usize; 6] = [1, 2, 4, 8, 16, 32];

/// How much fresh data [`fresh_check_data`] makes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FreshData {
    /// Minutes of new play (simulated, 30 Hz).
    pub play_minutes: f64,
    /// New D_π rollouts from that play.
    pub rollouts: usize,
    /// Seed of both (the default models are trained on seed-0 data: use another).
    pub seed: u64,
}

impl Default for FreshData {
    fn default() -> Self {
        Self {
            play_minutes: 10.0,
            rollouts: 1_000,
            seed: 1,
        }
    }
}

/// What [`fresh_check_data`] is making when it reports progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FreshStage {
    /// The play, in control steps.
    Play,
    /// The D_π rollouts from it, in rollouts.
    Rollouts,
}

/// The folders [`fresh_check_data`] made, or found made.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FreshFolders {
    /// The play (`work_dir/play`).
    pub play: PathBuf,
    /// The D_π rollouts from it (`work_dir/rollouts`).
    pub rollouts: PathBuf,
    /// True if an earlier call had made them with the same settings, so nothing was made.
    pub reused: bool,
}

/// The file in which [`fresh_check_data`] records what it makes `work_dir`'s data with.
pub const FRESH_FILE: &str = "fresh.json";
/// The file [`fresh_check_data`] locks while it makes or checks `work_dir`'s data.
pub const FRESH_LOCK: &str = "fresh.lock";

/// Records fresh play into `work_dir/play` and collects D_π rollouts of `policy` from it into
/// `work_dir/rollouts`. `progress(stage, done, total)` is called as each stage starts and goes
/// on, play first.
///
/// `work_dir/fresh.json` records what decides the data (the sizes, the seed, the play and
/// rollout settings, the layout, scene version and action bounds, the policy's weights and
/// sampling) and whether it is complete. A later call into the same `work_dir` with the same
/// settings uses complete data and makes nothing, or finishes what an interrupted call left:
/// a finished stage is kept, and the other resumes from what it saved (or starts again where
/// its saved work is another build's). A call with other settings is an error naming what
/// differs, and so is a `work_dir` whose `play` or `rollouts` holds anything without a record.
/// The call holds a lock on `work_dir/fresh.lock`: a second one at the same time is refused.
pub fn fresh_check_data(
    policy: &Policy,
    fresh: &FreshData,
    work_dir: &Path,
    mut progress: impl FnMut(FreshStage, u64, u64),
) -> Result<FreshFolders> {
    let play = work_dir.join("play");
    let rollouts = work_dir.join("rollouts");
    let config = PlayConfig {
        seed: fresh.seed,
        ..PlayConfig::default()
    };
    let rollout_config = RolloutConfig {
        seed: fresh.seed,
        ..RolloutConfig::default()
    };
    let settings = serde_json::json!({
        "fresh": fresh,
        "play": config,
        "rollouts": rollout_config,
        "environment": crate::layout::play_meta(fresh.seed),
        "policy": policy.config().weights_hash,
        "sampling": policy.config().sampling,
    });
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| EvalError::Io { path, source }
    };
    std::fs::create_dir_all(work_dir).map_err(io(work_dir))?;
    let lock = work_dir.join(FRESH_LOCK);
    let _lock = RunLock::acquire(&lock, |holder| EvalError::OtherRun {
        path: lock.clone(),
        reason: format!(
            "another check{holder} is making or reading the fresh data in {}; wait for it to \
             end, or check into another folder",
            work_dir.display()
        ),
    })?;
    let record_path = work_dir.join(FRESH_FILE);
    let write_record = |complete: bool| -> Result<()> {
        let record = serde_json::json!({ "complete": complete, "settings": settings });
        belt_learn::data::write_json_atomic(&record_path, &record)?;
        Ok(())
    };
    // Whether a stage's data is finished: its sidecar and no saved work.
    let finished = |dir: &Path, sidecar: &str| {
        dir.join(sidecar).is_file() && !dir.join(crate::resume::PARTIAL_DIR).exists()
    };
    let play_done = finished(&play, belt_learn::data::SIDECAR_FILE);
    let rollouts_done = finished(&rollouts, belt_learn::data::ROLLOUT_SIDECAR_FILE);
    if record_path.is_file() {
        let bad = |reason: String| EvalError::Format {
            path: record_path.clone(),
            reason: format!(
                "{reason}; remove {} to make the data afresh",
                work_dir.display()
            ),
        };
        let found: serde_json::Value = serde_json::from_str(&crate::read_input(&record_path)?)
            .map_err(|e| bad(e.to_string()))?;
        let (Some(complete), Some(found)) = (found["complete"].as_bool(), found.get("settings"))
        else {
            return Err(bad("it has no `complete` and `settings`".into()));
        };
        // Both sides through the same text and parser, so a float compares equal to itself.
        let now: serde_json::Value =
            serde_json::from_str(&settings.to_string()).map_err(|e| bad(e.to_string()))?;
        if *found != now {
            return Err(EvalError::OtherRun {
                path: record_path.clone(),
                reason: format!(
                    "the fresh data in {} was made with other settings ({}); check into \
                     another folder, or remove this one to make the data afresh",
                    work_dir.display(),
                    belt_learn::checkpoint::differing_fields(found, &now)
                ),
            });
        }
        if complete && play_done && rollouts_done {
            return Ok(FreshFolders {
                play,
                rollouts,
                reused: true,
            });
        }
    } else {
        // Without a record, whatever the stage folders hold is another job's: never taken for
        // this one's, never removed.
        for dir in [&play, &rollouts] {
            if std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some()) {
                return Err(EvalError::OutputExists {
                    dir: dir.clone(),
                    found: format!("files but {} has no {FRESH_FILE}", work_dir.display()),
                });
            }
        }
        write_record(false)?;
    }
    // From here the stage folders are this record's own: a stage whose saved work cannot be
    // resumed (another build's) is removed, to be made again from the start.
    let start_again = |dir: &Path, e: EvalError| -> Result<()> {
        match e {
            EvalError::PartialJob { .. } | EvalError::OutputExists { .. } => {
                std::fs::remove_dir_all(dir).map_err(io(dir))
            }
            e => Err(e),
        }
    };
    if !play_done {
        let mut make = || {
            record_play(fresh.play_minutes, config, &play, |done, total| {
                progress(FreshStage::Play, done, total);
                std::ops::ControlFlow::Continue(())
            })
        };
        if let Err(e) = make() {
            start_again(&play, e)?;
            make()?;
        }
    }
    // Rollouts finished from play that was not are made again too.
    if !(rollouts_done && play_done) {
        progress(FreshStage::Rollouts, 0, fresh.rollouts as u64);
        let mut make = || {
            collect_rollouts_with(
                policy,
                &play,
                fresh.rollouts,
                &rollout_config,
                &rollouts,
                |done, total| {
                    progress(FreshStage::Rollouts, done as u64, total as u64);
                    std::ops::ControlFlow::Continue(())
                },
            )
        };
        if let Err(e) = make() {
            start_again(&rollouts, e)?;
            make()?;
        }
    }
    write_record(true)?;
    Ok(FreshFolders {
        play,
        rollouts,
        reused: false,
    })
}

/// Squared errors summed, with their count, for an RMSE.
#[derive(Clone, Copy, Debug, Default)]
struct Sq {
    sum: f64,
    n: usize,
}

impl Sq {
    fn add(&mut self, a: &[f32], b: &[f32]) {
        self.sum += a
            .iter()
            .zip(b)
            .map(|(x, y)| f64::from(x - y).powi(2))
            .sum::<f64>();
        self.n += a.len();
    }

    fn rmse(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum / self.n as f64).sqrt()
        }
    }
}

/// Per-entry squared errors, reported by layout name.
struct PerEntry(Vec<Sq>);

impl PerEntry {
    fn new(dim: usize) -> Self {
        Self(vec![Sq::default(); dim])
    }

    fn add(&mut self, a: &[f32], b: &[f32]) {
        for ((s, x), y) in self.0.iter_mut().zip(a).zip(b) {
            s.add(&[*x], &[*y]);
        }
    }

    fn report(&self, names: &[String]) -> BTreeMap<String, f64> {
        names
            .iter()
            .zip(&self.0)
            .map(|(n, s)| (n.clone(), s.rmse()))
            .collect()
    }
}

/// How often a task's detector fired on the held-out rollouts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectorCounts {
    /// Rollouts on which it fired on (start, true end).
    pub true_end: usize,
    /// Rollouts on which it fired on (start, predicted end).
    pub predicted_end: usize,
    /// Rollouts on which it fired on both.
    pub both: usize,
}

/// Result of [`task_model_check`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskModelCheckReport {
    /// Rollouts evaluated.
    pub rollouts: usize,
    /// True if they are the held-out rollouts of the model's training data, or data it never
    /// saw; false if the training data was given and had no held-out part.
    pub held_out: bool,
    /// `(rollout, t)` pairs behind the RMSE figures.
    pub pairs: usize,
    /// RMSE of the predicted `x_t` over entries and pairs (state units).
    pub rmse: f64,
    /// The same for predicting no change (`x_t = x_0`).
    pub copy_rmse: f64,
    /// RMSE per horizon `t`.
    pub rmse_by_horizon: BTreeMap<u32, f64>,
    /// RMSE per state entry.
    pub rmse_by_entry: BTreeMap<String, f64>,
    /// Fraction of rollouts on which every detector agrees between (start, predicted end) and
    /// (start, true end).
    pub detector_agreement: f64,
    /// The same with "predicted end = start" (the agreement a model that predicts nothing
    /// gets: the fraction of rollouts on which no detector fires).
    pub copy_detector_agreement: f64,
    /// Fraction of (rollout, task) verdicts that agree.
    pub verdict_agreement: f64,
    /// Rollouts on which at least one detector fired on the true end.
    pub rollouts_with_a_task: usize,
    /// Of those, the fraction on which every detector agrees.
    pub agreement_with_a_task: f64,
    /// Per task: how often its detector fired.
    pub per_task: BTreeMap<String, DetectorCounts>,
}

fn f64s(x: &[f32]) -> Vec<f64> {
    x.iter().map(|&v| f64::from(v)).collect()
}

/// Whether each task fired on `(start, [end])`, in [`Task::ALL`] order.
fn verdicts(start: &[f64], end: &[f32]) -> [bool; 18] {
    let end = f64s(end);
    Task::ALL.map(|t| detect(t, start, [&end[..]]))
}

/// Checks `model` on the rollouts of `data`: the held-out ones if `data` is the model's
/// training data, all of them otherwise.
pub fn task_model_check(model: &TaskModel, data: &RolloutData) -> Result<TaskModelCheckReport> {
    let (rollouts, held_out) = match task_model_held_out(model.config(), data) {
        Some(val) if !val.is_empty() => (val, true),
        Some(_) => ((0..data.infos.len()).collect(), false),
        None => ((0..data.infos.len()).collect(), true),
    };
    let s = model.state_dim();
    let horizons = &model.config().train.horizons;
    let names = &model.config().layout.names;
    let (mut all, mut copy) = (Sq::default(), Sq::default());
    let mut by_h: BTreeMap<u32, Sq> = BTreeMap::new();
    let mut by_entry = PerEntry::new(s);
    let mut per_task: Vec<DetectorCounts> = vec![DetectorCounts::default(); Task::ALL.len()];
    let (mut agree, mut copy_agree, mut verdict_agree) = (0usize, 0usize, 0usize);
    let (mut with_task, mut agree_with_task) = (0usize, 0usize);
    let mut pred = vec![0f32; s];
    let mut scratch = belt_learn::DynamicsScratch::default();
    for &e in &rollouts {
        let ep = &data.play.episodes[e];
        let info = &data.infos[e];
        let x0 = data.play.state(ep.start);
        for &t in horizons.iter().filter(|&&t| t <= info.horizon) {
            let truth = data.play.state(ep.start + t as usize);
            model.predict_with(x0, &info.goal, &info.z, t, &mut scratch, &mut pred)?;
            all.add(&pred, truth);
            copy.add(x0, truth);
            by_h.entry(t).or_default().add(&pred, truth);
            by_entry.add(&pred, truth);
        }
        let end = data.play.state(ep.end - 1);
        model.predict_with(
            x0,
            &info.goal,
            &info.z,
            info.horizon,
            &mut scratch,
            &mut pred,
        )?;
        let start = f64s(x0);
        let (vt, vp, vc) = (
            verdicts(&start, end),
            verdicts(&start, &pred),
            verdicts(&start, x0),
        );
        for (k, c) in per_task.iter_mut().enumerate() {
            c.true_end += usize::from(vt[k]);
            c.predicted_end += usize::from(vp[k]);
            c.both += usize::from(vt[k] && vp[k]);
            verdict_agree += usize::from(vt[k] == vp[k]);
        }
        agree += usize::from(vt == vp);
        copy_agree += usize::from(vt == vc);
        if vt.iter().any(|&v| v) {
            with_task += 1;
            agree_with_task += usize::from(vt == vp);
        }
    }
    let n = rollouts.len().max(1) as f64;
    Ok(TaskModelCheckReport {
        rollouts: rollouts.len(),
        held_out,
        pairs: all.n / s.max(1),
        rmse: all.rmse(),
        copy_rmse: copy.rmse(),
        rmse_by_horizon: by_h.into_iter().map(|(t, q)| (t, q.rmse())).collect(),
        rmse_by_entry: by_entry.report(names),
        detector_agreement: agree as f64 / n,
        copy_detector_agreement: copy_agree as f64 / n,
        verdict_agreement: verdict_agree as f64 / (n * Task::ALL.len() as f64),
        rollouts_with_a_task: with_task,
        agreement_with_a_task: agree_with_task as f64 / with_task.max(1) as f64,
        per_task: Task::ALL
            .iter()
            .zip(per_task)
            .map(|(t, c)| (t.name().to_string(), c))
            .collect(),
    })
}

/// The recursive error of one data folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutErrors {
    /// Windows of [`ROLLOUT_CHECK_STEPS`] steps evaluated.
    pub windows: usize,
    /// True if the windows come from the model's held-out episodes or from data it never
    /// saw.
    pub held_out: bool,
    /// RMSE after `k` recursive steps, for k = 1, 2, 4, 8, 16, 32 (state units).
    pub rmse_by_steps: BTreeMap<usize, f64>,
    /// The same for predicting no change.
    pub copy_rmse_by_steps: BTreeMap<usize, f64>,
    /// Fraction of windows whose state after 32 recursive steps is further from the truth
    /// than the window's first state is.
    pub worse_than_copy_32: f64,
    /// Fraction of windows whose recursive rollout left the finite numbers.
    pub non_finite: f64,
}

/// Result of [`action_model_check`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionModelCheckReport {
    /// One-step RMSE over every window of every folder (state units).
    pub rmse_1: f64,
    /// RMSE after 32 recursive steps on the recorded actions.
    pub rmse_32: f64,
    /// The same for predicting no change (`x_{t+32} = x_t`).
    pub copy_rmse_32: f64,
    /// RMSE per state entry after 1 step.
    pub rmse_1_by_entry: BTreeMap<String, f64>,
    /// RMSE per state entry after 32 steps.
    pub rmse_32_by_entry: BTreeMap<String, f64>,
    /// Per data folder, in the order given.
    pub folders: Vec<RolloutErrors>,
}

/// Checks `model` on up to `max_windows` windows (drawn by `seed`) of each data folder: the
/// model's held-out episodes of a folder it was trained on, every episode of another.
pub fn action_model_check(
    model: &ActionModel,
    data: &[PlayData],
    max_windows: usize,
    seed: u64,
) -> Result<ActionModelCheckReport> {
    let (s, a, k) = (model.state_dim(), model.action_dim(), ROLLOUT_CHECK_STEPS);
    if data.is_empty() {
        return Err(EvalError::Parameter {
            name: "data folders",
            value: "none".into(),
            accepted: "at least one play or rollout folder",
        });
    }
    let trained_on: Vec<&str> = model.config().data_hash.split('+').collect();
    let mut total = vec![Sq::default(); CHECKPOINTS.len()];
    let mut copy32 = Sq::default();
    let (mut by_entry_1, mut by_entry) = (PerEntry::new(s), PerEntry::new(s));
    let mut folders = Vec::new();
    let mut traj = vec![0f32; k * s];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for pd in data {
        let pos = trained_on.iter().position(|h| *h == pd.sidecar.data_hash);
        let episodes: Vec<usize> = match pos {
            Some(d) => action_model_held_out(model.config(), pd, d),
            None => (0..pd.episodes.len()).collect(),
        };
        // Non-overlapping windows: states r..=r + k and actions r..r + k inside an episode.
        let mut starts: Vec<usize> = episodes
            .iter()
            .flat_map(|&e| {
                let ep = pd.episodes[e].clone();
                (ep.start..ep.end.saturating_sub(k)).step_by(k)
            })
            .collect();
        starts.shuffle(&mut rng);
        starts.truncate(max_windows);
        starts.sort_unstable();
        let mut sq = vec![Sq::default(); CHECKPOINTS.len()];
        let mut copy = vec![Sq::default(); CHECKPOINTS.len()];
        let (mut non_finite, mut worse) = (0usize, 0usize);
        for &r in &starts {
            let actions: Vec<f32> = (r..r + k).flat_map(|t| pd.action(t).to_vec()).collect();
            debug_assert_eq!(actions.len(), k * a);
            model.rollout(pd.state(r), &actions, &mut traj)?;
            non_finite += usize::from(traj.iter().any(|v| !v.is_finite()));
            for (i, &c) in CHECKPOINTS.iter().enumerate() {
                let pred = &traj[(c - 1) * s..c * s];
                let truth = pd.state(r + c);
                sq[i].add(pred, truth);
                total[i].add(pred, truth);
                copy[i].add(pd.state(r), truth);
            }
            let (mut model_k, mut copy_k) = (Sq::default(), Sq::default());
            model_k.add(&traj[(k - 1) * s..], pd.state(r + k));
            copy_k.add(pd.state(r), pd.state(r + k));
            // A non-finite rollout counts as worse.
            worse += usize::from(model_k.sum.is_nan() || model_k.sum > copy_k.sum);
            by_entry_1.add(&traj[..s], pd.state(r + 1));
            by_entry.add(&traj[(k - 1) * s..], pd.state(r + k));
            copy32.add(pd.state(r), pd.state(r + k));
        }
        let table = |v: &[Sq]| {
            CHECKPOINTS
                .iter()
                .zip(v)
                .map(|(c, q)| (*c, q.rmse()))
                .collect()
        };
        folders.push(RolloutErrors {
            windows: starts.len(),
            held_out: pos.is_none() || !episodes.is_empty(),
            rmse_by_steps: table(&sq),
            copy_rmse_by_steps: table(&copy),
            worse_than_copy_32: worse as f64 / starts.len().max(1) as f64,
            non_finite: non_finite as f64 / starts.len().max(1) as f64,
        });
    }
    let last = CHECKPOINTS.len() - 1;
    let names = &model.config().layout.names;
    Ok(ActionModelCheckReport {
        rmse_1: total[0].rmse(),
        rmse_32: total[last].rmse(),
        copy_rmse_32: copy32.rmse(),
        rmse_1_by_entry: by_entry_1.report(names),
        rmse_32_by_entry: by_entry.report(names),
        folders,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squared_errors_give_the_rmse() {
        let mut q = Sq::default();
        q.add(&[1.0, 2.0], &[1.0, 0.0]);
        q.add(&[0.0, 0.0], &[0.0, 0.0]);
        assert!((q.rmse() - 1.0).abs() < 1e-12);
        assert!(Sq::default().rmse().is_nan());
    }

    #[test]
    fn no_change_fires_no_detector_from_a_reset_state() {
        let start = belt_playground::Playground::new()
            .unwrap()
            .reset_from_seed(0)
            .unwrap();
        let x0: Vec<f32> = start.as_slice().iter().map(|&v| v as f32).collect();
        assert!(verdicts(&f64s(&x0), &x0).iter().all(|&v| !v));
    }
}
