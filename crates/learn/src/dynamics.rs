//! The learned world models of BELT (paper §3.3), trained with an L2 loss on the normalised
//! change of state:
//!
//! - **task model** `p(x_{t+T} | x_t, x_g, z, T)`: one jump over a whole edge. Input
//!   `[x_t, x_g, z, T / horizon_scale]` (states and `z` normalised), output `Δx = x_{t+T} − x_t`.
//!   Trained on D_π (policy rollouts, [`RolloutData`]): for rollout `(x_0, x_g, z, T)` the pairs
//!   `x_0 → x_t` for every `t` of [`DynamicsConfig::horizons`] with `t ≤ T`. The latent is drawn
//!   once per rollout (`belt_eval::rollouts`) and the policy sees only `(x_t, x_g, z)`, so a
//!   prefix of a rollout is itself a rollout of that length with the same goal and latent.
//! - **action model** `p(x_{t+1} | x_t, a_t)`: one control step. Input `[x_t, a_t]` (state
//!   normalised, action scaled from its bounds to `[-1, 1]`), output `Δx = x_{t+1} − x_t`;
//!   trained on the transitions of play data and D_π, rolled out recursively
//!   ([`ActionModel::rollout`], [`ActionModel::rollout_with`]).
//!
//! Both networks are ReLU MLPs `input → hidden^layers → state_dim`; the output is the change of
//! state in units of its training standard deviation. With [`DynamicsConfig::components`]
//! `K > 1` the output is instead a mixture of `K` such changes with their weights'
//! logits (`K·state_dim + K` entries), trained winner-takes-all (multiple-choice learning:
//! the component nearest the outcome is fitted, the weights learn which is nearest), and a
//! prediction is the most probable component's change:
//! an edge either does a thing or does not, where the mean of a bimodal outcome would be a
//! blend of partial progress that no rollout shows. Held-out data is split by episode (by
//! rollout for the task model), as for the TDC.
//!
//! Training follows [`crate::train_tdc`]: seeded initialisation, batch `k` drawn from
//! `ChaCha8(seed)` stream `k + 1`, checkpoints with the Adam moments (exact resume), a loss CSV,
//! a non-finite loss stops and keeps the last good checkpoint. Files: `task_model.safetensors` +
//! `task_model.json` or `action_model.safetensors` + `action_model.json`
//! ([`DynamicsCheckpointConfig`]: layout, data hash, weights hash). Tensors: `task.l{i}.w/b` or
//! `action.l{i}.w/b`, `norm.state_mean/std`, `norm.delta_mean/std` and (task model)
//! `norm.z_mean/std`. Inference runs on plain `f32` loops ([`TaskModel`], [`ActionModel`]).

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{Device, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, CheckpointMetrics, Interval, OPTIM_FILE, ResumeKey};
use crate::data::{LayoutInfo, PlayData, RolloutData, RolloutInfo};
use crate::error::{LearnError, Result, io_err};
use crate::model::{Mlp, Params, Source};
use crate::policy::{Layer, PlainMlp, read_f32};
use crate::relabel::split_episodes;
use crate::train::{
    Adam, CHECKPOINTS_DIR, Csv, LOSSES_CSV, Normalizer, TrainProgress, fmt_opt,
    make_device_ordinal, step_rng,
};
use crate::train_loop;

/// Version of the task- and action-model checkpoint format.
pub const DYNAMICS_FORMAT_VERSION: u32 = 1;
const CSV_HEADER: &str = "step,train_loss,val_loss,val_rmse,elapsed_s";
const VAL_SALT: u64 = 0xd1a0_7a1d_0000_0005;
/// Floor on the standard deviation of state and latent entries (as for the policy and TDC).
const STATE_STD_FLOOR: f32 = 1e-3;
/// Floor on the standard deviation of the change of state: one-step changes are millimetres.
const DELTA_STD_FLOOR: f32 = 1e-6;

/// Which of the two models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DynamicsKind {
    /// `p(x_{t+T} | x_t, x_g, z, T)`: the end state of an edge in one call.
    TaskModel,
    /// `p(x_{t+1} | x_t, a_t)`: one control step.
    ActionModel,
}

impl DynamicsKind {
    /// `(weights, config)` file names of a model folder.
    pub fn files(self) -> (&'static str, &'static str) {
        match self {
            Self::TaskModel => ("task_model.safetensors", "task_model.json"),
            Self::ActionModel => ("action_model.safetensors", "action_model.json"),
        }
    }

    /// Folder (under a training output folder) of the final model.
    pub fn dir_name(self) -> &'static str {
        match self {
            Self::TaskModel => "task-model",
            Self::ActionModel => "action-model",
        }
    }

    fn prefix(self) -> &'static str {
        match self {
            Self::TaskModel => "task",
            Self::ActionModel => "action",
        }
    }

    fn noun(self) -> &'static str {
        match self {
            Self::TaskModel => "task model",
            Self::ActionModel => "action model",
        }
    }
}

/// Training configuration of the task and action models (serde, TOML/JSON friendly; every field
/// has a default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicsConfig {
    /// Units per hidden layer.
    pub hidden: usize,
    /// Hidden layers.
    pub layers: usize,
    /// Mixture components of the predicted change of state: 1 (the default) is the L2
    /// regression; `K > 1` a `K`-component mixture whose most probable component is the
    /// prediction (module docs).
    pub components: usize,
    /// Samples per batch.
    pub batch: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Clip the global gradient norm to this (0 = off).
    pub grad_clip: f64,
    /// Task model: the prefix lengths `t` (control steps) taken from each rollout (`t ≤ T`).
    pub horizons: Vec<u32>,
    /// Task model: the duration feature is `T / horizon_scale`.
    pub horizon_scale: f32,
    /// Fraction of episodes (rollouts, for the task model) held out for validation.
    pub val_fraction: f64,
    /// Fixed validation batches evaluated at every evaluation.
    pub val_batches: usize,
    /// Evaluate (CSV row, validation loss) every this many steps.
    pub eval_every: usize,
    /// Write a checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Seed of every random stream.
    pub seed: u64,
    /// CUDA device ordinal (needs the `cuda` feature); `None` trains on CPU.
    pub cuda_device: Option<usize>,
    /// Test hook: pretend the loss is NaN at this step.
    #[doc(hidden)]
    #[serde(skip)]
    pub debug_nan_at_step: Option<usize>,
}

impl Default for DynamicsConfig {
    fn default() -> Self {
        Self {
            hidden: 256,
            layers: 2,
            components: 1,
            batch: 256,
            steps: 4_000,
            lr: 1e-3,
            grad_clip: 1.0,
            horizons: vec![32, 64, 96],
            horizon_scale: 96.0,
            val_fraction: 0.1,
            val_batches: 8,
            eval_every: 100,
            checkpoint_every: 500,
            seed: 0,
            cuda_device: None,
            debug_nan_at_step: None,
        }
    }
}

