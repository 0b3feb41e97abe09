//! Corrective play: the scripted "teleoperator" takes over from states the learned policy
//! reaches, as DAgger-style data aggregation for the goal-conditioned policy.
//!
//! Play data shows the states the scripted skills visit; a closed-loop policy soon drifts off
//! them and has never seen how to recover. Each corrective episode re-creates the policy's own
//! situation and records the teleoperator finishing the job from there:
//!
//! 1. a task, a start that admits it (`symbolic::reset_states` + `skills::start_pose_for`) and a
//!    goal from a scripted execution that the task's detector accepts (the goal-reaching
//!    benchmark's setting, [`crate::goal_reaching`]);
//! 2. back at the start, the policy runs towards that goal for `k` steps, `k` uniform in
//!    `0..=`[`CorrectionConfig::max_policy_steps`] (its latent redrawn every
//!    [`CorrectionConfig::replan_every`] steps);
//! 3. from the state the policy left, the scripted skill of the task runs with play's action
//!    noise ([`run_skill_noisy`]); its steps are the episode, followed by a short pause, so the
//!    skill's end state is a row that relabeling can take as a goal.
//!
//! The policy's own steps are not recorded (they are not the teleoperator's actions). Episodes
//! are written as play data (`play.parquet` + `play.json`, the sidecar's `generator` holding
//! these settings and the policy's weights hash), so `belt train policy --data play,corrections`
//! pools them with the play stream. Episode `k` uses `ChaCha8(seed)` stream `k + 1` and a full
//! reset: the output does not depend on the thread count.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::Path;

use belt_learn::{Actor, PlaySidecar, PlayWriter, Policy};
use belt_playground::detect::detect;
use belt_playground::skills::{DEFAULT_MAX_STEPS, run_skill, run_skill_noisy, start_pose_for};
use belt_playground::symbolic::{self, SymState};
use belt_playground::task::Task;
use belt_playground::{Action, Playground, PlaygroundError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::goal_reaching::roll;
use crate::layout::play_meta;
use crate::resume::BatchStore;
use crate::{EvalError, Result};

/// Settings of [`record_corrections`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CorrectionConfig {
    /// Seed; episode `k` uses stream `k + 1`.
    pub seed: u64,
    /// Largest number of policy steps before the teleoperator takes over.
    pub max_policy_steps: usize,
    /// Redraw the policy's latent plan every this many steps (as the benchmark does).
    pub replan_every: usize,
    /// Action noise of the teleoperator, as in [`belt_playground::play::PlayConfig`].
    pub action_noise: f64,
    /// Step budget of the teleoperator's skill run.
    pub max_skill_steps: usize,
    /// Steps of the closing pause (gripper held still) after the skill.
    pub pause_steps: usize,
    /// Scripted executions tried per episode to obtain a goal the detector accepts.
    pub goal_tries: usize,
    /// Episodes simulated in memory before they are written (bounds memory).
    pub batch: usize,
}

impl Default for CorrectionConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            max_policy_steps: 96,
            replan_every: 32,
            action_noise: 0.15,
            max_skill_steps: DEFAULT_MAX_STEPS,
            pause_steps: 8,
            goal_tries: 5,
            batch: 1024,
        }
    }
}

/// Per task: corrections recorded and those the task's detector accepted (judged on the
/// teleoperator's steps from the policy's state).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CorrectionCounts {
    /// Episodes recorded for the task.
    pub episodes: u64,
    /// Of those, the ones whose skill run the task's detector accepted.
    pub succeeded: u64,
    /// Episodes where the policy had already done the task before the takeover.
    pub policy_done: u64,
}

/// What [`record_corrections`] produced.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CorrectionReport {
    /// Episodes written.
    pub episodes: usize,
    /// Rows written.
    pub rows: u64,
    /// Policy steps simulated before the takeovers (not recorded).
    pub policy_steps: u64,
    /// Episodes redrawn because the simulation became unstable.
    pub unstable_redraws: usize,
    /// Per task name.
    pub per_task: BTreeMap<String, CorrectionCounts>,
    /// Episodes read back from an interrupted earlier run's finished batches, not simulated
    /// again.
    #[serde(default)]
    pub resumed: usize,
}

