//! Depth-edge refinement: a classical last step after the network's passes.
//!
//! The network's estimate settles a couple of centimetres from the truth (docs/results.md,
//! "What did not help"): its flow does not resolve much less than a pixel at its resolution.
//! Occluding contours are sharper evidence. Where the range jumps between two neighbouring
//! beams of one ring, the object's boundary lies between them; the camera's depth map has
//! the same boundary, found per row to a fraction of a pixel at full resolution. This module
//! finds the LiDAR boundaries ([`lidar_boundaries`]), the camera's depth edges
//! ([`DepthEdges::detect`]), and minimises the horizontal distance between matched pairs over
//! the six extrinsic parameters ([`refine_with_edges`]), with the estimate being refined as a
//! Gaussian prior: boundaries found along a ring are near-vertical, so they fix yaw, x, z and
//! roll, and the prior holds pitch and y where they say nothing.
//!
//! Sign of an edge: +1 where depth grows to the right in the image (the nearer side is on the
//! left), -1 where it falls. A boundary only matches an edge of its own sign.
use crate::calib::pnp::refine::projection_jacobian;
use crate::geometry::Se3;
use crate::sensor::PinholeCamera;
use glam::DVec3;
use nalgebra::{Matrix6, Vector6};

/// Everything the refinement is tuned by. [`EdgeRefineParams::DEFAULT`] is what
/// `--edge-refine` uses (measured: docs/results.md).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdgeRefineParams {
    /// Range jump between neighbouring returns of one ring that makes a boundary, as a
    /// fraction of the nearer range...
    pub lidar_jump: f64,
    /// ...and at least this many metres.
    pub lidar_jump_min_m: f64,
    /// Largest azimuth gap between two neighbours, degrees: across a larger gap (a dropout)
    /// the boundary could lie anywhere.
    pub max_azimuth_gap_deg: f64,
    /// Largest elevation difference of two returns of one ring, degrees.
    pub ring_tolerance_deg: f64,
    /// Log-depth jump across `2 * camera_span_px` pixels of a row that makes a camera edge.
    pub camera_jump: f64,
    /// Half-width of the window an edge is judged over, pixels (wider than the estimator's
    /// smeared band).
    pub camera_span_px: usize,
    /// Boundaries whose nearer side is farther than this are not used, metres.
    pub max_depth_m: f64,
    /// A boundary matches the nearest camera edge of its sign in its row within this, pixels.
    pub search_px: f64,
    /// The camera's depth on the nearer side must agree with the LiDAR's within this
    /// log-ratio (the estimator's scale and warp errors fit inside).
    pub max_log_depth_ratio: f64,
    /// Huber threshold of the horizontal residual, pixels.
    pub huber_px: f64,
    /// Standard deviation of one match's residual, pixels: how much the matches weigh
    /// against the prior.
    pub sigma_px: f64,
    /// Prior standard deviation of the estimate being refined, per translation axis, metres.
    pub prior_trans_m: f64,
    /// Prior standard deviation of the estimate being refined, per rotation axis, degrees.
    pub prior_rot_deg: f64,
    /// Match / solve rounds.
    pub iterations: usize,
    /// Fewer matches than this: the estimate is kept ([`EdgeRefineError::TooFewMatches`]).
    pub min_matches: usize,
}

impl EdgeRefineParams {
    pub const DEFAULT: EdgeRefineParams = EdgeRefineParams {
        lidar_jump: 0.08,
        lidar_jump_min_m: 0.3,
        max_azimuth_gap_deg: 0.4,
        ring_tolerance_deg: 0.1,
        camera_jump: 0.08,
        camera_span_px: 3,
        max_depth_m: 60.0,
        search_px: 4.0,
        max_log_depth_ratio: 0.3,
        huber_px: 1.0,
        sigma_px: 1.0,
        prior_trans_m: 0.03,
        prior_rot_deg: 0.04,
        iterations: 10,
        min_matches: 30,
    };
}

impl Default for EdgeRefineParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum EdgeRefineError {
    #[error("edge refinement: {actual} boundary-edge matches, at least {required} needed")]
    InsufficientMatches { required: usize, actual: usize },
    #[error("edge refinement: the normal equations are singular")]
    Singular,
    #[error("edge refinement: a depth map of {width}x{height} needs {} values, got {actual}", (*width as usize) * (*height as usize))]
    DepthSize {
        width: u32,
        height: u32,
        actual: usize,
    },
}

