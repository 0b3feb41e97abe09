//! Play-data generator: determinism, coverage and statistics (its speed: the `play` benchmark).

use belt_playground::play::{PlayCheckpoint, PlayConfig, PlayEvent, PlayGenerator, PlayStats};
use belt_playground::task::Task;

fn stream(config: PlayConfig, steps: u64) -> (Vec<u64>, PlayStats) {
    let mut generator = PlayGenerator::new(config).expect("generator");
    let mut bits = Vec::new();
    let stats = generator
        .run(steps, |s| {
            step_bits(&s, &mut bits);
            Ok(())
        })
        .expect("run");
    (bits, stats)
}

fn short_episodes(seed: u64) -> PlayConfig {
    PlayConfig {
        seed,
        episode_minutes: 0.5,
        ..PlayConfig::default()
    }
}

/// Same seed, same stream, bit for bit; another seed, another stream.
#[test]
fn play_is_deterministic_per_seed() {
    let (a, sa) = stream(short_episodes(7), 2_000);
    let (b, sb) = stream(short_episodes(7), 2_000);
    assert_eq!(a, b);
    assert_eq!(sa, sb);
    let (c, _) = stream(short_episodes(8), 2_000);
    assert_ne!(a, c);
}

/// Bits of one step, as `stream` collects them.
fn step_bits(s: &belt_playground::play::PlayStep<'_>, bits: &mut Vec<u64>) {
    bits.push(u64::from(s.episode));
    bits.push(u64::from(s.t));
    bits.extend(s.obs.as_slice().iter().map(|v| v.to_bits()));
    bits.extend(s.action.to_array().iter().map(|v| v.to_bits()));
    bits.extend(s.next.as_slice().iter().map(|v| v.to_bits()));
}

/// A run from a checkpoint the stream handed out, on a fresh generator, gives the rest of the
/// uninterrupted stream bit for bit, and the same statistics.
#[test]
fn a_run_from_a_checkpoint_goes_on_with_the_same_stream() {
    let config = PlayConfig {
        seed: 5,
        episode_minutes: 0.2,
        ..PlayConfig::default()
    };
    let mut whole = Vec::new();
    let mut checkpoints: Vec<(usize, PlayCheckpoint)> = Vec::new();
    let stats = PlayGenerator::new(config)
        .expect("generator")
        .run_from(&PlayCheckpoint::default(), 2_000, |event| {
            match event {
                PlayEvent::Step(s) => step_bits(&s, &mut whole),
                PlayEvent::Checkpoint(c) => checkpoints.push((whole.len(), c.clone())),
            }
            Ok(())
        })
        .expect("run");
    assert!(
        checkpoints.len() >= 4,
        "one checkpoint per episode: {}",
        checkpoints.len()
    );
    assert_eq!(checkpoints[0].1, PlayCheckpoint::default());
    let (at, from) = &checkpoints[2];
    assert_eq!(from.episode, 2);
    assert_eq!(from.emitted, 2 * 360, "two episodes of 0.2 min at 30 Hz");
    let mut rest = Vec::new();
    let resumed = PlayGenerator::new(config)
        .expect("generator")
        .run_from(from, 2_000, |event| {
            if let PlayEvent::Step(s) = event {
                step_bits(&s, &mut rest);
            }
            Ok(())
        })
        .expect("run from the checkpoint");
    assert_eq!(rest, whole[*at..], "the stream goes on unchanged");
    assert_eq!(resumed, stats);
}

/// The stream has exactly the steps asked for, episodes restart their step counter, and the
/// observations chain (each step starts where the previous one ended, within an episode).
#[test]
fn play_stream_is_well_formed() {
    let mut generator = PlayGenerator::new(short_episodes(3)).expect("generator");
    let mut prev: Option<(u32, u32, Vec<f64>)> = None;
    let mut n = 0u64;
    let stats = generator
        .run(3_000, |s| {
            if let Some((e, t, next)) = &prev {
                if *e == s.episode {
                    assert_eq!(s.t, t + 1);
                    assert_eq!(next.as_slice(), s.obs.as_slice());
                } else {
                    assert_eq!(s.episode, e + 1);
                    assert_eq!(s.t, 0);
                }
            }
            assert!(s.t < 900, "episode longer than 0.5 min");
            prev = Some((s.episode, s.t, s.next.as_slice().to_vec()));
            n += 1;
            Ok(())
        })
        .expect("run");
    assert_eq!(n, 3_000);
    assert_eq!(stats.steps, 3_000);
    assert!(stats.episodes >= 4, "{stats:?}");
    let attempted: u64 = stats.per_task.values().map(|c| c.attempted).sum();
    let succeeded: u64 = stats.per_task.values().map(|c| c.succeeded).sum();
    assert!(attempted >= 5, "{stats:?}");
    assert!(succeeded * 2 >= attempted, "{stats:?}");
    assert!(stats.reaches + stats.pauses > 0, "{stats:?}");
}

