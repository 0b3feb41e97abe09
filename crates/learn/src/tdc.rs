//! The temporal distance classifier (TDC, paper §3.2): `p(bin of Δt | x_i, x_j)` over the
//! [`TemporalBins`] classes, trained with cross-entropy on pairs of states from the same
//! stream (play data or D_π rollouts).
//!
//! # Architecture (two towers + a cached pair head)
//!
//! - node tower `e = E(x_i)` and goal tower `g = G(x_j)`: ReLU MLPs `S → hidden^layers → embed`
//!   on normalised states (separate weights: the distance is directed);
//! - pair head: `logits = W₂ relu(W₁ [e, g] + b₁) + b₂`, `W₁` of `pair_hidden × 2·embed`.
//!
//! `W₁ [e, g] = W₁ₑ e + W₁g g`, so the plain-`f32` [`Tdc`] caches `u_i = W₁ₑ E(x_i)` per node
//! at [`TemporalDistance::insert`] and computes `v = W₁g G(goal) + b₁` once per
//! [`TemporalDistance::predict`]; a pair then costs `pair_hidden` adds and a
//! `NUM_BINS × pair_hidden` product plus a softmax (about 1.4 k multiply-adds at the default
//! `pair_hidden = 128`). Above [`Tdc::parallel_threshold`] nodes the pass runs on rayon over
//! fixed chunks of nodes; every row depends on its node only, so results do not depend on the
//! thread count.
//!
//! # Training pairs
//!
//! Positives: a class `k` is drawn uniformly among the classes the streams can hold, then
//! `Δt` uniformly inside bin `k` (`Δt = 0` for the first bin, `Δt ≥ 256` for the last) and a
//! stream long enough for it; the label is `TemporalBins::bin_of(Δt)`. Negatives (fraction
//! [`TdcConfig::neg_fraction`]), labelled as the last class: pairs from two different
//! episodes, and (fraction [`TdcConfig::reverse_fraction`] of the negatives) pairs in reverse
//! order at least [`TdcConfig::reverse_min_gap`] steps apart. Classes are thus balanced, not
//! weighted by how often each `Δt` occurs.
//!
//! Files: `tdc.safetensors` (weights + `norm.state_mean/std`) and `tdc.json`
//! ([`TdcCheckpointConfig`]), written like policy checkpoints (atomic folder, weights hash).

use std::collections::HashMap;
use std::ops::{ControlFlow, Range};
use std::path::{Path, PathBuf};
use std::time::Instant;

use belt_core::{BoxError, NUM_BINS, TemporalBins, TemporalDistance};
use candle_core::{DType, Device, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rayon::prelude::*;
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, CheckpointMetrics, Interval, OPTIM_FILE, ResumeKey};
use crate::data::{LayoutInfo, PlayData};
use crate::error::{LearnError, Result, io_err};
use crate::model::{Mlp, Params, Source};
use crate::policy::{Layer, PlainMlp, dot, has_avx2, read_f32};
use crate::relabel::split_episodes;
use crate::train::{Adam, Csv, Normalizer, TrainProgress, fmt_opt, make_device_ordinal, step_rng};
use crate::train_loop;

/// Weights file of a TDC folder.
pub const TDC_WEIGHTS_FILE: &str = "tdc.safetensors";
/// Config file of a TDC folder.
pub const TDC_CONFIG_FILE: &str = "tdc.json";
/// Folder (under the output folder) of the final TDC.
pub const TDC_DIR: &str = "tdc";
/// Version of the TDC checkpoint format.
pub const TDC_FORMAT_VERSION: u32 = 1;
const CSV_HEADER: &str = "step,train_loss,train_acc,val_loss,val_acc,elapsed_s";
const VAL_SALT: u64 = 0x7dc0_7a1d_0000_0003;
const CHECK_SALT: u64 = 0x7dc0_c4ec_0000_0004;
/// Nodes per rayon task in [`Tdc::predict`].
const CHUNK: usize = 256;

/// TDC training configuration (serde, TOML/JSON friendly; every field has a default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TdcConfig {
    /// Units per hidden layer of each tower.
    pub hidden: usize,
    /// Hidden layers of each tower.
    pub layers: usize,
    /// Embedding size of each tower.
    pub embed: usize,
    /// Hidden units of the pair head (the per-pair cost is about `11 × pair_hidden`).
    pub pair_hidden: usize,
    /// Pairs per batch.
    pub batch: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Clip the global gradient norm to this (0 = off).
    pub grad_clip: f64,
    /// Fraction of pairs that are negatives (last class).
    pub neg_fraction: f64,
    /// Fraction of the negatives that are reversed pairs of one episode (the rest cross
    /// episodes).
    pub reverse_fraction: f64,
    /// Smallest gap of a reversed negative pair.
    pub reverse_min_gap: usize,
    /// Fraction of episodes (of every data folder) held out for validation.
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
}

impl Default for TdcConfig {
    fn default() -> Self {
        Self {
            hidden: 256,
            layers: 2,
            embed: 64,
            pair_hidden: 128,
            batch: 256,
            steps: 20_000,
            lr: 1e-3,
            grad_clip: 1.0,
            neg_fraction: 0.1,
            reverse_fraction: 0.5,
            reverse_min_gap: 32,
            val_fraction: 0.1,
            val_batches: 8,
            eval_every: 250,
            checkpoint_every: 1_000,
            seed: 0,
            cuda_device: None,
        }
    }
}

impl TdcConfig {
    /// The network sizes this configuration gives for `state_dim` entries.
    pub fn dims(&self, state_dim: usize) -> TdcDims {
        TdcDims {
            state_dim,
            hidden: self.hidden,
            layers: self.layers,
            embed: self.embed,
            pair_hidden: self.pair_hidden,
        }
    }

    fn resume_key(&self) -> TdcConfig {
        TdcConfig {
            steps: 0,
            eval_every: 0,
            checkpoint_every: 0,
            cuda_device: None,
            ..self.clone()
        }
    }

    fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(m));
        checkpoint::run_settings!(self)
            .check()
            .or_else(|m| bad(format!("TDC {m}")))?;
        for (name, v) in [
            ("neg_fraction", self.neg_fraction),
            ("reverse_fraction", self.reverse_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("TDC {name} must be in [0, 1], got {v}"));
            }
        }
        Ok(())
    }
}

/// TDC network sizes; stored in every checkpoint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TdcDims {
    /// State entries.
    pub state_dim: usize,
    /// Units per hidden layer of each tower.
    pub hidden: usize,
    /// Hidden layers of each tower.
    pub layers: usize,
    /// Embedding size of each tower.
    pub embed: usize,
    /// Hidden units of the pair head.
    pub pair_hidden: usize,
}

impl TdcDims {
    fn validate(&self) -> Result<()> {
        if self.state_dim == 0
            || self.hidden == 0
            || self.layers == 0
            || self.embed == 0
            || self.pair_hidden == 0
        {
            return Err(LearnError::Config(format!(
                "TDC sizes must be positive, got {self:?}"
            )));
        }
        crate::model::refuse_oversized(
            "TDC",
            self.parameters(),
            "hidden, layers, embed or pair_hidden",
        )
    }

