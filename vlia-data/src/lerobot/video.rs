//! Video frames by timestamp, as LeRobot decodes them: the frame whose presentation time
//! is within `TOLERANCE_S` of the query. Decoding runs Debian's `ffmpeg` / `ffprobe`
//! programs (AV1 through libdav1d, H.264, HEVC): the Rust ffmpeg bindings need the
//! matching libav* headers at build time, the programs only at run time, where they can
//! be installed with a package manager. A file is decoded whole on first use and kept
//! (`frames x height x width x 3` bytes).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;

use vlia_core::{Image, ImageSize};

use crate::error::{DataError, Result};

/// LeRobot's default `tolerance_s`: a decoded frame further than this from the queried
/// timestamp is an error, not a nearby frame.
pub const TOLERANCE_S: f64 = 1e-4;

/// One decoded video file.
#[derive(Debug)]
pub struct DecodedVideo {
    pub size: ImageSize,
    /// Presentation time of each frame, seconds, ascending.
    pub pts: Vec<f64>,
    /// RGB bytes of each frame, in presentation order.
    frames: Vec<u8>,
}

impl DecodedVideo {
    /// Decodes every frame of `file` with ffmpeg.
    pub fn decode(file: &Path) -> Result<Self> {
        if !file.is_file() {
            return Err(DataError::invalid(file, "video", "the file does not exist"));
        }
        let probe = run(
            Command::new("ffprobe")
                .args(["-v", "error", "-select_streams", "v:0"])
                .args([
                    "-show_entries",
                    "stream=width,height:frame=pts_time,best_effort_timestamp_time",
                    "-of",
                    "json",
                ])
                .arg(file),
            file,
        )?;
        let probe: serde_json::Value =
            serde_json::from_slice(&probe).map_err(|source| DataError::Json {
                path: file.to_path_buf(),
                source,
            })?;
        let stream = &probe["streams"][0];
        let (width, height) = match (stream["width"].as_u64(), stream["height"].as_u64()) {
            (Some(w), Some(h)) => (w as u32, h as u32),
            _ => {
                return Err(DataError::invalid(
                    file,
                    "video",
                    "ffprobe finds no video stream",
                ));
            }
        };
        let size = ImageSize::new(width, height).map_err(|_| {
            DataError::invalid(
                file,
                "video",
                format!("ffprobe reads a {width}x{height} video stream: the file is damaged or truncated"),
            )
        })?;
        let pts: Vec<f64> = probe["frames"]
            .as_array()
            .map(|frames| {
                frames
                    .iter()
                    .filter_map(|f| {
                        let t = f
                            .get("pts_time")
                            .or_else(|| f.get("best_effort_timestamp_time"))?;
                        t.as_str()?.parse::<f64>().ok()
                    })
                    .collect()
            })
            .unwrap_or_default();
        let frames = run(
            Command::new("ffmpeg")
                .args(["-v", "error", "-nostdin", "-i"])
                .arg(file)
                .args([
                    "-map",
                    "0:v:0",
                    "-fps_mode",
                    "passthrough",
                    "-f",
                    "rawvideo",
                    "-pix_fmt",
                    "rgb24",
                    "-",
                ]),
            file,
        )?;
        let frame_bytes = width as usize * height as usize * 3;
        if frames.len() % frame_bytes != 0 || frames.len() / frame_bytes != pts.len() {
            return Err(DataError::invalid(
                file,
                "video",
                format!(
                    "ffmpeg decoded {} bytes ({:.2} frames of {width}x{height}) but ffprobe lists {} frame times: the file is damaged or truncated",
                    frames.len(),
                    frames.len() as f64 / frame_bytes as f64,
                    pts.len()
                ),
            ));
        }
        if pts.windows(2).any(|w| w[1] <= w[0]) {
            return Err(DataError::invalid(
                file,
                "video",
                "frame times are not increasing",
            ));
        }
        Ok(DecodedVideo { size, pts, frames })
    }

    /// The frame presented at `timestamp` (within [`TOLERANCE_S`]).
    pub fn frame_at(&self, timestamp: f64) -> std::result::Result<Image, String> {
        let i = self.pts.partition_point(|&t| t < timestamp);
        let nearest = [i.checked_sub(1), (i < self.pts.len()).then_some(i)]
            .into_iter()
            .flatten()
            .min_by(|&a, &b| {
                (self.pts[a] - timestamp)
                    .abs()
                    .total_cmp(&(self.pts[b] - timestamp).abs())
            })
            .ok_or("the video has no frames")?;
        let gap = (self.pts[nearest] - timestamp).abs();
        if gap.is_nan() || gap >= TOLERANCE_S {
            return Err(format!(
                "no frame within {TOLERANCE_S} s of t = {timestamp:.6} s (nearest at {:.6} s)",
                self.pts[nearest]
            ));
        }
        let n = self.size.width as usize * self.size.height as usize * 3;
        Image::new(
            self.size,
            self.frames[nearest * n..(nearest + 1) * n].to_vec(),
        )
        .map_err(|e| e.to_string())
    }
}

/// Decoded videos by file, each decoded once.
#[derive(Debug, Default, Clone)]
pub struct VideoCache {
    files: HashMap<PathBuf, Arc<DecodedVideo>>,
}

impl VideoCache {
    pub fn get(&mut self, file: &Path) -> Result<Arc<DecodedVideo>> {
        if let Some(v) = self.files.get(file) {
            return Ok(v.clone());
        }
        let video = Arc::new(DecodedVideo::decode(file)?);
        self.files.insert(file.to_path_buf(), video.clone());
        Ok(video)
    }
}

/// Runs `command`, returning its stdout; a missing program or a failure is an error that
/// says what to install or what ffmpeg said.
fn run(command: &mut Command, file: &Path) -> Result<Vec<u8>> {
    let program = command.get_program().to_string_lossy().into_owned();
    let output = command
        .stdin(Stdio::null())
        .output()
        .map_err(|e| {
            DataError::invalid(
                file,
                "video",
                format!("cannot run `{program}` ({e}): video features need ffmpeg on the PATH (Debian: apt-get install ffmpeg)"),
            )
        })?;
    if !output.status.success() {
        return Err(DataError::invalid(
            file,
            "video",
            format!(
                "`{program}` failed ({}): {}",
                output.status,
                String::from_utf8_lossy(&output.stderr).trim()
            ),
        ));
    }
    Ok(output.stdout)
}
