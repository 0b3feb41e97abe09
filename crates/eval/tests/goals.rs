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
