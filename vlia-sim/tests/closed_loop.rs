//! The closed-loop evaluator with the scripted expert (must succeed) and a random policy
//! (must not), on seeded scenes of every split.

use vlia_core::{ImageSize, LayoutKind, Policy};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::{ClosedLoopConfig, evaluate_split};
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::random_policy::RandomPolicy;
use vlia_sim::render::Renderer;
use vlia_sim::scene::Split;

const TRIALS: usize = 20;

fn renderer() -> Renderer {
    Renderer::new(ImageSize::new(64, 64).unwrap(), vlia_sim::CAMERA_FOV_DEG).unwrap()
}

#[test]
fn scripted_expert_succeeds_in_every_split() {
    let config = ClosedLoopConfig::default();
    let mut renderer = renderer();
    let mut report = Vec::new();
    for split in Split::ALL {
        let result = evaluate_split(split, TRIALS, 500, &config, &mut renderer, &mut |scene| {
            let expert =
                ScriptedExpert::plan(scene, &Aloha::new(LayoutKind::ZeroPad), &config.sim, 16)?;
            Ok(Box::new(expert) as Box<dyn Policy>)
        })
        .unwrap();
        let failures: Vec<_> = result
            .episodes
            .iter()
            .filter_map(|e| e.failure.clone())
            .collect();
        report.push(format!(
            "{}: {}/{} {failures:?}",
            split.name(),
            result.successes,
            result.trials()
        ));
        assert!(
            result.successes * 100 >= 95 * TRIALS,
            "{}",
            report.join("\n")
        );
    }
    println!("{}", report.join("\n"));
}

#[test]
fn random_policy_fails() {
    let config = ClosedLoopConfig::default();
    let mut renderer = renderer();
    let mut seed = 0;
    for split in [Split::Id, Split::OodPosition] {
        let result = evaluate_split(split, TRIALS, 900, &config, &mut renderer, &mut |_| {
            seed += 1;
            Ok(
                Box::new(RandomPolicy::new(Aloha::new(LayoutKind::ZeroPad), 16, seed))
                    as Box<dyn Policy>,
            )
        })
        .unwrap();
        assert_eq!(result.successes, 0, "{}", split.name());
        assert!(result.episodes.iter().all(|e| e.failure.is_some()));
    }
}
