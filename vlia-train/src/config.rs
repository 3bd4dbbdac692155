//! A whole experiment's config ([`ExperimentConfig`]: one `vlia train` / `vlia eval`
//! run), composed of every crate's section, with the checks that span sections; and the
//! sections this crate reads: `[run]`, `[train]` (with `[train.lora]`) and `[eval]`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use vlia_core::LayoutKind;
use vlia_core::Registry;
use vlia_core::config::{
    ConfigChecker, ConfigProblem, EmbodimentSpec, Validate, check_embodiments,
};
use vlia_core::data_config::{DataConfig, NormStatsChoice};
use vlia_heads::config::{IntentionEmbedding, IntentionHeadConfig, ModelConfig};
use vlia_sim::config::WorldConfig;

/// A whole experiment: one `vlia train` / `vlia eval` run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    pub run: RunConfig,
    #[serde(default)]
    pub model: ModelConfig,
    /// The embodiments the run trains on and evaluates; each must be registered.
    #[serde(default = "default_embodiments")]
    pub embodiments: Vec<EmbodimentSpec>,
    #[serde(default)]
    pub data: DataConfig,
    #[serde(default)]
    pub train: TrainConfig,
    #[serde(default)]
    pub eval: EvalConfig,
    #[serde(default)]
    pub world: WorldConfig,
}

/// `[run]`: naming, seeding and output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Name of the run; also the name of its output folder.
    pub name: String,
    /// Seed of the run's RNG; every random draw derives from it.
    #[serde(default)]
    pub seed: u64,
    /// Folder under which `<name>/` is created.
    #[serde(default = "default_output_dir")]
    pub output_dir: PathBuf,
}

/// How the action loss averages its squared errors over a batch (`train.action_loss_average`).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ActionLossAverage {
    /// One mean over every counted action value: a sample weighs as much as it has
    /// counted values, so a 48-D human sample weighs ~3.4x a 14-D ALOHA one.
    #[default]
    PerValue,
    /// Each sample's mean first, then the mean over samples: every sample weighs the same
    /// whatever its embodiment's action dimension, so the human:robot mixture is also the
    /// action loss's.
    PerSample,
}

