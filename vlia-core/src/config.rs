//! Experiment configuration: serde types for every TOML section and their validation.
//!
//! Every section rejects unknown keys (`deny_unknown_fields`), so a misspelt key is an
//! error, not a silently ignored setting. [`crate::config_load`] turns parse and
//! validation problems into messages that name the file, the line and the key path.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::augment::AugmentConfig;
use crate::data_sources::DataSourcesConfig;
use crate::embodiment::LayoutKind;
use crate::gaze_filter::GazeFilterConfig;
use crate::normalization::NormMode;
use crate::registry::Registry;

/// One problem found in a config, located by its key path (`model.horizon`,
/// `embodiments[1].name`). The loader adds line and column.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigProblem {
    pub key_path: String,
    pub message: String,
}

impl ConfigProblem {
    pub fn new(key_path: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigProblem {
            key_path: key_path.into(),
            message: message.into(),
        }
    }
}

/// Config types that can check themselves beyond what their types already enforce.
pub trait Validate {
    /// Every problem found (empty when the config is valid).
    fn validate(&self, registry: &Registry) -> Vec<ConfigProblem>;
}

/// A whole experiment: one `vlia train` / `vlia eval` run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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

/// Model size presets.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModelPreset {
    /// For unit tests: a second or so per forward pass on one core.
    #[serde(rename = "tiny")]
    Tiny,
    /// Between `tiny` and `small`: wider and deeper than `tiny` at a few times its step
    /// cost, for runs of tens of CPU minutes.
    #[serde(rename = "base")]
    Base,
    /// The embedded default (64x64 images).
    #[default]
    #[serde(rename = "small")]
    Small,
    /// PaliGemma-3B-224 sizes.
    #[serde(rename = "paligemma-3b-224")]
    PaliGemma3b224,
}

/// How the intention (gaze) is turned into tokens.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum IntentionHeadConfig {
    /// Two tokens, x then y, each one of `bins` bins per axis.
    AxisBins { bins: u32 },
    /// One token naming a cell of a `bins` x `bins` grid.
    GridBins { bins: u32 },
    /// PaliGemma's `<locNNNN>` tokens (1024 bins per axis, y then x).
    LocTokens,
    /// No intention tokens (a pi0-like baseline).
    None,
}

impl Default for IntentionHeadConfig {
    fn default() -> Self {
        IntentionHeadConfig::AxisBins { bins: 32 }
    }
}

/// What conditions the action expert on samples without gaze labels (robot data).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotIntention {
    /// The model's own predicted intention tokens (no gradient through the choice).
    #[default]
    Predicted,
    /// No intention tokens.
    None,
    /// The simulator's true intention of each robot frame (the instructed object's
    /// projection, the plate's once it is held) as the tokens the expert sees; the
    /// intention loss still ignores robot samples, which have no gaze labels. Only
    /// simulated data knows it.
    Oracle,
}

/// `[model]`: architecture and losses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    #[serde(default)]
    pub preset: ModelPreset,
    /// Action horizon H (steps per chunk).
    #[serde(default = "default_horizon")]
    pub horizon: usize,
    /// Predict intention before acting at inference (chain of thought).
    #[serde(default = "default_true")]
    pub cot: bool,
    /// Euler steps of the flow at inference.
    #[serde(default = "default_euler_steps")]
    pub euler_steps: usize,
    #[serde(default = "default_lambda_action")]
    pub lambda_action: f64,
    #[serde(default = "default_lambda_intent")]
    pub lambda_intent: f64,
    /// Probability of hiding the intention tokens from the expert in a training sample.
    #[serde(default)]
    pub intention_dropout: f64,
    #[serde(default)]
    pub robot_intention: RobotIntention,
    #[serde(default)]
    pub intention_head: IntentionHeadConfig,
    /// How a gaze point is read from the predicted token distribution.
    #[serde(default)]
    pub intention_decode: IntentionDecode,
    /// How the intention tokens' embedding table starts (it is learned either way).
    #[serde(default)]
    pub intention_embedding: IntentionEmbedding,
    /// Sizes that replace the preset's (absent = the preset's).
    #[serde(default)]
    pub size: ModelSize,
    /// Gaussian label smoothing of the intention targets: sigma in pixels of the model's
    /// image (0 = one-hot targets, the paper's plain cross-entropy). See
    /// `IntentionHead::soft_targets`.
    #[serde(default)]
    pub intention_label_sigma_px: f64,
    /// A Hugging Face `tokenizer.json` of PaliGemma's kind. Prompts are built as
    /// PaliGemma's processor does: `<bos>`, the instruction, `"\n"`. Absent: a word
    /// tokenizer over `model.vocabulary`.
    #[serde(default)]
    pub tokenizer: Option<PathBuf>,
    /// The words of the word tokenizer used without `model.tokenizer`. Absent: GazeWorld's
    /// vocabulary when the run draws on GazeWorld, else the words of the datasets'
    /// instructions (written into the run's checkpoints, so they load on their own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vocabulary: Option<Vec<String>>,
    /// The side of the square image the model takes, in pixels. Absent: GazeWorld's
    /// render size, `world.image_size`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_size: Option<u32>,
}

