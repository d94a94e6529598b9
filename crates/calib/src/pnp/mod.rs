//! Extrinsics from 2D-3D matches: P3P in a seeded RANSAC loop, then Levenberg-Marquardt on
//! the inliers (f64 throughout). Degenerate input is a typed error, never a panic.
pub mod p3p;
pub mod ransac;
pub mod refine;

use glam::{DVec2, DVec3};
use ransac::{msac_score, ransac, Consensus, Estimator, RansacParams, UniformSampler};
use refine::{refine_pose, RefineParams};
use serde::{Deserialize, Serialize};
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

/// A 3D point (in the frame whose pose is sought) and the pixel it should project to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    pub point: DVec3,
    pub pixel: DVec2,
    /// Weight in the refinement (1 by default; e.g. from a predicted variance).
    pub weight: f64,
}

#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum PnpError {
    #[error("PnP needs at least {required} correspondences, got {actual}")]
    InsufficientCorrespondences { required: usize, actual: usize },
    #[error("correspondence {index} is not finite")]
    NonFinite { index: usize },
    #[error("degenerate configuration: {0}")]
    Degenerate(String),
    #[error("invalid PnP parameters: {0}")]
    InvalidParams(String),
    #[error("no consensus: the best model had {best_inliers} inliers, {required} required")]
    NoConsensus {
        best_inliers: usize,
        required: usize,
    },
}

/// PnP + RANSAC parameters (OpenCV's solvePnPRansac defaults where they apply).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PnpParams {
    /// Inlier threshold on reprojection error, pixels.
    pub threshold_px: f64,
    pub confidence: f64,
    pub max_iterations: usize,
    /// Minimum inlier fraction for a result.
    pub min_inlier_ratio: f64,
    pub seed: u64,
    /// LM refinement rounds on the inliers (each recomputes the inlier set).
    pub refine_rounds: usize,
}

impl PnpParams {
    /// A threshold, confidence or ratio outside its range would make RANSAC report "no
    /// consensus" (or never stop), which reads as a property of the data.
    pub fn validate(&self) -> Result<(), PnpError> {
        let bad = |s: String| Err(PnpError::InvalidParams(s));
        if !(self.threshold_px > 0.0 && self.threshold_px.is_finite()) {
            return bad(format!(
                "threshold {} px must be positive",
                self.threshold_px
            ));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return bad(format!("confidence {} must be in (0, 1)", self.confidence));
        }
        if !(0.0..=1.0).contains(&self.min_inlier_ratio) {
            return bad(format!(
                "min_inlier_ratio {} must be in [0, 1]",
                self.min_inlier_ratio
            ));
        }
        if self.max_iterations == 0 {
            return bad("max_iterations must be at least 1".into());
        }
        Ok(())
    }
}

impl Default for PnpParams {
    fn default() -> Self {
        PnpParams {
            threshold_px: 3.0,
            confidence: 0.999,
            max_iterations: 200,
            min_inlier_ratio: 0.1,
            seed: 0,
            refine_rounds: 2,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct PnpResult {
    /// cam_from_points.
    pub pose: Se3,
    pub inliers: Vec<usize>,
    pub ransac_iterations: usize,
    /// Covariance of the pose's left twist (rho, phi) on the inliers, as if the matches'
    /// errors were independent ([`refine::pose_covariance`]).
    pub covariance: Option<[[f64; 6]; 6]>,
}

struct P3pEstimator<'a> {
    bearings: &'a [DVec3],
}

impl Estimator<Correspondence> for P3pEstimator<'_> {
    type Model = Se3;
    fn min_samples(&self) -> usize {
        3
    }
    fn fit(&self, data: &[Correspondence], s: &[usize]) -> Vec<Se3> {
        p3p::p3p(
            &[
                self.bearings[s[0]],
                self.bearings[s[1]],
                self.bearings[s[2]],
            ],
            &[data[s[0]].point, data[s[1]].point, data[s[2]].point],
        )
    }
}

/// MSAC: inliers cost their squared error, outliers the squared threshold.
struct ReprojectionConsensus<'a> {
    camera: &'a PinholeCamera,
    threshold_px: f64,
}

impl ReprojectionConsensus<'_> {
    fn error2(&self, pose: &Se3, c: &Correspondence) -> f64 {
        let p = pose.transform_point(c.point);
        if p.z <= 1e-6 {
            return f64::INFINITY;
        }
        let u = self.camera.fx * p.x / p.z + self.camera.cx - c.pixel.x;
        let v = self.camera.fy * p.y / p.z + self.camera.cy - c.pixel.y;
        u * u + v * v
    }
}

