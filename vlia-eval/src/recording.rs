//! Recordings a person can scrub through in the Rerun viewer (`.rrd` files, as LeRobot's
//! dataset viewer streams them): images with gaze points over them, state and action
//! dimensions as time series, and the instruction. Behind the `rerun` cargo feature,
//! whose dependency tree is large; without it every entry point says how to turn it on.
//!
//! A recording is written to a temporary file and renamed into place when finished, so a
//! failed or killed run never leaves a truncated file under the final name.

use vlia_train::error::RunError;

/// Whether this build writes recordings.
pub const ENABLED: bool = cfg!(feature = "rerun");

/// The error of a build without the `rerun` feature.
pub fn not_built(what: &str) -> RunError {
    RunError::Invalid(format!(
        "{what} writes a Rerun recording, and this vlia was built without them: rebuild with `cargo build --release -p experiments --features rerun` (Rerun's crates make a cold build 15-20 minutes longer on two cores; docs/performance.md)"
    ))
}

/// What a recording holds: per entity path, the number of rows logged, and the values of
/// the `step` timeline seen.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordingSummary {
    pub entities: std::collections::BTreeMap<String, usize>,
    pub steps: std::collections::BTreeSet<i64>,
}

/// The timeline every recording here is indexed by (closed-loop steps, dataset frames).
pub const TIMELINE: &str = "step";

#[cfg(feature = "rerun")]
pub use with_rerun::*;

#[cfg(feature = "rerun")]
mod with_rerun {
    use std::io::BufReader;
    use std::path::{Path, PathBuf};

    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::external::re_log_types::LogMsg;
    use rerun::log::Chunk;
    use vlia_core::{GazePoint, Image};
    use vlia_train::error::{Result, RunError};

    use super::{RecordingSummary, TIMELINE};

    /// A recording being written.
    pub struct Recording {
        /// Taken by `finish`.
        stream: Option<rerun::RecordingStream>,
        path: PathBuf,
        tmp: PathBuf,
    }

    fn failed(path: &Path, e: impl std::fmt::Display) -> RunError {
        RunError::file(path, format!("cannot write the recording: {e}"))
    }

    impl Recording {
        /// Starts `path` (parent folders are created), named `application` in the viewer.
        pub fn create(path: &Path, application: &'static str) -> Result<Self> {
            vlia_core::output_path::check_regular_or_absent(path)?;
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| failed(path, e))?;
            }
            let tmp = vlia_core::io::temporary_path(path)?;
            let stream = rerun::RecordingStreamBuilder::new(application)
                .save(&tmp)
                .map_err(|e| failed(path, e))?;
            Ok(Recording {
                stream: Some(stream),
                path: path.to_path_buf(),
                tmp,
            })
        }

        fn stream(&self) -> &rerun::RecordingStream {
            self.stream
                .as_ref()
                .expect("only `finish` takes the stream")
        }

        /// Makes what follows belong to `step` of the timeline.
        pub fn at(&self, step: usize) {
            self.stream().set_time_sequence(TIMELINE, step as i64);
        }

        pub fn image(&self, entity: &str, image: &Image) -> Result<()> {
            let size = image.size();
            self.stream()
                .log(
                    entity,
                    &rerun::Image::from_rgb24(image.data().to_vec(), [size.width, size.height]),
                )
                .map_err(|e| failed(&self.path, e))
        }

        /// A point in an image's pixels; `None` clears the entity (no point this step).
        pub fn point(&self, entity: &str, point: Option<GazePoint>, rgb: [u8; 3]) -> Result<()> {
            let logged = match point {
                Some(p) => self.stream().log(
                    entity,
                    &rerun::Points2D::new([(p.x, p.y)])
                        .with_colors([rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])])
                        .with_radii([1.5]),
                ),
                None => self.stream().log(entity, &rerun::Clear::flat()),
            };
            logged.map_err(|e| failed(&self.path, e))
        }

        /// One scalar series per value, `prefix/<name>`.
        pub fn scalars(&self, prefix: &str, names: &[String], values: &[f32]) -> Result<()> {
            for (name, v) in names.iter().zip(values) {
                self.stream()
                    .log(
                        format!("{prefix}/{name}"),
                        &rerun::Scalars::single(f64::from(*v)),
                    )
                    .map_err(|e| failed(&self.path, e))?;
            }
            Ok(())
        }

        /// Text that holds for the whole recording (an instruction, a description).
        pub fn text(&self, entity: &str, text: &str) -> Result<()> {
            self.stream()
                .log_static(entity, &rerun::TextDocument::new(text))
                .map_err(|e| failed(&self.path, e))
        }

        /// Flushes everything and moves the file into place.
        pub fn finish(mut self) -> Result<PathBuf> {
            let stream = self.stream.take().expect("only `finish` takes the stream");
            stream.flush_blocking().map_err(|e| failed(&self.path, e))?;
            // Dropping the last handle closes the file sink.
            drop(stream);
            std::fs::rename(&self.tmp, &self.path).map_err(|e| failed(&self.path, e))?;
            Ok(self.path.clone())
        }
    }

    impl Drop for Recording {
        fn drop(&mut self) {
            // Only reached without `finish` (an error part-way): leave no temporary.
            let _ = std::fs::remove_file(&self.tmp);
        }
    }

    /// Reads `path` back with Rerun's decoder: the entities and steps it holds.
    pub fn summary(path: &Path) -> Result<RecordingSummary> {
        let file = std::fs::File::open(path).map_err(|e| RunError::file(path, e))?;
        let mut summary = RecordingSummary::default();
        for msg in DecoderApp::decode_lazy(BufReader::new(file)) {
            let msg =
                msg.map_err(|e| RunError::file(path, format!("not a Rerun recording: {e}")))?;
            let LogMsg::ArrowMsg(_, arrow) = msg else {
                continue;
            };
            let chunk = Chunk::from_arrow_msg(&arrow)
                .map_err(|e| RunError::file(path, format!("a damaged chunk: {e}")))?;
            *summary
                .entities
                .entry(chunk.entity_path().to_string())
                .or_default() += chunk.num_rows();
            if let Some(column) = chunk.timelines().get(&TIMELINE.into()) {
                summary.steps.extend(column.times_raw().iter().copied());
            }
        }
        Ok(summary)
    }
}
