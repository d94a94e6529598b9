//! Levenberg-Marquardt refinement of a pose on SE(3), minimising weighted (optionally Huber)
//! reprojection error in pixels. Updates are left-multiplied twists: T <- exp(delta) T.
use super::Correspondence;
use nalgebra::{Matrix6, Vector6};
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineParams {
    pub max_iterations: usize,
    /// Huber threshold in pixels (`f64::INFINITY` for plain least squares).
    pub huber_px: f64,
    /// Stop when the update's norm falls below this.
    pub tolerance: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams {
            max_iterations: 30,
            huber_px: 2.0,
            tolerance: 1e-8,
        }
    }
}

/// d(u, v) / d(rho, phi) of the pixel of camera-frame point `p` under a left-multiplied twist
/// (T <- exp(delta) T): d(u,v)/dp, then dp/d(rho, phi) = [I | -[p]x].
pub(crate) fn projection_jacobian(cam: &PinholeCamera, p: glam::DVec3) -> ([f64; 6], [f64; 6]) {
    let iz = 1.0 / p.z;
    let (a, b) = (cam.fx * iz, cam.fy * iz);
    let ju = [
        a,
        0.0,
        -a * p.x * iz,
        -a * p.x * p.y * iz,
        a * (p.z + p.x * p.x * iz),
        -a * p.y,
    ];
    let jv = [
        0.0,
        b,
        -b * p.y * iz,
        -b * (p.z + p.y * p.y * iz),
        b * p.x * p.y * iz,
        b * p.x,
    ];
    (ju, jv)
}

/// Weighted robust cost and the 6x6 normal equations at a pose.
fn linearize(
    pose: &Se3,
    corr: &[Correspondence],
    idx: &[usize],
    cam: &PinholeCamera,
    huber: f64,
) -> (f64, Matrix6<f64>, Vector6<f64>) {
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    let mut cost = 0.0;
    for &i in idx {
        let c = &corr[i];
        let p = pose.transform_point(c.point);
        if p.z <= 1e-6 {
            continue;
        }
        let iz = 1.0 / p.z;
        let u = cam.fx * p.x * iz + cam.cx;
        let v = cam.fy * p.y * iz + cam.cy;
        let (ru, rv) = (u - c.pixel.x, v - c.pixel.y);
        let r = (ru * ru + rv * rv).sqrt();
        // Huber as iteratively reweighted least squares.
        let hw = if r <= huber { 1.0 } else { huber / r };
        let w = c.weight * hw;
        cost += c.weight
            * if r <= huber {
                0.5 * r * r
            } else {
                huber * (r - 0.5 * huber)
            };
        let (ju, jv) = projection_jacobian(cam, p);
        let ju = Vector6::from_row_slice(&ju);
        let jv = Vector6::from_row_slice(&jv);
        h += w * (ju * ju.transpose() + jv * jv.transpose());
        g += w * (ju * ru + jv * rv);
    }
    (cost, h, g)
}

/// Refines `pose` (cam_from_points) on the correspondences `idx`.
pub fn refine_pose(
    pose: &Se3,
    corr: &[Correspondence],
    idx: &[usize],
    cam: &PinholeCamera,
    p: &RefineParams,
) -> Se3 {
    let mut pose = *pose;
    let mut lambda = 1e-4;
    let (mut cost, mut h, mut g) = linearize(&pose, corr, idx, cam, p.huber_px);
    for _ in 0..p.max_iterations {
        let mut damped = h;
        for k in 0..6 {
            damped[(k, k)] += lambda * h[(k, k)].max(1e-9);
        }
        let Some(chol) = damped.cholesky() else { break };
        let delta = -chol.solve(&g);
        let step = Se3::exp([delta[0], delta[1], delta[2], delta[3], delta[4], delta[5]]);
        let candidate = step * pose;
        let (c2, h2, g2) = linearize(&candidate, corr, idx, cam, p.huber_px);
        // Converged when the step is tiny or no longer lowers the cost measurably (at the
        // minimum, rounding makes the cost flicker and only raises lambda).
        let tiny = delta.norm() < p.tolerance;
        if c2 <= cost {
            let gain = cost - c2;
            pose = candidate;
            (cost, h, g) = (c2, h2, g2);
            lambda = (lambda * 0.3).max(1e-10);
            if tiny || gain <= 1e-12 * cost {
                break;
            }
        } else {
            lambda *= 10.0;
            if tiny || lambda > 1e8 {
                break;
            }
        }
    }
    pose
}

/// The covariance of a refined pose's left twist (rho, phi: metres, radians) from the
/// Gauss-Newton normal equations on `idx`: `s2 * H^-1` with `s2` the residuals' variance per
/// coordinate (2 per match, 6 unknowns). It treats the matches' errors as independent, which
/// flow errors are not: callers scale it (see `crate::confidence`). None with fewer than 4
/// matches or a singular system.
pub fn pose_covariance(
    pose: &Se3,
    corr: &[Correspondence],
    idx: &[usize],
    cam: &PinholeCamera,
    huber_px: f64,
) -> Option<Matrix6<f64>> {
    if idx.len() < 4 {
        return None;
    }
    let (cost, h, _) = linearize(pose, corr, idx, cam, huber_px);
    // Weighted least squares: the unit-weight variance sum(w r^2) / dof, cost = sum(w r^2) / 2
    // inside the Huber threshold.
    let dof = (2 * idx.len()).saturating_sub(6).max(1) as f64;
    let cov = h.try_inverse()? * (2.0 * cost / dof);
    cov.iter().all(|v| v.is_finite()).then_some(cov)
}
