//! Training of Play-LMP / Play-GCBC on relabeled play windows.
//!
//! Every step draws its batch from `ChaCha8(seed)` on stream `step + 1`, and checkpoints
//! hold the Adam moments, so an interrupted run resumed from its last checkpoint produces the
//! same weights as an uninterrupted one (on CPU).

use std::collections::HashMap;
use std::io::Write;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{
    self, CHECKPOINT_VERSION, CheckpointConfig, CheckpointMetrics, Interval, OPTIM_FILE, ResumeKey,
    WEIGHTS_FILE,
};
use crate::data::PlayData;
use crate::error::{LearnError, Result, io_err};
use crate::model::{Arch, Batch, KlTerm, Model, ModelDims, Source};
use crate::relabel::{GoalMix, GoalMixer, Window, WindowSampler, split_episodes};
use crate::train_loop;

/// Training configuration (serde, TOML/JSON friendly; every field has a default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Policy type.
    pub arch: Arch,
    /// Units per hidden layer (decoder, prior, encoder head).
    pub hidden: usize,
    /// Hidden layers of the decoder and prior MLPs.
    pub layers: usize,
    /// Latent plan size (LMP).
    pub latent_dim: usize,
    /// Logistic components per action entry.
    pub mixtures: usize,
    /// Quantisation bins of the action head.
    pub bins: usize,
    /// One mixture component per action, shared by its entries (see
    /// [`ModelDims::shared_mixture`]).
    pub shared_mixture: bool,
    /// Actions per decoder call (action chunking, see [`ModelDims::chunk`]); 1 predicts one
    /// action per step.
    pub chunk: usize,
    /// Give the decoder the last step's state change (see [`ModelDims::history`]).
    pub history: bool,
    /// Give the decoder the goal's offset from the state (see [`ModelDims::goal_offset`]).
    pub goal_offset: bool,
    /// Relative inputs by state field name, `[a, b]` giving `x[a] - x[b]` (see
    /// [`ModelDims::offsets`]), e.g. `[["block_pos.x", "ee_pos.x"], ...]`.
    pub offsets: Vec<[String; 2]>,
    /// Channels of the plan-recognition convolutions (LMP).
    pub enc_channels: usize,
    /// Kernel size of the plan-recognition convolutions (LMP).
    pub enc_kernel: usize,
    /// Number of stride-2 plan-recognition convolutions (LMP).
    pub enc_convs: usize,
    /// Weight of the KL term (LMP).
    pub beta: f64,
    /// KL balancing (LMP; Hafner et al. 2021, used for play by HULC): the plan proposal is
    /// pulled towards the plan recogniser with weight `a` and the recogniser towards the
    /// proposal with `1 - a`, `0 < a < 1`. `None`: the plain KL, which moves both at once.
    pub kl_balance: Option<f64>,
    /// Free nats (LMP; Kingma et al. 2016, the batch-level form of Dreamer): the KL term is
    /// `beta * max(KL, free_nats)` on the batch's mean KL, so plan recognition may carry up to
    /// this many nats about the window without penalty, which keeps a decoder that could act
    /// without the latent (e.g. one started from a GCBC, `init_decoder`) from collapsing it.
    /// Below the floor only the recogniser's gradient stops: the plan proposal is still
    /// fitted to the recogniser, since the policy draws its plans from it at test time.
    /// 0 (the default): the plain KL.
    pub free_nats: f64,
    /// Fraction of each batch's windows (LMP) whose actions are reconstructed from a plan
    /// drawn from the plan proposal `p(z | x_0, x_g)` instead of the plan recogniser: the
    /// decoder then also learns to act on the plans it is given at test time, and the
    /// proposal is trained by the action loss through them as well as by the KL. Not in
    /// Learning from Play; the validation loss is computed the same way. 0 (the default):
    /// every plan from the recogniser.
    pub prior_fraction: f64,
    /// Goals that also differ in objects the window left alone, for a share of the windows
    /// (see [`GoalMix`]; not in Learning from Play). `None` (the default): every goal is the
    /// window's last state.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_mix: Option<GoalMix>,
    /// Shortest relabeled window.
    pub window_min: usize,
    /// Longest relabeled window.
    pub window_max: usize,
    /// Windows per batch.
    pub batch: usize,
    /// Decoder samples drawn per window (time steps where the action is reconstructed).
    pub steps_per_window: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Cosine decay of the learning rate from `lr` at step 0 to this at the last step
    /// (`steps`); `None` keeps `lr` throughout.
    pub lr_final: Option<f64>,
    /// Polyak averaging: the policy written at the end holds an exponential moving average of
    /// the weights with this decay per step (warmed up as `min(decay, (1 + t) / (10 + t))`),
    /// instead of the last step's weights. Checkpoints keep the raw weights for resuming and
    /// the average beside the optimiser state. `None`: the last step's weights.
    pub ema: Option<f64>,
    /// Start the decoder from this trained Play-GCBC (a policy folder, e.g.
    /// `models/policy-gcbc`) instead of from the seed: its weights for the state and goal
    /// inputs, hidden layers and action head are copied and its state normaliser is used.
    /// For a Play-LMP the latent's input weights start at zero (so training starts from the
    /// GCBC's actions; the latent's weights still get gradients) and plan recognition and
    /// proposal start fresh; for a Play-GCBC the whole policy starts from the old one (a
    /// second training phase, e.g. with a decaying learning rate; the optimiser and the
    /// weight average start afresh). The GCBC must have the same sizes and options (or fewer
    /// hidden units: the decoder is then widened from it and computes the same actions at
    /// the start) and have been trained on this run's data or on its first folders (a second
    /// phase may add a corrective round; the validation split is drawn over all of this
    /// run's episodes, so with added folders some validation episodes were the init's
    /// training episodes). `None`: everything from the seed.
    pub init_decoder: Option<PathBuf>,
    /// Clip the global gradient norm to this (0 = off).
    pub grad_clip: f64,
    /// Fraction of episodes held out for validation.
    pub val_fraction: f64,
    /// Fixed validation batches evaluated at every evaluation.
    pub val_batches: usize,
    /// Evaluate (CSV row, validation loss) every this many steps.
    pub eval_every: usize,
    /// Write a checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Seed of every random stream.
    pub seed: u64,
    /// Action bounds override; `None` takes the data sidecar's.
    pub action_low: Option<Vec<f32>>,
    /// Upper action bounds override.
    pub action_high: Option<Vec<f32>>,
    /// CUDA device ordinal (needs the `cuda` feature); `None` trains on CPU.
    pub cuda_device: Option<usize>,
    /// Test hook: make the loss NaN at this step.
    #[doc(hidden)]
    #[serde(skip)]
    pub debug_nan_at_step: Option<usize>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            arch: Arch::Lmp,
            hidden: 256,
            layers: 2,
            latent_dim: 16,
            mixtures: 5,
            bins: 256,
            shared_mixture: false,
            chunk: 1,
            history: false,
            goal_offset: false,
            offsets: Vec::new(),
            enc_channels: 128,
            enc_kernel: 5,
            enc_convs: 2,
            beta: 0.01,
            kl_balance: None,
            free_nats: 0.0,
            prior_fraction: 0.0,
            goal_mix: None,
            window_min: 32,
            window_max: 64,
            batch: 64,
            steps_per_window: 8,
            steps: 20_000,
            lr: 1e-3,
            lr_final: None,
            ema: None,
            init_decoder: None,
            grad_clip: 1.0,
            val_fraction: 0.1,
            val_batches: 8,
            eval_every: 250,
            checkpoint_every: 1_000,
            seed: 0,
            action_low: None,
            action_high: None,
            cuda_device: None,
            debug_nan_at_step: None,
        }
    }
}

impl TrainConfig {
    fn kl_term(&self) -> KlTerm {
        KlTerm {
            beta: self.beta,
            balance: self.kl_balance,
            free_nats: self.free_nats,
            prior_fraction: self.prior_fraction,
        }
    }

    /// The network sizes this configuration gives for data whose state fields are called
    /// `names`; an offset naming a field the layout lacks is an error.
    pub fn dims(&self, names: &[String], action_dim: usize) -> Result<ModelDims> {
        let find = |n: &String| crate::relabel::field_index(names, n, "offset field");
        let offsets = self
            .offsets
            .iter()
            .map(|[a, b]| Ok([find(a)?, find(b)?]))
            .collect::<Result<Vec<_>>>()?;
        let state_dim = names.len();
        Ok(ModelDims {
            arch: self.arch,
            state_dim,
            action_dim,
            hidden: self.hidden,
            layers: self.layers,
            latent_dim: if self.arch == Arch::Lmp {
                self.latent_dim
            } else {
                0
            },
            mixtures: self.mixtures,
            bins: self.bins,
            shared_mixture: self.shared_mixture,
            chunk: self.chunk,
            history: self.history,
            goal_offset: self.goal_offset,
            offsets,
            enc_channels: self.enc_channels,
            enc_kernel: self.enc_kernel,
            enc_convs: self.enc_convs,
        })
    }

