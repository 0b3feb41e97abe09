//! Training on the toy reaching system: real learning, determinism, resume, NaN stop,
//! checkpoint validation, plain-f32 inference.

use std::ops::ControlFlow;
use std::path::Path;

mod common;

use belt_learn::checkpoint::{CONFIG_FILE, WEIGHTS_FILE, check_action_bounds};
use belt_learn::synthetic;
use belt_learn::train::{CHECKPOINTS_DIR, LOSSES_CSV};
use belt_learn::{
    Actor, Arch, LayoutInfo, LearnError, PlayData, Policy, Sampling, TrainConfig,
    configure_sampling, train_on_data,
};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

fn tiny(arch: Arch, steps: usize) -> TrainConfig {
    TrainConfig {
        arch,
        hidden: 64,
        latent_dim: 4,
        mixtures: 3,
        enc_channels: 16,
        window_min: 8,
        window_max: 16,
        batch: 16,
        steps_per_window: 4,
        steps,
        lr: 5e-3,
        val_fraction: 0.2,
        val_batches: 4,
        eval_every: 20,
        checkpoint_every: 20,
        seed: 11,
        ..TrainConfig::default()
    }
}

fn toy_data(dir: &Path) -> PlayData {
    synthetic::write_reaching_play(dir, 60, 100, 30, 3).unwrap();
    PlayData::load(dir).unwrap()
}

fn go() -> impl FnMut(&belt_learn::TrainProgress) -> ControlFlow<()> {
    |_| ControlFlow::Continue(())
}

fn csv_val_losses(out: &Path) -> Vec<f32> {
    let text = std::fs::read_to_string(out.join(LOSSES_CSV)).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn gcbc_learns_and_plain_policy_moves_toward_the_goal() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let out = tmp.path().join("run");
    let cfg = tiny(Arch::Gcbc, 300);
    let report = train_on_data(&cfg, &data, &out, go()).unwrap();
    assert_eq!(report.steps, 300);
    let val = csv_val_losses(&out);
    assert_eq!(val.len(), 15);
    eprintln!("gcbc val {val:?}");
    assert!(
        val[val.len() - 1] < val[0] - 0.5,
        "validation NLL should drop clearly: {val:?}"
    );

    let policy = Policy::load(&report.policy_dir).unwrap();
    assert_eq!(policy.latent_dim(), 0);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    // From the origin towards a goal at +x: mean sampled dx must be positive, dy ~ 0.
    let (state, goal) = ([0.0, 0.0, 0.0, 1.0], [0.4, 0.0, 0.0, 1.0]);
    let mut sum = [0f32; 3];
    for _ in 0..200 {
        let a = policy.act(&state, &goal, &[], &mut rng).unwrap();
        for i in 0..3 {
            assert!(a[i].abs() <= synthetic::MAX_STEP + 1e-6);
            sum[i] += a[i] / 200.0;
        }
    }
    assert!(sum[0] > 0.02, "mean action {sum:?}");
    assert!(
        sum[1].abs() < 0.015 && sum[2].abs() < 0.015,
        "mean action {sum:?}"
    );
    // Batched = rows of batch 1 (same rng stream).
    let states = [state, state].concat();
    let goals = [goal, goal].concat();
    let mut r1 = ChaCha8Rng::seed_from_u64(5);
    let mut r2 = ChaCha8Rng::seed_from_u64(5);
    let batch = policy.act_batch(&states, &goals, &[], &mut r1).unwrap();
    let mut single = policy.act(&state, &goal, &[], &mut r2).unwrap();
    single.extend(policy.act(&state, &goal, &[], &mut r2).unwrap());
    assert_eq!(batch, single);
}

