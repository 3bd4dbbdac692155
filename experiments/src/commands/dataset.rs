//! `vlia dataset export`: GazeWorld's demonstrations as LeRobot v3.0 datasets;
//! `vlia dataset info`: what a LeRobot dataset holds, with an optional preview sheet.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use vlia_core::data_sources::{
    DEFAULT_ACTION_KEY, DEFAULT_IMAGE_KEY, DEFAULT_STATE_KEY, DatasetFormat, DatasetSourceConfig,
    GazeConvention, GazeOrder,
};
use vlia_core::file_lock::{FileLock, LockError};
use vlia_core::gaze_filter::GazeFilterConfig;
use vlia_core::output_path::check_output_file;
use vlia_core::sample_source::{Role, SampleSource};
use vlia_core::{GazePoint, Image, LayoutKind, Registry, load_config};
use vlia_data::gazevla_hdf5::GazeVlaClipSource;
use vlia_data::lerobot::camera::Camera;
use vlia_data::lerobot::source::{GAZE_VALID_KEY, checked_vectors, gaze_labels};
use vlia_data::lerobot::writer::GAZE_KEY;
use vlia_data::lerobot::{ExportSpec, LeRobotDataset, write_v30};
use vlia_sim::preview::{contact_sheet, draw_cross, save_png, upscale};
use vlia_sim::world::GazeWorld;
use vlia_train::config::ExperimentConfig;

/// The export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// LeRobot v3.0, images embedded as PNG.
    #[value(name = "lerobot-v3")]
    LeRobotV3,
}

/// The datasets an export writes, one per training role: (folder, role).
const EXPORTED: [(&str, Role); 3] = [
    ("human_wild", Role::PretrainHuman),
    ("human_on_task", Role::PosttrainHuman),
    ("robot", Role::Robot),
];

/// `<out>` with `suffix` appended to its last component, beside it.
fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    out.with_file_name(name)
}

