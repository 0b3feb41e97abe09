//! Scripted skills, judged by the task detectors.

use belt_playground::skills::{chains_check, skills_check};
use belt_playground::task::Task;

/// A few trials per task: every skill must succeed in at least two of three (judged by the
/// task's detector; the measured rate over 50 trials is 1.0 for every task).
#[test]
fn every_skill_succeeds_in_most_trials() {
    let report = skills_check(3, 1).expect("check");
    println!("{report}");
    for task in Task::ALL {
        let (n, ok) = report.per_task[&task];
        assert_eq!(n, 3, "{task}");
        assert!(ok >= 2, "{task}: {ok}/3");
    }
}

/// Same seed, same start: the recorded states are bit-identical.
#[test]
fn skills_are_deterministic_per_seed() {
    use belt_playground::Playground;
    use belt_playground::skills::{DEFAULT_MAX_STEPS, run_skill, start_pose_for};
    use belt_playground::symbolic;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    let start = symbolic::reset_states()
        .into_iter()
        .find(|s| s.admits(Task::RotateLeft))
        .expect("a start for rotate_left");
    let run = || {
        let mut env = Playground::new().expect("env");
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        env.reset_to_pose(&start_pose_for(&start, &mut rng))
            .expect("reset");
        let out =
            run_skill(&mut env, Task::RotateLeft, &mut rng, DEFAULT_MAX_STEPS).expect("skill");
        out.states
            .iter()
            .flat_map(|o| o.as_slice().iter().map(|v| v.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<u64>>()
    };
    let (a, b) = (run(), run());
    assert!(!a.is_empty());
    assert_eq!(a, b);
}

/// The skills at the README's scale, on other seeds than `belt skills check --seed 1` (50
/// trials per task, every one judged by its task's detector; 40 Chain-4 chains judged by the
/// chain detector; about 20 s).
#[test]
fn skills_success_rates() {
    let report = skills_check(50, 7).expect("check");
    println!("{report}");
    assert_eq!(report.per_task.len(), Task::ALL.len(), "{report}");
    for task in Task::ALL {
        assert_eq!(report.per_task[&task].0, 50, "{}: {report}", task.name());
        assert!(report.rate(task) >= 0.96, "{}: {report}", task.name());
    }
    let chains = chains_check(40, 4, 11).expect("chains");
    println!(
        "chain-4: {}/{} ({:?})",
        chains.successes, chains.trials, chains.failures
    );
    assert_eq!(chains.trials, 40);
    assert!(chains.successes >= 38, "{:?}", chains.failures);
}

/// A button press is transient: the light comes on while the button is held and goes out when
/// the skill rises, so the segment's last state shows no light; its goal state
/// ([`goal_index`]) is the last one that does. A lasting task's goal is its last state.
#[test]
fn a_press_goal_is_its_last_lit_state() {
    use belt_playground::Playground;
    use belt_playground::detect::{detect, goal_index};
    use belt_playground::skills::{DEFAULT_MAX_STEPS, run_skill, start_pose_for};
    use belt_playground::symbolic;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    let mut env = Playground::new().expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (task, light) in [(Task::PushRed, 0), (Task::PushBlue, 2)] {
        let start = symbolic::reset_states()
            .into_iter()
            .find(|s| s.admits(task))
            .expect("a start");
        let s0 = env
            .reset_to_pose(&start_pose_for(&start, &mut rng))
            .expect("reset");
        let out = run_skill(&mut env, task, &mut rng, DEFAULT_MAX_STEPS).expect("skill");
        assert!(detect(task, s0.as_slice(), &out.states), "{task}");
        assert!(
            !out.states.last().expect("states").light_on(light),
            "{task}"
        );
        let g = goal_index(task, &out.states).expect("a goal");
        assert!(out.states[g].light_on(light), "{task}");
        assert!(
            g + 1 < out.steps,
            "{task}: the press is released before the end"
        );
        assert!(out.states[g + 1..].iter().all(|o| !o.light_on(light)));
    }
    let start = symbolic::reset_states()
        .into_iter()
        .find(|s| s.admits(Task::OpenDrawer))
        .expect("a start");
    env.reset_to_pose(&start_pose_for(&start, &mut rng))
        .expect("reset");
    let out = run_skill(&mut env, Task::OpenDrawer, &mut rng, DEFAULT_MAX_STEPS).expect("skill");
    assert_eq!(
        goal_index(Task::OpenDrawer, &out.states),
        Some(out.steps - 1)
    );
    assert_eq!(goal_index(Task::PushRed, &out.states), None);
}