/// The history input: in the toy play the action follows a hidden intermediate target, which
/// the last step's motion reveals (each action is 0.85 of the previous one between target
/// changes), so a decoder that sees the state change predicts held-out actions much better;
/// an [`Actor`] hands it the change between the states it is given, and `restart` forgets it.
#[test]
fn a_history_input_reads_the_motion_and_the_actor_supplies_it() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let mut last = Vec::new();
    for history in [false, true] {
        let out = tmp.path().join(format!("run-{history}"));
        let cfg = TrainConfig {
            history,
            ..tiny(Arch::Gcbc, 300)
        };
        let report = train_on_data(&cfg, &data, &out, go()).unwrap();
        last.push(*csv_val_losses(&out).last().unwrap());
        if !history {
            continue;
        }
        let policy = Policy::load(&report.policy_dir).unwrap();
        assert!(policy.has_history());
        let a = policy.action_dim();
        let goal = [0.4f32, 0.0, 0.0, 1.0];
        let (prev, state) = ([0.0f32, 0.06, 0.0, 1.0], [0.0f32, 0.0, 0.0, 1.0]);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut step = vec![0f32; a];
        let (mut dy_moving, mut dy_rest) = (0f32, 0f32);
        let mut actor = Actor::new();
        for _ in 0..200 {
            // Moving in -y: the actor saw `prev`, then `state`.
            actor.restart();
            actor
                .act(&policy, &prev, &goal, &[], &mut rng, &mut step)
                .unwrap();
            actor
                .act(&policy, &state, &goal, &[], &mut rng, &mut step)
                .unwrap();
            dy_moving += step[1] / 200.0;
            // At rest: a restarted actor sees no change.
            actor.restart();
            actor
                .act(&policy, &state, &goal, &[], &mut rng, &mut step)
                .unwrap();
            dy_rest += step[1] / 200.0;
        }
        eprintln!("mean dy: moving {dy_moving}, at rest {dy_rest}");
        assert!(dy_moving < -0.02, "moving: mean dy {dy_moving}");
        assert!(
            dy_rest.abs() < dy_moving.abs() / 2.0,
            "rest {dy_rest} moving {dy_moving}"
        );
    }
    eprintln!("validation loss plain / history: {last:?}");
    assert!(
        last[1] < last[0] - 0.3,
        "validation loss plain / history: {last:?}"
    );
}

/// Action chunking: the head predicts 4 actions at once; the learned chunk heads for the goal
/// at every one of its steps, and an [`Actor`] plays a chunk to its end before asking again.
#[test]
fn chunked_gcbc_learns_and_the_actor_plays_whole_chunks() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    for shared in [true, false] {
        let out = tmp.path().join(format!("run-{shared}"));
        let cfg = TrainConfig {
            chunk: 4,
            shared_mixture: shared,
            ..tiny(Arch::Gcbc, 300)
        };
        let report = train_on_data(&cfg, &data, &out, go()).unwrap();
        let val = csv_val_losses(&out);
        assert!(
            val[val.len() - 1] < val[0] - 0.5,
            "shared {shared}: {val:?}"
        );
        let policy = Policy::load(&report.policy_dir).unwrap();
        assert_eq!(policy.chunk(), 4);
        let (state, goal) = ([0.0, 0.0, 0.0, 1.0], [0.4, 0.0, 0.0, 1.0]);
        let a = policy.action_dim();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut scratch = belt_learn::Scratch::default();
        let mut chunk = vec![0f32; 4 * a];
        let mut mean_dx = [0f32; 4];
        for _ in 0..200 {
            policy
                .act_chunk_into(&state, &goal, &[], &mut rng, &mut scratch, &mut chunk)
                .unwrap();
            for t in 0..4 {
                mean_dx[t] += chunk[t * a] / 200.0;
            }
        }
        assert!(
            mean_dx.iter().all(|&dx| dx > 0.02),
            "shared {shared}: mean dx per chunk step {mean_dx:?}"
        );
        // The actor returns the 4 actions of one chunk, then samples the next at the state it
        // is given then; the same seed gives the same chunk as a direct call.
        let mut r1 = ChaCha8Rng::seed_from_u64(9);
        let mut r2 = ChaCha8Rng::seed_from_u64(9);
        policy
            .act_chunk_into(&state, &goal, &[], &mut r1, &mut scratch, &mut chunk)
            .unwrap();
        let mut actor = Actor::new();
        let mut step = vec![0f32; a];
        for t in 0..4 {
            // Other states mid-chunk do not change the chunk being played.
            let s = [0.1 * t as f32, 0.0, 0.0, 1.0];
            actor
                .act(&policy, &s, &goal, &[], &mut r2, &mut step)
                .unwrap();
            assert_eq!(step, chunk[t * a..(t + 1) * a], "step {t}");
        }
        assert_eq!(actor.pending(&policy), 0);
        actor
            .act(&policy, &state, &goal, &[], &mut r2, &mut step)
            .unwrap();
        assert_eq!(actor.pending(&policy), 3);
        actor.reset();
        assert_eq!(actor.pending(&policy), 0);
    }
    // A chunk as long as the shortest window is refused with the accepted range.
    let bad = TrainConfig {
        chunk: 8,
        ..tiny(Arch::Gcbc, 10)
    };
    let err = train_on_data(&bad, &data, &tmp.path().join("bad"), go()).unwrap_err();
    assert!(err.to_string().contains("chunk"), "{err}");
}

