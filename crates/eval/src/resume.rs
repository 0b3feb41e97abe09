//! Resumable data jobs: `belt rollouts` (D_π) and `belt corrections` through a
//! `BatchStore`, `belt play` through a `PartialDir` of segments ([`crate::play`]).
//!
//! The two batched jobs simulate items `0..count` in batches, and item `k` depends only on `k`
//! and the job's settings. A `BatchStore` saves every finished batch under `<out>/partial/` before
//! the batch is handed to the output writer. When a job is killed, or stopped by its progress
//! callback, running the same command again reads the saved batches back instead of
//! simulating them and goes on from the first missing one. The output is then the same, byte
//! for byte, as an uninterrupted run's: the writer is fed the same items in the same order.
//! The folder is removed once the output is complete.
//!
//! `partial/job.json` holds what decides the items (the job's settings, seed, count, the
//! policy's and the data's hashes) and the build that saved them (the executable's size and
//! modification time: a rebuild makes the folder another job's). A partial folder left by a job
//! with other settings is refused with an error naming what differs, never mixed in and
//! never silently deleted. Batch files are written under a temporary name and renamed into
//! place, so a killed process leaves no half batch behind (there is no fsync: after a machine
//! crash a damaged file is possible, and it is reported by name). Each part starts with an
//! FNV-1a checksum of its bytes, so a part changed on disk is refused by name, not resumed
//! from.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use belt_learn::data::write_atomic;
use belt_playground::Playground;
use rayon::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::{EvalError, Result};

/// The folder inside a job's output folder that holds its finished batches.
pub const PARTIAL_DIR: &str = "partial";
const JOB_FILE: &str = "job.json";
/// A finished job's partial folder while it is being removed.
const REMOVING_DIR: &str = "partial.removing";

/// What identifies the build that saved a partial folder: the package version and the
/// running executable's size and modification time. A rebuild (which may change what the
/// items are) makes a saved folder another job's, refused rather than mixed in.
fn build_identity() -> serde_json::Value {
    let exe = std::env::current_exe().ok();
    let meta = exe.as_ref().and_then(|p| std::fs::metadata(p).ok());
    let modified = meta
        .as_ref()
        .and_then(|m| m.modified().ok())
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_nanos().to_string());
    serde_json::json!({
        "version": env!("CARGO_PKG_VERSION"),
        "executable": exe.map(|p| p.display().to_string()),
        "executable_bytes": meta.map(|m| m.len()),
        "executable_modified_ns": modified,
    })
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> EvalError + '_ {
    move |source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) use belt_learn::checkpoint::differing_fields;

/// A job starting afresh (no `partial/` of its own) writes into an empty or new folder only:
/// files there are most likely a finished run's output, which the job would overwrite (a long
/// recording lost to a rerun of its command).
fn refuse_finished_output(out_dir: &Path) -> Result<()> {
    let found = belt_learn::checkpoint::entries_besides(out_dir, &[PARTIAL_DIR, REMOVING_DIR]);
    let Some(found) = found.ok().filter(|f| !f.is_empty()) else {
        return Ok(());
    };
    Err(EvalError::OutputExists {
        dir: out_dir.to_path_buf(),
        found: found.join(", "),
    })
}

fn batch_name(start: usize) -> String {
    format!("batch-{start:010}.bin")
}

/// A job's `<out>/partial` folder: its `job.json` and the named parts it has saved.
#[derive(Debug)]
pub(crate) struct PartialDir {
    dir: PathBuf,
}

