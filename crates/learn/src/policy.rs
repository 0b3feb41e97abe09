//! Inference on plain `f32` loops over the weights of a checkpoint.
//!
//! candle's per-call overhead dominates at batch 1 for networks this small, so the planner's
//! hot path reads the same safetensors into flat row-major arrays and runs hand-written
//! matrix–vector products (8 independent accumulators, which the compiler vectorises).

use std::path::{Path, PathBuf};

use rand::Rng;
use rand_distr::StandardNormal;
use safetensors::{Dtype, SafeTensors};

use crate::checkpoint::{self, CheckpointConfig, Sampling, WEIGHTS_FILE};
use crate::data::LayoutInfo;
use crate::error::{LearnError, Result};
use crate::model::{Arch, LOG_SCALE_MIN, LOGVAR_MAX, LOGVAR_MIN};
use crate::train::{push_delta, push_offsets};

#[derive(Clone)]
pub(crate) struct Layer {
    pub(crate) w: Vec<f32>,
    pub(crate) b: Vec<f32>,
    pub(crate) inp: usize,
}

impl Layer {
    pub(crate) fn out(&self) -> usize {
        self.b.len()
    }

    /// `y = W x + b` (then ReLU if `relu`); through the AVX2 build of the same code where the
    /// CPU has it (the same operations in the same order, so the same bits: Rust does not fuse
    /// a multiply and an add unless told to).
    pub(crate) fn forward(&self, x: &[f32], y: &mut [f32], relu: bool) {
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the CPU reported AVX2 and FMA.
            unsafe { self.forward_avx2(x, y, relu) };
            return;
        }
        self.forward_plain(x, y, relu);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(&self, x: &[f32], y: &mut [f32], relu: bool) {
        self.forward_plain(x, y, relu);
    }

    #[inline(always)]
    pub(crate) fn forward_plain(&self, x: &[f32], y: &mut [f32], relu: bool) {
        for (o, (row, b)) in self.w.chunks_exact(self.inp).zip(&self.b).enumerate() {
            let v = dot(row, x) + b;
            y[o] = if relu { v.max(0.0) } else { v };
        }
    }
}

/// Whether the CPU has AVX2 and FMA (detected once; the standard library caches it).
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Forced inline, so that it is compiled with a caller's target features (see `tdc`).
#[inline(always)]
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

#[derive(Clone)]
pub(crate) struct PlainMlp {
    pub(crate) layers: Vec<Layer>,
}

impl PlainMlp {
    pub(crate) fn width(&self) -> usize {
        self.layers.iter().map(Layer::out).max().unwrap_or(0)
    }

    /// Runs the MLP on `x`; the result is in `a[..out]` (`a`, `b` are scratch of `width()`).
    pub(crate) fn forward<'s>(&self, x: &[f32], a: &'s mut [f32], b: &'s mut [f32]) -> &'s [f32] {
        let last = self.layers.len() - 1;
        let mut input_is_x = true;
        let mut in_a = false;
        for (i, l) in self.layers.iter().enumerate() {
            let relu = i < last;
            let n = l.out();
            if input_is_x {
                l.forward(x, &mut a[..n], relu);
                in_a = true;
                input_is_x = false;
            } else if in_a {
                l.forward(&a[..l.inp], &mut b[..n], relu);
                in_a = false;
            } else {
                l.forward(&b[..l.inp], &mut a[..n], relu);
                in_a = true;
            }
        }
        let n = self.layers[last].out();
        if in_a { &a[..n] } else { &b[..n] }
    }
}

/// Reusable buffers for [`Policy::act_into`], so the hot path does not allocate.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    input: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    chunk: Vec<f32>,
}

/// Runs a policy step by step, playing each sampled action chunk to its end before the
/// policy is asked again (for a policy without chunking, every step asks it).
///
/// Call [`Actor::reset`] whenever the goal or the latent plan changes, or a new rollout
/// begins, so no action of an old chunk is played.
#[derive(Clone, Debug, Default)]
pub struct Actor {
    scratch: Scratch,
    queue: Vec<f32>,
    next: usize,
    greedy: bool,
    /// The state of the previous step (empty at a rollout's start), for a policy with a
    /// history input.
    prev: Vec<f32>,
}