/// Writes the export whole into `<out>.partial`, under a lock that keeps a second export
/// to the same `--out` out, and renames it into place when complete: an interrupted or
/// failed export (a full disk) leaves no `<out>`, and a rerun starts clean.
pub fn export(
    registry: &Registry,
    config_path: &Path,
    out: &Path,
    format: ExportFormat,
    force: bool,
) -> Result<(), String> {
    let ExportFormat::LeRobotV3 = format;
    let config: ExperimentConfig = load_config(config_path, registry).map_err(|e| e.to_string())?;
    if out.file_name().is_none() {
        return Err(format!("--out {}: name a folder", out.display()));
    }
    let exists = |out: &Path| -> Result<bool, String> {
        match std::fs::symlink_metadata(out) {
            Ok(meta) if meta.is_dir() => Ok(true),
            Ok(_) => Err(format!(
                "--out {}: exists and is not a folder; an export writes a folder",
                out.display()
            )),
            Err(_) => Ok(false),
        }
    };
    let refuse_existing = |out: &Path| {
        format!(
            "--out {}: already exists; pass --force to replace it once the new export is complete, or choose another folder",
            out.display()
        )
    };
    if exists(out)? && !force {
        return Err(refuse_existing(out));
    }
    let lock_path = sibling(out, ".lock");
    let _lock = FileLock::acquire(&lock_path).map_err(|e| match e {
        LockError::Held { holder } => format!(
            "--out {}: another export to this folder is running{}; wait for it or choose another folder",
            out.display(),
            holder.map_or(String::new(), |pid| format!(" (process {pid})"))
        ),
        LockError::Io(e) => e.to_string(),
    })?;
    // Again under the lock: an export that held it may have just finished.
    if exists(out)? && !force {
        return Err(refuse_existing(out));
    }
    // Whatever is in the staging folder was left by an export that no longer runs.
    let staging = sibling(out, ".partial");
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| format!("{}: {e}", staging.display()))?;
    }
    let written = write_export(registry, &config, &staging);
    let written = match written {
        Ok(w) => w,
        Err(e) => {
            // Best effort: a full disk may refuse even this, and the next run removes it.
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    if exists(out)? {
        let replaced = sibling(out, ".replaced");
        let _ = std::fs::remove_dir_all(&replaced);
        std::fs::rename(out, &replaced).map_err(|e| format!("{}: {e}", out.display()))?;
        std::fs::rename(&staging, out).map_err(|e| format!("{}: {e}", out.display()))?;
        std::fs::remove_dir_all(&replaced).map_err(|e| format!("{}: {e}", replaced.display()))?;
    } else {
        std::fs::rename(&staging, out).map_err(|e| format!("{}: {e}", out.display()))?;
    }
    println!(
        "exported to {} in {:.1} s. To train on it, add to the config:",
        out.display(),
        written.seconds
    );
    for (folder, role, embodiment, gaze) in written.datasets {
        println!(
            "\n[data.sources.{}]\npath = \"{}\"\nembodiment = \"{}\"{}",
            role.as_str(),
            out.join(folder).display(),
            embodiment.name(),
            if gaze {
                format!("\ngaze_key = \"{GAZE_KEY}\"\ngaze_convention = \"centered\"")
            } else {
                String::new()
            }
        );
    }
    Ok(())
}

/// What [`write_export`] wrote: (folder, role, embodiment, with gaze) per dataset.
struct Written {
    datasets: Vec<(&'static str, Role, Arc<dyn vlia_core::Embodiment>, bool)>,
    seconds: f64,
}

fn write_export(
    registry: &Registry,
    config: &ExperimentConfig,
    out: &Path,
) -> Result<Written, String> {
    let started = Instant::now();
    let world_config = &config.world;
    let total = world_config.demonstrations();
    let generating = bar(total as u64, "generating")?;
    let world = GazeWorld::generate(world_config, |done, _| generating.set_position(done as u64))
        .map_err(|e| e.to_string())?;
    generating.finish_and_clear();
    let human_fps = world
        .on_task
        .iter()
        .chain(&world.wild)
        .map(|c| c.clip.fps)
        .next()
        .unwrap_or(30.0);
    let robot_fps = GazeWorld::closed_loop(world_config).sim.fps;
    // Zero padding: its inverse (the first 14 values) is exact, so the native ALOHA
    // vectors are written unchanged whatever layout the run trains in.
    let aloha = registry
        .build(vlia_embodiments::aloha::NAME, LayoutKind::ZeroPad)
        .map_err(|e| e.to_string())?;
    let hands = registry
        .build(vlia_embodiments::human_hands::NAME, LayoutKind::ZeroPad)
        .map_err(|e| e.to_string())?;
    let mut sources = world.into_sources(aloha.clone());
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut written = Vec::new();
    for (folder, role) in EXPORTED {
        let (embodiment, fps, gaze) = match role {
            Role::Robot => (&aloha, robot_fps, false),
            Role::PretrainHuman | Role::PosttrainHuman => (&hands, human_fps, true),
        };
        let source = sources.get_mut(role);
        if source.episode_lengths().is_empty() {
            println!("{folder}: no episodes in [world], not written");
            continue;
        }
        let spec = ExportSpec {
            fps: fps.round() as u32,
            embodiment: embodiment.as_ref(),
            robot_type: Some(embodiment.name().to_string()),
            image_key: DEFAULT_IMAGE_KEY,
            with_gaze: gaze,
        };
        let episodes = source.episode_lengths().len();
        let writing = bar(episodes as u64, folder)?;
        let summary = write_v30(source, &spec, &out.join(folder), &mut |done, _| {
            writing.set_position(done as u64)
        })
        .map_err(|e| e.to_string())?;
        writing.finish_and_clear();
        println!(
            "{folder}: {} episodes, {} frames, {} tasks, {} data file(s) at {} fps",
            summary.episodes, summary.frames, summary.tasks, summary.data_files, spec.fps
        );
        written.push((folder, role, Arc::clone(embodiment), gaze));
    }
    Ok(Written {
        datasets: written,
        seconds: started.elapsed().as_secs_f64(),
    })
}

fn bar(len: u64, what: &str) -> Result<ProgressBar, String> {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{what:>14} {{bar:40}} {{pos}}/{{len}} [{{elapsed_precise}}]"
        ))
        .map_err(|e| e.to_string())?,
    );
    Ok(bar)
}

/// Tiles of the preview sheet, and their upscaling.
const PREVIEW_TILES: usize = 12;
const PREVIEW_SCALE: u32 = 4;

/// A frame of the preview sheet, upscaled, with the gaze (pixels of `image`) as a red cross.
fn preview_tile(image: &Image, gaze: Option<GazePoint>) -> Image {
    let mut tile = upscale(image, PREVIEW_SCALE);
    if let Some(p) = gaze {
        let s = PREVIEW_SCALE as f32;
        draw_cross(
            &mut tile,
            GazePoint::new(p.x * s, p.y * s),
            3.0 * s,
            [255, 40, 40],
        );
    }
    tile
}

