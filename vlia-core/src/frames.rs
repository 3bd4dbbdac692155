//! Expressing a clip's hand trajectories in the camera frame of its first frame, as the
//! paper does for all human data ("the camera coordinate system of the first frame in each
//! clip serving as the reference").

use nalgebra::Isometry3;

use crate::error::{CoreError, Result};
use crate::hand_pose::HandPose;

/// The frame in which per-frame hand poses are given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceFrame {
    /// A fixed world frame (e.g. motion capture).
    World,
    /// The camera frame of the same video frame (e.g. a monocular hand tracker).
    CameraOfEachFrame,
}

/// Re-expresses `hands[t]` in the camera frame of frame 0.
///
/// `world_from_camera[t]` is the camera pose of frame `t` (it maps camera coordinates to
/// world coordinates). Errors when the slices are empty or differ in length.
pub fn to_first_camera_frame(
    world_from_camera: &[Isometry3<f64>],
    hands: &[HandPose],
    source: SourceFrame,
) -> Result<Vec<HandPose>> {
    if world_from_camera.len() != hands.len() {
        return Err(CoreError::invalid(format!(
            "{} camera poses for {} hand poses: give one camera pose per frame",
            world_from_camera.len(),
            hands.len()
        )));
    }
    let Some(first) = world_from_camera.first() else {
        return Err(CoreError::invalid("a clip needs at least one frame"));
    };
    let first_from_world = first.inverse();
    Ok(world_from_camera
        .iter()
        .zip(hands)
        .map(|(world_from_t, hand)| {
            let transform = match source {
                SourceFrame::World => first_from_world,
                SourceFrame::CameraOfEachFrame => first_from_world * world_from_t,
            };
            hand.transformed(&transform)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

    fn hand_at(p: Point3<f64>) -> HandPose {
        HandPose {
            wrist_position: p,
            wrist_rotation: Rotation3::identity(),
            fingertips: [p; 5],
        }
    }

    #[test]
    fn known_transform_moves_points_as_computed_by_hand() {
        // Frame 0: camera at the world origin, looking along world +z.
        // Frame 1: camera moved 1 m along world x and turned 90 deg about world y.
        let cam0 = Isometry3::identity();
        let cam1 = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        );
        // A point 2 m in front of camera 1: in world, R_y(90)*(0,0,2) + (1,0,0) = (3,0,0).
        let in_cam1 = hand_at(Point3::new(0.0, 0.0, 2.0));
        let out = to_first_camera_frame(
            &[cam0, cam1],
            &[hand_at(Point3::origin()), in_cam1],
            SourceFrame::CameraOfEachFrame,
        )
        .unwrap();
        assert!((out[1].wrist_position - Point3::new(3.0, 0.0, 0.0)).norm() < 1e-12);
        // The wrist orientation picks up the camera's rotation.
        let expected = Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        assert!(
            (out[1].wrist_rotation.matrix() - expected.matrix())
                .abs()
                .max()
                < 1e-12
        );
        // Frame 0 is the reference: unchanged.
        assert_eq!(out[0].wrist_position, Point3::origin());

        // World-frame input with a shifted first camera: subtract the camera's offset.
        let cam0_shifted = Isometry3::translation(0.0, 0.5, 0.0);
        let out = to_first_camera_frame(
            &[cam0_shifted],
            &[hand_at(Point3::new(0.0, 0.5, 1.0))],
            SourceFrame::World,
        )
        .unwrap();
        assert!((out[0].wrist_position - Point3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn mismatched_or_empty_clips_are_errors() {
        assert!(to_first_camera_frame(&[], &[], SourceFrame::World).is_err());
        let err = to_first_camera_frame(&[Isometry3::identity()], &[], SourceFrame::World)
            .unwrap_err()
            .to_string();
        assert!(err.contains("1 camera poses for 0 hand poses"), "{err}");
    }
}
