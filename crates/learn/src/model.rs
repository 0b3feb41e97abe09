//! The trainable networks (candle): Play-GCBC and Play-LMP.
//!
//! Parameters are created from our own seeded ChaCha8 stream (candle's CPU RNG cannot be
//! seeded), so the same seed gives the same initial weights and, on CPU, the same trained
//! bytes. Tensor names are the contract with the plain-f32 inference path in
//! [`crate::policy`]:
//!
//! - `dec.l{i}.w` `[out, in]`, `dec.l{i}.b` `[out]`: decoder MLP, input `[x_t, x_g, z]`,
//!   output the MODL parameters `[logits | means | log_scales]`, each `action_dim × mixtures`.
//! - `prior.l{i}.w/b`: plan proposal MLP, input `[x_0, x_g]`, output `[mu | logvar]`.
//! - `enc.c{i}.w` `[out, k, in]`, `enc.c{i}.b`: plan-recognition stride-2 temporal
//!   convolutions over `[x_t, a_t]` channels, then `enc.l{i}.w/b`: MLP from the time-averaged features to
//!   `[mu | logvar]`.
//! - `norm.state_mean`, `norm.state_std`: state normalisation (not trained).

use std::collections::HashMap;

use candle_core::{D, DType, Device, Tensor, Var};

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};

/// Which policy to train.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    /// Play-LMP: latent plans (plan recognition, plan proposal, decoder).
    #[default]
    Lmp,
    /// Play-GCBC: goal-conditioned behaviour cloning, no latent (the ablation).
    Gcbc,
}

/// Network sizes; stored in every checkpoint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelDims {
    /// Policy type.
    pub arch: Arch,
    /// State entries.
    pub state_dim: usize,
    /// Action entries.
    pub action_dim: usize,
    /// Units per hidden layer of the decoder and prior MLPs.
    pub hidden: usize,
    /// Hidden layers of the decoder and prior MLPs.
    pub layers: usize,
    /// Latent plan size (0 for GCBC).
    pub latent_dim: usize,
    /// Logistic components per action entry.
    pub mixtures: usize,
    /// Quantisation bins of the MODL head over `[-1, 1]`.
    pub bins: usize,
    /// One mixture component per action (shared by all its entries: a pause stays a pause,
    /// a reach moves every axis coherently) instead of one per entry. Checkpoints without the
    /// field have per-entry components.
    #[serde(default)]
    pub shared_mixture: bool,
    /// Actions predicted per decoder call (action chunking): the head describes the next
    /// `chunk` actions jointly, each mixture component choosing them all at once (one
    /// component per chunk when `shared_mixture`, else one per action entry for the whole
    /// chunk), so a sampled chunk is temporally consistent. Checkpoints without the field
    /// predict one action.
    #[serde(default = "one")]
    pub chunk: usize,
    /// The decoder also sees the last control step's state change `x_t - x_{t-1}` (normalised
    /// by its own per-entry spread; zero at a rollout's first step), so it knows which way the
    /// arm is already moving and keeps to one way of doing the task instead of switching
    /// between them from step to step. Checkpoints without the field see the state alone.
    #[serde(default)]
    pub history: bool,
    /// The decoder also sees the goal's offset from the state, `x_g - x_t`, in units of one
    /// step's typical change and clipped at ±10 steps: near the goal a centimetre is a whole
    /// unit of input instead of a few hundredths, far away the offset saturates.
    /// Checkpoints without the field do not.
    #[serde(default)]
    pub goal_offset: bool,
    /// Relative inputs: for each pair `[a, b]` of state entries the decoder also sees
    /// `x_t[a] - x_t[b]` in units of one step's typical change of entry `b`, clipped at ±10
    /// steps (the featurisation of [`ModelDims::goal_offset`]), e.g. the block's position
    /// from the gripper's: within a few centimetres of the block a millimetre is a tenth of a
    /// unit of input instead of a few thousandths. Checkpoints without the field have none.
    #[serde(default)]
    pub offsets: Vec<[usize; 2]>,
    /// Channels of the plan-recognition convolutions.
    pub enc_channels: usize,
    /// Kernel size of the plan-recognition convolutions.
    pub enc_kernel: usize,
    /// Number of plan-recognition convolutions (stride 2 each).
    pub enc_convs: usize,
}

fn one() -> usize {
    1
}

impl ModelDims {
    /// Width of the decoder's output: `[logits | means | log_scales]`, the logits
    /// `mixtures` wide when shared, `action_dim × mixtures` otherwise, means and log-scales
    /// `chunk × action_dim × mixtures` each (step-major: entry `t·action_dim + j`).
    pub fn head_dim(&self) -> usize {
        self.logit_dim() + 2 * self.chunk_entries() * self.mixtures
    }

    /// Action entries one decoder call describes: `chunk × action_dim`.
    pub fn chunk_entries(&self) -> usize {
        self.chunk * self.action_dim
    }

    /// Width of the head's logits block.
    pub fn logit_dim(&self) -> usize {
        if self.shared_mixture {
            self.mixtures
        } else {
            self.action_dim * self.mixtures
        }
    }

    /// Width of the decoder's input: state, goal, latent, then with [`ModelDims::history`] the
    /// state change, with [`ModelDims::goal_offset`] the goal's offset, and the
    /// [`ModelDims::offsets`].
    pub fn decoder_input(&self) -> usize {
        let extra = usize::from(self.history) + usize::from(self.goal_offset);
        (2 + extra) * self.state_dim + self.z_dim() + self.offsets.len()
    }

