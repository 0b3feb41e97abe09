//! Task model and action model at batch 1 on the plain-f32 path.
//!
//! The committed models (`models/task-model`: 256 × 2 hidden, no latent;
//! `models/action-model`: 512 × 2) on real states: start and goal states are BELT's goal
//! samples (`models/goals.json`, states of D_π). `action_rollout_32` is 32 recursive steps
//! of the action model (one edge of 32 control steps).

use std::hint::black_box;

use belt_learn::{ActionModel, DynamicsScratch, TaskModel};
use criterion::{Criterion, criterion_group, criterion_main};

mod common;
use common::{goal_states, models};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

const T: u32 = 32;

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn bench(c: &mut Criterion) {
    let task = TaskModel::load(models().join("task-model")).unwrap();
    let action = ActionModel::load(models().join("action-model")).unwrap();
    let states = goal_states();
    let (x, goal) = (&states[0], &states[1]);
    let s = x.len();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let z = random(&mut rng, task.latent_dim());
    let a = random(&mut rng, action.config().dims.action_dim);
    let mut out = vec![0f32; s];
    let mut scratch = DynamicsScratch::default();
    let mut g = c.benchmark_group("dynamics");
    g.bench_function("task_model_predict", |b| {
        b.iter(|| {
            task.predict(black_box(x), goal, &z, T, &mut out).unwrap();
            black_box(&out);
        })
    });
    g.bench_function("task_model_predict_with_scratch", |b| {
        b.iter(|| {
            task.predict_with(black_box(x), goal, &z, T, &mut scratch, &mut out)
                .unwrap();
            black_box(&out);
        })
    });
    g.bench_function("action_model_predict", |b| {
        b.iter(|| {
            action.predict(black_box(x), &a, &mut out).unwrap();
            black_box(&out);
        })
    });
    let actions = random(&mut rng, T as usize * a.len());
    let mut traj = vec![0f32; T as usize * s];
    g.bench_function("action_rollout_32", |b| {
        b.iter(|| {
            action.rollout(black_box(x), &actions, &mut traj).unwrap();
            black_box(&traj);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
