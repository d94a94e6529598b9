//! The calibration pipeline, one for every flow source: passes of flow -> 2D-3D matches ->
//! PnP + RANSAC, each under the estimate so far and on the sweeps compensated for the rig's
//! motion ([`crate::depth::deskew`]); then the bound on the correction and the depth-edge
//! refinement ([`crate::edges`]).
//!
//! A [`FlowSource`] says where a pass's matches come from: `crate::oracle::OracleFlow` (the
//! ground truth, optionally corrupted), the network cascade in `unicalib_net`. [`calibrate`] runs the
//! rest, the same for both, and [`Calibration`] is its one result type.
use crate::confidence::Evidence;
use crate::depth::camera_depth::MonoDepthErrorModel;
use crate::edges::{lidar_boundaries, refine_with_edges, DepthEdges, EdgeRefineParams, FrameEdges};
use crate::frame::CalibFrame;
use crate::ground::ground_tilt;
use crate::metrics::{calib_error, CalibError, FlowMetrics};
use crate::perturb::{PerturbRange, Perturbation};
use crate::pnp::{solve_pnp_ransac, Correspondence, PnpError, PnpParams};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::time::Instant;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

/// An error of a flow source, boxed so that each source keeps its own type.
pub type SourceError = Box<dyn std::error::Error + Send + Sync>;

/// Why the pipeline could not run at all (a failed sample is a [`CalibFailure`] instead).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("no frame to calibrate")]
    NoFrame,
    #[error("{first} and {other} are not frames of one rig (camera or extrinsic differ): they cannot be calibrated together")]
    NotOneRig { first: String, other: String },
    #[error(transparent)]
    Source(SourceError),
}

/// Where a pass's matches come from.
pub trait FlowSource {
    /// The fewest passes this source runs (a cascade: one per network).
    fn min_passes(&self) -> usize {
        1
    }
    /// The per-axis range the initial error is assumed to lie in: a correction beyond
    /// [`PipelineOptions::max_correction`] times it is a failure (None: no bound).
    fn assumed_range(&self) -> Option<PerturbRange>;
    /// The per-axis range of the residual that pass `pass` was made for (a cascade: its
    /// stage's training range); [`PipelineOptions::max_pass_step`] bounds each later pass's
    /// step by it (None: no bound).
    fn pass_range(&self, _pass: usize) -> Option<PerturbRange> {
        None
    }
    /// Prepares for one calibration of `frames` (one rig).
    fn begin(&mut self, frames: &[&CalibFrame]) -> Result<(), SourceError>;
    /// The matches of one frame in one pass: points in the camera frame of the current
    /// estimate (the frame's reference extrinsic perturbed by `query.residual`), pixels of
    /// the returned camera. Stage times go into `times`.
    fn matches(
        &mut self,
        query: &PassQuery,
        times: &mut StageTimes,
    ) -> Result<PassMatches, SourceError>;
    /// The estimator model of the camera depth the edge refinement reads, at the camera's
    /// own resolution ([`crate::sample::edge_depth`]).
    fn edge_depth_model(&self) -> &MonoDepthErrorModel;
    /// What the source measured of its own flow in the calibration that just ended (the
    /// network: its first pass's accuracy); None where it measures nothing.
    fn flow_report(&mut self) -> Option<FlowReport> {
        None
    }
}

/// A flow source's accuracy in one calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowReport {
    /// The first pass's flow against the ground truth.
    pub flow: FlowMetrics,
    /// The mean length of the true flow at the LiDAR pixels before the first pass, pixels.
    pub initial_epe: f64,
}

/// What a pass asks a flow source for.
pub struct PassQuery<'a> {
    pub pass: usize,
    /// The passes this calibration runs.
    pub passes: usize,
    /// The frame, motion-compensated under the current estimate where asked.
    pub frame: &'a CalibFrame,
    /// Its position among the frames calibrated together.
    pub index: usize,
    /// The perturbation of the reference extrinsic that gives the current estimate.
    pub residual: &'a Perturbation,
    /// The calibration's seed.
    pub seed: u64,
}

/// The seed of frame `index`'s own draws in a calibration seeded `seed` (frame 0 keeps the
/// calibration's seed, so one frame alone gives the same draws as in a group).
pub fn frame_seed(seed: u64, index: usize) -> u64 {
    seed.wrapping_add((index as u64) << 48)
}

/// A flow source's answer: the matches and the camera their pixels are in.
pub struct PassMatches {
    pub matches: Vec<Correspondence>,
    pub camera: PinholeCamera,
}