impl DynamicsConfig {
    fn resume_key(&self) -> DynamicsConfig {
        DynamicsConfig {
            steps: 0,
            eval_every: 0,
            checkpoint_every: 0,
            cuda_device: None,
            debug_nan_at_step: None,
            ..self.clone()
        }
    }

    fn validate(&self, kind: DynamicsKind) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(format!("{}: {m}", kind.noun())));
        checkpoint::run_settings!(self).check().or_else(bad)?;
        if self.hidden == 0 || self.layers == 0 || self.components == 0 {
            return bad("hidden, layers and components must be positive".into());
        }
        if kind == DynamicsKind::TaskModel {
            if self.horizons.is_empty() || self.horizons.contains(&0) {
                return bad(format!(
                    "horizons must be positive step counts, got {:?}",
                    self.horizons
                ));
            }
            if !(self.horizon_scale > 0.0 && self.horizon_scale.is_finite()) {
                return bad(format!(
                    "horizon_scale must be positive, got {}",
                    self.horizon_scale
                ));
            }
        }
        Ok(())
    }
}

/// Network sizes; stored in every checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DynamicsDims {
    /// Which model.
    pub kind: DynamicsKind,
    /// State entries (the output size).
    pub state_dim: usize,
    /// Latent plan entries (task model; 0 for the action model).
    pub latent_dim: usize,
    /// Action entries (action model; 0 for the task model).
    pub action_dim: usize,
    /// Units per hidden layer.
    pub hidden: usize,
    /// Hidden layers.
    pub layers: usize,
    /// Task model: the duration feature is `T / horizon_scale`.
    pub horizon_scale: f32,
    /// Mixture components of the output (1: a single change of state; absent in checkpoints
    /// written before mixtures, which are all 1).
    #[serde(default = "one")]
    pub components: usize,
}

fn one() -> usize {
    1
}

impl DynamicsDims {
    /// Size of the network's input: `2 S + Z + 1` (task model) or `S + A` (action model).
    pub fn input_dim(&self) -> usize {
        match self.kind {
            DynamicsKind::TaskModel => 2 * self.state_dim + self.latent_dim + 1,
            DynamicsKind::ActionModel => self.state_dim + self.action_dim,
        }
    }

    /// Size of the network's output: the change of state, or with `K > 1` components `K`
    /// changes then `K` logits of their weights.
    pub fn output_dim(&self) -> usize {
        match self.components {
            1 => self.state_dim,
            k => k * (self.state_dim + 1),
        }
    }

    fn sizes(&self) -> Vec<usize> {
        std::iter::once(self.input_dim())
            .chain(std::iter::repeat_n(self.hidden, self.layers))
            .chain(std::iter::once(self.output_dim()))
            .collect()
    }

    /// The predicted change (normalised) in a network output: the most probable component's.
    fn mode<'a>(&self, y: &'a [f32]) -> &'a [f32] {
        let (s, k) = (self.state_dim, self.components);
        if k == 1 {
            return &y[..s];
        }
        let logits = &y[k * s..k * s + k];
        let best = (0..k).fold(0, |b, i| if logits[i] > logits[b] { i } else { b });
        &y[best * s..(best + 1) * s]
    }

    fn validate(&self) -> Result<()> {
        let cond = match self.kind {
            DynamicsKind::TaskModel => self.horizon_scale > 0.0 && self.action_dim == 0,
            DynamicsKind::ActionModel => self.action_dim > 0 && self.latent_dim == 0,
        };
        if self.state_dim == 0
            || self.hidden == 0
            || self.layers == 0
            || self.components == 0
            || !cond
        {
            return Err(LearnError::Config(format!(
                "{} sizes are inconsistent: {self:?}",
                self.kind.noun()
            )));
        }
        crate::model::refuse_oversized(
            self.kind.noun(),
            self.parameters(),
            "hidden, layers or components",
        )
    }

    /// Weights and biases of the network these sizes make (counted without building the
    /// list of [`DynamicsDims::sizes`], in `u128`).
    fn parameters(&self) -> u128 {
        let w = |v: usize| v as u128;
        let (s, k) = (w(self.state_dim), w(self.components));
        let input = match self.kind {
            DynamicsKind::TaskModel => 2 * s + w(self.latent_dim) + 1,
            DynamicsKind::ActionModel => s + w(self.action_dim),
        };
        let output = if k == 1 { s } else { k.saturating_mul(s + 1) };
        crate::model::mlp_parameters(input, w(self.hidden), w(self.layers), output)
    }
}

/// Contents of `task_model.json` / `action_model.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DynamicsCheckpointConfig {
    /// Checkpoint format version.
    pub format_version: u32,
    /// Network sizes (and which model).
    pub dims: DynamicsDims,
    /// State layout the model was trained on.
    pub layout: LayoutInfo,
    /// Hashes of the training data files, in the order of the data folders, joined by `+`.
    pub data_hash: String,
    /// Environment version string of the (first) training data folder.
    pub env_version: String,
    /// Task model: weights hash of the policy whose rollouts (D_π) it models.
    pub policy_weights_hash: Option<String>,
    /// Action model: lower action bounds (actions are scaled from them to `[-1, 1]`).
    pub action_low: Vec<f32>,
    /// Action model: upper action bounds.
    pub action_high: Vec<f32>,
    /// The training configuration.
    pub train: DynamicsConfig,
    /// Optimiser steps done.
    pub step: usize,
    /// Metrics at that step.
    pub metrics: CheckpointMetrics,
    /// Validation RMSE of the predicted next state, in state units, at that step.
    pub val_rmse: Option<f32>,
    /// FNV-1a hash (16 hex digits) of the weights file.
    pub weights_hash: String,
}

/// Reads and parses the config file of a task- or action-model folder, checking its kind.
pub fn read_dynamics_config(dir: &Path, kind: DynamicsKind) -> Result<DynamicsCheckpointConfig> {
    let path = dir.join(kind.files().1);
    let text = crate::error::read_model_file(dir, kind.files().1, kind.noun())?;
    let cfg: DynamicsCheckpointConfig =
        serde_json::from_str(&text).map_err(|source| LearnError::Json {
            path: path.clone(),
            source,
        })?;
    if cfg.dims.kind != kind {
        return Err(LearnError::Config(format!(
            "{} holds a {}, not a {}",
            path.display(),
            cfg.dims.kind.noun(),
            kind.noun()
        )));
    }
    Ok(cfg)
}

// ---------------------------------------------------------------------------------------
// Shared input encoding (training and plain inference use the same code)
// ---------------------------------------------------------------------------------------

/// Normalisations of a model: states, latents (task model) and the change of state.
#[derive(Clone, Debug)]
struct Norms {
    state: Normalizer,
    z: Normalizer,
    delta: Normalizer,
}