/// One corrective episode as written: rows in `f32`, as the play data stores them (so a
/// batch saved for resuming reads back to the same bytes).
#[derive(serde::Serialize, serde::Deserialize)]
struct Episode {
    task: Task,
    states: Vec<[f32; belt_playground::layout::OBS_DIM]>,
    actions: Vec<[f32; belt_playground::env::ACTION_DIM]>,
    policy_steps: usize,
    succeeded: bool,
    policy_done: bool,
    redraws: usize,
}

fn to_f32(o: &[f64]) -> Vec<f32> {
    o.iter().map(|&v| v as f32).collect()
}

/// One corrective episode (retried from a new draw when the simulation turns unstable).
fn one_episode(
    env: &mut Playground,
    policy: &Policy,
    starts: &BTreeMap<Task, Vec<SymState>>,
    cfg: &CorrectionConfig,
    k: usize,
) -> Result<Episode> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(k as u64 + 1);
    let mut redraws = 0;
    loop {
        match try_episode(env, policy, starts, cfg, &mut rng)? {
            Some(mut ep) => {
                ep.redraws = redraws;
                return Ok(ep);
            }
            None => {
                redraws += 1;
                if redraws > 50 {
                    return Err(EvalError::Unstable {
                        what: format!("corrective episode {k}"),
                        tries: 50,
                    });
                }
            }
        }
    }
}