impl Actor {
    /// An actor with no pending actions that samples the policy's action distribution.
    pub fn new() -> Self {
        Self::default()
    }

    /// An actor that plays the most probable mixture component's mean of every action entry
    /// instead of sampling (a diagnostic; Learning from Play samples).
    pub fn greedy() -> Self {
        Self {
            greedy: true,
            ..Self::default()
        }
    }

    /// Drops the rest of the current chunk: the next [`Actor::act`] asks the policy. Call it
    /// when the goal or the latent plan changes within a rollout; the previous step's state is
    /// kept (the rollout goes on).
    pub fn reset(&mut self) {
        self.queue.clear();
        self.next = 0;
    }

    /// Starts a new rollout: [`Actor::reset`], and the next state is treated as the first of
    /// its rollout (no state change before it).
    pub fn restart(&mut self) {
        self.reset();
        self.prev.clear();
    }

    /// Actions of the current chunk not played yet.
    pub fn pending(&self, policy: &Policy) -> usize {
        (self.queue.len() - self.next) / policy.action_dim().max(1)
    }

    /// The action for this step: the next one of the pending chunk, else the first of a new
    /// chunk sampled at `state` (and, for a policy with a history input, the state change since
    /// the previous call's `state`).
    pub fn act(
        &mut self,
        policy: &Policy,
        state: &[f32],
        goal: &[f32],
        z: &[f32],
        rng: &mut impl Rng,
        out: &mut [f32],
    ) -> Result<()> {
        let a = policy.action_dim();
        policy.check("action output", out.len(), a)?;
        // Refill when the chunk is played out (or holds less than one action of this policy).
        if self.next + a > self.queue.len() {
            self.queue.resize(policy.config.dims.chunk_entries(), 0.0);
            let prev = (!self.prev.is_empty()).then_some(&self.prev[..]);
            if let Err(e) = policy.chunk_into(
                state,
                prev,
                goal,
                z,
                rng,
                &mut self.scratch,
                &mut self.queue,
                self.greedy,
            ) {
                self.restart();
                return Err(e);
            }
            self.next = 0;
        }
        if policy.has_history() {
            self.prev.clear();
            self.prev.extend_from_slice(state);
        }
        out.copy_from_slice(&self.queue[self.next..self.next + a]);
        self.next += a;
        Ok(())
    }
}

/// A trained policy for inference: `act(state, goal, z, rng)`.
pub struct Policy {
    config: CheckpointConfig,
    dir: PathBuf,
    decoder: PlainMlp,
    prior: Option<PlainMlp>,
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    /// With a history or goal-offset input: the spread of one step's state change.
    delta_std: Option<Vec<f32>>,
}

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy")
            .field("dir", &self.dir)
            .field("dims", &self.config.dims)
            .finish_non_exhaustive()
    }
}