    /// The fields that must match for a run to resume another: everything except the step
    /// count, the reporting and checkpoint intervals and the device.
    fn resume_key(&self) -> TrainConfig {
        TrainConfig {
            steps: 0,
            eval_every: 0,
            checkpoint_every: 0,
            cuda_device: None,
            debug_nan_at_step: None,
            ..self.clone()
        }
    }

    fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(m));
        checkpoint::run_settings!(self).check().or_else(bad)?;
        if self.steps_per_window == 0 {
            return bad("steps_per_window must be positive".into());
        }
        if self.chunk == 0 || self.chunk >= self.window_min {
            return bad(format!(
                "chunk must be in 1..window_min ({}), got {}",
                self.window_min, self.chunk
            ));
        }
        if let Some(f) = self.lr_final
            && !(f >= 0.0 && f <= self.lr)
        {
            return bad(format!(
                "lr_final must be in [0, lr = {}], got {f}",
                self.lr
            ));
        }
        if let Some(d) = self.ema
            && !(d > 0.0 && d < 1.0)
        {
            return bad(format!(
                "ema must be a decay in (0, 1), e.g. 0.999, got {d}"
            ));
        }
        if !(self.beta >= 0.0 && self.beta.is_finite()) {
            return bad(format!("beta must be >= 0, got {}", self.beta));
        }
        if let Some(a) = self.kl_balance
            && !(a > 0.0 && a < 1.0)
        {
            return bad(format!("kl_balance must be in (0, 1), got {a}"));
        }
        if !(self.free_nats >= 0.0 && self.free_nats.is_finite()) {
            return bad(format!(
                "free_nats must be a finite number of nats >= 0, got {}",
                self.free_nats
            ));
        }
        if !(0.0..=1.0).contains(&self.prior_fraction) {
            return bad(format!(
                "prior_fraction must be a fraction of the batch's windows in [0, 1], got {}",
                self.prior_fraction
            ));
        }
        if self.prior_fraction > 0.0 && self.arch != Arch::Lmp {
            return bad(format!(
                "prior_fraction {} applies to the Play-LMP's latent plans; arch {:?} has none",
                self.prior_fraction, self.arch
            ));
        }
        Ok(())
    }
}

/// What the progress callback sees after every step.
#[derive(Clone, Debug)]
pub struct TrainProgress {
    /// Steps done.
    pub step: usize,
    /// Total steps of the run.
    pub steps: usize,
    /// This step's loss.
    pub loss: f32,
    /// Validation loss, on evaluation steps only.
    pub val_loss: Option<f32>,
    /// Wall time of this run so far (excluding earlier, resumed runs).
    pub elapsed_s: f64,
    /// Decoder samples per second in this run.
    pub samples_per_s: f64,
}

/// Result of [`train_policy`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Steps done in total.
    pub steps: usize,
    /// Step this run resumed from, if it resumed.
    pub resumed_from: Option<usize>,
    /// True if the progress callback asked to stop before `steps`.
    pub interrupted: bool,
    /// Mean training loss over the last evaluation interval.
    pub final_train_loss: Option<f32>,
    /// Last validation loss (None without validation episodes).
    pub final_val_loss: Option<f32>,
    /// Wall time of this run, seconds.
    pub wall_s: f64,
    /// Wall time of all runs of this output folder, seconds.
    pub total_wall_s: f64,
    /// Decoder samples per second in this run.
    pub samples_per_s: f64,
    /// Folder of the final policy (`out_dir/policy`), or the last checkpoint if interrupted.
    pub policy_dir: PathBuf,
}

/// Folder (under `out_dir`) of the training checkpoints.
pub const CHECKPOINTS_DIR: &str = "checkpoints";
/// Folder (under `out_dir`) of the final policy.
pub const POLICY_DIR: &str = "policy";
/// CSV of losses (under `out_dir`).
pub const LOSSES_CSV: &str = "losses.csv";
/// Checkpoint tensor holding [`Normalizer::delta_std`].
pub(crate) const DELTA_STD_TENSOR: &str = "norm.delta_std";
/// Fraction of training rows whose state change is zeroed, as at a rollout's first step
/// (a rollout started from a moving state, e.g. a planner's tree node, sees no change first).
const HISTORY_DROPOUT: f32 = 0.05;
const CSV_HEADER: &str = "step,train_loss,train_nll,train_kl,val_loss,elapsed_s";
const VAL_SALT: u64 = 0x7a1d_a7e0_0000_0002;
// The stream of `goal_mix`'s draws, apart from the batch's own.
const MIX_SALT: u64 = 0x90a1_3113_0000_0003;

/// State normalisation fitted on the training episodes.
#[derive(Clone, Debug)]
pub(crate) struct Normalizer {
    pub(crate) mean: Vec<f32>,
    pub(crate) std: Vec<f32>,
    /// Spread of one step's state change per entry (policies with a history or goal-offset
    /// input only).
    pub(crate) delta_std: Option<Vec<f32>>,
}

/// Normalised state changes are clipped to this magnitude: a light switching, whose change is
/// rare, stays a strong but bounded signal.
pub(crate) const DELTA_CLIP: f32 = 10.0;

/// Writes the normalised, clipped state change `(cur - prev) / delta_std` to `out`.
pub(crate) fn push_delta(cur: &[f32], prev: &[f32], delta_std: &[f32], out: &mut Vec<f32>) {
    out.extend(
        cur.iter()
            .zip(prev)
            .zip(delta_std)
            .map(|((c, p), s)| ((c - p) / s).clamp(-DELTA_CLIP, DELTA_CLIP)),
    );
}

/// Writes the relative inputs of [`ModelDims::offsets`]: `(x[a] - x[b]) / delta_std[b]` per
/// pair, clipped as [`push_delta`] clips.
pub(crate) fn push_offsets(x: &[f32], pairs: &[[usize; 2]], delta_std: &[f32], out: &mut Vec<f32>) {
    out.extend(
        pairs
            .iter()
            .map(|&[a, b]| ((x[a] - x[b]) / delta_std[b]).clamp(-DELTA_CLIP, DELTA_CLIP)),
    );
}

impl Normalizer {
    /// A state normaliser (no state-change spread).
    pub(crate) fn new(mean: Vec<f32>, std: Vec<f32>) -> Self {
        Self {
            mean,
            std,
            delta_std: None,
        }
    }

    pub(crate) fn fit(data: &PlayData, episodes: &[usize]) -> Self {
        let s = data.state_dim();
        let mut sum = vec![0f64; s];
        let mut sq = vec![0f64; s];
        let mut n = 0f64;
        for &e in episodes {
            for r in data.episodes[e].clone() {
                for (j, &v) in data.state(r).iter().enumerate() {
                    sum[j] += f64::from(v);
                    sq[j] += f64::from(v) * f64::from(v);
                }
                n += 1.0;
            }
        }
        let n = n.max(1.0);
        let mean: Vec<f32> = sum.iter().map(|v| (v / n) as f32).collect();
        // A floor keeps constant entries (flags, fixed bodies) from exploding.
        let std = sum
            .iter()
            .zip(&sq)
            .map(|(m, q)| {
                let mu = m / n;
                ((q / n - mu * mu).max(0.0).sqrt() as f32).max(1e-3)
            })
            .collect();
        Self::new(mean, std)
    }

    /// Also fits the spread of one step's state change (root mean square over consecutive
    /// rows of the same episode, floored like the state's).
    pub(crate) fn with_deltas(mut self, data: &PlayData, episodes: &[usize]) -> Self {
        let s = data.state_dim();
        let mut sq = vec![0f64; s];
        let mut n = 0f64;
        for &e in episodes {
            let rows = data.episodes[e].clone();
            for r in rows.start + 1..rows.end {
                let (cur, prev) = (data.state(r), data.state(r - 1));
                for j in 0..s {
                    let d = f64::from(cur[j]) - f64::from(prev[j]);
                    sq[j] += d * d;
                }
                n += 1.0;
            }
        }
        let n = n.max(1.0);
        self.delta_std = Some(
            sq.iter()
                .map(|q| ((q / n).sqrt() as f32).max(1e-4))
                .collect(),
        );
        self
    }

    pub(crate) fn apply(&self, x: &[f32], out: &mut Vec<f32>) {
        out.extend(
            x.iter()
                .zip(self.mean.iter().zip(&self.std))
                .map(|(v, (m, s))| (v - m) / s),
        );
    }