/// `None` when the simulation turned unstable (the caller redraws).
fn try_episode(
    env: &mut Playground,
    policy: &Policy,
    starts: &BTreeMap<Task, Vec<SymState>>,
    cfg: &CorrectionConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Option<Episode>> {
    let unstable = |e: PlaygroundError| -> Result<Option<Episode>> {
        match e {
            PlaygroundError::Unstable { .. } => Ok(None),
            e => Err(e.into()),
        }
    };
    let task = Task::ALL[rng.random_range(0..Task::ALL.len())];
    let admits = &starts[&task];
    // 1. start and scripted goal.
    let mut found = None;
    for _ in 0..cfg.goal_tries.max(1) {
        let s = admits[rng.random_range(0..admits.len())];
        let start = match env.reset_to_pose(&start_pose_for(&s, rng)) {
            Ok(o) => o,
            Err(e) => return unstable(e),
        };
        let saved = env.save();
        let scripted = match run_skill(env, task, rng, DEFAULT_MAX_STEPS) {
            Ok(o) => o,
            Err(e) => return unstable(e),
        };
        // The prefix heads for the segment's end state (for a button press, the released
        // state after it; the benchmark's goal is the last lit state, `goal_index`): any goal
        // of the task gives the policy states to take over from, and this one keeps the
        // shipped models' correction data reproducible.
        if detect(task, start.as_slice(), &scripted.states)
            && let Some(last) = scripted.states.last()
        {
            found = Some((start, saved, to_f32(last.as_slice())));
            break;
        }
    }
    let Some((start, saved, goal)) = found else {
        // No accepted goal from these starts: draw another task.
        return Ok(None);
    };
    // 2. the policy's prefix.
    if let Err(e) = env.restore(&saved) {
        return unstable(e);
    }
    let steps = rng.random_range(0..=cfg.max_policy_steps);
    let obs = to_f32(start.as_slice());
    let seen = roll(
        env,
        policy,
        Actor::new(),
        &obs,
        &goal,
        steps,
        cfg.replan_every,
        rng,
    )?;
    if !seen.stable {
        return Ok(None);
    }
    let policy_done = detect(task, start.as_slice(), &seen.states);
    // 3. the teleoperator takes over.
    let from = env.observation();
    let out = match run_skill_noisy(env, task, rng, cfg.max_skill_steps, cfg.action_noise) {
        Ok(o) => o,
        Err(e) => return unstable(e),
    };
    let succeeded = detect(task, from.as_slice(), &out.states);
    let mut states = Vec::with_capacity(out.steps + cfg.pause_steps + 1);
    let mut actions = Vec::with_capacity(out.steps + cfg.pause_steps + 1);
    let mut before = from;
    for (next, a) in out.states.iter().zip(&out.actions) {
        states.push(before.0.map(|v| v as f32));
        actions.push(a.to_array().map(|v| v as f32));
        before = *next;
    }
    let grip = out.actions.last().map_or(0.0, |a| a.gripper);
    let hold = Action {
        dpos: [0.0; 3],
        dyaw: 0.0,
        gripper: grip,
    };
    for _ in 0..cfg.pause_steps {
        states.push(before.0.map(|v| v as f32));
        actions.push(hold.to_array().map(|v| v as f32));
        before = match env.step(&hold) {
            Ok(o) => o,
            Err(e) => return unstable(e),
        };
    }
    // The last row: the episode's final state, still holding.
    states.push(before.0.map(|v| v as f32));
    actions.push(hold.to_array().map(|v| v as f32));
    Ok(Some(Episode {
        task,
        states,
        actions,
        policy_steps: steps,
        succeeded,
        policy_done,
        redraws: 0,
    }))
}

/// Records `count` corrective episodes of `policy` into `out_dir` as play data. Runs on
/// rayon, one environment per worker task; deterministic per seed. `progress(done, count)` is
/// called after every batch; returning [`ControlFlow::Break`] stops the recording with
/// [`EvalError::Interrupted`].
///
/// Resumable ([`crate::resume`]): finished batches are kept in `out_dir/partial` until the
/// folder is complete, and a rerun with the same arguments goes on from them, giving the same
/// bytes as an uninterrupted run ([`CorrectionReport::resumed`] counts the episodes read back).
pub fn record_corrections(
    policy: &Policy,
    count: usize,
    cfg: &CorrectionConfig,
    out_dir: &Path,
    progress: impl FnMut(usize, usize) -> ControlFlow<()>,
) -> Result<(PlaySidecar, CorrectionReport)> {
    if count == 0 {
        return Err(EvalError::Parameter {
            name: "episodes",
            value: "0".into(),
            accepted: "at least 1 corrective episode",
        });
    }
    if !(cfg.action_noise.is_finite() && cfg.action_noise >= 0.0) {
        return Err(EvalError::Parameter {
            name: "action_noise",
            value: cfg.action_noise.to_string(),
            accepted: "a finite fraction >= 0 of the step size",
        });
    }
    let layout = crate::layout::layout_info();
    if policy.config().layout.hash != layout.hash {
        return Err(belt_learn::LearnError::LayoutMismatch {
            path: out_dir.to_path_buf(),
            expected: layout.hash,
            actual: policy.config().layout.hash.clone(),
        }
        .into());
    }
    let starts: BTreeMap<Task, Vec<SymState>> = Task::ALL
        .into_iter()
        .map(|t| {
            let s: Vec<SymState> = symbolic::reset_states()
                .into_iter()
                .filter(|s| s.admits(t))
                .collect();
            if s.is_empty() {
                Err(EvalError::NoStart(t.name().to_string()))
            } else {
                Ok((t, s))
            }
        })
        .collect::<Result<_>>()?;
    let meta = belt_learn::PlayMeta {
        generator: Some(serde_json::json!({
            "kind": "corrective play",
            "settings": cfg,
            "policy": policy.config().weights_hash,
        })),
        ..play_meta(cfg.seed)
    };
    let job = serde_json::json!({
        "kind": "belt corrections",
        "settings": cfg,
        "policy": policy.config().weights_hash,
        "sampling": policy.config().sampling,
    });
    let store = BatchStore::open(out_dir, job, count, cfg.batch)?;
    let mut writer = PlayWriter::create(out_dir, meta)?;
    let mut report = CorrectionReport {
        resumed: store.saved(),
        ..CorrectionReport::default()
    };
    store.run(
        |env, k| one_episode(env, policy, &starts, cfg, k),
        |ep| {
            writer.begin_episode();
            for (s, a) in ep.states.iter().zip(&ep.actions) {
                writer.push_step(s, a)?;
            }
            report.rows += ep.states.len() as u64;
            report.policy_steps += ep.policy_steps as u64;
            report.unstable_redraws += ep.redraws;
            let c = report
                .per_task
                .entry(ep.task.name().to_string())
                .or_default();
            c.episodes += 1;
            c.succeeded += u64::from(ep.succeeded);
            c.policy_done += u64::from(ep.policy_done);
            Ok(())
        },
        progress,
    )?;
    report.episodes = count;
    let sidecar = writer.finish()?;
    store.finish()?;
    Ok((sidecar, report))
}