/// `[train]`: optimisation. A run is up to three phases: grounding (`grounding_steps`,
/// 0 = none: the intention loss alone, on the intention frames of the in-the-wild clips),
/// pre-training on in-the-wild human clips (`pretrain_steps`, 0 = none), then
/// post-training on robot and human samples mixed by `data.human_fraction`, the human ones
/// on-task or, at `data.posttrain_wild_share`, in the wild (`steps`). Each phase has its
/// own warm-up and cosine decay and starts with a fresh optimiser, as the paper trains
/// them separately.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Gaze-first steps before pre-training: only the intention loss (weight 1, the action
    /// expert not run), only on the intention frames of the in-the-wild clips (eyes on
    /// the named object, hand at rest). Under the joint loss a deep decoder stays on the
    /// "look at the plate" plateau for thousands of steps (the lab notebook, 2026-12-15).
    pub grounding_steps: usize,
    /// Batch size of the grounding phase (absent = `batch_size`). Leaving the plateau
    /// takes optimiser steps more than samples, so smaller grounding batches buy steps
    /// (the lab notebook, 2026-12-15).
    pub grounding_batch_size: Option<usize>,
    /// Where the grounding phase's cosine ends (absent = `min_learning_rate`; equal to
    /// `learning_rate` = a constant rate after warm-up). A constant 1e-3 left the plateau
    /// at 750 steps and reached 4.3% error at 2,000, against 9.9% for the cosine to 1e-4
    /// (the lab notebook, 2026-12-15).
    pub grounding_min_learning_rate: Option<f64>,
    /// Pre-training steps on in-the-wild human data (0 = no pre-training).
    pub pretrain_steps: usize,
    /// Post-training steps (robot + on-task human data).
    pub steps: usize,
    pub batch_size: usize,
    /// Peak learning rate after warm-up.
    pub learning_rate: f64,
    /// Learning rate the cosine decays to at the end of each phase.
    pub min_learning_rate: f64,
    /// Linear warm-up steps at the start of each phase.
    pub warmup_steps: usize,
    pub weight_decay: f64,
    /// Clip the *global* gradient norm to this value.
    pub grad_clip_norm: f64,
    /// Decay of an exponential moving average of the weights; absent = no EMA.
    pub ema_decay: Option<f64>,
    /// Steps at the start of the first phase that trains actions (pre-training, else
    /// post-training; grounding comes before them) with the vision tower and VLM
    /// (intention head included) frozen, so that only the action expert trains (the
    /// paper's warm-up).
    pub frozen_backbone_steps: usize,
    /// Write a checkpoint every this many steps (and always at the end of a phase).
    pub checkpoint_every: usize,
    /// Keep the checkpoints of steps that are multiples of this (for learning curves of
    /// held-out metrics); others are removed once a newer one is written.
    pub keep_every: Option<usize>,
    /// Start from the model weights of this checkpoint (e.g. a shared pre-training);
    /// optimiser and step start fresh.
    pub init_from: Option<PathBuf>,
    /// Start the VLM (vision tower, projector, decoder) from a Hugging Face PaliGemma
    /// folder: `config.json` with `model.safetensors` or with
    /// `model.safetensors.index.json` and its shards, f32/f16/bf16. The action expert and
    /// the intention head start fresh. The model's sizes must be the checkpoint's.
    pub init_vlm_from: Option<PathBuf>,
    /// Start from a LeRobot PyTorch pi0 checkpoint (a `pretrained_model` folder or its
    /// `model.safetensors`): the VLM, the action expert's blocks and its time MLP. The
    /// 32-D state and action projections and the intention head start fresh.
    pub init_pi0_from: Option<PathBuf>,
    /// `model.lambda_intent` for the pre-training phase (absent = the same as
    /// post-training). Pre-training is where gaze labels are plentiful.
    pub pretrain_lambda_intent: Option<f64>,
    /// Leave the padded steps of action chunks (past an episode's end, repeating its last
    /// action) out of the action loss, as LeRobot's policies do with `action_is_pad`.
    /// Off (openpi's way) they train the model to hold the final pose.
    pub mask_padded_actions: bool,
    /// How the action loss averages over a batch: per counted value (the default) or per
    /// sample first.
    pub action_loss_average: ActionLossAverage,
    /// The weight of human samples' action values relative to robot samples' in
    /// post-training's action loss (1 = the same; 0 = human samples train the intention
    /// only). Pre-training has human samples alone and ignores it.
    pub posttrain_human_action_weight: f64,
    /// Low-rank adapters instead of full fine-tuning (absent = every weight trains).
    pub lora: Option<LoraConfig>,
    /// Data parallelism across processes (`[train.distributed]`).
    pub distributed: DistributedConfig,
}

/// `[train.distributed]`: how a step's batch is shared out. Each rank computes the
/// losses and gradients of its contiguous share of the global batch (on `--threads`
/// threads), the gradients are summed over the ranks, and every rank takes the same
/// step: the global batch, its random draws and the loss do not depend on the number of
/// ranks. It changes how a run computes, not what it learns, so a run may resume under
/// another engine or rank count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DistributedConfig {
    /// "threads": one process (the threads of `--threads`). "mpi": the ranks `mpirun`
    /// starts, on one machine or several (a build with the `mpi` feature); started
    /// without `mpirun` it is a job of one rank. "burn": the CUDA GPUs of one machine
    /// (`devices`), one shard each, gradients summed with Burn's collective (NCCL; a
    /// build with the `cuda` feature, `--device cuda`).
    pub engine: DistributedEngine,
    /// The CUDA device indices of `engine = "burn"` (empty: every CUDA device); the
    /// model and its optimiser live on the first.
    pub devices: Vec<usize>,
    /// Gradient values per all-reduce call, in MiB of f32 (gradients are summed in
    /// buckets of this size, flattened in the model's parameter order).
    pub bucket_mib: f64,
}

impl Default for DistributedConfig {
    fn default() -> Self {
        DistributedConfig {
            engine: DistributedEngine::Threads,
            devices: Vec::new(),
            bucket_mib: 16.0,
        }
    }
}

impl DistributedConfig {
    /// `bucket_mib` in f32 values (at least one).
    pub fn bucket_len(&self) -> usize {
        ((self.bucket_mib * 1024.0 * 1024.0 / 4.0) as usize).max(1)
    }
}

/// `train.distributed.engine`.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DistributedEngine {
    #[default]
    Threads,
    Mpi,
    Burn,
}

impl DistributedEngine {
    /// The name a config gives it.
    pub fn as_str(self) -> &'static str {
        match self {
            DistributedEngine::Threads => "threads",
            DistributedEngine::Mpi => "mpi",
            DistributedEngine::Burn => "burn",
        }
    }
}