impl Policy {
    /// Loads a checkpoint folder (`policy.json` + `policy.safetensors`).
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let config = checkpoint::read_config(dir)?;
        config.dims.validate()?;
        config.sampling.validate()?;
        let bytes = checkpoint::read_weights_bytes(dir, &config)?;
        let path = dir.join(WEIGHTS_FILE);
        let st = SafeTensors::deserialize(&bytes).map_err(|e| LearnError::CorruptCheckpoint {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let d = &config.dims;
        let (s, z) = (d.state_dim, d.z_dim());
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
        let hidden = std::iter::repeat_n(d.hidden, d.layers);
        let dec_sizes: Vec<usize> = std::iter::once(d.decoder_input())
            .chain(hidden.clone())
            .chain(std::iter::once(d.head_dim()))
            .collect();
        let decoder = mlp("dec", &dec_sizes)?;
        let prior = match d.arch {
            Arch::Gcbc => None,
            Arch::Lmp => {
                let sizes: Vec<usize> = std::iter::once(2 * s)
                    .chain(hidden)
                    .chain(std::iter::once(2 * z))
                    .collect();
                Some(mlp("prior", &sizes)?)
            }
        };
        let mean = get("norm.state_mean", &[s])?;
        let std = get("norm.state_std", &[s])?;
        let delta_std = if d.uses_step_scale() {
            Some(get(crate::train::DELTA_STD_TENSOR, &[s])?)
        } else {
            None
        };
        let a = d.action_dim;
        if config.action_low.len() != a || config.action_high.len() != a {
            return Err(LearnError::Shape {
                what: format!(
                    "action bounds in {}",
                    dir.join(checkpoint::CONFIG_FILE).display()
                ),
                expected: a.to_string(),
                actual: format!(
                    "low {}, high {}",
                    config.action_low.len(),
                    config.action_high.len()
                ),
            });
        }
        Ok(Self {
            inv_std: std.iter().map(|v| 1.0 / v).collect(),
            delta_std,
            mean,
            decoder,
            prior,
            dir: dir.to_path_buf(),
            config,
        })
    }

    /// [`Policy::load`], failing with [`LearnError::LayoutMismatch`] unless the checkpoint
    /// was trained on `layout` (same hash).
    pub fn load_for_layout(dir: impl AsRef<Path>, layout: &LayoutInfo) -> Result<Self> {
        let dir = dir.as_ref();
        let config = checkpoint::read_config(dir)?;
        if config.layout.hash != layout.hash {
            return Err(LearnError::LayoutMismatch {
                path: dir.to_path_buf(),
                expected: layout.hash.clone(),
                actual: config.layout.hash,
            });
        }
        Self::load(dir)
    }

    /// How actions are drawn (from `policy.json`, or [`Policy::set_sampling`]).
    pub fn sampling(&self) -> Sampling {
        self.config.sampling
    }

    /// Draw actions this way from now on (the checkpoint on disk is not changed).
    pub fn set_sampling(&mut self, sampling: Sampling) -> Result<()> {
        sampling.validate()?;
        self.config.sampling = sampling;
        Ok(())
    }

    /// The checkpoint's configuration.
    pub fn config(&self) -> &CheckpointConfig {
        &self.config
    }

    /// State entries expected by [`Policy::act`].
    pub fn state_dim(&self) -> usize {
        self.config.dims.state_dim
    }

    /// Action entries returned by [`Policy::act`].
    pub fn action_dim(&self) -> usize {
        self.config.dims.action_dim
    }

    /// Latent plan size (0 for GCBC, whose `z` is the empty slice).
    pub fn latent_dim(&self) -> usize {
        self.config.dims.z_dim()
    }

    /// Draws a latent plan from the plan proposal p(z | state, goal); empty for GCBC.
    pub fn sample_z(&self, state: &[f32], goal: &[f32], rng: &mut impl Rng) -> Result<Vec<f32>> {
        let noise: Vec<f32> = (0..self.latent_dim())
            .map(|_| rng.sample(StandardNormal))
            .collect();
        self.z_from_noise(state, goal, &noise)
    }

    /// The latent plan `mu + sigma * noise` of the plan proposal p(z | state, goal) for a given
    /// standard-normal `noise` (`latent_dim` entries): a planner can keep the noise as part of
    /// a task and recompute the latent from whichever state the task starts in. Empty for GCBC.
    pub fn z_from_noise(&self, state: &[f32], goal: &[f32], noise: &[f32]) -> Result<Vec<f32>> {
        self.check("state", state.len(), self.state_dim())?;
        self.check("goal", goal.len(), self.state_dim())?;
        self.check("latent noise", noise.len(), self.latent_dim())?;
        let Some(prior) = &self.prior else {
            return Ok(Vec::new());
        };
        let z = self.latent_dim();
        let mut input = Vec::with_capacity(2 * self.state_dim());
        self.normalize(state, &mut input);
        self.normalize(goal, &mut input);
        let w = prior.width();
        let (mut a, mut b) = (vec![0f32; w], vec![0f32; w]);
        let out = prior.forward(&input, &mut a, &mut b);
        Ok(noise
            .iter()
            .enumerate()
            .map(|(i, &e)| {
                let lv = out[z + i].clamp(LOGVAR_MIN, LOGVAR_MAX);
                out[i] + (0.5 * lv).exp() * e
            })
            .collect())
    }

    /// Samples an action for one state, goal and latent plan.
    pub fn act(
        &self,
        state: &[f32],
        goal: &[f32],
        z: &[f32],
        rng: &mut impl Rng,
    ) -> Result<Vec<f32>> {
        let mut out = vec![0f32; self.action_dim()];
        let mut scratch = Scratch::default();
        self.act_into(state, goal, z, rng, &mut scratch, &mut out)?;
        Ok(out)
    }

    /// [`Policy::act`] writing into `out`, with reusable buffers (no allocation once warm).
    /// A chunked policy ([`Policy::chunk`] > 1) samples a whole chunk here and returns its
    /// first action; [`Actor`] plays the rest of the chunk before asking again.
    pub fn act_into(
        &self,
        state: &[f32],
        goal: &[f32],
        z: &[f32],
        rng: &mut impl Rng,
        scratch: &mut Scratch,
        out: &mut [f32],
    ) -> Result<()> {
        self.check("action output", out.len(), self.action_dim())?;
        let mut chunk = std::mem::take(&mut scratch.chunk);
        chunk.resize(self.config.dims.chunk_entries(), 0.0);
        let r = self.act_chunk_into(state, goal, z, rng, scratch, &mut chunk);
        out.copy_from_slice(&chunk[..self.action_dim()]);
        scratch.chunk = chunk;
        r
    }

    /// Whether the decoder sees the previous step's state change ([`Actor`] supplies it; the
    /// single-call methods, without a previous state, give it none).
    pub fn has_history(&self) -> bool {
        self.config.dims.history
    }

    /// Actions one decoder call predicts (1 unless the policy was trained with action
    /// chunking).
    pub fn chunk(&self) -> usize {
        self.config.dims.chunk
    }

    /// Samples the next [`Policy::chunk`] actions at once (step-major, `chunk × action_dim`
    /// entries) for one state, goal and latent plan.
    pub fn act_chunk_into(
        &self,
        state: &[f32],
        goal: &[f32],
        z: &[f32],
        rng: &mut impl Rng,
        scratch: &mut Scratch,
        out: &mut [f32],
    ) -> Result<()> {
        self.chunk_into(state, None, goal, z, rng, scratch, out, false)
    }

    /// [`Policy::act_chunk_into`], or with `greedy` the most probable component's mean per
    /// entry (no sampling).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn chunk_into(
        &self,
        state: &[f32],
        prev: Option<&[f32]>,
        goal: &[f32],
        z: &[f32],
        rng: &mut impl Rng,
        scratch: &mut Scratch,
        out: &mut [f32],
        greedy: bool,
    ) -> Result<()> {
        let d = &self.config.dims;
        self.check("action chunk output", out.len(), d.chunk_entries())?;
        self.head_into(state, prev, goal, z, scratch)?;
        let params = if self.decoder.layers.len() % 2 == 1 {
            &scratch.a[..d.head_dim()]
        } else {
            &scratch.b[..d.head_dim()]
        };
        sample_modl(
            params,
            d.action_dim,
            d.mixtures,
            d.bins,
            d.shared_mixture,
            &self.config.action_low,
            &self.config.action_high,
            greedy,
            self.config.sampling.noise_scale,
            rng,
            out,
        );
        Ok(())
    }

