//! Playground throughput: control steps per second during a moving-gripper motion (one core),
//! and the cost of saving and restoring the full simulator state.
//!
//! The project's targets: >= 3,000 control steps/s/core; save + restore <= 1 us.
//! Run: `cargo bench -p belt-playground --bench env`.

use std::hint::black_box;

use belt_playground::{Action, Playground, SimState, StartPose};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

/// A smooth, bounded wander of the gripper over the desk with the fingers opening and closing,
/// so contacts with the block and buttons occur now and then.
fn wiggle(i: usize) -> Action {
    let t = i as f64;
    Action {
        dpos: [
            0.012 * (0.21 * t).sin(),
            0.012 * (0.13 * t).cos(),
            0.01 * (0.17 * t).sin(),
        ],
        dyaw: 0.1 * (0.07 * t).sin(),
        gripper: (0.05 * t).sin(),
    }
}

/// Steps between returns to the start state, so the motion stays in the same region.
const EPISODE: usize = 300;

fn control_step(c: &mut Criterion) {
    let mut env = Playground::new().expect("env");
    env.reset_from_seed(0).expect("reset");
    let start = env.save();
    let mut group = c.benchmark_group("playground");
    group.throughput(Throughput::Elements(1));
    let mut i = 0usize;
    group.bench_function("control_step_moving_gripper", |b| {
        b.iter(|| {
            if i.is_multiple_of(EPISODE) {
                env.restore(&start).expect("restore");
            }
            let obs = env.step(&wiggle(i)).expect("step");
            i += 1;
            black_box(obs)
        })
    });
    group.finish();
}

/// The same wander with the block held between the pads (contacts on every substep).
fn control_step_holding(c: &mut Criterion) {
    let mut env = Playground::new().expect("env");
    let pose = StartPose {
        ee_pos: [0.1, -0.1, 0.04],
        ee_yaw: 0.0,
        gripper_opening: 0.09,
        drawer_opening: 0.0,
        door_position: 0.0,
        block_pos: [0.1, -0.1, 0.0255],
        block_quat: [1.0, 0.0, 0.0, 0.0],
    };
    env.reset_to_pose(&pose).expect("reset");
    for _ in 0..10 {
        env.step(&Action::hold(-1.0)).expect("close");
    }
    for _ in 0..10 {
        env.step(&Action {
            dpos: [0.0, 0.0, 0.012],
            ..Action::hold(-1.0)
        })
        .expect("lift");
    }
    let start = env.save();
    let mut group = c.benchmark_group("playground");
    group.throughput(Throughput::Elements(1));
    let mut i = 0usize;
    group.bench_function("control_step_holding_block", |b| {
        b.iter(|| {
            if i.is_multiple_of(EPISODE) {
                env.restore(&start).expect("restore");
            }
            let mut a = wiggle(i);
            a.dpos[2] = 0.004 * (0.17 * i as f64).sin();
            a.gripper = -1.0;
            let obs = env.step(&a).expect("step");
            i += 1;
            black_box(obs)
        })
    });
    group.finish();
    let held = env.observation().block_pos()[2];
    assert!(
        held > 0.1,
        "the block fell out of the grasp during the benchmark (z = {held})"
    );
}

fn save_restore(c: &mut Criterion) {
    let mut env = Playground::new().expect("env");
    env.reset_from_seed(0).expect("reset");
    for i in 0..30 {
        env.step(&wiggle(i)).expect("step");
    }
    let mut state = env.save();
    let mut group = c.benchmark_group("playground");
    group.bench_function("save_into", |b| {
        b.iter(|| env.save_into(black_box(&mut state)));
    });
    group.bench_function("restore", |b| {
        b.iter(|| env.restore(black_box(&state)).expect("restore"));
    });
    group.bench_function("save_plus_restore", |b| {
        b.iter(|| {
            env.save_into(&mut state);
            env.restore(black_box(&state)).expect("restore");
        })
    });
    let mut scratch = SimState::from_vec(Vec::new());
    group.bench_function("save_allocating", |b| {
        b.iter(|| {
            scratch = env.save();
            black_box(&scratch);
        })
    });
    group.bench_function("reset_from_seed", |b| {
        let mut seed = 0u64;
        b.iter(|| {
            seed += 1;
            black_box(env.reset_from_seed(seed).expect("reset"))
        })
    });
    group.finish();
}

criterion_group!(benches, control_step, control_step_holding, save_restore);
criterion_main!(benches);
