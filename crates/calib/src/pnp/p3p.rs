//! Grunert's P3P (as reviewed by Haralick et al., 1994): the minimal solver. Three bearing
//! vectors and their 3D points give a quartic in the depth ratio; each real root gives the
//! three depths by the law of cosines, and the pose follows by absolute orientation.
use glam::{DMat3, DQuat, DVec3};
use unicalib_core::geometry::Se3;

/// Poses `cam_from_world` consistent with three unit bearings (camera frame) and their world
/// points. Up to four solutions; none for degenerate input.
pub fn p3p(bearings: &[DVec3; 3], points: &[DVec3; 3]) -> Vec<Se3> {
    let [j1, j2, j3] = *bearings;
    let [p1, p2, p3] = *points;
    let a2 = (p2 - p3).length_squared();
    let b2 = (p1 - p3).length_squared();
    let c2 = (p1 - p2).length_squared();
    if a2 < 1e-12 || b2 < 1e-12 || c2 < 1e-12 {
        return vec![];
    }
    let (ca, cb, cg) = (j2.dot(j3), j1.dot(j3), j1.dot(j2));
    let amc = (a2 - c2) / b2;
    let apc = (a2 + c2) / b2;
    let a4 = (amc - 1.0).powi(2) - 4.0 * c2 / b2 * ca * ca;
    let a3 = 4.0 * (amc * (1.0 - amc) * cb - (1.0 - apc) * ca * cg + 2.0 * c2 / b2 * ca * ca * cb);
    let a2c = 2.0
        * (amc * amc - 1.0 + 2.0 * amc * amc * cb * cb + 2.0 * (b2 - c2) / b2 * ca * ca
            - 4.0 * apc * ca * cb * cg
            + 2.0 * (b2 - a2) / b2 * cg * cg);
    let a1 = 4.0 * (-amc * (1.0 + amc) * cb + 2.0 * a2 / b2 * cg * cg * cb - (1.0 - apc) * ca * cg);
    let a0 = (1.0 + amc).powi(2) - 4.0 * a2 / b2 * cg * cg;
    let mut out = vec![];
    for v in real_quartic_roots([a4, a3, a2c, a1, a0]) {
        let den = 2.0 * (cg - v * ca);
        if den.abs() < 1e-12 {
            continue;
        }
        let u = ((-1.0 + amc) * v * v - 2.0 * amc * cb * v + 1.0 + amc) / den;
        let s1sq = b2 / (1.0 + v * v - 2.0 * v * cb);
        if s1sq.is_nan() || s1sq <= 0.0 {
            continue;
        }
        let s1 = s1sq.sqrt();
        let (s2, s3) = (u * s1, v * s1);
        if s2 <= 0.0 || s3 <= 0.0 {
            continue;
        }
        let q = [j1 * s1, j2 * s2, j3 * s3];
        if let Some(pose) = absolute_orientation(points, &q) {
            out.push(pose);
        }
    }
    out
}

/// Real roots of c0 x^4 + c1 x^3 + c2 x^2 + c3 x + c4 (companion matrix eigenvalues, then two
/// Newton steps each).
fn real_quartic_roots(c: [f64; 5]) -> Vec<f64> {
    if c[0].abs() < 1e-14 || c.iter().any(|v| !v.is_finite()) {
        return vec![];
    }
    let (b, cc, d, e) = (c[1] / c[0], c[2] / c[0], c[3] / c[0], c[4] / c[0]);
    let m = nalgebra::Matrix4::new(
        -b, -cc, -d, -e, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0,
    );
    let f = |x: f64| (((x + b) * x + cc) * x + d) * x + e;
    let df = |x: f64| ((4.0 * x + 3.0 * b) * x + 2.0 * cc) * x + d;
    m.complex_eigenvalues()
        .iter()
        .filter(|z| z.im.abs() < 1e-6 * (1.0 + z.re.abs()))
        .map(|z| {
            let mut x = z.re;
            for _ in 0..2 {
                let g = df(x);
                if g.abs() > 1e-15 {
                    x -= f(x) / g;
                }
            }
            x
        })
        .collect()
}

/// Least-squares rigid transform q = R p + t (Kabsch), for three or more pairs.
pub fn absolute_orientation(p: &[DVec3], q: &[DVec3]) -> Option<Se3> {
    let n = p.len() as f64;
    let pc = p.iter().copied().sum::<DVec3>() / n;
    let qc = q.iter().copied().sum::<DVec3>() / n;
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    for (a, b) in p.iter().zip(q) {
        let (a, b) = (*a - pc, *b - qc);
        h += nalgebra::Vector3::new(a.x, a.y, a.z)
            * nalgebra::Vector3::new(b.x, b.y, b.z).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r =
        v * nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, d)) * u.transpose();
    let m = DMat3::from_cols(
        DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    let rot = DQuat::from_mat3(&m);
    if !rot.is_finite() {
        return None;
    }
    let rot = rot.normalize();
    Some(Se3::new(rot, qc - rot * pc))
}

#[cfg(test)]
mod tests {
    use super::*;
    use unicalib_core::hash::Rng;

    #[test]
    fn recovers_random_poses_exactly() {
        let mut rng = Rng::new(9);
        let mut found = 0;
        for _ in 0..200 {
            let pose = Se3::from_euler_xyz(
                rng.range(-0.5, 0.5),
                rng.range(-0.5, 0.5),
                rng.range(-3.0, 3.0),
                DVec3::new(
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                ),
            );
            // Points in front of the camera, expressed in the world frame.
            let pc: Vec<DVec3> = (0..3)
                .map(|_| {
                    DVec3::new(
                        rng.range(-5.0, 5.0),
                        rng.range(-3.0, 3.0),
                        rng.range(4.0, 40.0),
                    )
                })
                .collect();
            let pw: Vec<DVec3> = pc
                .iter()
                .map(|p| pose.inverse().transform_point(*p))
                .collect();
            let b = [pc[0].normalize(), pc[1].normalize(), pc[2].normalize()];
            let sols = p3p(&b, &[pw[0], pw[1], pw[2]]);
            let best = sols
                .iter()
                .map(|s| (s.inverse() * pose).angle() + (s.translation - pose.translation).length())
                .fold(f64::INFINITY, f64::min);
            if best < 1e-6 {
                found += 1;
            }
        }
        assert!(found >= 198, "exact solution found in {found} of 200");
    }
}
