//! Scenes: a pure function of a seed and a split.
//!
//! World frame: origin at the table centre, x to the right as the head camera sees it,
//! y away from the camera, z up; the table top is z = 0. Units are metres.

use nalgebra::{Point3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use crate::catalogue::{
    ID_BACKGROUNDS, ID_TABLES, OOD_BACKGROUNDS, OOD_TABLES, ObjectKind, PLATE_RADIUS, Surface,
};
use crate::language::{self, Task};
use crate::render::{Lighting, Stage};

/// Evaluation splits, mirroring the paper's ablation and AV-ALOHA's variations. Each
/// changes one factor away from what robot demonstrations show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Split {
    /// Like the robot demonstrations.
    Id,
    /// Objects outside the region robot demonstrations used.
    OodPosition,
    /// Shape/colour pairs never in robot demonstrations.
    OodObject,
    /// Unseen table surfaces and backgrounds.
    OodScene,
    /// Extra objects close to the target.
    Distractors,
    /// Light direction and intensity outside the robot data's range.
    Lighting,
}

impl Split {
    pub const ALL: [Split; 6] = [
        Split::Id,
        Split::OodPosition,
        Split::OodObject,
        Split::OodScene,
        Split::Distractors,
        Split::Lighting,
    ];

    /// Name used in configs and tables.
    pub fn name(self) -> &'static str {
        match self {
            Split::Id => "id",
            Split::OodPosition => "ood_position",
            Split::OodObject => "ood_object",
            Split::OodScene => "ood_scene",
            Split::Distractors => "distractors",
            Split::Lighting => "lighting",
        }
    }

    fn salt(self) -> u64 {
        self as u64 + 1
    }
}

/// One object on the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneObject {
    pub kind: ObjectKind,
    /// Centre of the object.
    pub position: Point3<f64>,
    /// Rotation about the vertical axis, radians.
    pub yaw: f64,
}

/// Everything needed to render and simulate an episode's start.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub split: Split,
    pub task: Task,
    pub objects: Vec<SceneObject>,
    /// Index into `objects` of the instructed object.
    pub target: usize,
    /// Centre of the plate on the table.
    pub plate: Point3<f64>,
    pub table: Surface,
    pub background: [f32; 3],
    pub lighting: Lighting,
    pub instruction: String,
}

/// Where objects may stand, as x and y ranges.
#[derive(Clone, Copy, Debug)]
struct Region {
    x: (f64, f64),
    y: (f64, f64),
}

impl Region {
    fn contains(&self, p: Point3<f64>) -> bool {
        (self.x.0..=self.x.1).contains(&p.x) && (self.y.0..=self.y.1).contains(&p.y)
    }

    /// The region mirrored across x = 0.
    fn mirrored(&self) -> Region {
        Region {
            x: (-self.x.1, -self.x.0),
            y: self.y,
        }
    }
}

/// Where a scene's instructed object stands, by the regions scenes are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// In the robot demonstrations' region (ID and every OOD split but position).
    RobotRange,
    /// Closer to the camera than any robot demonstration (half of the OOD-position split).
    NearCamera,
    /// Farther to a side than any robot demonstration (the other half).
    Side,
    /// Elsewhere in the human clips' wider region.
    HumanRange,
}

/// The region robot demonstrations place objects in (and ID evaluation uses).
const ROBOT_REGION: Region = Region {
    x: (-0.16, 0.16),
    y: (-0.02, 0.09),
};
/// Out-of-distribution positions: closer to the camera than any robot demonstration.
const OOD_NEAR: Region = Region {
    x: (-0.14, 0.14),
    y: (-0.13, -0.07),
};
/// Out-of-distribution positions: farther to the sides.
const OOD_SIDE: Region = Region {
    x: (0.20, 0.25),
    y: (-0.05, 0.10),
};
/// Human demonstrations cover a wider area than either.
const HUMAN_REGION: Region = Region {
    x: (-0.25, 0.25),
    y: (-0.13, 0.11),
};
/// Plate centre ranges.
const PLATE_REGION: Region = Region {
    x: (-0.04, 0.04),
    y: (0.17, 0.21),
};

/// Minimum distance between object centres, and between an object and the plate edge.
const MIN_SPACING: f64 = 0.075;

/// Who a scene is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Audience {
    /// Robot demonstrations and closed-loop evaluation: every factor in distribution
    /// except the split's.
    Robot,
    /// On-task human demonstrations: the same task, with positions, objects and scenes
    /// drawn from the whole catalogue.
    HumanOnTask,
    /// "In-the-wild" pre-training clips: everything varies, including the task.
    HumanWild,
}

impl Scene {
    /// Which region the instructed object stands in.
    pub fn target_placement(&self) -> Placement {
        let p = self.target_object().position;
        if ROBOT_REGION.contains(p) {
            Placement::RobotRange
        } else if OOD_NEAR.contains(p) {
            Placement::NearCamera
        } else if OOD_SIDE.contains(p) || OOD_SIDE.mirrored().contains(p) {
            Placement::Side
        } else {
            Placement::HumanRange
        }
    }