    /// Whether the decoder's input needs the spread of one step's state change.
    pub fn uses_step_scale(&self) -> bool {
        self.history || self.goal_offset || !self.offsets.is_empty()
    }

    /// Latent size actually used (0 for GCBC).
    pub fn z_dim(&self) -> usize {
        match self.arch {
            Arch::Lmp => self.latent_dim,
            Arch::Gcbc => 0,
        }
    }

    /// Weights and biases of the policy network these sizes make: the decoder, and for a
    /// Play-LMP the prior and the encoder.
    /// Counted in `u128` from the sizes themselves, so that no size a configuration can give
    /// overflows the count ([`ModelDims::head_dim`] and [`ModelDims::decoder_input`] in
    /// `usize` are for the sizes this count has accepted).
    pub fn parameters(&self) -> u128 {
        let w = |v: usize| v as u128;
        let (s, a, h, z) = (
            w(self.state_dim),
            w(self.action_dim),
            w(self.hidden),
            w(self.z_dim()),
        );
        let layers = w(self.layers);
        let (m, entries) = (w(self.mixtures), w(self.chunk) * a);
        let logits = if self.shared_mixture { m } else { a * m };
        let extra = w(usize::from(self.history) + usize::from(self.goal_offset));
        let input = (2 + extra) * s + z + w(self.offsets.len());
        let decoder = mlp_parameters(input, h, layers, logits + 2 * entries * m);
        if self.arch == Arch::Gcbc {
            return decoder;
        }
        // The first convolution reads the state and action, the others its channels.
        let (c, k, convs) = (w(self.enc_channels), w(self.enc_kernel), w(self.enc_convs));
        let first = c.saturating_mul(k).saturating_mul(s + a).saturating_add(c);
        let others = c.saturating_mul(k).saturating_mul(c).saturating_add(c);
        let encoder = first.saturating_add(others.saturating_mul(convs.saturating_sub(1)));
        [
            decoder,
            mlp_parameters(2 * s, h, layers, 2 * z),
            encoder,
            mlp_parameters(c, h, 1, 2 * z),
        ]
        .into_iter()
        .fold(0, u128::saturating_add)
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(LearnError::Config(m.to_string()));
        if self.state_dim == 0 || self.action_dim == 0 {
            return bad("state and action dimensions must be positive");
        }
        if self.hidden == 0 || self.layers == 0 || self.mixtures == 0 {
            return bad("hidden, layers and mixtures must be positive");
        }
        if self.bins < 2 {
            return bad("bins must be at least 2");
        }
        if self.chunk == 0 {
            return bad("chunk (actions per decoder call) must be at least 1");
        }
        if let Some([a, b]) = self
            .offsets
            .iter()
            .find(|p| p[0] >= self.state_dim || p[1] >= self.state_dim || p[0] == p[1])
        {
            return Err(LearnError::Config(format!(
                "offset [{a}, {b}] must name two different state entries below {}",
                self.state_dim
            )));
        }
        if self.arch == Arch::Lmp
            && (self.latent_dim == 0
                || self.enc_channels == 0
                || self.enc_kernel == 0
                || self.enc_convs == 0)
        {
            return bad("Play-LMP needs latent_dim, enc_channels, enc_kernel, enc_convs > 0");
        }
        refuse_oversized(
            "policy",
            self.parameters(),
            "hidden, layers, mixtures, chunk or the encoder's sizes",
        )
    }
}

/// Where parameter values come from.
pub(crate) enum Source<'a> {
    /// Fresh initialisation from a seeded stream.
    Init(&'a mut ChaCha8Rng),
    /// Values loaded from a checkpoint.
    Load(&'a HashMap<String, Tensor>),
}

/// The most weights and biases a network may have: 500 million, 2 GB of `f32`, and four
/// times that with its gradients and Adam's moments in training. Far above the paper's
/// networks (2 × 2048 hidden units: a few million) and below what a 24 GB machine can train;
/// a size past it is refused with an error rather than left to run out of memory.
pub(crate) const MAX_PARAMETERS: u128 = 500_000_000;

/// Weights and biases of fully connected layers from `input` through `layers` hidden
/// layers of `hidden` units to `output`, saturating rather than wrapping for sizes no
/// network has.
pub(crate) fn mlp_parameters(input: u128, hidden: u128, layers: u128, output: u128) -> u128 {
    let dense = |from: u128, to: u128| from.saturating_add(1).saturating_mul(to);
    if layers == 0 {
        return dense(input, output);
    }
    let middle = dense(hidden, hidden).saturating_mul(layers - 1);
    dense(input, hidden)
        .saturating_add(middle)
        .saturating_add(dense(hidden, output))
}

/// Refuses a `what` network of more than [`MAX_PARAMETERS`] parameters, naming the
/// `sizes` that set its size.
pub(crate) fn refuse_oversized(what: &str, parameters: u128, sizes: &str) -> Result<()> {
    if parameters > MAX_PARAMETERS {
        return Err(LearnError::Config(format!(
            "the {what} network would have {parameters} parameters ({:.1} GB of f32, about \
             four times that to train), more than the {MAX_PARAMETERS} accepted; give smaller \
             {sizes}",
            parameters as f64 * 4.0 / 1e9
        )));
    }
    Ok(())
}

/// Named trainable variables, in creation order.
#[derive(Default)]
pub(crate) struct Params {
    pub(crate) vars: Vec<(String, Var)>,
}

impl Params {
    fn make(
        &mut self,
        name: String,
        shape: &[usize],
        fan_in: usize,
        src: &mut Source<'_>,
        dev: &Device,
    ) -> Result<Tensor> {
        let t = match src {
            Source::Init(rng) => {
                // PyTorch's default: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
                let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
                let n: usize = shape.iter().product();
                let vals: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
                Tensor::from_vec(vals, shape, dev)?
            }
            Source::Load(map) => {
                let t = map
                    .get(&name)
                    .ok_or_else(|| LearnError::CorruptCheckpoint {
                        path: "<model tensors>".into(),
                        reason: format!("tensor `{name}` is missing"),
                    })?;
                if t.dims() != shape {
                    return Err(LearnError::Shape {
                        what: format!("tensor `{name}`"),
                        expected: format!("{shape:?}"),
                        actual: format!("{:?}", t.dims()),
                    });
                }
                t.to_dtype(DType::F32)?.to_device(dev)?
            }
        };
        let var = Var::from_tensor(&t)?;
        let out = var.as_tensor().clone();
        self.vars.push((name, var));
        Ok(out)
    }
}

pub(crate) struct Linear {
    w: Tensor,
    b: Tensor,
}

impl Linear {
    fn new(
        p: &mut Params,
        name: &str,
        inp: usize,
        out: usize,
        src: &mut Source<'_>,
        dev: &Device,
    ) -> Result<Self> {
        let w = p.make(format!("{name}.w"), &[out, inp], inp, src, dev)?;
        let b = p.make(format!("{name}.b"), &[out], inp, src, dev)?;
        Ok(Self { w, b })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.matmul(&self.w.t()?)?.broadcast_add(&self.b)?)
    }
}

