//! `belt train action-model` and `belt action-model check` through the binary: last-line JSON
//! reports, and a model of another kind, another layout or with damaged weights refused with
//! exit code 1.

mod common;
use common::{belt, fails, last_json};

/// Random-walk play in the playground's layout (no simulation: the check needs the layout only).
fn random_play(dir: &std::path::Path) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let meta = belt_eval::layout::play_meta(0);
    let (s, a) = (meta.layout.state_dim(), meta.action_dim());
    let mut w = belt_learn::PlayWriter::create(dir, meta).unwrap();
    for _ in 0..3 {
        w.begin_episode();
        let mut x = vec![0f32; s];
        for _ in 0..80 {
            let act: Vec<f32> = (0..a).map(|_| rng.random_range(-0.01..0.01)).collect();
            w.push_step(&x, &act).unwrap();
            for (j, v) in x.iter_mut().enumerate() {
                *v += act[j % a];
            }
        }
    }
    w.finish().unwrap();
}

#[test]
fn action_model_train_and_check_report_json_and_refuse_bad_models() {
    let tmp = std::env::temp_dir().join(format!("belt-dynamics-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let data = tmp.join("play");
    random_play(&data);
    let config = tmp.join("tiny.toml");
    std::fs::write(&config, "hidden = 16\nbatch = 16\neval_every = 5\n").unwrap();
    let out = tmp.join("run");
    let (data_s, out_s, config_s) = (
        data.to_str().unwrap(),
        out.to_str().unwrap(),
        config.to_str().unwrap(),
    );
    let o = belt(&[
        "train",
        "action-model",
        "--data",
        data_s,
        "--out",
        out_s,
        "--config",
        config_s,
        "--steps",
        "10",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = last_json(&o);
    assert_eq!(v["steps"], 10, "{v}");
    assert_eq!(v["kind"], "action-model", "{v}");
    assert!(v["final_val_rmse"].is_number(), "{v}");

    let model = out.join("action-model");
    let model_s = model.to_str().unwrap();
    let o = belt(&[
        "action-model",
        "check",
        "--model",
        model_s,
        "--data",
        data_s,
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = last_json(&o);
    assert!(v["rmse_1"].is_number() && v["rmse_32"].is_number(), "{v}");
    assert_eq!(v["folders"][0]["held_out"], true, "{v}");

    // An action model is not a task model.
    let err = fails(&["task-model", "check", "--model", model_s]);
    assert!(err.contains("task_model.json"), "{err}");

    let check = [
        "action-model",
        "check",
        "--model",
        model_s,
        "--data",
        data_s,
    ];
    // Truncated weights.
    let weights = model.join("action_model.safetensors");
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() / 3]).unwrap();
    let err = fails(&check);
    assert!(
        err.contains("corrupt") && err.contains("action_model.safetensors"),
        "{err}"
    );

    // Another layout.
    let cfg_path = model.join("action_model.json");
    let text = std::fs::read_to_string(&cfg_path).unwrap();
    let hash = belt_eval::layout::layout_info().hash;
    std::fs::write(&cfg_path, text.replace(&hash, "0123456789abcdef")).unwrap();
    let err = fails(&check);
    assert!(
        err.contains("layout hash") && err.contains("0123456789abcdef"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}