impl PartialDir {
    /// Opens `<out_dir>/partial` for the job described by `job` (a JSON object, to which the
    /// build's identity is added), creating it if there is none. A folder saved by a job with
    /// another description, or by another build, is an error naming the fields that differ.
    pub(crate) fn open(out_dir: &Path, job: &serde_json::Value) -> Result<Self> {
        let dir = out_dir.join(PARTIAL_DIR);
        let job_path = dir.join(JOB_FILE);
        // What a finished job had not quite removed (see `finish`): nothing to keep.
        let removing = out_dir.join(REMOVING_DIR);
        if removing.exists() {
            std::fs::remove_dir_all(&removing).map_err(io(&removing))?;
        }
        let mut job = match job.clone() {
            serde_json::Value::Object(fields) => fields,
            other => serde_json::Map::from_iter([("job".to_string(), other)]),
        };
        job.insert("build".into(), build_identity());
        let text = serde_json::to_string_pretty(&job).map_err(|e| EvalError::Format {
            path: job_path.clone(),
            reason: e.to_string(),
        })?;
        let parse = |text: &str| -> Result<serde_json::Value> {
            serde_json::from_str(text).map_err(|e| EvalError::Format {
                path: job_path.clone(),
                reason: format!("{e}; remove {} to start afresh", dir.display()),
            })
        };
        if job_path.is_file() {
            // Both sides go through the same text and parser, so a float compares equal to
            // itself even where the parser does not round-trip it exactly.
            let found = parse(&std::fs::read_to_string(&job_path).map_err(io(&job_path))?)?;
            let job = parse(&text)?;
            if found != job {
                return Err(EvalError::PartialJob {
                    differs: differing_fields(&found, &job),
                    dir,
                });
            }
        } else {
            refuse_finished_output(out_dir)?;
            if dir.is_dir() {
                let parts = std::fs::read_dir(&dir)
                    .map_err(io(&dir))?
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().extension().is_some_and(|x| x == "bin"))
                    .count();
                if parts > 0 {
                    return Err(EvalError::Format {
                        path: dir.clone(),
                        reason: format!(
                            "{parts} saved parts but no {JOB_FILE}, so what made them is unknown; \
                             remove the folder to start afresh"
                        ),
                    });
                }
            }
            std::fs::create_dir_all(&dir).map_err(io(&dir))?;
            write_atomic(&job_path, text.as_bytes())?;
        }
        Ok(Self { dir })
    }

    /// The folder.
    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Whether the part `name` was saved.
    pub(crate) fn has(&self, name: &str) -> bool {
        self.path(name).is_file()
    }

    /// Reads the part `name` back, checking it against the checksum it was saved with.
    pub(crate) fn load<T: DeserializeOwned>(&self, name: &str) -> Result<T> {
        let path = self.path(name);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        let Some((sum, body)) = bytes.split_first_chunk::<8>() else {
            return Err(self.damaged(name, format!("{} bytes, too short", bytes.len())));
        };
        if u64::from_le_bytes(*sum) != belt_learn::data::fnv1a64(body) {
            let reason = "its bytes do not match the checksum saved with them".to_string();
            return Err(self.damaged(name, reason));
        }
        postcard::from_bytes(body).map_err(|e| self.damaged(name, e.to_string()))
    }

    /// The error for a part that cannot be used.
    pub(crate) fn damaged(&self, name: &str, reason: String) -> EvalError {
        EvalError::Format {
            path: self.path(name),
            reason: format!("{reason}; remove it to simulate that part again"),
        }
    }

    /// Saves `value` as the part `name` (an FNV-1a checksum, then postcard; through a
    /// temporary file and a rename), so a part changed on disk is refused, not resumed from.
    pub(crate) fn save<T: Serialize + ?Sized>(&self, name: &str, value: &T) -> Result<()> {
        let path = self.path(name);
        let body = postcard::to_stdvec(value).map_err(|e| EvalError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let mut bytes = belt_learn::data::fnv1a64(&body).to_le_bytes().to_vec();
        bytes.extend_from_slice(&body);
        Ok(write_atomic(&path, &bytes)?)
    }

    /// Removes the folder; call once the output is complete. It is renamed first, so a kill
    /// during the removal cannot leave saved parts without their `job.json`.
    pub(crate) fn finish(self) -> Result<()> {
        let removing = self.dir.with_file_name(REMOVING_DIR);
        std::fs::rename(&self.dir, &removing).map_err(io(&self.dir))?;
        std::fs::remove_dir_all(&removing).map_err(io(&removing))
    }
}

