//! `policy_trace` on the committed Play-LMP: the traced trials are the benchmark's trials.

use belt_eval::goal_reaching::{
    GoalReachingConfig, TaskResult, TrialTrace, WITHIN_STEPS, policy_check, policy_trace,
};
use belt_eval::layout::{action_bounds, layout_info};
use belt_learn::Policy;
use belt_playground::detect::detect;
use belt_playground::task::Task;
use std::path::PathBuf;

fn policy() -> Policy {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/policy");
    Policy::load_for_layout(dir, &layout_info()).expect("the committed policy")
}

#[test]
fn traced_trials_are_the_checks_trials() {
    let policy = policy();
    let cfg = GoalReachingConfig {
        trials: 3,
        seed: 7,
        ..GoalReachingConfig::default()
    };
    let tasks = [Task::PushRed, Task::OpenDrawer];
    let traces = policy_trace(&policy, &cfg, &tasks).unwrap();
    let check = policy_check(&policy, &cfg).unwrap();
    assert_eq!(traces.len(), 6);
    let names = layout_info().names;
    let ee: Vec<usize> = ["ee_pos.x", "ee_pos.y", "ee_pos.z"]
        .iter()
        .map(|n| names.iter().position(|m| m == n).unwrap())
        .collect();
    let (low, high) = action_bounds();
    for (k, t) in traces.iter().enumerate() {
        let task = tasks[k / 3];
        assert_eq!((t.task.as_str(), t.trial), (task.name(), k % 3));
        assert_eq!(t.horizon, cfg.min_steps.max(t.scripted_steps));
        assert_eq!(t.actions.len(), t.states.len());
        if !t.unstable {
            assert_eq!(t.states.len(), t.horizon);
        }
        assert!(t.states.iter().all(|s| s.len() == names.len()));
        assert_eq!((t.start.len(), t.goal.len()), (names.len(), names.len()));
        for a in &t.actions {
            assert!(
                a.iter()
                    .zip(&low)
                    .zip(&high)
                    .all(|((v, l), h)| l <= v && v <= h)
            );
        }
        // The minimum includes the start, and the last state bounds it too.
        let dist = |x: &[f32]| {
            ee.iter()
                .map(|&i| f64::from(x[i] - t.goal[i]).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let closest = t.closest_to_goal(&ee, &ee);
        assert!(closest <= dist(&t.start) && closest <= dist(t.states.last().unwrap()));
        if t.success && task == Task::PushRed {
            // A press's goal is its lit state, the gripper down on the button.
            assert!(closest < 0.05, "{closest}");
        }
    }
    for t in &traces {
        // The detector fires at the recorded step and not before it.
        let task: Task = t.task.parse().unwrap();
        assert_eq!(t.success, t.steps_to_success.is_some());
        let start: Vec<f64> = t.start.iter().map(|&v| f64::from(v)).collect();
        let states: Vec<Vec<f64>> = t
            .states
            .iter()
            .map(|s| s.iter().map(|&v| f64::from(v)).collect())
            .collect();
        let fires = |n: usize| detect(task, &start, &states[..n]);
        match t.steps_to_success {
            Some(n) => assert!(n <= t.horizon && fires(n) && !fires(n - 1), "{t:?}"),
            None => assert!(t.unstable || !fires(states.len())),
        }
    }
    for task in tasks {
        let of_task: Vec<TrialTrace> = traces
            .iter()
            .filter(|t| t.task == task.name())
            .cloned()
            .collect();
        let r = &check.tasks[task.name()];
        // The check's figures are its trials', the traced ones.
        assert_eq!(*r, TaskResult::of(&of_task), "{task:?}");
        let ok = of_task.iter().filter(|t| t.success).count();
        assert_eq!(ok as f64 / 3.0, r.success, "{task:?}");
        let within: Vec<f64> = WITHIN_STEPS.iter().map(|k| r.success_within[k]).collect();
        assert!(within.windows(2).all(|w| w[0] <= w[1]) && within[2] <= r.success);
    }
    // The same settings give the same trace.
    assert_eq!(policy_trace(&policy, &cfg, &tasks).unwrap(), traces);
}

#[test]
fn a_tasks_figures_count_its_trials_by_steps_to_success() {
    let trial = |steps: Option<usize>, scripted: usize| TrialTrace {
        task: "open_drawer".into(),
        trial: 0,
        success: steps.is_some(),
        steps_to_success: steps,
        unstable: false,
        horizon: 200,
        scripted_steps: scripted,
        start: vec![],
        goal: vec![],
        states: vec![],
        actions: vec![],
    };
    let r = TaskResult::of(&[
        trial(Some(20), 100),
        trial(Some(70), 150),
        trial(None, 110),
        trial(Some(150), 160),
    ]);
    assert_eq!((r.trials, r.success), (4, 0.75));
    let within: Vec<(usize, f64)> = r.success_within.into_iter().collect();
    assert_eq!(within, vec![(32, 0.25), (64, 0.25), (96, 0.5)]);
    assert_eq!(r.mean_steps_to_success, Some(80.0));
    assert_eq!(r.mean_scripted_steps, 130.0);
    assert_eq!(
        TaskResult::of(&[trial(None, 90)]).mean_steps_to_success,
        None
    );
}

#[test]
fn closest_approaches_are_minima_over_the_start_and_the_states() {
    let t = TrialTrace {
        task: "push_red".into(),
        trial: 0,
        success: false,
        steps_to_success: None,
        unstable: false,
        horizon: 2,
        scripted_steps: 2,
        start: vec![1.0, 0.0],
        goal: vec![3.0, 4.0],
        states: vec![vec![3.0, 0.0], vec![3.0, 3.0]],
        actions: vec![vec![0.0], vec![0.0]],
    };
    // Distance of the state to the goal: start sqrt(4 + 16), then 4, then 1.
    assert_eq!(t.closest_to_goal(&[0, 1], &[0, 1]), 1.0);
    // Entry 0 against entry 1 of the same state: 1, 3, 0.
    assert_eq!(t.closest_within(&[0], &[1]), 0.0);
    // Entry 1 of the state against entry 0 of the goal: 3, 3, 0.
    assert_eq!(t.closest_to_goal(&[1], &[0]), 0.0);
}
