//! What every run derives from its config before training or evaluating: the robot
//! embodiment GazeWorld drives, the input builder, the model sizes and settings, and the
//! generated world with its normalisation statistics.

use std::path::Path;
use std::sync::Arc;

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use vlia_backbones::tokenizer::{PaliGemmaTokenizer, TextTokenizer, WordTokenizer};
use vlia_core::config::{ExperimentConfig, IntentionEmbedding, WorldConfig};
use vlia_core::data_sources::{DatasetFormat, DatasetSourceConfig};
use vlia_core::normalization::DatasetStats;
use vlia_core::sample_source::{Role, SampleSource, TrainingSources};
use vlia_core::sample_transform::{DeltaMasks, SampleTransform, apply_deltas};
use vlia_core::{ActionMask, Embodiment, Registry};
use vlia_data::gazevla_hdf5::GazeVlaClipSource;
use vlia_data::lerobot::LeRobotSource;
use vlia_heads::model_config::{vlia_config, vlia_settings};
use vlia_heads::model_inputs::InputBuilder;
use vlia_heads::vlia::{Vlia, VliaConfig, VliaSettings};
use vlia_sim::world::GazeWorld;

use crate::error::{ExperimentError, Result};
use crate::training::phase::Phase;

/// The embodiments GazeWorld's data uses.
const HUMAN: &str = vlia_embodiments::human_hands::NAME;
const ROBOT: &str = vlia_embodiments::aloha::NAME;

/// A run's derived pieces.
#[derive(Debug, Clone)]
pub struct RunSetup {
    pub config: ExperimentConfig,
    /// The ALOHA with the layout the config asks for (zero padding or aligned).
    pub robot: Arc<dyn Embodiment>,
    pub builder: InputBuilder,
    pub model_config: VliaConfig,
    pub settings: VliaSettings,
}

impl RunSetup {
    pub fn new(config: &ExperimentConfig, registry: &Registry) -> Result<Self> {
        for name in [HUMAN, ROBOT] {
            if !config.embodiments.iter().any(|e| e.name == name) {
                return Err(ExperimentError::Invalid(format!(
                    "GazeWorld trains on `{HUMAN}` and `{ROBOT}` data: add `[[embodiments]] name = \"{name}\"` to the config"
                )));
            }
        }
        let tokenizer: Arc<dyn TextTokenizer> = match &config.model.tokenizer {
            Some(path) => Arc::new(
                PaliGemmaTokenizer::from_file(path)
                    .map_err(|e| ExperimentError::Invalid(format!("model.tokenizer: {e}")))?,
            ),
            None => Arc::new(WordTokenizer::new(&vlia_sim::language::vocabulary())),
        };
        let builder = InputBuilder::new(&config.model, &config.embodiments, registry, tokenizer)?;
        let robot = builder.embodiments[builder.embodiment_index(ROBOT)?].clone();
        let model_config = vlia_config(
            &config.model,
            builder.head.as_ref(),
            builder.tokenizer.vocab_size(),
            config.embodiments.len(),
            config.world.image_size as usize,
        )?;
        Ok(RunSetup {
            config: config.clone(),
            robot,
            builder,
            model_config,
            settings: vlia_settings(&config.model),
        })
    }

    /// The settings of a training phase: grounding trains the intention alone (weight 1,
    /// no action loss); pre-training may weigh the intention loss differently
    /// (`train.pretrain_lambda_intent`).
    pub fn settings_for(&self, phase: Phase) -> VliaSettings {
        match (phase, self.config.train.pretrain_lambda_intent) {
            (Phase::Grounding, _) => VliaSettings {
                lambda_action: 0.0,
                lambda_intent: 1.0,
                ..self.settings
            },
            (Phase::Pretrain, Some(lambda_intent)) => VliaSettings {
                lambda_intent,
                ..self.settings
            },
            _ => self.settings,
        }
    }

    /// A freshly initialised model; Burn's initialiser is seeded with the run seed so that
    /// two runs of one config start from the same weights.
    pub fn init_model(&self, device: &Device) -> Result<Vlia> {
        // The device's generator is shared by the process: hold a lock from seeding to the
        // end of initialisation so that concurrent runs (tests, threads) cannot interleave.
        static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _guard = INIT.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        device.seed(self.config.run.seed);
        let mut model = self
            .model_config
            .init(device)
            .map_err(|e| ExperimentError::Invalid(format!("cannot build the model: {e}")))?;
        // A head without tokens (pi0-like) has no table to start.
        if self.config.model.intention_embedding == IntentionEmbedding::Fourier
            && self.builder.head.num_classes() > 0
        {
            let [classes, width] = model.intention_embed.weight.val().dims();
            let rms = vlia_backbones::gemma::embedding_std(width);
            let table =
                vlia_heads::intention::fourier_table(self.builder.head.as_ref(), width, rms)?;
            model.intention_embed.weight = Param::from_tensor(
                Tensor::<1>::from_floats(table.as_slice(), device).reshape([classes, width]),
            );
        }
        // Burn initialises parameters lazily, on first use; draw them now, under the lock.
        model.visit(&mut TouchParams);
        Ok(model)
    }