pub(crate) struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    pub(crate) fn new(
        p: &mut Params,
        prefix: &str,
        sizes: &[usize],
        src: &mut Source<'_>,
        dev: &Device,
    ) -> Result<Self> {
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| Linear::new(p, &format!("{prefix}.l{i}"), w[0], w[1], src, dev))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { layers })
    }

    pub(crate) fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len().saturating_sub(1);
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i < last {
                h = h.relu()?;
            }
        }
        Ok(h)
    }
}

pub(crate) struct Encoder {
    /// `(weight [out, k, in], bias [out])` per stride-2 convolution.
    convs: Vec<(Tensor, Tensor)>,
    kernel: usize,
    mlp: Mlp,
}

impl Encoder {
    /// `x`: `[B, L, S + A]` → `[B, 2 Z]`.
    ///
    /// The convolutions are written as shifted slices + one matmul (im2col): candle's own
    /// conv1d backward underflows on the short sequences a stride-2 stack produces.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let k = self.kernel;
        let pad = k / 2;
        for (w, b) in &self.convs {
            let (bsz, len, c) = h.dims3()?;
            let (out_c, _, _) = w.dims3()?;
            let padded = if pad > 0 {
                let z = Tensor::zeros((bsz, pad, c), h.dtype(), h.device())?;
                Tensor::cat(&[&z, &h, &z], 1)?
            } else {
                h.clone()
            };
            let full = len + 2 * pad + 1 - k;
            let cols: Vec<Tensor> = (0..k)
                .map(|j| padded.narrow(1, j, full))
                .collect::<candle_core::Result<_>>()?;
            let cols = Tensor::cat(&cols, 2)?; // [B, full, k·c], index j·c + ch
            let keep: Vec<u32> = (0..full as u32).step_by(2).collect();
            let l_out = keep.len();
            let idx = Tensor::from_vec(keep, l_out, h.device())?;
            let cols = cols
                .contiguous()?
                .index_select(&idx, 1)?
                .reshape((bsz * l_out, k * c))?;
            let wm = w.reshape((out_c, k * c))?;
            h = cols
                .matmul(&wm.t()?)?
                .broadcast_add(b)?
                .relu()?
                .reshape((bsz, l_out, out_c))?;
        }
        let pooled = h.mean(1)?;
        self.mlp.forward(&pooled)
    }
}

/// A policy network in candle.
pub(crate) struct Model {
    pub(crate) dims: ModelDims,
    pub(crate) params: Params,
    decoder: Mlp,
    prior: Option<Mlp>,
    encoder: Option<Encoder>,
}

/// One training batch, already normalised (states) and scaled to `[-1, 1]` (actions).
pub(crate) struct Batch {
    /// `[N, S]` decoder states.
    pub(crate) x: Tensor,
    /// `[N, S]` decoder goals.
    pub(crate) g: Tensor,
    /// With history: `[N, S]` normalised state changes `x_t - x_{t-1}`.
    pub(crate) dx: Option<Tensor>,
    /// With a goal offset: `[N, S]` normalised `x_g - x_t`.
    pub(crate) dg: Option<Tensor>,
    /// With [`ModelDims::offsets`]: `[N, K]` normalised `x_t[a] - x_t[b]` per pair.
    pub(crate) rel: Option<Tensor>,
    /// `[N, C·A]` target action chunks in `[-1, 1]` (the next `C` actions, step-major).
    pub(crate) a: Tensor,
    /// LMP only: `[N]` window index of each decoder row.
    pub(crate) win: Option<Tensor>,
    /// LMP only: `[B, L, S + A]` windows, time-major.
    pub(crate) windows: Option<Tensor>,
    /// LMP only: `[B, 2 S]` `[x_0, x_g]` per window.
    pub(crate) prior_in: Option<Tensor>,
    /// LMP only: `[B, Z]` standard normal noise for the reparameterisation.
    pub(crate) eps: Option<Tensor>,
}

/// Loss parts of one batch.
/// How the KL enters the LMP loss (see [`Model::loss`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct KlTerm {
    pub(crate) beta: f64,
    pub(crate) balance: Option<f64>,
    pub(crate) free_nats: f64,
    /// Fraction of the batch's windows whose decoder samples get a plan drawn from the plan
    /// proposal instead of the recogniser (see [`plan_samples`]).
    pub(crate) prior_fraction: f64,
}

