//! The ablation TOML: `[ablation]` (name, output folder, default preset), `[base]` (an
//! experiment config without `[run]`, shared by every variant), `[presets.<name>]`
//! (overrides merged over the base: step and trial counts) and `[[variants]]` (a name,
//! whether it is pre-trained on human data, and `set` overrides merged last). A file
//! may extend another (`[ablation] extends`): a study of its own rows on the same base.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vlia_core::Registry;
use vlia_core::config_load::parse_config;
use vlia_train::config::ExperimentConfig;

use vlia_train::error::{Result, RunError};

use super::comparisons::ComparisonSpec;
use super::gates::GateSpec;

/// `[ablation]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationHeader {
    pub name: String,
    #[serde(default = "default_output_dir")]
    pub output_dir: PathBuf,
    /// The preset used when the command names none.
    pub default_preset: String,
    /// One-line description for the results page.
    #[serde(default)]
    pub description: String,
    /// Bounds a variant's metrics must meet (`[[ablation.gates]]`).
    #[serde(default)]
    pub gates: Vec<GateSpec>,
    /// Variants expected to succeed more often than others (`[[ablation.comparisons]]`).
    #[serde(default)]
    pub comparisons: Vec<ComparisonSpec>,
    /// Another ablation file (relative to this one) whose `[base]` and `[presets]` this
    /// one starts from; its own `[base]` and presets are merged over them, and only its
    /// own variants, gates and comparisons count.
    #[serde(default)]
    pub extends: Option<PathBuf>,
}

fn default_output_dir() -> PathBuf {
    PathBuf::from("runs")
}

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// The row label (also the folder name, slugged).
    pub name: String,
    /// Pre-train on in-the-wild human data (`train.pretrain_steps` of the preset) first.
    pub pretrain: bool,
    /// Overrides of the experiment config, merged over base and preset.
    #[serde(default)]
    pub set: toml::Table,
}

/// The whole file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationConfig {
    pub ablation: AblationHeader,
    #[serde(default)]
    pub base: toml::Table,
    #[serde(default)]
    pub presets: BTreeMap<String, toml::Table>,
    pub variants: Vec<Variant>,
}

