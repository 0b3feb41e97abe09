//! Play data on disk: one Parquet file (one row per control step) plus a JSON sidecar.
//!
//! Parquet columns: `episode` (u32), `t` (u32), `obs.<name>` (f32) for every state entry
//! named by the layout, `act.<i>` (f32) for every action entry. The sidecar `play.json` holds
//! the layout, environment version, seed, action bounds, row count and an FNV-1a hash of the
//! Parquet file's bytes, so a changed or truncated data file is caught before training.

use std::fs::File;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float32Array, RecordBatch, UInt32Array};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result, io_err};

/// File name of the sidecar inside a play-data folder.
pub const SIDECAR_FILE: &str = "play.json";
/// File name of the Parquet data inside a play-data folder.
pub const DATA_FILE: &str = "play.parquet";
/// Version of the on-disk format written by [`PlayWriter`].
pub const FORMAT_VERSION: u32 = 1;
const ROWS_PER_GROUP: usize = 65_536;

/// The state layout as `learn` sees it: a version, a hash identifying the layout and one name
/// per state entry. The CLI fills it from the environment's own layout descriptor.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayoutInfo {
    /// Layout format version.
    pub version: u32,
    /// Hash identifying the layout (e.g. 16 hex digits).
    pub hash: String,
    /// One name per state entry, in order.
    pub names: Vec<String>,
}

impl LayoutInfo {
    /// Number of state entries.
    pub fn state_dim(&self) -> usize {
        self.names.len()
    }
}

/// What a recorder knows about the data before writing it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlayMeta {
    /// State layout.
    pub layout: LayoutInfo,
    /// Lower bound of every action entry.
    pub action_low: Vec<f32>,
    /// Upper bound of every action entry.
    pub action_high: Vec<f32>,
    /// Version string of the environment that produced the data.
    pub env_version: String,
    /// Seed of the recording.
    pub seed: u64,
    /// Control rate in Hz (for the duration in minutes).
    pub control_hz: f64,
    /// Settings of the generator that produced the data (e.g. the play generator's activity
    /// probabilities), where it recorded them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<serde_json::Value>,
}

impl PlayMeta {
    /// Number of action entries.
    pub fn action_dim(&self) -> usize {
        self.action_low.len()
    }
}

/// Contents of `play.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaySidecar {
    /// On-disk format version.
    pub format_version: u32,
    /// What the recorder declared.
    pub meta: PlayMeta,
    /// Number of episodes.
    pub episodes: u64,
    /// Number of rows (control steps).
    pub rows: u64,
    /// Duration of the recording in minutes at `meta.control_hz`.
    pub duration_minutes: f64,
    /// Name of the Parquet file in the same folder.
    pub data_file: String,
    /// FNV-1a 64-bit hash of the Parquet file's bytes, 16 hex digits.
    pub data_hash: String,
}

/// Where a writer puts a data file while it is being written: `<name>.partial` beside it. The
/// file gets its own name only once it is complete, so an interrupted recording never leaves a
/// `play.parquet` (or `rollouts.parquet`) that is not whole.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// Closes a finished data file under its final name: renames `<path>.partial` to `path` and
/// returns the FNV-1a hash of its bytes, 16 hex digits.
fn install_data_file(path: &Path) -> Result<String> {
    let tmp = partial_path(path);
    let bytes = std::fs::read(&tmp).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))?;
    Ok(fnv1a64_hex(&bytes))
}

/// Writes `bytes` to `path` through `<name>.partial` beside it and a rename, so a killed
/// writer leaves `path` as it was (whole or absent), never half written. Every crate's
/// small files (sidecars, configurations, results parts, goal banks, traces) go through it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = partial_path(path);
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        // Nothing is left behind: the file is either written whole or not at all.
        let _ = std::fs::remove_file(&tmp);
        io_err(path)(e)
    })
}

