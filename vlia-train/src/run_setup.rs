//! What every run derives from its config before training or evaluating: the robot
//! embodiment GazeWorld drives, the input builder, the model sizes and settings, and the
//! generated world with its normalisation statistics.

use std::path::Path;
use std::sync::Arc;

use crate::config::ExperimentConfig;
use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use vlia_backbones::tokenizer::{PaliGemmaTokenizer, TextTokenizer, WordTokenizer};
use vlia_core::data_config::NormStatsChoice;
use vlia_core::data_sources::{DatasetFormat, DatasetSourceConfig};
use vlia_core::normalization::DatasetStats;
use vlia_core::sample_source::{EmptySource, Role, SampleSource, TrainingSources};
use vlia_core::sample_transform::{DeltaMasks, SampleTransform, apply_deltas};
use vlia_core::{ActionMask, Embodiment, ImageSize, Registry};
use vlia_data::gazevla_hdf5::GazeVlaClipSource;
use vlia_data::lerobot::LeRobotSource;
use vlia_heads::config::IntentionEmbedding;
use vlia_heads::model_config::{vlia_config, vlia_settings};
use vlia_heads::model_inputs::InputBuilder;
use vlia_heads::vlia::{Vlia, VliaConfig, VliaSettings};
use vlia_sim::config::WorldConfig;
use vlia_sim::world::GazeWorld;

use crate::error::{Result, RunError};
use crate::progress::ProgressOutput;

/// The embodiments GazeWorld's data uses.
const HUMAN: &str = vlia_embodiments::human_hands::NAME;
const ROBOT: &str = vlia_embodiments::aloha::NAME;

/// Holds the device's random generator, which the process shares: from seeding to the
/// end of initialisation, so that concurrent runs (tests, threads) cannot interleave.
fn lock_generator() -> std::sync::MutexGuard<'static, ()> {
    static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    GENERATOR
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The `[data.sources]` datasets of a run, each with its role.
pub type OpenedDatasets = Vec<(Role, Box<dyn SampleSource>)>;

/// What `data.norm_stats` takes as given instead of recomputing from the data.
#[derive(Debug, Clone)]
pub enum GivenStats {
    /// Nothing: every embodiment's statistics are recomputed.
    None,
    /// Every embodiment's, from the `train.init_from` checkpoint.
    All(DatasetStats),
    /// The robot embodiment's, from a LeRobot `meta/stats.json`.
    Robot(Box<vlia_core::normalization::EmbodimentStats>),
}

/// A run's derived pieces.
#[derive(Debug, Clone)]
pub struct RunSetup {
    pub config: ExperimentConfig,
    /// The embodiment the robot acts as, in the layout the config asks for (GazeWorld's
    /// ALOHA unless a robot dataset names another).
    pub robot: Arc<dyn Embodiment>,
    pub builder: InputBuilder,
    pub model_config: VliaConfig,
    pub settings: VliaSettings,
}

impl RunSetup {
    pub fn new(config: &ExperimentConfig, registry: &Registry) -> Result<Self> {
        let mut config = config.clone();
        let tokenizer: Arc<dyn TextTokenizer> = match &config.model.tokenizer {
            Some(path) => Arc::new(
                PaliGemmaTokenizer::from_file(path)
                    .map_err(|e| RunError::Invalid(format!("model.tokenizer: {e}")))?,
            ),
            None => {
                let words = match &config.model.vocabulary {
                    Some(words) => words.clone(),
                    None if uses_world(&config) => vlia_sim::language::vocabulary(),
                    None => {
                        // Kept in the config, so the run's checkpoints load without the data.
                        let words = dataset_vocabulary(&config)?;
                        config.model.vocabulary = Some(words.clone());
                        words
                    }
                };
                Arc::new(WordTokenizer::new(&words))
            }
        };
        let world_fps = vlia_sim::sim::SimConfig::default().fps;
        if uses_world(&config) && (config.data.fps - world_fps).abs() > 1e-9 {
            return Err(RunError::Invalid(format!(
                "data.fps = {}: GazeWorld records {world_fps} frames per second and this run draws from it; use data.fps = {world_fps}, or give every role the run draws from a dataset ([data.sources])",
                config.data.fps
            )));
        }
        let builder = InputBuilder::new(&config.model, &config.embodiments, registry, tokenizer)?;
        let robot = robot_embodiment(&config, &builder)?;
        let model_config = vlia_config(
            &config.model,
            builder.head.as_ref(),
            builder.tokenizer.vocab_size(),
            config.embodiments.len(),
            config.image_size() as usize,
        )?;
        Ok(RunSetup {
            settings: vlia_settings(&config.model),
            config,
            robot,
            builder,
            model_config,
        })
    }

