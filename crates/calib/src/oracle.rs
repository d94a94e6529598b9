//! The oracle flow source: ground-truth flow, optionally with noise and outliers, turned into
//! correspondences (X, pi(X) + flow) for [`crate::pipeline`]. It exercises the whole pipeline
//! but the network, so any error measured later is the network's.
use super::depth::camera_depth::MonoDepthErrorModel;
use super::flow::{ground_truth_flow, FlowSample};
use super::frame::{CalibFrame, CameraDepthSource};
use super::perturb::{PerturbRange, Perturbation};
use super::pipeline::{
    calibrate, frame_seed, CalibFailure, FlowSource, FrameCalibration, PassMatches, PassQuery,
    PipelineOptions, SourceError, StageTimes,
};
use super::pnp::{Correspondence, PnpError, PnpParams};
use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::time::Instant;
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

/// The ground-truth flow as a flow source: exact, or corrupted by [`OracleNoise`]. Every pass
/// projects the (compensated) points under the frame's reference extrinsic and the current
/// residual, so the pipeline around it is exercised without the network.
#[derive(Clone, Debug)]
pub struct OracleFlow {
    pub noise: OracleNoise,
    /// The estimator model of the camera depth the edge refinement reads.
    pub edge_depth_model: MonoDepthErrorModel,
}

impl OracleFlow {
    pub fn new(noise: OracleNoise) -> Self {
        OracleFlow {
            noise,
            edge_depth_model: MonoDepthErrorModel::default(),
        }
    }
}

impl FlowSource for OracleFlow {
    fn assumed_range(&self) -> Option<PerturbRange> {
        None
    }

    fn begin(&mut self, _: &[&CalibFrame]) -> Result<(), SourceError> {
        Ok(())
    }

    fn matches(
        &mut self,
        q: &PassQuery,
        times: &mut StageTimes,
    ) -> Result<PassMatches, SourceError> {
        let f = q.frame;
        let t = Instant::now();
        let sample = ground_truth_flow(
            &f.points,
            &f.camera,
            &f.cam_from_lidar,
            &q.residual.to_se3(),
        );
        times.projection_ms += t.elapsed().as_secs_f64() * 1e3;
        // The first pass of the first frame draws with the calibration's seed.
        let draw = frame_seed(q.seed, q.index) ^ (q.pass as u64) << 32;
        let flow = oracle_flow(&sample, &self.noise, draw);
        Ok(PassMatches {
            matches: correspondences(&sample, &flow, None),
            camera: f.camera,
        })
    }

    fn edge_depth_model(&self) -> &MonoDepthErrorModel {
        &self.edge_depth_model
    }
}

/// Calibrates one frame from oracle flow under a perturbation: one pass of
/// [`crate::pipeline::calibrate`] with [`OracleFlow`], no motion compensation, no edge step.
pub fn calibrate_with_oracle(
    points: &[[f32; 4]],
    camera: &PinholeCamera,
    cam_from_lidar_gt: &Se3,
    perturbation: &Perturbation,
    noise: &OracleNoise,
    pnp: &PnpParams,
    frame: u64,
) -> Result<FrameCalibration, CalibFailure> {
    let f = CalibFrame::new(
        format!("frame {frame}"),
        frame as u32,
        points.to_vec(),
        camera,
        *cam_from_lidar_gt,
        CameraDepthSource::Absent,
    )
    .map_err(|e| PnpError::Degenerate(e.to_string()))?;
    let opts = PipelineOptions {
        passes: 1,
        max_correction: None,
        max_pass_step: None,
        rotation_only_passes: 0,
        edge_refine: None,
        deskew: false,
    };
    let mut source = OracleFlow::new(*noise);
    calibrate(&mut source, &[&f], perturbation, pnp, &opts, frame)
        .map_err(|e| PnpError::Degenerate(e.to_string()))?
        .result
}
