//! D_π: rollouts of the trained policy in the simulator, for the TDC, the task model and
//! BELT's goal samples.
//!
//! Each rollout: a play row `r` drawn uniformly (among rows with at least
//! [`RolloutConfig::dt_min`] steps left in their episode), goal = play row `r + Δt` with
//! `Δt ∈ [dt_min, dt_max]` (clipped to the episode), latent `z` from the plan proposal, the
//! policy run for `T ∈` [`RolloutConfig::horizons`] steps. With probability
//! [`RolloutConfig::any_goal_fraction`] the goal is instead a play row drawn uniformly from the
//! whole stream, as BELT draws its goal samples (states from anywhere, unrelated to the node it
//! grows), so that the task model is trained on the queries the planner makes.
//!
//! **Start states.** Play data stores observations only, so the start is *re-simulated*: a
//! [`StartPose`] is derived from the play observation at `r` (grasp-centre position, yaw from
//! its (sin, cos), gripper opening, drawer, door, block position and orientation from its 6-D
//! rotation) and the scene is reset to it with `Playground::reset_to_pose`, which settles the
//! scene. Velocities are zero and buttons released after the reset, and a block held in the
//! air falls, so the recorded start state is the *observed state after that reset*, not the
//! play observation. When a pose is out of range or the reset is unstable, another play row is
//! drawn; after [`RolloutConfig::start_tries`] failures the rollout starts from a fresh
//! symbolic reset (`symbolic::reset_states` + `skills::start_pose_for`) with the same goal.
//! With probability [`RolloutConfig::reset_start_fraction`] (default 0; not in the paper) a
//! rollout starts from such a reset outright, as a chain's start is drawn.
//! A rollout that turns the simulation unstable is redrawn.
//!
//! Rollout `k` uses `ChaCha8(seed)` stream `k + 1` and a full reset, so the output does not
//! depend on the thread count or on which worker (one environment each) ran it.

use std::ops::ControlFlow;
use std::path::Path;

use belt_learn::{Actor, LearnError, PlayData, Policy, RolloutInfo, RolloutSidecar, RolloutWriter};
use belt_playground::layout::{OBS_DIM, idx};
use belt_playground::scene::{DOOR_TRAVEL, DRAWER_TRAVEL, EE_WORKSPACE, MAX_GRIPPER_OPENING};
use belt_playground::skills::start_pose_for;
use belt_playground::symbolic::{self, SymState};
use belt_playground::{Playground, PlaygroundError, StartPose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::PolicyStepper;
use crate::resume::BatchStore;
use crate::{EvalError, Result};

/// Settings of [`collect_rollouts_with`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RolloutConfig {
    /// Rollout lengths `T`, drawn uniformly.
    pub horizons: Vec<u32>,
    /// Smallest goal offset in the play stream.
    pub dt_min: usize,
    /// Largest goal offset in the play stream.
    pub dt_max: usize,
    /// Fraction of rollouts whose goal is any play row (drawn uniformly over the stream)
    /// instead of one `dt_min..=dt_max` steps ahead of the start. Default 0: with 0.5 the task
    /// model predicts fewer completions. Of its Chain-2 plans 16-19% replay (0-3% with the
    /// default), but it finds a sixth as many Chain-4 plans, and none of those replays
    /// (docs/results.md).
    pub any_goal_fraction: f64,
    /// Fraction of rollouts that start from a fresh symbolic reset (a reset state and a pose
    /// drawn for it, as a chain's start is) instead of a re-simulated play row; their goal is
    /// drawn as the others' are. Default 0 (not in the settings then, so records made before
    /// the option read the same).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub reset_start_fraction: f64,
    /// Seed; rollout `k` uses stream `k + 1`.
    pub seed: u64,
    /// Play rows tried for a re-simulated start before falling back to a fresh reset.
    pub start_tries: usize,
    /// Rollouts simulated in memory before they are written (bounds memory).
    pub batch: usize,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Default for RolloutConfig {
    fn default() -> Self {
        Self {
            horizons: vec![32, 64, 96],
            dt_min: 32,
            dt_max: 96,
            any_goal_fraction: 0.0,
            reset_start_fraction: 0.0,
            seed: 0,
            start_tries: 8,
            batch: 2048,
        }
    }
}

/// Summary of [`collect_rollouts`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RolloutReport {
    /// Rollouts written.
    pub rollouts: usize,
    /// Rows written (Σ (T + 1)).
    pub rows: u64,
    /// Rollouts that started from a fresh reset: drawn to ([`RolloutConfig::reset_start_fraction`]),
    /// or because no play row could be re-simulated.
    pub fresh_starts: usize,
    /// Rollouts redrawn because the simulation became unstable.
    pub unstable_redraws: usize,
    /// Rollouts read back from an interrupted earlier run's finished batches, not simulated
    /// again.
    #[serde(default)]
    pub resumed: usize,
}