const NORM_NAMES: [(&str, &str); 3] = [
    ("norm.state_mean", "norm.state_std"),
    ("norm.z_mean", "norm.z_std"),
    ("norm.delta_mean", "norm.delta_std"),
];

impl Norms {
    fn parts(&self) -> [&Normalizer; 3] {
        [&self.state, &self.z, &self.delta]
    }

    fn tensors(&self) -> Result<HashMap<String, Tensor>> {
        let mut out = HashMap::new();
        for ((m, s), n) in NORM_NAMES.iter().zip(self.parts()) {
            if n.mean.is_empty() {
                continue;
            }
            let len = n.mean.len();
            out.insert(
                m.to_string(),
                Tensor::from_vec(n.mean.clone(), len, &Device::Cpu)?,
            );
            out.insert(
                s.to_string(),
                Tensor::from_vec(n.std.clone(), len, &Device::Cpu)?,
            );
        }
        Ok(out)
    }

    fn read(st: &SafeTensors<'_>, dims: &DynamicsDims, path: &Path) -> Result<Self> {
        let lens = [dims.state_dim, dims.latent_dim, dims.state_dim];
        let mut parts = NORM_NAMES
            .iter()
            .zip(lens)
            .map(|((m, s), len)| -> Result<Normalizer> {
                if len == 0 {
                    return Ok(Normalizer::new(Vec::new(), Vec::new()));
                }
                let std = read_f32(st, s, &[len], path)?;
                if let Some(bad) = std.iter().find(|v| !(**v > 0.0 && v.is_finite())) {
                    return Err(LearnError::CorruptCheckpoint {
                        path: path.to_path_buf(),
                        reason: format!("tensor `{s}` holds {bad}, not a positive scale"),
                    });
                }
                Ok(Normalizer::new(read_f32(st, m, &[len], path)?, std))
            })
            .collect::<Result<Vec<_>>>()?
            .into_iter();
        let mut next = || parts.next().expect("three normalisers");
        Ok(Self {
            state: next(),
            z: next(),
            delta: next(),
        })
    }
}

/// Mean and standard deviation (floored at `floor`) of `dim`-entry rows.
fn moments<'a>(rows: impl Iterator<Item = &'a [f32]>, dim: usize, floor: f32) -> Normalizer {
    let mut acc = vec![(0f64, 0f64); dim];
    let mut n = 0f64;
    for row in rows {
        for ((s, q), &v) in acc.iter_mut().zip(row) {
            *s += f64::from(v);
            *q += f64::from(v) * f64::from(v);
        }
        n += 1.0;
    }
    let n = n.max(1.0);
    let (mean, std) = acc
        .iter()
        .map(|(s, q)| {
            let mu = s / n;
            let sd = (q / n - mu * mu).max(0.0).sqrt() as f32;
            (mu as f32, sd.max(floor))
        })
        .unzip();
    Normalizer::new(mean, std)
}

/// What an input row is made of besides the state.
enum Condition<'a> {
    /// Task model: goal, latent, duration.
    Task {
        goal: &'a [f32],
        z: &'a [f32],
        steps: u32,
    },
    /// Action model: the action.
    Action(&'a [f32]),
}

/// Everything needed to turn raw inputs into a network input row and back.
#[derive(Clone, Debug)]
struct Encoder {
    dims: DynamicsDims,
    norms: Norms,
    action_low: Vec<f32>,
    action_high: Vec<f32>,
}

impl Encoder {
    fn check(&self, what: &str, actual: usize, expected: usize) -> Result<()> {
        if actual != expected {
            return Err(LearnError::Shape {
                what: format!("{what} for the {}", self.dims.kind.noun()),
                expected: expected.to_string(),
                actual: actual.to_string(),
            });
        }
        Ok(())
    }

    /// Appends the network input for state `x` and condition `c` to `out`.
    fn encode(&self, x: &[f32], c: &Condition<'_>, out: &mut Vec<f32>) -> Result<()> {
        let d = &self.dims;
        self.check("state", x.len(), d.state_dim)?;
        self.norms.state.apply(x, out);
        match (d.kind, c) {
            (DynamicsKind::TaskModel, Condition::Task { goal, z, steps }) => {
                self.check("goal", goal.len(), d.state_dim)?;
                self.check("latent z", z.len(), d.latent_dim)?;
                self.norms.state.apply(goal, out);
                self.norms.z.apply(z, out);
                out.push(*steps as f32 / d.horizon_scale);
            }
            (DynamicsKind::ActionModel, Condition::Action(a)) => {
                self.check("action", a.len(), d.action_dim)?;
                out.extend(
                    a.iter()
                        .zip(self.action_low.iter().zip(&self.action_high))
                        .map(|(v, (lo, hi))| (2.0 * (v - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)),
                );
            }
            _ => {
                return Err(LearnError::Config(format!(
                    "wrong kind of input for the {}",
                    d.kind.noun()
                )));
            }
        }
        Ok(())
    }

    /// `out = x + Δ` with `Δ` the de-normalised network output `y`.
    fn decode(&self, x: &[f32], y: &[f32], out: &mut [f32]) {
        let n = &self.norms.delta;
        for ((o, xv), (yv, (m, s))) in out
            .iter_mut()
            .zip(x)
            .zip(y.iter().zip(n.mean.iter().zip(&n.std)))
        {
            *o = xv + m + s * yv;
        }
    }
}

// ---------------------------------------------------------------------------------------
// Training data
// ---------------------------------------------------------------------------------------

/// One training pair: rows `from → to` of data folder `folder`; `rollout` indexes the rollout
/// infos (task model).
#[derive(Clone, Copy, Debug)]
struct Item {
    folder: u32,
    from: u32,
    to: u32,
    rollout: u32,
}

struct Dataset {
    folders: Vec<PlayData>,
    infos: Vec<RolloutInfo>,
    train: Vec<Item>,
    val: Vec<Item>,
}

impl Dataset {
    fn condition(&self, it: &Item, kind: DynamicsKind) -> Condition<'_> {
        match kind {
            DynamicsKind::TaskModel => {
                let info = &self.infos[it.rollout as usize];
                Condition::Task {
                    goal: &info.goal,
                    z: &info.z,
                    steps: it.to - it.from,
                }
            }
            DynamicsKind::ActionModel => {
                Condition::Action(self.folders[it.folder as usize].action(it.from as usize))
            }
        }
    }

    fn state(&self, folder: u32, row: u32) -> &[f32] {
        self.folders[folder as usize].state(row as usize)
    }

    fn delta(&self, it: &Item) -> Vec<f32> {
        let (a, b) = (self.state(it.folder, it.from), self.state(it.folder, it.to));
        b.iter().zip(a).map(|(b, a)| b - a).collect()
    }