/// A LiDAR boundary: where the range jumps between two neighbouring returns of one ring.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Boundary {
    /// LiDAR frame: the direction halfway between the two returns, at the nearer range.
    pub point: DVec3,
    /// +1 when the nearer return is on the left in the image.
    pub sign: i8,
}

/// Finds the boundaries whose nearer return the camera sees under `cam_from_lidar` (an
/// estimate: which side is left does not change under a small error).
pub fn lidar_boundaries(
    points: &[[f32; 4]],
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
    p: &EdgeRefineParams,
) -> Vec<Boundary> {
    // Returns in view, with (azimuth, elevation) from the LiDAR origin.
    struct Ret {
        az: f64,
        el: f64,
        range: f64,
        dir: DVec3,
        u: f64,
    }
    let mut rets: Vec<Ret> = points
        .iter()
        .filter_map(|q| {
            let x = DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64);
            let range = x.length();
            if !(range > 1e-3 && range.is_finite()) {
                return None;
            }
            let uv = camera.project(cam_from_lidar.transform_point(x), 0.5)?;
            camera.pixel_of(uv)?;
            Some(Ret {
                az: x.y.atan2(x.x).to_degrees(),
                el: (x.z / range).asin().to_degrees(),
                range,
                dir: x / range,
                u: uv.x,
            })
        })
        .collect();
    rets.sort_by(|a, b| a.az.total_cmp(&b.az));
    let mut out = vec![];
    for i in 0..rets.len() {
        let a = &rets[i];
        // The next return of the same ring in azimuth (the camera sees less than 180
        // degrees, so the wrap at +-180 never matters).
        let next = rets[i + 1..]
            .iter()
            .take_while(|b| b.az - a.az <= p.max_azimuth_gap_deg)
            .find(|b| (b.el - a.el).abs() <= p.ring_tolerance_deg);
        let Some(b) = next else { continue };
        let (near, far) = if a.range < b.range { (a, b) } else { (b, a) };
        let jump = far.range - near.range;
        if jump < p.lidar_jump_min_m.max(p.lidar_jump * near.range) || near.range > p.max_depth_m {
            continue;
        }
        out.push(Boundary {
            point: (a.dir + b.dir).normalize() * near.range,
            sign: if near.u < far.u { 1 } else { -1 },
        });
    }
    out
}

/// One camera depth edge in a row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// Column of the boundary, sub-pixel (pixel centres at integers).
    pub u: f32,
    pub sign: i8,
    /// Depth on the nearer side, metres.
    pub near_depth: f32,
}

/// A depth map's edges along its rows, each row sorted by column.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthEdges {
    pub rows: Vec<Vec<Edge>>,
}

impl DepthEdges {
    /// Edges where the log-depth across `2 * camera_span_px` pixels jumps by `camera_jump`,
    /// at a local maximum of the log-depth gradient. The boundary is where the depth crosses
    /// halfway between the two sides: an estimator's smeared band (a symmetric blur) keeps
    /// that crossing where the step was. Pixels without depth (0) make no edge.
    pub fn detect(
        depth: &[f32],
        width: u32,
        height: u32,
        p: &EdgeRefineParams,
    ) -> Result<DepthEdges, EdgeRefineError> {
        let (w, s) = (width as usize, p.camera_span_px.max(1));
        if depth.len() != w * height as usize {
            return Err(EdgeRefineError::DepthSize {
                width,
                height,
                actual: depth.len(),
            });
        }
        let mut rows = Vec::with_capacity(height as usize);
        for y in 0..height as usize {
            let d = &depth[y * w..(y + 1) * w];
            // Missing depth (0) gives -inf, and the validity check below skips it.
            let ln: Vec<f32> = d.iter().map(|v| v.ln()).collect();
            let mut row: Vec<Edge> = vec![];
            let grad = |x: usize| (ln[x + 1] - ln[x - 1]).abs();
            // The two sides' levels are read this far out: beyond a smeared band, even when
            // the gradient's maximum sits a pixel or two off the step (toward the near side).
            let l = s + 2;
            for x in l..w.saturating_sub(l) {
                if d[x - l..=x + l].iter().any(|&v| v.is_nan() || v <= 0.0) {
                    continue;
                }
                let jump = ln[x + s] - ln[x - s];
                if (jump.abs() as f64) < p.camera_jump {
                    continue;
                }
                let g = grad(x);
                if !(g >= grad(x - 1) && g > grad(x + 1)) {
                    continue;
                }
                let (left, right) = (d[x - l], d[x + l]);
                let mid = 0.5 * (left + right);
                // The crossing nearest to x.
                let crossing = (x - s..x + s + 1)
                    .filter(|&k| (d[k] - mid) * (d[k + 1] - mid) <= 0.0 && d[k] != d[k + 1])
                    .map(|k| k as f32 + (mid - d[k]) / (d[k + 1] - d[k]))
                    .min_by(|a, b| (a - x as f32).abs().total_cmp(&(b - x as f32).abs()));
                let Some(u) = crossing else { continue };
                let sign = if jump > 0.0 { 1 } else { -1 };
                // Noise can make two maxima of one smeared edge: keep one.
                if row
                    .last()
                    .is_some_and(|e| e.sign == sign && (u - e.u).abs() < 1.0)
                {
                    continue;
                }
                row.push(Edge {
                    u,
                    sign,
                    near_depth: left.min(right),
                });
            }
            rows.push(row);
        }
        Ok(DepthEdges { rows })
    }