/// [`write_atomic`] of `value` as pretty-printed JSON.
pub fn write_json_atomic(path: &Path, value: &impl Serialize) -> Result<()> {
    let json = serde_json::to_string_pretty(value).map_err(|source| LearnError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    write_atomic(path, json.as_bytes())
}

/// FNV-1a, 64 bit: tiny, dependency-free and plenty to detect a changed file.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// [`fnv1a64`] as the 16 hex digits that sidecars and model configurations record
/// (`data_hash`, `weights_hash`).
pub fn fnv1a64_hex(bytes: &[u8]) -> String {
    format!("{:016x}", fnv1a64(bytes))
}

fn column_names(meta: &PlayMeta) -> Vec<String> {
    let mut names = vec!["episode".to_string(), "t".to_string()];
    names.extend(meta.layout.names.iter().map(|n| format!("obs.{n}")));
    names.extend((0..meta.action_dim()).map(|i| format!("act.{i}")));
    names
}

fn schema_for(meta: &PlayMeta) -> Schema {
    let fields: Vec<Field> = column_names(meta)
        .into_iter()
        .enumerate()
        .map(|(i, name)| {
            let ty = if i < 2 {
                DataType::UInt32
            } else {
                DataType::Float32
            };
            Field::new(name, ty, false)
        })
        .collect();
    Schema::new(fields)
}

fn validate_meta(meta: &PlayMeta) -> Result<()> {
    if meta.layout.names.is_empty() {
        return Err(LearnError::Config("layout has no state entries".into()));
    }
    if meta.action_low.is_empty() || meta.action_low.len() != meta.action_high.len() {
        return Err(LearnError::Shape {
            what: "action bounds (low, high)".into(),
            expected: format!(
                "two equal, non-empty lengths (low has {})",
                meta.action_low.len()
            ),
            actual: format!("high has {}", meta.action_high.len()),
        });
    }
    for (i, (lo, hi)) in meta.action_low.iter().zip(&meta.action_high).enumerate() {
        if lo >= hi || !lo.is_finite() || !hi.is_finite() {
            return Err(LearnError::Config(format!(
                "action entry {i} has bounds [{lo}, {hi}]; need finite low < high"
            )));
        }
    }
    Ok(())
}

/// Writes a play-data folder: call [`PlayWriter::begin_episode`], then
/// [`PlayWriter::push_step`] for every control step, and [`PlayWriter::finish`] at the end.
pub struct PlayWriter {
    dir: PathBuf,
    meta: PlayMeta,
    writer: Option<ArrowWriter<File>>,
    schema: Arc<Schema>,
    episode_col: Vec<u32>,
    t_col: Vec<u32>,
    obs_cols: Vec<Vec<f32>>,
    act_cols: Vec<Vec<f32>>,
    episodes: u64,
    rows: u64,
    current_t: Option<u32>,
}

impl PlayWriter {
    /// Creates `dir` (if needed) and opens the Parquet file in it, as `play.parquet.partial`
    /// until [`PlayWriter::finish`] gives it its name. An existing sidecar is removed first, so
    /// a folder is never left with a sidecar that describes other data.
    pub fn create(dir: impl AsRef<Path>, meta: PlayMeta) -> Result<Self> {
        validate_meta(&meta)?;
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let sidecar = dir.join(SIDECAR_FILE);
        if sidecar.exists() {
            std::fs::remove_file(&sidecar).map_err(io_err(&sidecar))?;
        }
        let path = partial_path(&dir.join(DATA_FILE));
        let file = File::create(&path).map_err(io_err(&path))?;
        let schema = Arc::new(schema_for(&meta));
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let writer = ArrowWriter::try_new(file, schema.clone(), Some(props))
            .map_err(|source| LearnError::Parquet { path, source })?;
        let s = meta.layout.state_dim();
        let a = meta.action_dim();
        Ok(Self {
            dir,
            meta,
            writer: Some(writer),
            schema,
            episode_col: Vec::new(),
            t_col: Vec::new(),
            obs_cols: vec![Vec::new(); s],
            act_cols: vec![Vec::new(); a],
            episodes: 0,
            rows: 0,
            current_t: None,
        })
    }

    /// Starts a new episode; returns its id (0, 1, 2, …).
    pub fn begin_episode(&mut self) -> u32 {
        self.episodes += 1;
        self.current_t = Some(0);
        (self.episodes - 1) as u32
    }

    /// Appends one control step (state before the action, and the action) to the current
    /// episode. Starts episode 0 if none was begun.
    pub fn push_step(&mut self, state: &[f32], action: &[f32]) -> Result<()> {
        self.check_dims(state.len(), action.len())?;
        let t = self.next_t();
        self.episode_col.push((self.episodes - 1) as u32);
        self.t_col.push(t);
        for (col, &v) in self.obs_cols.iter_mut().zip(state) {
            col.push(v);
        }
        for (col, &v) in self.act_cols.iter_mut().zip(action) {
            col.push(v);
        }
        self.after_push()
    }

    /// [`PlayWriter::push_step`] for an `f64` state and action (stored as `f32`).
    pub fn push_step_f64(&mut self, state: &[f64], action: &[f64]) -> Result<()> {
        self.check_dims(state.len(), action.len())?;
        let t = self.next_t();
        self.episode_col.push((self.episodes - 1) as u32);
        self.t_col.push(t);
        for (col, &v) in self.obs_cols.iter_mut().zip(state) {
            col.push(v as f32);
        }
        for (col, &v) in self.act_cols.iter_mut().zip(action) {
            col.push(v as f32);
        }
        self.after_push()
    }

    fn check_dims(&self, s: usize, a: usize) -> Result<()> {
        if s != self.obs_cols.len() {
            return Err(LearnError::Shape {
                what: "state length".into(),
                expected: self.obs_cols.len().to_string(),
                actual: s.to_string(),
            });
        }
        if a != self.act_cols.len() {
            return Err(LearnError::Shape {
                what: "action length".into(),
                expected: self.act_cols.len().to_string(),
                actual: a.to_string(),
            });
        }
        Ok(())
    }

    fn next_t(&mut self) -> u32 {
        if self.current_t.is_none() {
            self.begin_episode();
        }
        let t = self.current_t.unwrap_or(0);
        self.current_t = Some(t + 1);
        t
    }

    fn after_push(&mut self) -> Result<()> {
        self.rows += 1;
        if self.episode_col.len() >= ROWS_PER_GROUP {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        if self.episode_col.is_empty() {
            return Ok(());
        }
        let path = partial_path(&self.dir.join(DATA_FILE));
        let mut cols: Vec<ArrayRef> = Vec::with_capacity(self.schema.fields().len());
        cols.push(Arc::new(UInt32Array::from(std::mem::take(
            &mut self.episode_col,
        ))));
        cols.push(Arc::new(UInt32Array::from(std::mem::take(&mut self.t_col))));
        for c in self.obs_cols.iter_mut().chain(self.act_cols.iter_mut()) {
            cols.push(Arc::new(Float32Array::from(std::mem::take(c))));
        }
        let batch = RecordBatch::try_new(self.schema.clone(), cols).map_err(|source| {
            LearnError::Arrow {
                path: path.clone(),
                source,
            }
        })?;
        if let Some(w) = self.writer.as_mut() {
            w.write(&batch)
                .map_err(|source| LearnError::Parquet { path, source })?;
        }
        Ok(())
    }

    /// Flushes the last rows, closes the Parquet file, gives it its name (`play.parquet`),
    /// hashes it and writes the sidecar.
    pub fn finish(mut self) -> Result<PlaySidecar> {
        self.flush()?;
        let path = self.dir.join(DATA_FILE);
        if let Some(w) = self.writer.take() {
            w.close().map_err(|source| LearnError::Parquet {
                path: partial_path(&path),
                source,
            })?;
        }
        let data_hash = install_data_file(&path)?;
        let sidecar = PlaySidecar {
            format_version: FORMAT_VERSION,
            episodes: self.episodes,
            rows: self.rows,
            duration_minutes: self.rows as f64 / self.meta.control_hz.max(f64::MIN_POSITIVE) / 60.0,
            data_file: DATA_FILE.to_string(),
            data_hash,
            meta: self.meta.clone(),
        };
        write_json_atomic(&self.dir.join(SIDECAR_FILE), &sidecar)?;
        Ok(sidecar)
    }
}

/// Play data loaded into memory: row-major `f32` arrays and episode boundaries.
#[derive(Clone, Debug)]
pub struct PlayData {
    /// The sidecar, validated against the data.
    pub sidecar: PlaySidecar,
    /// `rows × state_dim` states, row-major.
    pub states: Vec<f32>,
    /// `rows × action_dim` actions, row-major.
    pub actions: Vec<f32>,
    /// Row range of every episode, in order.
    pub episodes: Vec<Range<usize>>,
}

/// The error for a data folder without its sidecar `file`, saying why: the folder is missing,
/// a file, of another kind, or an unfinished run's.
fn missing_sidecar(dir: &Path, file: &str, kind: &'static str, writers: &str) -> LearnError {
    let problem = if let Some(problem) = crate::error::not_a_folder(dir) {
        format!("{problem}; give a folder written by {writers}")
    } else if dir.join("partial").is_dir() {
        format!(
            "it has no `{file}` but an unfinished run's partial/; rerun the command that \
             started it to finish it"
        )
    } else if let Some(data) = [DATA_FILE, ROLLOUT_DATA_FILE]
        .into_iter()
        .find(|data| partial_path(&dir.join(data)).is_file())
    {
        format!(
            "it has no `{file}` but an interrupted writer's `{data}.partial`; rerun the \
             command that wrote it"
        )
    } else if file != SIDECAR_FILE && dir.join(SIDECAR_FILE).is_file() {
        format!("it has play data but no `{file}`; give a folder written by {writers}")
    } else {
        format!("it has no `{file}`; give a folder written by {writers}")
    };
    LearnError::MissingSidecar {
        dir: dir.to_path_buf(),
        kind,
        problem,
    }
}

impl PlayData {
    /// Reads and validates a folder written by [`PlayWriter`]: the sidecar must exist and
    /// parse, the data hash, row count and columns must match it, and rows must be grouped by
    /// episode with `t` counting from 0.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let side_path = dir.join(SIDECAR_FILE);
        if !side_path.is_file() {
            return Err(missing_sidecar(
                dir,
                SIDECAR_FILE,
                "play-data",
                "`belt play`, `belt corrections` or `belt rollouts`, which write it when they finish",
            ));
        }
        let text = std::fs::read_to_string(&side_path).map_err(io_err(&side_path))?;
        let sidecar: PlaySidecar =
            serde_json::from_str(&text).map_err(|source| LearnError::Json {
                path: side_path.clone(),
                source,
            })?;
        validate_meta(&sidecar.meta)?;
        let path = dir.join(&sidecar.data_file);
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        let hash = fnv1a64_hex(&bytes);
        if hash != sidecar.data_hash {
            return Err(LearnError::DataHash {
                path,
                expected: sidecar.data_hash.clone(),
                actual: hash,
            });
        }
        drop(bytes);
        let file = File::open(&path).map_err(io_err(&path))?;
        let pq = |source| LearnError::Parquet {
            path: path.clone(),
            source,
        };
        let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq)?;
        let file_rows = builder.metadata().file_metadata().num_rows().max(0) as u64;
        if file_rows != sidecar.rows {
            return Err(LearnError::RowCount {
                path,
                expected: sidecar.rows,
                actual: file_rows,
            });
        }
        let expected_cols = column_names(&sidecar.meta);
        let actual_cols: Vec<String> = builder
            .schema()
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect();
        if expected_cols != actual_cols {
            return Err(LearnError::Columns {
                path,
                expected: expected_cols,
                actual: actual_cols,
            });
        }
        let reader = builder
            .with_batch_size(ROWS_PER_GROUP)
            .build()
            .map_err(pq)?;

        let s = sidecar.meta.layout.state_dim();
        let a = sidecar.meta.action_dim();
        let n = sidecar.rows as usize;
        let mut states = vec![0f32; n * s];
        let mut actions = vec![0f32; n * a];
        let mut episodes: Vec<Range<usize>> = Vec::new();
        let mut row = 0usize;
        let mut prev: Option<(u32, u32)> = None;
        for batch in reader {
            let batch = batch.map_err(|source| LearnError::Arrow {
                path: path.clone(),
                source,
            })?;
            let m = batch.num_rows();
            if row + m > n {
                return Err(LearnError::RowCount {
                    path,
                    expected: sidecar.rows,
                    actual: (row + m) as u64,
                });
            }
            let ep = u32_column(&batch, 0, &expected_cols, &path)?;
            let ts = u32_column(&batch, 1, &expected_cols, &path)?;
            for i in 0..m {
                let (e, t) = (ep.value(i), ts.value(i));
                let r = row + i;
                let expected_t = match prev {
                    Some((pe, pt)) if pe == e => pt + 1,
                    _ => 0,
                };
                if t != expected_t {
                    return Err(LearnError::StepOrder {
                        path,
                        row: r,
                        episode: e,
                        expected: expected_t,
                        actual: t,
                    });
                }
                if t == 0 {
                    episodes.push(r..r + 1);
                } else if let Some(last) = episodes.last_mut() {
                    last.end = r + 1;
                }
                prev = Some((e, t));
            }
            for j in 0..s {
                let col = f32_column(&batch, 2 + j, &expected_cols, &path)?;
                for (i, v) in col.values().iter().enumerate() {
                    states[(row + i) * s + j] = *v;
                }
            }
            for j in 0..a {
                let col = f32_column(&batch, 2 + s + j, &expected_cols, &path)?;
                for (i, v) in col.values().iter().enumerate() {
                    actions[(row + i) * a + j] = *v;
                }
            }
            row += m;
        }
        if row != n {
            return Err(LearnError::RowCount {
                path,
                expected: sidecar.rows,
                actual: row as u64,
            });
        }
        Ok(Self {
            sidecar,
            states,
            actions,
            episodes,
        })
    }

    /// Loads data folders that are used together, each on its own: at least one, sharing
    /// one state layout, none holding the same data as another (by hash: it would weigh
    /// double in training, and a check would count its pairs twice), and, where
    /// `same_actions`, sharing the action bounds too. `what` names the use in the error
    /// when none is given.
    pub fn load_each(dirs: &[&Path], what: &str, same_actions: bool) -> Result<Vec<Self>> {
        let Some(first) = dirs.first() else {
            return Err(LearnError::Config(format!(
                "{what} needs at least one data folder; none was given"
            )));
        };
        let data: Vec<Self> = dirs.iter().map(Self::load).collect::<Result<_>>()?;
        let m0 = &data[0].sidecar.meta;
        for (i, (d, dir)) in data.iter().zip(dirs).enumerate().skip(1) {
            let m = &d.sidecar.meta;
            if m.layout.hash != m0.layout.hash {
                return Err(LearnError::LayoutMismatch {
                    path: dir.to_path_buf(),
                    expected: m0.layout.hash.clone(),
                    actual: m.layout.hash.clone(),
                });
            }
            if same_actions && (m.action_low != m0.action_low || m.action_high != m0.action_high) {
                return Err(LearnError::Config(format!(
                    "{}: action bounds {:?}..{:?} differ from {}'s {:?}..{:?}; folders used \
                     together must share them",
                    dir.display(),
                    m.action_low,
                    m.action_high,
                    first.display(),
                    m0.action_low,
                    m0.action_high
                )));
            }
            let hash = &d.sidecar.data_hash;
            if let Some(j) = data[..i].iter().position(|e| e.sidecar.data_hash == *hash) {
                return Err(LearnError::Config(format!(
                    "the data folders {} and {} hold the same data (hash {hash}); give each once",
                    dirs[j].display(),
                    dir.display(),
                )));
            }
        }
        Ok(data)
    }

    /// Loads several play folders (e.g. play and corrective play) as one data set: their
    /// episodes in folder order. The folders are checked as [`PlayData::load_each`] checks
    /// them, action bounds included; the result's sidecar is the first folder's with the
    /// rows, episodes and durations summed and the data hashes joined by `+` (so a
    /// checkpoint names every file).
    pub fn load_many(dirs: &[&Path]) -> Result<Self> {
        let mut each = Self::load_each(dirs, "training on play data", true)?.into_iter();
        let mut all = each.next().expect("load_each gives at least one folder");
        for d in each {
            let offset = all.rows();
            all.episodes
                .extend(d.episodes.iter().map(|e| e.start + offset..e.end + offset));
            all.states.extend_from_slice(&d.states);
            all.actions.extend_from_slice(&d.actions);
            let sc = &mut all.sidecar;
            sc.rows += d.sidecar.rows;
            sc.episodes += d.sidecar.episodes;
            sc.duration_minutes += d.sidecar.duration_minutes;
            sc.data_hash = format!("{}+{}", sc.data_hash, d.sidecar.data_hash);
        }
        Ok(all)
    }

    /// Number of state entries.
    pub fn state_dim(&self) -> usize {
        self.sidecar.meta.layout.state_dim()
    }

    /// Number of action entries.
    pub fn action_dim(&self) -> usize {
        self.sidecar.meta.action_dim()
    }

    /// Number of rows (control steps).
    pub fn rows(&self) -> usize {
        self.states.len() / self.state_dim().max(1)
    }

    /// The state of one row.
    pub fn state(&self, row: usize) -> &[f32] {
        let s = self.state_dim();
        &self.states[row * s..(row + 1) * s]
    }

    /// The states of consecutive rows, one after the other (`rows.len() * state_dim` entries).
    pub fn states_of(&self, rows: Range<usize>) -> &[f32] {
        let s = self.state_dim();
        &self.states[rows.start * s..rows.end * s]
    }

    /// The action of one row.
    pub fn action(&self, row: usize) -> &[f32] {
        let a = self.action_dim();
        &self.actions[row * a..(row + 1) * a]
    }
}

