//! `[train.lora]`: Burn's LoRA adapters on the named projections of a VLIA model, and
//! which parameters train with them.
//!
//! Burn's `Module::apply_lora` freezes every parameter and gives each matched 2-D weight
//! an adapter (`W + alpha / rank * A B`, `B` starting at zero, so the model is unchanged
//! when they are attached). The adapters' factors are parameters of their own (paths
//! `<weight>.lora.a` / `.lora.b`): the optimiser, the gradients and the checkpoints see
//! them like any other. The parts listed in `fully_trained` are unfrozen again.

use crate::config::{LoraConfig, LoraTarget, TrainedPart};
use burn::module::{Lora, Module, ParamGroup};
use vlia_heads::vlia::Vlia;

/// The module paths of the weights a target adapts.
fn target_pattern(target: LoraTarget) -> &'static str {
    match target {
        LoraTarget::VisionAttention => {
            r"^vlm\.vision\.layers\.\d+\.(q_proj|k_proj|v_proj|out_proj)\.weight$"
        }
        LoraTarget::VisionMlp => r"^vlm\.vision\.layers\.\d+\.(fc1|fc2)\.weight$",
        LoraTarget::DecoderAttention => {
            r"^vlm\.decoder\.layers\.\d+\.attention\.(q|k|v|o)_proj\.weight$"
        }
        LoraTarget::DecoderMlp => r"^vlm\.decoder\.layers\.\d+\.mlp\.(gate|up|down)_proj\.weight$",
        LoraTarget::ExpertAttention => r"^expert\.layers\.\d+\.attention\.(q|k|v|o)_proj\.weight$",
        LoraTarget::ExpertMlp => r"^expert\.layers\.\d+\.mlp\.(gate|up|down)_proj\.weight$",
    }
}

/// The module paths of a part trained in full.
fn part_pattern(part: TrainedPart) -> &'static str {
    match part {
        TrainedPart::Vision => r"^vlm\.vision\.",
        TrainedPart::Projector => r"^vlm\.projector\.",
        TrainedPart::Decoder => r"^vlm\.decoder\.",
        TrainedPart::Intention => r"^intention_(start|embed|classifier)",
        TrainedPart::Expert => r"^expert\.",
    }
}

/// The adapters' factors.
const ADAPTER_PATTERN: &str = r"\.lora\.(a|b)$";

fn group(patterns: Vec<&str>) -> ParamGroup {
    ParamGroup::from_any_regexes(patterns).expect("the patterns above are valid regexes")
}

/// Attaches the adapters of `config` to `model` and leaves trainable only them and the
/// parts trained in full.
pub fn apply(model: Vlia, config: &LoraConfig) -> Vlia {
    let alpha = config.alpha.unwrap_or(config.rank as f64);
    let targets = group(config.targets.iter().map(|t| target_pattern(*t)).collect());
    let model = model.apply_lora(Lora::new(config.rank, alpha).set_param_group(targets));
    if config.fully_trained.is_empty() {
        model
    } else {
        model.unfreeze_group(group(
            config
                .fully_trained
                .iter()
                .map(|p| part_pattern(*p))
                .collect(),
        ))
    }
}

/// `model` with the adapters of `config` attached, or as it is without a LoRA config:
/// for a run's own `train.lora`, or for the one a checkpoint was trained with.
pub fn attach(model: Vlia, config: Option<&LoraConfig>) -> Vlia {
    match config {
        Some(config) => apply(model, config),
        None => model,
    }
}

/// What trains under `config`: the adapters and the parts trained in full (for thawing
/// a model after the frozen-backbone warm-up without thawing the adapted weights).
pub fn trainable(config: &LoraConfig) -> ParamGroup {
    let mut patterns = vec![ADAPTER_PATTERN];
    patterns.extend(config.fully_trained.iter().map(|p| part_pattern(*p)));
    group(patterns)
}