    pub(crate) fn tensors(&self) -> Result<Vec<(String, Tensor)>> {
        let s = self.mean.len();
        let mut out = vec![
            (
                "norm.state_mean".to_string(),
                Tensor::from_vec(self.mean.clone(), s, &Device::Cpu)?,
            ),
            (
                "norm.state_std".to_string(),
                Tensor::from_vec(self.std.clone(), s, &Device::Cpu)?,
            ),
        ];
        if let Some(d) = &self.delta_std {
            out.push((
                DELTA_STD_TENSOR.to_string(),
                Tensor::from_vec(d.clone(), s, &Device::Cpu)?,
            ));
        }
        Ok(out)
    }

    pub(crate) fn from_tensors(
        map: &HashMap<String, Tensor>,
        s: usize,
        path: &Path,
    ) -> Result<Self> {
        let get = |name: &str| -> Result<Vec<f32>> {
            let t = map.get(name).ok_or_else(|| LearnError::CorruptCheckpoint {
                path: path.to_path_buf(),
                reason: format!("tensor `{name}` is missing"),
            })?;
            let v = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
            if v.len() != s {
                return Err(LearnError::Shape {
                    what: format!("tensor `{name}` in {}", path.display()),
                    expected: s.to_string(),
                    actual: v.len().to_string(),
                });
            }
            Ok(v)
        };
        Ok(Self {
            mean: get("norm.state_mean")?,
            std: get("norm.state_std")?,
            delta_std: if map.contains_key(DELTA_STD_TENSOR) {
                Some(get(DELTA_STD_TENSOR)?)
            } else {
                None
            },
        })
    }
}

/// Maps actions between their bounds and the head's `[-1, 1]`.
#[derive(Clone, Debug)]
pub(crate) struct ActionScale {
    pub(crate) low: Vec<f32>,
    pub(crate) high: Vec<f32>,
}

impl ActionScale {
    fn to_unit(&self, a: &[f32], out: &mut Vec<f32>) {
        out.extend(
            a.iter()
                .zip(self.low.iter().zip(&self.high))
                .map(|(v, (lo, hi))| (2.0 * (v - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)),
        );
    }
}

/// Minimal Adam with state we can checkpoint (candle-nn's optimiser does not expose it).
pub(crate) struct Adam {
    lr: f64,
    t: usize,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const ADAM_EPS: f64 = 1e-8;

impl Adam {
    pub(crate) fn new(vars: &[(String, Var)], lr: f64) -> Result<Self> {
        let m = vars
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let v = m.clone();
        Ok(Self { lr, t: 0, m, v })
    }

    pub(crate) fn step(
        &mut self,
        vars: &[(String, Var)],
        grads: &candle_core::backprop::GradStore,
        clip: f64,
    ) -> Result<()> {
        let gs: Vec<Option<&Tensor>> = vars.iter().map(|(_, v)| grads.get(v)).collect();
        let mut scale = 1.0;
        if clip > 0.0 {
            let mut sq = 0f64;
            for g in gs.iter().flatten() {
                sq += f64::from(g.sqr()?.sum_all()?.to_scalar::<f32>()?);
            }
            let norm = sq.sqrt();
            if norm > clip {
                scale = clip / norm;
            }
        }
        self.t += 1;
        let bc1 = 1.0 - BETA1.powi(self.t as i32);
        let bc2 = 1.0 - BETA2.powi(self.t as i32);
        for (i, ((_, var), g)) in vars.iter().zip(gs).enumerate() {
            let Some(g) = g else { continue };
            let g = g.affine(scale, 0.0)?;
            let m = ((&self.m[i] * BETA1)? + (&g * (1.0 - BETA1))?)?;
            let v = ((&self.v[i] * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?;
            let denom = (v.affine(1.0 / bc2, 0.0)?.sqrt()? + ADAM_EPS)?;
            let update = (m.affine(self.lr / bc1, 0.0)? / denom)?;
            var.set(&(var.as_tensor() - update)?)?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(())
    }

    pub(crate) fn tensors(&self, vars: &[(String, Var)]) -> HashMap<String, Tensor> {
        let mut out = HashMap::new();
        for (i, (name, _)) in vars.iter().enumerate() {
            out.insert(format!("m.{name}"), self.m[i].clone());
            out.insert(format!("v.{name}"), self.v[i].clone());
        }
        out
    }

    pub(crate) fn load(
        &mut self,
        vars: &[(String, Var)],
        map: &HashMap<String, Tensor>,
        t: usize,
        path: &Path,
    ) -> Result<()> {
        for (i, (name, var)) in vars.iter().enumerate() {
            for (prefix, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                *slot = tensor_like(
                    map,
                    &format!("{prefix}.{name}"),
                    var,
                    path,
                    "optimiser tensor",
                )?;
            }
        }
        self.t = t;
        Ok(())
    }
}

/// Tensor `key` of an optimiser file, checked against the shape of `var` and put on its
/// device; `what` names it in the error.
fn tensor_like(
    map: &HashMap<String, Tensor>,
    key: &str,
    var: &Var,
    path: &Path,
    what: &str,
) -> Result<Tensor> {
    let corrupt = |reason: String| LearnError::CorruptCheckpoint {
        path: path.to_path_buf(),
        reason,
    };
    let t = map
        .get(key)
        .ok_or_else(|| corrupt(format!("{what} `{key}` is missing")))?;
    if t.dims() != var.dims() {
        return Err(corrupt(format!(
            "{what} `{key}` has shape {:?}, expected {:?}",
            t.dims(),
            var.dims()
        )));
    }
    Ok(t.to_device(var.device())?)
}

/// Exponential moving average of the weights ([`TrainConfig::ema`]), aligned with the
/// model's variables.
pub(crate) struct Ema {
    decay: f64,
    w: Vec<Tensor>,
}

const EMA_PREFIX: &str = "ema.";

impl Ema {
    pub(crate) fn new(decay: f64, vars: &[(String, Var)]) -> Result<Self> {
        let w = vars
            .iter()
            .map(|(_, v)| v.as_tensor().detach().copy())
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self { decay, w })
    }

    /// Folds in the weights after optimiser step `step` (1-based).
    pub(crate) fn update(&mut self, vars: &[(String, Var)], step: usize) -> Result<()> {
        let d = self.decay.min((1 + step) as f64 / (10 + step) as f64);
        for (e, (_, v)) in self.w.iter_mut().zip(vars) {
            *e = ((&*e * d)? + (v.as_tensor().detach() * (1.0 - d))?)?;
        }
        Ok(())
    }

    /// The averaged weights under the variables' names (as [`Model::tensors`]).
    pub(crate) fn weights(&self, vars: &[(String, Var)]) -> HashMap<String, Tensor> {
        vars.iter()
            .zip(&self.w)
            .map(|((n, _), t)| (n.clone(), t.clone()))
            .collect()
    }

    /// The average for the optimiser file (`ema.<name>`).
    pub(crate) fn tensors(&self, vars: &[(String, Var)]) -> HashMap<String, Tensor> {
        vars.iter()
            .zip(&self.w)
            .map(|((n, _), t)| (format!("{EMA_PREFIX}{n}"), t.clone()))
            .collect()
    }

    /// Restores the average from an optimiser file's tensors.
    pub(crate) fn load(
        &mut self,
        vars: &[(String, Var)],
        map: &HashMap<String, Tensor>,
        path: &Path,
    ) -> Result<()> {
        for (slot, (name, var)) in self.w.iter_mut().zip(vars) {
            let key = format!("{EMA_PREFIX}{name}");
            *slot = tensor_like(map, &key, var, path, "weight average")?;
        }
        Ok(())
    }
}

/// Builds training batches from windows.
struct Batcher<'a> {
    data: &'a PlayData,
    norm: &'a Normalizer,
    scale: &'a ActionScale,
    arch: Arch,
    latent: usize,
    steps_per_window: usize,
    chunk: usize,
    /// The state-change spread when the decoder has a history input.
    history: Option<&'a [f32]>,
    /// The same spread when the decoder has a goal-offset input.
    goal_offset: Option<&'a [f32]>,
    /// The pairs of [`ModelDims::offsets`] and the spread, when there are any.
    offsets: Option<(&'a [[usize; 2]], &'a [f32])>,
    /// [`TrainConfig::goal_mix`], resolved.
    goal_mix: Option<&'a GoalMixer>,
    device: &'a Device,
}

impl Batcher<'_> {
    /// The batch of `windows`, drawn from `sampler` (whose episodes also give the donor rows
    /// of a mixed goal, drawn from `mix_rng`).
    fn build(
        &self,
        windows: &[Window],
        sampler: &WindowSampler,
        rng: &mut ChaCha8Rng,
        mix_rng: &mut ChaCha8Rng,
    ) -> Result<Batch> {
        let (s, a) = (self.data.state_dim(), self.data.action_dim());
        let n = windows.len() * self.steps_per_window;
        let mut x = Vec::with_capacity(n * s);
        let mut g = Vec::with_capacity(n * s);
        let ca = self.chunk * a;
        let mut act = Vec::with_capacity(n * ca);
        let mut win = Vec::with_capacity(n);
        let mut dx = Vec::with_capacity(if self.history.is_some() { n * s } else { 0 });
        let mut dg = Vec::with_capacity(if self.goal_offset.is_some() { n * s } else { 0 });
        let k = self.offsets.map_or(0, |(p, _)| p.len());
        let mut rel = Vec::with_capacity(n * k);
        let mut goal = Vec::with_capacity(s);
        // The goal state of each window, in the data's units (mixed where the option says).
        let mut goals = Vec::with_capacity(windows.len() * s);
        for w in windows {
            let at = goals.len();
            goals.extend_from_slice(self.data.state(w.goal_row()));
            if let Some(m) = self.goal_mix
                && m.draw(mix_rng)
            {
                let donor = self.data.state(sampler.sample_row(mix_rng));
                let window = self.data.states_of(w.start..w.goal_row() + 1);
                m.mix(window, donor, &mut goals[at..]);
            }
        }
        for (b, w) in windows.iter().enumerate() {
            let goal_row = &goals[b * s..(b + 1) * s];
            goal.clear();
            self.norm.apply(goal_row, &mut goal);
            for _ in 0..self.steps_per_window {
                // The goal row's own action says nothing about reaching the goal: a chunk ends
                // before it.
                let t = rng.random_range(0..w.len - self.chunk);
                let r = w.start + t;
                self.norm.apply(self.data.state(r), &mut x);
                if let Some(ds) = self.history {
                    // The episode's first row, and a few others, see no change.
                    let prev = if r > w.episode_start && rng.random::<f32>() >= HISTORY_DROPOUT {
                        r - 1
                    } else {
                        r
                    };
                    push_delta(self.data.state(r), self.data.state(prev), ds, &mut dx);
                }
                if let Some(ds) = self.goal_offset {
                    push_delta(goal_row, self.data.state(r), ds, &mut dg);
                }
                if let Some((pairs, ds)) = self.offsets {
                    push_offsets(self.data.state(r), pairs, ds, &mut rel);
                }
                g.extend_from_slice(&goal);
                for c in 0..self.chunk {
                    self.scale.to_unit(self.data.action(r + c), &mut act);
                }
                win.push(b as u32);
            }
        }
        let dev = self.device;
        let mut batch = Batch {
            x: Tensor::from_vec(x, (n, s), dev)?,
            g: Tensor::from_vec(g, (n, s), dev)?,
            a: Tensor::from_vec(act, (n, ca), dev)?,
            dx: match self.history {
                Some(_) => Some(Tensor::from_vec(dx, (n, s), dev)?),
                None => None,
            },
            dg: match self.goal_offset {
                Some(_) => Some(Tensor::from_vec(dg, (n, s), dev)?),
                None => None,
            },
            rel: match self.offsets {
                Some(_) => Some(Tensor::from_vec(rel, (n, k), dev)?),
                None => None,
            },
            win: None,
            windows: None,
            prior_in: None,
            eps: None,
        };
        if self.arch == Arch::Lmp {
            let bsz = windows.len();
            let len = windows.first().map(|w| w.len).unwrap_or(0);
            let c = s + a;
            let mut wv = vec![0f32; bsz * c * len];
            let mut prior = Vec::with_capacity(bsz * 2 * s);
            let mut tmp = Vec::with_capacity(c);
            for (b, w) in windows.iter().enumerate() {
                for t in 0..len {
                    tmp.clear();
                    self.norm.apply(self.data.state(w.start + t), &mut tmp);
                    self.scale.to_unit(self.data.action(w.start + t), &mut tmp);
                    let at = (b * len + t) * c;
                    wv[at..at + c].copy_from_slice(&tmp);
                }
                self.norm.apply(self.data.state(w.start), &mut prior);
                self.norm.apply(&goals[b * s..(b + 1) * s], &mut prior);
            }
            let eps: Vec<f32> = (0..bsz * self.latent)
                .map(|_| rng.sample(StandardNormal))
                .collect();
            batch.win = Some(Tensor::from_vec(win, n, dev)?);
            batch.windows = Some(Tensor::from_vec(wv, (bsz, len, c), dev)?);
            batch.prior_in = Some(Tensor::from_vec(prior, (bsz, 2 * s), dev)?);
            batch.eps = Some(Tensor::from_vec(eps, (bsz, self.latent), dev)?);
        }
        Ok(batch)
    }
}

/// The learning rate of optimiser step `step` (0-based): `lr`, or its cosine decay to
/// `lr_final` over `steps`.
fn lr_at(cfg: &TrainConfig, step: usize) -> f64 {
    match cfg.lr_final {
        None => cfg.lr,
        Some(f) => {
            let frac = step as f64 / cfg.steps.max(1) as f64;
            f + 0.5 * (cfg.lr - f) * (1.0 + (std::f64::consts::PI * frac).cos())
        }
    }
}

pub(crate) fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step as u64 + 1);
    rng
}

