//! `policy_trace` on the committed Play-LMP: the traced trials are the benchmark's trials.

use belt_eval::goal_reaching::{GoalReachingConfig, TrialTrace, policy_check, policy_trace};
use belt_eval::layout::{action_bounds, layout_info};
use belt_learn::Policy;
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
    for task in tasks {
        let ok = traces
            .iter()
            .filter(|t| t.task == task.name() && t.success)
            .count();
        assert_eq!(
            ok as f64 / 3.0,
            check.tasks[task.name()].success,
            "{task:?}"
        );
    }
    // The same settings give the same trace.
    assert_eq!(policy_trace(&policy, &cfg, &tasks).unwrap(), traces);
}

#[test]
fn closest_approaches_are_minima_over_the_start_and_the_states() {
    let t = TrialTrace {
        task: "push_red".into(),
        trial: 0,
        success: false,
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