/// The finished batches of one data job (see the module docs).
#[derive(Debug)]
pub(crate) struct BatchStore {
    partial: PartialDir,
    count: usize,
    batch: usize,
    /// Items in the batches found on disk when the store was opened.
    saved: usize,
}

impl BatchStore {
    /// Opens `<out_dir>/partial` for a job of `count` items in batches of `batch`, described
    /// by `job` (a JSON object; `count` and `batch` are added to it). Batches saved by the
    /// same job are kept for [`BatchStore::run`]; a folder saved by another job is an error.
    pub(crate) fn open(
        out_dir: &Path,
        job: serde_json::Value,
        count: usize,
        batch: usize,
    ) -> Result<Self> {
        let batch = batch.max(1);
        let mut job = match job {
            serde_json::Value::Object(fields) => fields,
            other => serde_json::Map::from_iter([("job".to_string(), other)]),
        };
        job.insert("count".into(), count.into());
        job.insert("batch".into(), batch.into());
        let mut store = Self {
            partial: PartialDir::open(out_dir, &serde_json::Value::Object(job))?,
            count,
            batch,
            saved: 0,
        };
        while store.saved < count && store.partial.has(&batch_name(store.saved)) {
            store.saved += batch.min(count - store.saved);
        }
        Ok(store)
    }

    /// Items already simulated by an earlier run of this job.
    pub(crate) fn saved(&self) -> usize {
        self.saved
    }

    fn load<T: DeserializeOwned>(&self, start: usize, n: usize) -> Result<Vec<T>> {
        let name = batch_name(start);
        let items: Vec<T> = self.partial.load(&name)?;
        if items.len() != n {
            let reason = format!("{} items, expected {n}", items.len());
            return Err(self.partial.damaged(&name, reason));
        }
        Ok(items)
    }

    /// Hands items `0..count` to `consume` in order: first those of the saved batches, read
    /// back, then the rest, simulated in batches on rayon (one environment per worker task)
    /// and each batch saved before it is consumed. `progress(done, count)` is called after the
    /// saved batches and after every new batch; [`ControlFlow::Break`] stops the job with
    /// [`EvalError::Interrupted`], keeping what is saved. Item `k` must depend only on `k` (its
    /// own random stream and a full reset), so the output does not depend on the thread count
    /// or on where a run was interrupted.
    pub(crate) fn run<T: Send + Serialize + DeserializeOwned>(
        &self,
        item: impl Fn(&mut Playground, usize) -> Result<T> + Sync,
        mut consume: impl FnMut(T) -> Result<()>,
        mut progress: impl FnMut(usize, usize) -> ControlFlow<()>,
    ) -> Result<()> {
        let interrupted = |done| EvalError::Interrupted {
            done,
            count: self.count,
            dir: self.partial.dir().to_path_buf(),
        };
        let mut done = 0;
        while done < self.saved {
            let n = self.batch.min(self.count - done);
            for t in self.load::<T>(done, n)? {
                consume(t)?;
            }
            done += n;
        }
        if done > 0 && progress(done, self.count).is_break() && done < self.count {
            return Err(interrupted(done));
        }
        let workers = rayon::current_num_threads().max(1);
        while done < self.count {
            let n = self.batch.min(self.count - done);
            let per = n.div_ceil(workers * 4).max(1);
            let ids: Vec<usize> = (done..done + n).collect();
            let items: Vec<T> = ids
                .par_chunks(per)
                .map(|ks| -> Result<Vec<T>> {
                    let mut env = Playground::new()?;
                    ks.iter().map(|&k| item(&mut env, k)).collect()
                })
                .collect::<Result<Vec<_>>>()?
                .into_iter()
                .flatten()
                .collect();
            self.partial.save(&batch_name(done), &items)?;
            for t in items {
                consume(t)?;
            }
            done += n;
            if progress(done, self.count).is_break() && done < self.count {
                return Err(interrupted(done));
            }
        }
        Ok(())
    }