/// `[train.lora]`: LoRA adapters (Burn's `Lora`: `W + alpha / rank * A B`, B starting at 0)
/// on the projections named in `targets`. Every other weight is frozen, except the parts
/// listed in `fully_trained`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LoraConfig {
    pub rank: usize,
    /// The adapters' scale is `alpha / rank` (absent = `rank`, a scale of 1).
    #[serde(default)]
    pub alpha: Option<f64>,
    pub targets: Vec<LoraTarget>,
    #[serde(default)]
    pub fully_trained: Vec<TrainedPart>,
    /// Dropout on the adapters' input. Burn adds the adapter to the weight itself, where
    /// input dropout cannot act, so only 0 is accepted.
    #[serde(default)]
    pub dropout: f64,
}

/// Projections LoRA can adapt: the query, key, value and output projections of a
/// tower's attention, or its MLP's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LoraTarget {
    VisionAttention,
    VisionMlp,
    DecoderAttention,
    DecoderMlp,
    ExpertAttention,
    ExpertMlp,
}

impl LoraTarget {
    /// The tower the projections belong to.
    pub fn part(self) -> TrainedPart {
        match self {
            LoraTarget::VisionAttention | LoraTarget::VisionMlp => TrainedPart::Vision,
            LoraTarget::DecoderAttention | LoraTarget::DecoderMlp => TrainedPart::Decoder,
            LoraTarget::ExpertAttention | LoraTarget::ExpertMlp => TrainedPart::Expert,
        }
    }
}

/// Parts of the model that can be trained in full beside the adapters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrainedPart {
    Vision,
    Projector,
    Decoder,
    /// The intention start embedding, the intention token embedding and its classifier.
    Intention,
    /// The action expert with its state, action, time and embodiment projections.
    Expert,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            pretrain_lambda_intent: None,
            mask_padded_actions: false,
            action_loss_average: ActionLossAverage::default(),
            posttrain_human_action_weight: 1.0,
            lora: None,
            distributed: DistributedConfig::default(),
            grounding_steps: 0,
            grounding_batch_size: None,
            grounding_min_learning_rate: None,
            pretrain_steps: 0,
            steps: 2000,
            batch_size: 32,
            learning_rate: 1e-4,
            min_learning_rate: 1e-5,
            warmup_steps: 100,
            weight_decay: 0.0,
            grad_clip_norm: 1.0,
            ema_decay: None,
            frozen_backbone_steps: 0,
            checkpoint_every: 500,
            keep_every: None,
            init_from: None,
            init_vlm_from: None,
            init_pi0_from: None,
        }
    }
}

/// `[eval]`: closed-loop trial counts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// In-distribution trials (the paper: 20).
    pub trials_id: usize,
    /// Trials per out-of-distribution split (the paper: 10).
    pub trials_ood: usize,
    /// Seed of the evaluation scenes, separate from the training seed so that every
    /// variant faces the same trials.
    pub seed: u64,
    /// Held-out on-task human clips for the offline gaze and hand metrics.
    pub held_out_clips: usize,
    /// Robot scenes of the counterfactual-instruction test (each needs two objects).
    pub counterfactual_scenes: usize,
    /// Evaluate the EMA weights when the run keeps them.
    pub use_ema: bool,
    /// Closed loop with the instructed object's true projection (the plate once it is
    /// held) placed as the CoT tokens instead of the predicted ones: the upper bound of
    /// what intention can do for the action expert.
    pub oracle_intention: bool,
    /// Rollout videos: the first `videos` episodes of each split, and as many
    /// counterfactual pairs side by side, as MP4s with the intention drawn in (needs
    /// `ffmpeg`); 0 for none. `vlia eval --videos N` sets it.
    pub videos: usize,
    /// Side of the videos' frames in pixels: the head camera is rendered again at this
    /// size, so the picture is sharper than the model's input.
    pub video_size: u32,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            trials_id: 20,
            trials_ood: 10,
            seed: 1000,
            held_out_clips: 10,
            counterfactual_scenes: 20,
            use_ema: true,
            oracle_intention: false,
            videos: 0,
            video_size: 256,
        }
    }
}

