//! A miniature of the shipped ablation, end to end through the same code path as
//! `vlia ablate`: the shipped variants of experiments/configs/ablation.toml under a tiny
//! preset (a few steps, a few trials), then checks that every row and column of the
//! results is filled from real closed-loop trials, that phases were shared as planned,
//! and that a second run reuses every training and reproduces the table.

use std::path::Path;

use burn::prelude::Device;
use experiments::ablation::{AblationOptions, run};
use vlia_train::ProgressOutput;

const MINI_PRESET: &str = r#"
[presets.mini]
model.horizon = 8
train.grounding_steps = 2
train.pretrain_steps = 3
train.steps = 3
train.batch_size = 4
train.warmup_steps = 1
train.frozen_backbone_steps = 1
train.checkpoint_every = 100
eval.trials_id = 2
eval.trials_ood = 1
eval.held_out_clips = 1
eval.counterfactual_scenes = 2
eval.video_size = 96
world.image_size = 32
world.human_on_task_clips = 2
world.human_wild_clips = 2
world.robot_demos = 2
world.execute_steps = 8
"#;

fn options(config: &Path, out: &Path) -> AblationOptions {
    AblationOptions {
        config_path: config.to_path_buf(),
        preset: Some("mini".into()),
        output_dir: Some(out.to_path_buf()),
        device: Device::flex(),
        // Two at a time: exercises the worker threads (results must not depend on it).
        jobs: 2,
        threads: 1,
        progress: ProgressOutput::Hidden,
    }
}