#[test]
fn lmp_learns_with_prior_latents() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    // Plans from the recogniser only (Learning from Play), and half of them from the proposal.
    for prior_fraction in [0.0, 0.5] {
        let out = tmp.path().join(format!("run-{prior_fraction}"));
        let cfg = TrainConfig {
            prior_fraction,
            ..tiny(Arch::Lmp, 300)
        };
        let report = train_on_data(&cfg, &data, &out, go()).unwrap();
        let val = csv_val_losses(&out);
        eprintln!("lmp prior_fraction {prior_fraction} val {val:?}");
        assert!(
            val[val.len() - 1] < val[0] - 0.5,
            "{prior_fraction}: {val:?}"
        );
        assert!(report.final_val_loss.is_some());
        let policy = Policy::load(&report.policy_dir).unwrap();
        assert_eq!(policy.latent_dim(), 4);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (state, goal) = ([0.0, 0.0, 0.0, 1.0], [0.0, -0.4, 0.0, 1.0]);
        let mut dy = 0.0;
        for _ in 0..200 {
            let z = policy.sample_z(&state, &goal, &mut rng).unwrap();
            dy += policy.act(&state, &goal, &z, &mut rng).unwrap()[1] / 200.0;
        }
        assert!(dy < -0.015, "{prior_fraction}: mean dy {dy}");
        // Wrong latent size is an error, not a panic.
        assert!(matches!(
            policy.act(&state, &goal, &[0.0; 3], &mut rng),
            Err(LearnError::Shape { .. })
        ));
    }
}

