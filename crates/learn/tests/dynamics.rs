//! Task and action models on toy data: they learn, resume exactly, stop on NaN, refuse foreign
//! or damaged checkpoints, and the plain-f32 path equals a candle forward over the same file.

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

mod common;

use belt_learn::data::fnv1a64;
use belt_learn::{
    ActionModel, DynamicsConfig, DynamicsKind, LayoutInfo, LearnError, PlayData, RolloutData,
    RolloutInfo, RolloutSidecar, RolloutWriter, TaskModel, synthetic, train_action_model,
    train_task_model,
};
use candle_core::{Device, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

const HORIZONS: [u32; 3] = [8, 16, 24];

fn cfg(steps: usize) -> DynamicsConfig {
    DynamicsConfig {
        hidden: 32,
        layers: 2,
        batch: 64,
        steps,
        lr: 3e-3,
        horizons: HORIZONS.to_vec(),
        horizon_scale: 24.0,
        val_fraction: 0.2,
        val_batches: 2,
        eval_every: 50,
        checkpoint_every: 50,
        ..DynamicsConfig::default()
    }
}

fn go() -> impl FnMut(&belt_learn::TrainProgress) -> ControlFlow<()> {
    |_| ControlFlow::Continue(())
}

/// Toy D_π: the point of `synthetic` moves toward the goal at a rate set by `z[0]`; `z[1]` is
/// noise the model must learn to ignore.
fn toy_rollouts(dir: &Path, n: usize, seed: u64) {
    toy_rollouts_with(dir, n, seed, 0.0);
}

/// [`toy_rollouts`] where with probability `p_stuck`, drawn per rollout and seen by no input,
/// the point does not move at all: the end state is bimodal.
fn toy_rollouts_with(dir: &Path, n: usize, seed: u64, p_stuck: f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let info = RolloutSidecar {
        format_version: 1,
        rollouts: 0,
        latent_dim: 2,
        source_data_hash: "toy".into(),
        policy_weights_hash: "toy-policy".into(),
        seed,
        start_mode: "toy".into(),
        any_goal_fraction: None,
        horizons: None,
        goal_ahead: None,
        reset_start_fraction: None,
        data_hash: String::new(),
    };
    let mut w = RolloutWriter::create(dir, synthetic::meta(seed), info).unwrap();
    for _ in 0..n {
        let horizon = HORIZONS[rng.random_range(0..HORIZONS.len())];
        let mut p: [f32; 3] = std::array::from_fn(|_| rng.random_range(-0.8..0.8));
        let goal: Vec<f32> = (0..3)
            .map(|_| rng.random_range(-0.8..0.8))
            .chain([1.0])
            .collect();
        let z = vec![rng.random_range(0.2..1.0f32), rng.random_range(-1.0..1.0)];
        let gain = if p_stuck > 0.0 && rng.random_bool(p_stuck) {
            0.0
        } else {
            0.2
        };
        let (mut states, mut actions) = (Vec::new(), Vec::new());
        states.extend(p.iter().copied().chain([1.0]));
        for _ in 0..horizon {
            let a: [f32; 3] = std::array::from_fn(|i| {
                (gain * z[0] * (goal[i] - p[i])).clamp(-synthetic::MAX_STEP, synthetic::MAX_STEP)
            });
            for i in 0..3 {
                p[i] += a[i];
            }
            actions.extend(a);
            states.extend(p.iter().copied().chain([1.0]));
        }
        let info = RolloutInfo {
            play_row: 0,
            goal_row: 0,
            horizon,
            goal,
            z,
        };
        w.push_rollout(info, &states, &actions).unwrap();
    }
    w.finish().unwrap();
}

fn csv_val_losses(out: &Path) -> Vec<f32> {
    let csv = std::fs::read_to_string(out.join("losses.csv")).unwrap();
    assert!(csv.starts_with("step,train_loss,val_loss,val_rmse,elapsed_s"));
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect()
}

fn weights(dir: &Path, kind: DynamicsKind) -> Vec<u8> {
    std::fs::read(dir.join(kind.files().0)).unwrap()
}

#[test]
fn task_model_learns_and_beats_copying_the_start() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("rollouts");
    toy_rollouts(&d, 300, 1);
    let out = tmp.path().join("o");
    let rep = train_task_model(&cfg(400), &d, &out, go()).unwrap();
    assert_eq!(rep.steps, 400);
    assert!(rep.model_dir.ends_with("task-model"));
    let val = csv_val_losses(&out);
    assert_eq!(val.len(), 8);
    assert!(
        val[7] < 0.3 * val[0],
        "validation loss did not fall: {val:?}"
    );
    let model = TaskModel::load(&rep.model_dir).unwrap();
    assert_eq!(
        model.config().policy_weights_hash.as_deref(),
        Some("toy-policy")
    );
    // Held-out rollouts: the predicted end is much closer than the start.
    let data = RolloutData::load(&d).unwrap();
    let held = belt_learn::dynamics::task_model_held_out(model.config(), &data).unwrap();
    assert!(held.len() >= 50, "{}", held.len());
    let (mut err, mut copy) = (0f64, 0f64);
    let mut out = [0f32; 4];
    for &e in &held {
        let ep = &data.play.episodes[e];
        let info = &data.infos[e];
        let (x0, end) = (data.play.state(ep.start), data.play.state(ep.end - 1));
        model
            .predict(x0, &info.goal, &info.z, info.horizon, &mut out)
            .unwrap();
        for j in 0..4 {
            err += f64::from(out[j] - end[j]).powi(2);
            copy += f64::from(x0[j] - end[j]).powi(2);
        }
    }
    assert!(err < 0.1 * copy, "model {err} vs copy {copy}");
    // The batched call gives the same rows.
    let rows: Vec<usize> = held.iter().take(3).copied().collect();
    let cat = |f: &dyn Fn(usize) -> Vec<f32>| rows.iter().flat_map(|&e| f(e)).collect::<Vec<_>>();
    let xs = cat(&|e| data.play.state(data.play.episodes[e].start).to_vec());
    let gs = cat(&|e| data.infos[e].goal.clone());
    let zs = cat(&|e| data.infos[e].z.clone());
    let steps: Vec<u32> = rows.iter().map(|&e| data.infos[e].horizon).collect();
    let mut batch = vec![0f32; 12];
    model
        .predict_batch(&xs, &gs, &zs, &steps, &mut batch)
        .unwrap();
    for (i, &e) in rows.iter().enumerate() {
        let info = &data.infos[e];
        model
            .predict(
                &xs[i * 4..i * 4 + 4],
                &info.goal,
                &info.z,
                info.horizon,
                &mut out,
            )
            .unwrap();
        assert_eq!(&batch[i * 4..i * 4 + 4], &out);
    }
}