    /// The nearest edge of `sign` to column `u` in row `r`, within `radius`.
    fn nearest(&self, r: usize, u: f64, sign: i8, radius: f64) -> Option<&Edge> {
        let row = self.rows.get(r)?;
        let k = row.partition_point(|e| (e.u as f64) < u);
        let lo = row[..k]
            .iter()
            .rev()
            .take_while(|e| u - e.u as f64 <= radius)
            .find(|e| e.sign == sign);
        let hi = row[k..]
            .iter()
            .take_while(|e| e.u as f64 - u <= radius)
            .find(|e| e.sign == sign);
        match (lo, hi) {
            (Some(a), Some(b)) => Some(if u - a.u as f64 <= b.u as f64 - u {
                a
            } else {
                b
            }),
            (a, b) => a.or(b),
        }
    }
}

/// One frame's evidence: its LiDAR boundaries and its camera's depth edges.
pub struct FrameEdges<'a> {
    pub boundaries: &'a [Boundary],
    pub edges: &'a DepthEdges,
}

/// What the refinement did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeRefinement {
    pub cam_from_lidar: Se3,
    /// Matches in the last round.
    pub matches: usize,
    /// Root mean square horizontal residual of the last round's matches, pixels.
    pub rms_px: f64,
    pub iterations: usize,
}