/// Column `i` of `batch` as array type `A` without nulls, or an error naming the column.
fn typed_column<'a, A: arrow_array::Array + 'static>(
    batch: &'a RecordBatch,
    i: usize,
    names: &[String],
    path: &Path,
    expected: &str,
) -> Result<&'a A> {
    let col = batch.column(i);
    col.as_any()
        .downcast_ref::<A>()
        .filter(|c| c.null_count() == 0)
        .ok_or_else(|| LearnError::ColumnType {
            path: path.to_path_buf(),
            column: names[i].clone(),
            expected: expected.into(),
            actual: col.data_type().to_string(),
        })
}

fn u32_column<'a>(
    batch: &'a RecordBatch,
    i: usize,
    names: &[String],
    path: &Path,
) -> Result<&'a UInt32Array> {
    typed_column(batch, i, names, path, "UInt32 without nulls")
}

fn f32_column<'a>(
    batch: &'a RecordBatch,
    i: usize,
    names: &[String],
    path: &Path,
) -> Result<&'a Float32Array> {
    typed_column(batch, i, names, path, "Float32 without nulls")
}

// ---------------------------------------------------------------------------------------
// D_π rollouts: a play-data folder (one episode per rollout) plus per-rollout metadata.
// ---------------------------------------------------------------------------------------