fn default_embodiments() -> Vec<EmbodimentSpec> {
    vec![
        EmbodimentSpec {
            name: "human_hands".into(),
            layout: LayoutKind::ZeroPad,
        },
        EmbodimentSpec {
            name: "aloha".into(),
            layout: LayoutKind::ZeroPad,
        },
    ]
}
pub(crate) fn default_output_dir() -> PathBuf {
    PathBuf::from("runs")
}
impl Validate for ExperimentConfig {
    fn validate(&self, registry: &Registry) -> Vec<ConfigProblem> {
        let mut problems = Vec::new();
        self.run.check(&mut problems);
        self.model.check(&mut problems);
        check_embodiments(&self.embodiments, registry, "embodiments", &mut problems);
        self.data.check(&mut problems);
        self.train.check(&mut problems);
        self.eval.check(&mut problems);
        self.world
            .check(self.model.horizon, self.eval.scene_seeds(), &mut problems);
        self.check_sources(&mut problems);
        let c = ConfigChecker {
            prefix: "model",
            problems: &mut problems,
        };
        let mut d = ConfigChecker {
            prefix: "data",
            problems: c.problems,
        };
        match &self.data.norm_stats {
            NormStatsChoice::FromCheckpoint => d.check(self.train.init_from.is_some(), "norm_stats", || {
                "\"from_checkpoint\" keeps the statistics of the train.init_from checkpoint: set train.init_from, or use \"recompute\"".into()
            }),
            NormStatsChoice::File(path) => {
                d.check(!path.as_os_str().is_empty(), "norm_stats", || {
                    "must be \"recompute\", \"from_checkpoint\" or the path of a LeRobot meta/stats.json".into()
                });
                d.check(self.data.sources.robot.is_some(), "norm_stats", || {
                    format!(
                        "a stats.json ({}) gives the robot dataset's statistics: set [data.sources.robot], or use \"recompute\"",
                        path.display()
                    )
                });
            }
            NormStatsChoice::Recompute => {}
        }
        if self.data.shared_normalization {
            d.check(self.data.norm_stats == NormStatsChoice::Recompute, "shared_normalization", || {
                "pools the statistics this run recomputes: set data.norm_stats = \"recompute\", or leave shared_normalization out".into()
            });
            let aligned = self.embodiments.iter().any(|e| {
                e.name != vlia_embodiments::human_hands::NAME && e.layout == LayoutKind::Aligned
            });
            d.check(aligned, "shared_normalization", || {
                "pools every embodiment's statistics, which means something only where their dimensions mean the same: give the robot layout = \"aligned\" in [[embodiments]], or leave shared_normalization out".into()
            });
        }
        let mut c = ConfigChecker {
            prefix: "model",
            problems: d.problems,
        };
        c.check(
            self.model.intention_embedding != IntentionEmbedding::VocabularyTail
                || self.train.init_vlm_from.is_some()
                || self.train.init_pi0_from.is_some(),
            "intention_embedding",
            || {
                "vocabulary_tail copies rows of a pre-trained vocabulary: set train.init_vlm_from (a PaliGemma folder) or train.init_pi0_from, or use random or fourier".into()
            },
        );
        problems
    }
}

impl ExperimentConfig {
    /// The side of the square image the model takes: `model.image_size`, else
    /// `world.image_size`.
    pub fn image_size(&self) -> u32 {
        self.model.image_size.unwrap_or(self.world.image_size)
    }

    /// Each training phase must find data for the sources it mixes: pre-training reads
    /// in-the-wild human clips; post-training mixes on-task human clips and robot demos
    /// at `data.human_fraction`.
    /// Every camera the model takes besides the gaze camera comes from GazeWorld's
    /// wrist cameras or a dataset's camera map, and GazeWorld renders none it does not take.
    fn check_cameras(&self, problems: &mut Vec<ConfigProblem>) {
        let views = self.model.views();
        let rendered: Vec<&str> = self.world.cameras.iter().map(|c| c.name()).collect();
        let mut c = ConfigChecker {
            prefix: "model",
            problems,
        };
        for view in &views {
            let from_data = self
                .data
                .sources
                .entries()
                .any(|(_, d)| d.cameras.contains_key(view));
            c.check(from_data || rendered.contains(&view.as_str()), "cameras", || {
                format!(
                    "no source has camera `{view}`: GazeWorld renders it when world.cameras lists it (cam_left_wrist, cam_right_wrist), a dataset when its data.sources.*.cameras map names it"
                )
            });
        }
        let mut c = ConfigChecker {
            prefix: "world",
            problems: c.problems,
        };
        for name in &rendered {
            c.check(views.iter().any(|v| v == name), "cameras", || {
                format!(
                    "GazeWorld would render `{name}`, which the model does not take: add it to model.cameras, or take it out of world.cameras"
                )
            });
        }
    }