    /// The robot-side scene of `split` for `seed` (demonstrations use [`Split::Id`]).
    pub fn robot(seed: u64, split: Split) -> Scene {
        Self::sample(seed, split, Audience::Robot)
    }

    /// A scene for `audience`. Deterministic in (seed, split, audience).
    pub fn sample(seed: u64, split: Split, audience: Audience) -> Scene {
        let audience_salt = match audience {
            Audience::Robot => 0x5eed_0000,
            Audience::HumanOnTask => 0x5eed_1000,
            Audience::HumanWild => 0x5eed_2000,
        };
        let mut rng = StdRng::seed_from_u64(
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (audience_salt + split.salt()),
        );
        let robot = audience == Audience::Robot;

        let pool: Vec<ObjectKind> = ObjectKind::all()
            .into_iter()
            .filter(|k| !robot || (split == Split::OodObject) != k.in_robot_data())
            .collect();
        let target_kind = pool[rng.random_range(0..pool.len())];
        let distractor_pool: Vec<ObjectKind> = ObjectKind::all()
            .into_iter()
            .filter(|k| *k != target_kind && (!robot || k.in_robot_data()))
            .collect();

        let plate = Point3::new(
            uniform(&mut rng, PLATE_REGION.x),
            uniform(&mut rng, PLATE_REGION.y),
            0.0,
        );
        let target_region = match (audience, split) {
            (Audience::Robot, Split::OodPosition) => {
                if rng.random_bool(0.5) {
                    OOD_NEAR
                } else {
                    let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    Region {
                        x: (side * OOD_SIDE.x.0, side * OOD_SIDE.x.1),
                        y: OOD_SIDE.y,
                    }
                }
            }
            (Audience::Robot, _) => ROBOT_REGION,
            _ => HUMAN_REGION,
        };
        let n_distractors = match (audience, split) {
            (Audience::Robot, Split::Distractors) => 3,
            (Audience::Robot, _) => 1,
            _ => rng.random_range(1..=3),
        };

        let mut objects = Vec::new();
        let target_position = place(&mut rng, target_region, target_kind, &objects, plate, 200)
            .unwrap_or_else(|| {
                Point3::new(
                    mid(target_region.x),
                    mid(target_region.y),
                    target_kind.shape.centre_height(),
                )
            });
        objects.push(SceneObject {
            kind: target_kind,
            position: target_position,
            yaw: rng.random_range(-0.6..0.6),
        });
        for _ in 0..n_distractors {
            let kind = distractor_pool[rng.random_range(0..distractor_pool.len())];
            // Distractors stand near the target in that split, anywhere in the region
            // otherwise.
            let region = if robot && split == Split::Distractors {
                Region {
                    x: (target_position.x - 0.13, target_position.x + 0.13),
                    y: (target_position.y - 0.1, target_position.y + 0.1),
                }
            } else if robot {
                ROBOT_REGION
            } else {
                HUMAN_REGION
            };
            if let Some(position) = place(&mut rng, region, kind, &objects, plate, 200) {
                objects.push(SceneObject {
                    kind,
                    position,
                    yaw: rng.random_range(-0.6..0.6),
                });
            }
        }

        let ood_scene = (robot && split == Split::OodScene) || (!robot && rng.random_bool(0.5));
        let (table, background) = if ood_scene {
            (
                OOD_TABLES[rng.random_range(0..OOD_TABLES.len())],
                OOD_BACKGROUNDS[rng.random_range(0..OOD_BACKGROUNDS.len())],
            )
        } else {
            (
                ID_TABLES[rng.random_range(0..ID_TABLES.len())],
                ID_BACKGROUNDS[rng.random_range(0..ID_BACKGROUNDS.len())],
            )
        };
        let odd_light = (robot && split == Split::Lighting) || (!robot && rng.random_bool(0.3));
        let lighting = sample_lighting(&mut rng, odd_light);

        let task = if audience == Audience::HumanWild && rng.random_bool(0.4) {
            Task::PickUp
        } else {
            Task::PlaceOnPlate
        };
        let instruction = if audience == Audience::HumanWild {
            language::varied(task, target_kind, &mut rng)
        } else {
            language::canonical(task, target_kind)
        };
        Scene {
            split,
            task,
            objects,
            target: 0,
            plate,
            table,
            background,
            lighting,
            instruction,
        }
    }

    /// The table, background and light of this scene.
    pub fn stage(&self) -> Stage {
        Stage {
            table: self.table,
            background: self.background,
            lighting: self.lighting,
        }
    }

    /// The instructed object.
    pub fn target_object(&self) -> &SceneObject {
        &self.objects[self.target]
    }