#[test]
fn same_seed_same_bytes_and_resume_matches_uninterrupted() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let cfg = tiny(Arch::Lmp, 60);
    let a = train_on_data(&cfg, &data, &tmp.path().join("a"), go()).unwrap();
    let b = train_on_data(&cfg, &data, &tmp.path().join("b"), go()).unwrap();
    let wa = std::fs::read(a.policy_dir.join(WEIGHTS_FILE)).unwrap();
    let wb = std::fs::read(b.policy_dir.join(WEIGHTS_FILE)).unwrap();
    assert!(wa == wb, "same seed must give the same weights");

    // Interrupt at step 30 (a checkpoint is written), then resume to 60.
    let c_dir = tmp.path().join("c");
    let first = train_on_data(&cfg, &data, &c_dir, |p| {
        if p.step == 30 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert!(first.interrupted);
    assert_eq!(first.steps, 30);
    let second = train_on_data(&cfg, &data, &c_dir, go()).unwrap();
    assert_eq!(second.resumed_from, Some(30));
    assert_eq!(second.steps, 60);
    let wc = std::fs::read(second.policy_dir.join(WEIGHTS_FILE)).unwrap();
    assert!(wa == wc, "resumed run must match the uninterrupted one");
    // The CSV has each evaluation step once.
    let steps: Vec<String> = std::fs::read_to_string(c_dir.join(LOSSES_CSV))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().to_string())
        .collect();
    assert_eq!(steps, ["20", "40", "60"]);

    // Killed (not stopped) during the last save: the rerun resumes from step 40, drops the
    // stale step-60 losses row, replaces the torn folder and ends with the same bytes.
    let torn = common::kill_during_last_save(&c_dir, WEIGHTS_FILE, &second.policy_dir);
    let killed = train_on_data(&cfg, &data, &c_dir, go()).unwrap();
    assert_eq!((killed.resumed_from, killed.steps), (Some(40), 60));
    assert!(!torn.exists(), "the torn folder is replaced");
    assert!(wa == std::fs::read(killed.policy_dir.join(WEIGHTS_FILE)).unwrap());
    assert_eq!(
        common::losses_without_wall(&c_dir),
        common::losses_without_wall(&tmp.path().join("a"))
    );

    // Rerunning the finished run trains nothing and keeps its final losses, in the report and
    // in the policy it writes again.
    let third = train_on_data(&cfg, &data, &c_dir, go()).unwrap();
    assert_eq!((third.resumed_from, third.steps), (Some(60), 60));
    assert!(second.final_val_loss.is_some());
    assert_eq!(third.final_val_loss, second.final_val_loss);
    assert_eq!(third.final_train_loss, second.final_train_loss);
    let written = belt_learn::checkpoint::read_config(&third.policy_dir).unwrap();
    assert_eq!(written.metrics.val_loss, second.final_val_loss);
    assert!(wa == std::fs::read(third.policy_dir.join(WEIGHTS_FILE)).unwrap());

    // A different configuration in the same folder is refused.
    let other = TrainConfig {
        hidden: 48,
        ..cfg.clone()
    };
    let err = train_on_data(&other, &data, &c_dir, go()).unwrap_err();
    assert!(matches!(err, LearnError::ResumeMismatch { .. }), "{err}");
    // The message names the field that differs, not both whole configurations.
    let text = err.to_string();
    assert!(
        text.contains("network dims differs (hidden: 64 there, 48 now)"),
        "{text}"
    );
    // With the checkpoints gone, starting afresh would replace the finished policy: refused.
    std::fs::remove_dir_all(c_dir.join("checkpoints")).unwrap();
    let e = train_on_data(&cfg, &data, &c_dir, go()).unwrap_err();
    assert!(
        e.to_string().contains("already holds a trained policy"),
        "{e}"
    );
    assert!(wa == std::fs::read(third.policy_dir.join(WEIGHTS_FILE)).unwrap());
}

#[test]
fn nan_loss_stops_and_keeps_the_last_good_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let out = tmp.path().join("run");
    let cfg = TrainConfig {
        debug_nan_at_step: Some(47),
        ..tiny(Arch::Gcbc, 100)
    };
    let err = train_on_data(&cfg, &data, &out, go()).unwrap_err();
    let LearnError::NonFiniteLoss {
        step, last_good, ..
    } = &err
    else {
        panic!("expected NonFiniteLoss, got {err}");
    };
    assert_eq!(*step, 47);
    let good = last_good.clone().expect("a checkpoint at step 40");
    assert!(
        good.ends_with(format!("{CHECKPOINTS_DIR}/step-000000040")),
        "{good:?}"
    );
    assert!(err.to_string().contains("step-000000040"), "{err}");
    Policy::load(&good).unwrap();
}