#[test]
fn action_model_learns_one_step_and_rolls_out() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("play");
    synthetic::write_reaching_play(&d, 10, 200, 20, 3).unwrap();
    let out = tmp.path().join("o");
    let rep = train_action_model(&cfg(300), &[d.as_path()], &out, go()).unwrap();
    assert!(rep.model_dir.ends_with("action-model"));
    let val = csv_val_losses(&out);
    assert!(val[val.len() - 1] < 0.1 * val[0], "{val:?}");
    let model = ActionModel::load(&rep.model_dir).unwrap();
    let data = PlayData::load(&d).unwrap();
    let r = data.episodes[1].start + 5;
    let steps = 16;
    let actions: Vec<f32> = (r..r + steps)
        .flat_map(|t| data.action(t).to_vec())
        .collect();
    let mut traj = vec![0f32; steps * 4];
    model.rollout(data.state(r), &actions, &mut traj).unwrap();
    let end = data.state(r + steps);
    let err: f32 = (0..3)
        .map(|j| (traj[(steps - 1) * 4 + j] - end[j]).abs())
        .sum();
    let moved: f32 = (0..3).map(|j| (data.state(r)[j] - end[j]).abs()).sum();
    assert!(err < 0.5 * moved.max(0.05), "error {err}, moved {moved}");
    // Closed loop through the model: same as the recorded actions when the controller
    // replays them.
    let mut again = vec![0f32; steps * 4];
    model
        .rollout_with(
            data.state(r),
            steps,
            |t, _, a| {
                a.copy_from_slice(data.action(r + t));
                Ok(())
            },
            &mut again,
        )
        .unwrap();
    assert_eq!(traj, again);
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("rollouts");
    toy_rollouts(&d, 40, 2);
    let c = DynamicsConfig {
        checkpoint_every: 3,
        // Evaluations at 2, 4, 6: the run stopped at 3 resumes between two of them.
        eval_every: 2,
        ..cfg(7)
    };
    let full = train_task_model(&c, &d, &tmp.path().join("a"), go()).unwrap();
    let part = train_task_model(&c, &d, &tmp.path().join("b"), |p| {
        if p.step == 3 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert!(part.interrupted);
    let rest = train_task_model(&c, &d, &tmp.path().join("b"), go()).unwrap();
    assert_eq!(rest.resumed_from, Some(3));
    let k = DynamicsKind::TaskModel;
    assert_eq!(weights(&full.model_dir, k), weights(&rest.model_dir, k));
    let strip = |p: PathBuf| {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').map(|x| x.0.to_string()).unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(
        strip(tmp.path().join("a/losses.csv")),
        strip(tmp.path().join("b/losses.csv"))
    );
    // Killed (not stopped) during the last save: the rerun resumes from step 6 and ends with
    // the same weights and losses.
    let torn = common::kill_during_last_save(&tmp.path().join("b"), k.files().0, &rest.model_dir);
    let killed = train_task_model(&c, &d, &tmp.path().join("b"), go()).unwrap();
    assert_eq!(killed.resumed_from, Some(6));
    assert!(!torn.exists(), "the torn folder is replaced");
    assert_eq!(weights(&full.model_dir, k), weights(&killed.model_dir, k));
    assert_eq!(
        common::losses_without_wall(&tmp.path().join("a")),
        common::losses_without_wall(&tmp.path().join("b"))
    );
    // Rerunning a finished run changes nothing and reports the same metrics.
    let again = train_task_model(&c, &d, &tmp.path().join("b"), go()).unwrap();
    assert_eq!(again.resumed_from, Some(7));
    assert_eq!(again.final_val_rmse, rest.final_val_rmse);
    assert_eq!(weights(&again.model_dir, k), weights(&rest.model_dir, k));
    // Another configuration in the same folder is refused, naming the field.
    let other = DynamicsConfig {
        lr: 1e-4,
        ..c.clone()
    };
    let e = train_task_model(&other, &d, &tmp.path().join("b"), go()).unwrap_err();
    assert!(
        matches!(&e, LearnError::ResumeMismatch { field, .. } if field.contains("task model")),
        "{e}"
    );
    // With the checkpoints gone, starting afresh would replace the finished model: refused,
    // and the model left as it was.
    let before = weights(&rest.model_dir, k);
    std::fs::remove_dir_all(tmp.path().join("b/checkpoints")).unwrap();
    let e = train_task_model(&c, &d, &tmp.path().join("b"), go()).unwrap_err();
    assert!(
        e.to_string().contains("already holds a trained task model"),
        "{e}"
    );
    assert_eq!(weights(&rest.model_dir, k), before);
}

#[test]
fn nan_loss_stops_and_keeps_the_last_good_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("play");
    synthetic::write_reaching_play(&d, 3, 60, 20, 3).unwrap();
    let c = DynamicsConfig {
        debug_nan_at_step: Some(8),
        checkpoint_every: 5,
        ..cfg(20)
    };
    let e = train_action_model(&c, &[d.as_path()], &tmp.path().join("o"), go()).unwrap_err();
    let LearnError::NonFiniteLoss {
        step, last_good, ..
    } = &e
    else {
        panic!("expected NonFiniteLoss, got {e}");
    };
    assert_eq!(*step, 8);
    let good = last_good.clone().expect("the step-5 checkpoint");
    assert!(good.ends_with("checkpoints/step-000000005"), "{good:?}");
    ActionModel::load(&good).unwrap();
}