    /// Samples actions for `n` rows at once: `states`, `goals` are `n × state_dim`, `zs` is
    /// `n × latent_dim`; returns `n × action_dim`.
    pub fn act_batch(
        &self,
        states: &[f32],
        goals: &[f32],
        zs: &[f32],
        rng: &mut impl Rng,
    ) -> Result<Vec<f32>> {
        let (s, a, z) = (self.state_dim(), self.action_dim(), self.latent_dim());
        let n = states.len() / s;
        self.check("states (n × state_dim)", states.len(), n * s)?;
        self.check("goals (n × state_dim)", goals.len(), n * s)?;
        self.check("latents (n × latent_dim)", zs.len(), n * z)?;
        let mut out = vec![0f32; n * a];
        let mut scratch = Scratch::default();
        for i in 0..n {
            self.act_into(
                &states[i * s..(i + 1) * s],
                &goals[i * s..(i + 1) * s],
                &zs[i * z..(i + 1) * z],
                rng,
                &mut scratch,
                &mut out[i * a..(i + 1) * a],
            )?;
        }
        Ok(out)
    }

    /// The raw MODL parameters `[logits | means | log_scales]` (each `action_dim × mixtures`)
    /// for one input, e.g. to compare with the training network.
    /// `prev` is the previous step's state for a policy with a history input (`None`: no
    /// change, as at a rollout's first step; ignored by a policy without one).
    pub fn head(
        &self,
        state: &[f32],
        prev: Option<&[f32]>,
        goal: &[f32],
        z: &[f32],
    ) -> Result<Vec<f32>> {
        let mut scratch = Scratch::default();
        self.head_into(state, prev, goal, z, &mut scratch)?;
        let h = self.config.dims.head_dim();
        Ok(if self.decoder.layers.len() % 2 == 1 {
            scratch.a[..h].to_vec()
        } else {
            scratch.b[..h].to_vec()
        })
    }