#[test]
fn bad_checkpoints_give_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let out = tmp.path().join("run");
    let report = train_on_data(&tiny(Arch::Gcbc, 20), &data, &out, go()).unwrap();
    let dir = report.policy_dir;

    let other = LayoutInfo {
        hash: "ffffffffffffffff".into(),
        ..synthetic::layout()
    };
    let err = Policy::load_for_layout(&dir, &other).unwrap_err();
    assert!(
        matches!(&err, LearnError::LayoutMismatch { expected, actual, .. }
            if expected == "ffffffffffffffff" && actual == &synthetic::layout().hash),
        "{err}"
    );
    Policy::load_for_layout(&dir, &synthetic::layout()).unwrap();

    // An environment with other action bounds (another control rate) is refused, naming both.
    let config = Policy::load(&dir).unwrap().config().clone();
    let (low, high) = (config.action_low.clone(), config.action_high.clone());
    check_action_bounds(&dir, (&low, &high), (&low, &high)).unwrap();
    let tripled: Vec<f32> = high.iter().map(|h| 3.0 * h).collect();
    let err = check_action_bounds(&dir, (&low, &high), (&low, &tripled)).unwrap_err();
    assert!(
        matches!(&err, LearnError::ActionBoundsMismatch { expected_high, actual_high, .. }
            if expected_high == &tripled && actual_high == &high),
        "{err}"
    );
    assert!(err.to_string().contains("retrain"), "{err}");

    // Truncated weights.
    let w = dir.join(WEIGHTS_FILE);
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    let err = Policy::load(&dir).unwrap_err();
    assert!(matches!(err, LearnError::CorruptCheckpoint { .. }), "{err}");

    // Garbage weights with a matching recorded hash still fail to parse cleanly.
    let garbage = vec![0xffu8; 64];
    std::fs::write(&w, &garbage).unwrap();
    let cfg_path = dir.join(CONFIG_FILE);
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    cfg["weights_hash"] = format!("{:016x}", belt_learn::data::fnv1a64(&garbage)).into();
    std::fs::write(&cfg_path, cfg.to_string()).unwrap();
    let err = Policy::load(&dir).unwrap_err();
    assert!(matches!(err, LearnError::CorruptCheckpoint { .. }), "{err}");
}

