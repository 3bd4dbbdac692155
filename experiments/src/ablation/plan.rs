//! Which trainings an ablation needs. Variants whose configs agree on everything that
//! affects a phase share that phase: one pre-training for every pre-trained variant with
//! the same model and human data, one post-training for variants that differ only in
//! inference settings (`ours` and `ours w/o CoT` are one trained model, evaluated twice).

use std::path::{Path, PathBuf};

use vlia_core::LayoutKind;
use vlia_heads::config::{ModelConfig, RobotIntention};
use vlia_train::config::ExperimentConfig;

use crate::ablation::config::slug;
use vlia_train::checkpoint;
use vlia_train::error::{Result, RunError};
use vlia_train::phase::steps_before_posttraining;

/// One training run of the plan.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainJob {
    /// Folder of the run (checkpoints, metrics, loss curve).
    pub dir: PathBuf,
    pub config: ExperimentConfig,
    /// Row labels of the variants that use this run.
    pub used_by: Vec<String>,
}

/// A variant's place in the plan.
#[derive(Clone, Debug, PartialEq)]
pub struct VariantPlan {
    pub name: String,
    /// Its full config (evaluation settings included).
    pub config: ExperimentConfig,
    pub pretrain: Option<usize>,
    pub posttrain: usize,
}

/// The whole plan.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub pretrains: Vec<TrainJob>,
    pub posttrains: Vec<TrainJob>,
    pub variants: Vec<VariantPlan>,
}

/// A stable 64-bit FNV-1a hash (std's hasher may change between Rust releases, and these
/// hashes name folders that later runs reuse).
fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// What identifies a training: the config without `[eval]`, which changes nothing a
/// training does (left out rather than defaulted, so that a new evaluation setting does
/// not rename every shared pre-training folder).
fn key(config: &ExperimentConfig) -> Result<String> {
    let mut value = serde_json::to_value(config).map_err(|e| RunError::Invalid(e.to_string()))?;
    if let Some(table) = value.as_object_mut() {
        table.remove("eval");
    }
    Ok(value.to_string())
}

/// Settings that change nothing about the weights training produces. Not built on
/// `vlia_train::trainer::training_part`, which also clears `run.output_dir` and
/// `[train.distributed]`: the pre-training folders' hashes have always included them, so
/// that would rename every finished pre-training.
fn without_inference_settings(mut c: ExperimentConfig) -> ExperimentConfig {
    let defaults = ModelConfig::default();
    c.model.cot = defaults.cot;
    c.model.euler_steps = defaults.euler_steps;
    c.model.intention_decode = defaults.intention_decode;
    c.eval = Default::default();
    // Which checkpoints stay on disk (learning curves) either.
    c.train.keep_every = None;
    c.run.name.clear();
    c
}

/// The pre-training part of a variant: human data only, so the robot's layout, the
/// human:robot share and robot-only settings do not matter.
fn pretrain_config(variant: &ExperimentConfig) -> ExperimentConfig {
    let mut c = without_inference_settings(variant.clone());
    c.train.steps = 0;
    c.train.init_from = None;
    c.model.robot_intention = RobotIntention::default();
    let data_defaults = vlia_core::data_config::DataConfig::default();
    c.data.human_fraction = data_defaults.human_fraction;
    c.data.posttrain_wild_share = data_defaults.posttrain_wild_share;
    // Pre-training's one embodiment pools with nothing (and its layout is reset below).
    c.data.shared_normalization = data_defaults.shared_normalization;
    c.world = c.world.without_robot_demos();
    for e in &mut c.embodiments {
        e.layout = LayoutKind::ZeroPad;
    }
    c
}

fn add_job(
    jobs: &mut Vec<TrainJob>,
    config: ExperimentConfig,
    dir: PathBuf,
    variant: &str,
) -> Result<usize> {
    let k = key(&without_inference_settings(config.clone()))?;
    for (i, job) in jobs.iter_mut().enumerate() {
        if key(&without_inference_settings(job.config.clone()))? == k {
            job.used_by.push(variant.to_string());
            return Ok(i);
        }
    }
    jobs.push(TrainJob {
        dir,
        config,
        used_by: vec![variant.to_string()],
    });
    Ok(jobs.len() - 1)
}