pub(crate) fn make_device_ordinal(ordinal: Option<usize>) -> Result<Device> {
    match ordinal {
        None => Ok(Device::Cpu),
        Some(i) => Ok(Device::new_cuda(i)?),
    }
}

fn make_device(cfg: &TrainConfig) -> Result<Device> {
    match cfg.cuda_device {
        None => Ok(Device::Cpu),
        Some(i) => Ok(Device::new_cuda(i)?),
    }
}

pub(crate) struct Csv {
    path: PathBuf,
}

impl Csv {
    /// Opens the loss CSV, keeping only rows up to `keep_to_step` (rows written after the
    /// checkpoint we resume from would otherwise appear twice).
    pub(crate) fn open(path: PathBuf, keep_to_step: usize) -> Result<Self> {
        Self::open_with_header(path, CSV_HEADER, keep_to_step)
    }

    /// [`Csv::open`] with another header line.
    pub(crate) fn open_with_header(
        path: PathBuf,
        header: &str,
        keep_to_step: usize,
    ) -> Result<Self> {
        let mut kept = vec![header.to_string()];
        if keep_to_step > 0 && path.is_file() {
            let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
            for line in text.lines().skip(1) {
                let step = line.split(',').next().and_then(|s| s.parse::<usize>().ok());
                if step.is_some_and(|s| s <= keep_to_step) {
                    kept.push(line.to_string());
                }
            }
        }
        let mut body = kept.join("\n");
        body.push('\n');
        std::fs::write(&path, body).map_err(io_err(&path))?;
        Ok(Self { path })
    }

    pub(crate) fn append(&self, line: &str) -> Result<()> {
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(io_err(&self.path))?;
        writeln!(f, "{line}").map_err(io_err(&self.path))
    }
}

pub(crate) fn fmt_opt(v: Option<f32>) -> String {
    v.map(|x| format!("{x:.6}")).unwrap_or_default()
}

/// Trains a policy on the play data in `data_dir`, writing checkpoints, `losses.csv` and the
/// final policy (`policy/`) under `out_dir`.
///
/// If `out_dir` holds checkpoints of the same configuration and data, training resumes from
/// the newest one; a checkpoint of another configuration or data set is an error.
/// `progress` is called after every step; returning `ControlFlow::Break(())` checkpoints and
/// stops (the report says `interrupted`). A NaN or infinite loss stops training with
/// [`LearnError::NonFiniteLoss`] without touching the last good checkpoint.
pub fn train_policy(
    cfg: &TrainConfig,
    data_dir: impl AsRef<Path>,
    out_dir: impl AsRef<Path>,
    progress: impl FnMut(&TrainProgress) -> ControlFlow<()>,
) -> Result<TrainReport> {
    let data = PlayData::load(data_dir)?;
    train_on_data(cfg, &data, out_dir.as_ref(), progress)
}

