//! Task model and action model at batch 1 on the plain-f32 path.
//!
//! Networks: the sizes of the committed models (`models/train-task-model.toml`: 256 × 2 hidden,
//! `models/train-action-model.toml`: 512 × 2) on the playground's 23 state entries, a 16-entry
//! latent (task model: 63 inputs) and 5 action entries (action model: 28 inputs); weights from
//! a 1-step training run on random data. `action_rollout_32` is 32
//! recursive steps of the action model (one edge of 32 control steps).

use std::hint::black_box;
use std::ops::ControlFlow;
use std::path::Path;

use belt_learn::{
    ActionModel, DynamicsConfig, DynamicsScratch, LayoutInfo, PlayMeta, RolloutInfo,
    RolloutSidecar, RolloutWriter, TaskModel, train_action_model, train_task_model,
};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

const S: usize = 23;
const Z: usize = 16;
const A: usize = 5;
const T: u32 = 32;

fn meta() -> PlayMeta {
    PlayMeta {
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
    }
}

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// Random rollouts of `T` steps: enough to train both models for one step.
fn write_data(dir: &Path) {
    let info = RolloutSidecar {
        format_version: 1,
        rollouts: 0,
        latent_dim: Z,
        source_data_hash: "bench".into(),
        policy_weights_hash: "bench".into(),
        seed: 0,
        start_mode: "bench".into(),
        any_goal_fraction: None,
        horizons: None,
        goal_ahead: None,
        data_hash: String::new(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut w = RolloutWriter::create(dir, meta(), info).unwrap();
    for _ in 0..8 {
        let states = random(&mut rng, (T as usize + 1) * S);
        let actions = random(&mut rng, T as usize * A);
        let info = RolloutInfo {
            play_row: 0,
            goal_row: 0,
            horizon: T,
            goal: random(&mut rng, S),
            z: random(&mut rng, Z),
        };
        w.push_rollout(info, &states, &actions).unwrap();
    }
    w.finish().unwrap();
}

fn bench(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_data(&data);
    let cfg = DynamicsConfig {
        steps: 1,
        batch: 8,
        horizons: vec![T],
        ..DynamicsConfig::default()
    };
    let go = |_: &belt_learn::TrainProgress| ControlFlow::Continue(());
    let tm = train_task_model(&cfg, &data, &tmp.path().join("t"), go).unwrap();
    let task = TaskModel::load(tm.model_dir).unwrap();
    let cfg = DynamicsConfig { hidden: 512, ..cfg };
    let am = train_action_model(&cfg, &[data.as_path()], &tmp.path().join("a"), go).unwrap();
    let action = ActionModel::load(am.model_dir).unwrap();

    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (x, goal, z, a) = (
        random(&mut rng, S),
        random(&mut rng, S),
        random(&mut rng, Z),
        random(&mut rng, A),
    );
    let mut out = vec![0f32; S];
    let mut scratch = DynamicsScratch::default();
    let mut g = c.benchmark_group("dynamics");
    g.bench_function("task_model_predict", |b| {
        b.iter(|| task.predict(black_box(&x), &goal, &z, T, &mut out).unwrap())
    });
    g.bench_function("task_model_predict_with_scratch", |b| {
        b.iter(|| {
            task.predict_with(black_box(&x), &goal, &z, T, &mut scratch, &mut out)
                .unwrap()
        })
    });
    g.bench_function("action_model_predict", |b| {
        b.iter(|| action.predict(black_box(&x), &a, &mut out).unwrap())
    });
    let actions = random(&mut rng, T as usize * A);
    let mut traj = vec![0f32; T as usize * S];
    g.bench_function("action_rollout_32", |b| {
        b.iter(|| action.rollout(black_box(&x), &actions, &mut traj).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