/// (values that train, all values) of `model`, adapters included.
pub fn trained_parameters(model: &Vlia) -> (usize, usize) {
    struct Count {
        trained: usize,
        total: usize,
    }
    impl burn::module::ModuleVisitor for Count {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<burn::Tensor<D>>) {
            let n = param.lazy_shape().num_elements();
            self.total += n;
            if param.is_require_grad() {
                self.trained += n;
            }
        }
    }
    let mut count = Count {
        trained: 0,
        total: 0,
    };
    model.visit(&mut count);
    (count.trained, count.total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::{ModuleVisitor, Param};
    use burn::optim::{AdamWConfig, GradientsParams};
    use burn::prelude::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use vlia_backbones::PaliGemmaConfig;
    use vlia_heads::flow_expert::FlowExpertConfig;
    use vlia_heads::vlia::{
        IntentionChoice, VliaConfig, VliaInputs, VliaSettings, VliaTargets, normal_tensor,
    };

    const HORIZON: usize = 4;

    fn model(device: &Device) -> Vlia {
        device.seed(3);
        let config = VliaConfig::new(
            PaliGemmaConfig::tiny(20),
            FlowExpertConfig::tiny(HORIZON, 1),
            2,
            8,
            4,
        );
        config.init(device).unwrap()
    }

    fn batch(device: &Device) -> (VliaInputs, VliaTargets) {
        let mut rng = StdRng::seed_from_u64(5);
        let inputs = VliaInputs {
            images: normal_tensor(&mut rng, [2, 1, 3, 32, 32], device).clamp(-1.0, 1.0),
            image_present: vec![vec![true]; 2],
            text: Tensor::<2, Int>::ones([2, 4], device),
            text_valid: vec![vec![true, true, true, false]; 2],
            states: normal_tensor(&mut rng, [2, 48], device),
            embodiments: Tensor::<1, Int>::zeros([2], device),
            action_dims: Tensor::<2>::ones([2, 48], device),
        };
        let targets = VliaTargets {
            actions: normal_tensor(&mut rng, [2, HORIZON, 48], device),
            action_mask: Tensor::<3>::ones([2, HORIZON, 48], device),
            intention: vec![vec![1, 2], vec![3, 4]],
            intention_soft: None,
            gaze_valid: vec![true, false],
            given: vec![None, None],
        };
        (inputs, targets)
    }

    fn settings() -> VliaSettings {
        VliaSettings {
            euler_steps: 3,
            ..VliaSettings::default()
        }
    }

    fn config() -> LoraConfig {
        LoraConfig {
            rank: 2,
            alpha: Some(4.0),
            targets: vec![LoraTarget::DecoderAttention, LoraTarget::ExpertMlp],
            fully_trained: vec![TrainedPart::Intention],
            dropout: 0.0,
        }
    }

    /// Sampled actions of `model` for the fixed batch and noise.
    fn actions(model: &Vlia) -> Vec<f32> {
        let device = Device::flex();
        let (inputs, _) = batch(&device);
        let mut rng = StdRng::seed_from_u64(9);
        let noise = normal_tensor(&mut rng, [2, HORIZON, 48], &device);
        model
            .valid()
            .infer(
                &inputs,
                &settings(),
                true,
                noise,
                &IntentionChoice::Greedy,
                &mut rng,
            )
            .actions
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()
    }

    /// Every float parameter's path, whether it trains, and its values.
    #[derive(Default)]
    struct Parameters {
        path: Vec<String>,
        found: Vec<(String, bool, Vec<f32>)>,
    }

    impl ModuleVisitor for Parameters {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let values = param
                .val()
                .into_data()
                .convert::<f32>()
                .try_to_vec()
                .unwrap();
            self.found
                .push((self.path.join("."), param.is_require_grad(), values));
        }
    }

    fn parameters(model: &Vlia) -> Vec<(String, bool, Vec<f32>)> {
        let mut visitor = Parameters::default();
        model.visit(&mut visitor);
        visitor.found
    }

    #[test]
    fn adapters_start_as_the_base_model_and_only_they_and_the_listed_parts_train() {
        let device = Device::flex().autodiff();
        let base = model(&device);
        let adapted = apply(base.clone(), &config());
        assert_eq!(
            actions(&adapted),
            actions(&base),
            "B = 0 leaves the model as it was"
        );

        let params = parameters(&adapted);
        let trainable: Vec<&str> = params
            .iter()
            .filter(|p| p.1)
            .map(|p| p.0.as_str())
            .collect();
        assert!(trainable.contains(&"vlm.decoder.layers.1.attention.v_proj.weight.lora.a"));
        assert!(trainable.contains(&"expert.layers.0.mlp.down_proj.weight.lora.b"));
        assert!(trainable.contains(&"intention_classifier.weight"));
        for path in &trainable {
            let adapter = (path.starts_with("vlm.decoder.layers.") && path.contains(".attention.")
                || path.starts_with("expert.layers.") && path.contains(".mlp."))
                && (path.ends_with(".lora.a") || path.ends_with(".lora.b"));
            assert!(
                adapter || path.starts_with("intention_"),
                "{path} trains, but is neither an adapter nor listed in fully_trained"
            );
        }
        // 2 decoder layers x 4 attention projections + 2 expert layers x 3 MLP
        // projections, two factors each.
        let adapters = trainable.iter().filter(|p| p.contains(".lora.")).count();
        assert_eq!(adapters, 2 * (2 * 4 + 2 * 3));
    }

    #[test]
    fn training_moves_only_the_adapters_and_merging_keeps_the_outputs() {
        let device = Device::flex().autodiff();
        let mut adapted = apply(model(&device), &config());
        let before = parameters(&adapted);
        let mut optimizer = AdamWConfig::new().init();
        let (inputs, targets) = batch(&device);
        let mut rng = StdRng::seed_from_u64(1);
        for _ in 0..3 {
            let loss = adapted.loss(&inputs, &targets, &settings(), &mut rng);
            let grads = GradientsParams::from_grads(loss.total.backward(), &adapted);
            adapted = optimizer.step(1e-2, adapted, grads);
        }
        let after = parameters(&adapted);
        assert_eq!(before.len(), after.len());
        let mut moved = 0;
        for ((path, trains, old), (_, _, new)) in before.iter().zip(&after) {
            if *trains {
                moved += usize::from(old != new);
            } else {
                assert_eq!(old, new, "frozen `{path}` changed");
            }
        }
        assert!(moved > 0, "no adapter moved");

        let unmerged = actions(&adapted);
        let merged_model = adapted.valid().materialize();
        assert!(
            parameters(&merged_model)
                .iter()
                .all(|p| !p.0.contains(".lora.")),
            "merging leaves no adapters"
        );
        let merged = actions(&merged_model);
        let worst = unmerged
            .iter()
            .zip(&merged)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-5, "merged and unmerged differ by {worst}");
        assert_ne!(
            unmerged,
            actions(&model(&device)),
            "the adapters changed nothing"
        );
    }
}