/// Sidecar of the rollout metadata inside a rollout folder.
pub const ROLLOUT_SIDECAR_FILE: &str = "rollouts.json";
/// Parquet file of the rollout metadata (one row per rollout).
pub const ROLLOUT_DATA_FILE: &str = "rollouts.parquet";

/// What is known about one policy rollout besides its states and actions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutInfo {
    /// Row of the play data the goal offset was counted from.
    pub play_row: u32,
    /// Row of the play data that is the goal.
    pub goal_row: u32,
    /// Control steps rolled out (`T`); the episode has `T + 1` rows.
    pub horizon: u32,
    /// The goal state.
    pub goal: Vec<f32>,
    /// The latent plan (empty for GCBC).
    pub z: Vec<f32>,
}

/// Contents of `rollouts.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutSidecar {
    /// On-disk format version.
    pub format_version: u32,
    /// Number of rollouts (= episodes of the play-data part).
    pub rollouts: u64,
    /// Latent size of every rollout's `z`.
    pub latent_dim: usize,
    /// Data hash of the play data the starts and goals were drawn from.
    pub source_data_hash: String,
    /// Weights hash of the policy that was rolled out.
    pub policy_weights_hash: String,
    /// Seed of the collection.
    pub seed: u64,
    /// How start states were obtained (free text, for the record).
    pub start_mode: String,
    /// Fraction of rollouts whose goal was any play row rather than one ahead of the start
    /// (`None`: written before the option existed, when every goal was ahead).
    #[serde(default)]
    pub any_goal_fraction: Option<f64>,
    /// Rollout lengths T drawn from (`None`: written before this was recorded, when they were
    /// 32, 64, 96).
    #[serde(default)]
    pub horizons: Option<Vec<u32>>,
    /// Goal offsets in the play stream, `[min, max]` steps ahead of the start (`None`: written
    /// before this was recorded, when they were 32-96).
    #[serde(default)]
    pub goal_ahead: Option<[usize; 2]>,
    /// Fraction of rollouts drawn to start from a fresh reset rather than a play state
    /// (`None`: none were; not written then, so such a file reads as before the option).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset_start_fraction: Option<f64>,
    /// FNV-1a hash of `rollouts.parquet`.
    pub data_hash: String,
}

