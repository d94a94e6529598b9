//! Rigid transforms (SE(3)) in f64, named target-from-source: `cam_from_lidar * p_lidar = p_cam`.
use glam::{Affine3A, DMat3, DMat4, DQuat, DVec3, EulerRot};
use serde::{Deserialize, Serialize};

/// A rigid transform `p_b = R p_a + t`, stored as a unit quaternion and a translation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Se3 {
    pub rotation: DQuat,
    pub translation: DVec3,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Se3 {
    pub const IDENTITY: Se3 = Se3 {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    pub fn new(rotation: DQuat, translation: DVec3) -> Self {
        Se3 {
            rotation: rotation.normalize(),
            translation,
        }
    }

    /// How far from orthonormal (largest entry of `R^T R - I`) a rotation block read from a
    /// file may be: 1e-3, a thousand times what 7 significant digits leave, and 0.06 degrees of
    /// shear at most.
    pub const ORTHONORMAL_TOLERANCE: f64 = 1e-3;

    pub fn from_translation(t: DVec3) -> Self {
        Se3::new(DQuat::IDENTITY, t)
    }

    /// From a 3x4 row-major matrix `[R | t]` (KITTI's layout). The rotation block is projected
    /// onto the nearest rotation (KITTI's published matrices are orthonormal to ~1e-6 only).
    /// Returns `None` for non-finite input, a mirror, or a block further from a rotation than
    /// rounding explains (an entry of `R^T R - I` over [`Se3::ORTHONORMAL_TOLERANCE`]): a
    /// scaled or sheared matrix is an error, not a rotation found for it.
    pub fn from_row_major_3x4(m: &[f64; 12]) -> Option<Se3> {
        if m.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let r = nalgebra::Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
        let off = (r.transpose() * r - nalgebra::Matrix3::identity()).amax();
        if r.determinant() <= 0.0 || off > Self::ORTHONORMAL_TOLERANCE {
            return None;
        }
        let svd = r.svd(true, true);
        let (u, vt) = (svd.u?, svd.v_t?);
        let mut rot = u * vt;
        if rot.determinant() < 0.0 {
            let mut u2 = u;
            u2.column_mut(2).neg_mut();
            rot = u2 * vt;
        }
        let cols = DMat3::from_cols(
            DVec3::new(rot[(0, 0)], rot[(1, 0)], rot[(2, 0)]),
            DVec3::new(rot[(0, 1)], rot[(1, 1)], rot[(2, 1)]),
            DVec3::new(rot[(0, 2)], rot[(1, 2)], rot[(2, 2)]),
        );
        Some(Se3::new(
            DQuat::from_mat3(&cols),
            DVec3::new(m[3], m[7], m[11]),
        ))
    }

    pub fn to_row_major_3x4(&self) -> [f64; 12] {
        let r = DMat3::from_quat(self.rotation);
        let t = self.translation;
        [
            r.x_axis.x, r.y_axis.x, r.z_axis.x, t.x, //
            r.x_axis.y, r.y_axis.y, r.z_axis.y, t.y, //
            r.x_axis.z, r.y_axis.z, r.z_axis.z, t.z,
        ]
    }

    pub fn to_mat4(&self) -> DMat4 {
        DMat4::from_rotation_translation(self.rotation, self.translation)
    }

    pub fn to_affine_f32(&self) -> Affine3A {
        let r = DMat3::from_quat(self.rotation).as_mat3();
        Affine3A::from_mat3_translation(r, self.translation.as_vec3())
    }

    /// From an f32 affine transform whose linear part is a rotation (scale is dropped).
    pub fn from_affine_f32(a: &Affine3A) -> Se3 {
        let m = a.matrix3.as_dmat3();
        let (_, rot, _) = glam::DMat4::from_mat3(m).to_scale_rotation_translation();
        Se3::new(rot, a.translation.as_dvec3())
    }

    pub fn inverse(&self) -> Se3 {
        let inv = self.rotation.conjugate();
        Se3 {
            rotation: inv,
            translation: -(inv * self.translation),
        }
    }

    #[inline]
    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    #[inline]
    pub fn transform_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    /// Rotation from roll (about x), pitch (about y), yaw (about z), in radians, applied in
    /// that order about fixed axes: R = Rz(yaw) Ry(pitch) Rx(roll).
    pub fn from_euler_xyz(roll: f64, pitch: f64, yaw: f64, t: DVec3) -> Se3 {
        Se3::new(DQuat::from_euler(EulerRot::ZYX, yaw, pitch, roll), t)
    }

    /// Inverse of [`Se3::from_euler_xyz`]: (roll, pitch, yaw) in radians.
    pub fn euler_xyz(&self) -> (f64, f64, f64) {
        let (yaw, pitch, roll) = self.rotation.to_euler(EulerRot::ZYX);
        (roll, pitch, yaw)
    }

    /// Rotation angle in radians (geodesic distance to the identity).
    pub fn angle(&self) -> f64 {
        let w = self.rotation.w.abs().min(1.0);
        2.0 * w.acos()
    }

    /// Exponential map of a twist `(rho, phi)`: translation part first, then rotation vector.
    pub fn exp(xi: [f64; 6]) -> Se3 {
        let rho = DVec3::new(xi[0], xi[1], xi[2]);
        let phi = DVec3::new(xi[3], xi[4], xi[5]);
        let theta = phi.length();
        let rot = if theta < 1e-12 {
            DQuat::from_xyzw(phi.x * 0.5, phi.y * 0.5, phi.z * 0.5, 1.0).normalize()
        } else {
            DQuat::from_axis_angle(phi / theta, theta)
        };
        let v = left_jacobian(phi);
        Se3::new(rot, v * rho)
    }

    /// Logarithm: the twist `(rho, phi)` with `Se3::exp(log) == self`.
    pub fn log(&self) -> [f64; 6] {
        let (axis, angle) = self.rotation.to_axis_angle();
        let phi = if angle.abs() < 1e-12 {
            let q = self.rotation;
            let s = if q.w < 0.0 { -2.0 } else { 2.0 };
            DVec3::new(q.x, q.y, q.z) * s
        } else {
            // to_axis_angle returns angle in [0, 2pi): wrap to (-pi, pi].
            let a = if angle > std::f64::consts::PI {
                angle - std::f64::consts::TAU
            } else {
                angle
            };
            axis * a
        };
        let rho = left_jacobian(phi).inverse() * self.translation;
        [rho.x, rho.y, rho.z, phi.x, phi.y, phi.z]
    }
}

impl std::ops::Mul for Se3 {
    type Output = Se3;
    /// `c_from_b * b_from_a = c_from_a`.
    fn mul(self, rhs: Se3) -> Se3 {
        Se3::new(
            self.rotation * rhs.rotation,
            self.rotation * rhs.translation + self.translation,
        )
    }
}

fn skew(v: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, v.z, -v.y),
        DVec3::new(-v.z, 0.0, v.x),
        DVec3::new(v.y, -v.x, 0.0),
    )
}

