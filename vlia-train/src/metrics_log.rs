//! Training metrics as JSON lines, one record per step, so a run can be plotted or
//! compared with another while it runs. Resuming truncates records past the checkpoint,
//! so the file of a resumed run equals the file of an uninterrupted one.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Phase;
use crate::error::{Result, RunError};

/// One step's metrics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub step: usize,
    pub phase: Phase,
    pub loss: f32,
    pub action_loss: f32,
    pub intent_loss: f32,
    pub learning_rate: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    pub frozen_backbone: bool,
    /// Throughput of this step (wall clock; not part of the reproducible record).
    pub samples_per_s: f64,
}

impl StepRecord {
    /// The record without its wall-clock throughput: what an exact rerun or resume
    /// reproduces bit for bit.
    pub fn reproducible(self) -> Self {
        StepRecord {
            samples_per_s: 0.0,
            ..self
        }
    }
}

/// Reads every record of a metrics file.
pub fn read(path: &Path) -> Result<Vec<StepRecord>> {
    let text = std::fs::read_to_string(path).map_err(|e| RunError::file(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| RunError::file(path, format!("line {}: {e}", i + 1)))
        })
        .collect()
}

/// Appends records to a JSONL file.
pub struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Opens `path` keeping only the records of steps `0..resume_step` (all of them are
    /// rewritten atomically first, so an interrupted truncation loses nothing). Whatever
    /// follows them is cut unread: records are synced before each checkpoint, so a torn
    /// line (a full disk, a kill mid-write) can only lie after the checkpoint resumed.
    pub fn open(path: &Path, resume_step: usize) -> Result<Self> {
        // Kept lines are copied verbatim: re-serialising parsed floats could change their
        // last digit, and the file of a resumed run must equal an uninterrupted run's.
        let mut text = String::new();
        let mut kept = 0;
        if resume_step > 0 {
            let old = std::fs::read_to_string(path).map_err(|e| RunError::file(path, e))?;
            for (i, line) in old
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty())
            {
                if kept == resume_step {
                    break;
                }
                let record: StepRecord = serde_json::from_str(line)
                    .map_err(|e| RunError::file(path, format!("line {}: {e}", i + 1)))?;
                if record.step != kept {
                    return Err(RunError::file(
                        path,
                        format!(
                            "line {}: the record of step {} where step {kept} was expected: the metrics do not belong to this run's checkpoints",
                            i + 1,
                            record.step
                        ),
                    ));
                }
                text.push_str(line);
                text.push('\n');
                kept += 1;
            }
            if kept < resume_step {
                return Err(RunError::file(
                    path,
                    format!(
                        "holds the records of {kept} steps, but the checkpoint resumed is at step {resume_step}: the metrics file was cut or replaced"
                    ),
                ));
            }
        }
        vlia_core::io::atomic_write(path, text.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| RunError::file(path, e))?;
        Ok(MetricsLog {
            path: path.to_path_buf(),
            file,
        })
    }

    pub fn append(&mut self, record: &StepRecord) -> Result<()> {
        let line = serde_json::to_string(record).map_err(|e| RunError::file(&self.path, e))?;
        writeln!(self.file, "{line}").map_err(|e| RunError::file(&self.path, e))
    }

    /// Flushes to disk (at checkpoints, so records never run behind a checkpoint).
    pub fn sync(&mut self) -> Result<()> {
        self.file
            .sync_data()
            .map_err(|e| RunError::file(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(step: usize) -> StepRecord {
        StepRecord {
            step,
            phase: Phase::Posttrain,
            loss: 1.0 / (step as f32 + 1.0),
            action_loss: 0.5,
            intent_loss: 0.25,
            learning_rate: 1e-3,
            grad_norm: 2.0,
            frozen_backbone: false,
            samples_per_s: 100.0,
        }
    }

    fn folder(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vlia-metrics-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn resume_cuts_a_torn_tail_and_keeps_the_records_before_the_checkpoint() {
        let dir = folder("torn");
        let path = dir.join("metrics.jsonl");
        let mut log = MetricsLog::open(&path, 0).unwrap();
        for step in 0..6 {
            log.append(&record(step)).unwrap();
        }
        drop(log);
        let whole = std::fs::read_to_string(&path).unwrap();
        // A full disk cut the last line in half.
        let torn = format!("{}{{\"step\":6,\"pha", whole);
        std::fs::write(&path, torn).unwrap();
        MetricsLog::open(&path, 4).unwrap();
        let kept = read(&path).unwrap();
        assert_eq!(kept, (0..4).map(record).collect::<Vec<_>>());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_or_foreign_records_before_the_checkpoint_are_refused() {
        let dir = folder("missing");
        let path = dir.join("metrics.jsonl");
        let mut log = MetricsLog::open(&path, 0).unwrap();
        for step in [0, 1, 3] {
            log.append(&record(step)).unwrap();
        }
        drop(log);
        let gap = MetricsLog::open(&path, 3).err().unwrap().to_string();
        assert!(gap.contains("step 3 where step 2"), "{gap}");
        let short = MetricsLog::open(&path, 5).err().unwrap().to_string();
        assert!(short.contains("step 3 where step 2"), "{short}");
        let mut log = MetricsLog::open(&path, 0).unwrap();
        log.append(&record(0)).unwrap();
        drop(log);
        let cut = MetricsLog::open(&path, 2).err().unwrap().to_string();
        assert!(cut.contains("records of 1 steps"), "{cut}");
        assert!(cut.contains("metrics.jsonl"), "{cut}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