    /// Weights and biases of the network these sizes make: two towers and the pair head.
    fn parameters(&self) -> u128 {
        use crate::model::mlp_parameters;
        let w = |v: usize| v as u128;
        let (hidden, layers, embed) = (w(self.hidden), w(self.layers), w(self.embed));
        let tower = mlp_parameters(w(self.state_dim), hidden, layers, embed);
        let head = mlp_parameters(2 * embed, w(self.pair_hidden), 1, w(NUM_BINS));
        tower.saturating_mul(2).saturating_add(head)
    }

    fn tower_sizes(&self) -> Vec<usize> {
        std::iter::once(self.state_dim)
            .chain(std::iter::repeat_n(self.hidden, self.layers))
            .chain(std::iter::once(self.embed))
            .collect()
    }

    fn head_sizes(&self) -> [usize; 3] {
        [2 * self.embed, self.pair_hidden, NUM_BINS]
    }
}

/// Contents of `tdc.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TdcCheckpointConfig {
    /// Checkpoint format version.
    pub format_version: u32,
    /// Network sizes.
    pub dims: TdcDims,
    /// State layout the TDC was trained on.
    pub layout: LayoutInfo,
    /// Hashes of the training data files, in the order of the data folders, joined by `+`.
    pub data_hash: String,
    /// Environment version string of the (first) training data folder.
    pub env_version: String,
    /// The training configuration.
    pub train: TdcConfig,
    /// Optimiser steps done.
    pub step: usize,
    /// Metrics at that step.
    pub metrics: CheckpointMetrics,
    /// Validation accuracy at that step (argmax class = label).
    pub val_accuracy: Option<f32>,
    /// FNV-1a hash (16 hex digits) of `tdc.safetensors`.
    pub weights_hash: String,
}

/// Reads and parses `tdc.json` of a TDC folder.
pub fn read_tdc_config(dir: &Path) -> Result<TdcCheckpointConfig> {
    let path = dir.join(TDC_CONFIG_FILE);
    let text = crate::error::read_model_file(dir, TDC_CONFIG_FILE, "TDC")?;
    serde_json::from_str(&text).map_err(|source| LearnError::Json { path, source })
}

// ---------------------------------------------------------------------------------------
// Pair sampling
// ---------------------------------------------------------------------------------------

/// One labelled pair: `(data folder, row)` of `x_i` and of `x_j`, and the class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pair {
    /// Data folder and row of the first state.
    pub from: (usize, usize),
    /// Data folder and row of the second state.
    pub to: (usize, usize),
    /// Class index (`< NUM_BINS`).
    pub label: usize,
}

/// Draws labelled pairs from a set of episodes (possibly of several data folders).
#[derive(Clone, Debug)]
pub struct PairSampler {
    episodes: Vec<(usize, Range<usize>)>,
    /// Cumulative episode lengths (for length-weighted episode choice).
    cum: Vec<usize>,
    classes: Vec<usize>,
    longest: usize,
    neg_fraction: f64,
    reverse_fraction: f64,
    reverse_min_gap: usize,
}

impl PairSampler {
    /// A sampler over `episodes` (`(data folder, rows)`); fails if no episode has a row.
    pub fn new(episodes: Vec<(usize, Range<usize>)>, cfg: &TdcConfig) -> Result<Self> {
        let episodes: Vec<_> = episodes
            .into_iter()
            .filter(|(_, r)| !r.is_empty())
            .collect();
        if episodes.is_empty() {
            return Err(LearnError::Config(
                "no non-empty episode to draw TDC pairs from".into(),
            ));
        }
        let mut cum = Vec::with_capacity(episodes.len());
        let mut total = 0;
        for (_, r) in &episodes {
            total += r.len();
            cum.push(total);
        }
        let longest = episodes.iter().map(|(_, r)| r.len()).max().unwrap_or(1);
        let classes = (0..NUM_BINS)
            .filter(|&k| TemporalBins::lower(k) <= (longest - 1) as f64)
            .collect();
        Ok(Self {
            episodes,
            cum,
            classes,
            longest,
            neg_fraction: cfg.neg_fraction,
            reverse_fraction: cfg.reverse_fraction,
            reverse_min_gap: cfg.reverse_min_gap.max(1),
        })
    }

    fn pick_episode(&self, rng: &mut ChaCha8Rng) -> usize {
        let total = *self.cum.last().unwrap_or(&1);
        let u = rng.random_range(0..total);
        self.cum.partition_point(|&c| c <= u)
    }

    /// An episode of at least `min_len` rows (length-weighted, a few tries, then the longest).
    fn pick_long(&self, min_len: usize, rng: &mut ChaCha8Rng) -> usize {
        for _ in 0..64 {
            let e = self.pick_episode(rng);
            if self.episodes[e].1.len() >= min_len {
                return e;
            }
        }
        self.episodes
            .iter()
            .enumerate()
            .max_by_key(|(i, (_, r))| (r.len(), usize::MAX - i))
            .map(|(i, _)| i)
            .unwrap_or(0)
    }