    fn check_sources(&self, problems: &mut Vec<ConfigProblem>) {
        self.check_cameras(problems);
        let mut c = ConfigChecker {
            prefix: "world",
            problems,
        };
        let (w, f) = (&self.world, self.data.human_fraction);
        let sources = &self.data.sources;
        for (key, steps) in [
            ("grounding_steps", self.train.grounding_steps),
            ("pretrain_steps", self.train.pretrain_steps),
        ] {
            if steps > 0 && sources.pretrain_human.is_none() {
                c.check(w.human_wild_clips > 0, "human_wild_clips", || {
                    format!(
                        "train.{key} = {steps} learns from in-the-wild clips: set at least 1, got 0"
                    )
                });
            }
        }
        if self.train.steps > 0 {
            let robot = sources.robot.is_some() || w.robot_demo_count() > 0;
            c.check(f >= 1.0 || robot, "robot_demos", || {
                format!(
                    "post-training draws a share {:.2} of robot samples (data.human_fraction = {f}): set at least 1 demo, or data.human_fraction = 1.0",
                    1.0 - f
                )
            });
            if f >= 1.0 && self.train.posttrain_human_action_weight <= 0.0 {
                c.problems.push(ConfigProblem::new(
                    "train.posttrain_human_action_weight",
                    format!(
                        "post-training draws human samples only (data.human_fraction = {f}), and a weight of 0 leaves their actions out: post-training would train no actions. Raise the weight, or lower data.human_fraction"
                    ),
                ));
            }
            let wild_share = self.data.posttrain_wild_share;
            let on_task = f * (1.0 - wild_share);
            let human = sources.posttrain_human.is_some() || w.human_on_task_clips > 0;
            c.check(on_task <= 0.0 || human, "human_on_task_clips", || {
                format!(
                    "post-training draws a share {on_task} of on-task human samples (data.human_fraction x (1 - data.posttrain_wild_share)): set at least 1 clip, data.human_fraction = 0.0 or data.posttrain_wild_share = 1.0"
                )
            });
            let wild = f * wild_share;
            let pretrain_human = sources.pretrain_human.is_some() || w.human_wild_clips > 0;
            c.check(wild <= 0.0 || pretrain_human, "human_wild_clips", || {
                format!(
                    "post-training draws a share {wild} of in-the-wild human samples (data.human_fraction x data.posttrain_wild_share): set at least 1 clip, or data.posttrain_wild_share = 0.0"
                )
            });
        }
        for (role, dataset) in sources.entries() {
            c.problems.extend(
                (!self.embodiments.iter().any(|e| e.name == dataset.embodiment)).then(|| {
                    ConfigProblem::new(
                        format!("data.sources.{}.embodiment", role.as_str()),
                        format!(
                            "`{}` is not in [[embodiments]]: add it there (its layout is the one the dataset's samples are written in)",
                            dataset.embodiment
                        ),
                    )
                }),
            );
        }
        let mut c = ConfigChecker {
            prefix: "train",
            problems: c.problems,
        };
        c.check(
            self.train.grounding_steps == 0
                || self.model.intention_head != IntentionHeadConfig::None,
            "grounding_steps",
            || {
                format!(
                    "grounding trains the intention tokens, and model.intention_head.kind = \"none\" has none: set train.grounding_steps = 0, got {}",
                    self.train.grounding_steps
                )
            },
        );
    }
}

impl RunConfig {
    pub fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = ConfigChecker {
            prefix: "run",
            problems,
        };
        let ok = !self.name.is_empty()
            && self
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "-_.".contains(ch))
            && !self.name.starts_with('.');
        c.check(ok, "name", || {
            format!(
                "`{}` is not a usable folder name: use letters, digits, `-`, `_` and `.`, not starting with `.`",
                self.name
            )
        });
    }
}

impl TrainConfig {
    /// The phases that run, in order, with their step counts.
    pub fn phase_steps(&self) -> Vec<(&'static str, usize)> {
        [
            ("grounding_steps", self.grounding_steps),
            ("pretrain_steps", self.pretrain_steps),
            ("steps", self.steps),
        ]
        .into_iter()
        .filter(|(_, n)| *n > 0)
        .collect()
    }

