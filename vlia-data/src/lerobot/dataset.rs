//! A LeRobot dataset's layout, v2.1 or v3.0: info, tasks, episodes and the frame tables,
//! checked against each other (totals, episode lengths, contiguous episodes) when opened.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::info::{CodebaseVersion, INFO_PATH, Info};
use super::table::ParquetTable;
use super::template::{Arg, fill};
use crate::error::{DataError, Result};

/// Where one episode's frames of one video feature are.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoSpan {
    pub file: PathBuf,
    /// The episode's first frame's time in `file` (v3.0 concatenates episodes).
    pub from_timestamp: f64,
}

/// One episode as the metadata describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeMeta {
    pub index: usize,
    pub length: usize,
    /// Its first row in the concatenated frame tables.
    pub first_row: usize,
    pub tasks: Vec<String>,
    /// Per video feature.
    pub videos: BTreeMap<String, VideoSpan>,
}

/// (episode, frame) of row `row` of the frame tables, given the episodes in row order.
pub fn locate_row(episodes: &[EpisodeMeta], row: usize) -> (usize, usize) {
    let e = episodes.partition_point(|e| e.first_row + e.length <= row);
    (e, row - episodes.get(e).map_or(0, |e| e.first_row))
}

/// An opened dataset. Frame columns are read on request with [`LeRobotDataset::column`].
#[derive(Debug)]
pub struct LeRobotDataset {
    pub root: PathBuf,
    pub info: Info,
    pub version: CodebaseVersion,
    /// Task strings by `task_index`.
    pub tasks: Vec<String>,
    pub episodes: Vec<EpisodeMeta>,
    /// The frame tables in row order.
    tables: Vec<ParquetTable>,
}

#[derive(Deserialize)]
struct TaskLine {
    task_index: usize,
    task: String,
}

#[derive(Deserialize)]
struct EpisodeLine {
    episode_index: usize,
    #[serde(default)]
    tasks: Vec<String>,
    length: usize,
}

impl LeRobotDataset {
    /// Opens the dataset at `root` (the folder holding `meta/info.json`).
    pub fn open(root: &Path) -> Result<Self> {
        if !root.join(INFO_PATH).is_file() {
            return Err(DataError::invalid(
                root,
                "dataset root",
                format!("no {INFO_PATH}: not a LeRobot dataset (give the folder that holds meta/)"),
            ));
        }
        let (info, version) = Info::load(root)?;
        let (tasks, mut episodes) = match version {
            CodebaseVersion::V30 => (read_tasks_v30(root)?, read_episodes_v30(root, &info)?),
            CodebaseVersion::V21 => (read_tasks_v21(root)?, read_episodes_v21(root, &info)?),
        };
        let table_paths: Vec<PathBuf> = match version {
            CodebaseVersion::V30 => sorted_glob(&root.join("data"), "parquet")?,
            CodebaseVersion::V21 => episodes
                .iter()
                .map(|e| episode_path(root, &info, &info.data_path, e.index, None))
                .collect::<Result<_>>()?,
        };
        let tables = table_paths
            .iter()
            .map(|p| ParquetTable::read(p))
            .collect::<Result<Vec<_>>>()?;
        let mut dataset = LeRobotDataset {
            root: root.to_path_buf(),
            info,
            version,
            tasks,
            episodes: Vec::new(),
            tables,
        };
        dataset.check_frames(&mut episodes)?;
        dataset.episodes = episodes;
        Ok(dataset)
    }

    /// Number of frames over all episodes.
    pub fn frames(&self) -> usize {
        self.tables.iter().map(ParquetTable::rows).sum()
    }

    /// A column over every frame table, in row order, by a getter of [`ParquetTable`].
    pub fn column<T>(&self, read: impl Fn(&ParquetTable) -> Result<Vec<T>>) -> Result<Vec<T>> {
        let mut out = Vec::with_capacity(self.frames());
        for table in &self.tables {
            out.extend(read(table)?);
        }
        Ok(out)
    }

    /// Whether the frame tables have a column `key`.
    pub fn has_column(&self, key: &str) -> bool {
        self.tables.first().is_some_and(|t| t.has(key))
    }

    fn info_path(&self) -> PathBuf {
        self.root.join(INFO_PATH)
    }