#[test]
fn foreign_or_damaged_checkpoints_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("play");
    synthetic::write_reaching_play(&d, 3, 60, 20, 3).unwrap();
    let rep = train_action_model(&cfg(2), &[d.as_path()], &tmp.path().join("o"), go()).unwrap();
    let dir = rep.model_dir;

    let other = LayoutInfo {
        hash: "ffffffffffffffff".into(),
        ..synthetic::layout()
    };
    let e = ActionModel::load_for_layout(&dir, &other).unwrap_err();
    assert!(
        matches!(&e, LearnError::LayoutMismatch { expected, actual, .. }
            if expected == "ffffffffffffffff" && actual == &synthetic::layout().hash),
        "{e}"
    );
    let model = ActionModel::load_for_layout(&dir, &synthetic::layout()).unwrap();
    // Wrong input sizes name the input.
    let mut out = [0f32; 4];
    let e = model.predict(&[0.0; 3], &[0.0; 3], &mut out).unwrap_err();
    assert!(e.to_string().contains("state"), "{e}");
    let e = model.predict(&[0.0; 4], &[0.0; 2], &mut out).unwrap_err();
    assert!(e.to_string().contains("action"), "{e}");
    // An action-model folder is not a task model.
    let e = TaskModel::load(&dir).unwrap_err();
    assert!(e.to_string().contains("task_model.json"), "{e}");

    // Truncated weights.
    let (wfile, cfile) = DynamicsKind::ActionModel.files();
    let w = dir.join(wfile);
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    let e = ActionModel::load(&dir).unwrap_err();
    assert!(
        matches!(&e, LearnError::CorruptCheckpoint { path, .. } if path == &w),
        "{e}"
    );
    // Garbage weights whose hash is recorded still fail to parse cleanly.
    let garbage = vec![0xffu8; 64];
    std::fs::write(&w, &garbage).unwrap();
    let cpath = dir.join(cfile);
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cpath).unwrap()).unwrap();
    cfg["weights_hash"] = format!("{:016x}", fnv1a64(&garbage)).into();
    std::fs::write(&cpath, cfg.to_string()).unwrap();
    let e = ActionModel::load(&dir).unwrap_err();
    assert!(matches!(e, LearnError::CorruptCheckpoint { .. }), "{e}");
}