    pub fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = ConfigChecker {
            prefix: "train",
            problems,
        };
        let phases = self.phase_steps();
        c.check(!phases.is_empty(), "steps", || {
            "a run needs steps: set train.steps and/or train.pretrain_steps above 0".into()
        });
        c.check(
            self.grounding_steps == 0 || self.pretrain_steps + self.steps > 0,
            "grounding_steps",
            || {
                "grounding only prepares the intention for the phases that train actions: set train.pretrain_steps or train.steps above 0".into()
            },
        );
        c.at_least("batch_size", self.batch_size, 1);
        if let Some(b) = self.grounding_batch_size {
            c.at_least("grounding_batch_size", b, 1);
        }
        if let Some(l) = self.pretrain_lambda_intent {
            c.in_range("pretrain_lambda_intent", l, 0.0, 1e6);
        }
        c.in_range(
            "posttrain_human_action_weight",
            self.posttrain_human_action_weight,
            0.0,
            1e6,
        );
        c.positive("learning_rate", self.learning_rate);
        let floors = [
            ("min_learning_rate", Some(self.min_learning_rate)),
            (
                "grounding_min_learning_rate",
                self.grounding_min_learning_rate,
            ),
        ];
        for (key, floor) in floors {
            let Some(floor) = floor else { continue };
            c.check(
                floor.is_finite() && floor >= 0.0 && floor <= self.learning_rate,
                key,
                || {
                    format!(
                        "must be in [0, train.learning_rate = {}], got {floor}",
                        self.learning_rate
                    )
                },
            );
        }
        for (key, n) in &phases {
            c.check(self.warmup_steps <= *n, "warmup_steps", || {
                format!(
                    "must not exceed train.{key} ({n}): every phase warms up, got {}",
                    self.warmup_steps
                )
            });
        }
        if let Some((key, n)) = phases.iter().find(|(key, _)| *key != "grounding_steps") {
            c.check(
                self.frozen_backbone_steps <= *n,
                "frozen_backbone_steps",
                || {
                    format!(
                        "must not exceed the first phase that trains actions, train.{key} ({n}), got {}",
                        self.frozen_backbone_steps
                    )
                },
            );
        }
        let starts = [
            ("init_from", self.init_from.is_some()),
            ("init_vlm_from", self.init_vlm_from.is_some()),
            ("init_pi0_from", self.init_pi0_from.is_some()),
        ];
        let given: Vec<&str> = starts.iter().filter(|s| s.1).map(|s| s.0).collect();
        c.check(given.len() <= 1, given.last().copied().unwrap_or(""), || {
            format!(
                "train.{} are starting points of their own: set one (init_from: a VLIA checkpoint, every weight; init_vlm_from: a Hugging Face PaliGemma folder, the VLM; init_pi0_from: a LeRobot pi0 checkpoint, the VLM and the expert), not both",
                given.join(" and train.")
            )
        });
        c.check(
            self.distributed.devices.is_empty()
                || self.distributed.engine == DistributedEngine::Burn,
            "distributed.devices",
            || "lists the GPUs of engine = \"burn\" only: remove it, or set train.distributed.engine = \"burn\"".into(),
        );
        let bucket = self.distributed.bucket_mib;
        c.check(
            bucket.is_finite() && (1.0 / 1024.0..=4096.0).contains(&bucket),
            "distributed.bucket_mib",
            || format!("must be between 1/1024 (1 KiB) and 4096 MiB, got {bucket}"),
        );
        if let Some(lora) = &self.lora {
            c.at_least("lora.rank", lora.rank, 1);
            // Wider than any weight's side (PaliGemma-3B's widest is 16,384; a rank above a
            // side adds nothing): refused before the adapters are allocated.
            c.check(lora.rank <= 4096, "lora.rank", || {
                format!("must be at most 4096, got {}", lora.rank)
            });
            if let Some(alpha) = lora.alpha {
                c.check(alpha.is_finite() && alpha > 0.0, "lora.alpha", || {
                    format!("must be a positive number, got {alpha}")
                });
            }
            c.check(!lora.targets.is_empty(), "lora.targets", || {
                "name at least one of vision_attention, vision_mlp, decoder_attention, decoder_mlp, expert_attention, expert_mlp".into()
            });
            c.check(lora.dropout == 0.0, "lora.dropout", || {
                format!(
                    "Burn's LoRA adds its low-rank product to the weight itself, where dropout on the input cannot act: only 0 is supported, got {}",
                    lora.dropout
                )
            });
            if let Some(both) = lora
                .targets
                .iter()
                .find(|t| lora.fully_trained.contains(&t.part()))
            {
                c.check(false, "lora.fully_trained", || {
                    format!(
                        "{} is adapted with LoRA, but its whole tower is listed as fully trained: choose one",
                        serde_json::to_string(both).unwrap_or_default()
                    )
                });
            }
            // The warm-up freezes the backbone and the intention head, adapters included:
            // under LoRA only an expert that LoRA trains is left to learn from.
            let expert_trains = lora.fully_trained.contains(&TrainedPart::Expert)
                || lora.targets.iter().any(|t| t.part() == TrainedPart::Expert);
            c.check(
                self.frozen_backbone_steps == 0 || expert_trains,
                "frozen_backbone_steps",
                || {
                    format!(
                        "the warm-up trains only the action expert, and under [train.lora] the expert trains only when lora.fully_trained lists \"expert\" or lora.targets adapts it (expert_attention, expert_mlp): add one of those or set frozen_backbone_steps = 0, got {}",
                        self.frozen_backbone_steps
                    )
                },
            );
        }
        c.at_least("checkpoint_every", self.checkpoint_every, 1);
        if let Some(keep) = self.keep_every {
            c.check(
                keep > 0 && keep % self.checkpoint_every == 0,
                "keep_every",
                || {
                    format!(
                        "must be a positive multiple of train.checkpoint_every ({}), got {keep}",
                        self.checkpoint_every
                    )
                },
            );
        }
        c.in_range("weight_decay", self.weight_decay, 0.0, 1.0);
        c.positive("grad_clip_norm", self.grad_clip_norm);
        if let Some(decay) = self.ema_decay {
            c.check(
                decay.is_finite() && decay > 0.0 && decay < 1.0,
                "ema_decay",
                || format!("must be in (0, 1), got {decay}"),
            );
        }
    }
}