/// A sink error stops the run and comes back.
#[test]
fn sink_errors_stop_the_run() {
    let mut generator = PlayGenerator::new(short_episodes(1)).expect("generator");
    let mut n = 0;
    let r = generator.run(1_000, |_| {
        n += 1;
        if n == 10 {
            Err(belt_playground::PlaygroundError::ActionLength {
                expected: 5,
                got: 0,
            })
        } else {
            Ok(())
        }
    });
    assert!(r.is_err());
    assert_eq!(n, 10);
}

/// Ten simulated minutes of default play (seed 1): no episode turns unstable, every one of the
/// 18 tasks is attempted, and the skills succeed on most attempts (play's noise and
/// interruptions make some fail; 115 of 123 on this seed). Speed: `cargo bench -p
/// belt-playground -- play/`.
#[test]
fn ten_minutes_of_play_attempt_every_task() {
    let mut generator = PlayGenerator::new(PlayConfig {
        seed: 1,
        ..PlayConfig::default()
    })
    .expect("generator");
    let stats = generator.run(18_000, |_| Ok(())).expect("run");
    for (task, c) in &stats.per_task {
        println!("{:<18} {:>4}/{:<4}", task.name(), c.succeeded, c.attempted);
    }
    assert_eq!((stats.steps, stats.unstable), (18_000, 0));
    let attempted: Vec<_> = stats
        .per_task
        .iter()
        .filter(|(_, c)| c.attempted > 0)
        .collect();
    assert_eq!(attempted.len(), Task::ALL.len(), "{:?}", stats.per_task);
    let (ok, all) = stats
        .per_task
        .values()
        .fold((0, 0), |(k, n), c| (k + c.succeeded, n + c.attempted));
    assert!(
        ok as f64 >= 0.85 * all as f64,
        "{ok} of {all} attempts succeeded"
    );
}

/// Binary gripper commands (the default): free reaching and pauses command the gripper fully
/// open or shut, so the stream holds only a handful of distinct gripper commands (the two
/// extremes and the sweeps' spreads to the block's width); uniform commands give hundreds.
#[test]
fn binary_gripper_commands_leave_no_half_open_reaches() {
    let distinct = |binary_gripper: bool| {
        let config = PlayConfig {
            binary_gripper,
            reach_probability: 0.5,
            pause_probability: 0.3,
            ..short_episodes(5)
        };
        let mut generator = PlayGenerator::new(config).expect("generator");
        let mut values = std::collections::BTreeSet::new();
        generator
            .run(4_000, |s| {
                values.insert(s.action.gripper.to_bits());
                Ok(())
            })
            .expect("run");
        values.len()
    };
    let binary = distinct(true);
    let uniform = distinct(false);
    assert!(binary <= 8, "{binary} distinct gripper commands");
    assert!(uniform > 20, "{uniform} distinct gripper commands");
}

/// Every reset state reads back as itself, exactly and as the nearest state; a scene in
/// between reads as the nearest end (a drawer most of the way open, a block lifted over the
/// desk), and only a block off the furniture has no nearest state.
#[test]
fn reset_scenes_read_back_as_their_symbolic_state() {
    use belt_playground::Playground;
    use belt_playground::detect::Thresholds;
    use belt_playground::layout::idx;
    use belt_playground::play::{nearest_symbolic_state, symbolic_state};
    use belt_playground::skills::start_pose_for;
    use belt_playground::symbolic::{Block, Drawer, SymState};
    use rand::SeedableRng;

    let th = Thresholds::default();
    let mut env = Playground::new().expect("env");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for s in SymState::all() {
        let o = env
            .reset_to_pose(&start_pose_for(&s, &mut rng))
            .expect("reset");
        assert_eq!(symbolic_state(&o, &th), Some(s), "{s}");
        assert_eq!(nearest_symbolic_state(&o, &th), Some(s), "{s}");
        if s.drawer == Drawer::Closed {
            let mut ajar = o;
            ajar.0[idx::DRAWER] = 0.8 * th.drawer_open;
            assert_eq!(symbolic_state(&ajar, &th), None, "{s}");
            let near = nearest_symbolic_state(&ajar, &th).expect("nearest");
            assert_eq!(near.drawer, Drawer::Open, "{s}");
        }
        if let Block::OnDesk { .. } = s.block {
            let mut lifted = o;
            lifted.0[idx::BLOCK_POS + 2] += 0.1;
            assert_eq!(nearest_symbolic_state(&lifted, &th), Some(s), "{s}");
            let mut fallen = o;
            fallen.0[idx::BLOCK_POS] = 3.0;
            assert_eq!(nearest_symbolic_state(&fallen, &th), None, "{s}");
        }
    }
}
