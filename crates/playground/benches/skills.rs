//! Skill throughput: control steps per second (one core) while the scripted skills run — a
//! fixed sequence of skills from a fixed start, replayed from a saved state each iteration —
//! and while the play generator streams.
//!
//! Run: `cargo bench -p belt-playground --bench skills`.

use std::hint::black_box;

use belt_playground::Playground;
use belt_playground::play::{PlayConfig, PlayGenerator};
use belt_playground::skills::{DEFAULT_MAX_STEPS, run_skill, start_pose_for};
use belt_playground::symbolic::{Block, DeskSpot, Door, Drawer, Pose, SymState};
use belt_playground::task::Task;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Touches every object: drawer, door, buttons, a push, grasps and a rotation.
const SEQUENCE: [Task; 8] = [
    Task::OpenDrawer,
    Task::PushRed,
    Task::SweepRight,
    Task::RotateLeft,
    Task::OpenSliding,
    Task::PutInShelf,
    Task::PullOutOfShelf,
    Task::CloseDrawer,
];

fn skills_sequence(c: &mut Criterion) {
    let mut env = Playground::new().expect("env");
    let start = SymState::new(
        Drawer::Closed,
        Door::Left,
        Block::OnDesk {
            pose: Pose::Flat,
            spot: DeskSpot::Left,
        },
    );
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    env.reset_to_pose(&start_pose_for(&start, &mut rng))
        .expect("reset");
    let saved = env.save();
    let run = |env: &mut Playground| -> u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut steps = 0;
        for task in SEQUENCE {
            let out = run_skill(env, task, &mut rng, DEFAULT_MAX_STEPS).expect("skill");
            steps += out.steps as u64;
        }
        steps
    };
    // The sequence is deterministic, so its length is the throughput per iteration.
    env.restore(&saved).expect("restore");
    let steps = run(&mut env);
    let mut group = c.benchmark_group("skills");
    group.sample_size(10);
    group.throughput(Throughput::Elements(steps));
    group.bench_function("fixed_sequence_control_steps", |b| {
        b.iter(|| {
            env.restore(&saved).expect("restore");
            black_box(run(&mut env))
        })
    });
    group.finish();
}

fn play_stream(c: &mut Criterion) {
    const STEPS: u64 = 3_000;
    let mut group = c.benchmark_group("play");
    group.sample_size(10);
    group.throughput(Throughput::Elements(STEPS));
    group.bench_function("generator_control_steps", |b| {
        // The generator (a fresh MuJoCo scene) is built outside the timed part.
        b.iter_batched(
            || {
                PlayGenerator::new(PlayConfig {
                    seed: 1,
                    ..PlayConfig::default()
                })
                .expect("generator")
            },
            |mut generator| {
                let mut sum = 0.0;
                generator
                    .run(STEPS, |s| {
                        sum += s.next.as_slice()[0];
                        Ok(())
                    })
                    .expect("play");
                black_box(sum)
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, skills_sequence, play_stream);
criterion_main!(benches);
