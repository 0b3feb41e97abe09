//! Policy step cost on the plain-f32 path (batch 1 and batched), and candle's batch-1 forward
//! through an MLP of the same sizes (`candle/`), which that path replaces at inference.
//!
//! Network: the default sizes (hidden 256 × 2 layers, latent 16, 5 mixtures) on the
//! playground's dimensions (23 state entries, 5 actions); weights come from a 1-step training
//! run on toy data padded to those dimensions.

use std::hint::black_box;
use std::ops::ControlFlow;

use belt_learn::{Arch, LayoutInfo, PlayMeta, PlayWriter, Policy, TrainConfig, train_policy};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

const S: usize = 23;
const A: usize = 5;

fn trained(arch: Arch, root: &std::path::Path) -> Policy {
    trained_chunked(arch, 1, root)
}

fn trained_chunked(arch: Arch, chunk: usize, root: &std::path::Path) -> Policy {
    let data = root.join("data");
    if !data.join("play.json").exists() {
        let meta = PlayMeta {
            layout: LayoutInfo {
                version: 1,
                hash: "bench".into(),
                names: (0..S).map(|i| format!("s{i}")).collect(),
            },
            action_low: vec![-1.0; A],
            action_high: vec![1.0; A],
            env_version: "bench".into(),
            seed: 0,
            control_hz: 30.0,
            generator: None,
        };
        let mut w = PlayWriter::create(&data, meta).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..4 {
            w.begin_episode();
            for _ in 0..100 {
                let s: Vec<f32> = (0..S).map(|_| rng.random_range(-1.0..1.0)).collect();
                let a: Vec<f32> = (0..A).map(|_| rng.random_range(-1.0..1.0)).collect();
                w.push_step(&s, &a).unwrap();
            }
        }
        w.finish().unwrap();
    }
    let cfg = TrainConfig {
        arch,
        chunk,
        steps: 1,
        batch: 4,
        ..TrainConfig::default()
    };
    let out = root.join(format!("{arch:?}-{chunk}"));
    let rep = train_policy(&cfg, &data, &out, |_| ControlFlow::Continue(())).unwrap();
    Policy::load(rep.policy_dir).unwrap()
}

fn bench(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let state: Vec<f32> = (0..S).map(|_| rng.random_range(-1.0..1.0)).collect();
    let goal: Vec<f32> = (0..S).map(|_| rng.random_range(-1.0..1.0)).collect();
    for arch in [Arch::Gcbc, Arch::Lmp] {
        let policy = trained(arch, tmp.path());
        let z = policy.sample_z(&state, &goal, &mut rng).unwrap();
        let mut scratch = belt_learn::Scratch::default();
        let mut out = vec![0f32; A];
        c.bench_function(&format!("{arch:?}/act_into batch1"), |b| {
            b.iter(|| {
                policy
                    .act_into(
                        black_box(&state),
                        &goal,
                        &z,
                        &mut rng,
                        &mut scratch,
                        &mut out,
                    )
                    .unwrap();
                black_box(&out);
            })
        });
        c.bench_function(&format!("{arch:?}/act batch1 (allocating)"), |b| {
            b.iter(|| black_box(policy.act(black_box(&state), &goal, &z, &mut rng).unwrap()))
        });
        if arch == Arch::Lmp {
            c.bench_function("Lmp/sample_z batch1", |b| {
                b.iter(|| black_box(policy.sample_z(black_box(&state), &goal, &mut rng).unwrap()))
            });
        }
        let n = 64;
        let states = state.repeat(n);
        let goals = goal.repeat(n);
        let zs = z.repeat(n);
        c.bench_function(&format!("{arch:?}/act_batch 64 (per call)"), |b| {
            b.iter(|| black_box(policy.act_batch(&states, &goals, &zs, &mut rng).unwrap()))
        });
    }
}

/// The control loop's cost per step through an [`belt_learn::Actor`]: every step asks an
/// unchunked policy, a chunk-8 policy (shared mixture) once per 8 steps.
fn bench_actor(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let state: Vec<f32> = (0..S).map(|_| rng.random_range(-1.0..1.0)).collect();
    let goal: Vec<f32> = (0..S).map(|_| rng.random_range(-1.0..1.0)).collect();
    for chunk in [1, 8] {
        let policy = trained_chunked(Arch::Gcbc, chunk, tmp.path());
        let mut actor = belt_learn::Actor::new();
        let mut out = vec![0f32; A];
        c.bench_function(&format!("Gcbc/actor step (chunk {chunk})"), |b| {
            b.iter(|| {
                actor
                    .act(&policy, black_box(&state), &goal, &[], &mut rng, &mut out)
                    .unwrap();
                black_box(&out);
            })
        });
    }
}

/// candle's own batch-1 forward through an MLP of the GCBC decoder's sizes (input, `layers`
/// hidden layers of `hidden` with ReLU, the mixture logits), the path the plain-f32
/// `act_into` replaces at inference. Only the matrix products and activations are timed:
/// no sampling, so it is a lower bound on a candle policy step.
fn bench_candle(c: &mut Criterion) {
    use candle_core::{DType, Device, Module, Tensor};
    let tmp = tempfile::tempdir().unwrap();
    let policy = trained(Arch::Gcbc, tmp.path());
    let dims = &policy.config().dims;
    let dev = Device::Cpu;
    let vars = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vars, DType::F32, &dev);
    let mut sizes = vec![dims.decoder_input()];
    sizes.extend(std::iter::repeat_n(dims.hidden, dims.layers));
    sizes.push(dims.logit_dim());
    let layers: Vec<candle_nn::Linear> = sizes
        .windows(2)
        .enumerate()
        .map(|(i, w)| candle_nn::linear(w[0], w[1], vb.pp(format!("l{i}"))).unwrap())
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let input: Vec<f32> = (0..sizes[0]).map(|_| rng.random_range(-1.0..1.0)).collect();
    let name = format!("candle/mlp forward batch1 ({sizes:?})");
    c.bench_function(&name, |b| {
        b.iter(|| {
            let mut h = Tensor::from_slice(black_box(&input), (1, sizes[0]), &dev).unwrap();
            for (i, l) in layers.iter().enumerate() {
                h = l.forward(&h).unwrap();
                if i + 1 < layers.len() {
                    h = h.relu().unwrap();
                }
            }
            black_box(h.to_vec2::<f32>().unwrap())
        })
    });
}

criterion_group!(benches, bench, bench_actor, bench_candle);
criterion_main!(benches);
