//! BELT's goal samples drawn from task completions: every sample is the state at which a
//! task's detector fires on its episode, and the draw is deterministic.

use belt_eval::planning::GoalBank;
use belt_eval::play::record_play;
use belt_learn::PlayData;
use belt_playground::detect::detect;
use belt_playground::play::PlayConfig;
use belt_playground::task::Task;
use std::ops::ControlFlow;

#[test]
fn completion_goals_show_a_task_just_done_on_their_episode() {
    let dir = tempfile::tempdir().unwrap();
    let play_dir = dir.path().join("play");
    record_play(
        1.0,
        PlayConfig {
            seed: 4,
            episode_minutes: 0.5,
            ..PlayConfig::default()
        },
        &play_dir,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    let play = PlayData::load(&play_dir).unwrap();
    let bank = GoalBank::draw_completions(&play_dir, 40, 7).unwrap();
    assert_eq!(bank.goals.len(), 40);
    assert!(bank.completions);
    assert_eq!(bank, GoalBank::draw_completions(&play_dir, 40, 7).unwrap());
    let f64s = |r: std::ops::Range<usize>| -> Vec<Vec<f64>> {
        r.map(|i| play.state(i).iter().map(|&v| f64::from(v)).collect())
            .collect()
    };
    for g in &bank.goals {
        let row = (0..play.rows())
            .find(|&r| play.state(r) == g.as_slice())
            .expect("a goal is a row of the data");
        let ep = play
            .episodes
            .iter()
            .find(|e| e.contains(&row))
            .expect("the row is in an episode");
        let start = f64s(ep.start..ep.start + 1).remove(0);
        let done_at = |end: usize| -> Vec<Task> {
            let states = f64s(ep.start + 1..end);
            Task::ALL
                .into_iter()
                .filter(|&t| detect(t, &start, &states))
                .collect()
        };
        let (before, at) = (done_at(row), done_at(row + 1));
        assert!(
            at.iter().any(|t| !before.contains(t)),
            "row {row}: no task completes there (done before: {before:?}, at: {at:?})"
        );
    }
    // The uniform draw is another set of states.
    assert_ne!(bank.goals, GoalBank::draw(&play_dir, 40, 7).unwrap().goals);
}

#[test]
fn a_goal_bank_is_saved_whole_and_a_bad_one_names_its_goal() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/goals.json");
    let mut bank = GoalBank::load(&shipped).unwrap();
    bank.goals.truncate(3);
    let path = dir.path().join("goals.json");
    bank.save(&path).unwrap();
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["goals.json"], "no temporary file is left");
    assert_eq!(GoalBank::load(&path).unwrap().goals, bank.goals);
    let refused = |edit: &dyn Fn(&mut GoalBank), want: &str| {
        let mut b = bank.clone();
        edit(&mut b);
        b.save(&path).unwrap();
        let e = GoalBank::load(&path).unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
    };
    refused(&|b| b.goals.clear(), "it has no goals");
    refused(&|b| b.goals[1].truncate(3), "goal 1 has 3 entries");
    refused(&|b| b.goals[2][0] = 1e30, "goal 2's entry 0");
}