/// Refines `init` (cam_from_lidar) by matching every frame's boundaries to its depth edges
/// (all frames share the camera and the extrinsic).
pub fn refine_with_edges(
    frames: &[FrameEdges],
    camera: &PinholeCamera,
    init: &Se3,
    p: &EdgeRefineParams,
) -> Result<EdgeRefinement, EdgeRefineError> {
    let prior = {
        let (t, r) = (
            1.0 / p.prior_trans_m.powi(2),
            1.0 / p.prior_rot_deg.to_radians().powi(2),
        );
        Matrix6::from_diagonal(&Vector6::new(t, t, t, r, r, r))
    };
    let inv_var = 1.0 / p.sigma_px.powi(2);
    let mut pose = *init;
    let (mut matches, mut rms, mut rounds) = (0, 0.0, 0);
    for round in 0..p.iterations.max(1) {
        let mut h = Matrix6::zeros();
        let mut g = Vector6::zeros();
        let (mut n, mut sq) = (0usize, 0.0);
        for f in frames {
            for b in f.boundaries {
                let x = pose.transform_point(b.point);
                let Some(uv) = camera.project(x, 0.5) else {
                    continue;
                };
                let r = (uv.y + 0.5).floor();
                if r < 0.0 {
                    continue;
                }
                let Some(e) = f.edges.nearest(r as usize, uv.x, b.sign, p.search_px) else {
                    continue;
                };
                if ((e.near_depth as f64) / x.z).ln().abs() > p.max_log_depth_ratio {
                    continue;
                }
                let res = uv.x - e.u as f64;
                let hw = if res.abs() <= p.huber_px {
                    1.0
                } else {
                    p.huber_px / res.abs()
                };
                let (ju, _) = projection_jacobian(camera, x);
                let ju = Vector6::from_row_slice(&ju);
                h += (hw * inv_var) * ju * ju.transpose();
                g += (hw * inv_var * res) * ju;
                n += 1;
                sq += res * res;
            }
        }
        if n < p.min_matches {
            if round == 0 {
                return Err(EdgeRefineError::InsufficientMatches {
                    required: p.min_matches,
                    actual: n,
                });
            }
            break;
        }
        (matches, rms, rounds) = (n, (sq / n as f64).sqrt(), round + 1);
        // The prior on the twist from the initial estimate: pose = exp(xi) init.
        let xi = Vector6::from_row_slice(&(pose * init.inverse()).log());
        h += prior;
        g += prior * xi;
        let delta = -h.cholesky().ok_or(EdgeRefineError::Singular)?.solve(&g);
        pose = Se3::exp([delta[0], delta[1], delta[2], delta[3], delta[4], delta[5]]) * pose;
        if delta.norm() < 1e-8 {
            break;
        }
    }
    Ok(EdgeRefinement {
        cam_from_lidar: pose,
        matches,
        rms_px: rms,
        iterations: rounds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 40 x 3 map: 5 m up to column 20, 10 m from 21 (or the reverse), optionally smeared
    /// symmetrically over columns 19-22 as the estimator emulator does.
    fn step(near_left: bool, smear: bool) -> Vec<f32> {
        let (a, b) = if near_left { (5.0, 10.0) } else { (10.0, 5.0) };
        let row: Vec<f32> = (0..40)
            .map(|x| match x {
                19 if smear => a + 0.25 * (b - a),
                20 if smear => a + 0.375 * (b - a),
                21 if smear => a + 0.625 * (b - a),
                22 if smear => a + 0.75 * (b - a),
                x if x <= 20 => a,
                _ => b,
            })
            .collect();
        row.repeat(3)
    }

    #[test]
    fn a_depth_step_is_one_edge_halfway_between_the_pixels_with_the_nearer_side_as_sign() {
        let p = EdgeRefineParams::DEFAULT;
        for (near_left, smear) in [(true, false), (false, false), (true, true), (false, true)] {
            let e = DepthEdges::detect(&step(near_left, smear), 40, 3, &p).unwrap();
            for row in &e.rows {
                assert_eq!(row.len(), 1, "{near_left} {smear}: {row:?}");
                let edge = row[0];
                assert!(
                    (edge.u - 20.5).abs() < 1e-4,
                    "{near_left} {smear}: {edge:?}"
                );
                assert_eq!(edge.sign, if near_left { 1 } else { -1 });
                assert_eq!(edge.near_depth, 5.0);
            }
        }
    }

    #[test]
    fn no_edge_next_to_missing_depth_and_matches_respect_sign_and_radius() {
        let p = EdgeRefineParams::DEFAULT;
        let mut d = step(true, false);
        // Row 1 loses its depth next to the step (an estimator's cut): no edge there.
        d[40 + 23] = 0.0;
        let e = DepthEdges::detect(&d, 40, 3, &p).unwrap();
        assert!(e.rows[1].is_empty());
        assert!(matches!(
            DepthEdges::detect(&d[1..], 40, 3, &p),
            Err(EdgeRefineError::DepthSize { actual: 119, .. })
        ));
        assert_eq!(e.nearest(0, 22.0, 1, 4.0).map(|e| e.u), Some(20.5));
        assert!(e.nearest(0, 22.0, -1, 4.0).is_none(), "wrong sign");
        assert!(e.nearest(0, 25.0, 1, 4.0).is_none(), "beyond the radius");
        assert!(e.nearest(7, 20.0, 1, 4.0).is_none(), "no such row");
    }

    #[test]
    fn a_range_jump_along_a_ring_is_a_boundary_on_the_nearer_side() {
        // One ring at elevation 0 looking forward (LiDAR x): a post at 5 m on the left of the
        // view (y > 0), the wall at 20 m elsewhere; KITTI's camera axes.
        let cam = PinholeCamera::new(200, 100, 100.0, 100.0, 99.5, 49.5).unwrap();
        let cam_from_lidar = Se3::from_row_major_3x4(&[
            0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0,
        ])
        .unwrap();
        let points: Vec<[f32; 4]> = (-100..=100)
            .map(|i| {
                let az = (i as f64 * 0.2f64).to_radians();
                let r = if (4.0..8.0).contains(&(i as f64 * 0.2)) {
                    5.0
                } else {
                    20.0
                };
                [(r * az.cos()) as f32, (r * az.sin()) as f32, 0.0, 0.5]
            })
            .collect();
        let b = lidar_boundaries(&points, &cam, &cam_from_lidar, &EdgeRefineParams::DEFAULT);
        assert_eq!(b.len(), 2, "{b:?}");
        for x in &b {
            assert!((x.point.length() - 5.0).abs() < 1e-6);
        }
        // Sorted by azimuth: the post's right side first (near on the left: +1), then its left.
        let az = |x: &Boundary| x.point.y.atan2(x.point.x).to_degrees();
        assert!((az(&b[0]) - 3.9).abs() < 1e-6 && b[0].sign == 1, "{b:?}");
        assert!((az(&b[1]) - 7.9).abs() < 1e-6 && b[1].sign == -1, "{b:?}");
    }
}