    /// Removes the partial folder; call once the output is complete.
    pub(crate) fn finish(self) -> Result<()> {
        self.partial.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    fn job(seed: u64) -> serde_json::Value {
        serde_json::json!({ "kind": "test", "settings": { "seed": seed, "batch": 4 } })
    }

    /// A test item: its index and a payload whose length varies.
    type Item = (usize, Vec<f32>);

    /// Runs the store; returns what was consumed and which items were simulated.
    fn run(store: &BatchStore, stop_after: Option<usize>) -> (Result<()>, Vec<Item>, Vec<usize>) {
        let simulated = Mutex::new(Vec::new());
        let mut out = Vec::new();
        let r = store.run(
            |_, k| {
                simulated.lock().unwrap().push(k);
                Ok((k, vec![k as f32 * 0.5; k % 3]))
            },
            |t| {
                out.push(t);
                Ok(())
            },
            |done, _| match stop_after {
                Some(s) if done >= s => ControlFlow::Break(()),
                _ => ControlFlow::Continue(()),
            },
        );
        let mut sim = simulated.into_inner().unwrap();
        sim.sort_unstable();
        (r, out, sim)
    }

    #[test]
    fn a_stopped_job_resumes_where_it_stopped_and_gives_the_same_items() {
        let dir = tempfile::tempdir().unwrap();
        let whole = BatchStore::open(&dir.path().join("whole"), job(1), 10, 4).unwrap();
        let (r, expected, sim) = run(&whole, None);
        r.unwrap();
        assert_eq!(sim, (0..10).collect::<Vec<_>>());
        whole.finish().unwrap();
        assert!(!dir.path().join("whole").join(PARTIAL_DIR).exists());

        let out = dir.path().join("stopped");
        let first = BatchStore::open(&out, job(1), 10, 4).unwrap();
        assert_eq!(first.saved(), 0);
        let (r, _, sim) = run(&first, Some(4));
        match r {
            Err(EvalError::Interrupted {
                done: 4, count: 10, ..
            }) => {}
            other => panic!("expected an interruption after 4 of 10, got {other:?}"),
        }
        assert_eq!(sim, (0..4).collect::<Vec<_>>());
        // A kill in the middle of writing the next batch leaves only its temporary file.
        std::fs::write(
            out.join(PARTIAL_DIR).join("batch-0000000004.bin.partial"),
            b"cut",
        )
        .unwrap();

        let second = BatchStore::open(&out, job(1), 10, 4).unwrap();
        assert_eq!(second.saved(), 4);
        let (r, items, sim) = run(&second, None);
        r.unwrap();
        assert_eq!(
            sim,
            (4..10).collect::<Vec<_>>(),
            "only the missing items are simulated"
        );
        assert_eq!(items, expected);
        second.finish().unwrap();
    }

    #[test]
    fn a_fresh_job_refuses_a_folder_that_holds_output_and_takes_an_empty_one() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("done");
        let store = BatchStore::open(&out, job(1), 10, 4).unwrap();
        run(&store, None).0.unwrap();
        std::fs::write(out.join("rollouts.json"), b"{}").unwrap();
        store.finish().unwrap();
        // The same command again: its finished output is not overwritten.
        let e = BatchStore::open(&out, job(1), 10, 4).unwrap_err();
        assert!(matches!(&e, EvalError::OutputExists { found, .. } if found == "rollouts.json"));
        assert!(e.to_string().contains("give a new or empty folder"), "{e}");
        assert_eq!(std::fs::read(out.join("rollouts.json")).unwrap(), b"{}");
        let empty = dir.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        BatchStore::open(&empty, job(1), 10, 4).unwrap();
    }