    fn fit_norms(&self, kind: DynamicsKind) -> Norms {
        let s = self.folders[0].state_dim();
        let z_dim = self.infos.first().map_or(0, |i| i.z.len());
        let starts = self.train.iter().map(|it| self.state(it.folder, it.from));
        let state = match kind {
            // The task model sees start states and goals.
            DynamicsKind::TaskModel => moments(
                starts.chain(
                    self.train
                        .iter()
                        .map(|it| &self.infos[it.rollout as usize].goal[..]),
                ),
                s,
                STATE_STD_FLOOR,
            ),
            DynamicsKind::ActionModel => moments(starts, s, STATE_STD_FLOOR),
        };
        let z = match kind {
            DynamicsKind::TaskModel => moments(
                self.train
                    .iter()
                    .map(|it| &self.infos[it.rollout as usize].z[..]),
                z_dim,
                STATE_STD_FLOOR,
            ),
            DynamicsKind::ActionModel => moments(std::iter::empty(), 0, STATE_STD_FLOOR),
        };
        let deltas: Vec<Vec<f32>> = self.train.iter().map(|it| self.delta(it)).collect();
        let delta = moments(deltas.iter().map(Vec::as_slice), s, DELTA_STD_FLOOR);
        Norms { state, z, delta }
    }

    fn batch(&self, enc: &Encoder, items: &[Item], dev: &Device) -> Result<(Tensor, Tensor)> {
        let (n, s) = (items.len(), enc.dims.state_dim);
        let mut x = Vec::with_capacity(n * enc.dims.input_dim());
        let mut y = Vec::with_capacity(n * s);
        for it in items {
            enc.encode(
                self.state(it.folder, it.from),
                &self.condition(it, enc.dims.kind),
                &mut x,
            )?;
            enc.norms.delta.apply(&self.delta(it), &mut y);
        }
        Ok((
            Tensor::from_vec(x, (n, enc.dims.input_dim()), dev)?,
            Tensor::from_vec(y, (n, s), dev)?,
        ))
    }
}

/// Rollout `e` split into the pairs `x_0 → x_t`, `t ∈ horizons`, `t ≤ T`.
fn rollout_items(data: &RolloutData, rollouts: &[usize], horizons: &[u32]) -> Vec<Item> {
    let mut out = Vec::new();
    for &e in rollouts {
        let (ep, info) = (&data.play.episodes[e], &data.infos[e]);
        for &t in horizons.iter().filter(|&&t| t <= info.horizon) {
            out.push(Item {
                folder: 0,
                from: ep.start as u32,
                to: (ep.start + t as usize) as u32,
                rollout: e as u32,
            });
        }
    }
    out
}

/// Every transition `r → r + 1` inside the given episodes of folder `d`.
fn transition_items(data: &PlayData, d: usize, episodes: &[usize]) -> Vec<Item> {
    episodes
        .iter()
        .flat_map(|&e| {
            let ep = data.episodes[e].clone();
            (ep.start..ep.end.saturating_sub(1)).map(move |r| Item {
                folder: d as u32,
                from: r as u32,
                to: r as u32 + 1,
                rollout: 0,
            })
        })
        .collect()
}

/// The held-out rollouts of a task model's training split (indices into `data`'s rollouts),
/// or `None` if `data` is not the model's training data.
pub fn task_model_held_out(
    config: &DynamicsCheckpointConfig,
    data: &RolloutData,
) -> Option<Vec<usize>> {
    (config.data_hash == rollout_data_hash(data)).then(|| {
        split_episodes(
            data.infos.len(),
            config.train.val_fraction,
            config.train.seed,
        )
        .1
    })
}

/// The held-out episodes of data folder number `d` (in training order) of an action model's
/// split.
pub fn action_model_held_out(
    config: &DynamicsCheckpointConfig,
    data: &PlayData,
    d: usize,
) -> Vec<usize> {
    split_episodes(
        data.episodes.len(),
        config.train.val_fraction,
        config.train.seed ^ d as u64,
    )
    .1
}

fn rollout_data_hash(data: &RolloutData) -> String {
    format!("{}+{}", data.play.sidecar.data_hash, data.sidecar.data_hash)
}

// ---------------------------------------------------------------------------------------
// Candle network and training
// ---------------------------------------------------------------------------------------

struct DeltaNet {
    params: Params,
    mlp: Mlp,
    components: usize,
}

impl DeltaNet {
    fn new(dims: &DynamicsDims, mut src: Source<'_>, dev: &Device) -> Result<Self> {
        dims.validate()?;
        let mut params = Params::default();
        let mlp = Mlp::new(
            &mut params,
            dims.kind.prefix(),
            &dims.sizes(),
            &mut src,
            dev,
        )?;
        Ok(Self {
            params,
            mlp,
            components: dims.components,
        })
    }

    fn tensors(&self) -> HashMap<String, Tensor> {
        self.params
            .vars
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect()
    }

    /// The training loss and the squared error of the prediction in state units, averaged over
    /// entries and rows. One component: the mean squared error in normalised units. `K > 1`:
    /// the nearest component's mean squared error plus the cross-entropy of the weights
    /// against which component was nearest; the error is the most probable component's.
    fn loss(&self, x: &Tensor, y: &Tensor, delta_std: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.mlp.forward(x)?;
        let (k, s) = (self.components, y.dim(1)?);
        if k == 1 {
            let err = (out - y)?;
            let mse = err.sqr()?.mean_all()?;
            let raw = err.broadcast_mul(delta_std)?.sqr()?.mean_all()?;
            return Ok((mse, raw));
        }
        let b = y.dim(0)?;
        let mu = out.narrow(1, 0, k * s)?.reshape((b, k, s))?;
        let logits = out.narrow(1, k * s, k)?;
        let err = mu.broadcast_sub(&y.unsqueeze(1)?)?;
        let d2 = err.sqr()?.mean(2)?;
        // Winner takes all: the nearest component learns the outcome, and the weights learn
        // which component is nearest.
        let nearest = d2.argmin_keepdim(1)?;
        let fit = d2.gather(&nearest, 1)?.mean_all()?;
        let log_w = candle_nn::ops::log_softmax(&logits, 1)?;
        let choice = log_w.gather(&nearest, 1)?.mean_all()?.neg()?;
        let pick = |idx: &Tensor| -> Result<Tensor> {
            let idx = idx.unsqueeze(2)?.broadcast_as((b, 1, s))?.contiguous()?;
            Ok(err.gather(&idx, 1)?.squeeze(1)?)
        };
        let mode_err = pick(&logits.argmax_keepdim(1)?)?;
        let raw = mode_err.broadcast_mul(delta_std)?.sqr()?.mean_all()?;
        Ok(((fit + choice)?, raw))
    }
}