pub(crate) struct Loss {
    pub(crate) total: Tensor,
    pub(crate) nll: Tensor,
    pub(crate) kl: Option<Tensor>,
}

impl Model {
    pub(crate) fn new(dims: &ModelDims, mut src: Source<'_>, dev: &Device) -> Result<Self> {
        dims.validate()?;
        let mut p = Params::default();
        let (s, a, h, z) = (dims.state_dim, dims.action_dim, dims.hidden, dims.z_dim());
        let mut dec_sizes = vec![dims.decoder_input()];
        dec_sizes.extend(std::iter::repeat_n(h, dims.layers));
        dec_sizes.push(dims.head_dim());
        let decoder = Mlp::new(&mut p, "dec", &dec_sizes, &mut src, dev)?;
        let (prior, encoder) = match dims.arch {
            Arch::Gcbc => (None, None),
            Arch::Lmp => {
                let mut pr = vec![2 * s];
                pr.extend(std::iter::repeat_n(h, dims.layers));
                pr.push(2 * z);
                let prior = Mlp::new(&mut p, "prior", &pr, &mut src, dev)?;
                let (c, k) = (dims.enc_channels, dims.enc_kernel);
                let mut convs = Vec::new();
                let mut cin = s + a;
                for i in 0..dims.enc_convs {
                    let w = p.make(format!("enc.c{i}.w"), &[c, k, cin], cin * k, &mut src, dev)?;
                    let b = p.make(format!("enc.c{i}.b"), &[c], cin * k, &mut src, dev)?;
                    convs.push((w, b));
                    cin = c;
                }
                let mlp = Mlp::new(&mut p, "enc", &[c, h, 2 * z], &mut src, dev)?;
                (
                    Some(prior),
                    Some(Encoder {
                        convs,
                        kernel: k,
                        mlp,
                    }),
                )
            }
        };
        Ok(Self {
            dims: dims.clone(),
            params: p,
            decoder,
            prior,
            encoder,
        })
    }

    /// Decoder output (MODL parameters) for `[N, 2S + Z]` inputs.
    #[cfg(test)]
    pub(crate) fn decode(&self, input: &Tensor) -> Result<Tensor> {
        self.decoder.forward(input)
    }

    /// Prior `[mu | logvar]` for `[N, 2S]` inputs (LMP only).
    #[cfg(test)]
    pub(crate) fn prior(&self, input: &Tensor) -> Result<Option<Tensor>> {
        self.prior.as_ref().map(|m| m.forward(input)).transpose()
    }

    /// Action NLL + `term.beta` KL(q ‖ p); with `term.balance = Some(a)` the KL's gradient
    /// reaches the prior with weight `a` and the recogniser with `1 - a` (its value is the
    /// same); with `term.free_nats > 0` the batch's mean KL below that many nats is not
    /// penalised (the term is `max(KL, free_nats)`, whose gradient is zero below it).
    pub(crate) fn loss(&self, b: &Batch, term: KlTerm) -> Result<Loss> {
        let KlTerm {
            beta,
            balance,
            free_nats,
            prior_fraction,
        } = term;
        let z = self.dims.z_dim();
        let (dec_in, kl, kl_train) = match (&self.encoder, &self.prior) {
            (Some(enc), Some(prior)) => {
                let (Some(windows), Some(prior_in), Some(eps), Some(win)) =
                    (&b.windows, &b.prior_in, &b.eps, &b.win)
                else {
                    return Err(LearnError::Config("LMP batch lacks its windows".into()));
                };
                let q = enc.forward(windows)?;
                let p = prior.forward(prior_in)?;
                let (mu_q, lv_q) = split_gaussian(&q, z)?;
                let (mu_p, lv_p) = split_gaussian(&p, z)?;
                let windows = mu_q.dim(0)?;
                let from_prior = (prior_fraction * windows as f64).round() as usize;
                let zs = plan_samples(&mu_q, &lv_q, &mu_p, &lv_p, eps, from_prior)?;
                let (kl, kl_train, to_prior) = match balance {
                    None => {
                        let kl = gaussian_kl(&mu_q, &lv_q, &mu_p, &lv_p)?;
                        // The prior's part is only read below a floor; without one, skip it.
                        let to_prior = if free_nats > 0.0 {
                            gaussian_kl(&mu_q.detach(), &lv_q.detach(), &mu_p, &lv_p)?
                        } else {
                            kl.clone()
                        };
                        (kl.clone(), kl, to_prior)
                    }
                    Some(a) => balanced_kl(&mu_q, &lv_q, &mu_p, &lv_p, a)?,
                };
                let kl_train = free_nats_floor(&kl, kl_train, &to_prior, free_nats)?;
                let zr = zs.contiguous()?.index_select(win, 0)?;
                (vec![b.x.clone(), b.g.clone(), zr], Some(kl), Some(kl_train))
            }
            _ => (vec![b.x.clone(), b.g.clone()], None, None),
        };
        let mut dec_in = dec_in;
        for (part, wanted, name) in [
            (&b.dx, self.dims.history, "history"),
            (&b.dg, self.dims.goal_offset, "goal offset"),
            (&b.rel, !self.dims.offsets.is_empty(), "offsets"),
        ] {
            match (part, wanted) {
                (Some(t), true) => dec_in.push(t.clone()),
                (None, false) => {}
                _ => {
                    return Err(LearnError::Config(format!(
                        "batch and model disagree on the {name} input"
                    )));
                }
            }
        }
        let dec_in = Tensor::cat(&dec_in, 1)?;
        let out = self.decoder.forward(&dec_in)?;
        let nll = modl_nll(
            &out,
            &b.a,
            self.dims.mixtures,
            self.dims.bins,
            self.dims.shared_mixture,
            self.dims.chunk,
        )?;
        let total = match &kl_train {
            Some(kl) => (&nll + kl.affine(beta, 0.0)?)?,
            None => nll.clone(),
        };
        Ok(Loss { total, nll, kl })
    }