#[test]
fn the_shipped_ablation_runs_in_miniature() {
    let shipped =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/configs/ablation.toml");
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ablation.toml");
    let text = std::fs::read_to_string(&shipped).unwrap() + MINI_PRESET;
    std::fs::write(&config, text).unwrap();
    let registry = vlia_embodiments::builtin_registry();

    let outcome = run(&options(&config, dir.path()), &registry).unwrap();
    let names: Vec<&str> = outcome.rows.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "ours",
            "ours w/o CoT",
            "ours (robot only)",
            "ours (robot + human finetune)",
            "ours (robot + human pretrain)",
            "ours (oracle intention)",
            "pi0-like (no intention)",
            "ours (aligned layout)"
        ]
    );
    for row in &outcome.rows {
        let splits: Vec<(&str, usize)> = row
            .report
            .closed_loop
            .iter()
            .map(|s| (s.split.as_str(), s.success.trials))
            .collect();
        assert_eq!(
            splits,
            [
                ("id", 2),
                ("ood_position", 1),
                ("ood_object", 1),
                ("ood_scene", 1)
            ],
            "{}",
            row.name
        );
        // With the oracle intention the gaze is given, not predicted.
        let predicts_intention = row.config.model.cot && !row.config.eval.oracle_intention;
        assert_eq!(
            row.report.intention_transfer.is_some(),
            predicts_intention,
            "{}",
            row.name
        );
        // Each split scores its own episodes; together they are the pooled transfer.
        let per_split: Vec<usize> = row
            .report
            .closed_loop
            .iter()
            .filter_map(|s| s.transfer.as_ref().map(|t| t.episodes))
            .collect();
        match &row.report.intention_transfer {
            Some(pooled) => {
                assert_eq!(per_split, [2, 1, 1, 1], "{}", row.name);
                assert_eq!(pooled.episodes, 5, "{}", row.name);
                let mean = |t: &vlia_eval::closed_loop::TransferSummary| {
                    t.mean_error_percent * t.episodes as f64
                };
                let summed: f64 = row
                    .report
                    .closed_loop
                    .iter()
                    .filter_map(|s| s.transfer.as_ref())
                    .map(mean)
                    .sum();
                assert!((summed - mean(pooled)).abs() < 1e-6, "{}", row.name);
            }
            None => assert!(per_split.is_empty(), "{}", row.name),
        }
        assert_eq!(
            row.report.counterfactual.is_some(),
            predicts_intention,
            "{}",
            row.name
        );
        assert!(row.report.offline.frames > 0 && row.report.offline.wrist_error_cm.is_finite());
        assert!(
            row.figure_dir.join("predictions.png").exists(),
            "{}",
            row.name
        );
    }

    let results: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&outcome.results_json).unwrap()).unwrap();
    let trainings = results["trainings"].as_array().unwrap();
    // Two pre-trainings (with and without an intention head; the aligned layout shares
    // ours') and six post-trainings (ours and w/o CoT are one trained model).
    let pretrainings = trainings
        .iter()
        .filter(|t| t["dir"].as_str().unwrap().contains("pretrain-"))
        .count();
    assert_eq!((pretrainings, trainings.len()), (2, 8));
    // The pre-training of ours grounds first (2 + 3 steps); pi0-like has nothing to
    // ground (3 steps).
    let mut pretrain_steps: Vec<u64> = trainings
        .iter()
        .filter(|t| t["dir"].as_str().unwrap().contains("pretrain-"))
        .map(|t| t["steps"].as_u64().unwrap())
        .collect();
    pretrain_steps.sort();
    assert_eq!(pretrain_steps, [3, 5]);
    let ours = &outcome.rows[0];
    assert_eq!(ours.checkpoint, outcome.rows[1].checkpoint);
    let oracle = outcome
        .rows
        .iter()
        .find(|r| r.name == "ours (oracle intention)")
        .unwrap();
    assert_eq!(
        ours.checkpoint, oracle.checkpoint,
        "the oracle row evaluates ours"
    );
    // The flat summary scripts read, and the learning gates of `ours`.
    for v in results["variants"].as_array().unwrap() {
        let summary = &v["summary"];
        for key in [
            "gaze_error_intention_pct",
            "centre_guess_intention_pct",
            "gaze_error_all_pct",
            "counterfactual_following",
            "counterfactual_chance",
            "transfer_median_pct",
            "success_id",
            "success_ood_position",
            "success_ood_object",
            "success_ood_scene",
            "grasp_id",
            "closest_approach_cm_id",
        ] {
            assert!(summary.get(key).is_some(), "{}: no {key}", v["name"]);
        }
        assert!(summary["success_id"].is_f64(), "{}", v["name"]);
        assert!(summary["closest_approach_cm_id"].as_f64().unwrap() > 0.0);
    }
    let gates = results["gates"].as_array().unwrap();
    assert_eq!(gates.len(), 5);
    assert!(gates.iter().all(|g| g["passed"].is_boolean()));
    // Each declared comparison, pooled over its splits, with a p-value in [0, 1].
    let comparisons = results["comparisons"].as_array().unwrap();
    assert_eq!(comparisons.len(), 5);
    for c in comparisons {
        let trials = c["better_rate"]["trials"].as_u64().unwrap();
        let splits = c["splits"].as_array().unwrap().len() as u64;
        // Two ID trials, one per OOD split in the mini preset.
        let expected: u64 = c["splits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| if s == "id" { 2 } else { 1 })
            .sum();
        assert!(splits > 0);
        assert_eq!(trials, expected, "{c}");
        let p = c["p_value"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{c}");
    }

    let table = std::fs::read_to_string(&outcome.results_md).unwrap();
    for name in names {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("no row for {name} in\n{table}"));
        // Four split cells and the ID grasp rate, of the form `s/n (..%, ..-..%)`.
        assert_eq!(
            line.matches("%, ").count(),
            5 + usize::from(line.contains("chance")),
            "{line}"
        );
    }
    assert!(table.contains("Intention transfer by split"), "{table}");
    assert!(
        table.contains("What the first predicted gaze looks at, by split"),
        "{table}"
    );
    // Each split's first gazes lie nearest to one of the scene's objects or the plate.
    let ours = results["variants"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["name"] == "ours")
        .unwrap();
    for split in ours["report"]["closed_loop"].as_array().unwrap() {
        let shares = &split["transfer"]["looked_at"];
        let total: f64 = ["named_object", "other_object", "plate"]
            .iter()
            .map(|k| shares[k].as_f64().unwrap())
            .sum();
        assert!((total - 1.0).abs() < 1e-9, "{split}");
    }
    assert!(outcome.root.join("figures/success_rates.png").exists());
    // The shipped file asks for one rollout video per split and a counterfactual pair;
    // results.md links each, relative to its own folder.
    for row in &outcome.rows {
        assert_eq!(row.videos.error, None, "{}", row.name);
        assert_eq!(row.videos.files.len(), 5, "{}", row.name);
        for f in &row.videos.files {
            let link = f.path.strip_prefix(&outcome.root).unwrap();
            assert!(f.path.is_file() && table.contains(&format!("]({})", link.display())));
        }
    }

    // Again: every training is reused and the seeded trials give the same table.
    let again = run(&options(&config, dir.path()), &registry).unwrap();
    let reused: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&again.results_json).unwrap()).unwrap();
    assert!(
        reused["trainings"]
            .as_array()
            .unwrap()
            .iter()
            .all(|t| t["seconds"].is_null())
    );
    for (a, b) in outcome.rows.iter().zip(&again.rows) {
        assert_eq!(a.report.closed_loop, b.report.closed_loop, "{}", a.name);
        assert_eq!(a.report.offline, b.report.offline, "{}", a.name);
    }
}
