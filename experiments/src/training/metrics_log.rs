//! Training metrics as JSON lines, one record per step, so a run can be plotted or
//! compared with another while it runs. Resuming truncates records past the checkpoint,
//! so the file of a resumed run equals the file of an uninterrupted one.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ExperimentError, Result};
use crate::training::Phase;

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

/// Reads every record of a metrics file.
pub fn read(path: &Path) -> Result<Vec<StepRecord>> {
    let text = std::fs::read_to_string(path).map_err(|e| ExperimentError::file(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| ExperimentError::file(path, format!("line {}: {e}", i + 1)))
        })
        .collect()
}

/// Appends records to a JSONL file.
pub struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Opens `path` keeping only records of steps before `resume_step` (all of them are
    /// rewritten atomically first, so an interrupted truncation loses nothing).
    pub fn open(path: &Path, resume_step: usize) -> Result<Self> {
        // Kept lines are copied verbatim: re-serialising parsed floats could change their
        // last digit, and the file of a resumed run must equal an uninterrupted run's.
        let mut text = String::new();
        if path.exists() {
            let old = std::fs::read_to_string(path).map_err(|e| ExperimentError::file(path, e))?;
            for (i, line) in old
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty())
            {
                let record: StepRecord = serde_json::from_str(line)
                    .map_err(|e| ExperimentError::file(path, format!("line {}: {e}", i + 1)))?;
                if record.step < resume_step {
                    text.push_str(line);
                    text.push('\n');
                }
            }
        }
        vlia_core::io::atomic_write(path, text.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| ExperimentError::file(path, e))?;
        Ok(MetricsLog {
            path: path.to_path_buf(),
            file,
        })
    }

    pub fn append(&mut self, record: &StepRecord) -> Result<()> {
        let line =
            serde_json::to_string(record).map_err(|e| ExperimentError::file(&self.path, e))?;
        writeln!(self.file, "{line}").map_err(|e| ExperimentError::file(&self.path, e))
    }

    /// Flushes to disk (at checkpoints, so records never run behind a checkpoint).
    pub fn sync(&mut self) -> Result<()> {
        self.file
            .sync_data()
            .map_err(|e| ExperimentError::file(&self.path, e))
    }
}