    pub(crate) fn tensors(&self) -> HashMap<String, Tensor> {
        self.params
            .vars
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect()
    }
}

/// Bounds of the log-variance of the Gaussians, to keep `exp` finite early in training.
pub(crate) const LOGVAR_MIN: f32 = -10.0;
/// Upper log-variance bound.
pub(crate) const LOGVAR_MAX: f32 = 4.0;
/// Lower bound of the logistic log-scales (as in PixelCNN++).
pub(crate) const LOG_SCALE_MIN: f32 = -7.0;

/// Reparameterised plan samples, one per window: the first `from_prior` rows from the plan
/// proposal `N(mu_p, exp(lv_p))`, the rest from the plan recogniser `N(mu_q, exp(lv_q))`, both
/// with the noise `eps`. Windows are drawn independently, so the first rows are a random
/// subset. A decoder trained on proposal plans learns to act on the plans it is given at test
/// time, and the proposal gets the action loss's gradient through them.
fn plan_samples(
    mu_q: &Tensor,
    lv_q: &Tensor,
    mu_p: &Tensor,
    lv_p: &Tensor,
    eps: &Tensor,
    from_prior: usize,
) -> Result<Tensor> {
    let draw = |mu: &Tensor, lv: &Tensor| -> Result<Tensor> {
        Ok((mu + (lv.affine(0.5, 0.0)?.exp()? * eps)?)?)
    };
    let n = mu_q.dim(0)?;
    let from_prior = from_prior.min(n);
    if from_prior == 0 {
        return draw(mu_q, lv_q);
    }
    let zp = draw(mu_p, lv_p)?;
    if from_prior == n {
        return Ok(zp);
    }
    let zq = draw(mu_q, lv_q)?;
    Ok(Tensor::cat(
        &[
            zp.narrow(0, 0, from_prior)?,
            zq.narrow(0, from_prior, n - from_prior)?,
        ],
        0,
    )?)
}

fn split_gaussian(t: &Tensor, z: usize) -> Result<(Tensor, Tensor)> {
    let mu = t.narrow(1, 0, z)?;
    let lv = t.narrow(1, z, z)?.clamp(LOGVAR_MIN, LOGVAR_MAX)?;
    Ok((mu, lv))
}

/// KL(q ‖ p) of diagonal Gaussians, summed over dimensions, averaged over the batch.
fn gaussian_kl(mu_q: &Tensor, lv_q: &Tensor, mu_p: &Tensor, lv_p: &Tensor) -> Result<Tensor> {
    let diff2 = (mu_q - mu_p)?.sqr()?;
    let ratio = ((lv_q.exp()? + diff2)? * lv_p.neg()?.exp()?)?;
    let per = ((lv_p - lv_q)? + ratio)?.affine(0.5, -0.5)?;
    Ok(per.sum(1)?.mean_all()?)
}

/// KL(q ‖ p) for reporting (no gradient), the same value whose gradient moves p with
/// weight `a` and q with `1 - a` (KL balancing), and its part that moves p alone (weight
/// `a`), from two KL evaluations.
fn balanced_kl(
    mu_q: &Tensor,
    lv_q: &Tensor,
    mu_p: &Tensor,
    lv_p: &Tensor,
    a: f64,
) -> Result<(Tensor, Tensor, Tensor)> {
    let to_p = gaussian_kl(&mu_q.detach(), &lv_q.detach(), mu_p, lv_p)?;
    let to_q = gaussian_kl(mu_q, lv_q, &mu_p.detach(), &lv_p.detach())?;
    let prior_part = to_p.affine(a, 0.0)?;
    let train = (&prior_part + to_q.affine(1.0 - a, 0.0)?)?;
    Ok((to_p.detach(), train, prior_part))
}

/// `max(kl, free_nats)` as a training term: `kl_train` (whose value is `kl`'s) above the
/// threshold. Below it the value is `free_nats` and only `to_prior`'s gradient remains: the
/// plan recogniser is free to carry that many nats, while the plan proposal, which the policy
/// samples its plans from at test time, is still fitted to the recogniser. (Stopping the
/// proposal's gradient too would leave it untrained for as long as the KL stays below the
/// floor, and the policy would act on plans drawn from its initialisation.)
fn free_nats_floor(
    kl: &Tensor,
    kl_train: Tensor,
    to_prior: &Tensor,
    free_nats: f64,
) -> Result<Tensor> {
    if free_nats > 0.0 && f64::from(kl.to_scalar::<f32>()?) < free_nats {
        Ok((to_prior - to_prior.detach())?.affine(1.0, free_nats)?)
    } else {
        Ok(kl_train)
    }
}

fn softplus(x: &Tensor) -> Result<Tensor> {
    // relu(x) + log(1 + exp(-|x|)): finite for every x.
    let tail = x.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    Ok((x.relu()? + tail)?)
}