    /// `model` with its VLM loaded from the Hugging Face PaliGemma folder `dir`
    /// (`train.init_vlm_from`), and the intention embedding started from the vocabulary's
    /// last rows when `model.intention_embedding = "vocabulary_tail"`.
    pub fn load_vlm(&self, mut model: Vlia, dir: &Path, device: &Device) -> Result<Vlia> {
        model.vlm = vlia_backbones::hf_import::load_hf_paligemma_into(
            model.vlm,
            &self.model_config.vlm,
            dir,
            device,
        )
        .map_err(|e| ExperimentError::Invalid(format!("train.init_vlm_from: {e}")))?;
        self.intention_from_vocabulary(model)
    }

    /// `model` started from the LeRobot pi0 checkpoint at `path` (`train.init_pi0_from`;
    /// see `vlia_heads::pi0_import` for what maps where), as [`RunSetup::load_vlm`].
    pub fn load_pi0(
        &self,
        model: Vlia,
        path: &Path,
        device: &Device,
        progress: &ProgressOutput,
    ) -> Result<Vlia> {
        let (model, skipped) = vlia_heads::pi0_import::load_pi0_into(model, path, device)
            .map_err(|e| ExperimentError::Invalid(format!("train.init_pi0_from: {e}")))?;
        progress.say(&format!(
            "pi0: VLM, expert blocks and time MLP loaded from {}; left out (VLIA's own, fresh): {}",
            path.display(),
            skipped.join(", ")
        ));
        self.intention_from_vocabulary(model)
    }

    /// `model.intention_embedding = "vocabulary_tail"`: the intention embedding starts
    /// as the loaded vocabulary's last rows, in reverse order.
    fn intention_from_vocabulary(&self, mut model: Vlia) -> Result<Vlia> {
        let classes = self.builder.head.num_classes();
        if self.config.model.intention_embedding == IntentionEmbedding::VocabularyTail
            && classes > 0
        {
            let table = model.vlm.decoder.embed_tokens.weight.val();
            let [rows, width] = table.dims();
            if classes > rows {
                return Err(ExperimentError::Invalid(format!(
                    "model.intention_embedding = \"vocabulary_tail\" needs {classes} rows, the vocabulary has {rows}"
                )));
            }
            let tail = table
                .slice([rows - classes..rows, 0..width])
                .flip([0])
                .detach();
            model.intention_embed.weight = Param::from_tensor(tail);
        }
        Ok(model)
    }

    /// Generates the config's GazeWorld demonstrations, with a progress bar.
    pub fn generate_world(&self, progress: &ProgressOutput) -> Result<GazeWorld> {
        self.generate(&self.config.world, progress)
    }

    fn generate(&self, world: &WorldConfig, progress: &ProgressOutput) -> Result<GazeWorld> {
        let total = world.human_on_task_clips + world.human_wild_clips + world.robot_demos;
        let bar = progress.bar(
            total as u64,
            &format!("{}: generating GazeWorld demos", self.config.run.name),
        )?;
        let generated = GazeWorld::generate(world, |done, _| bar.set_position(done as u64));
        bar.finish_and_clear();
        Ok(generated?)
    }

    /// `world`'s demonstrations as this run's training sources (robot samples in the
    /// run's robot layout).
    pub fn sources(&self, world: GazeWorld) -> TrainingSources {
        world.into_sources(self.robot.clone())
    }

    /// The run's training sources: each role with a `[data.sources]` dataset reads it;
    /// the others are GazeWorld's, generated without the demonstrations a dataset replaces.
    pub fn training_sources(&self, progress: &ProgressOutput) -> Result<TrainingSources> {
        let datasets = &self.config.data.sources;
        let mut world = self.config.world.clone();
        if datasets.pretrain_human.is_some() {
            world.human_wild_clips = 0;
        }
        if datasets.posttrain_human.is_some() {
            world.human_on_task_clips = 0;
        }
        if datasets.robot.is_some() {
            world.robot_demos = 0;
        }
        // Datasets first: a wrong path fails before minutes of generation.
        let opened = datasets
            .entries()
            .map(|(role, dataset)| Ok((role, self.open_dataset(role, dataset, progress)?)))
            .collect::<Result<Vec<_>>>()?;
        let mut sources = self.sources(self.generate(&world, progress)?);
        for (role, source) in opened {
            sources.set(role, source);
        }
        Ok(sources)
    }