/// Result of [`train_task_model`] / [`train_action_model`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DynamicsTrainReport {
    /// Which model.
    pub kind: DynamicsKind,
    /// Steps done in total.
    pub steps: usize,
    /// Step this run resumed from, if it resumed.
    pub resumed_from: Option<usize>,
    /// True if the progress callback asked to stop before `steps`.
    pub interrupted: bool,
    /// Training pairs (after the held-out split).
    pub train_pairs: usize,
    /// Held-out pairs.
    pub val_pairs: usize,
    /// Mean training loss (normalised MSE) over the last evaluation interval.
    pub final_train_loss: Option<f32>,
    /// Last validation loss (None without validation episodes).
    pub final_val_loss: Option<f32>,
    /// Last validation RMSE of the predicted state, in state units.
    pub final_val_rmse: Option<f32>,
    /// Wall time of this run, seconds.
    pub wall_s: f64,
    /// Samples per second in this run.
    pub samples_per_s: f64,
    /// Folder of the final model (`out_dir/task-model` or `out_dir/action-model`), or the last
    /// checkpoint if interrupted.
    pub model_dir: PathBuf,
}

/// Trains the task model on the D_π rollouts in `rollouts_dir` (from `belt rollouts`), writing
/// checkpoints under `out_dir/checkpoints`, `out_dir/losses.csv` and the final model in
/// `out_dir/task-model`. Resume, stop and NaN behaviour as [`crate::train_tdc`].
pub fn train_task_model(
    cfg: &DynamicsConfig,
    rollouts_dir: &Path,
    out_dir: &Path,
    progress: impl FnMut(&TrainProgress) -> ControlFlow<()>,
) -> Result<DynamicsTrainReport> {
    let kind = DynamicsKind::TaskModel;
    cfg.validate(kind)?;
    let data = RolloutData::load(rollouts_dir)?;
    let (train, val) = split_episodes(data.infos.len(), cfg.val_fraction, cfg.seed);
    let train_items = rollout_items(&data, &train, &cfg.horizons);
    if train_items.is_empty() {
        return Err(LearnError::Config(format!(
            "no rollout of {} is as long as a horizon in {:?}",
            rollouts_dir.display(),
            cfg.horizons
        )));
    }
    let meta = data.play.sidecar.meta.clone();
    let base = DynamicsCheckpointConfig {
        format_version: DYNAMICS_FORMAT_VERSION,
        dims: DynamicsDims {
            kind,
            state_dim: data.play.state_dim(),
            latent_dim: data.sidecar.latent_dim,
            action_dim: 0,
            hidden: cfg.hidden,
            layers: cfg.layers,
            horizon_scale: cfg.horizon_scale,
            components: cfg.components,
        },
        data_hash: rollout_data_hash(&data),
        layout: meta.layout,
        env_version: meta.env_version,
        policy_weights_hash: Some(data.sidecar.policy_weights_hash.clone()),
        action_low: Vec::new(),
        action_high: Vec::new(),
        train: cfg.clone(),
        step: 0,
        metrics: CheckpointMetrics::default(),
        val_rmse: None,
        weights_hash: String::new(),
    };
    let dataset = Dataset {
        val: rollout_items(&data, &val, &cfg.horizons),
        train: train_items,
        infos: data.infos,
        folders: vec![data.play],
    };
    train_dynamics(cfg, dataset, base, out_dir, progress)
}

