//! Pinhole cameras in the OpenCV convention: x right, y down, z forward (into the scene).
//! Pixel coordinates are continuous with (0, 0) at the top-left corner of the image, so
//! the centre of pixel (u, v) is (u + 0.5, v + 0.5).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{CoreError, Result};
use crate::gaze::{GazePoint, ImageSize};

/// Intrinsics of a pinhole camera.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PinholeIntrinsics {
    /// Focal lengths in pixels.
    pub fx: f64,
    pub fy: f64,
    /// Principal point in pixels.
    pub cx: f64,
    pub cy: f64,
    /// Image size the intrinsics refer to.
    pub size: ImageSize,
}

impl PinholeIntrinsics {
    /// A camera with square pixels, the principal point at the image centre and the given
    /// horizontal field of view in degrees.
    pub fn from_horizontal_fov(size: ImageSize, fov_deg: f64) -> Result<Self> {
        if !(fov_deg > 0.0 && fov_deg < 180.0) {
            return Err(CoreError::invalid(format!(
                "horizontal field of view must be in (0, 180) degrees, got {fov_deg}"
            )));
        }
        let f = f64::from(size.width) / 2.0 / (fov_deg.to_radians() / 2.0).tan();
        Ok(PinholeIntrinsics {
            fx: f,
            fy: f,
            cx: f64::from(size.width) / 2.0,
            cy: f64::from(size.height) / 2.0,
            size,
        })
    }

    /// The unit ray through a pixel, in the camera frame.
    pub fn ray(&self, p: GazePoint) -> Vector3<f64> {
        Vector3::new(
            (f64::from(p.x) - self.cx) / self.fx,
            (f64::from(p.y) - self.cy) / self.fy,
            1.0,
        )
        .normalize()
    }

    /// Projects a point given in the camera frame; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<GazePoint> {
        if p.z <= 1e-9 {
            return None;
        }
        Some(GazePoint::new(
            (self.fx * p.x / p.z + self.cx) as f32,
            (self.fy * p.y / p.z + self.cy) as f32,
        ))
    }
}

/// The pose (`world_from_camera`) of a camera at `eye` looking at `target`, with the
/// image's "up" as close to `up` as possible. Errors when `target == eye` or the view
/// direction is parallel to `up`.
pub fn look_at(eye: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Result<Isometry3<f64>> {
    let forward = target - eye;
    if forward.norm() < 1e-12 {
        return Err(CoreError::invalid("look_at: target equals eye"));
    }
    let forward = forward.normalize();
    let right = forward.cross(&up);
    if right.norm() < 1e-9 {
        return Err(CoreError::invalid(
            "look_at: view direction is parallel to the up vector",
        ));
    }
    let right = right.normalize();
    let down = forward.cross(&right);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
    Ok(Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_and_project_are_inverse() {
        let k =
            PinholeIntrinsics::from_horizontal_fov(ImageSize::new(64, 48).unwrap(), 90.0).unwrap();
        assert!((k.fx - 32.0).abs() < 1e-12);
        let p = GazePoint::new(10.5, 40.25);
        let ray = k.ray(p);
        let back = k.project(&Point3::from(ray * 2.5)).unwrap();
        assert!((back.x - p.x).abs() < 1e-4 && (back.y - p.y).abs() < 1e-4);
        assert!(k.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let pose = look_at(
            Point3::new(0.0, -0.5, 0.5),
            Point3::new(0.0, 0.0, 0.0),
            Vector3::z(),
        )
        .unwrap();
        let target_in_camera = pose.inverse_transform_point(&Point3::origin());
        assert!(target_in_camera.x.abs() < 1e-12 && target_in_camera.y.abs() < 1e-12);
        assert!(target_in_camera.z > 0.0);
        // A point above the target appears above the image centre (negative y).
        let above = pose.inverse_transform_point(&Point3::new(0.0, 0.0, 0.1));
        assert!(above.y < 0.0);
        assert!(look_at(Point3::origin(), Point3::new(0.0, 0.0, 1.0), Vector3::z()).is_err());
    }
}
