//! MP4 files from RGB frames, encoded by Debian's `ffmpeg` program (H.264, yuv420p: the
//! format every browser and player opens). Like the video datasets' decoder, it runs the
//! program rather than linking libav*, which would need its headers at build time. The
//! file is written to a temporary and renamed into place, so a failed encode (a full
//! disk, a killed run) never leaves a truncated video under the final name.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::thread::JoinHandle;

use vlia_core::{Image, ImageSize};
use vlia_train::error::{Result, RunError};

/// Errors unless the `ffmpeg` program runs: checked before an evaluation that will
/// write videos, so a missing program is said before the work, not after it.
pub fn check_ffmpeg() -> Result<()> {
    match Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
    {
        Ok(s) if s.success() => Ok(()),
        Ok(s) => Err(RunError::Invalid(format!(
            "eval.videos needs the `ffmpeg` program, and `ffmpeg -version` exited with {s}: repair it (Debian: apt-get install ffmpeg) or set eval.videos = 0 (`vlia eval --videos 0`)"
        ))),
        Err(e) => Err(RunError::Invalid(format!(
            "eval.videos needs the `ffmpeg` program, which could not be started ({e}): install it (Debian: apt-get install ffmpeg) or set eval.videos = 0 (`vlia eval --videos 0`)"
        ))),
    }
}

/// An ffmpeg process being fed frames.
struct Encoding {
    child: Child,
    stdin: Option<ChildStdin>,
    /// Collects ffmpeg's messages while frames are written (a full pipe would block it).
    stderr: Option<JoinHandle<String>>,
}

impl Encoding {
    fn start(target: &Path, size: ImageSize, fps: f64) -> Result<Self> {
        let mut child = Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
            .args(["-s", &format!("{}x{}", size.width, size.height)])
            .args(["-framerate", &format!("{fps}"), "-i", "pipe:0"])
            .args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "20"])
            .args(["-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4"])
            .arg(target)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                RunError::Invalid(format!(
                    "rollout videos need the `ffmpeg` program, which could not be started ({e}): install it (Debian: apt-get install ffmpeg) or set eval.videos = 0 (`vlia eval --videos 0`)"
                ))
            })?;
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(|mut pipe| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = pipe.read_to_string(&mut text);
                text
            })
        });
        Ok(Encoding {
            child,
            stdin,
            stderr,
        })
    }

    /// Closes the input, waits for ffmpeg, and turns a failure into its message.
    fn finish(mut self, out: &Path, write_error: Option<std::io::Error>) -> Result<()> {
        drop(self.stdin.take());
        let status = self.child.wait();
        let messages = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        let fail = |what: String| RunError::File {
            path: out.to_path_buf(),
            message: format!(
                "cannot write the video: {what}{}",
                match messages.trim() {
                    "" => String::new(),
                    m => format!("; ffmpeg says: {m}"),
                }
            ),
        };
        match status {
            Err(e) => Err(fail(format!("ffmpeg did not finish ({e})"))),
            Ok(s) if !s.success() => Err(fail(format!("ffmpeg exited with {s}"))),
            Ok(_) => match write_error {
                Some(e) => Err(fail(format!("sending frames to ffmpeg failed ({e})"))),
                None => Ok(()),
            },
        }
    }
}

/// Encodes the `size` frames `frames` yields at `fps` into `target`, the file ffmpeg
/// creates; messages name `named`. Frames are streamed: an episode's video is never held
/// whole. Returns the number of frames.
fn encode(
    target: &Path,
    named: &Path,
    size: ImageSize,
    fps: f64,
    frames: impl Iterator<Item = Result<Image>>,
) -> Result<usize> {
    let bad = |message: String| RunError::File {
        path: named.to_path_buf(),
        message,
    };
    if !size.width.is_multiple_of(2) || !size.height.is_multiple_of(2) {
        return Err(bad(format!(
            "H.264 in yuv420p needs even frame sides, got {}x{}",
            size.width, size.height
        )));
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(bad(format!("the frame rate must be positive, got {fps}")));
    }
    let mut encoding = Encoding::start(target, size, fps)?;
    let (mut count, mut write_error, mut stopped) = (0, None, None);
    for frame in frames {
        // A frame that cannot be made stops the video; ffmpeg is still waited for below.
        let frame = match frame {
            Ok(f) if f.size() == size => f,
            Ok(f) => {
                stopped = Some(bad(format!(
                    "frame {count} is {}x{}, the video {}x{}: every frame has one size",
                    f.size().width,
                    f.size().height,
                    size.width,
                    size.height
                )));
                break;
            }
            Err(e) => {
                stopped = Some(e);
                break;
            }
        };
        match encoding.stdin.as_mut().map(|s| s.write_all(frame.data())) {
            Some(Ok(())) => count += 1,
            Some(Err(e)) => {
                write_error = Some(e);
                break;
            }
            None => break,
        }
    }
    if stopped.is_none() && count == 0 && write_error.is_none() {
        stopped = Some(bad("a video needs at least one frame".into()));
    }
    let finished = encoding.finish(named, write_error);
    match stopped {
        Some(e) => Err(e),
        None => finished.map(|()| count),
    }
}

/// Encodes `frames` straight into `target` (no temporary): for special targets such as
/// a device; files are written with [`write_mp4`].
pub fn encode_into(
    target: &Path,
    size: ImageSize,
    fps: f64,
    frames: impl Iterator<Item = Result<Image>>,
) -> Result<usize> {
    encode(target, target, size, fps, frames)
}

/// Writes the `size` frames `frames` yields as the MP4 `path`, atomically (parent
/// folders are created); returns the number of frames.
pub fn write_mp4(
    path: &Path,
    size: ImageSize,
    fps: f64,
    frames: impl Iterator<Item = Result<Image>>,
) -> Result<usize> {
    let mut count = 0;
    vlia_core::io::atomic_write_with(path, |tmp| {
        count = encode(tmp, path, size, fps, frames)?;
        Ok::<(), RunError>(())
    })?;
    Ok(count)
}

/// Frame count and size of an MP4, read back with `ffprobe` (for tests and checks).
pub fn probe_mp4(path: &Path) -> Result<(usize, ImageSize)> {
    let output = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-count_frames"])
        .args([
            "-show_entries",
            "stream=width,height,nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(path)
        .output()
        .map_err(|e| RunError::Invalid(format!("cannot start ffprobe: {e}")))?;
    let text = String::from_utf8_lossy(&output.stdout);
    let fields: Vec<u64> = text
        .trim()
        .split(',')
        .filter_map(|f| f.trim().parse().ok())
        .collect();
    match (output.status.success(), fields.as_slice()) {
        (true, [w, h, n]) => Ok((
            *n as usize,
            ImageSize::new(*w as u32, *h as u32).map_err(RunError::from)?,
        )),
        _ => Err(RunError::File {
            path: PathBuf::from(path),
            message: format!(
                "ffprobe cannot read the video: {}{}",
                text.trim(),
                String::from_utf8_lossy(&output.stderr).trim()
            ),
        }),
    }
}