    fn head_into(
        &self,
        state: &[f32],
        prev: Option<&[f32]>,
        goal: &[f32],
        z: &[f32],
        sc: &mut Scratch,
    ) -> Result<()> {
        self.check("state", state.len(), self.state_dim())?;
        self.check("goal", goal.len(), self.state_dim())?;
        self.check("latent z", z.len(), self.latent_dim())?;
        sc.input.clear();
        self.normalize(state, &mut sc.input);
        self.normalize(goal, &mut sc.input);
        sc.input.extend_from_slice(z);
        // The same featurisation as training's (`push_delta`); no previous state is no change.
        let ds = self.delta_std.as_deref().unwrap_or(&[]);
        if self.config.dims.history {
            let p = prev.unwrap_or(state);
            self.check("previous state", p.len(), self.state_dim())?;
            push_delta(state, p, ds, &mut sc.input);
        }
        if self.config.dims.goal_offset {
            push_delta(goal, state, ds, &mut sc.input);
        }
        push_offsets(state, &self.config.dims.offsets, ds, &mut sc.input);
        let w = self.decoder.width();
        if sc.a.len() < w {
            sc.a.resize(w, 0.0);
            sc.b.resize(w, 0.0);
        }
        self.decoder.forward(&sc.input, &mut sc.a, &mut sc.b);
        Ok(())
    }

    fn normalize(&self, x: &[f32], out: &mut Vec<f32>) {
        out.extend(
            x.iter()
                .zip(self.mean.iter().zip(&self.inv_std))
                .map(|(v, (m, is))| (v - m) * is),
        );
    }

    fn check(&self, what: &str, actual: usize, expected: usize) -> Result<()> {
        if actual != expected {
            return Err(LearnError::Shape {
                what: format!("{what} for policy {}", self.dir.display()),
                expected: expected.to_string(),
                actual: actual.to_string(),
            });
        }
        Ok(())
    }
}