/// Bounds of `eval.video_size`: text needs about 100 pixels, and a frame larger than
/// 2048 pixels a side costs more to render than the episode it shows.
pub const MIN_VIDEO_SIZE: u32 = 96;
pub const MAX_VIDEO_SIZE: u32 = 2048;

impl EvalConfig {
    /// The scene seeds evaluation draws: `seed` on, as many as the larger split.
    pub fn scene_seeds(&self) -> std::ops::Range<u64> {
        self.seed
            ..self
                .seed
                .saturating_add(self.trials_id.max(self.trials_ood) as u64)
    }

    pub fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = ConfigChecker {
            prefix: "eval",
            problems,
        };
        c.at_least("trials_id", self.trials_id, 1);
        c.at_least("trials_ood", self.trials_ood, 1);
        c.at_least("held_out_clips", self.held_out_clips, 1);
        c.check(
            (MIN_VIDEO_SIZE..=MAX_VIDEO_SIZE).contains(&self.video_size),
            "video_size",
            || {
                format!(
                    "must be in [{MIN_VIDEO_SIZE}, {MAX_VIDEO_SIZE}] pixels, got {}",
                    self.video_size
                )
            },
        );
        let most = self.trials_id.max(self.trials_ood);
        c.check(self.videos <= most, "videos", || {
            format!(
                "{} videos per split, but no split has more than {most} episodes (trials_id, trials_ood)",
                self.videos
            )
        });
    }
}

#[cfg(test)]
mod load_tests {
    //! The loader's located errors, on the experiment config.
    use std::path::Path;

    use vlia_core::config_load::{ConfigError, load_config, parse_config};

    use super::*;

    fn parse(text: &str) -> Result<ExperimentConfig, ConfigError> {
        // An empty registry is enough for syntax-level tests; embodiment checks use
        // `embodiments = [...]` only where noted.
        let mut registry = Registry::new();
        for name in ["human_hands", "aloha"] {
            registry
                .register(name, "test", &[vlia_core::LayoutKind::ZeroPad], |_| {
                    Err(vlia_core::CoreError::invalid("not built in this test"))
                })
                .unwrap();
        }
        parse_config(text, "test.toml", &registry)
    }

    #[test]
    fn misspelt_key_names_key_line_and_suggestion() {
        let err = parse("[run]\nname = \"x\"\n\n[model]\nhorizn = 8\n").unwrap_err();
        let p = &err.problems[0];
        assert_eq!(p.key_path, "model.horizn");
        assert_eq!((p.line, p.column), (Some(5), Some(1)));
        assert!(
            p.message.contains("did you mean `horizon`?"),
            "{}",
            p.message
        );
        assert!(
            err.to_string()
                .starts_with("test.toml:5:1: `model.horizn`: unknown field")
        );
    }