/// A start pose approximating a playground observation (see the module docs); values are
/// clamped into the pose's ranges.
pub fn pose_from_observation(obs: &[f32]) -> Option<StartPose> {
    if obs.len() != OBS_DIM || obs.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let o = |i: usize| f64::from(obs[i]);
    let ee_pos =
        std::array::from_fn(|i| o(idx::EE_POS + i).clamp(EE_WORKSPACE[i][0], EE_WORKSPACE[i][1]));
    let ee_yaw = o(idx::EE_YAW_SIN).atan2(o(idx::EE_YAW_COS));
    let c1 = [
        o(idx::BLOCK_ROT6),
        o(idx::BLOCK_ROT6 + 1),
        o(idx::BLOCK_ROT6 + 2),
    ];
    let c2 = [
        o(idx::BLOCK_ROT6 + 3),
        o(idx::BLOCK_ROT6 + 4),
        o(idx::BLOCK_ROT6 + 5),
    ];
    Some(StartPose {
        ee_pos,
        ee_yaw,
        gripper_opening: o(idx::GRIPPER_OPENING).clamp(0.0, MAX_GRIPPER_OPENING),
        drawer_opening: o(idx::DRAWER).clamp(0.0, DRAWER_TRAVEL),
        door_position: o(idx::DOOR).clamp(0.0, DOOR_TRAVEL),
        block_pos: [
            o(idx::BLOCK_POS),
            o(idx::BLOCK_POS + 1),
            o(idx::BLOCK_POS + 2),
        ],
        block_quat: quat_from_columns(c1, c2),
    })
}

/// Unit quaternion (w, x, y, z) of the rotation whose first two matrix columns are `c1`, `c2`
/// (re-orthonormalised by Gram–Schmidt).
fn quat_from_columns(c1: [f64; 3], c2: [f64; 3]) -> [f64; 4] {
    let norm = |v: [f64; 3]| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
        [v[0] / n, v[1] / n, v[2] / n]
    };
    let x = norm(c1);
    let d = x[0] * c2[0] + x[1] * c2[1] + x[2] * c2[2];
    let y = norm([c2[0] - d * x[0], c2[1] - d * x[1], c2[2] - d * x[2]]);
    let z = [
        x[1] * y[2] - x[2] * y[1],
        x[2] * y[0] - x[0] * y[2],
        x[0] * y[1] - x[1] * y[0],
    ];
    // m[row][col] with columns x, y, z.
    let m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    q.map(|v| v / n)
}