    /// Totals, and each episode's rows: contiguous, in order, as long as its metadata says.
    fn check_frames(&self, episodes: &mut [EpisodeMeta]) -> Result<()> {
        let frames = self.frames();
        if frames != self.info.total_frames {
            return Err(DataError::invalid(
                &self.info_path(),
                "total_frames",
                format!(
                    "says {} frames, the data files hold {frames}",
                    self.info.total_frames
                ),
            ));
        }
        if episodes.len() != self.info.total_episodes {
            return Err(DataError::invalid(
                &self.info_path(),
                "total_episodes",
                format!(
                    "says {} episodes, the episode metadata lists {}",
                    self.info.total_episodes,
                    episodes.len()
                ),
            ));
        }
        let episode_of_row = self.column(|t| t.i64_scalars("episode_index"))?;
        let frame_of_row = self.column(|t| t.i64_scalars("frame_index"))?;
        let task_of_row = self.column(|t| t.i64_scalars("task_index"))?;
        let mut row = 0;
        for e in episodes.iter_mut() {
            e.first_row = row;
            for frame in 0..e.length {
                let at = row + frame;
                let bad = |what: &str, got: i64, want: usize| {
                    DataError::invalid(
                        &self.root.join("data"),
                        format!("episode {}, frame {frame} (row {at})", e.index),
                        format!(
                            "{what} is {got}, expected {want}: episodes must be stored whole and in order"
                        ),
                    )
                };
                let got = *episode_of_row
                    .get(at)
                    .ok_or_else(|| bad("the row", -1, at))?;
                if got != e.index as i64 {
                    return Err(bad("episode_index", got, e.index));
                }
                if frame_of_row[at] != frame as i64 {
                    return Err(bad("frame_index", frame_of_row[at], frame));
                }
                let task = task_of_row[at];
                if task < 0 || task as usize >= self.tasks.len() {
                    return Err(DataError::invalid(
                        &self.root.join("data"),
                        format!("episode {}, frame {frame}", e.index),
                        format!("task_index {task} is not in the {} tasks", self.tasks.len()),
                    ));
                }
            }
            row += e.length;
        }
        if row != frames {
            return Err(DataError::invalid(
                &self.root.join("meta"),
                "episodes",
                format!(
                    "the episodes' lengths sum to {row} frames, the data files hold {frames}: the frames past the episodes would be dropped"
                ),
            ));
        }
        if self.info.total_tasks != self.tasks.len() {
            return Err(DataError::invalid(
                &self.info_path(),
                "total_tasks",
                format!(
                    "says {} tasks, the task metadata lists {}",
                    self.info.total_tasks,
                    self.tasks.len()
                ),
            ));
        }
        Ok(())
    }
}

/// Every `*.<ext>` file one folder below `dir` (`dir/chunk-000/file-000.parquet`), sorted
/// by path, as LeRobot globs them.
fn sorted_glob(dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let chunks = std::fs::read_dir(dir).map_err(DataError::io(dir))?;
    for chunk in chunks {
        let chunk = chunk.map_err(DataError::io(dir))?.path();
        if !chunk.is_dir() {
            continue;
        }
        for file in std::fs::read_dir(&chunk).map_err(DataError::io(&chunk))? {
            let file = file.map_err(DataError::io(&chunk))?.path();
            if file.extension().is_some_and(|e| e == ext) {
                out.push(file);
            }
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(DataError::invalid(
            dir,
            "files",
            format!("no */*.{ext} files"),
        ));
    }
    Ok(out)
}

/// A v2.1 per-episode path from one of info.json's templates.
fn episode_path(
    root: &Path,
    info: &Info,
    template: &str,
    episode: usize,
    video_key: Option<&str>,
) -> Result<PathBuf> {
    let mut args = vec![
        ("episode_chunk", Arg::Int(episode / info.chunks_size.max(1))),
        ("episode_index", Arg::Int(episode)),
    ];
    if let Some(key) = video_key {
        args.push(("video_key", Arg::Text(key)));
    }
    Ok(root.join(fill(template, &args, &root.join(INFO_PATH))?))
}

/// info.json's `video_path`, which video features need.
fn video_template<'a>(root: &Path, info: &'a Info) -> Result<&'a str> {
    info.video_path.as_deref().ok_or_else(|| {
        DataError::invalid(
            &root.join(INFO_PATH),
            "video_path",
            "video features need a video_path template",
        )
    })
}

fn video_keys(info: &Info) -> Vec<String> {
    info.features
        .iter()
        .filter(|(_, f)| f.dtype == "video")
        .map(|(k, _)| k.clone())
        .collect()
}

fn read_tasks_v30(root: &Path) -> Result<Vec<String>> {
    let path = root.join("meta/tasks.parquet");
    let table = ParquetTable::read(&path)?;
    let indices = table.i64_scalars("task_index")?;
    // pandas writes the index (the task string) as `task`, or unnamed as
    // `__index_level_0__` (lerobot 0.4).
    let key = ["task", "__index_level_0__"]
        .into_iter()
        .find(|k| table.has(k))
        .ok_or_else(|| {
            DataError::invalid(&path, "columns", "no `task` column (the task strings)")
        })?;
    order_tasks(&path, indices, table.strings(key)?)
}

fn read_tasks_v21(root: &Path) -> Result<Vec<String>> {
    let path = root.join("meta/tasks.jsonl");
    let lines: Vec<TaskLine> = read_jsonl(&path)?;
    let (indices, tasks) = lines
        .into_iter()
        .map(|l| (l.task_index as i64, l.task))
        .unzip();
    order_tasks(&path, indices, tasks)
}