/// Plans `variants` (name, config, pre-trained?) under `root`.
pub fn plan(root: &Path, variants: &[(String, ExperimentConfig, bool)]) -> Result<Plan> {
    let mut pretrains = Vec::new();
    let mut posttrains = Vec::new();
    let mut planned = Vec::new();
    for (name, config, pretrained) in variants {
        let pretrain = if *pretrained {
            let mut p = pretrain_config(config);
            let hash = fnv1a(&key(&p)?);
            p.run.name = format!("pretrain-{hash:016x}");
            p.run.output_dir = root.join("train");
            let dir = p.run.output_dir.join(&p.run.name);
            Some(add_job(&mut pretrains, p, dir, name)?)
        } else {
            None
        };
        let mut t = config.clone();
        t.train.grounding_steps = 0;
        t.train.pretrain_steps = 0;
        // The frozen-backbone warm-up belongs to pre-training.
        t.train.frozen_backbone_steps = 0;
        if let Some(p) = pretrain {
            let job = &pretrains[p];
            t.train.init_from = Some(checkpoint::path_for(
                &job.dir.join("checkpoints"),
                steps_before_posttraining(&job.config.train),
            ));
        }
        t.run.output_dir = root.join("train");
        t.run.name = slug(name);
        let dir = t.run.output_dir.join(&t.run.name);
        let posttrain = add_job(&mut posttrains, t, dir, name)?;
        planned.push(VariantPlan {
            name: name.clone(),
            config: config.clone(),
            pretrain,
            posttrain,
        });
    }
    Ok(Plan {
        pretrains,
        posttrains,
        variants: planned,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ablation::config::AblationConfig;
    use vlia_train::trainer::training_differences;

    /// The plan of the shipped ablation's variants under `preset`.
    fn shipped_plan(
        config: &AblationConfig,
        preset: &toml::Table,
        registry: &vlia_core::Registry,
    ) -> Plan {
        let variants: Vec<_> = config
            .variants
            .iter()
            .map(|v| {
                let variant = config.variant_config(v, preset, registry).unwrap();
                (v.name.clone(), variant, v.pretrain)
            })
            .collect();
        plan(Path::new("/out"), &variants).unwrap()
    }

    #[test]
    fn the_shipped_ablation_shares_what_it_can() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ablation.toml");
        let config = AblationConfig::load(&path).unwrap();
        let registry = vlia_embodiments::builtin_registry();
        // The quick preset measures intention at 10 demonstrations, the full one acts at 100.
        for (preset_name, demos) in [("quick", 10), ("full", 100)] {
            let (_, preset) = config.preset(Some(preset_name)).unwrap();
            let plan = shipped_plan(&config, preset, &registry);
            let post = &plan.posttrains[plan.variants[0].posttrain].config;
            assert_eq!(post.world.robot_demos, demos, "{preset_name}");
            // The full preset widens the expert of every phase; the quick one keeps tiny's.
            let expert = (preset_name == "full").then_some((64, 256));
            for phase in plan.pretrains.iter().chain(&plan.posttrains) {
                let size = &phase.config.model.size;
                assert_eq!(
                    size.expert_width.zip(size.expert_mlp),
                    expert,
                    "{preset_name}"
                );
            }
            // Pre-training reads no robot data, so the demonstrations do not split it.
            assert_eq!((plan.pretrains.len(), plan.posttrains.len()), (2, 6));
        }
        let (_, preset) = config.preset(Some("quick")).unwrap();
        let plan = shipped_plan(&config, preset, &registry);
        let by_name = |n: &str| plan.variants.iter().find(|v| v.name == n).unwrap();
        let (ours, no_cot, aligned, pi0, robot_only) = (
            by_name("ours"),
            by_name("ours w/o CoT"),
            by_name("ours (aligned layout)"),
            by_name("pi0-like (no intention)"),
            by_name("ours (robot only)"),
        );
        assert_eq!(ours.posttrain, no_cot.posttrain);
        assert!(
            !no_cot.config.model.cot,
            "w/o CoT keeps its own inference setting"
        );
        assert_eq!(ours.pretrain, aligned.pretrain);
        assert_ne!(ours.posttrain, aligned.posttrain);
        assert_ne!(ours.pretrain, pi0.pretrain);
        assert_eq!(robot_only.pretrain, None);
        let post = &plan.posttrains[ours.posttrain].config.train;
        assert_eq!(
            (
                post.grounding_steps,
                post.pretrain_steps,
                post.frozen_backbone_steps
            ),
            (0, 0, 0)
        );
        let pre = &plan.pretrains[ours.pretrain.unwrap()];
        assert_eq!(pre.config.train.steps, 0);
        // Post-training starts where grounding and pre-training end.
        assert!(pre.config.train.grounding_steps > 0);
        assert_eq!(
            post.init_from.as_deref(),
            Some(
                checkpoint::path_for(
                    &pre.dir.join("checkpoints"),
                    pre.config.train.grounding_steps + pre.config.train.pretrain_steps
                )
                .as_path()
            )
        );
        // pi0-like has no intention to ground.
        let pi0_pre = &plan.pretrains[pi0.pretrain.unwrap()];
        assert_eq!(pi0_pre.config.train.grounding_steps, 0);
        let robot = &plan.posttrains[robot_only.posttrain].config;
        assert_eq!(
            (robot.data.human_fraction, robot.train.init_from.clone()),
            (0.0, None)
        );
    }

    #[test]
    fn kept_checkpoints_do_not_split_a_phase() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ablation.toml");
        let config = AblationConfig::load(&path).unwrap();
        let registry = vlia_embodiments::builtin_registry();
        let (_, preset) = config.preset(Some("full")).unwrap();
        let ours = config
            .variant_config(&config.variants[0], preset, &registry)
            .unwrap();
        let mut kept = ours.clone();
        kept.train.keep_every = Some(4 * kept.train.checkpoint_every);
        let plan = plan(
            Path::new("/out"),
            &[
                ("a".into(), ours.clone(), true),
                ("b".into(), kept.clone(), true),
            ],
        )
        .unwrap();
        assert_eq!(plan.pretrains.len(), 1);
        assert_eq!(plan.variants[0].pretrain, plan.variants[1].pretrain);
        // A finished run is reused, and a cut one resumed, whatever it kept.
        assert!(training_differences(&ours, &kept).is_empty());
        let mut longer = kept.clone();
        longer.train.steps += 1;
        assert_eq!(training_differences(&ours, &longer).len(), 1);
    }
}