    /// Draws one labelled pair.
    pub fn sample(&self, rng: &mut ChaCha8Rng) -> Pair {
        let last = NUM_BINS - 1;
        if rng.random::<f64>() < self.neg_fraction {
            let can_reverse = self.longest > self.reverse_min_gap;
            let can_cross = self.episodes.len() >= 2;
            let reverse =
                can_reverse && (!can_cross || rng.random::<f64>() < self.reverse_fraction);
            if reverse {
                let e = self.pick_long(self.reverse_min_gap + 1, rng);
                let (d, r) = &self.episodes[e];
                let gap = rng.random_range(self.reverse_min_gap..r.len());
                let i = r.start + rng.random_range(0..r.len() - gap);
                return Pair {
                    from: (*d, i + gap),
                    to: (*d, i),
                    label: last,
                };
            }
            if can_cross {
                let a = self.pick_episode(rng);
                let mut b = self.pick_episode(rng);
                while b == a {
                    b = self.pick_episode(rng);
                }
                let (da, ra) = &self.episodes[a];
                let (db, rb) = &self.episodes[b];
                return Pair {
                    from: (*da, rng.random_range(ra.clone())),
                    to: (*db, rng.random_range(rb.clone())),
                    label: last,
                };
            }
        }
        let k = self.classes[rng.random_range(0..self.classes.len())];
        let lo = TemporalBins::lower(k) as usize;
        let e = self.pick_long(lo + 1, rng);
        let (d, r) = &self.episodes[e];
        let max_dt = r.len() - 1;
        let hi = if k == last {
            max_dt
        } else {
            (TemporalBins::upper(k) as usize - 1).min(max_dt)
        };
        let dt = if lo >= hi {
            lo.min(max_dt)
        } else {
            rng.random_range(lo..=hi)
        };
        let i = r.start + rng.random_range(0..r.len() - dt);
        Pair {
            from: (*d, i),
            to: (*d, i + dt),
            label: TemporalBins::bin_of(dt as f64),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Candle network and training
// ---------------------------------------------------------------------------------------

struct TdcNet {
    params: Params,
    node: Mlp,
    goal: Mlp,
    head: Mlp,
}

impl TdcNet {
    fn new(dims: &TdcDims, mut src: Source<'_>, dev: &Device) -> Result<Self> {
        dims.validate()?;
        let mut p = Params::default();
        let tower = dims.tower_sizes();
        let node = Mlp::new(&mut p, "tdc.node", &tower, &mut src, dev)?;
        let goal = Mlp::new(&mut p, "tdc.goal", &tower, &mut src, dev)?;
        let head = Mlp::new(&mut p, "tdc.head", &dims.head_sizes(), &mut src, dev)?;
        Ok(Self {
            params: p,
            node,
            goal,
            head,
        })
    }

    /// `xi`, `xj`: `[B, S]` normalised states → `[B, NUM_BINS]` logits.
    fn logits(&self, xi: &Tensor, xj: &Tensor) -> Result<Tensor> {
        let e = self.node.forward(xi)?;
        let g = self.goal.forward(xj)?;
        self.head.forward(&Tensor::cat(&[&e, &g], 1)?)
    }

    fn tensors(&self) -> HashMap<String, Tensor> {
        self.params
            .vars
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect()
    }
}

struct PairBatch {
    xi: Tensor,
    xj: Tensor,
    labels: Tensor,
}

fn build_batch(
    data: &[PlayData],
    norm: &Normalizer,
    pairs: &[Pair],
    dev: &Device,
) -> Result<PairBatch> {
    let s = norm.mean.len();
    let n = pairs.len();
    let (mut xi, mut xj) = (Vec::with_capacity(n * s), Vec::with_capacity(n * s));
    let mut labels = Vec::with_capacity(n);
    for p in pairs {
        norm.apply(data[p.from.0].state(p.from.1), &mut xi);
        norm.apply(data[p.to.0].state(p.to.1), &mut xj);
        labels.push(p.label as u32);
    }
    Ok(PairBatch {
        xi: Tensor::from_vec(xi, (n, s), dev)?,
        xj: Tensor::from_vec(xj, (n, s), dev)?,
        labels: Tensor::from_vec(labels, n, dev)?,
    })
}

/// Loss and accuracy of one batch.
fn batch_loss(net: &TdcNet, b: &PairBatch) -> Result<(Tensor, f32)> {
    let logits = net.logits(&b.xi, &b.xj)?;
    let loss = candle_nn::loss::cross_entropy(&logits, &b.labels)?;
    let pred = logits.argmax(1)?;
    let hits = pred
        .eq(&b.labels)?
        .to_dtype(DType::F32)?
        .mean_all()?
        .to_scalar::<f32>()?;
    Ok((loss, hits))
}

/// Normalisation over the rows of the given episodes of several data folders (the same
/// statistics as the policy's, with the same floor on the standard deviation).
fn fit_normalizer(data: &[PlayData], episodes: &[(usize, Range<usize>)]) -> Normalizer {
    let s = data.first().map(PlayData::state_dim).unwrap_or(0);
    let (mut sum, mut sq, mut n) = (vec![0f64; s], vec![0f64; s], 0f64);
    for (d, r) in episodes {
        for row in r.clone() {
            for (j, &v) in data[*d].state(row).iter().enumerate() {
                sum[j] += f64::from(v);
                sq[j] += f64::from(v) * f64::from(v);
            }
            n += 1.0;
        }
    }
    let n = n.max(1.0);
    let mean = sum.iter().map(|v| (v / n) as f32).collect();
    let std = sum
        .iter()
        .zip(&sq)
        .map(|(m, q)| {
            let mu = m / n;
            ((q / n - mu * mu).max(0.0).sqrt() as f32).max(1e-3)
        })
        .collect();
    Normalizer::new(mean, std)
}

/// Train/validation episodes of every folder, split per folder with `split_episodes`.
type EpisodeList = Vec<(usize, Range<usize>)>;

fn split_all(data: &[PlayData], val_fraction: f64, seed: u64) -> (EpisodeList, EpisodeList) {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (d, pd) in data.iter().enumerate() {
        let (t, v) = split_folder(pd, d, val_fraction, seed);
        train.extend(t.into_iter().map(|e| (d, pd.episodes[e].clone())));
        val.extend(v.into_iter().map(|e| (d, pd.episodes[e].clone())));
    }
    (train, val)
}

/// The (training, validation) episode indices of `pd`, the `index`-th data folder of a TDC's
/// training: the split training made and [`tdc_check`] reproduces.
fn split_folder(
    pd: &PlayData,
    index: usize,
    val_fraction: f64,
    seed: u64,
) -> (Vec<usize>, Vec<usize>) {
    split_episodes(pd.episodes.len(), val_fraction, seed ^ index as u64)
}

/// Result of [`train_tdc`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TdcTrainReport {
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
    /// Last validation accuracy.
    pub final_val_accuracy: Option<f32>,
    /// Wall time of this run, seconds.
    pub wall_s: f64,
    /// Pairs per second in this run.
    pub pairs_per_s: f64,
    /// Folder of the final TDC (`out_dir/tdc`), or the last checkpoint if interrupted.
    pub tdc_dir: PathBuf,
}

/// Trains a TDC on pairs from the episodes of `data_dirs` (play-data folders, e.g. play data
/// and D_π rollouts; all with the same layout), writing checkpoints under
/// `out_dir/checkpoints`, `out_dir/losses.csv` and the final TDC in `out_dir/tdc`.
///
/// Resumes from the newest checkpoint of the same configuration and data (another one is a
/// [`LearnError::ResumeMismatch`]); every step's pairs come from `ChaCha8(seed)` stream
/// `step + 1`, so a resumed run equals an uninterrupted one on CPU. `progress` is called after
/// every step (`samples_per_s` counts pairs); `Break` checkpoints and stops.
pub fn train_tdc(
    cfg: &TdcConfig,
    data_dirs: &[&Path],
    out_dir: &Path,
    progress: impl FnMut(&TrainProgress) -> ControlFlow<()>,
) -> Result<TdcTrainReport> {
    cfg.validate()?;
    let start = Instant::now();
    let device = make_device_ordinal(cfg.cuda_device)?;
    let data = PlayData::load_each(data_dirs, "TDC training", false)?;
    let s = data[0].state_dim();
    let dims = cfg.dims(s);
    dims.validate()?;
    let (train_eps, val_eps) = split_all(&data, cfg.val_fraction, cfg.seed);
    let train_sampler = PairSampler::new(train_eps.clone(), cfg)?;
    let val_sampler = PairSampler::new(val_eps, cfg).ok();
    let meta = &data[0].sidecar.meta;
    let data_hash = data
        .iter()
        .map(|d| d.sidecar.data_hash.as_str())
        .collect::<Vec<_>>()
        .join("+");

    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    let ck_root = out_dir.join(crate::train::CHECKPOINTS_DIR);
    let base = TdcCheckpointConfig {
        format_version: TDC_FORMAT_VERSION,
        dims: dims.clone(),
        layout: meta.layout.clone(),
        data_hash,
        env_version: meta.env_version.clone(),
        train: cfg.clone(),
        step: 0,
        metrics: CheckpointMetrics::default(),
        val_accuracy: None,
        weights_hash: String::new(),
    };

    let existing = checkpoint::list_checkpoints(&ck_root)?;
    let (net, norm, adam, start_step, prior, resumed_from, last_good) =
        if let Some((step, dir)) = existing.last() {
            let old = read_tdc_config(dir)?;
            check_resume(dir, &old, &base)?;
            let wpath = dir.join(TDC_WEIGHTS_FILE);
            let bytes = checkpoint::read_hashed_bytes(&wpath, &old.weights_hash, TDC_CONFIG_FILE)?;
            let map = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| {
                LearnError::CorruptCheckpoint {
                    path: wpath.clone(),
                    reason: e.to_string(),
                }
            })?;
            let net = TdcNet::new(&dims, Source::Load(&map), &device)?;
            let norm = Normalizer::from_tensors(&map, s, &wpath)?;
            let opt_path = dir.join(OPTIM_FILE);
            let opt_map = checkpoint::load_tensors(&opt_path)?;
            let mut adam = Adam::new(&net.params.vars, cfg.lr)?;
            adam.load(&net.params.vars, &opt_map, *step, &opt_path)?;
            tracing::info!(step, dir = %dir.display(), "resuming TDC from checkpoint");
            let prior = (old.metrics.clone(), old.val_accuracy);
            (
                net,
                norm,
                adam,
                *step,
                prior,
                Some(*step),
                Some(dir.clone()),
            )
        } else {
            checkpoint::refuse_fresh_start_over(out_dir, TDC_DIR, "TDC")?;
            let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
            let net = TdcNet::new(&dims, Source::Init(&mut init_rng), &device)?;
            let norm = fit_normalizer(&data, &train_eps);
            let adam = Adam::new(&net.params.vars, cfg.lr)?;
            (net, norm, adam, 0, Default::default(), None, None)
        };
    let val_batches: Vec<PairBatch> = match &val_sampler {
        Some(vs) => {
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ VAL_SALT);
            (0..cfg.val_batches)
                .map(|_| {
                    let pairs: Vec<Pair> = (0..cfg.batch).map(|_| vs.sample(&mut rng)).collect();
                    build_batch(&data, &norm, &pairs, &device)
                })
                .collect::<Result<_>>()?
        }
        None => Vec::new(),
    };
    let csv = Csv::open_with_header(
        out_dir.join(crate::train::LOSSES_CSV),
        CSV_HEADER,
        start_step,
    )?;
    // Loss and accuracy since the last evaluation (a resumed run goes on with its checkpoint's).
    let interval = prior
        .0
        .interval
        .resumed(2, last_good.as_deref().unwrap_or(out_dir))?;
    let checkpoints = checkpoint::Checkpoints::new(
        ck_root,
        (cfg.steps, cfg.eval_every, cfg.checkpoint_every),
        start_step,
        last_good,
    );
    let mut trainee = TdcTrainee {
        cfg,
        data: &data,
        net,
        norm,
        adam,
        sampler: &train_sampler,
        val_batches: &val_batches,
        device: &device,
        base,
        // A resumed run reports its checkpoint's metrics until it evaluates again.
        metrics: (prior.0.train_loss, prior.0.val_loss, prior.1),
    };
    let run = train_loop::Run {
        steps: cfg.steps,
        start_step,
        samples_per_step: cfg.batch,
        debug_nan_at_step: None,
        start,
        prior_wall: prior.0.wall_s,
        csv: &csv,
        model: (out_dir.join(TDC_DIR), (TDC_WEIGHTS_FILE, TDC_CONFIG_FILE)),
    };
    let ended = train_loop::run(&mut trainee, run, checkpoints, interval, progress)?;
    let (final_train_loss, final_val_loss, final_val_accuracy) = trainee.metrics;
    Ok(TdcTrainReport {
        steps: ended.step,
        resumed_from,
        interrupted: ended.interrupted,
        final_train_loss,
        final_val_loss,
        final_val_accuracy,
        wall_s: ended.wall_s,
        pairs_per_s: ended.samples_per_s(start_step, cfg.batch),
        tdc_dir: ended.model_dir,
    })
}