#[test]
fn a_weight_average_is_the_written_policy_and_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let plain = tiny(Arch::Gcbc, 60);
    let cfg = TrainConfig {
        ema: Some(0.9),
        ..plain.clone()
    };
    let weights = |d: &Path| std::fs::read(d.join(WEIGHTS_FILE)).unwrap();
    let raw = train_on_data(&plain, &data, &tmp.path().join("raw"), go()).unwrap();
    let avg = train_on_data(&cfg, &data, &tmp.path().join("avg"), go()).unwrap();
    // Averaging does not change training: the same raw weights in the last checkpoint and the
    // same losses; the policy written at the end is the average, not the last step.
    let last = |run: &str| {
        tmp.path()
            .join(run)
            .join(CHECKPOINTS_DIR)
            .join("step-000000060")
    };
    assert!(weights(&last("raw")) == weights(&last("avg")));
    assert_eq!(raw.final_val_loss, avg.final_val_loss);
    assert!(weights(&raw.policy_dir) == weights(&last("raw")));
    assert!(weights(&avg.policy_dir) != weights(&last("avg")));
    assert!(Policy::load_for_layout(&avg.policy_dir, &synthetic::layout()).is_ok());

    // Interrupted at step 20 and resumed, the average is the uninterrupted one.
    let dir = tmp.path().join("resumed");
    let first = train_on_data(&cfg, &data, &dir, |p| {
        if p.step == 20 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert!(first.interrupted);
    let second = train_on_data(&cfg, &data, &dir, go()).unwrap();
    assert_eq!(second.resumed_from, Some(20));
    assert!(weights(&second.policy_dir) == weights(&avg.policy_dir));

    // A run without the average does not resume as one with it.
    let err = train_on_data(&plain, &data, &dir, go()).unwrap_err();
    assert!(matches!(err, LearnError::ResumeMismatch { .. }), "{err}");
}

#[test]
fn a_decoder_warm_started_from_a_gcbc_starts_at_its_loss() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let gcbc = train_on_data(
        &tiny(Arch::Gcbc, 300),
        &data,
        &tmp.path().join("gcbc"),
        go(),
    )
    .unwrap()
    .policy_dir;
    let gcbc_val = *csv_val_losses(&tmp.path().join("gcbc")).last().unwrap();
    // A near-zero learning rate: the first evaluation shows the starting point.
    let still = |init: Option<&Path>| TrainConfig {
        lr: 1e-9,
        init_decoder: init.map(Path::to_path_buf),
        ..tiny(Arch::Lmp, 20)
    };
    let warm_dir = tmp.path().join("warm");
    train_on_data(&still(Some(&gcbc)), &data, &warm_dir, go()).unwrap();
    let warm = csv_val_losses(&warm_dir)[0];
    let fresh_dir = tmp.path().join("fresh");
    train_on_data(&still(None), &data, &fresh_dir, go()).unwrap();
    let fresh = csv_val_losses(&fresh_dir)[0];
    // (The validation windows of the two architectures differ, so the losses are close, not
    // equal.)
    eprintln!("warm {warm}, gcbc {gcbc_val}, fresh {fresh}");
    assert!(
        (warm - gcbc_val).abs() < 0.25,
        "warm {warm}, gcbc {gcbc_val}"
    );
    assert!(fresh > gcbc_val + 1.0, "fresh {fresh}, gcbc {gcbc_val}");

    // A GCBC of other sizes is refused by name.
    let wide = TrainConfig {
        hidden: 32,
        ..still(Some(&gcbc))
    };
    let e = train_on_data(&wide, &data, &tmp.path().join("wide"), go()).unwrap_err();
    assert!(e.to_string().contains("init_decoder"), "{e}");

    // A GCBC trained on other data is refused, naming both data hashes and what is accepted.
    let other_dir = tmp.path().join("other");
    synthetic::write_reaching_play(&other_dir, 60, 100, 30, 4).unwrap();
    let other = PlayData::load(&other_dir).unwrap();
    let e = train_on_data(&still(Some(&gcbc)), &other, &tmp.path().join("o"), go()).unwrap_err();
    let msg = e.to_string();
    for part in [
        data.sidecar.data_hash.as_str(),
        other.sidecar.data_hash.as_str(),
        "`--data` folders or on the first of them",
    ] {
        assert!(msg.contains(part), "`{part}` not in: {msg}");
    }

    // A GCBC started from the GCBC (a second training phase) starts at its loss: the same
    // validation windows, the same weights.
    let second = TrainConfig {
        lr: 1e-9,
        init_decoder: Some(gcbc.clone()),
        ..tiny(Arch::Gcbc, 20)
    };
    let g2_dir = tmp.path().join("g2");
    train_on_data(&second, &data, &g2_dir, go()).unwrap();
    let g2 = csv_val_losses(&g2_dir)[0];
    assert!(
        (g2 - gcbc_val).abs() < 0.02,
        "second phase {g2}, gcbc {gcbc_val}"
    );

    // A wider GCBC started from it is widened from it: it too starts at its loss, where a
    // fresh network of that width starts far above it.
    let wider = |init: Option<&Path>| TrainConfig {
        hidden: 128,
        lr: 1e-9,
        init_decoder: init.map(Path::to_path_buf),
        ..tiny(Arch::Gcbc, 20)
    };
    let w_dir = tmp.path().join("wider");
    train_on_data(&wider(Some(&gcbc)), &data, &w_dir, go()).unwrap();
    let w = csv_val_losses(&w_dir)[0];
    let w_fresh_dir = tmp.path().join("wider-fresh");
    train_on_data(&wider(None), &data, &w_fresh_dir, go()).unwrap();
    let w_fresh = csv_val_losses(&w_fresh_dir)[0];
    assert!((w - gcbc_val).abs() < 0.02, "widened {w}, gcbc {gcbc_val}");
    assert!(w_fresh > gcbc_val + 1.0, "fresh {w_fresh}, gcbc {gcbc_val}");
}

