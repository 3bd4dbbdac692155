//! `vlia dataset view`: one episode of a LeRobot dataset as a Rerun recording, to scrub
//! through: every camera, the recorded gaze over its camera, the state and action
//! dimensions as time series, and the episode's task.

use std::path::{Path, PathBuf};

use vlia_core::data_sources::GazeConvention;
use vlia_core::output_path::check_output_file;
use vlia_data::lerobot::LeRobotDataset;

/// What to view and where the recording goes.
#[cfg_attr(not(feature = "rerun"), allow(dead_code))]
pub struct ViewRequest<'a> {
    pub path: &'a Path,
    pub episode: usize,
    /// Default: `<dataset folder>-episode-<K>.rrd` in the current folder.
    pub out: Option<PathBuf>,
    pub gaze_key: Option<&'a str>,
    pub gaze_convention: GazeConvention,
    pub force: bool,
}

pub fn run(request: &ViewRequest<'_>) -> Result<(), String> {
    if !vlia_eval::recording::ENABLED {
        return Err(vlia_eval::recording::not_built("vlia dataset view").to_string());
    }
    let path = request.path;
    let out = request.out.clone().unwrap_or_else(|| {
        let name = path
            .file_name()
            .map_or_else(|| "dataset".into(), |n| n.to_string_lossy().into_owned());
        PathBuf::from(format!("{name}-episode-{}.rrd", request.episode))
    });
    check_output_file(&out, "--out", &[path], request.force).map_err(|e| e.to_string())?;
    if !path.join("meta/info.json").is_file() {
        return Err(format!(
            "{}: not a LeRobot dataset (no meta/info.json); `vlia dataset view` records LeRobot v2.1 / v3.0 datasets (GazeVLA HDF5 clips: `vlia dataset info` describes them)",
            path.display()
        ));
    }
    let dataset = LeRobotDataset::open(path).map_err(|e| e.to_string())?;
    let episode = dataset.episodes.get(request.episode).ok_or_else(|| {
        format!(
            "--episode {}: the dataset has episodes 0 to {}",
            request.episode,
            dataset.episodes.len().saturating_sub(1)
        )
    })?;
    let written = record(&dataset, episode, request, &out)?;
    println!(
        "recording: {} (episode {}, {} frames; open it with `rerun {}`)",
        written.display(),
        request.episode,
        episode.length,
        written.display()
    );
    Ok(())
}

#[cfg(not(feature = "rerun"))]
fn record(
    _dataset: &LeRobotDataset,
    _episode: &vlia_data::lerobot::dataset::EpisodeMeta,
    _request: &ViewRequest<'_>,
    _out: &Path,
) -> Result<PathBuf, String> {
    Err(vlia_eval::recording::not_built("vlia dataset view").to_string())
}

#[cfg(feature = "rerun")]
/// A feature's per-dimension names as LeRobot stores them (a list, or a dict holding
/// one list), else `0`, `1`, ...
fn dimension_names(feature: &vlia_data::lerobot::info::Feature, width: usize) -> Vec<String> {
    let list = match &feature.names {
        serde_json::Value::Array(a) => Some(a.clone()),
        serde_json::Value::Object(m) if m.len() == 1 => {
            m.values().next().and_then(|v| v.as_array().cloned())
        }
        _ => None,
    };
    let names: Vec<String> = list
        .unwrap_or_default()
        .iter()
        .filter_map(|v| v.as_str().map(str::to_string))
        .collect();
    if names.len() == width {
        names
    } else {
        (0..width).map(|i| i.to_string()).collect()
    }
}

#[cfg(feature = "rerun")]
fn record(
    dataset: &LeRobotDataset,
    episode: &vlia_data::lerobot::dataset::EpisodeMeta,
    request: &ViewRequest<'_>,
    out: &Path,
) -> Result<PathBuf, String> {
    use vlia_core::data_sources::{DEFAULT_ACTION_KEY, DEFAULT_STATE_KEY, GazeOrder};
    use vlia_data::lerobot::camera::Camera;
    use vlia_data::lerobot::source::{checked_vectors, gaze_labels};
    use vlia_data::lerobot::writer::GAZE_KEY;
    use vlia_eval::recording::Recording;
    use vlia_eval::video::overlay;

    let info = &dataset.info;
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let mut cameras = Vec::new();
    for (key, feature) in &info.features {
        if feature.is_camera() {
            cameras.push(Camera::open(dataset, key).map_err(|e| err(&e))?);
        }
    }
    // State and action as training reads them (checked rows).
    let mut series = Vec::new();
    for (key, label) in [(DEFAULT_STATE_KEY, "state"), (DEFAULT_ACTION_KEY, "action")] {
        let Some(feature) = info.features.get(key) else {
            continue;
        };
        let width = feature
            .width()
            .ok_or_else(|| format!("{}: `{key}` is not a vector", request.path.display()))?;
        let values = checked_vectors(dataset, key, width).map_err(|e| err(&e))?;
        series.push((label, dimension_names(feature, width), width, values));
    }
    let gaze_key = request
        .gaze_key
        .or(info.features.contains_key(GAZE_KEY).then_some(GAZE_KEY));
    let gaze = match (gaze_key, cameras.first()) {
        (Some(key), Some(camera)) => Some((
            camera.key().to_string(),
            gaze_labels(
                dataset,
                key,
                request.gaze_convention,
                GazeOrder::Xy,
                camera.size(),
            )
            .map_err(|e| err(&e))?,
        )),
        _ => None,
    };
    let recording = Recording::create(out, "vlia dataset view").map_err(|e| err(&e))?;
    recording
        .text(
            "task",
            &format!(
                "{}\n\n{} episode {} of {}, {} frames at {} fps",
                episode.tasks.join("; "),
                request.path.display(),
                request.episode,
                dataset.episodes.len(),
                episode.length,
                info.fps
            ),
        )
        .map_err(|e| err(&e))?;
    let bar = indicatif::ProgressBar::new(episode.length as u64);
    for frame in 0..episode.length {
        recording.at(frame);
        let row = episode.first_row + frame;
        for camera in &mut cameras {
            let image = camera.frame(episode.index, frame).map_err(|e| err(&e))?;
            recording
                .image(&format!("camera/{}", camera.key()), &image)
                .map_err(|e| err(&e))?;
        }
        if let Some((camera, labels)) = &gaze {
            let label = labels[row];
            recording
                .point(
                    &format!("camera/{camera}/gaze/recorded"),
                    label.valid.then_some(label.point),
                    overlay::INTENTION,
                )
                .map_err(|e| err(&e))?;
        }
        for (label, names, width, values) in &series {
            recording
                .scalars(label, names, &values[row * width..(row + 1) * width])
                .map_err(|e| err(&e))?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    recording.finish().map_err(|e| err(&e))
}
