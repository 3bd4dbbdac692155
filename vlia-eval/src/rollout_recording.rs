//! `vlia eval --record`: the traced episodes of an evaluation as one Rerun recording.
//! Each episode is its own entity tree (`<split>_<k>/...`) on the `step` timeline: the
//! head camera as the policy saw it, the predicted gaze of the chunk being executed and
//! the oracle intention over it, the joint state and executed action per joint, and the
//! instruction.

use std::path::{Path, PathBuf};

use vlia_sim::config::WorldConfig;
use vlia_train::error::Result;

use crate::video::Rollouts;

#[cfg(not(feature = "rerun"))]
pub fn record(_rollouts: &Rollouts, _world: &WorldConfig, _path: &Path) -> Result<PathBuf> {
    Err(crate::recording::not_built("--record"))
}

#[cfg(feature = "rerun")]
pub fn record(rollouts: &Rollouts, world: &WorldConfig, path: &Path) -> Result<PathBuf> {
    use vlia_core::{Embodiment, LayoutKind};
    use vlia_embodiments::aloha::Aloha;
    use vlia_sim::eval::{EpisodeResult, project_oracle};
    use vlia_sim::world::GazeWorld;

    use crate::recording::Recording;
    use crate::video::{self, overlay};

    let recording = Recording::create(path, "vlia eval")?;
    let mut renderer = GazeWorld::renderer(world)?;
    let aloha = Aloha::new(LayoutKind::ZeroPad);
    let names: Vec<String> = aloha.joints().iter().map(|j| j.name.clone()).collect();
    let camera = aloha.rig().world_from_camera;
    let mut episodes: Vec<(String, &EpisodeResult)> = Vec::new();
    for split in &rollouts.splits {
        for (i, e) in split.episodes.iter().enumerate() {
            episodes.push((video::episode_name(split.split, i), e));
        }
    }
    for (i, pair) in rollouts.counterfactual.iter().enumerate() {
        episodes.push((format!("{}/given", video::pair_name(i)), &pair.original));
        episodes.push((format!("{}/changed", video::pair_name(i)), &pair.changed));
    }
    for (root, result) in episodes {
        let Some(trace) = &result.trace else {
            continue;
        };
        recording.text(
            &format!("{root}/instruction"),
            &format!(
                "{}\n\n{}",
                trace.scene.instruction,
                match (&result.success, &result.failure) {
                    (true, _) => format!("success at step {}", result.steps),
                    (false, reason) =>
                        format!("failed: {}", reason.as_deref().unwrap_or("no reason given")),
                }
            ),
        )?;
        let stage = trace.scene.stage();
        for (step, now) in trace.steps.iter().enumerate() {
            recording.at(step);
            let image = renderer.render(&stage, &now.bodies, &camera);
            recording.image(&format!("{root}/camera"), &image)?;
            let query = trace.query_at(step);
            recording.point(
                &format!("{root}/camera/intention/predicted"),
                query.and_then(|q| q.gaze),
                overlay::INTENTION,
            )?;
            let oracle = project_oracle(&aloha, &renderer, now.target, trace.scene.plate);
            recording.point(
                &format!("{root}/camera/intention/oracle"),
                oracle.looked_at(now.holds_target),
                overlay::NAMED_OBJECT,
            )?;
            recording.scalars(&format!("{root}/state"), &names, &now.state)?;
            if let Some(action) = trace.actions.get(step) {
                recording.scalars(&format!("{root}/action"), &names, action)?;
            }
        }
    }
    recording.finish()
}