/// The starting point of the intention tokens' embedding table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntentionEmbedding {
    /// Independent random rows: a bin no training sample used stays random, so the
    /// expert cannot act on it.
    #[default]
    Random,
    /// Fourier features of the point each token names: neighbouring bins start with
    /// neighbouring embeddings, so an intention at a position no demonstration had still
    /// means a place (as PaliGemma's pre-trained `<loc>` tokens do).
    Fourier,
    /// The embedding rows of the vocabulary's last ids, in reverse order (class 0 takes
    /// the last id), as the GazeVLA authors reuse PaliGemma's last 224 ids for gaze bins.
    /// Meaningful only for a VLM loaded with `train.init_vlm_from`, which it requires.
    VocabularyTail,
}

/// How the predicted intention is read out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntentionDecode {
    /// The centre of each token's most likely bin (the CoT tokens the expert sees).
    #[default]
    Argmax,
    /// The expected point under each token's distribution (later tokens conditioned on
    /// the argmax of earlier ones); the expert still sees the argmax tokens.
    Expected,
}

/// How the action loss averages its squared errors over a batch (`train.action_loss_average`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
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

/// `[model.size]`: per-tower sizes over the preset. The action expert shares attention
/// with the decoder, so its depth and heads follow the decoder's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSize {
    pub patch_size: Option<usize>,
    pub vision_width: Option<usize>,
    pub vision_depth: Option<usize>,
    pub vision_heads: Option<usize>,
    pub vision_mlp: Option<usize>,
    pub decoder_width: Option<usize>,
    pub decoder_depth: Option<usize>,
    pub decoder_heads: Option<usize>,
    pub decoder_kv_heads: Option<usize>,
    pub decoder_head_dim: Option<usize>,
    pub decoder_mlp: Option<usize>,
    pub expert_width: Option<usize>,
    pub expert_mlp: Option<usize>,
    /// Rows of the decoder's embedding table (absent = the tokenizer's vocabulary size;
    /// published checkpoints pad it, e.g. PaliGemma's 257,152 tokens to 257,216 rows).
    pub vocab_size: Option<usize>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            preset: ModelPreset::default(),
            horizon: default_horizon(),
            cot: true,
            euler_steps: default_euler_steps(),
            lambda_action: default_lambda_action(),
            lambda_intent: default_lambda_intent(),
            intention_dropout: 0.0,
            robot_intention: RobotIntention::default(),
            intention_head: IntentionHeadConfig::default(),
            intention_decode: IntentionDecode::default(),
            intention_embedding: IntentionEmbedding::default(),
            size: ModelSize::default(),
            intention_label_sigma_px: 0.0,
            tokenizer: None,
            vocabulary: None,
            image_size: None,
        }
    }
}

/// `[[embodiments]]`: a registered body and its layout.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbodimentSpec {
    pub name: String,
    #[serde(default)]
    pub layout: LayoutKind,
}

