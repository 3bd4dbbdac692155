//! Intention steering in GazeWorld: the same scene and instruction, with the intention
//! held on each object's pixel in turn (as `vlia serve`'s `gaze` field does). A policy
//! that acts on its intention brings a gripper closer to the object it was steered to
//! than to that object when it was steered elsewhere.

use nalgebra::Point3;
use vlia_core::{CoreError, Hand, Policy, Result};
use vlia_embodiments::aloha::Aloha;

use crate::eval::{ClosedLoopConfig, observe, project_oracle};
use crate::render::Renderer;
use crate::scene::Scene;
use crate::sim::{Outcome, RobotSim, check_chunk};

/// One object of one scene: how close a pinch point came to it.
#[derive(Clone, Debug, PartialEq)]
pub struct SteeredObject {
    pub object: usize,
    /// Closest approach while steered to this object, metres.
    pub steered_m: f64,
    /// Mean over the other objects of the closest approach to this one while steered
    /// there, metres.
    pub elsewhere_m: f64,
}

/// Runs `steps` control steps of `scene` once per object, the intention held on that
/// object's pixel in the head camera (objects out of view are skipped).
pub fn steer_scene(
    scene: &Scene,
    policy: &mut dyn Policy,
    renderer: &mut Renderer,
    config: &ClosedLoopConfig,
    steps: usize,
) -> Result<Vec<SteeredObject>> {
    let aloha = Aloha::new(vlia_core::LayoutKind::ZeroPad);
    let n = scene.objects.len();
    let pixels: Vec<_> = scene
        .objects
        .iter()
        .map(|o| project_oracle(&aloha, renderer, o.position, scene.plate).target)
        .collect();
    // closest[k][j]: closest approach to object j while steered to object k.
    let mut closest = vec![vec![f64::INFINITY; n]; n];
    for k in 0..n {
        let Some(pixel) = pixels[k] else { continue };
        let mut sim = RobotSim::new(
            scene.clone(),
            Aloha::new(vlia_core::LayoutKind::ZeroPad),
            config.sim,
        );
        policy.reset();
        while sim.steps() < steps && *sim.outcome() == Outcome::Running {
            let mut observation = observe(&sim, renderer, &config.cameras)?;
            observation.intention = Some(pixel);
            let output = policy
                .infer(&observation)
                .map_err(|e| CoreError::invalid(format!("the policy failed: {e}")))?;
            check_chunk(&output.actions, observation.state.len())?;
            for action in output.actions.iter().take(config.execute_steps) {
                sim.step(action)?;
                for (j, c) in closest[k].iter_mut().enumerate() {
                    *c = c.min(pinch_distance(&sim, sim.object_positions()[j])?);
                }
                if sim.steps() >= steps || *sim.outcome() != Outcome::Running {
                    break;
                }
            }
        }
    }
    let steered: Vec<usize> = (0..n).filter(|&k| pixels[k].is_some()).collect();
    Ok(steered
        .iter()
        .map(|&j| {
            let others: Vec<f64> = steered
                .iter()
                .filter(|&&k| k != j)
                .map(|&k| closest[k][j])
                .collect();
            SteeredObject {
                object: j,
                steered_m: closest[j][j],
                elsewhere_m: others.iter().sum::<f64>() / others.len().max(1) as f64,
            }
        })
        .filter(|_| steered.len() > 1)
        .collect())
}

/// Distance from the nearer pinch point to `p`, metres.
fn pinch_distance(sim: &RobotSim, p: Point3<f64>) -> Result<f64> {
    let mut nearest = f64::INFINITY;
    for hand in Hand::BOTH {
        let (pinch, _) = sim.aloha().gripper_in_world(sim.state(), hand)?;
        nearest = nearest.min((Point3::from(pinch.translation.vector) - p).norm());
    }
    Ok(nearest)
}