/// `configure_sampling` rewrites policy.json alone; the loaded policy then draws with the
/// new noise scale: at 0 each action entry is a component mean (so the spread of the actions
/// shrinks), and bad scales are refused by name.
#[test]
fn sampling_is_configured_in_the_folder_and_a_zero_noise_scale_plays_component_means() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let report =
        train_on_data(&tiny(Arch::Gcbc, 200), &data, &tmp.path().join("run"), go()).unwrap();
    let dir = report.policy_dir;
    let weights = std::fs::read(dir.join(WEIGHTS_FILE)).unwrap();
    let before = belt_learn::checkpoint::read_config(&dir).unwrap();
    assert_eq!(before.sampling, Sampling::default());
    assert_eq!(before.sampling.noise_scale, 1.0);

    let (state, goal) = ([0.0, 0.0, 0.0, 1.0], [0.4, 0.0, 0.0, 1.0]);
    let spread = |p: &Policy| {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let acts: Vec<Vec<f32>> = (0..300)
            .map(|_| p.act(&state, &goal, &[], &mut rng).unwrap())
            .collect();
        let mean: f32 = acts.iter().map(|a| a[0]).sum::<f32>() / 300.0;
        let var = acts.iter().map(|a| (a[0] - mean).powi(2)).sum::<f32>() / 300.0;
        (acts, var)
    };
    let (_, var_1) = spread(&Policy::load(&dir).unwrap());
    let after = configure_sampling(&dir, Sampling { noise_scale: 0.0 }).unwrap();
    assert_eq!(after.sampling.noise_scale, 0.0);
    assert_eq!(std::fs::read(dir.join(WEIGHTS_FILE)).unwrap(), weights);
    assert_eq!(
        belt_learn::CheckpointConfig {
            sampling: Sampling::default(),
            ..after
        },
        before
    );
    let policy = Policy::load(&dir).unwrap();
    assert_eq!(policy.sampling().noise_scale, 0.0);
    let (acts, var_0) = spread(&policy);
    assert!(
        var_0 < 0.5 * var_1,
        "spread {var_0} at 0 against {var_1} at 1"
    );
    // Each entry is one of the (few) component means of this state: a handful of values.
    let mut distinct: Vec<f32> = acts.iter().map(|a| a[0]).collect();
    distinct.sort_by(f32::total_cmp);
    distinct.dedup();
    assert!(distinct.len() <= 3, "{distinct:?}");

    for bad in [-0.5f32, f32::NAN, f32::INFINITY] {
        let e = configure_sampling(&dir, Sampling { noise_scale: bad }).unwrap_err();
        assert!(e.to_string().contains("noise_scale"), "{e}");
        let mut p = Policy::load(&dir).unwrap();
        assert!(p.set_sampling(Sampling { noise_scale: bad }).is_err());
    }
    // A refused setting leaves the folder as it was.
    assert_eq!(Policy::load(&dir).unwrap().sampling().noise_scale, 0.0);
}

/// A configuration of zero steps (a config file's `steps = 0`) trains nothing: every trainer
/// refuses it, naming the field, instead of writing an untrained model.
#[test]
fn zero_steps_are_refused_by_every_trainer() {
    let tmp = tempfile::tempdir().unwrap();
    let data = toy_data(&tmp.path().join("data"));
    let e = train_on_data(&tiny(Arch::Gcbc, 0), &data, &tmp.path().join("p"), go()).unwrap_err();
    assert!(e.to_string().contains("steps must be at least 1"), "{e}");
    let cfg = belt_learn::TdcConfig {
        steps: 0,
        ..Default::default()
    };
    let dirs = [tmp.path().join("data")];
    let dirs: Vec<&Path> = dirs.iter().map(|d| d.as_path()).collect();
    let e = belt_learn::train_tdc(&cfg, &dirs, &tmp.path().join("t"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(
        e.to_string().contains("TDC steps must be at least 1"),
        "{e}"
    );
    let cfg = belt_learn::DynamicsConfig {
        steps: 0,
        ..Default::default()
    };
    let e = belt_learn::train_action_model(&cfg, &dirs, &tmp.path().join("a"), go()).unwrap_err();
    assert!(e.to_string().contains("steps must be at least 1"), "{e}");
    assert!(!tmp.path().join("p").join("policy").exists());
}
