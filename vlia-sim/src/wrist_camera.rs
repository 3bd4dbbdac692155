//! Cameras on ALOHA's wrists (`[world] cameras`): each rides on its arm's last link, above
//! and behind the fingers, looking past them at what the gripper approaches, as the real
//! ALOHA's `cam_left_wrist` and `cam_right_wrist` do. Rendered with the head camera's
//! renderer (the same size and field of view); the mount is our own choice, not a
//! measurement of a real ALOHA.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};
use vlia_core::camera::look_at;
use vlia_core::sample::Views;
use vlia_core::{Hand, Result};
use vlia_embodiments::aloha::Aloha;

use crate::render::{Body, Renderer, Stage};

/// One wrist camera, by the name openpi and LeRobot give ALOHA's.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum WristCamera {
    CamLeftWrist,
    CamRightWrist,
}

/// The mount in the pinch frame (x along the fingers, z up when the gripper is level):
/// 12 cm behind the pinch point and 7 cm above it, aimed 15 cm ahead of it and 3 cm below.
const EYE: [f64; 3] = [-0.12, 0.0, 0.07];
const AIM: [f64; 3] = [0.15, 0.0, -0.03];

impl WristCamera {
    pub const ALL: [WristCamera; 2] = [WristCamera::CamLeftWrist, WristCamera::CamRightWrist];

    /// The camera's name in `[model] cameras` and requests.
    pub fn name(self) -> &'static str {
        match self {
            WristCamera::CamLeftWrist => "cam_left_wrist",
            WristCamera::CamRightWrist => "cam_right_wrist",
        }
    }

    pub fn hand(self) -> Hand {
        match self {
            WristCamera::CamLeftWrist => Hand::Left,
            WristCamera::CamRightWrist => Hand::Right,
        }
    }

    /// The camera's pose (OpenCV axes) for the robot's native state `native`.
    pub fn world_from_camera(self, aloha: &Aloha, native: &[f32]) -> Result<Isometry3<f64>> {
        let (pinch, _) = aloha.gripper_in_world(native, self.hand())?;
        let eye = pinch * Point3::from(EYE);
        let aim = pinch * Point3::from(AIM);
        let up = pinch.rotation * Vector3::z();
        look_at(eye, aim, up)
    }
}

/// The images of `cameras` for the robot at `native` among `bodies`.
pub fn render_wrist_views(
    cameras: &[WristCamera],
    renderer: &mut Renderer,
    stage: &Stage,
    bodies: &[Body],
    aloha: &Aloha,
    native: &[f32],
) -> Result<Views> {
    cameras
        .iter()
        .map(|camera| {
            let pose = camera.world_from_camera(aloha, native)?;
            Ok((
                camera.name().to_string(),
                renderer.render(stage, bodies, &pose),
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::ClosedLoopConfig;
    use crate::robot_demo::record_robot_demo;
    use vlia_core::ImageSize;

    /// Where the expert's gripper comes closest to the instructed object, that arm's
    /// wrist camera sees the object in front of it; and the view follows the arm.
    #[test]
    fn the_wrist_camera_sees_what_its_gripper_reaches_for() {
        let mut renderer = Renderer::new(ImageSize::new(64, 64).unwrap(), 60.0).unwrap();
        let demo = record_robot_demo(3, &ClosedLoopConfig::default(), &mut renderer).unwrap();
        assert!(demo.success);
        let aloha = Aloha::new(vlia_core::LayoutKind::ZeroPad);
        let target = demo.scene.target;
        let (mut best, mut at) = (f64::INFINITY, (0, WristCamera::CamLeftWrist));
        for (t, frame) in demo.frames.iter().enumerate() {
            for camera in WristCamera::ALL {
                let (pinch, _) = aloha.gripper_in_world(&frame.state, camera.hand()).unwrap();
                let d = (Point3::from(pinch.translation.vector) - frame.object_positions[target])
                    .norm();
                if d < best {
                    (best, at) = (d, (t, camera));
                }
            }
        }
        let (t, camera) = at;
        let frame = &demo.frames[t];
        let pose = camera.world_from_camera(&aloha, &frame.state).unwrap();
        let seen = renderer
            .intrinsics()
            .project(&(pose.inverse() * frame.object_positions[target]))
            .expect("the object is in front of the camera");
        assert!(
            ImageSize::new(64, 64).unwrap().contains(seen),
            "the object projects to {seen:?}, outside the wrist view"
        );
        let views = demo
            .wrist_views(t, &mut renderer, &aloha, &[camera])
            .unwrap();
        let early = demo
            .wrist_views(0, &mut renderer, &aloha, &[camera])
            .unwrap();
        assert_eq!(views[camera.name()].size(), ImageSize::new(64, 64).unwrap());
        assert_ne!(
            views[camera.name()],
            early[camera.name()],
            "the view follows the arm"
        );
    }
}