/// `[data]`: processing and mixing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    #[serde(default)]
    pub normalization: NormMode,
    /// Share of human samples in post-training batches (0.5 is the paper's 1:1).
    #[serde(default = "default_human_fraction")]
    pub human_fraction: f64,
    /// Video frame rate that gaze streams are resampled to.
    #[serde(default = "default_fps")]
    pub fps: f64,
    #[serde(default)]
    pub gaze_filter: GazeFilterConfig,
    /// Synchronised image + gaze augmentation of training samples; absent = none.
    #[serde(default)]
    pub augment: Option<AugmentConfig>,
    /// Learn actions relative to the current state on each embodiment's `delta_mask`
    /// (the authors' convention); false = absolute actions.
    #[serde(default = "default_true")]
    pub delta_actions: bool,
    /// Share of human draws (both phases) taken from *intention frames*: the eyes on the
    /// named object while the hand still rests, the only frames where the gaze can be
    /// known from the instruction alone. Absent = every frame equally likely (intention
    /// frames are then about a fifth of GazeWorld's clips; training prints the figure).
    #[serde(default)]
    pub intention_share: Option<f64>,
    /// Share of post-training's human draws taken from the pre-training human data (the
    /// in-the-wild clips, or `data.sources.pretrain_human`) instead of the on-task clips.
    /// The paper post-trains on "a small amount of robot data and large-scale human data"
    /// that gives "diverse supervision across object categories, object positions, and
    /// scenes"; 0 = on-task clips only (50 scenes in the ablation, which 400 steps fit at
    /// the cost of the held-out intention: the lab notebook, 2026-12-17).
    #[serde(default)]
    pub posttrain_wild_share: f64,
    /// Datasets on disk in place of GazeWorld's demonstrations, per role (absent roles
    /// keep GazeWorld's).
    #[serde(default)]
    pub sources: DataSourcesConfig,
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            normalization: NormMode::default(),
            human_fraction: default_human_fraction(),
            fps: default_fps(),
            gaze_filter: GazeFilterConfig::default(),
            augment: None,
            delta_actions: true,
            intention_share: None,
            posttrain_wild_share: 0.0,
            sources: DataSourcesConfig::default(),
        }
    }
}

/// `[train]`: optimisation. A run is up to three phases: grounding (`grounding_steps`,
/// 0 = none: the intention loss alone, on the intention frames of the in-the-wild clips),
/// pre-training on in-the-wild human clips (`pretrain_steps`, 0 = none), then
/// post-training on robot and human samples mixed by `data.human_fraction`, the human ones
/// on-task or, at `data.posttrain_wild_share`, in the wild (`steps`). Each phase has its
/// own warm-up and cosine decay and starts with a fresh optimiser, as the paper trains
/// them separately.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Gaze-first steps before pre-training: only the intention loss (weight 1, the action
    /// expert not run), only on the intention frames of the in-the-wild clips (eyes on
    /// the named object, hand at rest). Under the joint loss a deep decoder stays on the
    /// "look at the plate" plateau for thousands of steps (the lab notebook, 2026-12-15).
    #[serde(default)]
    pub grounding_steps: usize,
    /// Batch size of the grounding phase (absent = `batch_size`). Leaving the plateau
    /// takes optimiser steps more than samples, so smaller grounding batches buy steps
    /// (the lab notebook, 2026-12-15).
    #[serde(default)]
    pub grounding_batch_size: Option<usize>,
    /// Where the grounding phase's cosine ends (absent = `min_learning_rate`; equal to
    /// `learning_rate` = a constant rate after warm-up). A constant 1e-3 left the plateau
    /// at 750 steps and reached 4.3% error at 2,000, against 9.9% for the cosine to 1e-4
    /// (the lab notebook, 2026-12-15).
    #[serde(default)]
    pub grounding_min_learning_rate: Option<f64>,
    /// Pre-training steps on in-the-wild human data (0 = no pre-training).
    #[serde(default)]
    pub pretrain_steps: usize,
    /// Post-training steps (robot + on-task human data).
    #[serde(default = "default_steps")]
    pub steps: usize,
    #[serde(default = "default_batch_size")]
    pub batch_size: usize,
    /// Peak learning rate after warm-up.
    #[serde(default = "default_learning_rate")]
    pub learning_rate: f64,
    /// Learning rate the cosine decays to at the end of each phase.
    #[serde(default = "default_min_learning_rate")]
    pub min_learning_rate: f64,
    /// Linear warm-up steps at the start of each phase.
    #[serde(default = "default_warmup_steps")]
    pub warmup_steps: usize,
    #[serde(default)]
    pub weight_decay: f64,
    /// Clip the *global* gradient norm to this value.
    #[serde(default = "default_grad_clip_norm")]
    pub grad_clip_norm: f64,
    /// Decay of an exponential moving average of the weights; absent = no EMA.
    #[serde(default)]
    pub ema_decay: Option<f64>,
    /// Steps at the start of the first phase that trains actions (pre-training, else
    /// post-training; grounding comes before them) with the vision tower and VLM
    /// (intention head included) frozen, so that only the action expert trains (the
    /// paper's warm-up).
    #[serde(default)]
    pub frozen_backbone_steps: usize,
    /// Write a checkpoint every this many steps (and always at the end of a phase).
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: usize,
    /// Keep the checkpoints of steps that are multiples of this (for learning curves of
    /// held-out metrics); others are removed once a newer one is written.
    #[serde(default)]
    pub keep_every: Option<usize>,
    /// Start from the model weights of this checkpoint (e.g. a shared pre-training);
    /// optimiser and step start fresh.
    #[serde(default)]
    pub init_from: Option<PathBuf>,
    /// Start the VLM (vision tower, projector, decoder) from a Hugging Face PaliGemma
    /// folder: `config.json` with `model.safetensors` or with
    /// `model.safetensors.index.json` and its shards, f32/f16/bf16. The action expert and
    /// the intention head start fresh. The model's sizes must be the checkpoint's.
    #[serde(default)]
    pub init_vlm_from: Option<PathBuf>,
    /// Start from a LeRobot PyTorch pi0 checkpoint (a `pretrained_model` folder or its
    /// `model.safetensors`): the VLM, the action expert's blocks and its time MLP. The
    /// 32-D state and action projections and the intention head start fresh.
    #[serde(default)]
    pub init_pi0_from: Option<PathBuf>,
    /// `model.lambda_intent` for the pre-training phase (absent = the same as
    /// post-training). Pre-training is where gaze labels are plentiful.
    #[serde(default)]
    pub pretrain_lambda_intent: Option<f64>,
    /// Leave the padded steps of action chunks (past an episode's end, repeating its last
    /// action) out of the action loss, as LeRobot's policies do with `action_is_pad`.
    /// Off (openpi's way) they train the model to hold the final pose.
    #[serde(default)]
    pub mask_padded_actions: bool,
    /// How the action loss averages over a batch: per counted value (the default) or per
    /// sample first.
    #[serde(default)]
    pub action_loss_average: ActionLossAverage,
    /// The weight of human samples' action values relative to robot samples' in
    /// post-training's action loss (1 = the same; 0 = human samples train the intention
    /// only). Pre-training has human samples alone and ignores it.
    #[serde(default = "default_one")]
    pub posttrain_human_action_weight: f64,
    /// Low-rank adapters instead of full fine-tuning (absent = every weight trains).
    #[serde(default)]
    pub lora: Option<LoraConfig>,
}