/// How a calibration runs around its flow source.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PipelineOptions {
    /// Flow + PnP passes (at least the source's [`FlowSource::min_passes`]).
    pub passes: usize,
    /// The correction must lie within this multiple of the source's assumed range on every
    /// axis (None: no check).
    pub max_correction: Option<f64>,
    /// A pass after the first whose step lies beyond this multiple of its
    /// [`FlowSource::pass_range`] on any axis is out of what it was made for: its step is
    /// dropped and the next pass starts from the estimate before it (None: every step kept).
    #[serde(default)]
    pub max_pass_step: Option<f64>,
    /// The first this many passes correct the rotation only: their PnP's translation is
    /// dropped and the camera keeps its position (a coarse stage whose translation is worse
    /// than the initial guess's).
    #[serde(default)]
    pub rotation_only_passes: usize,
    /// Refine the passes' estimate on depth edges with these settings (None: no refinement).
    pub edge_refine: Option<EdgeRefineParams>,
    /// Compensate each sweep for the rig's motion under each pass's estimate, where the frame
    /// has its sweep's motion.
    pub deskew: bool,
}

/// Milliseconds per stage of one calibration.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct StageTimes {
    pub projection_ms: f64,
    pub completion_ms: f64,
    pub camera_depth_ms: f64,
    pub network_ms: f64,
    pub pnp_ms: f64,
    /// The depth-edge refinement (its full-resolution camera depth is in `camera_depth_ms`).
    #[serde(default)]
    pub edge_ms: f64,
    /// Motion compensation of the sweeps for the passes (the edge step's is in `edge_ms`).
    #[serde(default)]
    pub deskew_ms: f64,
    pub total_ms: f64,
}

impl StageTimes {
    /// The mean of each stage's time over `times` (zeros for none).
    pub fn mean<'a>(times: impl IntoIterator<Item = &'a StageTimes>) -> StageTimes {
        let (mut sum, mut n) = (StageTimes::default(), 0usize);
        for t in times {
            sum.projection_ms += t.projection_ms;
            sum.completion_ms += t.completion_ms;
            sum.camera_depth_ms += t.camera_depth_ms;
            sum.network_ms += t.network_ms;
            sum.pnp_ms += t.pnp_ms;
            sum.edge_ms += t.edge_ms;
            sum.deskew_ms += t.deskew_ms;
            sum.total_ms += t.total_ms;
            n += 1;
        }
        let k = 1.0 / n.max(1) as f64;
        StageTimes {
            projection_ms: sum.projection_ms * k,
            completion_ms: sum.completion_ms * k,
            camera_depth_ms: sum.camera_depth_ms * k,
            network_ms: sum.network_ms * k,
            pnp_ms: sum.pnp_ms * k,
            edge_ms: sum.edge_ms * k,
            deskew_ms: sum.deskew_ms * k,
            total_ms: sum.total_ms * k,
        }
    }
}

/// What the depth-edge refinement did to one calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum EdgeOutcome {
    /// Refined on this many boundary-edge matches, with this root mean square residual.
    Refined { matches: usize, rms_px: f64 },
    /// The passes' estimate was kept, for this reason (too few matches, no camera depth).
    Kept(String),
}

/// Why a sample has no estimate.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibFailure {
    #[error(transparent)]
    Pnp(#[from] PnpError),
    /// The correction is outside the range the initial error is assumed to lie in.
    #[error("the correction ({}) is beyond {factor}x the range the first network was trained on (+-{rot_deg} deg, +-{trans_m} m per axis), which the initial error is assumed to lie in: not an estimate to trust", describe(correction))]
    BeyondTrainedRange {
        correction: Perturbation,
        factor: f64,
        rot_deg: f64,
        trans_m: f64,
    },
}

/// A correction as a person reads it: roll, pitch, yaw in degrees, x, y, z in metres.
fn describe(p: &Perturbation) -> String {
    format!(
        "{:.2}, {:.2}, {:.2} deg, {:.3}, {:.3}, {:.3} m",
        p.roll_deg, p.pitch_deg, p.yaw_deg, p.x_m, p.y_m, p.z_m
    )
}

/// What one pass did: the correction it made to the estimate before it (`est = step * estimate`,
/// read as [`Perturbation::from_se3`]), and whether it was kept.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PassStep {
    pub step: Perturbation,
    pub kept: bool,
}

/// The estimate of one calibration.
#[derive(Clone, Debug)]
pub struct FrameCalibration {
    pub t_init: Se3,
    /// The estimated correction (dT): `cam_from_lidar_est = correction * t_init`.
    pub correction: Se3,
    pub cam_from_lidar: Se3,
    pub error: CalibError,
    pub correspondences: usize,
    pub inliers: usize,
    /// What the final pass says of its own accuracy (`crate::confidence`); from the passes,
    /// before any depth-edge refinement.
    pub evidence: Option<Evidence>,
}