pub fn info(
    path: &Path,
    preview: Option<&Path>,
    force: bool,
    image_key: Option<&str>,
    gaze_key: Option<&str>,
    gaze_convention: GazeConvention,
) -> Result<(), String> {
    if let Some(preview) = preview {
        check_output_file(preview, "--preview", &[path], force).map_err(|e| e.to_string())?;
    }
    let is_hdf5 = |p: &Path| p.extension().is_some_and(|e| e == "hdf5" || e == "h5");
    let hdf5_folder = path.is_dir()
        && !path.join("meta/info.json").exists()
        && std::fs::read_dir(path)
            .map_err(|e| format!("{}: {e}", path.display()))?
            .any(|e| e.is_ok_and(|e| is_hdf5(&e.path())));
    if is_hdf5(path) || hdf5_folder {
        return hdf5_info(path, preview);
    }
    let dataset = LeRobotDataset::open(path).map_err(|e| e.to_string())?;
    let info = &dataset.info;
    println!("{}", path.display());
    println!(
        "  format    LeRobot {} (codebase_version \"{}\"), robot_type {}",
        dataset.version.as_str(),
        info.codebase_version,
        info.robot_type.as_deref().unwrap_or("-")
    );
    println!("  fps       {}", info.fps);
    println!("  episodes  {}", dataset.episodes.len());
    println!("  frames    {}", dataset.frames());
    println!("  features");
    let width = info.features.keys().map(String::len).max().unwrap_or(0);
    for (key, f) in &info.features {
        println!("    {key:<width$}  {:<8} {:?}", f.dtype, f.shape);
    }
    println!("  tasks     {}", dataset.tasks.len());
    for (i, t) in dataset.tasks.iter().enumerate().take(10) {
        println!("    {i:>4}  {t}");
    }
    if dataset.tasks.len() > 10 {
        println!("    ... and {} more", dataset.tasks.len() - 10);
    }
    // State and action as training reads them (finite, within range, every row).
    let vectors: Vec<&str> = [DEFAULT_STATE_KEY, DEFAULT_ACTION_KEY]
        .into_iter()
        .filter(|k| info.features.contains_key(*k))
        .collect();
    for key in &vectors {
        let width = info
            .feature(path, key)
            .map_err(|e| e.to_string())?
            .width()
            .ok_or_else(|| format!("{}: `{key}` is not a vector", path.display()))?;
        checked_vectors(&dataset, key, width).map_err(|e| e.to_string())?;
    }
    if !vectors.is_empty() {
        println!(
            "  values    `{}`: every row finite and within ±{:e}, as training checks",
            vectors.join("`, `"),
            vlia_core::error::MAX_ABS_VALUE
        );
    }
    let stats = path.join("meta/stats.json");
    if stats.is_file() {
        let lines = vlia_data::lerobot::stats::describe(&stats).map_err(|e| e.to_string())?;
        println!(
            "  stats     meta/stats.json (data.norm_stats = \"{}\" uses it)",
            stats.display()
        );
        for line in lines {
            // LeRobot's bookkeeping columns have statistics too; they are not normalised.
            let bookkeeping = [
                "episode_index",
                "frame_index",
                "index",
                "task_index",
                "timestamp",
            ];
            if !bookkeeping
                .iter()
                .any(|k| line.starts_with(&format!("{k}:")))
            {
                println!("    {line}");
            }
        }
    } else {
        println!("  stats     no meta/stats.json (training recomputes the statistics)");
    }
    let gaze_key = gaze_key.map(str::to_string).or_else(|| {
        info.features
            .contains_key(GAZE_KEY)
            .then(|| GAZE_KEY.to_string())
    });
    let camera_key = match image_key {
        Some(k) => Some(k.to_string()),
        None => info
            .features
            .iter()
            .find(|(_, f)| f.is_camera())
            .map(|(k, _)| k.clone()),
    };
    let camera = camera_key
        .as_deref()
        .map(|key| Camera::open(&dataset, key))
        .transpose()
        .map_err(|e| e.to_string())?;
    // The labels as training converts and checks them: a dataset `train` would refuse
    // is refused here too.
    let gaze = match (&gaze_key, &camera) {
        (Some(key), Some(camera)) => {
            let labels = gaze_labels(&dataset, key, gaze_convention, GazeOrder::Xy, camera.size())
                .map_err(|e| e.to_string())?;
            let flagged = dataset.has_column(GAZE_VALID_KEY);
            let valid = labels.iter().filter(|l| l.valid).count();
            println!(
                "  gaze      `{key}` ({} convention, in pixels of `{}`): {valid} of {} frames valid{}",
                gaze_convention.as_str(),
                camera.key(),
                labels.len(),
                if flagged {
                    format!(" (`{GAZE_VALID_KEY}`)")
                } else {
                    String::new()
                }
            );
            Some(labels)
        }
        (Some(key), None) => {
            println!("  gaze      `{key}`, but no camera feature to place it in");
            None
        }
        (None, _) => {
            println!("  gaze      none (no `{GAZE_KEY}` feature; name one with --gaze-key)");
            None
        }
    };
    let Some(preview) = preview else {
        return Ok(());
    };
    let mut camera = camera.ok_or("the dataset has no camera feature to preview")?;
    let key = camera.key().to_string();
    let frames: Vec<(usize, usize)> = dataset
        .episodes
        .iter()
        .flat_map(|e| (0..e.length).map(move |f| (e.index, f)))
        .collect();
    let step = (frames.len() / PREVIEW_TILES).max(1);
    let mut tiles = Vec::new();
    for &(episode, frame) in frames.iter().step_by(step).take(PREVIEW_TILES) {
        let image = camera.frame(episode, frame).map_err(|e| e.to_string())?;
        let row = dataset.episodes[episode].first_row + frame;
        let point = gaze
            .as_ref()
            .map(|g| g[row])
            .filter(|l| l.valid)
            .map(|l| l.point);
        let tile = preview_tile(&image, point);
        tiles.push(tile);
    }
    let sheet = contact_sheet(&tiles, 4).map_err(|e| e.to_string())?;
    save_png(&sheet, preview).map_err(|e| e.to_string())?;
    println!(
        "  preview   {} ({} frames of `{key}`, gaze as a red cross)",
        preview.display(),
        tiles.len()
    );
    Ok(())
}