impl Consensus<Correspondence, Se3> for ReprojectionConsensus<'_> {
    fn score(
        &self,
        pose: &Se3,
        data: &[Correspondence],
        inliers: &mut Vec<usize>,
        bound: f64,
    ) -> f64 {
        msac_score(data, self.threshold_px, inliers, bound, |c| {
            self.error2(pose, c)
        })
    }
}

/// Solves for `cam_from_points` given pixel matches of 3D points.
pub fn solve_pnp_ransac(
    corr: &[Correspondence],
    camera: &PinholeCamera,
    p: &PnpParams,
) -> Result<PnpResult, PnpError> {
    const REQUIRED: usize = 4;
    p.validate()?;
    if corr.len() < REQUIRED {
        return Err(PnpError::InsufficientCorrespondences {
            required: REQUIRED,
            actual: corr.len(),
        });
    }
    if let Some(index) = corr
        .iter()
        .position(|c| !c.point.is_finite() || !c.pixel.is_finite() || !c.weight.is_finite())
    {
        return Err(PnpError::NonFinite { index });
    }
    check_spread(corr)?;
    let bearings: Vec<DVec3> = corr
        .iter()
        .map(|c| {
            DVec3::new(
                (c.pixel.x - camera.cx) / camera.fx,
                (c.pixel.y - camera.cy) / camera.fy,
                1.0,
            )
            .normalize()
        })
        .collect();
    let est = P3pEstimator {
        bearings: &bearings,
    };
    let cons = ReprojectionConsensus {
        camera,
        threshold_px: p.threshold_px,
    };
    let mut sampler = UniformSampler::new(p.seed);
    let rp = RansacParams {
        max_iterations: p.max_iterations,
        confidence: p.confidence,
    };
    let required = ((p.min_inlier_ratio * corr.len() as f64).ceil() as usize).max(REQUIRED);
    let Some(best) = ransac(corr, &est, &cons, &mut sampler, &rp) else {
        return Err(PnpError::NoConsensus {
            best_inliers: 0,
            required,
        });
    };
    if best.inliers.len() < required {
        return Err(PnpError::NoConsensus {
            best_inliers: best.inliers.len(),
            required,
        });
    }
    let mut pose = best.model;
    let mut inliers = best.inliers;
    let rparams = RefineParams {
        huber_px: p.threshold_px,
        ..RefineParams::default()
    };
    for _ in 0..p.refine_rounds {
        pose = refine_pose(&pose, corr, &inliers, camera, &rparams);
        let before = inliers.len();
        cons.score(&pose, corr, &mut inliers, f64::INFINITY);
        if inliers.len() < REQUIRED {
            return Err(PnpError::NoConsensus {
                best_inliers: inliers.len(),
                required,
            });
        }
        if inliers.len() == before {
            break; // the inlier set is settled: another round would refit the same data
        }
    }
    let covariance = refine::pose_covariance(&pose, corr, &inliers, camera, rparams.huber_px)
        .map(|c| std::array::from_fn(|i| std::array::from_fn(|j| c[(i, j)])));
    Ok(PnpResult {
        pose,
        inliers,
        ransac_iterations: best.iterations,
        covariance,
    })
}