/// Left Jacobian of SO(3), the V matrix of the SE(3) exponential.
fn left_jacobian(phi: DVec3) -> DMat3 {
    let theta = phi.length();
    let k = skew(phi);
    let (a, b) = if theta < 1e-6 {
        (
            0.5 - theta * theta / 24.0,
            1.0 / 6.0 - theta * theta / 120.0,
        )
    } else {
        (
            (1.0 - theta.cos()) / (theta * theta),
            (theta - theta.sin()) / (theta * theta * theta),
        )
    };
    DMat3::IDENTITY + k * a + k * k * b
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: &Se3, b: &Se3, tol: f64) -> bool {
        (a.translation - b.translation).length() < tol && (a.inverse() * *b).angle() < tol
    }

    proptest! {
        #[test]
        fn exp_log_round_trip(x in -2.0..2.0f64, y in -2.0..2.0f64, z in -2.0..2.0f64,
                              a in -1.5..1.5f64, b in -1.5..1.5f64, c in -1.5..1.5f64) {
            let xi = [x, y, z, a, b, c];
            let t = Se3::exp(xi);
            let back = t.log();
            for i in 0..6 { prop_assert!((back[i] - xi[i]).abs() < 1e-9, "{:?} vs {:?}", back, xi); }
        }

        #[test]
        fn euler_round_trip(r in -3.0..3.0f64, p in -1.5..1.5f64, yw in -3.0..3.0f64) {
            let t = Se3::from_euler_xyz(r, p, yw, DVec3::ZERO);
            let (r2, p2, y2) = t.euler_xyz();
            prop_assert!((r - r2).abs() < 1e-9 && (p - p2).abs() < 1e-9 && (yw - y2).abs() < 1e-9);
        }

        #[test]
        fn inverse_composes_to_identity(x in -5.0..5.0f64, a in -3.0..3.0f64, b in -1.0..1.0f64) {
            let t = Se3::from_euler_xyz(a, b, a * 0.3, DVec3::new(x, -x, 2.0 * x));
            prop_assert!(close(&(t * t.inverse()), &Se3::IDENTITY, 1e-12));
            let p = DVec3::new(1.0, 2.0, 3.0);
            prop_assert!((t.inverse().transform_point(t.transform_point(p)) - p).length() < 1e-12);
        }

        #[test]
        fn matrix_round_trip(x in -5.0..5.0f64, a in -3.0..3.0f64, b in -1.0..1.0f64) {
            let t = Se3::from_euler_xyz(a, b, -a, DVec3::new(x, 1.0, -2.0));
            let back = Se3::from_row_major_3x4(&t.to_row_major_3x4()).unwrap();
            prop_assert!(close(&t, &back, 1e-12));
        }
    }

    #[test]
    fn euler_convention_is_fixed_axes_xyz() {
        // Pure yaw of 90 deg turns x into y.
        let t = Se3::from_euler_xyz(0.0, 0.0, std::f64::consts::FRAC_PI_2, DVec3::ZERO);
        assert!((t.transform_vector(DVec3::X) - DVec3::Y).length() < 1e-12);
        // Roll of 90 deg turns y into z.
        let t = Se3::from_euler_xyz(std::f64::consts::FRAC_PI_2, 0.0, 0.0, DVec3::ZERO);
        assert!((t.transform_vector(DVec3::Y) - DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn rejects_bad_matrices() {
        assert!(Se3::from_row_major_3x4(&[f64::NAN; 12]).is_none());
        assert!(Se3::from_row_major_3x4(&[0.0; 12]).is_none());
        let mirror = [-1.0, 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0.];
        assert!(Se3::from_row_major_3x4(&mirror).is_none());
        // Scaled by 2 or by 1%, or sheared: not a rotation that rounding explains.
        let scaled = |k: f64| [k, 0., 0., 0., 0., k, 0., 0., 0., 0., k, 0.];
        assert!(Se3::from_row_major_3x4(&scaled(2.0)).is_none());
        assert!(Se3::from_row_major_3x4(&scaled(1.01)).is_none());
        let shear = [1., 0.01, 0., 0., 0., 1., 0., 0., 0., 0., 1., 0.];
        assert!(Se3::from_row_major_3x4(&shear).is_none());
        // A rotation printed to 6 significant digits (KITTI raw's calib_velo_to_cam) is one.
        let t = Se3::from_euler_xyz(0.3, -1.2, 2.0, DVec3::new(0.1, -0.2, 0.3));
        let m = t
            .to_row_major_3x4()
            .map(|v| format!("{v:.5e}").parse::<f64>().unwrap());
        let back = Se3::from_row_major_3x4(&m).unwrap();
        assert!((t.inverse() * back).angle() < 1e-5);
    }
}