    #[test]
    fn a_partial_folder_of_another_job_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let store = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        let _ = run(&store, Some(4));
        let e = BatchStore::open(dir.path(), job(2), 10, 4).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("settings.seed: 1 there, 2 now"), "{msg}");
        assert!(
            !msg.contains("settings.batch"),
            "only what differs is named: {msg}"
        );
        assert!(msg.contains("remove"), "{msg}");
        let e = BatchStore::open(dir.path(), job(1), 12, 4).unwrap_err();
        assert!(e.to_string().contains("count: 10 there, 12 now"), "{e}");
        // The saved batch is still there for the original job.
        assert_eq!(
            BatchStore::open(dir.path(), job(1), 10, 4).unwrap().saved(),
            4
        );
    }

    #[test]
    fn a_job_with_floats_reopens_as_the_same_job() {
        let dir = tempfile::tempdir().unwrap();
        // 0.03f32 as an f64 has 17 digits, which serde_json's default parser does not read
        // back exactly.
        let job = serde_json::json!({ "noise_scale": 0.03f32, "other": [0.015f32, 0.102f32] });
        let store = BatchStore::open(dir.path(), job.clone(), 10, 4).unwrap();
        let _ = run(&store, Some(4));
        assert_eq!(BatchStore::open(dir.path(), job, 10, 4).unwrap().saved(), 4);
    }

    #[test]
    fn saved_parts_without_their_job_file_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let store = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        let _ = run(&store, Some(4));
        std::fs::remove_file(dir.path().join(PARTIAL_DIR).join(JOB_FILE)).unwrap();
        let msg = BatchStore::open(dir.path(), job(2), 10, 4)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("no job.json"), "{msg}");
        // A folder a finished job was removing is cleared; an empty partial folder is reused.
        std::fs::rename(dir.path().join(PARTIAL_DIR), dir.path().join(REMOVING_DIR)).unwrap();
        std::fs::create_dir(dir.path().join(PARTIAL_DIR)).unwrap();
        let store = BatchStore::open(dir.path(), job(2), 10, 4).unwrap();
        assert!(!dir.path().join(REMOVING_DIR).exists());
        let (r, _, sim) = run(&store, None);
        r.unwrap();
        assert_eq!(sim.len(), 10);
        store.finish().unwrap();
        assert!(!dir.path().join(PARTIAL_DIR).exists());
        assert!(!dir.path().join(REMOVING_DIR).exists());
    }

    #[test]
    fn a_job_whose_batches_are_all_saved_finishes_whatever_progress_says() {
        let dir = tempfile::tempdir().unwrap();
        let store = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        let (r, expected, _) = run(&store, None);
        r.unwrap();
        // Killed after the last batch was saved, before the output was finished.
        let again = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        assert_eq!(again.saved(), 10, "the short last batch counts");
        let (r, items, sim) = run(&again, Some(0));
        r.unwrap();
        assert!(sim.is_empty());
        assert_eq!(items, expected);
    }

    #[test]
    fn a_damaged_batch_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let store = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        let _ = run(&store, Some(4));
        let path = dir.path().join(PARTIAL_DIR).join("batch-0000000000.bin");
        std::fs::write(&path, b"\xff\xff").unwrap();
        let store = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        let (r, _, _) = run(&store, None);
        let msg = r.unwrap_err().to_string();
        assert!(msg.contains("batch-0000000000.bin"), "{msg}");
    }

    #[test]
    fn a_batch_changed_in_place_is_refused_by_its_checksum() {
        let dir = tempfile::tempdir().unwrap();
        let store = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        let _ = run(&store, Some(4));
        // One payload byte changed, the length kept: postcard alone would read other values.
        let path = dir.path().join(PARTIAL_DIR).join("batch-0000000000.bin");
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        let store = BatchStore::open(dir.path(), job(1), 10, 4).unwrap();
        let (r, consumed, _) = run(&store, None);
        let msg = r.unwrap_err().to_string();
        assert!(msg.contains("do not match the checksum"), "{msg}");
        assert!(consumed.is_empty(), "nothing is read from a changed part");
    }
}
