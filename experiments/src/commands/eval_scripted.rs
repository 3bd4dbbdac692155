//! `vlia eval-scripted`: the closed-loop evaluator with the privileged scripted expert and
//! a random policy, on the config's seeded trials of every split. A sanity check of the
//! world and the evaluator (expert near 100%, random near 0%) before any learning.

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use vlia_core::{LayoutKind, Policy, Registry, load_config};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::random_policy::RandomPolicy;
use vlia_sim::scene::Split;
use vlia_sim::world::GazeWorld;
use vlia_train::config::ExperimentConfig;

pub fn run(registry: &Registry, config_path: &Path) -> Result<(), String> {
    let config: ExperimentConfig = load_config(config_path, registry).map_err(|e| e.to_string())?;
    let closed_loop = GazeWorld::closed_loop(&config.world);
    let mut renderer = GazeWorld::renderer(&config.world).map_err(|e| e.to_string())?;
    let horizon = config.model.horizon;
    let trials = |split: Split| {
        if split == Split::Id {
            config.eval.trials_id
        } else {
            config.eval.trials_ood
        }
    };
    let total: usize = Split::ALL.iter().map(|&s| 2 * trials(s)).sum();
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "evaluating {bar:40} {pos}/{len} episodes [{elapsed_precise}]",
        )
        .map_err(|e| e.to_string())?,
    );
    let mut rows = Vec::new();
    for split in Split::ALL {
        let n = trials(split);
        let expert = vlia_sim::eval::evaluate_split(
            split,
            n,
            config.eval.seed,
            &closed_loop,
            &mut renderer,
            &mut |scene| {
                bar.inc(1);
                Ok(Box::new(ScriptedExpert::plan(
                    scene,
                    &Aloha::new(LayoutKind::ZeroPad),
                    &closed_loop.sim,
                    horizon,
                )?) as Box<dyn Policy>)
            },
        )
        .map_err(|e| e.to_string())?;
        let mut seed = config.run.seed;
        let random = vlia_sim::eval::evaluate_split(
            split,
            n,
            config.eval.seed,
            &closed_loop,
            &mut renderer,
            &mut |_| {
                bar.inc(1);
                seed += 1;
                Ok(Box::new(RandomPolicy::new(
                    Aloha::new(LayoutKind::ZeroPad),
                    horizon,
                    seed,
                )) as Box<dyn Policy>)
            },
        )
        .map_err(|e| e.to_string())?;
        rows.push((split, expert.successes, random.successes, n));
    }
    bar.finish_and_clear();
    println!("| split | scripted expert | random policy |");
    println!("|---|---|---|");
    for (split, expert, random, n) in rows {
        println!("| {} | {expert}/{n} | {random}/{n} |", split.name());
    }
    Ok(())
}