/// Trains the action model on the transitions of `data_dirs` (play data and/or D_π rollout
/// folders, all with one layout and one action space), writing checkpoints under
/// `out_dir/checkpoints`, `out_dir/losses.csv` and the final model in `out_dir/action-model`.
/// Resume, stop and NaN behaviour as [`crate::train_tdc`].
pub fn train_action_model(
    cfg: &DynamicsConfig,
    data_dirs: &[&Path],
    out_dir: &Path,
    progress: impl FnMut(&TrainProgress) -> ControlFlow<()>,
) -> Result<DynamicsTrainReport> {
    let kind = DynamicsKind::ActionModel;
    cfg.validate(kind)?;
    let folders = PlayData::load_each(data_dirs, "action-model training", true)?;
    let meta = folders[0].sidecar.meta.clone();
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (d, data) in folders.iter().enumerate() {
        let (t, v) = split_episodes(data.episodes.len(), cfg.val_fraction, cfg.seed ^ d as u64);
        train.extend(transition_items(data, d, &t));
        val.extend(transition_items(data, d, &v));
    }
    if train.is_empty() {
        return Err(LearnError::Config(format!(
            "no transition in the training episodes of {}",
            data_dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let base = DynamicsCheckpointConfig {
        format_version: DYNAMICS_FORMAT_VERSION,
        dims: DynamicsDims {
            kind,
            state_dim: folders[0].state_dim(),
            latent_dim: 0,
            action_dim: folders[0].action_dim(),
            hidden: cfg.hidden,
            layers: cfg.layers,
            horizon_scale: cfg.horizon_scale,
            components: cfg.components,
        },
        data_hash: folders
            .iter()
            .map(|d| d.sidecar.data_hash.as_str())
            .collect::<Vec<_>>()
            .join("+"),
        layout: meta.layout,
        env_version: meta.env_version,
        policy_weights_hash: None,
        action_low: meta.action_low,
        action_high: meta.action_high,
        train: cfg.clone(),
        step: 0,
        metrics: CheckpointMetrics::default(),
        val_rmse: None,
        weights_hash: String::new(),
    };
    let dataset = Dataset {
        folders,
        infos: Vec::new(),
        train,
        val,
    };
    train_dynamics(cfg, dataset, base, out_dir, progress)
}

fn check_resume(
    dir: &Path,
    old: &DynamicsCheckpointConfig,
    new: &DynamicsCheckpointConfig,
) -> Result<()> {
    fn key(c: &DynamicsCheckpointConfig) -> ResumeKey<'_> {
        ResumeKey {
            layout_hash: &c.layout.hash,
            data_hash: &c.data_hash,
            dims: serde_json::to_string(&c.dims).unwrap_or_default(),
            train: serde_json::to_string(&c.train.resume_key()).unwrap_or_default(),
        }
    }
    let what = format!("{} training config", new.dims.kind.noun());
    checkpoint::check_resume_key(dir, &what, &key(old), &key(new))
}

/// Network, encoder and optimiser at the start of a run: resumed from the newest checkpoint
/// or freshly initialised.
struct Start {
    net: DeltaNet,
    enc: Encoder,
    adam: Adam,
    step: usize,
    prior_wall: f64,
    resumed_from: Option<PathBuf>,
    /// (train loss, validation loss, validation RMSE) recorded in the checkpoint resumed from.
    metrics: (Option<f32>, Option<f32>, Option<f32>),
    /// The training loss summed since the last evaluation, as the checkpoint recorded it.
    interval: Interval,
}

fn start_run(
    cfg: &DynamicsConfig,
    data: &Dataset,
    base: &DynamicsCheckpointConfig,
    ck_root: &Path,
    device: &Device,
) -> Result<Start> {
    let kind = base.dims.kind;
    let encoder = |norms| Encoder {
        dims: base.dims.clone(),
        norms,
        action_low: base.action_low.clone(),
        action_high: base.action_high.clone(),
    };
    let existing = checkpoint::list_checkpoints(ck_root)?;
    let Some((step, dir)) = existing.last() else {
        // `ck_root` is `<out>/checkpoints`; the final model goes beside it.
        let out_dir = ck_root.parent().unwrap_or(Path::new("."));
        checkpoint::refuse_fresh_start_over(out_dir, kind.dir_name(), kind.noun())?;
        let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let net = DeltaNet::new(&base.dims, Source::Init(&mut init_rng), device)?;
        let adam = Adam::new(&net.params.vars, cfg.lr)?;
        return Ok(Start {
            net,
            enc: encoder(data.fit_norms(kind)),
            adam,
            step: 0,
            prior_wall: 0.0,
            resumed_from: None,
            metrics: (None, None, None),
            interval: Interval::default(),
        });
    };
    let old = read_dynamics_config(dir, kind)?;
    check_resume(dir, &old, base)?;
    let (wfile, cfile) = kind.files();
    let wpath = dir.join(wfile);
    let bytes = checkpoint::read_hashed_bytes(&wpath, &old.weights_hash, cfile)?;
    let corrupt = |e: &dyn std::fmt::Display| LearnError::CorruptCheckpoint {
        path: wpath.clone(),
        reason: e.to_string(),
    };
    let map =
        candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| corrupt(&e))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| corrupt(&e))?;
    let net = DeltaNet::new(&base.dims, Source::Load(&map), device)?;
    let norms = Norms::read(&st, &base.dims, &wpath)?;
    let opt_path = dir.join(OPTIM_FILE);
    let opt_map = checkpoint::load_tensors(&opt_path)?;
    let mut adam = Adam::new(&net.params.vars, cfg.lr)?;
    adam.load(&net.params.vars, &opt_map, *step, &opt_path)?;
    tracing::info!(step, dir = %dir.display(), "resuming the {} from checkpoint", kind.noun());
    Ok(Start {
        net,
        enc: encoder(norms),
        adam,
        step: *step,
        prior_wall: old.metrics.wall_s,
        resumed_from: Some(dir.clone()),
        metrics: (old.metrics.train_loss, old.metrics.val_loss, old.val_rmse),
        interval: old.metrics.interval.resumed(1, dir)?,
    })
}

fn train_dynamics(
    cfg: &DynamicsConfig,
    data: Dataset,
    base: DynamicsCheckpointConfig,
    out_dir: &Path,
    progress: impl FnMut(&TrainProgress) -> ControlFlow<()>,
) -> Result<DynamicsTrainReport> {
    let kind = base.dims.kind;
    let start = Instant::now();
    let device = make_device_ordinal(cfg.cuda_device)?;
    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    let ck_root = out_dir.join(CHECKPOINTS_DIR);
    let Start {
        net,
        enc,
        adam,
        step: start_step,
        prior_wall,
        resumed_from,
        metrics: resumed_metrics,
        interval,
    } = start_run(cfg, &data, &base, &ck_root, &device)?;
    let checkpoints = checkpoint::Checkpoints::new(
        ck_root,
        (cfg.steps, cfg.eval_every, cfg.checkpoint_every),
        start_step,
        resumed_from.clone(),
    );
    let delta_std = Tensor::from_vec(enc.norms.delta.std.clone(), enc.dims.state_dim, &device)?;

    let val_batches: Vec<(Tensor, Tensor)> = if data.val.is_empty() {
        Vec::new()
    } else {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ VAL_SALT);
        (0..cfg.val_batches)
            .map(|_| {
                let items: Vec<Item> = (0..cfg.batch)
                    .map(|_| data.val[rng.random_range(0..data.val.len())])
                    .collect();
                data.batch(&enc, &items, &device)
            })
            .collect::<Result<_>>()?
    };
    let csv = Csv::open_with_header(out_dir.join(LOSSES_CSV), CSV_HEADER, start_step)?;
    let (train_pairs, val_pairs) = (data.train.len(), data.val.len());
    let mut trainee = DynamicsTrainee {
        cfg,
        data: &data,
        net,
        enc,
        adam,
        delta_std,
        val_batches: &val_batches,
        device: &device,
        base,
        // A run resumed at its last step reports (and rewrites the final model with) the
        // metrics of the checkpoint it resumed from.
        metrics: resumed_metrics,
    };
    let run = train_loop::Run {
        steps: cfg.steps,
        start_step,
        samples_per_step: cfg.batch,
        debug_nan_at_step: cfg.debug_nan_at_step,
        start,
        prior_wall,
        csv: &csv,
        model: (out_dir.join(kind.dir_name()), kind.files()),
    };
    let ended = train_loop::run(&mut trainee, run, checkpoints, interval, progress)?;
    let (final_train_loss, final_val_loss, final_val_rmse) = trainee.metrics;
    Ok(DynamicsTrainReport {
        kind,
        steps: ended.step,
        resumed_from: resumed_from.map(|_| start_step),
        interrupted: ended.interrupted,
        train_pairs,
        val_pairs,
        final_train_loss,
        final_val_loss,
        final_val_rmse,
        wall_s: ended.wall_s,
        samples_per_s: ended.samples_per_s(start_step, cfg.batch),
        model_dir: ended.model_dir,
    })
}

/// The task or action model's part of the training loop ([`train_loop::run`]).
struct DynamicsTrainee<'a> {
    cfg: &'a DynamicsConfig,
    data: &'a Dataset,
    net: DeltaNet,
    enc: Encoder,
    adam: Adam,
    /// The state change's scale, which the loss divides by.
    delta_std: Tensor,
    val_batches: &'a [(Tensor, Tensor)],
    device: &'a Device,
    /// The checkpoint configuration, its step and metrics set at each write.
    base: DynamicsCheckpointConfig,
    /// Training loss, validation loss and validation RMSE at the last evaluation.
    metrics: (Option<f32>, Option<f32>, Option<f32>),
}