    #[test]
    fn invalid_values_are_all_reported_with_lines() {
        let text = "[run]\nname = \"x\"\n[model]\nhorizon = 0\nintention_dropout = 1.5\n[train]\nsteps = 10\nwarmup_steps = 20\n";
        let err = parse(text).unwrap_err();
        let found: Vec<_> = err
            .problems
            .iter()
            .map(|p| (p.key_path.as_str(), p.line))
            .collect();
        assert_eq!(
            found,
            vec![
                ("model.horizon", Some(4)),
                ("model.intention_dropout", Some(5)),
                ("train.warmup_steps", Some(8)),
            ]
        );
        assert!(err.problems[0].message.contains("at least 1, got 0"));
    }

    #[test]
    fn engine_names_are_the_config_spellings() {
        for engine in [
            DistributedEngine::Threads,
            DistributedEngine::Mpi,
            DistributedEngine::Burn,
        ] {
            let config = DistributedConfig {
                engine,
                ..DistributedConfig::default()
            };
            let text = toml::to_string(&config).unwrap();
            assert!(
                text.contains(&format!("engine = \"{}\"", engine.as_str())),
                "{text}"
            );
        }
    }

    #[test]
    fn unknown_embodiment_and_layout_point_at_the_entry() {
        let text = "[run]\nname = \"x\"\n\n[[embodiments]]\nname = \"human_hands\"\n\n[[embodiments]]\nname = \"alloha\"\n";
        let err = parse(text).unwrap_err();
        let p = &err.problems[0];
        assert_eq!(p.key_path, "embodiments[1].name");
        assert_eq!(p.line, Some(8));
        assert!(p.message.contains("did you mean `aloha`?"), "{}", p.message);
        let text = "[run]\nname = \"x\"\n[[embodiments]]\nname = \"aloha\"\nlayout = \"aligned\"\n";
        let err = parse(text).unwrap_err();
        assert_eq!(err.problems[0].key_path, "embodiments[0].layout");
        assert_eq!(err.problems[0].line, Some(5));
        let text = "[run]\nname = \"x\"\n[[embodiments]]\nname = \"aloha\"\nlayout = \"padded\"\n";
        let err = parse(text).unwrap_err();
        assert_eq!(err.problems[0].key_path, "embodiments[0].layout");
        assert!(err.problems[0].message.contains("unknown variant `padded`"));
    }

    #[test]
    fn syntax_errors_type_errors_and_missing_sections() {
        let err = parse("[run\nname = 1").unwrap_err();
        assert_eq!(err.problems[0].line, Some(1));
        let err = parse("[run]\nname = \"x\"\nseed = \"seven\"\n").unwrap_err();
        assert_eq!(err.problems[0].key_path, "run.seed");
        assert_eq!(err.problems[0].line, Some(3));
        let err = parse("[model]\nhorizon = 4\n").unwrap_err();
        assert!(
            err.problems[0].message.contains("missing field `run`"),
            "{err}"
        );
        let err =
            parse("[run]\nname = \"x\"\n[model.intention_head]\nkind = \"axis_bins\"\nbins = 1\n")
                .unwrap_err();
        assert_eq!(err.problems[0].key_path, "model.intention_head.bins");
        assert_eq!(err.problems[0].line, Some(5));
        let err = parse("[run]\nname = \"x\"\n[model.intention_head]\nkind = \"grid_bins\"\nbins = 8\nextra = 2\n").unwrap_err();
        assert!(
            err.problems[0].message.contains("unknown field `extra`"),
            "{err}"
        );
    }

    #[test]
    fn robot_demo_seeds_may_not_overlap_evaluation_seeds() {
        let err =
            parse("[run]\nname = \"x\"\n[world]\nseed = 995\n[eval]\nseed = 1000\n").unwrap_err();
        assert_eq!(err.problems[0].key_path, "world.seed");
        assert_eq!(err.problems[0].line, Some(4));
        assert!(err.problems[0].message.contains("overlap"), "{err}");
        assert!(parse("[run]\nname = \"x\"\n[world]\nseed = 980\n").is_ok());
    }

    #[test]
    fn a_good_config_parses_with_defaults() {
        let c = parse("[run]\nname = \"ok\"\n").unwrap();
        assert_eq!(c.model.horizon, 16);
        assert_eq!(c.embodiments.len(), 2);
        assert!((c.model.lambda_intent - 0.1).abs() < 1e-12);
    }

    #[test]
    fn unreadable_file_is_a_config_error() {
        let err =
            load_config::<ExperimentConfig>(Path::new("/nonexistent/x.toml"), &Registry::new())
                .unwrap_err();
        assert!(
            err.to_string()
                .contains("/nonexistent/x.toml: cannot read the file")
        );
    }
}