/// [`train_policy`] on data already in memory.
pub fn train_on_data(
    cfg: &TrainConfig,
    data: &PlayData,
    out_dir: &Path,
    progress: impl FnMut(&TrainProgress) -> ControlFlow<()>,
) -> Result<TrainReport> {
    cfg.validate()?;
    let start = Instant::now();
    let device = make_device(cfg)?;
    let (s, a) = (data.state_dim(), data.action_dim());
    let meta = &data.sidecar.meta;
    if meta.layout.names.len() != s {
        return Err(LearnError::Shape {
            what: "state layout names of the data".into(),
            expected: s.to_string(),
            actual: meta.layout.names.len().to_string(),
        });
    }
    let dims = cfg.dims(&meta.layout.names, a)?;
    dims.validate()?;
    let goal_mix = match &cfg.goal_mix {
        Some(m) => Some(m.resolve(&meta.layout.names)?),
        None => None,
    };
    let scale = ActionScale {
        low: cfg
            .action_low
            .clone()
            .unwrap_or_else(|| meta.action_low.clone()),
        high: cfg
            .action_high
            .clone()
            .unwrap_or_else(|| meta.action_high.clone()),
    };
    if scale.low.len() != a || scale.high.len() != a {
        return Err(LearnError::Shape {
            what: "action bounds".into(),
            expected: a.to_string(),
            actual: format!("low {}, high {}", scale.low.len(), scale.high.len()),
        });
    }

    let (train_eps, val_eps) = split_episodes(data.episodes.len(), cfg.val_fraction, cfg.seed);
    let pick = |ids: &[usize]| ids.iter().map(|&e| data.episodes[e].clone()).collect();
    let train_sampler = WindowSampler::new(pick(&train_eps), cfg.window_min, cfg.window_max)?;
    let val_sampler = WindowSampler::new(pick(&val_eps), cfg.window_min, cfg.window_max).ok();

    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    let ck_root = out_dir.join(CHECKPOINTS_DIR);
    let base_cfg = CheckpointConfig {
        format_version: CHECKPOINT_VERSION,
        dims: dims.clone(),
        action_low: scale.low.clone(),
        action_high: scale.high.clone(),
        layout: meta.layout.clone(),
        data_hash: data.sidecar.data_hash.clone(),
        env_version: meta.env_version.clone(),
        train: cfg.clone(),
        step: 0,
        metrics: CheckpointMetrics::default(),
        weights_hash: String::new(),
        sampling: Default::default(),
    };

    // Resume or start fresh.
    let existing = checkpoint::list_checkpoints(&ck_root)?;
    let (model, norm, adam, start_step, prior, resumed_from, last_good, resumed_opt) =
        if let Some((step, dir)) = existing.last() {
            let old = checkpoint::read_config(dir)?;
            check_resume(dir, &old, &base_cfg)?;
            // Other steps are allowed (training on, or stopping sooner), but a cosine rate
            // is a function of the total: the steps trained had another schedule.
            if let Some(f) = cfg.lr_final
                && old.train.steps != cfg.steps
                && *step < cfg.steps
            {
                tracing::warn!(
                    "resuming a run of {old_steps} steps at step {step} to train to {}: its \
                     cosine learning rate (lr {} to lr_final {f}) is drawn over the new total, \
                     {:.3e} at step {step} where the run had {:.3e}; the weights will be \
                     neither a {old_steps}- nor a {}-step run's",
                    cfg.steps,
                    cfg.lr,
                    lr_at(cfg, *step),
                    lr_at(&old.train, *step),
                    cfg.steps,
                    old_steps = old.train.steps,
                );
            }
            let bytes = checkpoint::read_weights_bytes(dir, &old)?;
            let map = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| {
                LearnError::CorruptCheckpoint {
                    path: dir.join(WEIGHTS_FILE),
                    reason: e.to_string(),
                }
            })?;
            let model = Model::new(&dims, Source::Load(&map), &device)?;
            let norm = Normalizer::from_tensors(&map, s, &dir.join(WEIGHTS_FILE))?;
            if dims.uses_step_scale() && norm.delta_std.is_none() {
                return Err(LearnError::CorruptCheckpoint {
                    path: dir.join(WEIGHTS_FILE),
                    reason: format!("tensor `{DELTA_STD_TENSOR}` is missing"),
                });
            }
            let opt_path = dir.join(OPTIM_FILE);
            let opt_map = checkpoint::load_tensors(&opt_path)?;
            let mut adam = Adam::new(&model.params.vars, cfg.lr)?;
            adam.load(&model.params.vars, &opt_map, *step, &opt_path)?;
            tracing::info!(step, dir = %dir.display(), "resuming from checkpoint");
            (
                model,
                norm,
                adam,
                *step,
                old.metrics.clone(),
                Some(*step),
                Some(dir.clone()),
                Some((opt_map, opt_path)),
            )
        } else {
            checkpoint::refuse_fresh_start_over(out_dir, POLICY_DIR, "policy")?;
            let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
            let model = Model::new(&dims, Source::Init(&mut init_rng), &device)?;
            let mut norm = Normalizer::fit(data, &train_eps);
            if dims.uses_step_scale() {
                norm = norm.with_deltas(data, &train_eps);
            }
            if let Some(init) = &cfg.init_decoder {
                norm = warm_start_decoder(&model, &dims, &base_cfg.data_hash, init, s)?;
            }
            let adam = Adam::new(&model.params.vars, cfg.lr)?;
            (
                model,
                norm,
                adam,
                0,
                CheckpointMetrics::default(),
                None,
                None,
                None,
            )
        };
    let ema = match cfg.ema {
        Some(d) => {
            let mut e = Ema::new(d, &model.params.vars)?;
            if let Some((map, path)) = &resumed_opt {
                e.load(&model.params.vars, map, path)?;
            }
            Some(e)
        }
        None => None,
    };
    drop(resumed_opt);

    let batcher = Batcher {
        data,
        norm: &norm,
        scale: &scale,
        arch: cfg.arch,
        latent: dims.z_dim(),
        steps_per_window: cfg.steps_per_window,
        chunk: cfg.chunk,
        history: norm.delta_std.as_deref().filter(|_| dims.history),
        goal_offset: norm.delta_std.as_deref().filter(|_| dims.goal_offset),
        offsets: norm
            .delta_std
            .as_deref()
            .filter(|_| !dims.offsets.is_empty())
            .map(|ds| (&dims.offsets[..], ds)),
        goal_mix: goal_mix.as_ref(),
        device: &device,
    };
    let val_batches: Vec<Batch> = match &val_sampler {
        Some(vs) => {
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ VAL_SALT);
            let mut mix_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ VAL_SALT ^ MIX_SALT);
            (0..cfg.val_batches)
                .map(|_| {
                    let w = vs.sample_batch(cfg.batch, &mut rng);
                    batcher.build(&w, vs, &mut rng, &mut mix_rng)
                })
                .collect::<Result<_>>()?
        }
        None => Vec::new(),
    };
    let csv = Csv::open(out_dir.join(crate::train::LOSSES_CSV), start_step)?;
    let checkpoints = checkpoint::Checkpoints::new(
        ck_root,
        (cfg.steps, cfg.eval_every, cfg.checkpoint_every),
        start_step,
        last_good.clone(),
    );
    // Loss, NLL, KL since the last evaluation (a resumed run goes on with its checkpoint's).
    let interval = prior
        .interval
        .resumed(3, last_good.as_deref().unwrap_or(out_dir))?;
    let samples_per_step = cfg.batch * cfg.steps_per_window;
    let mut trainee = PolicyTrainee {
        cfg,
        model,
        norm: &norm,
        adam,
        ema,
        batcher: &batcher,
        sampler: &train_sampler,
        val_batches: &val_batches,
        base: base_cfg,
        // A resumed run reports its checkpoint's losses until it evaluates again (a finished
        // run that is rerun reports its final ones).
        train_loss: prior.train_loss,
        val_loss: prior.val_loss,
    };
    let run = train_loop::Run {
        steps: cfg.steps,
        start_step,
        samples_per_step,
        debug_nan_at_step: cfg.debug_nan_at_step,
        start,
        prior_wall: prior.wall_s,
        csv: &csv,
        model: (
            out_dir.join(POLICY_DIR),
            (checkpoint::WEIGHTS_FILE, checkpoint::CONFIG_FILE),
        ),
    };
    let ended = train_loop::run(&mut trainee, run, checkpoints, interval, progress)?;
    Ok(TrainReport {
        steps: ended.step,
        resumed_from,
        interrupted: ended.interrupted,
        final_train_loss: trainee.train_loss,
        final_val_loss: trainee.val_loss,
        wall_s: ended.wall_s,
        total_wall_s: prior.wall_s + ended.wall_s,
        samples_per_s: ended.samples_per_s(start_step, samples_per_step),
        policy_dir: ended.model_dir,
    })
}

/// The policy's part of the training loop ([`train_loop::run`]).
struct PolicyTrainee<'a> {
    cfg: &'a TrainConfig,
    model: Model,
    norm: &'a Normalizer,
    adam: Adam,
    /// The weight average, when the configuration asks for one: it is the written policy.
    ema: Option<Ema>,
    batcher: &'a Batcher<'a>,
    sampler: &'a WindowSampler,
    val_batches: &'a [Batch],
    /// The checkpoint configuration, its step and metrics set at each write.
    base: CheckpointConfig,
    train_loss: Option<f32>,
    val_loss: Option<f32>,
}

