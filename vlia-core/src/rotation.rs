//! Rotations in the 6-D representation of Zhou et al. (CVPR 2019) and the geodesic angle
//! between rotations (the paper's wrist-rotation error).
//!
//! Convention: the 6-D vector is the first two **columns** of the rotation matrix,
//! `[r00, r10, r20, r01, r11, r21]`. The GazeVLA authors' code takes the first two *rows*
//! instead; [`Rot6d::from_row_convention`] and [`Rot6d::to_row_convention`] convert at
//! dataset boundaries so that everything inside VLIA uses one convention.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::error::{CoreError, Result};

/// Norms below this are treated as degenerate when orthonormalising.
const DEGENERATE_NORM: f64 = 1e-9;

/// A rotation as the first two columns of its matrix. Any 6 values with two linearly
/// independent 3-vectors describe a rotation (through Gram-Schmidt), which is why networks
/// regress this form rather than quaternions or Euler angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rot6d(pub [f64; 6]);

impl Rot6d {
    /// The first two columns of `rotation`.
    pub fn from_matrix(rotation: &Rotation3<f64>) -> Self {
        let m = rotation.matrix();
        Rot6d([
            m[(0, 0)],
            m[(1, 0)],
            m[(2, 0)],
            m[(0, 1)],
            m[(1, 1)],
            m[(2, 1)],
        ])
    }

    /// From a unit quaternion.
    pub fn from_quaternion(q: &UnitQuaternion<f64>) -> Self {
        Self::from_matrix(&q.to_rotation_matrix())
    }

    /// From 6 single-precision values (as stored in the unified layout).
    pub fn from_f32(values: &[f32]) -> Result<Self> {
        crate::error::check_finite_len("6-D rotation", values, 6)?;
        let mut out = [0.0; 6];
        for (o, v) in out.iter_mut().zip(values) {
            *o = f64::from(*v);
        }
        Ok(Rot6d(out))
    }

    /// The 6 values in single precision.
    pub fn to_f32(&self) -> [f32; 6] {
        self.0.map(|v| v as f32)
    }

    /// The nearest rotation, by Gram-Schmidt on the two columns: the first column is
    /// normalised, the second made orthogonal to it and normalised, the third is their
    /// cross product. Errors when a column is (near) zero, the columns are parallel, or a
    /// value is not finite.
    pub fn to_matrix(&self) -> Result<Rotation3<f64>> {
        let [a0, a1, a2, b0, b1, b2] = self.0;
        if self.0.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::invalid(format!(
                "6-D rotation {:?} holds a non-finite value",
                self.0
            )));
        }
        let a = Vector3::new(a0, a1, a2);
        let b = Vector3::new(b0, b1, b2);
        let a_norm = a.norm();
        if a_norm < DEGENERATE_NORM {
            return Err(CoreError::invalid(format!(
                "6-D rotation {:?}: first column is zero",
                self.0
            )));
        }
        let c0 = a / a_norm;
        let b_perp = b - c0 * c0.dot(&b);
        let b_norm = b_perp.norm();
        if b_norm < DEGENERATE_NORM * b.norm().max(1.0) {
            return Err(CoreError::invalid(format!(
                "6-D rotation {:?}: columns are parallel or the second is zero",
                self.0
            )));
        }
        let c1 = b_perp / b_norm;
        let c2 = c0.cross(&c1);
        Ok(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
            c0, c1, c2,
        ])))
    }

    /// The nearest rotation as a unit quaternion.
    pub fn to_quaternion(&self) -> Result<UnitQuaternion<f64>> {
        Ok(UnitQuaternion::from_rotation_matrix(&self.to_matrix()?))
    }

    /// Converts from the authors' convention (first two *rows* of R,
    /// `[r00, r01, r02, r10, r11, r12]`).
    pub fn from_row_convention(rows: [f64; 6]) -> Result<Self> {
        // The rows of R are the columns of R^T: orthonormalise those, transpose back.
        let transposed = Rot6d(rows).to_matrix()?;
        Ok(Self::from_matrix(&transposed.inverse()))
    }

    /// Converts to the authors' convention (first two rows of R).
    pub fn to_row_convention(&self) -> Result<[f64; 6]> {
        let r = self.to_matrix()?;
        Ok(Rot6d::from_matrix(&r.inverse()).0)
    }
}

/// The geodesic angle between two rotations, in degrees:
/// `acos((tr(R_a^T R_b) - 1) / 2)`, with the cosine clamped to [-1, 1] so that rounding
/// never produces NaN.
pub fn geodesic_angle_deg(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let relative = a.matrix().transpose() * b.matrix();
    let cos = ((relative.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    cos.acos().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn random_rotation(rng: &mut StdRng) -> Rotation3<f64> {
        // A normalised random 4-vector: not exactly uniform on SO(3), but it reaches every
        // rotation, which is what a round-trip test needs.
        let q = nalgebra::Quaternion::new(
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
        );
        UnitQuaternion::from_quaternion(q).to_rotation_matrix()
    }

    #[test]
    fn six_d_round_trip_on_random_rotations() {
        let mut rng = StdRng::seed_from_u64(7);
        for _ in 0..1000 {
            let r = random_rotation(&mut rng);
            let back = Rot6d::from_matrix(&r).to_matrix().unwrap();
            let err = (back.matrix() - r.matrix()).abs().max();
            assert!(err < 1e-5, "round-trip error {err}");
            // Through single precision, as stored in the unified layout.
            let f = Rot6d::from_f32(&Rot6d::from_matrix(&r).to_f32()).unwrap();
            assert!(geodesic_angle_deg(&r, &f.to_matrix().unwrap()) < 1e-3);
            let q = Rot6d::from_matrix(&r).to_quaternion().unwrap();
            assert!(q.angle_to(&UnitQuaternion::from_rotation_matrix(&r)) < 1e-9);
        }
    }

    #[test]
    fn gram_schmidt_repairs_non_orthogonal_input() {
        // Scaled and sheared columns still give the rotation whose first column is `a`.
        let r = Rot6d([2.0, 0.0, 0.0, 0.3, 5.0, 0.0]).to_matrix().unwrap();
        assert!((r.matrix() - Matrix3::identity()).abs().max() < 1e-12);
    }

    #[test]
    fn degenerate_six_d_is_an_error() {
        assert!(Rot6d([0.0; 6]).to_matrix().is_err());
        assert!(Rot6d([1.0, 0.0, 0.0, 2.0, 0.0, 0.0]).to_matrix().is_err());
        assert!(
            Rot6d([f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0])
                .to_matrix()
                .is_err()
        );
    }

    #[test]
    fn row_convention_converts_to_the_same_rotation() {
        let mut rng = StdRng::seed_from_u64(3);
        let r = random_rotation(&mut rng);
        let m = r.matrix();
        let rows = [
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 0)],
            m[(1, 1)],
            m[(1, 2)],
        ];
        let ours = Rot6d::from_row_convention(rows).unwrap();
        assert!(geodesic_angle_deg(&r, &ours.to_matrix().unwrap()) < 1e-6);
        let back = ours.to_row_convention().unwrap();
        for (x, y) in back.iter().zip(rows) {
            assert!((x - y).abs() < 1e-9);
        }
    }

    #[test]
    fn geodesic_angle_matches_known_rotations() {
        let id = Rotation3::identity();
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians());
        assert!((geodesic_angle_deg(&id, &rz) - 30.0).abs() < 1e-9);
        let flip = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        assert!((geodesic_angle_deg(&id, &flip) - 180.0).abs() < 1e-6);
        assert_eq!(geodesic_angle_deg(&rz, &rz), 0.0);
    }
}