/// The outcome of one calibration.
#[derive(Clone, Debug)]
pub struct Calibration {
    pub result: Result<FrameCalibration, CalibFailure>,
    /// The passes that gave an estimate (the last of them gave `result`, or the correction
    /// that failed the bound).
    pub passes: usize,
    /// Why the passes stopped before the last, if they did (the estimate is the earlier
    /// pass's).
    pub stop: Option<String>,
    /// What the depth-edge refinement did (None: not asked for, or no estimate to refine).
    pub edge: Option<EdgeOutcome>,
    /// The passes' own estimate's error, before the depth-edge refinement (None: no estimate,
    /// or one beyond the bound); with the refinement off, the result's.
    pub passes_error: Option<CalibError>,
    /// Each pass's step, in order (a pass whose PnP failed has none).
    pub steps: Vec<PassStep>,
    pub times: StageTimes,
}

/// Checks that frames calibrated together share one camera and one reference extrinsic.
fn check_one_rig(frames: &[&CalibFrame]) -> Result<(), PipelineError> {
    let Some(&first) = frames.first() else {
        return Err(PipelineError::NoFrame);
    };
    for f in &frames[1..] {
        // The reference extrinsic only scores the result, but frames that disagree on it are
        // not one rig (or its calibration changed between them).
        let moved = (f.cam_from_lidar * first.cam_from_lidar.inverse()).log();
        if f.camera != first.camera || moved.iter().any(|x| x.abs() > 1e-9) {
            return Err(PipelineError::NotOneRig {
                first: first.name.clone(),
                other: f.name.clone(),
            });
        }
    }
    Ok(())
}

/// Calibrates frames of one rig together under one perturbation `p` of their reference
/// extrinsic (T_init = dT^-1 T_ref): every pass asks `source` for each frame's matches and
/// solves one PnP over all of them (the extrinsic, and so the correction, is the same for
/// every frame). With one frame this is the paper's per-frame protocol.
pub fn calibrate<S: FlowSource + ?Sized>(
    source: &mut S,
    frames: &[&CalibFrame],
    p: &Perturbation,
    pnp: &PnpParams,
    opts: &PipelineOptions,
    seed: u64,
) -> Result<Calibration, PipelineError> {
    let t0 = Instant::now();
    check_one_rig(frames)?;
    source.begin(frames).map_err(PipelineError::Source)?;
    let frame = frames[0];
    let t_init = p.initial_extrinsic(&frame.cam_from_lidar);
    let mut times = StageTimes::default();
    // The residual perturbation of the current estimate (the true correction still to find).
    let mut residual = *p;
    let mut result: Result<FrameCalibration, CalibFailure> =
        Err(PnpError::Degenerate("no pass ran".into()).into());
    let (mut passes_kept, mut stop, mut steps) = (0, None, vec![]);
    let passes = opts.passes.max(source.min_passes());
    for pass in 0..passes {
        let estimate = residual.initial_extrinsic(&frame.cam_from_lidar);
        let (mut corr, mut camera) = (vec![], None);
        for (j, &f) in frames.iter().enumerate() {
            let t = Instant::now();
            let moved = match opts.deskew {
                true => f.compensated(&estimate),
                false => Cow::Borrowed(f),
            };
            times.deskew_ms += t.elapsed().as_secs_f64() * 1e3;
            let query = PassQuery {
                pass,
                passes,
                frame: &moved,
                index: j,
                residual: &residual,
                seed,
            };
            let m = source
                .matches(&query, &mut times)
                .map_err(PipelineError::Source)?;
            camera.get_or_insert(m.camera);
            corr.extend(m.matches);
        }
        let t = Instant::now();
        let r = solve_pnp_ransac(
            &corr,
            &camera.expect("at least one frame"),
            &PnpParams {
                seed: pnp.seed ^ seed ^ (pass as u64) << 32,
                ..*pnp
            },
        );
        times.pnp_ms += t.elapsed().as_secs_f64() * 1e3;
        match r {
            Ok(r) => {
                let pose = match pass < opts.rotation_only_passes {
                    true => Se3::new(r.pose.rotation, glam::DVec3::ZERO),
                    false => r.pose,
                };
                let step = Perturbation::from_se3(&pose);
                let beyond = |k: f64| {
                    (source.pass_range(pass)).is_some_and(|g| !g.contains_scaled(&step, k))
                };
                // The first pass's own bound is the final one (`max_correction`).
                let kept = pass == 0 || !opts.max_pass_step.is_some_and(beyond);
                steps.push(PassStep { step, kept });
                if !kept {
                    continue;
                }
                // This pass's estimate of the residual; the total correction composes them.
                let est = pose * estimate;
                let correction = est * t_init.inverse();
                result = Ok(FrameCalibration {
                    t_init,
                    correction,
                    cam_from_lidar: est,
                    error: calib_error(&p.to_se3(), &correction),
                    correspondences: corr.len(),
                    inliers: r.inliers.len(),
                    evidence: Evidence::from_pass(&r, &corr),
                });
                // est = residual'^-1 T_ref.
                residual = Perturbation::from_se3(&(frame.cam_from_lidar * est.inverse()));
                passes_kept = pass + 1;
            }
            Err(e) => {
                // A later pass that fails keeps the earlier estimate.
                if result.is_err() {
                    result = Err(e.into());
                } else {
                    stop = Some(format!(
                        "pass {}: {e}; kept pass {pass}'s estimate",
                        pass + 1
                    ));
                }
                break;
            }
        }
    }
    let bound = |correction: &Se3| within_bound(correction, source.assumed_range(), opts);
    let passes_error = (result.as_ref().ok())
        .filter(|r| bound(&r.correction).is_ok())
        .map(|r| r.error);
    let mut edge = None;
    if let (Some(ep), Ok(r)) = (&opts.edge_refine, &mut result) {
        let t = Instant::now();
        let (outcome, depth_ms) = refine_on_edges(source, frames, r, p, ep, opts.deskew, seed);
        edge = Some(outcome);
        times.camera_depth_ms += depth_ms;
        times.edge_ms = t.elapsed().as_secs_f64() * 1e3 - depth_ms;
    }
    // Only the end result is bounded: the refining passes can bring back a first pass that
    // overshot.
    if let Ok(r) = &result {
        if let Err(e) = bound(&r.correction) {
            result = Err(e);
        }
    }
    times.total_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(Calibration {
        result,
        passes: passes_kept,
        stop,
        edge,
        passes_error,
        steps,
        times,
    })
}