/// Rejects point sets that are (nearly) collinear or coincident: no pose is determined.
fn check_spread(corr: &[Correspondence]) -> Result<(), PnpError> {
    let n = corr.len() as f64;
    let c = corr.iter().map(|c| c.point).sum::<DVec3>() / n;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for k in corr {
        let d = k.point - c;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        m += v * v.transpose();
    }
    let mut ev: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    if ev[0] <= 1e-18 {
        return Err(PnpError::Degenerate("all points coincide".into()));
    }
    if ev[1] / ev[0] < 1e-10 {
        return Err(PnpError::Degenerate("points are collinear".into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use unicalib_core::hash::Rng;

    fn scene(
        rng: &mut Rng,
        n: usize,
        pose: &Se3,
        cam: &PinholeCamera,
        noise: f64,
        outliers: f64,
    ) -> Vec<Correspondence> {
        (0..n)
            .map(|_| {
                let pc = DVec3::new(
                    rng.range(-15.0, 15.0),
                    rng.range(-3.0, 2.0),
                    rng.range(5.0, 60.0),
                );
                let uv = cam.project(pc, 0.1).unwrap();
                let mut px = uv + DVec2::new(rng.normal(), rng.normal()) * noise;
                if rng.uniform() < outliers {
                    px += DVec2::new(rng.range(-40.0, 40.0), rng.range(-40.0, 40.0));
                }
                Correspondence {
                    point: pose.inverse().transform_point(pc),
                    pixel: px,
                    weight: 1.0,
                }
            })
            .collect()
    }

    #[test]
    fn exact_on_noise_free_data_with_many_points() {
        let cam = unicalib_core::sensor::kitti_00::kitti_00_camera().0;
        let mut rng = Rng::new(2);
        for _ in 0..10 {
            let pose = Se3::from_euler_xyz(
                rng.range(-0.2, 0.2),
                rng.range(-0.2, 0.2),
                rng.range(-0.2, 0.2),
                DVec3::new(
                    rng.range(-0.3, 0.3),
                    rng.range(-0.3, 0.3),
                    rng.range(-0.3, 0.3),
                ),
            );
            let c = scene(&mut rng, 2000, &pose, &cam, 0.0, 0.0);
            let r = solve_pnp_ransac(&c, &cam, &PnpParams::default()).unwrap();
            assert!((r.pose.inverse() * pose).angle() < 1e-9, "{:?}", r.pose);
            assert!((r.pose.translation - pose.translation).length() < 1e-8);
            assert_eq!(r.inliers.len(), 2000);
        }
    }

    #[test]
    fn robust_to_noise_and_outliers() {
        let cam = unicalib_core::sensor::kitti_00::kitti_00_camera().0;
        let mut rng = Rng::new(5);
        let pose = Se3::from_euler_xyz(0.1, -0.05, 0.08, DVec3::new(0.2, -0.1, 0.15));
        let c = scene(&mut rng, 5000, &pose, &cam, 0.5, 0.3);
        let r = solve_pnp_ransac(&c, &cam, &PnpParams::default()).unwrap();
        let e = crate::metrics::calib_error(&pose, &r.pose);
        assert!(e.rot_mean_deg < 0.01 && e.trans_mean_cm < 0.5, "{e:?}");
    }

    #[test]
    fn degenerate_input_is_a_typed_error() {
        let cam = unicalib_core::sensor::kitti_00::kitti_00_camera().0;
        let c = |x: f64| Correspondence {
            point: DVec3::new(x, 0.0, 10.0),
            pixel: DVec2::new(600.0 + x, 185.0),
            weight: 1.0,
        };
        assert_eq!(
            solve_pnp_ransac(&[c(0.0), c(1.0)], &cam, &PnpParams::default()),
            Err(PnpError::InsufficientCorrespondences {
                required: 4,
                actual: 2
            })
        );
        let line: Vec<_> = (0..10).map(|i| c(i as f64)).collect();
        assert!(matches!(
            solve_pnp_ransac(&line, &cam, &PnpParams::default()),
            Err(PnpError::Degenerate(_))
        ));
        for threshold_px in [0.0, -3.0, f64::NAN, f64::INFINITY] {
            let p = PnpParams {
                threshold_px,
                ..Default::default()
            };
            assert!(matches!(
                solve_pnp_ransac(&line, &cam, &p),
                Err(PnpError::InvalidParams(m)) if m.contains("threshold")
            ));
        }
        let mut nan = line.clone();
        nan[3].pixel.x = f64::NAN;
        assert_eq!(
            solve_pnp_ransac(&nan, &cam, &PnpParams::default()),
            Err(PnpError::NonFinite { index: 3 })
        );
        // All outliers: random pixels for random points.
        let mut rng = Rng::new(1);
        let junk: Vec<_> = (0..200)
            .map(|_| Correspondence {
                point: DVec3::new(
                    rng.range(-10.0, 10.0),
                    rng.range(-2.0, 2.0),
                    rng.range(5.0, 50.0),
                ),
                pixel: DVec2::new(rng.range(0.0, 1241.0), rng.range(0.0, 376.0)),
                weight: 1.0,
            })
            .collect();
        let p = PnpParams {
            min_inlier_ratio: 0.5,
            ..PnpParams::default()
        };
        assert!(matches!(
            solve_pnp_ransac(&junk, &cam, &p),
            Err(PnpError::NoConsensus { .. })
        ));
    }
}