/// The TDC's part of the training loop ([`train_loop::run`]).
struct TdcTrainee<'a> {
    cfg: &'a TdcConfig,
    data: &'a [PlayData],
    net: TdcNet,
    norm: Normalizer,
    adam: Adam,
    sampler: &'a PairSampler,
    val_batches: &'a [PairBatch],
    device: &'a Device,
    /// The checkpoint configuration, its step and metrics set at each write.
    base: TdcCheckpointConfig,
    /// Training loss, validation loss and validation accuracy at the last evaluation.
    metrics: (Option<f32>, Option<f32>, Option<f32>),
}

impl train_loop::Trainee for TdcTrainee<'_> {
    /// The loss and the batch's accuracy.
    type Loss = (Tensor, f32);

    fn loss(&mut self, step: usize) -> Result<(f32, Self::Loss)> {
        let mut rng = step_rng(self.cfg.seed, step);
        let pairs: Vec<Pair> = (0..self.cfg.batch)
            .map(|_| self.sampler.sample(&mut rng))
            .collect();
        let batch = build_batch(self.data, &self.norm, &pairs, self.device)?;
        let (loss, hit) = batch_loss(&self.net, &batch)?;
        Ok((loss.to_scalar::<f32>()?, (loss, hit)))
    }

    fn update(&mut self, _step: usize, value: f32, (loss, hit): Self::Loss) -> Result<Vec<f64>> {
        let grads = loss.backward()?;
        self.adam
            .step(&self.net.params.vars, &grads, self.cfg.grad_clip)?;
        Ok(vec![f64::from(value), f64::from(hit)])
    }

    fn evaluate(&mut self, interval: &Interval) -> Result<(Option<f32>, String)> {
        self.metrics.0 = Some(interval.mean(0) as f32);
        let mut val_now = None;
        if !self.val_batches.is_empty() {
            let (mut tl, mut ta) = (0f64, 0f64);
            for vb in self.val_batches {
                let (l, a) = batch_loss(&self.net, vb)?;
                tl += f64::from(l.to_scalar::<f32>()?);
                ta += f64::from(a);
            }
            let nv = self.val_batches.len() as f64;
            self.metrics.1 = Some((tl / nv) as f32);
            self.metrics.2 = Some((ta / nv) as f32);
            val_now = self.metrics.1;
        }
        let (train, val, val_acc) = self.metrics;
        let columns = format!(
            "{},{},{},{}",
            fmt_opt(train),
            fmt_opt(Some(interval.mean(1) as f32)),
            fmt_opt(val),
            fmt_opt(val_acc),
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
        let mut weights = self.net.tensors();
        weights.extend(self.norm.tensors()?);
        self.base.step = step;
        self.base.metrics = CheckpointMetrics {
            train_loss: self.metrics.0,
            val_loss: self.metrics.1,
            wall_s,
            interval: interval.cloned().unwrap_or_default(),
        };
        self.base.val_accuracy = self.metrics.2;
        let opt = interval.map(|_| self.adam.tensors(&self.net.params.vars));
        checkpoint::write_checkpoint_files(
            dir,
            (TDC_WEIGHTS_FILE, TDC_CONFIG_FILE),
            &mut self.base,
            |c, h| c.weights_hash = h,
            &weights,
            opt.as_ref(),
        )
    }
}

fn check_resume(dir: &Path, old: &TdcCheckpointConfig, new: &TdcCheckpointConfig) -> Result<()> {
    fn key(c: &TdcCheckpointConfig) -> ResumeKey<'_> {
        ResumeKey {
            layout_hash: &c.layout.hash,
            data_hash: &c.data_hash,
            dims: serde_json::to_string(&c.dims).unwrap_or_default(),
            train: serde_json::to_string(&c.train.resume_key()).unwrap_or_default(),
        }
    }
    crate::checkpoint::check_resume_key(dir, "TDC training config", &key(old), &key(new))
}

// ---------------------------------------------------------------------------------------
// Plain-f32 inference
// ---------------------------------------------------------------------------------------