pub(crate) fn read_f32(
    st: &SafeTensors<'_>,
    name: &str,
    shape: &[usize],
    path: &Path,
) -> Result<Vec<f32>> {
    let view = st.tensor(name).map_err(|e| LearnError::CorruptCheckpoint {
        path: path.to_path_buf(),
        reason: format!("tensor `{name}`: {e}"),
    })?;
    if view.dtype() != Dtype::F32 {
        return Err(LearnError::CorruptCheckpoint {
            path: path.to_path_buf(),
            reason: format!("tensor `{name}` has dtype {:?}, expected F32", view.dtype()),
        });
    }
    if view.shape() != shape {
        return Err(LearnError::Shape {
            what: format!("tensor `{name}` in {}", path.display()),
            expected: format!("{shape:?}"),
            actual: format!("{:?}", view.shape()),
        });
    }
    Ok(view
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// Samples one action chunk (`out.len() / a` actions of `a` entries, step-major) from MODL
/// parameters and maps it from `[-1, 1]` to the bounds: one component for the whole chunk
/// when `shared`, else one per action entry, drawn once and kept for every step, each
/// logistic's scale times `noise_scale` ([`Sampling::noise_scale`]). With `greedy`, the most
/// probable component and its mean (nothing is drawn from `rng`).
#[allow(clippy::too_many_arguments)]
fn sample_modl(
    params: &[f32],
    a: usize,
    k: usize,
    bins: usize,
    shared: bool,
    low: &[f32],
    high: &[f32],
    greedy: bool,
    noise_scale: f32,
    rng: &mut impl Rng,
    out: &mut [f32],
) {
    if greedy {
        return greedy_modl(params, a, k, shared, low, high, out);
    }
    let ce = out.len();
    let ck = ce * k;
    let lw = if shared { k } else { a * k };
    let levels = (bins - 1) as f32;
    let shared_c = shared.then(|| sample_component(&params[..k], rng));
    // A chunk draws each entry's component once up front; one action draws it as it comes.
    let per_entry: Vec<usize> = if !shared && ce > a {
        (0..a)
            .map(|j| sample_component(&params[j * k..(j + 1) * k], rng))
            .collect()
    } else {
        Vec::new()
    };
    for e in 0..ce {
        let j = e % a;
        let c = match shared_c {
            Some(c) => c,
            None if per_entry.is_empty() => sample_component(&params[j * k..(j + 1) * k], rng),
            None => per_entry[j],
        };
        let mean = params[lw + e * k + c];
        let log_s = params[lw + ck + e * k + c].max(LOG_SCALE_MIN);
        let v: f32 = rng.random_range(1e-5..1.0 - 1e-5);
        let x = (mean + noise_scale * log_s.exp() * (v.ln() - (1.0 - v).ln())).clamp(-1.0, 1.0);
        // Snap to the head's quantisation grid.
        let q = ((x + 1.0) * 0.5 * levels).round() / levels;
        out[e] = low[j] + q * (high[j] - low[j]);
    }
}

/// The greedy chunk: per entry, the mean of the most probable component (one component for
/// the chunk when `shared`, else one per action entry).
fn greedy_modl(
    params: &[f32],
    a: usize,
    k: usize,
    shared: bool,
    low: &[f32],
    high: &[f32],
    out: &mut [f32],
) {
    let lw = if shared { k } else { a * k };
    let argmax = |logits: &[f32]| {
        (0..logits.len())
            .max_by(|&x, &y| logits[x].total_cmp(&logits[y]))
            .unwrap_or(0)
    };
    for (e, o) in out.iter_mut().enumerate() {
        let j = e % a;
        let c = if shared {
            argmax(&params[..k])
        } else {
            argmax(&params[j * k..(j + 1) * k])
        };
        let mean = params[lw + e * k + c].clamp(-1.0, 1.0);
        *o = low[j] + (mean + 1.0) * 0.5 * (high[j] - low[j]);
    }
}

/// Draws a component index from unnormalised log-weights.
fn sample_component(logits: &[f32], rng: &mut impl Rng) -> usize {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let total: f32 = logits.iter().map(|l| (l - max).exp()).sum();
    let mut u = rng.random::<f32>() * total;
    for (i, l) in logits.iter().enumerate() {
        let p = (l - max).exp();
        if u < p {
            return i;
        }
        u -= p;
    }
    logits.len() - 1
}

#[cfg(test)]
mod tests {
    use std::ops::ControlFlow;

    use candle_core::{Device, Tensor};

    use super::*;
    use crate::model::{Model, Source};
    use crate::{PlayData, TrainConfig, synthetic, train_on_data};

    /// The AVX2 build of a layer gives the portable build's bits.
    #[test]
    fn a_layers_avx2_build_is_bit_identical() {
        let (inp, out) = (23, 37);
        let mut v = 0.3f32;
        let mut next = || {
            v = (v * 997.0 + 0.123).fract();
            v - 0.5
        };
        let layer = Layer {
            w: (0..inp * out).map(|_| next()).collect(),
            b: (0..out).map(|_| next()).collect(),
            inp,
        };
        let x: Vec<f32> = (0..inp).map(|_| next()).collect();
        for relu in [false, true] {
            let (mut a, mut b) = (vec![0f32; out], vec![0f32; out]);
            layer.forward(&x, &mut a, relu);
            layer.forward_plain(&x, &mut b, relu);
            assert_eq!(a, b);
            assert!(a.iter().any(|&y| y != 0.0));
        }
    }

    /// The plain path computes what the candle network computes.
    #[test]
    fn plain_head_matches_candle() {
        let tmp = tempfile::tempdir().unwrap();
        synthetic::write_reaching_play(&tmp.path().join("d"), 4, 40, 10, 2).unwrap();
        let data = PlayData::load(tmp.path().join("d")).unwrap();
        let names = &data.sidecar.meta.layout.names;
        // The first entry from the second, and the third from the first.
        let pairs = vec![
            [names[0].clone(), names[1].clone()],
            [names[2].clone(), names[0].clone()],
        ];
        for (arch, chunk, history, goal_offset, rel) in [
            (Arch::Gcbc, 1, false, false, false),
            (Arch::Lmp, 1, false, false, false),
            (Arch::Gcbc, 3, false, false, false),
            (Arch::Gcbc, 1, true, false, false),
            (Arch::Lmp, 2, true, true, false),
            (Arch::Gcbc, 1, false, true, false),
            (Arch::Gcbc, 1, false, false, true),
            (Arch::Lmp, 1, true, true, true),
        ] {
            let cfg = TrainConfig {
                arch,
                chunk,
                history,
                goal_offset,
                offsets: if rel { pairs.clone() } else { Vec::new() },
                hidden: 24,
                latent_dim: 3,
                enc_channels: 8,
                window_min: 8,
                window_max: 12,
                batch: 4,
                steps: 3,
                ..TrainConfig::default()
            };
            let out = tmp
                .path()
                .join(format!("{arch:?}-{chunk}-{history}-{goal_offset}-{rel}"));
            let rep = train_on_data(&cfg, &data, &out, |_| ControlFlow::Continue(())).unwrap();
            let policy = Policy::load(&rep.policy_dir).unwrap();
            let map = checkpoint::load_tensors(&rep.policy_dir.join(WEIGHTS_FILE)).unwrap();
            let model = Model::new(&policy.config.dims, Source::Load(&map), &Device::Cpu).unwrap();
            let state = [0.1f32, -0.3, 0.5, 1.0];
            let goal = [0.4f32, 0.2, -0.1, 1.0];
            let z: Vec<f32> = (0..policy.latent_dim())
                .map(|i| 0.3 * i as f32 - 0.2)
                .collect();
            let prev = [0.12f32, -0.25, 0.5, 0.0];
            let plain = policy.head(&state, Some(&prev), &goal, &z).unwrap();
            let mut input = Vec::new();
            policy.normalize(&state, &mut input);
            policy.normalize(&goal, &mut input);
            input.extend_from_slice(&z);
            assert_eq!(policy.has_history(), history);
            // The training side's featurisation, from the saved spread.
            let ds = || -> Vec<f32> {
                map[crate::train::DELTA_STD_TENSOR]
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap()
            };
            if history {
                crate::train::push_delta(&state, &prev, &ds(), &mut input);
                assert!(input[input.len() - 4..].iter().any(|v| v.abs() > 0.1));
            }
            if goal_offset {
                crate::train::push_delta(&goal, &state, &ds(), &mut input);
                assert!(input[input.len() - 4..].iter().any(|v| v.abs() > 0.1));
            }
            if rel {
                assert_eq!(policy.config.dims.offsets, vec![[0, 1], [2, 0]]);
                let ds = ds();
                for [a, b] in [[0, 1], [2, 0]] {
                    input.push(((state[a] - state[b]) / ds[b]).clamp(-10.0, 10.0));
                }
                assert!(input[input.len() - 2..].iter().all(|v| v.abs() > 0.1));
            }
            let n = input.len();
            let t = Tensor::from_vec(input.clone(), (1, n), &Device::Cpu).unwrap();
            let reference: Vec<f32> = model
                .decode(&t)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            assert_eq!(plain.len(), reference.len());
            for (p, r) in plain.iter().zip(&reference) {
                assert!(
                    (p - r).abs() < 1e-4 * (1.0 + r.abs()),
                    "{arch:?}: {p} vs {r}"
                );
            }
            if arch == Arch::Lmp {
                let pin = Tensor::from_vec(input[..2 * 4].to_vec(), (1, 8), &Device::Cpu).unwrap();
                let pr: Vec<f32> = model
                    .prior(&pin)
                    .unwrap()
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap();
                let prior = policy.prior.as_ref().unwrap();
                let w = prior.width();
                let (mut a, mut b) = (vec![0f32; w], vec![0f32; w]);
                let plain_prior = prior.forward(&input[..8], &mut a, &mut b).to_vec();
                for (p, r) in plain_prior.iter().zip(&pr) {
                    assert!((p - r).abs() < 1e-4 * (1.0 + r.abs()), "prior: {p} vs {r}");
                }
            }
        }
    }

    /// With a shared component, every entry of one action comes from the same component; per
    /// entry, the entries mix components.
    #[test]
    fn a_shared_component_keeps_the_action_coherent() {
        let (a, k) = (3, 2);
        // Equal weights; component 0 at -0.9, component 1 at +0.9, tiny scales.
        let mut shared = vec![0.0f32; k];
        let mut per_entry = vec![0.0f32; a * k];
        for _ in 0..a {
            shared.extend_from_slice(&[-0.9, 0.9]);
            per_entry.extend_from_slice(&[-0.9, 0.9]);
        }
        for head in [&mut shared, &mut per_entry] {
            head.extend(std::iter::repeat_n(-6.0f32, a * k));
        }
        let (low, high) = (vec![-1.0f32; a], vec![1.0f32; a]);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let mut out = vec![0f32; a];
        let mut mixed = 0;
        for _ in 0..200 {
            sample_modl(
                &shared, a, k, 256, true, &low, &high, false, 1.0, &mut rng, &mut out,
            );
            assert!(
                out.iter().all(|&v| v < 0.0) || out.iter().all(|&v| v > 0.0),
                "{out:?}"
            );
            sample_modl(
                &per_entry, a, k, 256, false, &low, &high, false, 1.0, &mut rng, &mut out,
            );
            mixed += usize::from(!(out.iter().all(|&v| v < 0.0) || out.iter().all(|&v| v > 0.0)));
        }
        assert!(
            mixed > 100,
            "per-entry components should mix: {mixed} of 200"
        );
    }

    /// The noise scale multiplies each logistic's scale: at 0 an entry is its drawn
    /// component's mean (on the head's grid), whatever the learned scale; at 1 wide
    /// logistics spread the entries.
    #[test]
    fn a_zero_noise_scale_plays_the_drawn_components_mean() {
        let (a, k) = (2, 2);
        let mut head = vec![0.0f32; a * k];
        for _ in 0..a {
            head.extend_from_slice(&[-0.5, 0.5]);
        }
        head.extend(std::iter::repeat_n(0.0f32, a * k)); // scale 1: very wide
        let (low, high) = (vec![-1.0f32; a], vec![1.0f32; a]);
        let snap = |x: f32| -1.0 + 2.0 * (((x + 1.0) * 0.5 * 255.0).round() / 255.0);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(4);
        let mut out = vec![0f32; a];
        let (mut seen, mut off_grid) = ([0usize; 2], 0);
        for _ in 0..200 {
            sample_modl(
                &head, a, k, 256, false, &low, &high, false, 0.0, &mut rng, &mut out,
            );
            for &v in &out {
                let c = usize::from(v > 0.0);
                assert!((v - snap([-0.5, 0.5][c])).abs() < 1e-6, "{v}");
                seen[c] += 1;
            }
            sample_modl(
                &head, a, k, 256, false, &low, &high, false, 1.0, &mut rng, &mut out,
            );
            off_grid += out
                .iter()
                .filter(|&&v| (v - snap(-0.5)).abs() > 0.05 && (v - snap(0.5)).abs() > 0.05)
                .count();
        }
        assert!(
            seen[0] > 100 && seen[1] > 100,
            "both components drawn: {seen:?}"
        );
        assert!(
            off_grid > 200,
            "scale 1 spreads the entries: {off_grid} of 400"
        );
    }
}