impl train_loop::Trainee for PolicyTrainee<'_> {
    type Loss = crate::model::Loss;

    fn loss(&mut self, step: usize) -> Result<(f32, Self::Loss)> {
        let mut rng = step_rng(self.cfg.seed, step);
        let windows = self.sampler.sample_batch(self.cfg.batch, &mut rng);
        let mut mix_rng = step_rng(self.cfg.seed ^ MIX_SALT, step);
        let batch = self
            .batcher
            .build(&windows, self.sampler, &mut rng, &mut mix_rng)?;
        let loss = self.model.loss(&batch, self.cfg.kl_term())?;
        Ok((loss.total.to_scalar::<f32>()?, loss))
    }

    fn update(&mut self, step: usize, value: f32, loss: Self::Loss) -> Result<Vec<f64>> {
        let vars = &self.model.params.vars;
        let grads = loss.total.backward()?;
        self.adam.lr = lr_at(self.cfg, step);
        self.adam.step(vars, &grads, self.cfg.grad_clip)?;
        if let Some(e) = &mut self.ema {
            e.update(vars, step + 1)?;
        }
        let kl = match &loss.kl {
            Some(kl) => f64::from(kl.to_scalar::<f32>()?),
            None => 0.0,
        };
        Ok(vec![
            f64::from(value),
            f64::from(loss.nll.to_scalar::<f32>()?),
            kl,
        ])
    }

    fn evaluate(&mut self, interval: &Interval) -> Result<(Option<f32>, String)> {
        self.train_loss = Some(interval.mean(0) as f32);
        let mut val_now = None;
        if !self.val_batches.is_empty() {
            let mut tot = 0f64;
            for vb in self.val_batches {
                let loss = self.model.loss(vb, self.cfg.kl_term())?;
                tot += f64::from(loss.total.to_scalar::<f32>()?);
            }
            self.val_loss = Some((tot / self.val_batches.len() as f64) as f32);
            val_now = self.val_loss;
        }
        let kl = (self.cfg.arch == Arch::Lmp).then_some(interval.mean(2) as f32);
        let columns = format!(
            "{},{},{},{}",
            fmt_opt(self.train_loss),
            fmt_opt(Some(interval.mean(1) as f32)),
            fmt_opt(kl),
            fmt_opt(self.val_loss),
        );
        Ok((val_now, columns))
    }

    fn write(
        &mut self,
        dir: &Path,
        step: usize,
        wall_s: f64,
        interval: Option<&Interval>,
    ) -> Result<()> {
        let vars = &self.model.params.vars;
        // The weight average, when there is one, is the written policy; a checkpoint keeps
        // it with the optimiser's state.
        let mut weights = match (&self.ema, interval) {
            (Some(e), None) => e.weights(vars),
            _ => self.model.tensors(),
        };
        weights.extend(self.norm.tensors()?);
        let optim = interval.map(|_| {
            let mut optim = self.adam.tensors(vars);
            if let Some(e) = &self.ema {
                optim.extend(e.tensors(vars));
            }
            optim
        });
        self.base.step = step;
        self.base.metrics = CheckpointMetrics {
            train_loss: self.train_loss,
            val_loss: self.val_loss,
            wall_s,
            interval: interval.cloned().unwrap_or_default(),
        };
        checkpoint::write_checkpoint(dir, &mut self.base, &weights, optim.as_ref())
    }
}

/// Whether a run on `data_hash` may start from a policy trained on `init_hash`: the same
/// data, or this run's data folders begin with the init's (data hashes join the folders'
/// hashes with `+` in `--data` order), e.g. a second phase on play and a new corrective round.
fn extends_data(data_hash: &str, init_hash: &str) -> bool {
    data_hash == init_hash
        || data_hash
            .strip_prefix(init_hash)
            .is_some_and(|rest| rest.starts_with('+'))
}

/// Copies a trained Play-GCBC's decoder into a fresh Play-LMP's or Play-GCBC's (see
/// [`TrainConfig::init_decoder`]) and returns the GCBC's state normaliser.
fn warm_start_decoder(
    model: &Model,
    dims: &ModelDims,
    data_hash: &str,
    dir: &Path,
    s: usize,
) -> Result<Normalizer> {
    let bad = |reason: String| {
        LearnError::Config(format!(
            "init_decoder `{}`: {reason}; it must be a Play-GCBC folder with the same sizes and options \
             as this policy, trained on this run's `--data` folders or on the first of them, in order",
            dir.display()
        ))
    };
    let old = checkpoint::read_config(dir)?;
    if old.dims.arch != Arch::Gcbc {
        return Err(bad(format!("its arch is {:?}", old.dims.arch)));
    }
    let gcbc_like = ModelDims {
        arch: Arch::Gcbc,
        latent_dim: 0,
        ..dims.clone()
    };
    // A wider decoder than the GCBC's is widened from it ([`embed`]); any other size differs.
    if old.dims.decoder_input() != gcbc_like.decoder_input()
        || old.dims.head_dim() != dims.head_dim()
        || old.dims.hidden > dims.hidden
        || old.dims.layers != dims.layers
        || old.dims.state_dim != s
    {
        return Err(bad(format!(
            "its sizes {:?} differ from this run's {:?}",
            old.dims, dims
        )));
    }
    if !extends_data(data_hash, &old.data_hash) {
        return Err(bad(format!(
            "it was trained on data {} and this run's data is {data_hash} (the `--data` folders' \
             hashes, joined by `+`)",
            old.data_hash
        )));
    }
    let bytes = checkpoint::read_weights_bytes(dir, &old)?;
    let path = dir.join(WEIGHTS_FILE);
    let map = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| {
        LearnError::CorruptCheckpoint {
            path: path.clone(),
            reason: e.to_string(),
        }
    })?;
    let (xg, z) = (2 * s, dims.z_dim());
    for (name, var) in &model.params.vars {
        if !name.starts_with("dec.") {
            continue;
        }
        let src = map
            .get(name)
            .ok_or_else(|| LearnError::CorruptCheckpoint {
                path: path.clone(),
                reason: format!("tensor `{name}` is missing"),
            })?
            .to_dtype(DType::F32)?
            .to_device(var.device())?;
        let value = if name == "dec.l0.w" {
            // Columns: [state | goal | latent | optional inputs]; the GCBC has no latent.
            let cols = src.dim(1)?;
            if z == 0 {
                src
            } else {
                let latent = Tensor::zeros((src.dim(0)?, z), DType::F32, var.device())?;
                let mut parts = vec![src.narrow(1, 0, xg)?, latent];
                if cols > xg {
                    parts.push(src.narrow(1, xg, cols - xg)?);
                }
                Tensor::cat(&parts, 1)?
            }
        } else {
            src
        };
        let value = if value.dims() != var.dims() && old.dims.hidden < dims.hidden {
            embed(&value, var.as_tensor())?
        } else {
            value
        };
        if value.dims() != var.dims() {
            return Err(bad(format!(
                "tensor `{name}` is {:?}, expected {:?}",
                value.dims(),
                var.dims()
            )));
        }
        var.set(&value)?;
    }
    Normalizer::from_tensors(&map, s, &path)
}

/// Widens a trained layer into a larger fresh one so that the network computes what the
/// trained one did: `src` (`[out0, in0]` weights or `[out0]` biases) is copied into the
/// leading block of `fresh` (`[out1, in1]` / `[out1]`, out0 <= out1, in0 <= in1), the trained
/// units' weights from the new inputs are zero, and the new units keep their fresh
/// initialisation (their outputs reach the trained units only through weights that start at
/// zero, and the gradient grows those).
fn embed(src: &Tensor, fresh: &Tensor) -> Result<Tensor> {
    let dev = fresh.device();
    match (src.dims(), fresh.dims()) {
        (&[o0], &[o1]) if o0 <= o1 => {
            let mut v = fresh.to_vec1::<f32>()?;
            v[..o0].copy_from_slice(&src.to_vec1::<f32>()?);
            Ok(Tensor::from_vec(v, o1, dev)?)
        }
        (&[o0, i0], &[o1, i1]) if o0 <= o1 && i0 <= i1 => {
            let mut v = fresh.to_vec2::<f32>()?;
            for (row, old) in v.iter_mut().zip(src.to_vec2::<f32>()?) {
                row[..i0].copy_from_slice(&old);
                row[i0..].fill(0.0);
            }
            Ok(Tensor::from_vec(v.concat(), (o1, i1), dev)?)
        }
        // Shapes that cannot be embedded are reported by the caller's size check.
        _ => Ok(src.clone()),
    }
}