/// An independent candle forward over the safetensors: normalise, MLP, de-normalise, add.
fn candle_forward(dir: &Path, kind: DynamicsKind, x: &[f32], cond: &[f32]) -> Vec<f32> {
    let map: HashMap<String, Tensor> =
        candle_core::safetensors::load(dir.join(kind.files().0), &Device::Cpu).unwrap();
    let v = |n: &str| map[n].to_vec1::<f32>().unwrap();
    let norm = |x: &[f32], m: &str, s: &str| -> Vec<f32> {
        x.iter()
            .zip(v(m).iter().zip(v(s)))
            .map(|(x, (m, s))| (x - m) / s)
            .collect()
    };
    let mut input = norm(x, "norm.state_mean", "norm.state_std");
    input.extend_from_slice(cond);
    let n = input.len();
    let mut h = Tensor::from_vec(input, (1, n), &Device::Cpu).unwrap();
    let prefix = match kind {
        DynamicsKind::TaskModel => "task",
        DynamicsKind::ActionModel => "action",
    };
    let layers = (0..).take_while(|i| map.contains_key(&format!("{prefix}.l{i}.w")));
    let layers: Vec<usize> = layers.collect();
    for &i in &layers {
        let w = &map[&format!("{prefix}.l{i}.w")];
        let b = &map[&format!("{prefix}.l{i}.b")];
        h = h.matmul(&w.t().unwrap()).unwrap().broadcast_add(b).unwrap();
        if i + 1 < layers.len() {
            h = h.relu().unwrap();
        }
    }
    let y = h.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    // A mixture's output is K changes then K logits: take the most probable component's.
    let k = y.len() / (x.len() + 1);
    // (A single change has k = 0 here, and the first and only change is taken.)
    let best = (0..k)
        .max_by(|&a, &b| y[k * x.len() + a].total_cmp(&y[k * x.len() + b]))
        .unwrap_or(0);
    let y = &y[best * x.len()..];
    let (m, s) = (v("norm.delta_mean"), v("norm.delta_std"));
    (0..x.len()).map(|j| x[j] + m[j] + s[j] * y[j]).collect()
}

/// The task model's condition as its network sees it: the goal and latent normalised with the
/// model folder's own statistics, then the duration over the toy's horizon scale (24).
fn task_cond(dir: &Path, info: &RolloutInfo, steps: u32) -> Vec<f32> {
    let map: HashMap<String, Tensor> =
        candle_core::safetensors::load(dir.join(DynamicsKind::TaskModel.files().0), &Device::Cpu)
            .unwrap();
    let v = |n: &str| map[n].to_vec1::<f32>().unwrap();
    let (sm, ss) = (v("norm.state_mean"), v("norm.state_std"));
    let (zm, zs) = (v("norm.z_mean"), v("norm.z_std"));
    let mut cond: Vec<f32> = (0..4).map(|j| (info.goal[j] - sm[j]) / ss[j]).collect();
    cond.extend((0..2).map(|j| (info.z[j] - zm[j]) / zs[j]));
    cond.push(steps as f32 / 24.0);
    cond
}

fn assert_close(a: &[f32], b: &[f32]) {
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-4, "{a:?} vs {b:?}");
    }
}