/// `[train.lora]`: LoRA adapters (Burn's `Lora`: `W + alpha / rank * A B`, B starting at 0)
/// on the projections named in `targets`. Every other weight is frozen, except the parts
/// listed in `fully_trained`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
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
            grounding_steps: 0,
            grounding_batch_size: None,
            grounding_min_learning_rate: None,
            pretrain_steps: 0,
            steps: default_steps(),
            batch_size: default_batch_size(),
            learning_rate: default_learning_rate(),
            min_learning_rate: default_min_learning_rate(),
            warmup_steps: default_warmup_steps(),
            weight_decay: 0.0,
            grad_clip_norm: default_grad_clip_norm(),
            ema_decay: None,
            frozen_backbone_steps: 0,
            checkpoint_every: default_checkpoint_every(),
            keep_every: None,
            init_from: None,
            init_vlm_from: None,
            init_pi0_from: None,
        }
    }
}

/// `[eval]`: closed-loop trial counts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// In-distribution trials (the paper: 20).
    #[serde(default = "default_trials_id")]
    pub trials_id: usize,
    /// Trials per out-of-distribution split (the paper: 10).
    #[serde(default = "default_trials_ood")]
    pub trials_ood: usize,
    /// Seed of the evaluation scenes, separate from the training seed so that every
    /// variant faces the same trials.
    #[serde(default = "default_eval_seed")]
    pub seed: u64,
    /// Held-out on-task human clips for the offline gaze and hand metrics.
    #[serde(default = "default_held_out_clips")]
    pub held_out_clips: usize,
    /// Robot scenes of the counterfactual-instruction test (each needs two objects).
    #[serde(default = "default_counterfactual_scenes")]
    pub counterfactual_scenes: usize,
    /// Evaluate the EMA weights when the run keeps them.
    #[serde(default = "default_true")]
    pub use_ema: bool,
    /// Closed loop with the instructed object's true projection (the plate once it is
    /// held) placed as the CoT tokens instead of the predicted ones: the upper bound of
    /// what intention can do for the action expert.
    #[serde(default)]
    pub oracle_intention: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            trials_id: default_trials_id(),
            trials_ood: default_trials_ood(),
            seed: default_eval_seed(),
            held_out_clips: default_held_out_clips(),
            counterfactual_scenes: default_counterfactual_scenes(),
            use_ema: true,
            oracle_intention: false,
        }
    }
}

