//! `vlia`: the command-line entry point. Thin on purpose: every command parses its
//! arguments, calls library code and prints; no model logic lives here.

mod commands;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// VLIA: Vision-Language-Intention-Action models (GazeVLA) in Rust.
#[derive(Debug, Parser)]
#[command(name = "vlia", version, about = "VLIA: Vision-Language-Intention-Action models (GazeVLA) in Rust", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// List the registered embodiments with their dimensions and layouts.
    Embodiments {
        /// Also list every native joint with its limits.
        #[arg(long)]
        joints: bool,
    },
    /// Print every config key with its type, default and doc comment (Markdown; the
    /// output is docs/config.md).
    ConfigReference,
    /// Validate an experiment TOML file and print every problem found.
    CheckConfig {
        /// The TOML file to check.
        file: PathBuf,
    },
    /// Run the scripted expert and a random policy in closed loop on every GazeWorld split
    /// (trial counts and seeds from the config's `[eval]`), as a check of the world.
    EvalScripted {
        /// Experiment TOML file.
        #[arg(long)]
        config: PathBuf,
    },
    /// Compute the language-model logits of a Hugging Face PaliGemma checkpoint with
    /// VLIA's modules, to check a conversion against transformers.
    HfLogits {
        /// Folder with `model.safetensors` and `config.json` as HF writes them.
        #[arg(long)]
        checkpoint: PathBuf,
        /// safetensors with `pixel_values` (f32 [B, 3, H, W] in [-1, 1]) and `input_ids`
        /// (i64 [B, S], image positions holding the config's image_token_index).
        #[arg(long)]
        inputs: PathBuf,
        /// Where to write `logits` (f32 [B, S, vocab]).
        #[arg(long)]
        out: PathBuf,
        /// Compute device: flex, ndarray, wgpu or cuda (the last three need their cargo features).
        #[arg(long, default_value = "flex")]
        device: vlia_core::DeviceChoice,
        /// Reference logits (a safetensors file with `logits`, e.g. the ones transformers
        /// wrote): print the largest difference and fail past `--tolerance`.
        #[arg(long)]
        expect: Option<PathBuf>,
        /// Largest absolute difference `--expect` accepts.
        #[arg(long, default_value_t = 1e-4, requires = "expect")]
        tolerance: f32,
        /// Replace output files that already exist (an output is never one of the inputs).
        #[arg(long)]
        force: bool,
    },
    /// Train a config: grounding on human gaze (`train.grounding_steps`), pre-training on
    /// human clips (`train.pretrain_steps`), then post-training on robot + human data
    /// (`train.steps`), with checkpoints under
    /// `<run.output_dir>/<run.name>/`.
    Train {
        /// Experiment TOML file.
        #[arg(long)]
        config: PathBuf,
        /// Continue from the run folder's latest checkpoint.
        #[arg(long)]
        resume: bool,
        /// Stop with a checkpoint once this many steps are done (resume later).
        #[arg(long)]
        stop_after: Option<usize>,
        /// Compute device: flex, ndarray, wgpu or cuda (the last three need their cargo features).
        #[arg(long, default_value = "flex")]
        device: vlia_core::DeviceChoice,
        /// Threads per training step, each on a shard of the batch (default: the number
        /// of CPU cores). The result depends on it only through floating-point rounding.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Learning curves: evaluate every checkpoint a run kept (`train.keep_every`) as `eval`
    /// does, reusing earlier reports, and draw `<run>/learning_curves.png`.
    Curves {
        /// The experiment TOML the run was trained with (its [eval] section is used).
        #[arg(long)]
        config: PathBuf,
        #[arg(long, default_value = "flex")]
        device: vlia_core::DeviceChoice,
    },
    /// Evaluate a checkpoint: offline human metrics, closed-loop success in every split,
    /// intention transfer, counterfactual following and a prediction figure.
    Eval {
        /// A checkpoint written by `vlia train` (`.../checkpoints/step_*.safetensors`).
        #[arg(long)]
        checkpoint: PathBuf,
        /// An experiment TOML to evaluate under instead of the checkpoint's own config (its
        /// [eval], the closed loop, `model.cot` and the output folder are used; what fixes
        /// the weights' meaning must match).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override the config's chain-of-thought setting (`--cot false` = w/o CoT).
        #[arg(long)]
        cot: Option<bool>,
        /// Rollout videos of the first N episodes of each split and N counterfactual pairs
        /// (overrides `eval.videos`; needs ffmpeg).
        #[arg(long)]
        videos: Option<usize>,
        /// Folder for the videos (default: `<run>/eval/videos`).
        #[arg(long)]
        video_dir: Option<PathBuf>,
        /// Write a Rerun recording (`.rrd`) of the traced episodes: the first of each split,
        /// or `--videos N` of them (needs the `rerun` feature).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Replace an existing `--record` file.
        #[arg(long)]
        force: bool,
        #[arg(long, default_value = "flex")]
        device: vlia_core::DeviceChoice,
    },
    /// Rewrite a checkpoint for use: LoRA adapters merged into the weights, or only the
    /// weights the policy acts with (for publishing); its config beside it (`<out>.toml`),
    /// for eval and serve.
    Export {
        /// A checkpoint written by `vlia train`.
        #[arg(long)]
        checkpoint: PathBuf,
        /// Where to write the exported checkpoint.
        #[arg(long)]
        out: PathBuf,
        /// Merge the LoRA adapters into their weights (W + alpha / rank * A B); the config
        /// loses `[train.lora]`.
        #[arg(long)]
        merge_lora: bool,
        /// Keep only the weights the policy acts with (the EMA copy when the run kept one),
        /// without the training copy or the optimiser state, and drop this machine's paths
        /// from its config: for publishing.
        #[arg(long)]
        eval_weights: bool,
        /// Replace output files that already exist (an output is never one of the inputs).
        #[arg(long)]
        force: bool,
        #[arg(long, default_value = "flex")]
        device: vlia_core::DeviceChoice,
    },
    /// Run an ablation TOML: train the variants (sharing what they share), evaluate them
    /// on the same trials, write results.md, results.json and figures.
    Ablate {
        /// Ablation TOML file (e.g. experiments/configs/ablation.toml).
        #[arg(long)]
        config: PathBuf,
        /// Preset (e.g. quick or full); default: the file's `default_preset`.
        #[arg(long)]
        preset: Option<String>,
        /// Output folder instead of the file's `[ablation] output_dir`.
        #[arg(long)]
        output_dir: Option<PathBuf>,
        #[arg(long, default_value = "flex")]
        device: vlia_core::DeviceChoice,
        /// Trainings / evaluations at once (default: the number of CPU cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Threads per training step (default: the cores divided by --jobs, at least 1).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Serve a checkpoint over openpi's websocket protocol (openpi-client's
    /// `WebsocketClientPolicy` connects unchanged); a request's `gaze` steers the intention.
    Serve {
        /// A checkpoint written by `vlia train`; its config and statistics are used.
        #[arg(long)]
        checkpoint: PathBuf,
        /// Use this experiment TOML instead of the checkpoint's own (its meaning must match).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        #[arg(long, default_value_t = 8000)]
        port: u16,
        /// Key of the gaze (head) camera under the request's `images` [default: the
        /// model's `gaze_camera`, cam_high unless the config names another].
        #[arg(long)]
        image_key: Option<String>,
        /// Override the config's chain-of-thought setting.
        #[arg(long)]
        cot: Option<bool>,
        /// Seed of the flow's initial noise, restarted for every request (the same
        /// observation always gets the same answer).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value = "flex")]
        device: vlia_core::DeviceChoice,
    },
    /// Datasets on disk: export GazeWorld as LeRobot datasets, inspect a dataset.
    Dataset {
        #[command(subcommand)]
        command: DatasetCommand,
    },
    /// Generate the GazeWorld demonstrations of a config's `[world]` section.
    Gen {
        /// Experiment TOML file.
        #[arg(long)]
        config: PathBuf,
        /// Write a contact sheet of sample frames (PNG) here.
        #[arg(long)]
        preview: Option<PathBuf>,
        /// Write every sample (human and robot) to this safetensors file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Keep every N-th frame when writing samples.
        #[arg(long, default_value_t = 1)]
        stride: usize,
        /// Replace output files that already exist (an output is never one of the inputs).
        #[arg(long)]
        force: bool,
    },
}

#[derive(Debug, Subcommand)]
enum DatasetCommand {
    /// Write the config's GazeWorld demonstrations as LeRobot v3.0 datasets under `--out`:
    /// `human_wild`, `human_on_task` (with `left_eye` gaze) and `robot`, and print the
    /// `[data.sources]` tables that train on them.
    Export {
        /// Experiment TOML file (its `[world]` section).
        #[arg(long)]
        config: PathBuf,
        /// The export's folder: written whole into `<out>.partial` and renamed into place
        /// when complete.
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_enum, default_value = "lerobot-v3")]
        format: commands::dataset::ExportFormat,
        /// Replace an existing export at `--out` (once the new one is complete).
        #[arg(long)]
        force: bool,
    },
    /// Print a LeRobot dataset's format, fps, episodes, frames, features, tasks and gaze.
    Info {
        /// The dataset's root (the folder holding `meta/`).
        path: PathBuf,
        /// Write a sheet of sample frames with the gaze drawn (PNG) here.
        #[arg(long)]
        preview: Option<PathBuf>,
        /// Camera feature to preview (default: the first camera).
        #[arg(long)]
        image_key: Option<String>,
        #[command(flatten)]
        gaze: GazeArgs,
        /// Replace an existing `--preview` file.
        #[arg(long)]
        force: bool,
    },
    /// Write one episode of a LeRobot dataset as a Rerun recording (`.rrd`): every camera,
    /// the recorded gaze, state and action per dimension, the task (needs the `rerun`
    /// feature).
    View {
        /// The dataset's root (the folder holding `meta/`).
        path: PathBuf,
        /// The episode to record.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// The recording (default: `<dataset folder>-episode-<K>.rrd` here).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        gaze: GazeArgs,
        /// Replace an existing `--out` file.
        #[arg(long)]
        force: bool,
    },
}

