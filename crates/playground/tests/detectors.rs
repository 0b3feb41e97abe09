//! Task and chain detectors: sanity on scripted runs, purity, and incremental == whole.

mod common;

use belt_core::{SuccessDetector, check_trajectory};
use belt_playground::detect::{ChainDetector, detect, fired};
use belt_playground::layout::{OBS_DIM, Observation, idx};
use belt_playground::skills::{DEFAULT_MAX_STEPS, run_skill, start_pose_for};
use belt_playground::symbolic::{self, SymState};
use belt_playground::task::Task;
use belt_playground::{Action, Playground};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The other tasks a task's skill may complete on the way, measured over 40 scripted runs per
/// task (seed 9): sweeping the block into the drawer pushes it off the desk (knock_object) and
/// often sideways (sweep_left / sweep_right); putting it in the shelf grasps it flat first.
/// Every other pair is exclusive: e.g. a left rotation never fires the right one or a grasp.
fn may_also_fire(task: Task, other: Task) -> bool {
    match task {
        Task::OpenDrawer | Task::CloseDrawer => {
            matches!(other, Task::OpenDrawer | Task::CloseDrawer)
        }
        Task::OpenSliding | Task::CloseSliding => {
            matches!(other, Task::OpenSliding | Task::CloseSliding)
        }
        Task::SweepObject => matches!(
            other,
            Task::KnockObject | Task::SweepLeft | Task::SweepRight
        ),
        Task::PutInShelf => other == Task::GraspFlat,
        _ => false,
    }
}

/// Runs each task's skill from four admitting starts: its own detector fires, no other
/// detector does beyond [`may_also_fire`], and holding still afterwards for a second, from
/// wherever the skill left the scene, fires nothing.
#[test]
fn scripted_runs_fire_the_intended_detector_only() {
    let mut env = Playground::new().expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for task in Task::ALL {
        let starts: Vec<SymState> = symbolic::reset_states()
            .into_iter()
            .filter(|s| s.admits(task))
            .collect();
        for _ in 0..4 {
            let s = starts[rng.random_range(0..starts.len())];
            let start = env
                .reset_to_pose(&start_pose_for(&s, &mut rng))
                .expect("reset");
            let out = run_skill(&mut env, task, &mut rng, DEFAULT_MAX_STEPS).expect("skill");
            let f = fired(start.as_slice(), &out.states);
            assert!(f.contains(&task), "{task} from {s}: fired {f:?}");
            for other in f.into_iter().filter(|&o| o != task) {
                assert!(
                    may_also_fire(task, other),
                    "{task} from {s} also fired {other}"
                );
            }
            let end = *out.states.last().expect("the skill moved");
            let grip = out.actions.last().expect("an action").gripper;
            let held: Vec<Observation> = (0..30)
                .map(|_| env.step(&Action::hold(grip)).expect("step"))
                .collect();
            let f = fired(end.as_slice(), &held);
            assert!(
                f.is_empty(),
                "holding still after {task} from {s} fired {f:?}"
            );
        }
    }
}

fn flat_block_at_yaw(yaw: f64) -> Vec<f64> {
    let mut o = [0.0; OBS_DIM];
    o[idx::EE_POS..idx::EE_POS + 3].copy_from_slice(&[0.0, -0.3, 0.2]);
    o[idx::EE_YAW_COS] = 1.0;
    o[idx::BLOCK_POS..idx::BLOCK_POS + 3].copy_from_slice(&[0.1, -0.1, 0.025]);
    let (s, c) = yaw.sin_cos();
    o[idx::BLOCK_ROT6..idx::BLOCK_ROT6 + 6].copy_from_slice(&[c, s, 0.0, -s, c, 0.0]);
    o.to_vec()
}

/// The rotation is integrated continuously, so a turn across +-180 degrees counts.
#[test]
fn rotation_detectors_do_not_wrap() {
    let start = flat_block_at_yaw(2.9);
    let ccw: Vec<Vec<f64>> = (1..=20)
        .map(|i| flat_block_at_yaw(2.9 + i as f64 * 0.0785))
        .collect();
    assert!(detect(Task::RotateLeft, &start, &ccw));
    assert!(!detect(Task::RotateRight, &start, &ccw));
    let cw: Vec<Vec<f64>> = (1..=20)
        .map(|i| flat_block_at_yaw(-2.9 - i as f64 * 0.0785))
        .collect();
    let start = flat_block_at_yaw(-2.9);
    assert!(detect(Task::RotateRight, &start, &cw));
    assert!(!detect(Task::RotateLeft, &start, &cw));
    // A half turn is not a quarter turn, although the block looks the same.
    let half: Vec<Vec<f64>> = (1..=40)
        .map(|i| flat_block_at_yaw(-2.9 + i as f64 * 0.0785))
        .collect();
    let last = half.last().cloned().unwrap_or_default();
    assert!(!detect(Task::RotateLeft, &start, [last]));
}

/// Malformed observations never fire a detector and never panic.
#[test]
fn malformed_observations_are_ignored() {
    let good = Observation::default();
    let short = vec![0.0; 5];
    let nan = vec![f64::NAN; OBS_DIM];
    for task in Task::ALL {
        assert!(
            !detect(task, &short, [short.clone(), nan.clone()]),
            "{task}"
        );
        assert!(!detect(task, good.as_slice(), [nan.clone()]), "{task}");
    }
    let d = ChainDetector::new(vec![Task::PushRed]);
    assert!(!d.check_whole(&[short.clone(), short]));
    assert!(!d.check_whole::<Vec<f64>>(&[]));
}