#[test]
fn plain_inference_equals_a_candle_forward() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("rollouts");
    toy_rollouts(&d, 40, 4);
    let rep = train_task_model(&cfg(30), &d, &tmp.path().join("t"), go()).unwrap();
    let model = TaskModel::load(&rep.model_dir).unwrap();
    let data = RolloutData::load(&d).unwrap();
    let mut out = [0f32; 4];
    for e in [0usize, 7, 33] {
        let (x, info) = (data.play.state(data.play.episodes[e].start), &data.infos[e]);
        for steps in [8u32, 24] {
            model
                .predict(x, &info.goal, &info.z, steps, &mut out)
                .unwrap();
            let cond = task_cond(&rep.model_dir, info, steps);
            let expected = candle_forward(&rep.model_dir, DynamicsKind::TaskModel, x, &cond);
            assert_close(&out, &expected);
        }
    }

    let p = tmp.path().join("play");
    synthetic::write_reaching_play(&p, 4, 60, 10, 2).unwrap();
    let rep = train_action_model(&cfg(30), &[p.as_path()], &tmp.path().join("a"), go()).unwrap();
    let model = ActionModel::load(&rep.model_dir).unwrap();
    let play = PlayData::load(&p).unwrap();
    for r in [0usize, 17, 101, 200] {
        let (x, a) = (play.state(r), play.action(r));
        model.predict(x, a, &mut out).unwrap();
        let m = synthetic::MAX_STEP;
        let cond: Vec<f32> = a.iter().map(|v| 2.0 * (v + m) / (2.0 * m) - 1.0).collect();
        let expected = candle_forward(&rep.model_dir, DynamicsKind::ActionModel, x, &cond);
        assert_close(&out, &expected);
    }
}

/// Held-out rollouts of the bimodal toy D_π: the mean distance of the prediction to the nearer
/// of the two outcomes (the start, or the end the point reaches when it moves), over the
/// distance between them.
fn blend_ratio(model: &TaskModel, data: &RolloutData) -> f64 {
    let held = belt_learn::dynamics::task_model_held_out(model.config(), data).unwrap();
    let mut out = [0f32; 4];
    let (mut ratio, mut n) = (0f64, 0usize);
    let dist = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| f64::from(x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    for &e in &held {
        let (ep, info) = (&data.play.episodes[e], &data.infos[e]);
        let x0 = data.play.state(ep.start);
        let end = data.play.state(ep.end - 1);
        // Only rollouts that moved show both outcomes (staying at x0, or reaching `end`), and
        // only those that moved far tell a blend from either.
        let gap = dist(x0, end);
        if gap < 0.2 {
            continue;
        }
        model
            .predict(x0, &info.goal, &info.z, info.horizon, &mut out)
            .unwrap();
        ratio += dist(&out, x0).min(dist(&out, end)) / gap;
        n += 1;
    }
    assert!(n >= 20, "{n} held-out rollouts that moved");
    ratio / n as f64
}

#[test]
fn a_mixture_task_model_predicts_one_outcome_where_the_l2_model_blends_two() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("rollouts");
    toy_rollouts_with(&d, 400, 6, 0.5);
    let data = RolloutData::load(&d).unwrap();
    let l2 = train_task_model(&cfg(600), &d, &tmp.path().join("l2"), go()).unwrap();
    let mix_cfg = DynamicsConfig {
        components: 2,
        ..cfg(600)
    };
    let mix = train_task_model(&mix_cfg, &d, &tmp.path().join("mix"), go()).unwrap();
    let l2 = TaskModel::load(&l2.model_dir).unwrap();
    let mix_model = TaskModel::load(&mix.model_dir).unwrap();
    assert_eq!(mix_model.config().dims.components, 2);
    let (b_l2, b_mix) = (blend_ratio(&l2, &data), blend_ratio(&mix_model, &data));
    // The L2 model predicts about half-way; the mixture one outcome or the other.
    assert!(b_l2 > 0.3, "L2 blend ratio {b_l2}");
    assert!(b_mix < 0.5 * b_l2, "mixture {b_mix} against L2 {b_l2}");
    // The plain-f32 prediction is the candle forward's most probable component.
    let mut out = [0f32; 4];
    for e in [0usize, 5, 19] {
        let (x, info) = (data.play.state(data.play.episodes[e].start), &data.infos[e]);
        mix_model
            .predict(x, &info.goal, &info.z, info.horizon, &mut out)
            .unwrap();
        let cond = task_cond(&mix.model_dir, info, info.horizon);
        let expected = candle_forward(&mix.model_dir, DynamicsKind::TaskModel, x, &cond);
        assert_close(&out, &expected);
    }
    // Zero components is refused by name.
    let bad = DynamicsConfig {
        components: 0,
        ..cfg(10)
    };
    let e = train_task_model(&bad, &d, &tmp.path().join("bad"), go()).unwrap_err();
    assert!(e.to_string().contains("components"), "{e}");
}