/// Where a LeRobot dataset keeps its gaze, for the `dataset` commands that read it.
#[derive(Debug, clap::Args)]
struct GazeArgs {
    /// Gaze feature (default: `left_eye` when present).
    #[arg(long)]
    gaze_key: Option<String>,
    /// How the gaze feature is stored: centered ([-1, 1]), unit ([0, 1]) or pixels.
    #[arg(long, default_value = "centered")]
    gaze_convention: String,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let registry = vlia_embodiments::builtin_registry();
    let result = match cli.command {
        Command::Embodiments { joints } => commands::embodiments::run(&registry, joints),
        Command::ConfigReference => {
            print!("{}", vlia_train::config_reference::markdown());
            Ok(())
        }
        Command::CheckConfig { file } => commands::check_config::run(&registry, &file),
        Command::EvalScripted { config } => commands::eval_scripted::run(&registry, &config),
        Command::HfLogits {
            checkpoint,
            inputs,
            out,
            device,
            expect,
            tolerance,
            force,
        } => {
            let expected = expect
                .as_deref()
                .map(|path| commands::hf_logits::Expected { path, tolerance });
            commands::hf_logits::run(&checkpoint, &inputs, &out, force, device, expected)
        }
        Command::Train {
            config,
            resume,
            stop_after,
            device,
            threads,
        } => commands::train::run(&registry, &config, resume, stop_after, device, threads),
        Command::Eval {
            checkpoint,
            config,
            cot,
            videos,
            video_dir,
            record,
            force,
            device,
        } => commands::eval::run(
            &registry,
            &checkpoint,
            config.as_deref(),
            cot,
            device,
            commands::eval::EvalOutputs {
                videos,
                video_dir,
                record,
                force,
            },
        ),
        Command::Export {
            checkpoint,
            out,
            merge_lora,
            eval_weights,
            device,
            force,
        } => commands::export::run(
            &registry,
            &checkpoint,
            &out,
            vlia_train::export::ExportOptions {
                merge_lora,
                eval_weights,
            },
            force,
            device,
        ),
        Command::Curves { config, device } => commands::curves::run(&registry, &config, device),
        Command::Serve {
            checkpoint,
            config,
            host,
            port,
            image_key,
            cot,
            seed,
            device,
        } => commands::serve::run(
            &registry,
            &checkpoint,
            config.as_deref(),
            &format!("{host}:{port}"),
            &vlia_serve::ServeOptions {
                image_key,
                cot,
                seed,
            },
            device,
        ),
        Command::Ablate {
            config,
            preset,
            output_dir,
            device,
            jobs,
            threads,
        } => commands::ablate::run(
            &registry, &config, preset, output_dir, device, jobs, threads,
        ),
        Command::Dataset {
            command:
                DatasetCommand::Export {
                    config,
                    out,
                    format,
                    force,
                },
        } => commands::dataset::export(&registry, &config, &out, format, force),
        Command::Dataset {
            command:
                DatasetCommand::Info {
                    path,
                    preview,
                    image_key,
                    gaze,
                    force,
                },
        } => parse_gaze_convention(&gaze.gaze_convention).and_then(|convention| {
            commands::dataset::info(
                &path,
                preview.as_deref(),
                force,
                image_key.as_deref(),
                gaze.gaze_key.as_deref(),
                convention,
            )
        }),
        Command::Dataset {
            command:
                DatasetCommand::View {
                    path,
                    episode,
                    out,
                    gaze,
                    force,
                },
        } => parse_gaze_convention(&gaze.gaze_convention).and_then(|convention| {
            commands::dataset_view::run(&commands::dataset_view::ViewRequest {
                path: &path,
                episode,
                out,
                gaze_key: gaze.gaze_key.as_deref(),
                gaze_convention: convention,
                force,
            })
        }),
        Command::Gen {
            config,
            preview,
            out,
            stride,
            force,
        } => commands::gen_data::run(
            &registry,
            &config,
            preview.as_deref(),
            out.as_deref(),
            stride,
            force,
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("{message}");
            ExitCode::FAILURE
        }
    }
}

/// `--gaze-convention`, with the names `[data.sources]` uses.
fn parse_gaze_convention(text: &str) -> Result<vlia_core::data_sources::GazeConvention, String> {
    use vlia_core::data_sources::GazeConvention;
    [
        GazeConvention::Centered,
        GazeConvention::Unit,
        GazeConvention::Pixels,
    ]
    .into_iter()
    .find(|c| c.as_str() == text)
    .ok_or_else(|| format!("--gaze-convention `{text}`: use centered, unit or pixels"))
}
