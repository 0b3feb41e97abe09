//! Play data: round trip, validation errors, and a cross-check with pyarrow.

use belt_learn::data::{DATA_FILE, SIDECAR_FILE};
use belt_learn::synthetic;
use belt_learn::{LearnError, PlayData, PlayWriter, RolloutData};

#[test]
fn round_trip_preserves_values_and_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let meta = synthetic::meta(5);
    let mut w = PlayWriter::create(dir.path(), meta.clone()).unwrap();
    let mut expected_states = Vec::new();
    let mut expected_actions = Vec::new();
    let lens = [3usize, 1, 70_000, 5];
    for (e, &len) in lens.iter().enumerate() {
        w.begin_episode();
        for t in 0..len {
            let s = [e as f32, t as f32, -(t as f32) * 0.5, 1.0];
            let a = [0.01, -0.02, (t % 7) as f32 * 1e-3];
            w.push_step(&s, &a).unwrap();
            expected_states.extend_from_slice(&s);
            expected_actions.extend_from_slice(&a);
        }
    }
    let side = w.finish().unwrap();
    assert_eq!(side.rows, lens.iter().sum::<usize>() as u64);
    assert_eq!(side.episodes, 4);
    assert_eq!(side.data_hash.len(), 16);

    let data = PlayData::load(dir.path()).unwrap();
    assert_eq!(data.sidecar, side);
    assert_eq!(data.sidecar.meta, meta);
    assert_eq!(data.states, expected_states);
    assert_eq!(data.actions, expected_actions);
    let ep_lens: Vec<usize> = data.episodes.iter().map(|r| r.len()).collect();
    assert_eq!(ep_lens, lens);
    assert_eq!(data.episodes[2].start, 4);
}

#[test]
fn missing_sidecar_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    synthetic::write_reaching_play(dir.path(), 2, 10, 5, 1).unwrap();
    std::fs::remove_file(dir.path().join(SIDECAR_FILE)).unwrap();
    let err = PlayData::load(dir.path()).unwrap_err();
    assert!(matches!(&err, LearnError::MissingSidecar { dir: d, .. } if d == dir.path()));
    assert!(err.to_string().contains("play.json"), "{err}");
    // The message says what is wrong with the folder: play data given as D_π, a folder that
    // does not exist, a file.
    synthetic::write_reaching_play(dir.path(), 2, 10, 5, 1).unwrap();
    let err = RolloutData::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("has play data but no `rollouts.json`"),
        "{err}"
    );
    let gone = dir.path().join("gone");
    let err = PlayData::load(&gone).unwrap_err().to_string();
    assert!(err.contains("does not exist"), "{err}");
    let err = RolloutData::load(dir.path().join(SIDECAR_FILE))
        .unwrap_err()
        .to_string();
    assert!(err.contains("it is a file"), "{err}");
}

#[test]
fn an_unfinished_writer_leaves_no_data_file_under_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = PlayWriter::create(dir.path(), synthetic::meta(5)).unwrap();
    w.begin_episode();
    w.push_step(&[0.0; 4], &[0.0; 3]).unwrap();
    // Dropped without `finish`, as a killed recording would leave it.
    drop(w);
    assert!(!dir.path().join(DATA_FILE).exists());
    assert!(dir.path().join("play.parquet.partial").is_file());
    let err = PlayData::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("interrupted writer's `play.parquet.partial`") && err.contains("rerun"),
        "{err}"
    );
    // Writing the folder again replaces the unfinished file and ends with the data alone.
    synthetic::write_reaching_play(dir.path(), 2, 10, 5, 1).unwrap();
    PlayData::load(dir.path()).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, [SIDECAR_FILE, DATA_FILE]);
}

#[test]
fn changed_data_file_is_caught_by_the_hash() {
    let dir = tempfile::tempdir().unwrap();
    synthetic::write_reaching_play(dir.path(), 2, 10, 5, 1).unwrap();
    let path = dir.path().join(DATA_FILE);
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.truncate(bytes.len() - 10);
    std::fs::write(&path, bytes).unwrap();
    let err = PlayData::load(dir.path()).unwrap_err();
    assert!(matches!(err, LearnError::DataHash { .. }), "{err}");
}

#[test]
fn wrong_vector_lengths_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = PlayWriter::create(dir.path(), synthetic::meta(0)).unwrap();
    let err = w.push_step(&[0.0; 3], &[0.0; 3]).unwrap_err();
    assert!(matches!(err, LearnError::Shape { .. }), "{err}");
}

/// pyarrow, a Parquet reader that is not ours (installed by `make setup-test` into
/// third_party/python), sees the same columns and values.
#[test]
fn python_reader_sees_the_same_table() {
    let site = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../third_party/python");
    let python = || {
        let mut c = std::process::Command::new("python3");
        c.env("PYTHONPATH", &site);
        c
    };
    let import = python().args(["-c", "import pyarrow.parquet"]).output();
    assert!(
        import.as_ref().is_ok_and(|o| o.status.success()),
        "pyarrow does not import from {}: run `make setup-test` (scripts/setup-pyarrow.sh) first ({})",
        site.display(),
        match &import {
            Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
            Err(e) => format!("python3: {e}"),
        }
    );
    let dir = tempfile::tempdir().unwrap();
    synthetic::write_reaching_play(dir.path(), 3, 40, 10, 9).unwrap();
    let data = PlayData::load(dir.path()).unwrap();
    let script = r#"
import sys, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
print(t.num_columns, t.num_rows)
print(",".join(t.column_names))
c = t.column("obs.py").to_pylist()
print(repr(c[17]))
print(repr(t.column("act.2").to_pylist()[33]))
print(t.column("episode").to_pylist()[45], t.column("t").to_pylist()[45])
"#;
    let out = python()
        .arg("-c")
        .arg(script)
        .arg(dir.path().join(DATA_FILE))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "9 120");
    assert_eq!(
        lines[1],
        "episode,t,obs.px,obs.py,obs.pz,obs.const,act.0,act.1,act.2"
    );
    let py: f64 = lines[2].parse().unwrap();
    assert_eq!(py as f32, data.state(17)[1]);
    let a2: f64 = lines[3].parse().unwrap();
    assert_eq!(a2 as f32, data.action(33)[2]);
    assert_eq!(lines[4], "1 5");
}