/// Merges `over` into `base`: tables recursively, everything else replaced. A table with
/// a `kind` key (such as `model.intention_head`) names a variant with its own fields and
/// replaces the base's table instead of merging into it.
pub fn deep_merge(base: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !o.contains_key("kind") => {
                deep_merge(b, o)
            }
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

/// A folder-safe version of a row label.
pub fn slug(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    while s.contains("--") {
        s = s.replace("--", "-");
    }
    s.trim_matches('-').to_string()
}

impl AblationConfig {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| RunError::file(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses and checks ablation text; `path` names it in messages, and an `extends`
    /// file is found beside it.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut config: AblationConfig =
            toml::from_str(text).map_err(|e| RunError::file(path, format!("{e}")))?;
        if let Some(parent) = &config.ablation.extends {
            let parent_path = path.parent().unwrap_or(Path::new(".")).join(parent);
            if parent_path == path {
                return Err(RunError::file(
                    path,
                    "[ablation] extends: a file cannot extend itself",
                ));
            }
            let text = std::fs::read_to_string(&parent_path).map_err(|e| {
                RunError::file(
                    path,
                    format!("[ablation] extends = {}: {e}", parent.display()),
                )
            })?;
            let parent: AblationConfig =
                toml::from_str(&text).map_err(|e| RunError::file(&parent_path, format!("{e}")))?;
            if parent.ablation.extends.is_some() {
                return Err(RunError::file(
                    path,
                    format!(
                        "[ablation] extends = {}: that file extends another; extend the base file itself",
                        parent_path.display()
                    ),
                ));
            }
            let mut base = parent.base;
            deep_merge(&mut base, &config.base);
            config.base = base;
            let mut presets = parent.presets;
            for (name, preset) in &config.presets {
                deep_merge(presets.entry(name.clone()).or_default(), preset);
            }
            config.presets = presets;
        }
        if config.variants.is_empty() {
            return Err(RunError::file(
                path,
                "`[[variants]]`: list at least one variant",
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for v in &config.variants {
            if slug(&v.name).is_empty() || !seen.insert(slug(&v.name)) {
                return Err(RunError::file(
                    path,
                    format!(
                        "variant `{}`: names must be unique and contain letters or digits",
                        v.name
                    ),
                ));
            }
        }
        let names: Vec<&str> = config.variants.iter().map(|v| v.name.as_str()).collect();
        let problems = config.ablation.gates.iter().map(|g| g.problem(&names));
        let problems = problems.chain(
            config
                .ablation
                .comparisons
                .iter()
                .map(|c| c.problem(&names)),
        );
        if let Some(problem) = problems.flatten().next() {
            return Err(RunError::file(path, format!("[ablation]: {problem}")));
        }
        Ok(config)
    }

    /// The preset to use: `requested`, or the file's default; an unknown name lists the
    /// known ones.
    pub fn preset<'a>(&'a self, requested: Option<&'a str>) -> Result<(&'a str, &'a toml::Table)> {
        let name = requested.unwrap_or(&self.ablation.default_preset);
        self.presets.get(name).map(|t| (name, t)).ok_or_else(|| {
            RunError::Invalid(format!(
                "no preset `{name}`; this ablation has: {}",
                self.presets.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })
    }

    /// The full experiment config of `variant` under `preset`: base, then the preset, then
    /// the variant's overrides, validated like any config file.
    pub fn variant_config(
        &self,
        variant: &Variant,
        preset: &toml::Table,
        registry: &Registry,
    ) -> Result<ExperimentConfig> {
        let mut table = self.base.clone();
        deep_merge(&mut table, preset);
        deep_merge(&mut table, &variant.set);
        // `[base.run]` may set the seed; the runner names the runs itself.
        let run = table
            .entry("run")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(run) = run {
            run.insert("name".into(), toml::Value::String(slug(&variant.name)));
        }
        if !variant.pretrain {
            // A variant without pre-training: the preset's grounding and pre-training
            // steps do not apply.
            let train = table
                .entry("train")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let toml::Value::Table(t) = train {
                // Grounding is pre-training on human gaze too.
                t.insert("grounding_steps".into(), toml::Value::Integer(0));
                t.insert("pretrain_steps".into(), toml::Value::Integer(0));
            }
        }
        let text = toml::to_string(&table).map_err(|e| RunError::Invalid(e.to_string()))?;
        let origin = format!("variant `{}` (base + preset + set)", variant.name);
        let config: ExperimentConfig = parse_config(&text, &origin, registry)?;
        if variant.pretrain && config.train.pretrain_steps == 0 {
            return Err(RunError::Invalid(format!(
                "variant `{}` asks for pre-training but train.pretrain_steps is 0 in its preset",
                variant.name
            )));
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merging_recurses_replaces_values_and_kinds() {
        let mut base: toml::Table = toml::from_str(
            "[train]\nsteps = 10\nbatch_size = 8\n[model.intention_head]\nkind = \"axis_bins\"\nbins = 32\n",
        )
        .unwrap();
        let over: toml::Table =
            toml::from_str("[train]\nsteps = 20\n[model.intention_head]\nkind = \"none\"\n")
                .unwrap();
        deep_merge(&mut base, &over);
        assert_eq!(base["train"]["steps"].as_integer(), Some(20));
        assert_eq!(base["train"]["batch_size"].as_integer(), Some(8));
        let head = base["model"]["intention_head"].as_table().unwrap();
        assert_eq!(head.len(), 1, "a `kind` table replaces: {head:?}");
    }

    #[test]
    fn gates_and_comparisons_are_checked_on_load() {
        let text = |extra: &str| {
            format!(
                "[ablation]\nname = \"a\"\ndefault_preset = \"q\"\n{extra}\n[base]\n[presets.q]\n[[variants]]\nname = \"ours\"\npretrain = false\n"
            )
        };
        let path = Path::new("a.toml");
        let good =
            "[[ablation.gates]]\nvariant = \"ours\"\nmetric = \"success_id\"\nat_least = 0.5\n";
        let parsed = AblationConfig::parse(&text(good), path).unwrap();
        assert_eq!(parsed.ablation.gates.len(), 1);
        let bad =
            "[[ablation.comparisons]]\nbetter = \"ours\"\nthan = \"theirs\"\nsplits = [\"id\"]\n";
        let message = AblationConfig::parse(&text(bad), path)
            .unwrap_err()
            .to_string();
        assert!(
            message.starts_with("a.toml: [ablation]: comparison"),
            "{message}"
        );
        assert!(message.contains("no variant `theirs`"), "{message}");
    }

    /// The wrist-camera study extends the main ablation: its base and presets (its full
    /// preset at half the post-training, and a preset of its own), its own rows, each a
    /// valid config.
    #[test]
    fn an_ablation_extends_another_files_base_and_presets() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let main = AblationConfig::load(&configs.join("ablation.toml")).unwrap();
        let study = AblationConfig::load(&configs.join("ablation_wrist_cameras.toml")).unwrap();
        assert_eq!(study.base, main.base);
        for (name, preset) in &main.presets {
            let mut expected = preset.clone();
            if name == "full" {
                let train = expected.get_mut("train").and_then(|t| t.as_table_mut());
                train
                    .unwrap()
                    .insert("steps".into(), toml::Value::Integer(8000));
                let model = expected.get_mut("model").and_then(|t| t.as_table_mut());
                model
                    .unwrap()
                    .insert("intention_point".into(), toml::Value::Boolean(false));
            }
            assert_eq!(study.presets.get(name), Some(&expected), "preset `{name}`");
        }
        assert!(study.presets.contains_key("budget"));
        assert_eq!(study.variants.len(), 4);
        let registry = vlia_embodiments::builtin_registry();
        let (_, full) = study.preset(Some("full")).unwrap();
        for variant in &study.variants {
            let config = study.variant_config(variant, full, &registry).unwrap();
            let wrist = variant.name.contains("wrist");
            assert_eq!(config.world.cameras.len(), if wrist { 2 } else { 0 });
            assert_eq!(config.model.views().len(), config.world.cameras.len());
        }
        // The rows without wrist cameras are the main table's rows of the same names, at
        // half the post-training and without the intention point.
        let (_, main_full) = main.preset(Some("full")).unwrap();
        let one_camera: Vec<_> = study
            .variants
            .iter()
            .filter(|v| !v.name.contains("wrist"))
            .collect();
        assert_eq!(one_camera.len(), 2);
        for variant in one_camera {
            let same = main
                .variants
                .iter()
                .find(|v| v.name == variant.name)
                .unwrap();
            let mut main_row = main.variant_config(same, main_full, &registry).unwrap();
            main_row.train.steps /= 2;
            main_row.model.intention_point = false;
            assert_eq!(
                study.variant_config(variant, full, &registry).unwrap(),
                main_row,
                "{}",
                variant.name
            );
        }

        let dir = std::env::temp_dir().join(format!("vlia-extends-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let looping = dir.join("self.toml");
        let text = "[ablation]\nname = \"a\"\ndefault_preset = \"q\"\nextends = \"self.toml\"\n[[variants]]\nname = \"x\"\npretrain = false\n";
        std::fs::write(&looping, text).unwrap();
        let message = AblationConfig::load(&looping).unwrap_err().to_string();
        assert!(message.contains("cannot extend itself"), "{message}");
        let missing = text.replace("self.toml", "absent.toml");
        let message = AblationConfig::parse(&missing, &looping)
            .unwrap_err()
            .to_string();
        assert!(message.contains("extends = absent.toml"), "{message}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Each variant of the study `file` at the full preset, beside the main table's row it
    /// varies (`ours` for the `ours...` rows, else `pi0-like`), both as merged configs.
    fn beside_main_rows(file: &str) -> Vec<(String, ExperimentConfig, ExperimentConfig)> {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let main = AblationConfig::load(&configs.join("ablation.toml")).unwrap();
        let study = AblationConfig::load(&configs.join(file)).unwrap();
        let registry = vlia_embodiments::builtin_registry();
        let (_, full) = study.preset(None).unwrap();
        let (_, main_full) = main.preset(Some("full")).unwrap();
        assert_eq!(full, main_full, "{file} runs the full preset");
        study
            .variants
            .iter()
            .map(|variant| {
                let row = if variant.name.starts_with("ours") {
                    "ours"
                } else {
                    "pi0-like (no intention)"
                };
                let same = main.variants.iter().find(|v| v.name == row).unwrap();
                (
                    variant.name.clone(),
                    study.variant_config(variant, full, &registry).unwrap(),
                    main.variant_config(same, main_full, &registry).unwrap(),
                )
            })
            .collect()
    }

    /// The seed study's rows are the main table's `ours` and `pi0-like` at the full preset
    /// with nothing but the run seed changed.
    #[test]
    fn the_seed_study_changes_only_the_seed() {
        let mut seeds = Vec::new();
        for (name, mut config, main_row) in beside_main_rows("ablation_seeds.toml") {
            seeds.push(config.run.seed);
            config.run.seed = main_row.run.seed;
            config.run.name = main_row.run.name.clone();
            assert_eq!(config, main_row, "{name}");
        }
        assert_eq!(seeds, [1, 2, 1, 2]);
    }

    /// Every shipped study loads, and each of its presets plans: a key renamed in the
    /// config types cannot leave a study that only fails when someone runs it.
    #[test]
    fn every_shipped_study_plans() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let registry = vlia_embodiments::builtin_registry();
        let mut studies = 0;
        for entry in std::fs::read_dir(&configs).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if !(name.starts_with("ablation") && name.ends_with(".toml")) {
                continue;
            }
            let study = AblationConfig::load(&path).unwrap();
            for preset in study.presets.keys() {
                let (_, table) = study.preset(Some(preset)).unwrap();
                let variants: Vec<_> = study
                    .variants
                    .iter()
                    .map(|v| {
                        let config = study.variant_config(v, table, &registry);
                        let config = config.unwrap_or_else(|e| panic!("{name} {preset}: {e}"));
                        (v.name.clone(), config, v.pretrain)
                    })
                    .collect();
                crate::ablation::plan::plan(Path::new("/out"), &variants)
                    .unwrap_or_else(|e| panic!("{name} {preset}: {e}"));
            }
            studies += 1;
        }
        assert!(
            studies >= 7,
            "{studies} studies found in {}",
            configs.display()
        );
    }

    /// The post-training study's rows are the main table's `ours` and `pi0-like` at the
    /// full preset, post-trained half as long with seeds 0-2, and `ours` without the
    /// intention point at both lengths with the same seeds.
    #[test]
    fn the_post_training_study_changes_only_its_length_seed_and_point() {
        let mut seeds = Vec::new();
        for (name, mut config, main_row) in beside_main_rows("ablation_post_training.toml") {
            let steps = if name.starts_with("ours (16k") {
                main_row.train.steps
            } else {
                main_row.train.steps / 2
            };
            assert_eq!(config.train.steps, steps, "{name}");
            let without_point = name.contains("no intention point");
            if name.starts_with("ours") {
                assert!(
                    main_row.model.intention_point,
                    "the full preset's `ours` has the point"
                );
            }
            assert_eq!(
                config.model.intention_point,
                main_row.model.intention_point && !without_point,
                "{name}"
            );
            seeds.push(config.run.seed);
            config.run.seed = main_row.run.seed;
            config.run.name = main_row.run.name.clone();
            config.train.steps = main_row.train.steps;
            config.model.intention_point = main_row.model.intention_point;
            assert_eq!(config, main_row, "{name}");
        }
        assert_eq!(seeds, [0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2]);
    }

    #[test]
    fn slugs_are_folder_safe() {
        assert_eq!(
            slug("ours (robot + human pretrain)"),
            "ours-robot-human-pretrain"
        );
        assert_eq!(slug("ours w/o CoT"), "ours-w-o-cot");
    }
}