/// Writes a rollout folder: a play-data folder (`play.parquet`/`play.json`, one episode of
/// `T + 1` rows per rollout; the last row's action is a zero placeholder, as no action follows
/// the end state) and `rollouts.parquet`/`rollouts.json` with goal, `z` and `T` per rollout.
pub struct RolloutWriter {
    play: PlayWriter,
    dir: PathBuf,
    info: RolloutSidecar,
    rows: Vec<RolloutInfo>,
}

impl RolloutWriter {
    /// Creates the folder; `info.rollouts` and `info.data_hash` are filled by
    /// [`RolloutWriter::finish`].
    pub fn create(dir: impl AsRef<Path>, meta: PlayMeta, info: RolloutSidecar) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        let play = PlayWriter::create(&dir, meta)?;
        let side = dir.join(ROLLOUT_SIDECAR_FILE);
        if side.exists() {
            std::fs::remove_file(&side).map_err(io_err(&side))?;
        }
        Ok(Self {
            play,
            dir,
            info,
            rows: Vec::new(),
        })
    }

    /// Adds one whole rollout: `states` (`(T + 1) × state_dim`, row-major, start state first)
    /// and `actions` (`T × action_dim`).
    pub fn push_rollout(
        &mut self,
        info: RolloutInfo,
        states: &[f32],
        actions: &[f32],
    ) -> Result<()> {
        let s = self.play.obs_cols.len();
        let a = self.play.act_cols.len();
        let t = info.horizon as usize;
        let check = |what: &str, expected: usize, actual: usize| {
            if expected == actual {
                Ok(())
            } else {
                Err(LearnError::Shape {
                    what: format!("rollout {what}"),
                    expected: expected.to_string(),
                    actual: actual.to_string(),
                })
            }
        };
        check("states ((T + 1) × state_dim)", (t + 1) * s, states.len())?;
        check("actions (T × action_dim)", t * a, actions.len())?;
        check("goal", s, info.goal.len())?;
        check("latent z", self.info.latent_dim, info.z.len())?;
        self.play.begin_episode();
        let zero = vec![0f32; a];
        for k in 0..=t {
            let act = if k < t {
                &actions[k * a..(k + 1) * a]
            } else {
                &zero[..]
            };
            self.play.push_step(&states[k * s..(k + 1) * s], act)?;
        }
        self.rows.push(info);
        Ok(())
    }

    /// Finishes both files and writes both sidecars.
    pub fn finish(mut self) -> Result<(PlaySidecar, RolloutSidecar)> {
        let layout = self.play.meta.layout.clone();
        let play = self.play.finish()?;
        let path = self.dir.join(ROLLOUT_DATA_FILE);
        let z = self.info.latent_dim;
        let mut fields = vec![
            Field::new("play_row", DataType::UInt32, false),
            Field::new("goal_row", DataType::UInt32, false),
            Field::new("horizon", DataType::UInt32, false),
        ];
        fields.extend(
            layout
                .names
                .iter()
                .map(|n| Field::new(format!("goal.{n}"), DataType::Float32, false)),
        );
        fields.extend((0..z).map(|i| Field::new(format!("z.{i}"), DataType::Float32, false)));
        let schema = Arc::new(Schema::new(fields));
        let mut cols: Vec<ArrayRef> = Vec::new();
        for f in [
            |r: &RolloutInfo| r.play_row,
            |r: &RolloutInfo| r.goal_row,
            |r: &RolloutInfo| r.horizon,
        ] {
            cols.push(Arc::new(UInt32Array::from(
                self.rows.iter().map(f).collect::<Vec<_>>(),
            )));
        }
        for j in 0..layout.state_dim() {
            cols.push(Arc::new(Float32Array::from(
                self.rows.iter().map(|r| r.goal[j]).collect::<Vec<_>>(),
            )));
        }
        for j in 0..z {
            cols.push(Arc::new(Float32Array::from(
                self.rows.iter().map(|r| r.z[j]).collect::<Vec<_>>(),
            )));
        }
        let batch =
            RecordBatch::try_new(schema.clone(), cols).map_err(|source| LearnError::Arrow {
                path: path.clone(),
                source,
            })?;
        let tmp = partial_path(&path);
        let file = File::create(&tmp).map_err(io_err(&tmp))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let pq = |source| LearnError::Parquet {
            path: tmp.clone(),
            source,
        };
        let mut w = ArrowWriter::try_new(file, schema, Some(props)).map_err(pq)?;
        w.write(&batch).map_err(pq)?;
        w.close().map_err(pq)?;
        self.info.data_hash = install_data_file(&path)?;
        self.info.rollouts = self.rows.len() as u64;
        write_json_atomic(&self.dir.join(ROLLOUT_SIDECAR_FILE), &self.info)?;
        Ok((play, self.info))
    }
}