    /// The same scene naming object `index` instead, phrased as `audience`'s
    /// instructions are (in the wild: a template drawn by `seed`; otherwise the
    /// canonical phrasing).
    pub fn with_target_for(&self, index: usize, audience: Audience, seed: u64) -> Option<Scene> {
        let mut scene = self.with_target(index)?;
        if audience == Audience::HumanWild {
            let mut rng = StdRng::seed_from_u64(seed ^ 0x7a5c_0000);
            scene.instruction = language::varied(self.task, scene.target_object().kind, &mut rng);
        }
        Some(scene)
    }

    /// The same scene with the instruction naming object `index` instead (for
    /// counterfactual tests).
    pub fn with_target(&self, index: usize) -> Option<Scene> {
        let object = self.objects.get(index)?;
        let mut scene = self.clone();
        scene.target = index;
        scene.instruction = language::canonical(self.task, object.kind);
        Some(scene)
    }
}

fn sample_lighting(rng: &mut StdRng, odd: bool) -> Lighting {
    // In distribution: light from above, slightly behind the camera; odd: low and from a
    // side, much dimmer or brighter.
    let (elevation, azimuth, intensity): (f64, f64, f32) = if odd {
        let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let bright = rng.random_bool(0.5);
        (
            rng.random_range(0.25..0.5),
            side * rng.random_range(1.2..1.9),
            if bright {
                rng.random_range(1.3..1.6)
            } else {
                rng.random_range(0.35..0.5)
            },
        )
    } else {
        (
            rng.random_range(1.0..1.3),
            rng.random_range(-0.5..0.5),
            rng.random_range(0.8..1.0),
        )
    };
    let direction = Vector3::new(
        elevation.cos() * azimuth.sin(),
        -elevation.cos() * azimuth.cos(),
        elevation.sin(),
    )
    .normalize();
    Lighting {
        direction,
        intensity,
        ambient: 0.3,
    }
}

fn uniform(rng: &mut StdRng, range: (f64, f64)) -> f64 {
    rng.random_range(range.0.min(range.1)..=range.0.max(range.1))
}

fn mid(range: (f64, f64)) -> f64 {
    (range.0 + range.1) / 2.0
}

/// A free spot for an object of `kind` in `region`, or `None` after `tries` attempts.
fn place(
    rng: &mut StdRng,
    region: Region,
    kind: ObjectKind,
    others: &[SceneObject],
    plate: Point3<f64>,
    tries: usize,
) -> Option<Point3<f64>> {
    for _ in 0..tries {
        let p = Point3::new(
            uniform(rng, region.x),
            uniform(rng, region.y),
            kind.shape.centre_height(),
        );
        let clear_of_plate = (p.xy() - plate.xy()).norm() > PLATE_RADIUS + MIN_SPACING * 0.6;
        let clear_of_others = others
            .iter()
            .all(|o| (o.position.xy() - p.xy()).norm() > MIN_SPACING);
        if clear_of_plate && clear_of_others {
            return Some(p);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_pure_functions_of_seed_and_split() {
        for split in Split::ALL {
            assert_eq!(Scene::robot(42, split), Scene::robot(42, split));
        }
        assert_ne!(Scene::robot(1, Split::Id), Scene::robot(2, Split::Id));
    }

    #[test]
    fn splits_change_the_factor_they_name() {
        let mut placements = std::collections::BTreeSet::new();
        for seed in 0..50 {
            let id = Scene::robot(seed, Split::Id);
            assert!(id.objects.iter().all(|o| o.kind.in_robot_data()));
            assert!(ID_TABLES.contains(&id.table));
            assert_eq!(id.target_placement(), Placement::RobotRange);
            let pos = Scene::robot(seed, Split::OodPosition);
            let placement = pos.target_placement();
            assert!(
                matches!(placement, Placement::NearCamera | Placement::Side),
                "{placement:?} at {:?}",
                pos.target_object().position
            );
            placements.insert(format!("{placement:?}"));

            assert!(
                !Scene::robot(seed, Split::OodObject)
                    .target_object()
                    .kind
                    .in_robot_data()
            );
            assert!(OOD_TABLES.contains(&Scene::robot(seed, Split::OodScene).table));
            assert!(Scene::robot(seed, Split::Distractors).objects.len() >= 3);
            assert!(Scene::robot(seed, Split::Lighting).lighting.direction.z < 0.5);
        }
        // Both halves of the OOD-position split occur.
        assert_eq!(placements.len(), 2, "{placements:?}");
    }

    #[test]
    fn objects_do_not_overlap_and_counterfactuals_rename_the_target() {
        for seed in 0..50 {
            let s = Scene::sample(seed, Split::Id, Audience::HumanWild);
            for (i, a) in s.objects.iter().enumerate() {
                for b in &s.objects[i + 1..] {
                    assert!((a.position.xy() - b.position.xy()).norm() > MIN_SPACING);
                }
            }
            let robot = Scene::robot(seed, Split::Id);
            let other = robot.with_target(1).unwrap();
            assert!(other.instruction.contains(&robot.objects[1].kind.name()));
        }
    }
}