/// Tasks by index; the indices must be 0..n.
fn order_tasks(path: &Path, indices: Vec<i64>, tasks: Vec<String>) -> Result<Vec<String>> {
    let mut ordered = vec![None; tasks.len()];
    for (i, task) in indices.into_iter().zip(tasks) {
        let slot = usize::try_from(i).ok().and_then(|i| ordered.get_mut(i));
        match slot {
            Some(slot @ None) => *slot = Some(task),
            _ => {
                return Err(DataError::invalid(
                    path,
                    "task_index",
                    format!("task_index {i} is repeated or outside 0..{}", ordered.len()),
                ));
            }
        }
    }
    Ok(ordered.into_iter().flatten().collect())
}

fn read_episodes_v30(root: &Path, info: &Info) -> Result<Vec<EpisodeMeta>> {
    let mut episodes = Vec::new();
    let videos = video_keys(info);
    for path in sorted_glob(&root.join("meta/episodes"), "parquet")? {
        let table = ParquetTable::read(&path)?;
        let index = table.i64_scalars("episode_index")?;
        let length = table.i64_scalars("length")?;
        let tasks = table.string_lists("tasks")?;
        let mut spans: Vec<BTreeMap<String, VideoSpan>> = vec![BTreeMap::new(); table.rows()];
        for key in &videos {
            let chunk = table.i64_scalars(&format!("videos/{key}/chunk_index"))?;
            let file = table.i64_scalars(&format!("videos/{key}/file_index"))?;
            let from = table.f64_scalars(&format!("videos/{key}/from_timestamp"))?;
            let template = video_template(root, info)?;
            for (r, span) in spans.iter_mut().enumerate() {
                let file = fill(
                    template,
                    &[
                        ("video_key", Arg::Text(key)),
                        (
                            "chunk_index",
                            Arg::Int(non_negative(&path, r, "chunk_index", chunk[r])?),
                        ),
                        (
                            "file_index",
                            Arg::Int(non_negative(&path, r, "file_index", file[r])?),
                        ),
                    ],
                    &root.join(INFO_PATH),
                )?;
                span.insert(
                    key.clone(),
                    VideoSpan {
                        file: root.join(file),
                        from_timestamp: from[r],
                    },
                );
            }
        }
        for (r, spans) in spans.into_iter().enumerate() {
            let count = |key: &str, value: i64| {
                usize::try_from(value).map_err(|_| {
                    DataError::invalid(
                        &path,
                        format!("row {r}"),
                        format!("{key} is {value}; it must be a non-negative count"),
                    )
                })
            };
            for (key, at) in videos.iter().filter_map(|k| spans.get(k).map(|s| (k, s))) {
                if !(at.from_timestamp.is_finite() && at.from_timestamp >= 0.0) {
                    return Err(DataError::invalid(
                        &path,
                        format!("row {r}"),
                        format!(
                            "videos/{key}/from_timestamp is {}; it must be a finite time in seconds",
                            at.from_timestamp
                        ),
                    ));
                }
            }
            episodes.push(EpisodeMeta {
                index: count("episode_index", index[r])?,
                length: count("length", length[r])?,
                first_row: 0,
                tasks: tasks[r].clone(),
                videos: spans,
            });
        }
    }
    check_episode_order(&root.join("meta/episodes"), &episodes)?;
    Ok(episodes)
}

fn read_episodes_v21(root: &Path, info: &Info) -> Result<Vec<EpisodeMeta>> {
    let path = root.join("meta/episodes.jsonl");
    let lines: Vec<EpisodeLine> = read_jsonl(&path)?;
    let videos = video_keys(info);
    let mut episodes = Vec::with_capacity(lines.len());
    for l in lines {
        let mut spans = BTreeMap::new();
        for key in &videos {
            let template = video_template(root, info)?;
            spans.insert(
                key.clone(),
                VideoSpan {
                    file: episode_path(root, info, template, l.episode_index, Some(key))?,
                    from_timestamp: 0.0,
                },
            );
        }
        episodes.push(EpisodeMeta {
            index: l.episode_index,
            length: l.length,
            first_row: 0,
            tasks: l.tasks,
            videos: spans,
        });
    }
    episodes.sort_by_key(|e| e.index);
    check_episode_order(&path, &episodes)?;
    Ok(episodes)
}

/// An index column's value as a count, refused (never clamped) when negative.
fn non_negative(path: &Path, row: usize, key: &str, value: i64) -> Result<usize> {
    usize::try_from(value).map_err(|_| {
        DataError::invalid(
            path,
            format!("row {row}"),
            format!("{key} is {value}; it must be non-negative"),
        )
    })
}

/// Episodes must be numbered 0..n in order, as LeRobot indexes them by position.
fn check_episode_order(path: &Path, episodes: &[EpisodeMeta]) -> Result<()> {
    match episodes.iter().enumerate().find(|(i, e)| e.index != *i) {
        Some((i, e)) => Err(DataError::invalid(
            path,
            "episode_index",
            format!(
                "episode {i} in order is numbered {}: episodes must be 0..n in order",
                e.index
            ),
        )),
        None => Ok(()),
    }
}

fn read_jsonl<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>> {
    let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| {
            serde_json::from_str(l)
                .map_err(|e| DataError::invalid(path, format!("line {}", n + 1), e.to_string()))
        })
        .collect()
}