fn check_resume(dir: &Path, old: &CheckpointConfig, new: &CheckpointConfig) -> Result<()> {
    fn key(c: &CheckpointConfig) -> ResumeKey<'_> {
        ResumeKey {
            layout_hash: &c.layout.hash,
            data_hash: &c.data_hash,
            dims: serde_json::to_string(&c.dims).unwrap_or_default(),
            train: serde_json::to_string(&c.train.resume_key()).unwrap_or_default(),
        }
    }
    crate::checkpoint::check_resume_key(dir, "training config", &key(old), &key(new))
}

/// A progress callback that draws an `indicatif` bar with the loss and throughput; it never
/// asks to stop.
pub fn progress_bar(steps: usize) -> impl FnMut(&TrainProgress) -> ControlFlow<()> {
    let bar = indicatif::ProgressBar::new(steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} [{elapsed_precise}<{eta_precise}] {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut val = None;
    move |p: &TrainProgress| {
        if p.val_loss.is_some() {
            val = p.val_loss;
        }
        bar.set_position(p.step as u64);
        bar.set_message(format!(
            "loss {:.4} val {} {:.0} samples/s",
            p.loss,
            val.map(|v| format!("{v:.4}")).unwrap_or_else(|| "-".into()),
            p.samples_per_s
        ));
        if p.step >= p.steps {
            bar.finish();
        }
        ControlFlow::Continue(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_warm_start_accepts_its_own_data_or_data_that_adds_folders_after_it() {
        assert!(extends_data("aa+bb", "aa+bb"));
        assert!(extends_data("aa+bb+cc", "aa+bb"));
        // Another folder order, a different first folder, or a longer hash that merely
        // starts with the init's characters is other data.
        assert!(!extends_data("bb+aa+cc", "aa+bb"));
        assert!(!extends_data("aa", "aa+bb"));
        assert!(!extends_data("aa+bbx", "aa+bb"));
        assert!(!extends_data("aa+bbx+cc", "aa+bb"));
    }

    /// The average starts at the initial weights, warms up as (1 + t) / (10 + t), then moves
    /// by (1 - decay) of the gap per step; a decay outside (0, 1) is refused by name.
    #[test]
    fn the_weight_average_follows_its_formula() {
        let var = Var::from_vec(vec![0f32, 2.0], 2, &Device::Cpu).unwrap();
        let vars = vec![("w".to_string(), var.clone())];
        let mut ema = Ema::new(0.9, &vars).unwrap();
        var.set(&Tensor::new(&[1f32, 4.0], &Device::Cpu).unwrap())
            .unwrap();
        // Step 1: warm-up decay 2 / 11.
        ema.update(&vars, 1).unwrap();
        let d = 2.0 / 11.0;
        let got = ema.weights(&vars)["w"].to_vec1::<f32>().unwrap();
        let want = [(1.0 - d) as f32, (2.0 * d + 4.0 * (1.0 - d)) as f32];
        assert!(
            got.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-6),
            "{got:?}"
        );
        // Step 1000: the decay itself.
        let before = got;
        ema.update(&vars, 1000).unwrap();
        let got = ema.weights(&vars)["w"].to_vec1::<f32>().unwrap();
        for ((g, b), w) in got.iter().zip(&before).zip([1f32, 4.0]) {
            assert!((g - (0.9 * b + 0.1 * w)).abs() < 1e-6);
        }
        // The raw weights are untouched, the optimiser file names are prefixed.
        assert_eq!(var.as_tensor().to_vec1::<f32>().unwrap(), [1.0, 4.0]);
        assert!(ema.tensors(&vars).contains_key("ema.w"));
        for bad in [0.0, 1.0, 1.5] {
            let cfg = TrainConfig {
                ema: Some(bad),
                ..TrainConfig::default()
            };
            let err = cfg.validate().unwrap_err().to_string();
            assert!(err.contains("ema") && err.contains("(0, 1)"), "{err}");
        }
    }

    /// The cosine schedule starts at `lr`, is halfway at half the steps, ends at `lr_final`
    /// and never rises; without `lr_final` the rate is constant. A final rate above `lr` is
    /// refused with the accepted range.
    #[test]
    fn cosine_schedule_runs_from_lr_to_lr_final() {
        let cfg = TrainConfig {
            lr: 1e-3,
            lr_final: Some(1e-5),
            steps: 1_000,
            ..TrainConfig::default()
        };
        assert!((lr_at(&cfg, 0) - 1e-3).abs() < 1e-12);
        assert!((lr_at(&cfg, 500) - (1e-3 + 1e-5) / 2.0).abs() < 1e-9);
        assert!((lr_at(&cfg, 1_000) - 1e-5).abs() < 1e-12);
        assert!((1..=1_000).all(|s| lr_at(&cfg, s) <= lr_at(&cfg, s - 1)));
        let constant = TrainConfig::default();
        assert_eq!(lr_at(&constant, 0), lr_at(&constant, 19_999));
        let bad = TrainConfig {
            lr_final: Some(1e-2),
            ..TrainConfig::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("lr_final must be in [0, lr"), "{e}");
    }

    /// A KL balance outside (0, 1) is refused with the accepted range; inside it is taken.
    #[test]
    fn kl_balance_must_lie_strictly_between_zero_and_one() {
        for a in [0.0, 1.0, 1.5, f64::NAN] {
            let cfg = TrainConfig {
                kl_balance: Some(a),
                ..TrainConfig::default()
            };
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("kl_balance must be in (0, 1)"), "{a}: {e}");
        }
        let cfg = TrainConfig {
            kl_balance: Some(0.8),
            ..TrainConfig::default()
        };
        assert!(cfg.validate().is_ok());
    }

    #[test]
    fn free_nats_must_be_a_finite_number_at_least_zero() {
        for f in [-0.5, f64::INFINITY, f64::NAN] {
            let cfg = TrainConfig {
                free_nats: f,
                ..TrainConfig::default()
            };
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("free_nats must be"), "{f}: {e}");
        }
        let cfg = TrainConfig {
            free_nats: 3.0,
            ..TrainConfig::default()
        };
        assert!(cfg.validate().is_ok());
    }

    #[test]
    fn prior_fraction_is_a_fraction_and_only_for_the_lmp() {
        for f in [-0.1, 1.5, f64::NAN] {
            let cfg = TrainConfig {
                prior_fraction: f,
                ..TrainConfig::default()
            };
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("prior_fraction must be"), "{f}: {e}");
        }
        let gcbc = TrainConfig {
            arch: Arch::Gcbc,
            prior_fraction: 0.5,
            ..TrainConfig::default()
        };
        let e = gcbc.validate().unwrap_err().to_string();
        assert!(e.contains("applies to the Play-LMP"), "{e}");
        for f in [0.0, 0.5, 1.0] {
            let cfg = TrainConfig {
                prior_fraction: f,
                ..TrainConfig::default()
            };
            assert!(cfg.validate().is_ok(), "{f}");
        }
    }

    /// With `goal_mix`, a mixed goal takes every object that stayed unchanged over the window
    /// from a row of the donor sampler's episodes and keeps the window's own value of every
    /// other entry; the decoder's goal, its goal offset and the plan proposal's goal are the
    /// same mixed goal; the option leaves the rest of the batch as it was; with probability
    /// 0, or without the option, the goal is the window's last state.
    #[test]
    fn a_mixed_goal_takes_unchanged_objects_from_a_donor_row() {
        use crate::data::{LayoutInfo, PlayMeta, PlayWriter};
        let tmp = tempfile::tempdir().unwrap();
        let names: Vec<String> = ["lamp", "arm", "door", "blip"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let meta = PlayMeta {
            layout: LayoutInfo {
                version: 1,
                hash: "0000000000000001".into(),
                names: names.clone(),
            },
            action_low: vec![-1.0],
            action_high: vec![1.0],
            env_version: "test".into(),
            seed: 0,
            control_hz: 30.0,
            generator: None,
        };
        // Episode e: the lamp stays at 10 + e; the arm moves every step; the door moves in
        // the episode's second half only; the blip is e, and e + 0.5 at steps 25..28 only
        // (moved and put back).
        let mut w = PlayWriter::create(tmp.path(), meta).unwrap();
        for e in 0..6 {
            w.begin_episode();
            for t in 0..40 {
                let door = if t < 20 { 0.0 } else { (t - 20) as f32 };
                let blip = e as f32 + if (25..28).contains(&t) { 0.5 } else { 0.0 };
                w.push_step(&[10.0 + e as f32, t as f32, door, blip], &[0.0])
                    .unwrap();
            }
        }
        w.finish().unwrap();
        let data = PlayData::load(tmp.path()).unwrap();
        let norm = Normalizer::new(vec![0.0; 4], vec![1.0; 4]);
        let scale = ActionScale {
            low: vec![-1.0],
            high: vec![1.0],
        };
        // Windows from episodes 0-2, donors from episodes 3-5.
        let windows_from = WindowSampler::new(data.episodes[..3].to_vec(), 8, 12).unwrap();
        let donors = WindowSampler::new(data.episodes[3..].to_vec(), 8, 12).unwrap();
        let spread = vec![1000.0; 4];
        let build = |mix: Option<&GoalMixer>, arch: Arch, seed: u64| {
            let batcher = Batcher {
                data: &data,
                norm: &norm,
                scale: &scale,
                arch,
                latent: if arch == Arch::Lmp { 2 } else { 0 },
                steps_per_window: 2,
                chunk: 1,
                history: None,
                goal_offset: Some(&spread),
                offsets: None,
                goal_mix: mix,
                device: &Device::Cpu,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut mix_rng = ChaCha8Rng::seed_from_u64(seed + 100);
            let windows = windows_from.sample_batch(256, &mut rng);
            let batch = batcher
                .build(&windows, &donors, &mut rng, &mut mix_rng)
                .unwrap();
            (windows, batch)
        };
        let rows = |t: &Tensor| t.to_vec2::<f32>().unwrap();
        let cfg = |p: f64, idle_windows: bool| GoalMix {
            probability: p,
            unchanged_below: 0.01,
            idle_windows,
            objects: vec![
                vec!["lamp".into()],
                vec!["door".into()],
                vec!["blip".into()],
            ],
        };
        let own = |w: &Window| data.state(w.goal_row()).to_vec();
        let (_, plain) = build(None, Arch::Gcbc, 4);
        for mix in [None, Some(cfg(0.0, true).resolve(&names).unwrap())] {
            let (windows, batch) = build(mix.as_ref(), Arch::Gcbc, 4);
            let g = rows(&batch.g);
            assert!(windows.iter().enumerate().all(|(b, w)| g[2 * b] == own(w)));
        }
        let all = cfg(1.0, true).resolve(&names).unwrap();
        let (windows, batch) = build(Some(&all), Arch::Lmp, 4);
        // The option draws from its own stream: the windows, time steps and actions are those
        // of the run without it.
        assert_eq!(rows(&batch.x), rows(&plain.x));
        assert_eq!(rows(&batch.a), rows(&plain.a));
        let (g, x, dg) = (rows(&batch.g), rows(&batch.x), rows(&batch.dg.unwrap()));
        let prior = rows(&batch.prior_in.unwrap());
        let mut door_replaced = 0;
        for (b, w) in windows.iter().enumerate() {
            let (own, gb) = (own(w), &g[2 * b]);
            for k in [2 * b, 2 * b + 1] {
                assert_eq!(&g[k], gb, "one goal per window");
                for i in 0..4 {
                    let want = (gb[i] - x[k][i]) / 1000.0;
                    assert!(
                        (dg[k][i] - want).abs() < 1e-6,
                        "goal offset of the mixed goal"
                    );
                }
            }
            assert_eq!(
                &prior[b][4..],
                &gb[..],
                "the plan proposal sees the mixed goal"
            );
            // The arm is no object: never replaced. The lamp never changes: always a donor's.
            assert_eq!(gb[1], own[1]);
            assert!([13.0, 14.0, 15.0].contains(&gb[0]), "{gb:?}");
            let first = data.state(w.start);
            let door_moved = (own[2] - first[2]).abs() >= 0.01
                || (w.start..=w.goal_row()).any(|r| data.state(r)[2] != first[2]);
            if door_moved {
                assert_eq!(gb[2], own[2], "a door that moved keeps its goal");
            } else {
                door_replaced += usize::from(gb[2] != own[2]);
            }
            let t0 = w.start - w.episode_start;
            let blipped = t0 < 28 && t0 + w.len > 25;
            if blipped {
                assert_eq!(gb[3], own[3], "moved and put back is not unchanged: {w:?}");
            } else {
                assert!(gb[3] >= 3.0, "an unmoved blip is a donor's: {gb:?}");
            }
        }
        assert!(door_replaced > 10, "{door_replaced}");
        // Without `idle_windows`, a window that moved no object keeps its own goal.
        let busy = cfg(1.0, false).resolve(&names).unwrap();
        let (windows, batch) = build(Some(&busy), Arch::Gcbc, 4);
        let g = rows(&batch.g);
        let mut idle = 0;
        for (b, w) in windows.iter().enumerate() {
            let first = data.state(w.start);
            let moved = (w.start..=w.goal_row())
                .any(|r| data.state(r)[2] != first[2] || data.state(r)[3] != first[3]);
            if moved {
                assert!([13.0, 14.0, 15.0].contains(&g[2 * b][0]), "{:?}", g[2 * b]);
            } else {
                idle += 1;
                assert_eq!(g[2 * b], own(w), "an idle window is not mixed");
            }
        }
        assert!(idle > 10, "{idle}");
        let half = cfg(0.5, true).resolve(&names).unwrap();
        let (windows, batch) = build(Some(&half), Arch::Gcbc, 5);
        let g = rows(&batch.g);
        let mixed = windows
            .iter()
            .enumerate()
            .filter(|(b, w)| g[2 * b] != own(w))
            .count();
        assert!((90..=166).contains(&mixed), "{mixed}");
    }

    /// The objects are resolved by field name; unknown names, a field in two objects, an
    /// empty object and out-of-range settings are refused, naming what is accepted.
    #[test]
    fn goal_mix_settings_are_checked() {
        let names: Vec<String> = ["a", "b"].iter().map(|s| s.to_string()).collect();
        let mix = |p: f64, below: f32, objects: &[&[&str]]| GoalMix {
            probability: p,
            unchanged_below: below,
            idle_windows: false,
            objects: objects
                .iter()
                .map(|o| o.iter().map(|f| f.to_string()).collect())
                .collect(),
        };
        let err = |m: GoalMix| m.resolve(&names).unwrap_err().to_string();
        assert!(mix(0.5, 0.01, &[&["a", "b"]]).resolve(&names).is_ok());
        let e = err(mix(0.5, 0.01, &[&["c"]]));
        assert!(
            e.contains("`c` is not in") && e.contains("fields: a, b"),
            "{e}"
        );
        let e = err(mix(0.5, 0.01, &[&["a"], &["b", "a"]]));
        assert!(e.contains("`a` is in object 0 and object 1"), "{e}");
        let e = err(mix(0.5, 0.01, &[&[]]));
        assert!(e.contains("object 0 names no state field"), "{e}");
        let e = err(mix(0.5, 0.01, &[]));
        assert!(e.contains("objects is empty"), "{e}");
        let e = err(mix(1.5, 0.01, &[&["a"]]));
        assert!(
            e.contains("probability must be") && e.contains("1.5"),
            "{e}"
        );
        let e = err(mix(0.5, 0.0, &[&["a"]]));
        assert!(
            e.contains("unchanged_below must be a positive change"),
            "{e}"
        );
        // In a TOML configuration, with the threshold's default.
        let cfg: TrainConfig = toml::from_str(
            "arch = \"gcbc\"\n[goal_mix]\nprobability = 0.25\nobjects = [[\"a\"]]\n",
        )
        .unwrap();
        assert_eq!(cfg.goal_mix, Some(mix(0.25, 0.01, &[&["a"]])));
    }

    /// Offsets are resolved by field name; a name the layout lacks, or a pair naming one entry
    /// twice, is refused naming what is accepted.
    #[test]
    fn offsets_are_resolved_by_field_name() {
        let names: Vec<String> = ["px", "py", "pz"].iter().map(|s| s.to_string()).collect();
        let pair = |a: &str, b: &str| [a.to_string(), b.to_string()];
        let cfg = TrainConfig {
            offsets: vec![pair("pz", "px"), pair("py", "px")],
            ..TrainConfig::default()
        };
        let dims = cfg.dims(&names, 2).unwrap();
        assert_eq!(dims.offsets, vec![[2, 0], [1, 0]]);
        assert_eq!(dims.decoder_input(), 2 * 3 + 16 + 2);
        assert!(dims.uses_step_scale() && dims.validate().is_ok());
        let unknown = TrainConfig {
            offsets: vec![pair("block.x", "px")],
            ..TrainConfig::default()
        };
        let e = unknown.dims(&names, 2).unwrap_err().to_string();
        assert!(
            e.contains("`block.x` is not in") && e.contains("px, py, pz"),
            "{e}"
        );
        let same = TrainConfig {
            offsets: vec![pair("py", "py")],
            ..TrainConfig::default()
        };
        let e = same
            .dims(&names, 2)
            .unwrap()
            .validate()
            .unwrap_err()
            .to_string();
        assert!(e.contains("two different state entries"), "{e}");
    }
}
