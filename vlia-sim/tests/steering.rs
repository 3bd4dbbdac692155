//! The steering measure (`vlia_sim::steering`) on scripted policies: one that reaches for
//! whatever object its intention names must come closer to an object when steered to it;
//! one that ignores its intention must show no difference at all.

use vlia_core::{GazePoint, Observation, Policy, PolicyError, PolicyOutput};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::project_oracle;
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::render::Renderer;
use vlia_sim::scene::{Scene, Split};
use vlia_sim::sim::SimConfig;
use vlia_sim::steering::steer_scene;
use vlia_sim::world::GazeWorld;

/// The scripted expert, re-planned for the object nearest to the given intention.
struct FollowsIntention {
    scene: Scene,
    pixels: Vec<Option<GazePoint>>,
    expert: Option<(usize, ScriptedExpert)>,
}

impl Policy for FollowsIntention {
    fn infer(&mut self, observation: &Observation) -> Result<PolicyOutput, PolicyError> {
        let wanted = observation.intention.expect("steered");
        let target = (0..self.pixels.len())
            .filter_map(|i| self.pixels[i].map(|p| (i, p.distance(wanted))))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap()
            .0;
        if self.expert.as_ref().is_none_or(|(t, _)| *t != target) {
            let scene = Scene {
                target,
                ..self.scene.clone()
            };
            let aloha = Aloha::new(vlia_core::LayoutKind::ZeroPad);
            let plan = ScriptedExpert::plan(&scene, &aloha, &SimConfig::default(), 16)?;
            self.expert = Some((target, plan));
        }
        self.expert.as_mut().unwrap().1.infer(observation)
    }

    fn reset(&mut self) {
        self.expert = None;
    }
}

fn renderer() -> Renderer {
    GazeWorld::renderer(&vlia_sim::config::WorldConfig::default()).unwrap()
}

#[test]
fn a_policy_that_follows_its_intention_is_steered_and_a_blind_one_is_not() {
    let config = GazeWorld::closed_loop(&vlia_sim::config::WorldConfig::default());
    let mut renderer = renderer();
    let aloha = Aloha::new(vlia_core::LayoutKind::ZeroPad);
    let (mut followed, mut closer, mut blind_same) = (0, 0, 0);
    let mut blind_total = 0;
    for seed in 0..4 {
        let scene = Scene::robot(500 + seed, Split::Id);
        let pixels = scene
            .objects
            .iter()
            .map(|o| project_oracle(&aloha, &renderer, o.position, scene.plate).target)
            .collect();
        let mut follows = FollowsIntention {
            scene: scene.clone(),
            pixels,
            expert: None,
        };
        for o in steer_scene(&scene, &mut follows, &mut renderer, &config, 150).unwrap() {
            followed += 1;
            closer += usize::from(o.steered_m + 0.02 < o.elsewhere_m);
        }
        let mut blind = ScriptedExpert::plan(&scene, &aloha, &SimConfig::default(), 16).unwrap();
        for o in steer_scene(&scene, &mut blind, &mut renderer, &config, 150).unwrap() {
            blind_total += 1;
            blind_same += usize::from((o.steered_m - o.elsewhere_m).abs() < 1e-9);
        }
    }
    assert!(followed >= 8, "only {followed} objects were steered to");
    assert!(
        closer * 10 >= followed * 9,
        "the intention-following policy came >2 cm closer for only {closer}/{followed} objects"
    );
    assert_eq!(
        blind_same, blind_total,
        "an intention-blind policy moved with the steering"
    );
}