fn to_f32(o: &[f64]) -> Vec<f32> {
    o.iter().map(|&v| v as f32).collect()
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Rollout {
    info: RolloutInfo,
    states: Vec<f32>,
    actions: Vec<f32>,
    fresh: bool,
    redraws: usize,
}

/// Rows `r` with at least `dt_min` rows after them in their episode, as (episode, r) ranges.
fn start_rows(play: &PlayData, dt_min: usize) -> Vec<std::ops::Range<usize>> {
    play.episodes
        .iter()
        .filter(|e| e.len() > dt_min)
        .map(|e| e.start..e.end - dt_min)
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn one_rollout(
    env: &mut Playground,
    policy: &Policy,
    play: &PlayData,
    starts: &[std::ops::Range<usize>],
    cum: &[usize],
    resets: &[SymState],
    cfg: &RolloutConfig,
    k: usize,
) -> Result<Rollout> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(k as u64 + 1);
    let total = *cum.last().unwrap_or(&0);
    let mut redraws = 0;
    loop {
        // Goal and (re-simulated) start.
        let mut fresh = false;
        let mut start_obs = None;
        let mut chosen = None;
        // No draw at 0, as for the goal below.
        let from_reset =
            cfg.reset_start_fraction > 0.0 && rng.random_bool(cfg.reset_start_fraction);
        for _ in 0..cfg.start_tries.max(1) {
            let u = rng.random_range(0..total);
            let e = cum.partition_point(|&c| c <= u);
            let r = starts[e].start + (u - if e == 0 { 0 } else { cum[e - 1] });
            let end = play
                .episodes
                .iter()
                .find(|ep| ep.contains(&r))
                .map_or(r + 1, |ep| ep.end);
            let dt = rng.random_range(cfg.dt_min..=cfg.dt_max).min(end - 1 - r);
            chosen = Some((r, r + dt));
            if from_reset {
                break;
            }
            if let Some(pose) = pose_from_observation(play.state(r)) {
                match env.reset_to_pose(&pose) {
                    Ok(o) => {
                        start_obs = Some(o);
                        break;
                    }
                    Err(
                        PlaygroundError::Unstable { .. } | PlaygroundError::StartOutOfRange { .. },
                    ) => {}
                    Err(e) => return Err(e.into()),
                }
            }
        }
        let (r, mut g) = chosen.unwrap_or((0, 0));
        // No draw at 0, so that setting reproduces the collections made before the option.
        if cfg.any_goal_fraction > 0.0 && rng.random_bool(cfg.any_goal_fraction) {
            g = rng.random_range(0..play.rows());
        }
        let start = match start_obs {
            Some(o) => o,
            None => {
                fresh = true;
                let s = resets[rng.random_range(0..resets.len())];
                env.reset_to_pose(&start_pose_for(&s, &mut rng))?
            }
        };
        let goal = play.state(g).to_vec();
        let horizon = cfg.horizons[rng.random_range(0..cfg.horizons.len())];
        let mut obs = to_f32(start.as_slice());
        let z = policy.sample_z(&obs, &goal, &mut rng)?;
        let (s, a) = (policy.state_dim(), policy.action_dim());
        let mut states = Vec::with_capacity((horizon as usize + 1) * s);
        let mut actions = Vec::with_capacity(horizon as usize * a);
        states.extend_from_slice(&obs);
        let mut stepper = PolicyStepper::new(policy, Actor::new());
        let mut unstable = false;
        for _ in 0..horizon {
            let Some(next) = stepper.step(env, policy, &obs, &goal, &z, &mut rng)? else {
                unstable = true;
                break;
            };
            obs = to_f32(next.as_slice());
            actions.extend_from_slice(&stepper.action);
            states.extend_from_slice(&obs);
        }
        if unstable {
            redraws += 1;
            if redraws > 16 {
                return Err(EvalError::Unstable {
                    what: format!("rollout {k}"),
                    tries: 16,
                });
            }
            continue;
        }
        return Ok(Rollout {
            info: RolloutInfo {
                play_row: r as u32,
                goal_row: g as u32,
                horizon,
                goal,
                z,
            },
            states,
            actions,
            fresh,
            redraws,
        });
    }
}

/// [`collect_rollouts_with`] with the default settings (`T ∈ {32, 64, 96}`,
/// `Δt ∈ [32, 96]`) and `seed`.
pub fn collect_rollouts(
    policy: &Policy,
    play_dir: &Path,
    count: usize,
    seed: u64,
    out_dir: &Path,
    progress: impl FnMut(usize, usize) -> ControlFlow<()>,
) -> Result<RolloutReport> {
    let cfg = RolloutConfig {
        seed,
        ..RolloutConfig::default()
    };
    collect_rollouts_with(policy, play_dir, count, &cfg, out_dir, progress)
}

/// Collects `count` D_π rollouts of `policy` from the play data in `play_dir` into `out_dir`
/// (a [`RolloutWriter`] folder: `play.parquet`/`play.json` readable as play data, plus
/// `rollouts.parquet`/`rollouts.json`). Runs on rayon, one environment per worker task;
/// deterministic per seed. `progress(done, count)` is called after every batch; returning
/// [`ControlFlow::Break`] stops the collection with [`crate::EvalError::Interrupted`].
///
/// Resumable ([`crate::resume`]): finished batches are kept in `out_dir/partial` until the
/// folder is complete, and a rerun with the same arguments goes on from them, giving the same
/// bytes as an uninterrupted run ([`RolloutReport::resumed`] counts the rollouts read back).
pub fn collect_rollouts_with(
    policy: &Policy,
    play_dir: &Path,
    count: usize,
    cfg: &RolloutConfig,
    out_dir: &Path,
    progress: impl FnMut(usize, usize) -> ControlFlow<()>,
) -> Result<RolloutReport> {
    let bad = |name: &'static str, value: String, accepted: &'static str| {
        Err(EvalError::Parameter {
            name,
            value,
            accepted,
        })
    };
    if count == 0 {
        return bad("count", "0".into(), "at least 1 rollout");
    }
    // The message below spells out belt_core::MAX_DURATION: keep them together.
    const _: () = assert!(belt_core::MAX_DURATION == 108_000);
    if cfg.horizons.is_empty()
        || cfg
            .horizons
            .iter()
            .any(|&h| h == 0 || h > belt_core::MAX_DURATION)
    {
        return bad(
            "rollout durations (horizons, --durations)",
            format!("{:?}", cfg.horizons),
            "a non-empty list of step counts from 1 to 108000",
        );
    }
    if cfg.dt_min == 0 || cfg.dt_min > cfg.dt_max {
        return bad(
            "goal steps ahead (dt_min..dt_max, --goal-min..--goal-max)",
            format!("{}..{}", cfg.dt_min, cfg.dt_max),
            "1 <= goal-min <= goal-max",
        );
    }
    for (name, f) in [
        ("any_goal_fraction", cfg.any_goal_fraction),
        ("reset_start_fraction", cfg.reset_start_fraction),
    ] {
        if !(0.0..=1.0).contains(&f) {
            return bad(name, f.to_string(), "a fraction in [0, 1]");
        }
    }
    let play = PlayData::load(play_dir)?;
    let layout = &play.sidecar.meta.layout;
    if layout.hash != policy.config().layout.hash {
        return Err(LearnError::LayoutMismatch {
            path: play_dir.to_path_buf(),
            expected: policy.config().layout.hash.clone(),
            actual: layout.hash.clone(),
        }
        .into());
    }
    if play.state_dim() != OBS_DIM {
        return bad(
            "play data state size",
            play.state_dim().to_string(),
            "the playground's 23-entry observation",
        );
    }
    let starts = start_rows(&play, cfg.dt_min);
    let mut cum = Vec::with_capacity(starts.len());
    let mut acc = 0;
    for s in &starts {
        acc += s.len();
        cum.push(acc);
    }
    if acc == 0 {
        let longest = play.episodes.iter().map(|e| e.len()).max().unwrap_or(0);
        return bad(
            "fewest goal steps ahead (dt_min, --goal-min)",
            format!(
                "{}, but the longest play episode of {} has {longest} steps",
                cfg.dt_min,
                play_dir.display()
            ),
            "fewer steps than the longest play episode has",
        );
    }
    let resets = symbolic::reset_states();
    let mut meta = play.sidecar.meta.clone();
    meta.seed = cfg.seed;
    let info = RolloutSidecar {
        format_version: 1,
        rollouts: 0,
        latent_dim: policy.latent_dim(),
        source_data_hash: play.sidecar.data_hash.clone(),
        policy_weights_hash: policy.config().weights_hash.clone(),
        seed: cfg.seed,
        start_mode: if cfg.reset_start_fraction > 0.0 {
            format!(
                "a fraction {} from a fresh symbolic reset; the rest re-simulated from the play \
                 observation via reset_to_pose, fresh symbolic reset as fallback",
                cfg.reset_start_fraction
            )
        } else {
            "re-simulated from the play observation via reset_to_pose; fresh symbolic reset as fallback".into()
        },
        any_goal_fraction: Some(cfg.any_goal_fraction),
        horizons: Some(cfg.horizons.clone()),
        goal_ahead: Some([cfg.dt_min, cfg.dt_max]),
        reset_start_fraction: (cfg.reset_start_fraction > 0.0).then_some(cfg.reset_start_fraction),
        data_hash: String::new(),
    };
    let job = serde_json::json!({
        "kind": "belt rollouts",
        "settings": cfg,
        "policy": policy.config().weights_hash,
        "sampling": policy.config().sampling,
        "play": play.sidecar.data_hash,
    });
    let store = BatchStore::open(out_dir, job, count, cfg.batch)?;
    let mut writer = RolloutWriter::create(out_dir, meta, info)?;
    let mut report = RolloutReport {
        rollouts: 0,
        rows: 0,
        fresh_starts: 0,
        unstable_redraws: 0,
        resumed: store.saved(),
    };
    store.run(
        |env, k| one_rollout(env, policy, &play, &starts, &cum, &resets, cfg, k),
        |r| {
            report.rows += u64::from(r.info.horizon) + 1;
            report.fresh_starts += usize::from(r.fresh);
            report.unstable_redraws += r.redraws;
            writer.push_rollout(r.info, &r.states, &r.actions)?;
            Ok(())
        },
        progress,
    )?;
    writer.finish()?;
    store.finish()?;
    report.rollouts = count;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_round_trips_through_rotation_columns() {
        // 90° about z: x axis -> y, y axis -> -x.
        let q = quat_from_columns([0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for (a, b) in q.iter().zip([h, 0.0, 0.0, h]) {
            assert!((a - b).abs() < 1e-9, "{q:?}");
        }
        let id = quat_from_columns([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        assert_eq!(id, [1.0, 0.0, 0.0, 0.0]);
        // 180° about x: the trace-negative branch.
        let q = quat_from_columns([1.0, 0.0, 0.0], [0.0, -1.0, 0.0]);
        assert!((q[1].abs() - 1.0).abs() < 1e-9, "{q:?}");
    }

    #[test]
    fn bad_observations_give_no_pose() {
        assert!(pose_from_observation(&[0.0; 5]).is_none());
        let mut o = [0.0f32; OBS_DIM];
        o[0] = f32::NAN;
        assert!(pose_from_observation(&o).is_none());
    }
}