/// Beyond the range the initial error is assumed to lie in, the estimate is a guess.
fn within_bound(
    correction: &Se3,
    range: Option<PerturbRange>,
    opts: &PipelineOptions,
) -> Result<(), CalibFailure> {
    let (Some(k), Some(range)) = (opts.max_correction, range) else {
        return Ok(());
    };
    let total = Perturbation::from_se3(correction);
    match range.contains_scaled(&total, k) {
        true => Ok(()),
        false => Err(CalibFailure::BeyondTrainedRange {
            correction: total,
            factor: k,
            rot_deg: range.rot_deg,
            trans_m: range.trans_m,
        }),
    }
}

/// Refines `r` on the frames' depth edges at the camera's resolution, in place; too little
/// edge evidence (an open highway) or no camera depth keeps the passes' estimate.
/// Also returns the milliseconds of its full-resolution camera depth (the estimator's map and
/// its guided boundaries): the camera depth's share, not the step's.
fn refine_on_edges<S: FlowSource + ?Sized>(
    source: &S,
    frames: &[&CalibFrame],
    r: &mut FrameCalibration,
    p: &Perturbation,
    ep: &EdgeRefineParams,
    deskew: bool,
    seed: u64,
) -> (EdgeOutcome, f64) {
    let cam = frames[0].camera;
    let mut depth_ms = 0.0;
    let evidence: Result<Vec<_>, SourceError> = (frames.iter().enumerate())
        .map(|(j, f)| {
            let model = source.edge_depth_model();
            let t = Instant::now();
            let d = crate::sample::edge_depth(f, model, frame_seed(seed, j))?;
            depth_ms += t.elapsed().as_secs_f64() * 1e3;
            let edges = DepthEdges::detect(&d, cam.width, cam.height, ep)?;
            // Only the points: the frame's depth map is not copied for this.
            let moved = match deskew {
                true => f.compensated_points(&r.cam_from_lidar),
                false => Cow::Borrowed(f.points.as_slice()),
            };
            let rings = f.rings.as_deref();
            let boundaries =
                lidar_boundaries(&moved, &f.points, rings, &cam, &r.cam_from_lidar, ep);
            // A frame whose ground is not found in both sensors has only its edges.
            let ground = ep.ground_sigma_deg.and_then(|_| {
                let s = frame_seed(seed, j);
                ground_tilt(&moved, &d, &cam, &r.cam_from_lidar, &ep.ground, s).ok()
            });
            Ok((boundaries, edges, ground))
        })
        .collect();
    let refined = evidence.and_then(|ev| {
        let views: Vec<FrameEdges> = (ev.iter())
            .map(|(b, e, g)| FrameEdges {
                boundaries: b,
                edges: e,
                ground: *g,
            })
            .collect();
        Ok(refine_with_edges(&views, &cam, &r.cam_from_lidar, ep)?)
    });
    let outcome = match refined {
        Ok(e) => {
            r.cam_from_lidar = e.cam_from_lidar;
            r.correction = e.cam_from_lidar * r.t_init.inverse();
            r.error = calib_error(&p.to_se3(), &r.correction);
            EdgeOutcome::Refined {
                matches: e.matches,
                rms_px: e.rms_px,
            }
        }
        Err(e) => EdgeOutcome::Kept(e.to_string()),
    };
    (outcome, depth_ms)
}