/// Mean negative log-likelihood per action entry of a mixture of discretised logistics.
///
/// `a`: `[N, C A]` in `[-1, 1]`, `C = chunk` actions of `A` entries each, step-major; `out`:
/// `[N, L + 2 C A K]` as `[logits | means | log_scales]`. With `shared`, `L = K`: one component
/// per row, the log-likelihoods of all its `C A` entries adding up inside each component.
/// Otherwise `L = A K`: one mixture per action entry `j`, its component shared by the `C`
/// steps of the chunk (for `C = 1`, one mixture per entry).
pub(crate) fn modl_nll(
    out: &Tensor,
    a: &Tensor,
    k: usize,
    bins: usize,
    shared: bool,
    chunk: usize,
) -> Result<Tensor> {
    let (n, ce) = a.dims2()?;
    if chunk == 0 || ce % chunk != 0 {
        return Err(LearnError::Config(format!(
            "action chunk width {ce} is not a multiple of chunk {chunk}"
        )));
    }
    let ad = ce / chunk;
    let ck = ce * k;
    let lw = if shared { k } else { ad * k };
    let means = out.narrow(1, lw, ck)?.reshape((n, ce, k))?;
    let log_s = out
        .narrow(1, lw + ck, ck)?
        .reshape((n, ce, k))?
        .maximum(LOG_SCALE_MIN)?;
    let x = a
        .reshape((n, ce, 1))?
        .broadcast_as((n, ce, k))?
        .contiguous()?;
    let half_bin = 1.0 / (bins as f64 - 1.0);
    let centered = (&x - &means)?;
    let inv_s = log_s.neg()?.exp()?;
    let plus_in = (&inv_s * centered.affine(1.0, half_bin)?)?;
    let min_in = (&inv_s * centered.affine(1.0, -half_bin)?)?;
    let cdf_delta = (candle_nn::ops::sigmoid(&plus_in)? - candle_nn::ops::sigmoid(&min_in)?)?;
    let log_cdf_plus = (&plus_in - softplus(&plus_in)?)?;
    let log_one_minus_cdf_min = softplus(&min_in)?.neg()?;
    let mid_in = (&inv_s * &centered)?;
    let log_pdf_mid = ((&mid_in - &log_s)? - softplus(&mid_in)?.affine(2.0, 0.0)?)?;
    let log_mid_fallback = log_pdf_mid.affine(1.0, -((bins as f64 - 1.0) / 2.0).ln())?;
    let inner = cdf_delta
        .ge(1e-5f32)?
        .where_cond(&cdf_delta.maximum(1e-12f32)?.log()?, &log_mid_fallback)?;
    let upper = x.gt(0.999f32)?.where_cond(&log_one_minus_cdf_min, &inner)?;
    let lp = x.lt(-0.999f32)?.where_cond(&log_cdf_plus, &upper)?;
    if shared {
        let log_w = candle_nn::ops::log_softmax(&out.narrow(1, 0, k)?, D::Minus1)?;
        let ll = (lp.sum(1)? + log_w)?.log_sum_exp(D::Minus1)?;
        Ok(ll.mean_all()?.affine(-1.0 / ce as f64, 0.0)?)
    } else {
        let logits = out.narrow(1, 0, ad * k)?.reshape((n, ad, k))?;
        let log_w = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
        // [N, C, A, K] summed over the chunk's steps: one component per entry for the chunk.
        let per_entry = if chunk == 1 {
            lp
        } else {
            lp.reshape((n, chunk, ad, k))?.sum(1)?
        };
        let ll = (per_entry + log_w)?.log_sum_exp(D::Minus1)?;
        Ok(ll.mean_all()?.affine(-1.0 / chunk as f64, 0.0)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_policys_parameter_count_is_its_networks_and_an_oversized_one_is_refused() {
        let dims = |arch| ModelDims {
            arch,
            state_dim: 7,
            action_dim: 3,
            hidden: 16,
            layers: 2,
            latent_dim: 4,
            mixtures: 2,
            bins: 16,
            shared_mixture: false,
            chunk: 2,
            history: true,
            goal_offset: true,
            offsets: vec![[0, 1]],
            enc_channels: 5,
            enc_kernel: 3,
            enc_convs: 2,
        };
        for arch in [Arch::Gcbc, Arch::Lmp] {
            let d = dims(arch);
            let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
            let model = Model::new(&d, Source::Init(&mut rng), &Device::Cpu).unwrap();
            let count: usize = model.params.vars.iter().map(|(_, v)| v.elem_count()).sum();
            assert_eq!(d.parameters(), count as u128, "{arch:?}");
            d.validate().unwrap();
        }
        let huge = ModelDims {
            hidden: 256,
            mixtures: 1_000_000,
            ..dims(Arch::Lmp)
        };
        let e = huge.validate().unwrap_err().to_string();
        assert!(
            e.contains("the policy network would have") && e.contains("give smaller hidden"),
            "{e}"
        );
        // Sizes no network has are counted without wrapping round to a small count.
        for absurd in [
            ModelDims {
                mixtures: usize::MAX,
                ..dims(Arch::Lmp)
            },
            ModelDims {
                layers: usize::MAX,
                enc_convs: usize::MAX,
                ..dims(Arch::Lmp)
            },
        ] {
            assert!(absurd.parameters() > MAX_PARAMETERS, "{absurd:?}");
            assert!(absurd.validate().is_err());
        }
    }

    /// KL balancing keeps the KL's value and splits its gradient: `a` of it reaches the prior,
    /// `1 - a` the recogniser.
    #[test]
    fn kl_balancing_splits_the_gradient_and_keeps_the_value() {
        let dev = Device::Cpu;
        let var = |f: fn(f32) -> f32| {
            let v: Vec<f32> = (0..6).map(|i| f(i as f32)).collect();
            candle_core::Var::from_tensor(&Tensor::from_vec(v, (2, 3), &dev).unwrap()).unwrap()
        };
        let mu_q = var(|i| (i * 0.7).sin());
        let lv_q = var(|i| -0.5 + 0.1 * i);
        let mu_p = var(|i| (i * 0.3).cos());
        let lv_p = var(|i| 0.2 - 0.05 * i);
        let vars = [&mu_q, &lv_q, &mu_p, &lv_p];
        let grads = |kl: &Tensor| {
            let g = kl.backward().unwrap();
            vars.map(|v| {
                g.get(v)
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap()
            })
        };
        let plain = gaussian_kl(&mu_q, &lv_q, &mu_p, &lv_p).unwrap();
        let (value, bal, _) = balanced_kl(&mu_q, &lv_q, &mu_p, &lv_p, 0.8).unwrap();
        let (pv, bv, vv) = (
            plain.to_scalar::<f32>().unwrap(),
            bal.to_scalar::<f32>().unwrap(),
            value.to_scalar::<f32>().unwrap(),
        );
        assert!(pv > 0.1 && (pv - bv).abs() < 1e-6, "{pv} vs {bv}");
        assert!((pv - vv).abs() < 1e-6, "reported {vv} vs {pv}");
        let (gp, gb) = (grads(&plain), grads(&bal));
        for (k, w) in [(0, 0.2f32), (1, 0.2), (2, 0.8), (3, 0.8)] {
            assert!(
                gp[k].iter().any(|g| g.abs() > 1e-3),
                "var {k} has no gradient"
            );
            for (p, b) in gp[k].iter().zip(&gb[k]) {
                assert!((w * p - b).abs() < 1e-6, "var {k}: {b} vs {w} x {p}");
            }
        }
    }

    /// Free nats: below the threshold the term is the threshold and moves only the prior;
    /// above it, the KL itself with its gradient to both.
    #[test]
    fn free_nats_floor_the_kl_and_stop_only_the_recognisers_gradient_below() {
        let dev = Device::Cpu;
        let var = |v: Vec<f32>| {
            candle_core::Var::from_tensor(&Tensor::from_vec(v, (1, 3), &dev).unwrap()).unwrap()
        };
        let mu_q = var(vec![0.5f32, -0.25, 1.0]);
        let mu_p = var(vec![0.0f32; 3]);
        let zeros = Tensor::zeros((1, 3), DType::F32, &dev).unwrap();
        let grad_norms = |t: &Tensor| {
            let g = t.backward().unwrap();
            [&mu_q, &mu_p].map(|v| {
                g.get(v)
                    .map(|g| {
                        g.sqr()
                            .unwrap()
                            .sum_all()
                            .unwrap()
                            .to_scalar::<f32>()
                            .unwrap()
                    })
                    .unwrap_or(0.0)
            })
        };
        for balance in [None, Some(0.8)] {
            let (kl, train, to_prior) = match balance {
                None => {
                    let kl = gaussian_kl(&mu_q, &zeros, &mu_p, &zeros).unwrap();
                    let to_prior = gaussian_kl(&mu_q.detach(), &zeros, &mu_p, &zeros).unwrap();
                    (kl.clone(), kl, to_prior)
                }
                Some(a) => balanced_kl(&mu_q, &zeros, &mu_p, &zeros, a).unwrap(),
            };
            let v = f64::from(kl.to_scalar::<f32>().unwrap());
            assert!((v - 0.5 * (0.25 + 0.0625 + 1.0)).abs() < 1e-6, "{v}");
            for (free, value, q_moves) in [
                (0.0, v, true),
                (v / 2.0, v, true),
                (2.0 * v, 2.0 * v, false),
            ] {
                let t = free_nats_floor(&kl, train.clone(), &to_prior, free).unwrap();
                let got = f64::from(t.to_scalar::<f32>().unwrap());
                assert!((got - value).abs() < 1e-6, "free {free}: {got} vs {value}");
                let [gq, gp] = grad_norms(&t);
                assert_eq!(gq > 1e-6, q_moves, "{balance:?} free {free}: recogniser");
                assert!(
                    gp > 1e-6,
                    "{balance:?} free {free}: the prior must always move"
                );
            }
            // Below the floor the prior gets the gradient it gets above it.
            let below = free_nats_floor(&kl, train.clone(), &to_prior, 2.0 * v).unwrap();
            let above = free_nats_floor(&kl, train.clone(), &to_prior, 0.0).unwrap();
            let (gb, ga) = (grad_norms(&below)[1], grad_norms(&above)[1]);
            assert!((gb - ga).abs() < 1e-6 * ga.max(1.0), "{gb} vs {ga}");
        }
    }

    /// Plan samples: the first rows come from the proposal, the rest from the recogniser, and
    /// each part's gradient reaches only its own distribution's rows.
    #[test]
    fn plan_samples_draw_the_first_windows_from_the_proposal() {
        let dev = Device::Cpu;
        let var = |v: Vec<f32>| {
            candle_core::Var::from_tensor(&Tensor::from_vec(v, (3, 2), &dev).unwrap()).unwrap()
        };
        let mu_q = var(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let mu_p = var(vec![-1.0, -2.0, -3.0, -4.0, -5.0, -6.0]);
        let lv_q = Tensor::zeros((3, 2), DType::F32, &dev).unwrap();
        let lv_p = Tensor::full(2.0f32.ln() * 2.0, (3, 2), &dev).unwrap(); // sigma 2
        let eps = Tensor::full(0.5f32, (3, 2), &dev).unwrap();
        for k in [0usize, 1, 3, 5] {
            let z = plan_samples(&mu_q, &lv_q, &mu_p, &lv_p, &eps, k).unwrap();
            let rows = z.to_vec2::<f32>().unwrap();
            for (i, row) in rows.iter().enumerate() {
                let from_prior = i < k;
                for (j, &v) in row.iter().enumerate() {
                    let m = (2 * i + j + 1) as f32;
                    let want = if from_prior { -m + 2.0 * 0.5 } else { m + 0.5 };
                    assert!((v - want).abs() < 1e-5, "k {k} ({i}, {j}): {v} vs {want}");
                }
            }
            let g = z.sum_all().unwrap().backward().unwrap();
            let grad_rows = |v: &candle_core::Var| -> Vec<f32> {
                g.get(v)
                    .map(|t| t.sum(1).unwrap().to_vec1::<f32>().unwrap())
                    .unwrap_or_else(|| vec![0.0; 3])
            };
            let (gq, gp) = (grad_rows(&mu_q), grad_rows(&mu_p));
            for i in 0..3 {
                let from_prior = i < k;
                assert_eq!(gp[i] > 0.0, from_prior, "k {k} row {i}: proposal {gp:?}");
                assert_eq!(gq[i] > 0.0, !from_prior, "k {k} row {i}: recogniser {gq:?}");
            }
        }
    }

    /// One component: the shared and per-entry heads are the same distribution.
    #[test]
    fn shared_and_per_entry_heads_agree_with_one_component() {
        let dev = Device::Cpu;
        let (n, a) = (4, 3);
        let means: Vec<f32> = (0..n * a).map(|i| (i as f32 * 0.37).sin() * 0.8).collect();
        let log_s: Vec<f32> = (0..n * a).map(|i| -2.0 - 0.1 * i as f32).collect();
        let acts: Vec<f32> = (0..n * a).map(|i| (i as f32 * 0.71).cos() * 0.9).collect();
        let row = |logits: usize| -> Vec<f32> {
            (0..n)
                .flat_map(|r| {
                    let mut v = vec![0.3f32; logits];
                    v.extend_from_slice(&means[r * a..(r + 1) * a]);
                    v.extend_from_slice(&log_s[r * a..(r + 1) * a]);
                    v
                })
                .collect()
        };
        let x = Tensor::from_vec(acts, (n, a), &dev).unwrap();
        let shared = Tensor::from_vec(row(1), (n, 1 + 2 * a), &dev).unwrap();
        let per = Tensor::from_vec(row(a), (n, 3 * a), &dev).unwrap();
        let ls: f32 = modl_nll(&shared, &x, 1, 256, true, 1)
            .unwrap()
            .to_scalar()
            .unwrap();
        let lp: f32 = modl_nll(&per, &x, 1, 256, false, 1)
            .unwrap()
            .to_scalar()
            .unwrap();
        assert!((ls - lp).abs() < 1e-5, "{ls} vs {lp}");
        assert!(ls.is_finite() && ls > -10.0);
    }

    /// With one component a chunk of 2 actions is the same distribution as its 2 actions
    /// apart: chunked NLL (shared or per entry) = one-step NLL over the split rows.
    #[test]
    fn a_chunk_with_one_component_is_its_steps_apart() {
        let dev = Device::Cpu;
        let (n, a, c) = (3, 2, 2);
        let ce = a * c;
        let means: Vec<f32> = (0..n * ce).map(|i| (i as f32 * 0.53).sin() * 0.7).collect();
        let log_s: Vec<f32> = (0..n * ce).map(|i| -2.5 + 0.05 * i as f32).collect();
        let acts: Vec<f32> = (0..n * ce).map(|i| (i as f32 * 0.29).cos() * 0.8).collect();
        let chunk_row = |logits: usize| -> Vec<f32> {
            (0..n)
                .flat_map(|r| {
                    let mut v = vec![0.1f32; logits];
                    v.extend_from_slice(&means[r * ce..(r + 1) * ce]);
                    v.extend_from_slice(&log_s[r * ce..(r + 1) * ce]);
                    v
                })
                .collect()
        };
        let step_rows: Vec<f32> = (0..n * c)
            .flat_map(|r| {
                let mut v = vec![0.1f32; a];
                v.extend_from_slice(&means[r * a..(r + 1) * a]);
                v.extend_from_slice(&log_s[r * a..(r + 1) * a]);
                v
            })
            .collect();
        let nll = |out: Vec<f32>, rows: usize, width: usize, x: (usize, usize), sh, ch| -> f32 {
            let out = Tensor::from_vec(out, (rows, width), &dev).unwrap();
            let x = Tensor::from_vec(acts.clone(), x, &dev).unwrap();
            modl_nll(&out, &x, 1, 256, sh, ch)
                .unwrap()
                .to_scalar()
                .unwrap()
        };
        let steps = nll(step_rows, n * c, 3 * a, (n * c, a), false, 1);
        let shared = nll(chunk_row(1), n, 1 + 2 * ce, (n, ce), true, c);
        let per = nll(chunk_row(a), n, a + 2 * ce, (n, ce), false, c);
        assert!((steps - shared).abs() < 1e-5, "{steps} vs {shared}");
        assert!((steps - per).abs() < 1e-5, "{steps} vs {per}");
        // A width that is not a whole number of chunks is an error, not a panic.
        let out = Tensor::zeros((n, 1 + 2 * ce), DType::F32, &dev).unwrap();
        let x = Tensor::zeros((n, 3), DType::F32, &dev).unwrap();
        assert!(modl_nll(&out, &x, 1, 256, true, 2).is_err());
    }
}