impl train_loop::Trainee for DynamicsTrainee<'_> {
    type Loss = Tensor;

    fn loss(&mut self, step: usize) -> Result<(f32, Tensor)> {
        let mut rng = step_rng(self.cfg.seed, step);
        let train = &self.data.train;
        let items: Vec<Item> = (0..self.cfg.batch)
            .map(|_| train[rng.random_range(0..train.len())])
            .collect();
        let (x, y) = self.data.batch(&self.enc, &items, self.device)?;
        let (loss, _) = self.net.loss(&x, &y, &self.delta_std)?;
        Ok((loss.to_scalar::<f32>()?, loss))
    }

    fn update(&mut self, _step: usize, value: f32, loss: Tensor) -> Result<Vec<f64>> {
        let grads = loss.backward()?;
        self.adam
            .step(&self.net.params.vars, &grads, self.cfg.grad_clip)?;
        Ok(vec![f64::from(value)])
    }

    fn evaluate(&mut self, interval: &Interval) -> Result<(Option<f32>, String)> {
        self.metrics.0 = Some(interval.mean(0) as f32);
        let mut val_now = None;
        if !self.val_batches.is_empty() {
            let (mut vl, mut vr) = (0f64, 0f64);
            for (vx, vy) in self.val_batches {
                let (l, r) = self.net.loss(vx, vy, &self.delta_std)?;
                vl += f64::from(l.to_scalar::<f32>()?);
                vr += f64::from(r.to_scalar::<f32>()?);
            }
            let nv = self.val_batches.len() as f64;
            self.metrics.1 = Some((vl / nv) as f32);
            self.metrics.2 = Some((vr / nv).sqrt() as f32);
            val_now = self.metrics.1;
        }
        let (train, val, rmse) = self.metrics;
        let columns = format!("{},{},{}", fmt_opt(train), fmt_opt(val), fmt_opt(rmse));
        Ok((val_now, columns))
    }

    fn write(
        &mut self,
        dir: &Path,
        step: usize,
        wall_s: f64,
        interval: Option<&Interval>,
    ) -> Result<()> {
        let mut weights = self.net.tensors();
        weights.extend(self.enc.norms.tensors()?);
        self.base.step = step;
        self.base.metrics = CheckpointMetrics {
            train_loss: self.metrics.0,
            val_loss: self.metrics.1,
            wall_s,
            interval: interval.cloned().unwrap_or_default(),
        };
        self.base.val_rmse = self.metrics.2;
        let opt = interval.map(|_| self.adam.tensors(&self.net.params.vars));
        checkpoint::write_checkpoint_files(
            dir,
            self.base.dims.kind.files(),
            &mut self.base,
            |c, h| c.weights_hash = h,
            &weights,
            opt.as_ref(),
        )
    }
}

// ---------------------------------------------------------------------------------------
// Plain-f32 inference
// ---------------------------------------------------------------------------------------

/// The shared inference core: one MLP over an encoded input, the output de-normalised and
/// added to the state.
#[derive(Clone)]
struct Plain {
    config: DynamicsCheckpointConfig,
    dir: PathBuf,
    enc: Encoder,
    mlp: PlainMlp,
}

