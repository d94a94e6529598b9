//! Calibrating a frame from flow: correspondences (X, pi(X) + flow) into PnP + RANSAC. With
//! the oracle (ground-truth flow, optionally with noise and outliers) this exercises the whole
//! pipeline but the network, so any error measured later is the network's.
use super::flow::{ground_truth_flow, FlowSample};
use super::metrics::{calib_error, CalibError};
use super::perturb::Perturbation;
use super::pnp::{solve_pnp_ransac, Correspondence, PnpError, PnpParams};
use glam::DVec2;
use serde::{Deserialize, Serialize};
use unicalib_core::geometry::Se3;
use unicalib_core::hash::Rng;
use unicalib_core::sensor::PinholeCamera;

/// Corruption of the ground-truth flow: Gaussian noise and a fraction of gross outliers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleNoise {
    /// Standard deviation per flow component, pixels.
    pub noise_px: f64,
    /// Fraction of correspondences replaced by outliers.
    pub outlier_fraction: f64,
    /// Outliers are displaced uniformly within +-this many pixels per axis.
    pub outlier_px: f64,
    pub seed: u64,
}

impl Default for OracleNoise {
    fn default() -> Self {
        OracleNoise {
            noise_px: 0.0,
            outlier_fraction: 0.0,
            outlier_px: 30.0,
            seed: 0,
        }
    }
}

/// The result of calibrating one frame.
#[derive(Clone, Debug)]
pub struct FrameCalibration {
    pub t_init: Se3,
    /// The estimated correction (dT): `cam_from_lidar_est = correction * t_init`.
    pub correction: Se3,
    pub cam_from_lidar: Se3,
    pub error: CalibError,
    pub correspondences: usize,
    pub inliers: usize,
}

/// Correspondences from a flow field at the sample's valid LiDAR pixels.
pub fn correspondences(
    sample: &FlowSample,
    flow: &[[f32; 2]],
    weights: Option<&[f32]>,
) -> Vec<Correspondence> {
    let mut out = Vec::with_capacity(sample.valid_count());
    for k in 0..sample.valid.len() {
        if !sample.valid[k] {
            continue;
        }
        let i = sample.sparse.index[k] as usize;
        let f = flow[k];
        out.push(Correspondence {
            point: sample.points_init[i],
            pixel: sample.uv_init[k] + DVec2::new(f[0] as f64, f[1] as f64),
            weight: weights.map_or(1.0, |w| w[k] as f64),
        });
    }
    out
}

/// Ground-truth flow, corrupted as configured.
pub fn oracle_flow(sample: &FlowSample, noise: &OracleNoise, frame: u64) -> Vec<[f32; 2]> {
    sample
        .flow
        .iter()
        .enumerate()
        .map(|(k, f)| {
            if !sample.valid[k] || (noise.noise_px == 0.0 && noise.outlier_fraction == 0.0) {
                return *f;
            }
            let mut r = Rng::for_index(noise.seed ^ 0x0AC1E, frame, k as u64);
            if r.uniform() < noise.outlier_fraction {
                let o = noise.outlier_px;
                [f[0] + r.range(-o, o) as f32, f[1] + r.range(-o, o) as f32]
            } else {
                [
                    f[0] + (noise.noise_px * r.normal()) as f32,
                    f[1] + (noise.noise_px * r.normal()) as f32,
                ]
            }
        })
        .collect()
}

/// Calibrates one frame from oracle flow under a perturbation.
pub fn calibrate_with_oracle(
    points: &[[f32; 4]],
    camera: &PinholeCamera,
    cam_from_lidar_gt: &Se3,
    perturbation: &Perturbation,
    noise: &OracleNoise,
    pnp: &PnpParams,
    frame: u64,
) -> Result<FrameCalibration, PnpError> {
    let delta = perturbation.to_se3();
    let sample = ground_truth_flow(points, camera, cam_from_lidar_gt, &delta);
    let flow = oracle_flow(&sample, noise, frame);
    let corr = correspondences(&sample, &flow, None);
    let r = solve_pnp_ransac(
        &corr,
        camera,
        &PnpParams {
            seed: pnp.seed ^ frame,
            ..*pnp
        },
    )?;
    let t_init = perturbation.initial_extrinsic(cam_from_lidar_gt);
    Ok(FrameCalibration {
        t_init,
        correction: r.pose,
        cam_from_lidar: r.pose * t_init,
        error: calib_error(&delta, &r.pose),
        correspondences: corr.len(),
        inliers: r.inliers.len(),
    })
}