/// `[world]`: the embedded GazeWorld benchmark's data generation and closed-loop settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// Side of the square head-camera images, pixels.
    #[serde(default = "default_image_size")]
    pub image_size: u32,
    /// Horizontal field of view of the head camera, degrees.
    #[serde(default = "default_fov")]
    pub fov_deg: f64,
    /// First scene seed of generated demonstrations (robot demos use `seed .. seed + robot_demos`).
    #[serde(default)]
    pub seed: u64,
    /// On-task human demonstrations (post-training).
    #[serde(default = "default_human_on_task")]
    pub human_on_task_clips: usize,
    /// In-the-wild human clips (pre-training).
    #[serde(default = "default_human_wild")]
    pub human_wild_clips: usize,
    /// Robot (ALOHA) demonstrations, in distribution only (the paper: 10 robot vs 50 human).
    #[serde(default = "default_robot_demos")]
    pub robot_demos: usize,
    /// Human clips per scene, each naming another of its objects (1 = every clip has a
    /// scene of its own). Above 1, the same table is seen with different instructions,
    /// as a real kitchen is, so a model cannot tell the gaze target from the scene
    /// alone and must read the instruction. Held-out clips always use 1.
    #[serde(default = "default_tasks_per_scene")]
    pub tasks_per_scene: usize,
    /// Range of the first look's length in human clips, seconds (its labels are invalid).
    #[serde(default = "default_first_look")]
    pub first_look_s: [f64; 2],
    /// Range of the time from the eyes' landing on the named object to the hand's
    /// movement onset, seconds (Land, Mennie & Rusted 1999: 0.56 s mean lead).
    #[serde(default = "default_eye_hand_latency")]
    pub eye_hand_latency_s: [f64; 2],
    /// Actions of each chunk executed before the policy is queried again.
    #[serde(default = "default_execute_steps")]
    pub execute_steps: usize,
    /// Step budget of a closed-loop episode (30 steps per second).
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            image_size: default_image_size(),
            fov_deg: default_fov(),
            seed: 0,
            human_on_task_clips: default_human_on_task(),
            human_wild_clips: default_human_wild(),
            robot_demos: default_robot_demos(),
            tasks_per_scene: default_tasks_per_scene(),
            first_look_s: default_first_look(),
            eye_hand_latency_s: default_eye_hand_latency(),
            execute_steps: default_execute_steps(),
            max_steps: default_max_steps(),
        }
    }
}

fn default_image_size() -> u32 {
    64
}
fn default_fov() -> f64 {
    60.0
}
fn default_human_on_task() -> usize {
    50
}
fn default_human_wild() -> usize {
    200
}
fn default_robot_demos() -> usize {
    10
}

fn default_tasks_per_scene() -> usize {
    1
}
fn default_first_look() -> [f64; 2] {
    [0.1, 0.2]
}
fn default_eye_hand_latency() -> [f64; 2] {
    [0.4, 0.7]
}
fn default_execute_steps() -> usize {
    8
}
fn default_max_steps() -> usize {
    300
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
fn default_output_dir() -> PathBuf {
    PathBuf::from("runs")
}
fn default_true() -> bool {
    true
}
fn default_one() -> f64 {
    1.0
}
fn default_horizon() -> usize {
    16
}
fn default_euler_steps() -> usize {
    10
}
fn default_lambda_action() -> f64 {
    1.0
}
fn default_lambda_intent() -> f64 {
    0.1
}
fn default_human_fraction() -> f64 {
    0.5
}
fn default_fps() -> f64 {
    crate::gaze_resample::DEFAULT_FPS
}
fn default_steps() -> usize {
    2000
}
fn default_batch_size() -> usize {
    32
}
fn default_learning_rate() -> f64 {
    1e-4
}
fn default_min_learning_rate() -> f64 {
    1e-5
}
fn default_checkpoint_every() -> usize {
    500
}
fn default_held_out_clips() -> usize {
    10
}
fn default_counterfactual_scenes() -> usize {
    20
}
fn default_warmup_steps() -> usize {
    100
}
fn default_grad_clip_norm() -> f64 {
    1.0
}
fn default_trials_id() -> usize {
    20
}
fn default_trials_ood() -> usize {
    10
}
fn default_eval_seed() -> u64 {
    1000
}

/// Collects problems with a key-path prefix.
struct Checker<'a> {
    prefix: &'a str,
    problems: &'a mut Vec<ConfigProblem>,
}