/// A chain run skill after skill: the chain detector accepts it, incremental advancing over
/// random edge splits agrees with the whole-trajectory judgement, and a wrong order fails.
#[test]
fn chain_detector_incremental_equals_whole() {
    let mut env = Playground::new().expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let tasks = vec![
        Task::OpenDrawer,
        Task::PushBlue,
        Task::CloseSliding,
        Task::RotateLeft,
    ];
    let s = symbolic::admitting_starts(&tasks)[0];
    let start = env
        .reset_to_pose(&start_pose_for(&s, &mut rng))
        .expect("reset");
    let mut traj: Vec<Vec<f64>> = vec![start.as_slice().to_vec()];
    for &t in &tasks {
        let out = run_skill(&mut env, t, &mut rng, DEFAULT_MAX_STEPS).expect("skill");
        traj.extend(out.states.iter().map(|o| o.as_slice().to_vec()));
    }
    let detectors = [
        ChainDetector::new(tasks.clone()),
        ChainDetector::new(vec![Task::RotateLeft, Task::OpenDrawer]),
        ChainDetector::new(vec![Task::PushBlue, Task::PushBlue]),
        ChainDetector::new(vec![Task::OpenDrawer, Task::CloseDrawer]),
    ];
    let expected = [true, false, false, false];
    for (d, want) in detectors.iter().zip(expected) {
        let whole = d.check_whole(&traj);
        assert_eq!(whole, want, "{:?}", d.tasks);
        assert_eq!(check_trajectory(d, &traj), whole);
        for _ in 0..20 {
            let mut p = d.start(&traj[0]);
            let mut i = 0;
            while i + 1 < traj.len() {
                let len = rng.random_range(1..=64).min(traj.len() - 1 - i);
                p = d.advance(&p, &traj[i], &traj[i + 1..i + 1 + len]);
                i += len;
            }
            assert_eq!(
                SuccessDetector::<Vec<f64>>::is_success(d, &p),
                whole,
                "{:?}",
                d.tasks
            );
            assert!(SuccessDetector::<Vec<f64>>::score(d, &p) <= 1.0);
        }
    }
}

/// Moves the grasp centre to `target` (at most 1 cm a step, 120 steps at most), then holds
/// `hold` steps, recording every observation.
fn record_go(
    env: &mut Playground,
    states: &mut Vec<Observation>,
    target: [f64; 3],
    grip: f64,
    hold: usize,
) {
    let step = |env: &mut Playground| {
        let mut a = common::toward(env, target, 0.0, grip);
        for d in &mut a.dpos {
            *d = d.clamp(-0.01, 0.01);
        }
        env.step(&a).expect("step")
    };
    for _ in 0..120 {
        let e = env.observation().ee_pos();
        if (0..3).all(|k| (e[k] - target[k]).abs() < 0.003) {
            break;
        }
        states.push(step(env));
    }
    for _ in 0..hold {
        states.push(step(env));
    }
}

/// A block carried sideways (grasped, lifted 2 cm, moved 15 cm, put down) does not count as
/// a sweep, nor does one dragged along the desk between closed pads; the same displacement
/// by the sweep skill's push does.
#[test]
fn a_carried_block_is_not_a_sweep() {
    let mut env = Playground::new().expect("env");
    let block = [0.25, -0.12, 0.0255];
    for lift in [0.02, 0.0] {
        let start = env
            .reset_to_pose(&common::pose([0.25, -0.12, 0.12], 0.0, 0.09, block))
            .expect("reset");
        let mut states = Vec::new();
        record_go(&mut env, &mut states, [0.25, -0.12, 0.0385], 1.0, 2);
        record_go(&mut env, &mut states, [0.25, -0.12, 0.0385], -1.0, 12);
        record_go(&mut env, &mut states, [0.25, -0.12, 0.0385 + lift], -1.0, 2);
        record_go(&mut env, &mut states, [0.10, -0.12, 0.0385 + lift], -1.0, 2);
        record_go(&mut env, &mut states, [0.10, -0.12, 0.041], -1.0, 2);
        record_go(&mut env, &mut states, [0.10, -0.12, 0.041], 1.0, 10);
        record_go(&mut env, &mut states, [0.10, -0.12, 0.15], 1.0, 0);
        let end = states.last().expect("states").block_pos();
        assert!(
            end[0] < block[0] - 0.12,
            "the carry moved the block: {end:?}"
        );
        let th = belt_playground::Thresholds::default();
        assert!(th.flat_on_desk(states.last().expect("states")));
        assert!(states.iter().any(|o| th.grasped(o)), "it was grasped");
        assert!(
            !detect(Task::SweepLeft, start.as_slice(), &states),
            "a carry (lift {lift}) fired sweep_left"
        );
        // Without the push constraints (no lift limit, no grasp check) it would have fired.
        let loose = belt_playground::Thresholds {
            sweep_lift: 1.0,
            grasp_distance: 0.0,
            ..th
        };
        assert!(belt_playground::detect::detect_with(
            Task::SweepLeft,
            &loose,
            start.as_slice(),
            &states
        ));
    }
    // The sweep skill, from the same start, pushes the block and is accepted.
    let start = env
        .reset_to_pose(&common::pose([0.25, -0.12, 0.12], 0.0, 0.09, block))
        .expect("reset");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let out = run_skill(&mut env, Task::SweepLeft, &mut rng, DEFAULT_MAX_STEPS).expect("skill");
    let th = belt_playground::Thresholds::default();
    assert!(out.states.iter().all(|o| !th.grasped(o)));
    assert!(detect(Task::SweepLeft, start.as_slice(), &out.states));
}