/// A trained TDC for inference, with the per-node cache of [`TemporalDistance`].
#[derive(Clone)]
pub struct Tdc {
    config: TdcCheckpointConfig,
    dir: PathBuf,
    node: PlainMlp,
    goal: PlainMlp,
    /// `pair_hidden × embed`: the node half of the head's first layer.
    w1e: Vec<f32>,
    /// `pair_hidden × embed`: the goal half.
    w1g: Vec<f32>,
    b1: Vec<f32>,
    /// `NUM_BINS × pair_hidden`.
    w2: Vec<f32>,
    /// `w2` in blocks of eight hidden units, `[pair_hidden / 8][NUM_BINS][8]`, for
    /// [`dots_by_bin`] (empty when `pair_hidden` is not a multiple of 8).
    w2_blocked: Vec<f32>,
    b2: [f32; NUM_BINS],
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    /// `len × pair_hidden`: `W₁ₑ E(x_i)` per inserted node.
    cache: Vec<f32>,
    parallel_threshold: usize,
    /// Whether the CPU has AVX2 and FMA (checked at load).
    avx2: bool,
}

impl std::fmt::Debug for Tdc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tdc")
            .field("dir", &self.dir)
            .field("dims", &self.config.dims)
            .field("nodes", &self.len())
            .finish_non_exhaustive()
    }
}

