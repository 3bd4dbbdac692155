//! `[model]`: the model's size preset and sizes, its intention head and how intention is
//! embedded and decoded, the loss weights, the tokenizer and the image size.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use vlia_core::config::{ConfigChecker, ConfigProblem};

/// Model size presets.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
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
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    pub preset: ModelPreset,
    /// Action horizon H (steps per chunk).
    pub horizon: usize,
    /// Predict intention before acting at inference (chain of thought).
    pub cot: bool,
    /// Euler steps of the flow at inference.
    pub euler_steps: usize,
    pub lambda_action: f64,
    pub lambda_intent: f64,
    /// Probability of hiding the intention tokens from the expert in a training sample.
    pub intention_dropout: f64,
    pub robot_intention: RobotIntention,
    pub intention_head: IntentionHeadConfig,
    /// How a gaze point is read from the predicted token distribution.
    pub intention_decode: IntentionDecode,
    /// How the intention tokens' embedding table starts (it is learned either way).
    pub intention_embedding: IntentionEmbedding,
    /// Also give the action expert the intention as a point: the gaze its intention
    /// tokens decode to, in [-1, 1] of the image, through a linear layer into its state
    /// token (zero, flagged absent, where it sees no intention). Tokens are categories;
    /// a coordinate lets the expert's reach vary smoothly with where the target is, past
    /// the positions of its robot data. Needs an intention head whose tokens decode
    /// independently, each setting its own coordinates (`axis_bins`, `grid_bins`,
    /// `loc_tokens`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub intention_point: bool,
    /// Sizes that replace the preset's (absent = the preset's).
    pub size: ModelSize,
    /// Gaussian label smoothing of the intention targets: sigma in pixels of the model's
    /// image (0 = one-hot targets, the paper's plain cross-entropy). See
    /// `IntentionHead::soft_targets`.
    pub intention_label_sigma_px: f64,
    /// A Hugging Face `tokenizer.json` of PaliGemma's kind. Prompts are built as
    /// PaliGemma's processor does: `<bos>`, the instruction, `"\n"`. Absent: a word
    /// tokenizer over `model.vocabulary`.
    pub tokenizer: Option<PathBuf>,
    /// The words of the word tokenizer used without `model.tokenizer`. Absent: GazeWorld's
    /// vocabulary when the run draws on GazeWorld, else the words of the datasets'
    /// instructions (written into the run's checkpoints, so they load on their own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vocabulary: Option<Vec<String>>,
    /// The side of the square image the model takes, in pixels. Absent: GazeWorld's
    /// render size, `world.image_size`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image_size: Option<u32>,
    /// The cameras the model sees, each its own block of image tokens in the prefix
    /// through the one vision tower (the gaze camera's block first, then the others in
    /// this order). A frame that lacks a camera has its block masked out. Absent: one
    /// camera, `gaze_camera`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<String>,
    /// The camera the intention is a pixel of: a robot's head camera, the egocentric
    /// camera of human clips (which have no other). `vlia serve` reads it from
    /// `images/<gaze_camera>` unless `--image-key` names another key.
    pub gaze_camera: String,
}

/// The gaze camera's name unless `model.gaze_camera` says otherwise: openpi's name of
/// ALOHA's top camera.
pub const DEFAULT_GAZE_CAMERA: &str = "cam_high";

/// More cameras than a robot plausibly has; each adds a block of image tokens.
const MAX_CAMERAS: usize = 8;

/// The starting point of the intention tokens' embedding table.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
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
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum IntentionDecode {
    /// The centre of each token's most likely bin (the CoT tokens the expert sees).
    #[default]
    Argmax,
    /// The expected point under each token's distribution (later tokens conditioned on
    /// the argmax of earlier ones); the expert still sees the argmax tokens.
    Expected,
}

/// `[model.size]`: per-tower sizes over the preset. The action expert shares attention
/// with the decoder, so its depth and heads follow the decoder's.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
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
            horizon: 16,
            cot: true,
            euler_steps: 10,
            lambda_action: 1.0,
            lambda_intent: 0.1,
            intention_dropout: 0.0,
            robot_intention: RobotIntention::default(),
            intention_head: IntentionHeadConfig::default(),
            intention_decode: IntentionDecode::default(),
            intention_embedding: IntentionEmbedding::default(),
            intention_point: false,
            size: ModelSize::default(),
            intention_label_sigma_px: 0.0,
            tokenizer: None,
            vocabulary: None,
            image_size: None,
            cameras: Vec::new(),
            gaze_camera: DEFAULT_GAZE_CAMERA.to_string(),
        }
    }
}

impl ModelConfig {
    /// The cameras other than the gaze camera, in prefix order.
    pub fn views(&self) -> Vec<String> {
        self.cameras
            .iter()
            .filter(|c| **c != self.gaze_camera)
            .cloned()
            .collect()
    }

    fn check_cameras(&self, c: &mut ConfigChecker) {
        c.check(!self.gaze_camera.trim().is_empty(), "gaze_camera", || {
            "must name a camera".into()
        });
        if self.cameras.is_empty() {
            return;
        }
        c.check(self.cameras.len() <= MAX_CAMERAS, "cameras", || {
            format!("at most {MAX_CAMERAS} cameras, got {}", self.cameras.len())
        });
        c.check(self.cameras.contains(&self.gaze_camera), "cameras", || {
            format!(
                "must include the gaze camera `{}` (model.gaze_camera), got {:?}",
                self.gaze_camera, self.cameras
            )
        });
        for (i, name) in self.cameras.iter().enumerate() {
            c.check(!name.trim().is_empty(), "cameras", || {
                format!("camera {i} has an empty name")
            });
            c.check(!self.cameras[..i].contains(name), "cameras", || {
                format!("`{name}` is listed twice")
            });
        }
    }

    pub fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = ConfigChecker {
            prefix: "model",
            problems,
        };
        c.at_least("horizon", self.horizon, 1);
        c.check(self.horizon <= 1024, "horizon", || {
            format!("must be at most 1024, got {}", self.horizon)
        });
        c.at_least("euler_steps", self.euler_steps, 1);
        // Each step is a pass of the expert: 1,000 is 100 times the paper's 10.
        c.check(self.euler_steps <= 1000, "euler_steps", || {
            format!("must be at most 1000, got {}", self.euler_steps)
        });
        c.in_range("lambda_action", self.lambda_action, 0.0, 1e6);
        c.in_range(
            "intention_label_sigma_px",
            self.intention_label_sigma_px,
            0.0,
            1e4,
        );
        c.in_range("lambda_intent", self.lambda_intent, 0.0, 1e6);
        c.in_range("intention_dropout", self.intention_dropout, 0.0, 1.0);
        self.check_cameras(&mut c);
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
                c.check(!self.intention_point, "intention_point", || {
                    "the intention point is decoded from intention tokens: set `intention_point = false` or choose an intention head other than `none`".into()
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