    /// A `[data.sources]` dataset in its embodiment's layout, at the model's image size.
    fn open_dataset(
        &self,
        role: Role,
        dataset: &DatasetSourceConfig,
        progress: &ProgressOutput,
    ) -> Result<Box<dyn SampleSource>> {
        let key = format!("data.sources.{}", role.as_str());
        let embodiment = self
            .builder
            .embodiment_index(&dataset.embodiment)
            .map(|i| self.builder.embodiments[i].clone())
            .map_err(|_| {
                ExperimentError::Invalid(format!(
                    "{key}.embodiment = \"{}\" is not in [[embodiments]]: add it there (its layout is the one samples are written in)",
                    dataset.embodiment
                ))
            })?;
        let failed = |e: vlia_data::DataError| ExperimentError::Invalid(format!("{key}: {e}"));
        let (source, size): (Box<dyn SampleSource>, _) = match dataset.format {
            DatasetFormat::Lerobot => {
                let source = LeRobotSource::open(dataset, embodiment).map_err(failed)?;
                if dataset.gaze_key.is_some() {
                    progress.say(&format!(
                        "{key}: {} frames without a usable gaze label (NaN or vlia.gaze_valid false), trained without one",
                        source.invalid_gaze_frames
                    ));
                }
                let size = source.image_size();
                (Box::new(source), size)
            }
            DatasetFormat::GazevlaHdf5 => {
                if dataset.embodiment != HUMAN {
                    return Err(ExperimentError::Invalid(format!(
                        "{key}: GazeVLA HDF5 clips are human hands: set embodiment = \"{HUMAN}\", got \"{}\"",
                        dataset.embodiment
                    )));
                }
                let data = &self.config.data;
                let source = GazeVlaClipSource::open(dataset, data.fps, &data.gaze_filter)
                    .map_err(failed)?;
                let size = source.image_size();
                (Box::new(source), size)
            }
        };
        let side = self.config.world.image_size;
        if size.width != side || size.height != side {
            return Err(ExperimentError::Invalid(format!(
                "{key}: the dataset's images are {}x{}, the model's {side}x{side} (world.image_size): resize the dataset or set world.image_size",
                size.width, size.height
            )));
        }
        progress.say(&format!(
            "{key}: {}, {} frames",
            source.describe(),
            source.episode_lengths().iter().sum::<usize>()
        ));
        Ok(source)
    }

    /// Normalisation statistics of every source the run trains on (every 4th frame), of
    /// the actions as training sees them (deltas when `data.delta_actions`).
    pub fn norm_stats(&self, sources: &mut TrainingSources) -> Result<DatasetStats> {
        let masks = self.delta_masks();
        Ok(DatasetStats::of_sources(
            &mut [
                sources.posttrain_human.as_mut(),
                sources.robot.as_mut(),
                sources.pretrain_human.as_mut(),
            ],
            self.config.model.horizon,
            4,
            &|sample| apply_deltas(&masks, sample),
        )?)
    }

    /// The run's sample transform with `stats`.
    pub fn transform(&self, stats: DatasetStats) -> SampleTransform {
        SampleTransform::new(self.config.data.normalization, stats, self.delta_masks())
    }

    /// Each embodiment's delta-action dimensions (all empty when `data.delta_actions` is
    /// off), by name.
    pub fn delta_masks(&self) -> DeltaMasks {
        self.builder
            .embodiments
            .iter()
            .map(|e| {
                let mask = if self.config.data.delta_actions {
                    e.delta_mask()
                } else {
                    ActionMask::NONE
                };
                (e.name().to_string(), mask)
            })
            .collect()
    }
}

/// Reads every parameter once, which makes Burn run its lazy initialisers.
struct TouchParams;

impl ModuleVisitor for TouchParams {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// Where progress bars go. indicatif hides them by itself when stderr is not a terminal.
#[derive(Clone, Debug, Default)]
pub enum ProgressOutput {
    #[default]
    Hidden,
    /// One bar at a time on stderr.
    Terminal,
    /// Several runs at once, one line each.
    Shared(MultiProgress),
}

impl ProgressOutput {
    /// A bar in the project's style.
    pub fn bar(&self, len: u64, what: &str) -> Result<ProgressBar> {
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{what} {{bar:30}} {{pos}}/{{len}} {{msg}} [{{elapsed_precise}} < {{eta_precise}}]"
            ))
            .map_err(|e| ExperimentError::Invalid(e.to_string()))?,
        );
        Ok(match self {
            ProgressOutput::Hidden => {
                bar.set_draw_target(ProgressDrawTarget::hidden());
                bar
            }
            ProgressOutput::Terminal => bar,
            ProgressOutput::Shared(multi) => multi.add(bar),
        })
    }

    /// Prints a line above the bars (nothing when hidden).
    pub fn say(&self, message: &str) {
        match self {
            ProgressOutput::Hidden => {}
            ProgressOutput::Terminal => eprintln!("{message}"),
            // Hidden bars (stderr is not a terminal) swallow `println`: print plainly.
            ProgressOutput::Shared(multi) if multi.is_hidden() => eprintln!("{message}"),
            ProgressOutput::Shared(multi) => {
                let _ = multi.println(message);
            }
        }
    }
}