impl Tdc {
    /// Loads a TDC folder (`tdc.json` + `tdc.safetensors`).
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let config = read_tdc_config(dir)?;
        config.dims.validate()?;
        let path = dir.join(TDC_WEIGHTS_FILE);
        let bytes = checkpoint::read_hashed_bytes(&path, &config.weights_hash, TDC_CONFIG_FILE)?;
        let st = SafeTensors::deserialize(&bytes).map_err(|e| LearnError::CorruptCheckpoint {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let d = &config.dims;
        let get = |name: &str, shape: &[usize]| read_f32(&st, name, shape, &path);
        let mlp = |prefix: &str, sizes: &[usize]| -> Result<PlainMlp> {
            let layers = sizes
                .windows(2)
                .enumerate()
                .map(|(i, w)| {
                    Ok(Layer {
                        w: get(&format!("{prefix}.l{i}.w"), &[w[1], w[0]])?,
                        b: get(&format!("{prefix}.l{i}.b"), &[w[1]])?,
                        inp: w[0],
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(PlainMlp { layers })
        };
        let tower = d.tower_sizes();
        let node = mlp("tdc.node", &tower)?;
        let goal = mlp("tdc.goal", &tower)?;
        let (e, p) = (d.embed, d.pair_hidden);
        let w1 = get("tdc.head.l0.w", &[p, 2 * e])?;
        let (mut w1e, mut w1g) = (Vec::with_capacity(p * e), Vec::with_capacity(p * e));
        for row in w1.chunks_exact(2 * e) {
            w1e.extend_from_slice(&row[..e]);
            w1g.extend_from_slice(&row[e..]);
        }
        let b2v = get("tdc.head.l1.b", &[NUM_BINS])?;
        let mut b2 = [0f32; NUM_BINS];
        b2.copy_from_slice(&b2v);
        let std = get("norm.state_std", &[d.state_dim])?;
        let w2 = get("tdc.head.l1.w", &[NUM_BINS, p])?;
        Ok(Self {
            b1: get("tdc.head.l0.b", &[p])?,
            w2_blocked: block_bins(&w2, p),
            w2,
            mean: get("norm.state_mean", &[d.state_dim])?,
            inv_std: std.iter().map(|v| 1.0 / v).collect(),
            w1e,
            w1g,
            b2,
            node,
            goal,
            cache: Vec::new(),
            parallel_threshold: 1024,
            avx2: has_avx2(),
            dir: dir.to_path_buf(),
            config,
        })
    }

    /// [`Tdc::load`], failing with [`LearnError::LayoutMismatch`] unless the TDC was trained
    /// on `layout` (same hash).
    pub fn load_for_layout(dir: impl AsRef<Path>, layout: &LayoutInfo) -> Result<Self> {
        let dir = dir.as_ref();
        let config = read_tdc_config(dir)?;
        if config.layout.hash != layout.hash {
            return Err(LearnError::LayoutMismatch {
                path: dir.to_path_buf(),
                expected: layout.hash.clone(),
                actual: config.layout.hash,
            });
        }
        Self::load(dir)
    }

    /// The checkpoint's configuration.
    pub fn config(&self) -> &TdcCheckpointConfig {
        &self.config
    }

    /// State entries expected.
    pub fn state_dim(&self) -> usize {
        self.config.dims.state_dim
    }

    /// Node count from which [`TemporalDistance::predict`] runs on rayon (default 1024).
    pub fn parallel_threshold(&self) -> usize {
        self.parallel_threshold
    }

    /// Sets the node count from which predictions run in parallel (`usize::MAX`: never).
    pub fn set_parallel_threshold(&mut self, nodes: usize) {
        self.parallel_threshold = nodes;
    }

    fn check(&self, what: &str, actual: usize, expected: usize) -> Result<()> {
        if actual != expected {
            return Err(LearnError::Shape {
                what: format!("{what} for TDC {}", self.dir.display()),
                expected: expected.to_string(),
                actual: actual.to_string(),
            });
        }
        Ok(())
    }

    /// Runs one tower and its half of the head's first layer: `out = W x_half · T(x) (+ b)`.
    fn half(
        &self,
        tower: &PlainMlp,
        w: &[f32],
        bias: Option<&[f32]>,
        x: &[f32],
        out: &mut Vec<f32>,
    ) -> Result<()> {
        self.check("state", x.len(), self.state_dim())?;
        let width = tower.width();
        let mut input: Vec<f32> = Vec::with_capacity(x.len());
        input.extend(
            x.iter()
                .zip(self.mean.iter().zip(&self.inv_std))
                .map(|(v, (m, is))| (v - m) * is),
        );
        let (mut a, mut b) = (vec![0f32; width], vec![0f32; width]);
        let emb = tower.forward(&input, &mut a, &mut b);
        let e = self.config.dims.embed;
        for (o, row) in w.chunks_exact(e).enumerate() {
            out.push(dot(row, emb) + bias.map_or(0.0, |b| b[o]));
        }
        Ok(())
    }

    /// Class probabilities of `rows.len()` nodes with cached `us` (`rows × pair_hidden`)
    /// against the goal half `v`; uses the AVX2 build of the same code where the CPU has it
    /// (same operations in the same order, so the same bits).
    /// With `picks`, row `k` is node `picks[k]` of `us` instead of node `k`.
    fn rows(&self, us: &[f32], picks: Option<&[u32]>, v: &[f32], rows: &mut [[f32; NUM_BINS]]) {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is true only if the CPU reported AVX2 and FMA at load.
            unsafe { self.rows_avx2(us, picks, v, rows) };
            return;
        }
        self.rows_plain(us, picks, v, rows);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows_avx2(
        &self,
        us: &[f32],
        picks: Option<&[u32]>,
        v: &[f32],
        rows: &mut [[f32; NUM_BINS]],
    ) {
        self.rows_plain(us, picks, v, rows);
    }

    #[inline(always)]
    fn rows_plain(
        &self,
        us: &[f32],
        picks: Option<&[u32]>,
        v: &[f32],
        rows: &mut [[f32; NUM_BINS]],
    ) {
        let p = v.len();
        let mut h = [0f32; 512];
        let mut heap = Vec::new();
        let h: &mut [f32] = if p <= h.len() {
            &mut h[..p]
        } else {
            heap.resize(p, 0.0);
            &mut heap
        };
        match picks {
            None => {
                for (o, u) in rows.iter_mut().zip(us.chunks_exact(p)) {
                    self.pair_probs(u, v, h, o);
                }
            }
            Some(picks) => {
                for (o, &i) in rows.iter_mut().zip(picks) {
                    let i = i as usize;
                    self.pair_probs(&us[i * p..(i + 1) * p], v, h, o);
                }
            }
        }
    }

    #[inline(always)]
    fn pair_probs(&self, u: &[f32], v: &[f32], h: &mut [f32], out: &mut [f32; NUM_BINS]) {
        for ((hk, a), b) in h.iter_mut().zip(u).zip(v) {
            *hk = (a + b).max(0.0);
        }
        let p = h.len();
        if !self.w2_blocked.is_empty() {
            dots_by_bin(&self.w2_blocked, h, out);
        } else {
            for (c, o) in out.iter_mut().enumerate() {
                *o = dot(&self.w2[c * p..(c + 1) * p], h);
            }
        }
        let mut max = f32::NEG_INFINITY;
        for (o, b) in out.iter_mut().zip(&self.b2) {
            *o += b;
            max = max.max(*o);
        }
        let mut sum = 0.0;
        for o in out.iter_mut() {
            let x = *o - max;
            *o = if x < EXP_ZERO_BELOW { 0.0 } else { x.exp() };
            sum += *o;
        }
        let inv = 1.0 / sum;
        for o in out.iter_mut() {
            *o *= inv;
        }
    }

    /// Class probabilities of the temporal distance from `from` to `to` (one pair, no cache).
    pub fn probs(&self, from: &[f32], to: &[f32]) -> Result<[f32; NUM_BINS]> {
        let p = self.config.dims.pair_hidden;
        let (mut u, mut v) = (Vec::with_capacity(p), Vec::with_capacity(p));
        self.half(&self.node, &self.w1e, None, from, &mut u)?;
        self.half(&self.goal, &self.w1g, Some(&self.b1), to, &mut v)?;
        let mut out = [[0f32; NUM_BINS]];
        self.rows(&u, None, &v, &mut out);
        Ok(out[0])
    }

    /// [`TemporalDistance::insert`] with this crate's error type.
    pub fn insert_node(&mut self, observation: &[f32]) -> Result<()> {
        let mut cache = std::mem::take(&mut self.cache);
        let r = self.half(&self.node, &self.w1e, None, observation, &mut cache);
        self.cache = cache;
        r
    }

    /// [`TemporalDistance::predict`] with this crate's error type.
    pub fn predict_nodes(&self, goal: &[f32], out: &mut [[f32; NUM_BINS]]) -> Result<()> {
        let p = self.config.dims.pair_hidden;
        let n = self.cache.len() / p;
        self.check("prediction rows (one per inserted node)", out.len(), n)?;
        let mut v = Vec::with_capacity(p);
        self.half(&self.goal, &self.w1g, Some(&self.b1), goal, &mut v)?;
        let run = |(rows, us): (&mut [[f32; NUM_BINS]], &[f32])| self.rows(us, None, &v, rows);
        if n >= self.parallel_threshold {
            out.par_chunks_mut(CHUNK)
                .zip(self.cache.par_chunks(CHUNK * p))
                .for_each(run);
        } else {
            out.chunks_mut(CHUNK)
                .zip(self.cache.chunks(CHUNK * p))
                .for_each(run);
        }
        Ok(())
    }

    /// [`TemporalDistance::predict_ordered`] with this crate's error type: the nodes are
    /// evaluated a block at a time (in parallel within a block from
    /// [`Tdc::parallel_threshold`] nodes on), and no block after the one where `visit` stops.
    pub fn predict_nodes_ordered(
        &self,
        goal: &[f32],
        order: &[u32],
        visit: &mut dyn FnMut(usize, &[f32; NUM_BINS]) -> bool,
    ) -> Result<()> {
        let p = self.config.dims.pair_hidden;
        let n = self.cache.len() / p;
        if let Some(&bad) = order.iter().find(|&&i| i as usize >= n) {
            return Err(LearnError::Shape {
                what: format!("node index for TDC {}", self.dir.display()),
                expected: format!("below {n} (the inserted nodes)"),
                actual: bad.to_string(),
            });
        }
        let mut v = Vec::with_capacity(p);
        self.half(&self.goal, &self.w1g, Some(&self.b1), goal, &mut v)?;
        let parallel = n >= self.parallel_threshold;
        let block = if parallel {
            ORDERED_BLOCK_PARALLEL
        } else {
            ORDERED_BLOCK
        };
        let mut rows = vec![[0f32; NUM_BINS]; block.min(order.len())];
        for picks in order.chunks(block) {
            let rows = &mut rows[..picks.len()];
            if parallel {
                rows.par_chunks_mut(ORDERED_BLOCK)
                    .zip(picks.par_chunks(ORDERED_BLOCK))
                    .for_each(|(r, ix)| self.rows(&self.cache, Some(ix), &v, r));
            } else {
                self.rows(&self.cache, Some(picks), &v, rows);
            }
            for (&i, r) in picks.iter().zip(rows.iter()) {
                if !visit(i as usize, r) {
                    return Ok(());
                }
            }
        }
        Ok(())
    }
}

/// Nodes per block of [`Tdc::predict_nodes_ordered`] (and per task within a parallel block).
const ORDERED_BLOCK: usize = 64;
/// Nodes per block of [`Tdc::predict_nodes_ordered`] when it runs in parallel.
const ORDERED_BLOCK_PARALLEL: usize = 4 * ORDERED_BLOCK;

/// `-0x1.9d1d9ep6 = ln 2^-149`: below it `exp(x)` is at most the smallest subnormal `f32`
/// (+0 below `ln 2^-150`), and glibc computes it on a slow path that sets `errno`. The pair
/// head takes +0 there: a probability under 1.5e-45 beside one of at least 0.1.
const EXP_ZERO_BELOW: f32 = f32::from_bits(0xc2ce_8ecf);

/// `w` (`NUM_BINS × p`, row-major) regrouped for [`dots_by_bin`]: `[p / 8][NUM_BINS][8]`;
/// empty when `p` is not a multiple of 8.
fn block_bins(w: &[f32], p: usize) -> Vec<f32> {
    if p == 0 || p % 8 != 0 || w.len() != NUM_BINS * p {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(w.len());
    for i in 0..p / 8 {
        for c in 0..NUM_BINS {
            out.extend_from_slice(&w[c * p + i * 8..c * p + i * 8 + 8]);
        }
    }
    out
}

/// `out[c] = dot(w[c], h)` for every bin `c` at once, from the [`block_bins`] layout: each bin
/// sums in [`dot`]'s order (eight lanes, then lane by lane), so the bits are the same, but the
/// bins' ten accumulations run side by side over contiguous weights instead of one after
/// another (one chain of dependent adds per bin).
#[inline(always)]
fn dots_by_bin(blocked: &[f32], h: &[f32], out: &mut [f32; NUM_BINS]) {
    let mut acc = [[0f32; 8]; NUM_BINS];
    for (hx, block) in h.chunks_exact(8).zip(blocked.chunks_exact(8 * NUM_BINS)) {
        let hx: &[f32; 8] = hx.try_into().expect("chunks of 8");
        for (a, wx) in acc.iter_mut().zip(block.chunks_exact(8)) {
            let wx: &[f32; 8] = wx.try_into().expect("chunks of 8");
            for l in 0..8 {
                a[l] += wx[l] * hx[l];
            }
        }
    }
    for (o, a) in out.iter_mut().zip(&acc) {
        *o = a.iter().sum::<f32>();
    }
}

impl TemporalDistance for Tdc {
    fn clear(&mut self) {
        self.cache.clear();
    }

    fn insert(&mut self, observation: &[f32]) -> std::result::Result<(), BoxError> {
        Ok(self.insert_node(observation)?)
    }

    fn len(&self) -> usize {
        self.cache.len() / self.config.dims.pair_hidden
    }

    fn predict(
        &self,
        goal: &[f32],
        out: &mut [[f32; NUM_BINS]],
    ) -> std::result::Result<(), BoxError> {
        Ok(self.predict_nodes(goal, out)?)
    }

    fn predict_ordered(
        &self,
        goal: &[f32],
        order: &[u32],
        visit: &mut dyn FnMut(usize, &[f32; NUM_BINS]) -> bool,
    ) -> std::result::Result<(), BoxError> {
        Ok(self.predict_nodes_ordered(goal, order, visit)?)
    }
}

// ---------------------------------------------------------------------------------------
// Held-out check
// ---------------------------------------------------------------------------------------

/// Accuracy of a TDC on pairs from held-out episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TdcCheckReport {
    /// Pairs evaluated.
    pub pairs: usize,
    /// Data folders the TDC was not trained on (by their hashes): every episode of them is
    /// used. A folder it was trained on gives its validation episodes.
    pub unseen_folders: usize,
    /// True if every pair comes from episodes the TDC did not train on (validation episodes of
    /// its training folders, or unseen folders); false when a training folder has no
    /// validation episodes and its training episodes were used.
    pub held_out: bool,
    /// Fraction of pairs whose most likely class is the label.
    pub accuracy: f64,
    /// Fraction whose most likely class is within one bin of the label.
    pub within_one: f64,
    /// Mean negative log-likelihood of the label.
    pub nll: f64,
    /// `confusion[label][predicted]` counts.
    pub confusion: Vec<Vec<u64>>,
    /// Accuracy per label class (`None` where no pair had that label).
    pub per_class_accuracy: Vec<Option<f64>>,
}

/// Evaluates the TDC in `tdc_dir` on `pairs` pairs drawn (as in training) from `data_dirs`: the
/// held-out episodes of the folders it was trained on (known by their hashes, in any order),
/// by the split recorded in its config, and every episode of the folders it was not.
pub fn tdc_check(
    tdc_dir: &Path,
    data_dirs: &[&Path],
    pairs: usize,
    seed: u64,
) -> Result<TdcCheckReport> {
    let tdc = Tdc::load(tdc_dir)?;
    let data = PlayData::load_each(data_dirs, "a TDC check", false)?;
    if data[0].sidecar.meta.layout.hash != tdc.config.layout.hash {
        return Err(LearnError::LayoutMismatch {
            path: tdc_dir.to_path_buf(),
            expected: data[0].sidecar.meta.layout.hash.clone(),
            actual: tdc.config.layout.hash.clone(),
        });
    }
    let cfg = &tdc.config.train;
    // A folder among the TDC's training data (known by its hash) gives its validation
    // episodes, split as in training; a folder it was not trained on gives every episode.
    let recorded: Vec<&str> = tdc.config.data_hash.split('+').collect();
    let (mut episodes, mut held_out, mut unseen_folders) = (Vec::new(), true, 0);
    for (d, pd) in data.iter().enumerate() {
        let picked = match recorded.iter().position(|h| *h == pd.sidecar.data_hash) {
            Some(i) => {
                let (t, v) = split_folder(pd, i, cfg.val_fraction, cfg.seed);
                if v.is_empty() {
                    held_out = false;
                    t
                } else {
                    v
                }
            }
            None => {
                unseen_folders += 1;
                (0..pd.episodes.len()).collect()
            }
        };
        episodes.extend(picked.into_iter().map(|e| (d, pd.episodes[e].clone())));
    }
    let sampler = PairSampler::new(episodes, cfg)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ CHECK_SALT);
    let mut confusion = vec![vec![0u64; NUM_BINS]; NUM_BINS];
    let (mut hits, mut near, mut nll) = (0usize, 0usize, 0f64);
    for _ in 0..pairs {
        let p = sampler.sample(&mut rng);
        let pr = tdc.probs(data[p.from.0].state(p.from.1), data[p.to.0].state(p.to.1))?;
        let pred = argmax(&pr);
        confusion[p.label][pred] += 1;
        hits += usize::from(pred == p.label);
        near += usize::from(pred.abs_diff(p.label) <= 1);
        nll -= f64::from(pr[p.label].max(1e-12)).ln();
    }
    let n = pairs.max(1) as f64;
    let per_class_accuracy = confusion
        .iter()
        .enumerate()
        .map(|(k, row)| {
            let t: u64 = row.iter().sum();
            (t > 0).then(|| row[k] as f64 / t as f64)
        })
        .collect();
    Ok(TdcCheckReport {
        pairs,
        unseen_folders,
        held_out,
        accuracy: hits as f64 / n,
        within_one: near as f64 / n,
        nll: nll / n,
        confusion,
        per_class_accuracy,
    })
}

fn argmax(p: &[f32; NUM_BINS]) -> usize {
    let mut best = 0;
    for (k, v) in p.iter().enumerate() {
        if *v > p[best] {
            best = k;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic;

    #[test]
    fn a_tdcs_parameter_count_is_its_networks_and_an_oversized_one_is_refused() {
        let dims = TdcDims {
            state_dim: 7,
            hidden: 16,
            layers: 2,
            embed: 8,
            pair_hidden: 12,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let net = TdcNet::new(&dims, Source::Init(&mut rng), &Device::Cpu).unwrap();
        let count: usize = net.params.vars.iter().map(|(_, v)| v.elem_count()).sum();
        assert_eq!(dims.parameters(), count as u128);
        dims.validate().unwrap();
        let huge = TdcDims {
            hidden: 100_000,
            ..dims
        };
        let e = huge.validate().unwrap_err().to_string();
        assert!(e.contains("the TDC network would have"), "{e}");
        let absurd = TdcDims {
            layers: usize::MAX,
            ..dims
        };
        assert!(absurd.validate().is_err());
    }

    /// Below `EXP_ZERO_BELOW` the exponential is at most the smallest subnormal.
    #[test]
    fn exp_is_at_most_the_smallest_subnormal_below_the_threshold() {
        // The smallest subnormal, 2^-149, from its bits (a debug build's powi gives 0).
        assert!((EXP_ZERO_BELOW - f32::from_bits(1).ln()).abs() < 1e-4);
        assert!(f64::from(EXP_ZERO_BELOW.next_down()).exp() < f64::from(f32::from_bits(1)));
        assert!(f64::from(EXP_ZERO_BELOW.next_up()).exp() >= f64::from(f32::from_bits(1)) * 0.999);
    }

    /// The bins' interleaved dot products are bit for bit the one-bin-at-a-time ones.
    #[test]
    fn dots_by_bin_are_the_same_bits_as_one_dot_per_bin() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for p in [8, 64, 128] {
            let w: Vec<f32> = (0..NUM_BINS * p)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let h: Vec<f32> = (0..p).map(|_| rng.random_range(0.0..2.0)).collect();
            let mut out = [0f32; NUM_BINS];
            dots_by_bin(&block_bins(&w, p), &h, &mut out);
            for (c, o) in out.iter().enumerate() {
                let one = dot(&w[c * p..(c + 1) * p], &h);
                assert_eq!(o.to_bits(), one.to_bits(), "p {p} bin {c}: {o} vs {one}");
            }
        }
    }

    fn tiny_cfg() -> TdcConfig {
        TdcConfig {
            hidden: 16,
            layers: 1,
            embed: 8,
            pair_hidden: 12,
            batch: 32,
            steps: 4,
            val_fraction: 0.25,
            val_batches: 1,
            eval_every: 2,
            checkpoint_every: 2,
            ..TdcConfig::default()
        }
    }

    #[test]
    fn sampler_labels_are_bins_of_forward_gaps() {
        let tmp = tempfile::tempdir().unwrap();
        synthetic::write_reaching_play(&tmp.path().join("d"), 3, 300, 20, 1).unwrap();
        let data = PlayData::load(tmp.path().join("d")).unwrap();
        let eps: Vec<_> = data.episodes.iter().map(|r| (0, r.clone())).collect();
        let cfg = TdcConfig::default();
        let sampler = PairSampler::new(eps, &cfg).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut seen = [0usize; NUM_BINS];
        for _ in 0..5_000 {
            let p = sampler.sample(&mut rng);
            seen[p.label] += 1;
            let same = data
                .episodes
                .iter()
                .any(|r| r.contains(&p.from.1) && r.contains(&p.to.1));
            if p.to.1 >= p.from.1 && same {
                assert_eq!(
                    p.label,
                    TemporalBins::bin_of((p.to.1 - p.from.1) as f64),
                    "{p:?}"
                );
            } else {
                assert_eq!(p.label, NUM_BINS - 1, "{p:?}");
            }
        }
        // 300-step episodes hold every class, the last one via Δt >= 256 and negatives.
        assert!(seen.iter().all(|&c| c > 200), "{seen:?}");
    }

    #[test]
    fn plain_path_matches_candle_and_is_thread_count_independent() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().join("d");
        synthetic::write_reaching_play(&d, 4, 60, 10, 2).unwrap();
        let rep = train_tdc(&tiny_cfg(), &[d.as_path()], &tmp.path().join("o"), |_| {
            ControlFlow::Continue(())
        })
        .unwrap();
        let mut tdc = Tdc::load(&rep.tdc_dir).unwrap();
        let map = checkpoint::load_tensors(&rep.tdc_dir.join(TDC_WEIGHTS_FILE)).unwrap();
        let net = TdcNet::new(&tdc.config.dims, Source::Load(&map), &Device::Cpu).unwrap();
        let norm = Normalizer::from_tensors(&map, 4, Path::new("x")).unwrap();
        let data = PlayData::load(&d).unwrap();
        let goal = data.state(7).to_vec();
        let nodes = 700;
        for r in 0..nodes {
            tdc.insert_node(data.state(r % data.rows())).unwrap();
        }
        assert_eq!(TemporalDistance::len(&tdc), nodes);
        let mut serial = vec![[0f32; NUM_BINS]; nodes];
        tdc.set_parallel_threshold(usize::MAX);
        tdc.predict_nodes(&goal, &mut serial).unwrap();
        let mut parallel = vec![[0f32; NUM_BINS]; nodes];
        tdc.set_parallel_threshold(1);
        tdc.predict_nodes(&goal, &mut parallel).unwrap();
        assert_eq!(serial, parallel);
        let fast = tdc.avx2;
        tdc.avx2 = false;
        let mut portable = vec![[0f32; NUM_BINS]; nodes];
        tdc.predict_nodes(&goal, &mut portable).unwrap();
        tdc.avx2 = fast;
        assert_eq!(
            serial, portable,
            "AVX2 and portable builds of the kernel differ"
        );
        // The ordered pass gives the same bits in any order, serial or parallel, and
        // evaluates nothing past the node where the visitor stops.
        let order: Vec<u32> = (0..nodes as u32)
            .map(|i| (i * 337) % nodes as u32)
            .collect();
        for threshold in [usize::MAX, 1] {
            tdc.set_parallel_threshold(threshold);
            let mut seen = Vec::new();
            tdc.predict_nodes_ordered(&goal, &order, &mut |i, p| {
                assert_eq!(*p, serial[i], "node {i}");
                seen.push(i);
                true
            })
            .unwrap();
            assert_eq!(seen, order.iter().map(|&i| i as usize).collect::<Vec<_>>());
            let mut count = 0;
            tdc.predict_nodes_ordered(&goal, &order, &mut |_, _| {
                count += 1;
                count < 100
            })
            .unwrap();
            assert_eq!(count, 100);
        }
        for r in [0usize, 5, 99, 650] {
            let (mut xi, mut xj) = (Vec::new(), Vec::new());
            norm.apply(data.state(r % data.rows()), &mut xi);
            norm.apply(&goal, &mut xj);
            let xi = Tensor::from_vec(xi, (1, 4), &Device::Cpu).unwrap();
            let xj = Tensor::from_vec(xj, (1, 4), &Device::Cpu).unwrap();
            let logits = net.logits(&xi, &xj).unwrap();
            let p: Vec<f32> = candle_nn::ops::softmax(&logits, 1)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            let single = tdc.probs(data.state(r % data.rows()), &goal).unwrap();
            for k in 0..NUM_BINS {
                assert!(
                    (p[k] - serial[r][k]).abs() < 1e-5,
                    "{r} {k}: {} vs {}",
                    p[k],
                    serial[r][k]
                );
                assert_eq!(single[k], serial[r][k]);
            }
            assert!((serial[r].iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        tdc.clear();
        assert!(TemporalDistance::is_empty(&tdc));
    }

    #[test]
    fn bad_inputs_are_errors_naming_them() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().join("d");
        synthetic::write_reaching_play(&d, 2, 40, 10, 2).unwrap();
        let cfg = TdcConfig {
            steps: 1,
            ..tiny_cfg()
        };
        let rep = train_tdc(&cfg, &[d.as_path()], &tmp.path().join("o"), |_| {
            ControlFlow::Continue(())
        })
        .unwrap();
        let mut tdc = Tdc::load(&rep.tdc_dir).unwrap();
        let e = tdc.insert_node(&[0.0; 3]).unwrap_err().to_string();
        assert!(
            e.contains("state") && e.contains('4') && e.contains('3'),
            "{e}"
        );
        tdc.insert_node(&[0.0; 4]).unwrap();
        let mut out = vec![[0f32; NUM_BINS]; 2];
        let e = tdc
            .predict_nodes(&[0.0; 4], &mut out)
            .unwrap_err()
            .to_string();
        assert!(e.contains("prediction rows"), "{e}");
        let e = tdc
            .predict_nodes_ordered(&[0.0; 4], &[0, 1], &mut |_, _| true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("node index") && e.contains("below 1"), "{e}");
        let e = TdcConfig {
            neg_fraction: 2.0,
            ..tiny_cfg()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("neg_fraction"), "{e}");
        let w = rep.tdc_dir.join(TDC_WEIGHTS_FILE);
        let mut bytes = std::fs::read(&w).unwrap();
        bytes.truncate(bytes.len() / 2);
        std::fs::write(&w, bytes).unwrap();
        let e = Tdc::load(&rep.tdc_dir).unwrap_err().to_string();
        assert!(e.contains("tdc.safetensors"), "{e}");
    }
}