/// A rollout folder loaded into memory: the states and actions as [`PlayData`] (episode `i`
/// is rollout `i`) and the per-rollout metadata.
#[derive(Clone, Debug)]
pub struct RolloutData {
    /// States and actions (one episode per rollout).
    pub play: PlayData,
    /// The metadata sidecar, validated against the data.
    pub sidecar: RolloutSidecar,
    /// Goal, `z` and `T` of every rollout, in episode order.
    pub infos: Vec<RolloutInfo>,
}

impl RolloutData {
    /// Reads and validates a folder written by [`RolloutWriter`].
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let side_path = dir.join(ROLLOUT_SIDECAR_FILE);
        if !side_path.is_file() {
            return Err(missing_sidecar(
                dir,
                ROLLOUT_SIDECAR_FILE,
                "D_π rollouts",
                "`belt rollouts`, which writes it when it finishes",
            ));
        }
        let play = PlayData::load(dir)?;
        let text = std::fs::read_to_string(&side_path).map_err(io_err(&side_path))?;
        let sidecar: RolloutSidecar =
            serde_json::from_str(&text).map_err(|source| LearnError::Json {
                path: side_path.clone(),
                source,
            })?;
        let path = dir.join(ROLLOUT_DATA_FILE);
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        let hash = fnv1a64_hex(&bytes);
        if hash != sidecar.data_hash {
            return Err(LearnError::DataHash {
                path,
                expected: sidecar.data_hash.clone(),
                actual: hash,
            });
        }
        let s = play.state_dim();
        let z = sidecar.latent_dim;
        let mut names = vec!["play_row".to_string(), "goal_row".into(), "horizon".into()];
        names.extend(
            play.sidecar
                .meta
                .layout
                .names
                .iter()
                .map(|n| format!("goal.{n}")),
        );
        names.extend((0..z).map(|i| format!("z.{i}")));
        let file = File::open(&path).map_err(io_err(&path))?;
        let pq = |source| LearnError::Parquet {
            path: path.clone(),
            source,
        };
        let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq)?;
        let actual: Vec<String> = builder
            .schema()
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect();
        if actual != names {
            return Err(LearnError::Columns {
                path,
                expected: names,
                actual,
            });
        }
        let mut infos = Vec::new();
        for batch in builder.build().map_err(pq)? {
            let batch = batch.map_err(|source| LearnError::Arrow {
                path: path.clone(),
                source,
            })?;
            let u: Vec<&UInt32Array> = (0..3)
                .map(|i| u32_column(&batch, i, &names, &path))
                .collect::<Result<_>>()?;
            let f: Vec<&Float32Array> = (3..3 + s + z)
                .map(|i| f32_column(&batch, i, &names, &path))
                .collect::<Result<_>>()?;
            for r in 0..batch.num_rows() {
                infos.push(RolloutInfo {
                    play_row: u[0].value(r),
                    goal_row: u[1].value(r),
                    horizon: u[2].value(r),
                    goal: f[..s].iter().map(|c| c.value(r)).collect(),
                    z: f[s..].iter().map(|c| c.value(r)).collect(),
                });
            }
        }
        if infos.len() as u64 != sidecar.rollouts || infos.len() != play.episodes.len() {
            return Err(LearnError::RowCount {
                path,
                expected: play.episodes.len() as u64,
                actual: infos.len() as u64,
            });
        }
        for (i, (info, ep)) in infos.iter().zip(&play.episodes).enumerate() {
            if ep.len() != info.horizon as usize + 1 {
                return Err(LearnError::Shape {
                    what: format!("rollout {i} of {}: rows (T + 1)", dir.display()),
                    expected: (info.horizon + 1).to_string(),
                    actual: ep.len().to_string(),
                });
            }
        }
        Ok(Self {
            play,
            sidecar,
            infos,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_known_values() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn atomic_writes_replace_whole_files_and_leave_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("goals.json");
        std::fs::write(&path, "old").unwrap();
        write_json_atomic(&path, &vec![1, 2]).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "[\n  1,\n  2\n]");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["goals.json"]);
        // A write that cannot happen leaves the file as it was and names the path.
        let missing = dir.path().join("missing").join("x.json");
        let e = write_atomic(&missing, b"new").unwrap_err().to_string();
        assert!(e.contains("x.json.partial"), "{e}");
        assert!(!missing.exists());
        // Nor does one whose rename fails (a folder stands at the path): no partial file
        // is left beside it.
        let folder = dir.path().join("taken");
        std::fs::create_dir(&folder).unwrap();
        std::fs::write(folder.join("inside"), "kept").unwrap();
        let e = write_atomic(&folder, b"new").unwrap_err().to_string();
        assert!(e.contains("taken"), "{e}");
        assert!(
            !partial_path(&folder).exists(),
            "the partial file is removed"
        );
        assert_eq!(
            std::fs::read_to_string(folder.join("inside")).unwrap(),
            "kept"
        );
    }
}