impl Checker<'_> {
    fn check(&mut self, ok: bool, key: &str, message: impl FnOnce() -> String) {
        if !ok {
            let path = if self.prefix.is_empty() {
                key.to_string()
            } else {
                format!("{}.{key}", self.prefix)
            };
            self.problems.push(ConfigProblem::new(path, message()));
        }
    }

    fn at_least(&mut self, key: &str, value: usize, min: usize) {
        self.check(value >= min, key, || {
            format!("must be at least {min}, got {value}")
        });
    }

    fn in_range(&mut self, key: &str, value: f64, lo: f64, hi: f64) {
        self.check(value.is_finite() && value >= lo && value <= hi, key, || {
            format!("must be in [{lo}, {hi}], got {value}")
        });
    }

    fn positive(&mut self, key: &str, value: f64) {
        self.check(value.is_finite() && value > 0.0, key, || {
            format!("must be a positive number, got {value}")
        });
    }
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
        self.world.check(&self.model, &self.eval, &mut problems);
        self.check_sources(&mut problems);
        let mut c = Checker {
            prefix: "model",
            problems: &mut problems,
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
    fn check_sources(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = Checker {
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
            let robot = sources.robot.is_some() || w.robot_demos > 0;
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
        let mut c = Checker {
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
    fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = Checker {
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

impl ModelConfig {
    fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = Checker {
            prefix: "model",
            problems,
        };
        c.at_least("horizon", self.horizon, 1);
        c.check(self.horizon <= 1024, "horizon", || {
            format!("must be at most 1024, got {}", self.horizon)
        });
        c.at_least("euler_steps", self.euler_steps, 1);
        c.in_range("lambda_action", self.lambda_action, 0.0, 1e6);
        c.in_range(
            "intention_label_sigma_px",
            self.intention_label_sigma_px,
            0.0,
            1e4,
        );
        c.in_range("lambda_intent", self.lambda_intent, 0.0, 1e6);
        c.in_range("intention_dropout", self.intention_dropout, 0.0, 1.0);
        match self.intention_head {
            IntentionHeadConfig::AxisBins { bins } => {
                c.check((2..=4096).contains(&bins), "intention_head.bins", || {
                    format!("must be in [2, 4096] bins per axis, got {bins}")
                });
            }
            IntentionHeadConfig::GridBins { bins } => {
                c.check((2..=256).contains(&bins), "intention_head.bins", || {
                    format!("must be in [2, 256] (one token per cell: bins^2 classes), got {bins}")
                });
            }
            IntentionHeadConfig::LocTokens => {}
            IntentionHeadConfig::None => {
                c.check(!self.cot, "cot", || {
                    "chain of thought needs intention tokens: set `cot = false` or choose an intention head other than `none`".into()
                });
            }
        }
        let z = &self.size;
        for (key, value) in [
            ("size.patch_size", z.patch_size),
            ("size.vision_width", z.vision_width),
            ("size.vision_depth", z.vision_depth),
            ("size.vision_heads", z.vision_heads),
            ("size.vision_mlp", z.vision_mlp),
            ("size.decoder_width", z.decoder_width),
            ("size.decoder_depth", z.decoder_depth),
            ("size.decoder_heads", z.decoder_heads),
            ("size.decoder_kv_heads", z.decoder_kv_heads),
            ("size.decoder_head_dim", z.decoder_head_dim),
            ("size.decoder_mlp", z.decoder_mlp),
            ("size.expert_width", z.expert_width),
            ("size.expert_mlp", z.expert_mlp),
        ] {
            if let Some(v) = value {
                c.check((1..=65536).contains(&v), key, || {
                    format!("must be in [1, 65536], got {v}")
                });
            }
        }
    }
}

/// Checks a list of embodiment specs against the registry.
pub fn check_embodiments(
    specs: &[EmbodimentSpec],
    registry: &Registry,
    key: &str,
    problems: &mut Vec<ConfigProblem>,
) {
    if specs.is_empty() {
        problems.push(ConfigProblem::new(key, "needs at least one embodiment"));
    }
    for (i, spec) in specs.iter().enumerate() {
        let path = format!("{key}[{i}]");
        match registry.entry(&spec.name) {
            Err(_) => problems.push(ConfigProblem::new(
                format!("{path}.name"),
                format!(
                    "unknown embodiment `{}`{}; registered: {}",
                    spec.name,
                    crate::config_load::did_you_mean(&spec.name, &registry.names()),
                    registry.names().join(", ")
                ),
            )),
            Ok(entry) if !entry.layouts.contains(&spec.layout) => {
                problems.push(ConfigProblem::new(
                    format!("{path}.layout"),
                    format!(
                        "embodiment `{}` offers layouts [{}], not `{}`",
                        spec.name,
                        entry.layout_names(),
                        spec.layout.as_str()
                    ),
                ))
            }
            Ok(_) => {}
        }
        if specs[..i].iter().any(|s| s.name == spec.name) {
            problems.push(ConfigProblem::new(
                format!("{path}.name"),
                format!("embodiment `{}` is listed twice", spec.name),
            ));
        }
    }
}

impl DataConfig {
    fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = Checker {
            prefix: "data",
            problems,
        };
        c.in_range("human_fraction", self.human_fraction, 0.0, 1.0);
        c.in_range("posttrain_wild_share", self.posttrain_wild_share, 0.0, 1.0);
        if let Some(share) = self.intention_share {
            c.in_range("intention_share", share, 0.0, 1.0);
        }
        c.positive("fps", self.fps);
        c.positive(
            "gaze_filter.saccade_velocity_deg_s",
            self.gaze_filter.saccade_velocity_deg_s,
        );
        c.in_range(
            "gaze_filter.min_confidence",
            f64::from(self.gaze_filter.min_confidence),
            0.0,
            1.0,
        );
        if let Some(augment) = &self.augment
            && let Err(e) = augment.validate()
        {
            c.check(false, "augment", || e.to_string());
        }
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

    fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = Checker {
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
        if let Some(lora) = &self.lora {
            c.at_least("lora.rank", lora.rank, 1);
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

impl EvalConfig {
    fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = Checker {
            prefix: "eval",
            problems,
        };
        c.at_least("trials_id", self.trials_id, 1);
        c.at_least("trials_ood", self.trials_ood, 1);
        c.at_least("held_out_clips", self.held_out_clips, 1);
    }
}

impl WorldConfig {
    fn check(&self, model: &ModelConfig, eval: &EvalConfig, problems: &mut Vec<ConfigProblem>) {
        let mut c = Checker {
            prefix: "world",
            problems,
        };
        c.check((16..=1024).contains(&self.image_size), "image_size", || {
            format!("must be in [16, 1024] pixels, got {}", self.image_size)
        });
        c.in_range("fov_deg", self.fov_deg, 10.0, 120.0);
        for (key, [lo, hi]) in [
            ("first_look_s", self.first_look_s),
            ("eye_hand_latency_s", self.eye_hand_latency_s),
        ] {
            c.check(
                lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 2.0,
                key,
                || {
                    format!(
                        "must be [min, max] with 0 <= min <= max <= 2 seconds, got [{lo}, {hi}]"
                    )
                },
            );
        }
        c.at_least("execute_steps", self.execute_steps, 1);
        c.at_least("tasks_per_scene", self.tasks_per_scene, 1);
        // Only meaningful with a valid horizon (a zero horizon is reported on its own).
        c.check(
            model.horizon == 0 || self.execute_steps <= model.horizon,
            "execute_steps",
            || {
                format!(
                    "cannot exceed model.horizon ({}), got {}",
                    model.horizon, self.execute_steps
                )
            },
        );
        c.at_least("max_steps", self.max_steps, 1);
        // Evaluation scenes must never be the scenes robot demonstrations were recorded on.
        let demos = self.seed..self.seed.saturating_add(self.robot_demos as u64);
        let trials = eval.seed
            ..eval
                .seed
                .saturating_add(eval.trials_id.max(eval.trials_ood) as u64);
        c.check(demos.end <= trials.start || trials.end <= demos.start, "seed", || {
            format!(
                "robot demo seeds {demos:?} overlap the evaluation seeds {trials:?} (eval.seed): move one of them"
            )
        });
    }
}