    /// A freshly initialised model; Burn's initialiser is seeded with the run seed so that
    /// two runs of one config start from the same weights.
    pub fn init_model(&self, device: &Device) -> Result<Vlia> {
        let _guard = lock_generator();
        device.seed(self.config.run.seed);
        let mut model = self
            .model_config
            .init(device)
            .map_err(|e| RunError::Invalid(format!("cannot build the model: {e}")))?;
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

    /// The model's parameter values, counted on a lazily built model (Burn allocates and
    /// draws a parameter on first use, so nothing is allocated).
    pub fn parameter_count(&self) -> Result<usize> {
        // Building may still touch the shared generator: not while another run seeds it.
        let _guard = lock_generator();
        Ok(self
            .model_config
            .init(&Device::flex())
            .map_err(|e| RunError::Invalid(format!("cannot build the model: {e}")))?
            .num_params())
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
        .map_err(|e| RunError::Invalid(format!("train.init_vlm_from: {e}")))?;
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
            .map_err(|e| RunError::Invalid(format!("train.init_pi0_from: {e}")))?;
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
                return Err(RunError::Invalid(format!(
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
        for name in [HUMAN, ROBOT] {
            if !self.config.embodiments.iter().any(|e| e.name == name) {
                return Err(RunError::Invalid(format!(
                    "GazeWorld makes `{HUMAN}` and `{ROBOT}` data: add `[[embodiments]] name = \"{name}\"` to the config, or give every role the run draws from a dataset in [data.sources]"
                )));
            }
        }
        let total = world.demonstrations();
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

    /// The run's training sources: each role with a `[data.sources]` dataset reads it.
    /// When a role the run draws from has none, GazeWorld supplies every role without a
    /// dataset (generated without the demonstrations a dataset replaces); otherwise no
    /// world is generated and the roles the run never draws from stay empty.
    pub fn training_sources(&self, progress: &ProgressOutput) -> Result<TrainingSources> {
        // Datasets first: a wrong path fails before minutes of generation.
        let opened = self.open_datasets(progress)?;
        self.training_sources_with(opened, progress)
    }

    /// The `[data.sources]` datasets, opened and checked against the model (layout,
    /// cameras, frame rate).
    pub fn open_datasets(&self, progress: &ProgressOutput) -> Result<OpenedDatasets> {
        self.config
            .data
            .sources
            .entries()
            .map(|(role, dataset)| Ok((role, self.open_dataset(role, dataset, progress)?)))
            .collect()
    }

    /// [`RunSetup::training_sources`] with the datasets already opened.
    pub fn training_sources_with(
        &self,
        opened: OpenedDatasets,
        progress: &ProgressOutput,
    ) -> Result<TrainingSources> {
        let datasets = &self.config.data.sources;
        let mut sources = if uses_world(&self.config) {
            let mut world = self.config.world.clone();
            if datasets.pretrain_human.is_some() {
                world.human_wild_clips = 0;
            }
            if datasets.posttrain_human.is_some() {
                world.human_on_task_clips = 0;
            }
            if datasets.robot.is_some() {
                world = world.without_robot_demos();
            }
            self.sources(self.generate(&world, progress)?)
        } else {
            progress
                .say("GazeWorld: not generated (every role the run draws from reads a dataset)");
            let empty = |role: Role| -> Box<dyn SampleSource> {
                Box::new(EmptySource {
                    what: format!("data.sources.{}", role.as_str()),
                })
            };
            TrainingSources {
                pretrain_human: empty(Role::PretrainHuman),
                posttrain_human: empty(Role::PosttrainHuman),
                robot: empty(Role::Robot),
            }
        };
        for (role, source) in opened {
            sources.set(role, source);
        }
        Ok(sources)
    }

    /// A `[data.sources]` dataset in its embodiment's layout, at its own image size (the
    /// sample transform fits images to the model's).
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
                RunError::Invalid(format!(
                    "{key}.embodiment = \"{}\" is not in [[embodiments]]: add it there (its layout is the one samples are written in)",
                    dataset.embodiment
                ))
            })?;
        let views = self.builder.views.clone();
        if let Some(name) = dataset.cameras.keys().find(|name| !views.contains(name)) {
            let gaze = &self.config.model.gaze_camera;
            return Err(RunError::Invalid(if name == gaze {
                format!(
                    "{key}.cameras.{name}: `{name}` is the gaze camera, read from {key}.image_key; take it out of the map"
                )
            } else {
                format!(
                    "{key}.cameras.{name}: the model takes no camera `{name}` (model.cameras = {:?}): add it there or take it out of the map",
                    self.config.model.cameras
                )
            }));
        }
        let failed = |e: vlia_data::DataError| RunError::Invalid(format!("{key}: {e}"));
        let source: Box<dyn SampleSource> = match dataset.format {
            DatasetFormat::Lerobot => {
                let source = LeRobotSource::open(dataset, embodiment).map_err(failed)?;
                let fps = f64::from(source.fps());
                if (fps - self.config.data.fps).abs() > 1e-6 {
                    return Err(RunError::Invalid(format!(
                        "{key}: the dataset records {fps} frames per second and data.fps is {}: a run's sources share one frame rate (an action chunk of model.horizon frames spans horizon / fps seconds); set data.fps = {fps}",
                        self.config.data.fps
                    )));
                }
                if dataset.gaze_key.is_some() {
                    progress.say(&format!(
                        "{key}: {} frames without a usable gaze label (NaN or vlia.gaze_valid false), trained without one",
                        source.invalid_gaze_frames
                    ));
                }
                Box::new(source)
            }
            DatasetFormat::GazevlaHdf5 => {
                if dataset.embodiment != HUMAN {
                    return Err(RunError::Invalid(format!(
                        "{key}: GazeVLA HDF5 clips are human hands: set embodiment = \"{HUMAN}\", got \"{}\"",
                        dataset.embodiment
                    )));
                }
                if !dataset.cameras.is_empty() {
                    return Err(RunError::Invalid(format!(
                        "{key}.cameras: GazeVLA HDF5 clips have one camera (the gaze camera); take the map out"
                    )));
                }
                let data = &self.config.data;
                let source = GazeVlaClipSource::open(dataset, data.fps, &data.gaze_filter)
                    .map_err(failed)?;
                Box::new(source)
            }
        };
        progress.say(&format!(
            "{key}: {}, {} frames",
            source.describe(),
            source.episode_lengths().iter().sum::<usize>()
        ));
        Ok(source)
    }

    /// The run's normalisation statistics as `data.norm_stats` chooses: recomputed from
    /// `sources`, the `train.init_from` checkpoint's, or the robot embodiment's from a
    /// LeRobot `meta/stats.json` with the others recomputed.
    pub fn norm_stats(&self, sources: &mut TrainingSources) -> Result<DatasetStats> {
        self.stats_from(self.given_stats()?, sources)
    }

    /// The run's statistics from what [`RunSetup::given_stats`] returned, the rest
    /// recomputed from `sources`.
    pub fn stats_from(
        &self,
        given: GivenStats,
        sources: &mut TrainingSources,
    ) -> Result<DatasetStats> {
        match given {
            GivenStats::None => self.recomputed_stats(sources),
            GivenStats::All(stats) => Ok(stats),
            GivenStats::Robot(from_file) => {
                let mut stats = self.recomputed_stats(sources)?;
                stats
                    .embodiments
                    .insert(self.robot.name().to_string(), *from_file);
                Ok(stats)
            }
        }
    }

    /// The statistics `data.norm_stats` takes from a file rather than from the data,
    /// read and checked (cheap: no sample is read).
    pub fn given_stats(&self) -> Result<GivenStats> {
        let data = &self.config.data;
        match &data.norm_stats {
            NormStatsChoice::Recompute => Ok(GivenStats::None),
            NormStatsChoice::FromCheckpoint => {
                let path = self.config.train.init_from.as_ref().ok_or_else(|| {
                    RunError::Invalid(
                        "data.norm_stats = \"from_checkpoint\" needs train.init_from".into(),
                    )
                })?;
                let meta = crate::checkpoint::read_meta(path)?;
                if meta.config.data.delta_actions != data.delta_actions {
                    return Err(RunError::Invalid(format!(
                        "data.norm_stats = \"from_checkpoint\": {} was trained with data.delta_actions = {}, this run has {}; its action statistics would be of other quantities",
                        path.display(),
                        meta.config.data.delta_actions,
                        data.delta_actions
                    )));
                }
                if let Some(missing) = self
                    .builder
                    .embodiments
                    .iter()
                    .find(|e| !meta.stats.embodiments.contains_key(e.name()))
                {
                    return Err(RunError::Invalid(format!(
                        "data.norm_stats = \"from_checkpoint\": {} has statistics of [{}], not of `{}`: use \"recompute\", or train that embodiment in the base run",
                        path.display(),
                        meta.stats
                            .embodiments
                            .keys()
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", "),
                        missing.name()
                    )));
                }
                Ok(GivenStats::All(meta.stats))
            }
            NormStatsChoice::File(path) => {
                let dataset = data.sources.robot.as_ref().ok_or_else(|| {
                    RunError::Invalid(
                        "data.norm_stats names a stats.json: set [data.sources.robot]".into(),
                    )
                })?;
                let robot = self.robot.as_ref();
                if data.delta_actions && robot.delta_mask() != ActionMask::NONE {
                    return Err(RunError::Invalid(format!(
                        "data.norm_stats = \"{}\": a LeRobot stats.json describes absolute actions, but `{}` learns deltas on some dimensions (data.delta_actions = true): set data.delta_actions = false, or use \"recompute\"",
                        path.display(),
                        robot.name()
                    )));
                }
                let from_file = vlia_data::lerobot::stats::embodiment_stats(
                    path,
                    &dataset.state_key,
                    &dataset.action_key,
                    robot,
                    data.normalization,
                )
                .map_err(|e| RunError::Invalid(format!("data.norm_stats: {e}")))?;
                Ok(GivenStats::Robot(Box::new(from_file)))
            }
        }
    }

    /// Normalisation statistics of every source the run trains on (every 4th frame), of
    /// the actions as training sees them (deltas when `data.delta_actions`).
    pub fn recomputed_stats(&self, sources: &mut TrainingSources) -> Result<DatasetStats> {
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
            self.config.data.shared_normalization,
        )?)
    }

    /// The run's sample transform with `stats`.
    pub fn transform(&self, stats: DatasetStats) -> SampleTransform {
        let side = self.config.image_size();
        SampleTransform::new(
            self.config.data.normalization,
            stats,
            self.delta_masks(),
            ImageSize {
                width: side,
                height: side,
            },
        )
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

/// Whether the run draws from `role`: pre-training's and grounding's in-the-wild human
/// clips, post-training's on-task human clips and robot demonstrations at
/// `data.human_fraction` (with a share `data.posttrain_wild_share` of the human draws in
/// the wild).
pub fn draws_from(config: &ExperimentConfig, role: Role) -> bool {
    let (train, data) = (&config.train, &config.data);
    let posttrain = train.steps > 0;
    let human = data.human_fraction;
    match role {
        Role::PretrainHuman => {
            train.grounding_steps + train.pretrain_steps > 0
                || (posttrain && human * data.posttrain_wild_share > 0.0)
        }
        Role::PosttrainHuman => posttrain && human * (1.0 - data.posttrain_wild_share) > 0.0,
        Role::Robot => posttrain && human < 1.0,
    }
}

/// Whether GazeWorld supplies data to the run: a role it draws from has no dataset.
pub fn uses_world(config: &ExperimentConfig) -> bool {
    Role::ALL
        .into_iter()
        .any(|role| draws_from(config, role) && config.data.sources.get(role).is_none())
}

/// The words of every `[data.sources]` dataset's instructions, in order of appearance.
fn dataset_vocabulary(config: &ExperimentConfig) -> Result<Vec<String>> {
    let mut words = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for (role, dataset) in config.data.sources.entries() {
        let instructions = vlia_data::dataset_instructions(dataset)
            .map_err(|e| RunError::Invalid(format!("data.sources.{}: {e}", role.as_str())))?;
        for word in instructions.iter().flat_map(|i| i.split_whitespace()) {
            let word = word.to_lowercase();
            if seen.insert(word.clone()) {
                words.push(word);
            }
        }
    }
    Ok(words)
}

/// The embodiment the run's robot acts as (and serving answers by default): its robot
/// dataset's, else GazeWorld's ALOHA when listed, else the first listed embodiment that
/// is not human hands, else the first listed (a run on human data alone).
fn robot_embodiment(
    config: &ExperimentConfig,
    builder: &InputBuilder,
) -> Result<Arc<dyn Embodiment>> {
    let listed = |name: &str| config.embodiments.iter().any(|e| e.name == name);
    let name = match &config.data.sources.robot {
        Some(dataset) => dataset.embodiment.clone(),
        None if listed(ROBOT) => ROBOT.to_string(),
        None => config
            .embodiments
            .iter()
            .map(|e| e.name.clone())
            .find(|name| name != HUMAN)
            .or_else(|| config.embodiments.first().map(|e| e.name.clone()))
            .ok_or_else(|| RunError::Invalid("[[embodiments]] lists none: add one".into()))?,
    };
    Ok(builder.embodiments[builder.embodiment_index(&name)?].clone())
}

/// Reads every parameter once, which makes Burn run its lazy initialisers.
struct TouchParams;

impl ModuleVisitor for TouchParams {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let _ = param.val();
    }
}