impl Plain {
    fn load(dir: &Path, kind: DynamicsKind) -> Result<Self> {
        let config = read_dynamics_config(dir, kind)?;
        config.dims.validate()?;
        let d = &config.dims;
        if kind == DynamicsKind::ActionModel
            && (config.action_low.len() != d.action_dim || config.action_high.len() != d.action_dim)
        {
            return Err(LearnError::Shape {
                what: format!("action bounds in {}", dir.join(kind.files().1).display()),
                expected: d.action_dim.to_string(),
                actual: format!(
                    "low {}, high {}",
                    config.action_low.len(),
                    config.action_high.len()
                ),
            });
        }
        let (wfile, cfile) = kind.files();
        let path = dir.join(wfile);
        let bytes = checkpoint::read_hashed_bytes(&path, &config.weights_hash, cfile)?;
        let st = SafeTensors::deserialize(&bytes).map_err(|e| LearnError::CorruptCheckpoint {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let layers = d
            .sizes()
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let name = format!("{}.l{i}", kind.prefix());
                Ok(Layer {
                    w: read_f32(&st, &format!("{name}.w"), &[w[1], w[0]], &path)?,
                    b: read_f32(&st, &format!("{name}.b"), &[w[1]], &path)?,
                    inp: w[0],
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let enc = Encoder {
            dims: d.clone(),
            norms: Norms::read(&st, d, &path)?,
            action_low: config.action_low.clone(),
            action_high: config.action_high.clone(),
        };
        Ok(Self {
            enc,
            mlp: PlainMlp { layers },
            dir: dir.to_path_buf(),
            config,
        })
    }

    fn load_for_layout(dir: &Path, kind: DynamicsKind, layout: &LayoutInfo) -> Result<Self> {
        let config = read_dynamics_config(dir, kind)?;
        if config.layout.hash != layout.hash {
            return Err(LearnError::LayoutMismatch {
                path: dir.to_path_buf(),
                expected: layout.hash.clone(),
                actual: config.layout.hash,
            });
        }
        Self::load(dir, kind)
    }

    fn predict(
        &self,
        x: &[f32],
        c: &Condition<'_>,
        scratch: &mut DynamicsScratch,
        out: &mut [f32],
    ) -> Result<()> {
        self.enc
            .check("output state", out.len(), self.enc.dims.state_dim)?;
        scratch.input.clear();
        self.enc.encode(x, c, &mut scratch.input)?;
        let w = self.mlp.width();
        scratch.a.resize(w, 0.0);
        scratch.b.resize(w, 0.0);
        let y = self
            .mlp
            .forward(&scratch.input, &mut scratch.a, &mut scratch.b);
        self.enc.decode(x, self.enc.dims.mode(y), out);
        Ok(())
    }
}

/// Reusable buffers for the `*_with` inference calls, so a hot loop does not allocate.
#[derive(Clone, Debug, Default)]
pub struct DynamicsScratch {
    input: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

/// The type, `Debug`, loading and accessors shared by [`TaskModel`] and [`ActionModel`].
macro_rules! plain_model {
    ($(#[$doc:meta])* $name:ident, $kind:expr, $files:literal) => {
        $(#[$doc])*
        #[derive(Clone)]
        pub struct $name {
            inner: Plain,
        }

        impl std::fmt::Debug for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct(stringify!($name))
                    .field("dir", &self.inner.dir)
                    .field("dims", &self.inner.config.dims)
                    .finish_non_exhaustive()
            }
        }

        impl $name {
            #[doc = concat!("Loads a model folder (", $files, ").")]
            pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
                Plain::load(dir.as_ref(), $kind).map(|inner| Self { inner })
            }

            #[doc = concat!("[`", stringify!($name), "::load`], failing with ")]
            /// [`LearnError::LayoutMismatch`] unless the model was trained on `layout` (same
            /// hash).
            pub fn load_for_layout(dir: impl AsRef<Path>, layout: &LayoutInfo) -> Result<Self> {
                Plain::load_for_layout(dir.as_ref(), $kind, layout).map(|inner| Self { inner })
            }

            /// The checkpoint's configuration (for a task model, `policy_weights_hash` names
            /// the policy it models).
            pub fn config(&self) -> &DynamicsCheckpointConfig {
                &self.inner.config
            }

            /// State entries expected.
            pub fn state_dim(&self) -> usize {
                self.inner.config.dims.state_dim
            }
        }
    };
}

plain_model!(
    /// A trained task model for inference: the end state of a policy rollout of `steps`
    /// control steps towards `goal` with latent plan `z`, in one call.
    TaskModel,
    DynamicsKind::TaskModel,
    "`task_model.json` + `task_model.safetensors`"
);

plain_model!(
    /// A trained action model for inference: the next state after one control step, applied
    /// recursively for a trajectory.
    ActionModel,
    DynamicsKind::ActionModel,
    "`action_model.json` + `action_model.safetensors`"
);

impl TaskModel {
    /// Latent entries expected.
    pub fn latent_dim(&self) -> usize {
        self.inner.config.dims.latent_dim
    }

    /// Writes the predicted state after `steps` control steps from `x` towards `goal` with
    /// latent `z` into `out` (`state_dim` entries). Errors name a wrong-sized input.
    pub fn predict(
        &self,
        x: &[f32],
        goal: &[f32],
        z: &[f32],
        steps: u32,
        out: &mut [f32],
    ) -> Result<()> {
        self.predict_with(x, goal, z, steps, &mut DynamicsScratch::default(), out)
    }

    /// [`TaskModel::predict`] with caller-owned scratch buffers (no allocation once warm).
    pub fn predict_with(
        &self,
        x: &[f32],
        goal: &[f32],
        z: &[f32],
        steps: u32,
        scratch: &mut DynamicsScratch,
        out: &mut [f32],
    ) -> Result<()> {
        let c = Condition::Task { goal, z, steps };
        self.inner.predict(x, &c, scratch, out)
    }

    /// [`TaskModel::predict`] for `n` rows: `xs`, `goals`, `out` are `n × state_dim`, `zs` is
    /// `n × latent_dim`, `steps` has `n` entries (row-major, one row per prediction).
    pub fn predict_batch(
        &self,
        xs: &[f32],
        goals: &[f32],
        zs: &[f32],
        steps: &[u32],
        out: &mut [f32],
    ) -> Result<()> {
        let (s, z) = (self.state_dim(), self.latent_dim());
        let n = steps.len();
        let e = &self.inner.enc;
        e.check("batched states (n × state_dim)", xs.len(), n * s)?;
        e.check("batched goals (n × state_dim)", goals.len(), n * s)?;
        e.check("batched latents (n × latent_dim)", zs.len(), n * z)?;
        e.check("batched output (n × state_dim)", out.len(), n * s)?;
        let mut scratch = DynamicsScratch::default();
        for (i, o) in out.chunks_exact_mut(s).enumerate() {
            let zi = &zs[i * z..(i + 1) * z];
            let (xi, gi) = (&xs[i * s..(i + 1) * s], &goals[i * s..(i + 1) * s]);
            self.predict_with(xi, gi, zi, steps[i], &mut scratch, o)?;
        }
        Ok(())
    }
}

impl ActionModel {
    /// Action entries expected.
    pub fn action_dim(&self) -> usize {
        self.inner.config.dims.action_dim
    }

    /// Writes the predicted next state after action `a` in state `x` into `out`.
    pub fn predict(&self, x: &[f32], a: &[f32], out: &mut [f32]) -> Result<()> {
        self.predict_with(x, a, &mut DynamicsScratch::default(), out)
    }

    /// [`ActionModel::predict`] with caller-owned scratch buffers.
    pub fn predict_with(
        &self,
        x: &[f32],
        a: &[f32],
        scratch: &mut DynamicsScratch,
        out: &mut [f32],
    ) -> Result<()> {
        self.inner.predict(x, &Condition::Action(a), scratch, out)
    }

    /// Applies the model recursively from `x0` to the recorded `actions` (`steps × action_dim`),
    /// writing every state after `x0` into `out` (`steps × state_dim`, the last row the end).
    pub fn rollout(&self, x0: &[f32], actions: &[f32], out: &mut [f32]) -> Result<()> {
        let a = self.action_dim();
        let e = &self.inner.enc;
        if a == 0 || actions.len() % a != 0 {
            return Err(LearnError::Shape {
                what: "rollout actions (steps × action_dim) for the action model".into(),
                expected: format!("a multiple of {a}"),
                actual: actions.len().to_string(),
            });
        }
        let steps = actions.len() / a;
        e.check(
            "rollout output (steps × state_dim)",
            out.len(),
            steps * self.state_dim(),
        )?;
        self.rollout_with(
            x0,
            steps,
            |t, _, act| {
                act.copy_from_slice(&actions[t * a..(t + 1) * a]);
                Ok(())
            },
            out,
        )
    }

    /// Rolls a closed-loop controller out through the model: at step `t` (from 0),
    /// `act(t, x_t, a)` writes the action for the predicted state `x_t` into `a`, and the model
    /// gives `x_{t+1}`. Every state after `x0` goes into `out` (`steps × state_dim`). States
    /// are not checked for finiteness (a diverging model shows as non-finite values).
    pub fn rollout_with(
        &self,
        x0: &[f32],
        steps: usize,
        mut act: impl FnMut(usize, &[f32], &mut [f32]) -> Result<()>,
        out: &mut [f32],
    ) -> Result<()> {
        let s = self.state_dim();
        let e = &self.inner.enc;
        e.check("rollout start state", x0.len(), s)?;
        e.check("rollout output (steps × state_dim)", out.len(), steps * s)?;
        let mut scratch = DynamicsScratch::default();
        let mut a = vec![0f32; self.action_dim()];
        let mut x = x0.to_vec();
        for (t, o) in out.chunks_exact_mut(s).enumerate() {
            act(t, &x, &mut a)?;
            self.predict_with(&x, &a, &mut scratch, o)?;
            x.copy_from_slice(o);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dynamics_models_parameter_count_is_its_networks_and_an_oversized_one_is_refused() {
        let dims = DynamicsDims {
            kind: DynamicsKind::TaskModel,
            state_dim: 7,
            latent_dim: 4,
            action_dim: 0,
            hidden: 16,
            layers: 2,
            horizon_scale: 96.0,
            components: 3,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let net = DeltaNet::new(&dims, Source::Init(&mut rng), &Device::Cpu).unwrap();
        let count: usize = net.params.vars.iter().map(|(_, v)| v.elem_count()).sum();
        assert_eq!(dims.parameters(), count as u128);
        let huge = DynamicsDims {
            layers: 1_000,
            hidden: 1_000,
            ..dims
        };
        let e = huge.validate().unwrap_err().to_string();
        assert!(e.contains("the task model network would have"), "{e}");
    }

    #[test]
    fn moments_floor_constant_entries() {
        let rows = [[1.0f32, 5.0], [3.0, 5.0]];
        let n = moments(rows.iter().map(|r| &r[..]), 2, 1e-3);
        assert_eq!(n.mean, vec![2.0, 5.0]);
        assert_eq!(n.std, vec![1.0, 1e-3]);
    }

    #[test]
    fn config_errors_name_the_field() {
        let e = DynamicsConfig {
            horizons: vec![],
            ..DynamicsConfig::default()
        }
        .validate(DynamicsKind::TaskModel)
        .unwrap_err();
        assert!(e.to_string().contains("horizons"), "{e}");
        DynamicsConfig {
            horizons: vec![],
            ..DynamicsConfig::default()
        }
        .validate(DynamicsKind::ActionModel)
        .unwrap();
    }
}
