//! A hand's pose as the unified layout stores it: wrist position and rotation plus the
//! five fingertip positions.

use nalgebra::{Isometry3, Point3, Rotation3, Vector3};

use crate::action_layout::{
    Fingertip, Hand, UnifiedVector, fingertip_range, wrist_position_range, wrist_rotation_range,
};
use crate::error::Result;
use crate::rotation::Rot6d;

/// One hand: wrist pose and fingertip positions, all in one frame (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandPose {
    pub wrist_position: Point3<f64>,
    pub wrist_rotation: Rotation3<f64>,
    /// Thumb, index, middle, ring, little.
    pub fingertips: [Point3<f64>; 5],
}

impl HandPose {
    /// This pose expressed in another frame: `transform` maps the current frame into it.
    pub fn transformed(&self, transform: &Isometry3<f64>) -> HandPose {
        HandPose {
            wrist_position: transform * self.wrist_position,
            wrist_rotation: transform.rotation.to_rotation_matrix() * self.wrist_rotation,
            fingertips: self.fingertips.map(|p| transform * p),
        }
    }

    /// Writes this hand into its 24 slots of a unified vector.
    pub fn write(&self, hand: Hand, unified: &mut UnifiedVector) {
        write_point(
            unified,
            wrist_position_range(hand).start,
            &self.wrist_position,
        );
        let r6 = Rot6d::from_matrix(&self.wrist_rotation).to_f32();
        unified[wrist_rotation_range(hand)].copy_from_slice(&r6);
        for (finger, p) in Fingertip::ALL.iter().zip(&self.fingertips) {
            write_point(unified, fingertip_range(hand, *finger).start, p);
        }
    }

    /// Reads a hand from its slots; the rotation is orthonormalised (Gram-Schmidt), which
    /// fails on a degenerate 6-D value.
    pub fn read(hand: Hand, unified: &UnifiedVector) -> Result<HandPose> {
        let rotation = Rot6d::from_f32(&unified[wrist_rotation_range(hand)])?.to_matrix()?;
        Ok(HandPose {
            wrist_position: read_point(unified, wrist_position_range(hand).start),
            wrist_rotation: rotation,
            fingertips: Fingertip::ALL
                .map(|finger| read_point(unified, fingertip_range(hand, finger).start)),
        })
    }

    /// The 6 keypoints of the paper's hand error: the wrist, then the fingertips.
    pub fn keypoints(&self) -> [Point3<f64>; 6] {
        let f = self.fingertips;
        [self.wrist_position, f[0], f[1], f[2], f[3], f[4]]
    }
}

fn write_point(unified: &mut UnifiedVector, start: usize, p: &Point3<f64>) {
    unified[start] = p.x as f32;
    unified[start + 1] = p.y as f32;
    unified[start + 2] = p.z as f32;
}

fn read_point(unified: &UnifiedVector, start: usize) -> Point3<f64> {
    Point3::from(Vector3::new(
        f64::from(unified[start]),
        f64::from(unified[start + 1]),
        f64::from(unified[start + 2]),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action_layout::UNIFIED_DIM;
    use crate::rotation::geodesic_angle_deg;

    #[test]
    fn write_then_read_recovers_the_pose() {
        let pose = HandPose {
            wrist_position: Point3::new(0.1, -0.2, 0.5),
            wrist_rotation: Rotation3::from_euler_angles(0.3, -0.2, 1.1),
            fingertips: [0.0, 1.0, 2.0, 3.0, 4.0]
                .map(|i| Point3::new(0.01 * i, 0.02, 0.45 + i * 0.01)),
        };
        let mut unified = [0.0; UNIFIED_DIM];
        pose.write(Hand::Right, &mut unified);
        assert!(unified[..24].iter().all(|&v| v == 0.0));
        let back = HandPose::read(Hand::Right, &unified).unwrap();
        assert!((back.wrist_position - pose.wrist_position).norm() < 1e-6);
        assert!(geodesic_angle_deg(&back.wrist_rotation, &pose.wrist_rotation) < 1e-3);
        assert!((back.fingertips[4] - pose.fingertips[4]).norm() < 1e-6);
        // The left hand was never written: its zero rotation is degenerate.
        assert!(HandPose::read(Hand::Left, &unified).is_err());
    }
}