/// `dataset info` for GazeVLA HDF5 clips, converted as training reads them (30 fps, the
/// default gaze filter).
fn hdf5_info(path: &Path, preview: Option<&Path>) -> Result<(), String> {
    let config = DatasetSourceConfig {
        format: DatasetFormat::GazevlaHdf5,
        ..DatasetSourceConfig::new(path, vlia_embodiments::human_hands::NAME)
    };
    let fps = vlia_core::gaze_resample::DEFAULT_FPS;
    let mut source = GazeVlaClipSource::open(&config, fps, &GazeFilterConfig::default())
        .map_err(|e| e.to_string())?;
    let lengths = source.episode_lengths();
    let size = source.image_size();
    println!("{}", path.display());
    println!("  format    GazeVLA HDF5 clips (lichy2004/GazeVLA-Data layout), read at {fps} fps");
    println!("  clips     {}", lengths.len());
    println!("  frames    {}", lengths.iter().sum::<usize>());
    println!("  images    {}x{} JPEG", size.width, size.height);
    let (mut tasks, mut valid, mut hands) = (Vec::new(), 0, [0usize; 2]);
    let mut tiles = Vec::new();
    let total: usize = lengths.iter().sum();
    let step = (total / PREVIEW_TILES).max(1);
    let mut index = 0;
    for (episode, &n) in lengths.iter().enumerate() {
        for frame in 0..n {
            let s = source
                .sample(episode, frame, 1)
                .map_err(|e| e.to_string())?;
            if !tasks.contains(&s.instruction) {
                tasks.push(s.instruction.clone());
            }
            valid += usize::from(s.gaze.valid);
            // An absent hand's 24 slots are zero.
            for (h, slots) in s.state.chunks_exact(24).enumerate() {
                hands[h] += usize::from(slots.iter().any(|&v| v != 0.0));
            }
            if preview.is_some() && index % step == 0 && tiles.len() < PREVIEW_TILES {
                tiles.push(preview_tile(&s.image, s.gaze.valid.then_some(s.gaze.point)));
            }
            index += 1;
        }
    }
    println!(
        "  hands     left in {} frames, right in {}",
        hands[0], hands[1]
    );
    println!("  gaze      {valid} of {total} frames valid (mask/gaze and the saccade filter)");
    println!("  tasks     {}", tasks.len());
    for (i, t) in tasks.iter().enumerate().take(10) {
        println!("    {i:>4}  {t}");
    }
    if let Some(preview) = preview {
        let sheet = contact_sheet(&tiles, 4).map_err(|e| e.to_string())?;
        save_png(&sheet, preview).map_err(|e| e.to_string())?;
        println!(
            "  preview   {} ({} frames, gaze as a red cross)",
            preview.display(),
            tiles.len()
        );
    }
    Ok(())
}
