//! Depth-edge refinement: a classical last step after the network's passes.
//!
//! The network's estimate settles a couple of centimetres from the truth (docs/log/2026-12-15.md,
//! "What did not help"): its flow does not resolve much less than a pixel at its resolution.
//! Occluding contours are sharper evidence. Where the range jumps between two neighbouring
//! beams of one ring, the object's boundary lies between them; the camera's depth map has
//! the same boundary, found per row to a fraction of a pixel at full resolution. This module
//! finds the LiDAR boundaries ([`lidar_boundaries`]), the camera's depth edges
//! ([`DepthEdges::detect`]), and minimises the distance between matched pairs over the six
//! extrinsic parameters ([`refine_with_edges`]), with the estimate being refined as a
//! Gaussian prior. Boundaries along a ring are near-vertical edges, matched along image rows:
//! they fix yaw, x, z and roll. Boundaries between neighbouring rings of one column
//! ([`Along::Column`]: the tops of cars, walls and posts) are near-horizontal, matched along
//! image columns, and fix pitch and y; the rings are farther apart than the columns, so they
//! weigh less. The prior holds what neither sees.
//!
//! Sign of an edge: +1 where depth grows along the line (to the right in a row, downwards in
//! a column: the nearer side comes first), -1 where it falls. A boundary only matches an edge
//! of its own sign.
use crate::ground::{GroundParams, GroundTilt};
use crate::pnp::refine::projection_jacobian;
use glam::{DVec2, DVec3};
use nalgebra::{Matrix6, Vector6};
use rayon::prelude::*;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

/// Everything the refinement is tuned by. [`EdgeRefineParams::DEFAULT`] is what
/// `--edge-refine` uses (measured: docs/log/2026-12-15.md).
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
    /// Also use boundaries between neighbouring rings of one column (near-horizontal edges:
    /// the tops of cars, walls and posts), matched to the depth edges along image columns:
    /// they see the tilt and the height that boundaries along rings do not.
    pub column_edges: bool,
    /// Largest azimuth difference of two returns of neighbouring rings that makes them one
    /// column's, degrees: half the HDL-64E's column step (0.173 deg) and a little, so a head
    /// whose lasers have their own azimuth offsets (a real one) pairs each return with the
    /// nearest of the next ring, and one without pairs exactly one column.
    pub column_tolerance_deg: f64,
    /// Largest elevation gap between two neighbouring rings, degrees: across a larger gap
    /// (a ring without a return there) the boundary could lie anywhere.
    pub max_elevation_gap_deg: f64,
    /// A column's pair is no boundary when its farther return lies within this many metres
    /// of the line through the nearer return and the one past it on the nearer side (the
    /// next ring down from the lower, up from the upper): one surface at a grazing angle (the
    /// ground between sparse rings: a VLP-16's ground ranges jump 12-36% from ring to ring,
    /// beyond `lidar_jump`). The line through the farther return and the one past it is
    /// tried the same way. None: every jump is a boundary.
    pub surface_tolerance_m: Option<f64>,
    /// With `surface_tolerance_m`, also no boundary where the two sides' lines (each through
    /// its return and the one past it) meet between the pair's rays, ahead of both: a
    /// concave crease such as the ground at a wall's foot, where the camera's depth has no
    /// edge.
    pub creases: bool,
    /// Standard deviation of one column match's (vertical) residual, pixels. The rings are
    /// 2-3 times farther apart than the columns (0.33-0.5 deg, 4-6 px), so the boundary
    /// between two is that much vaguer; measured on datasets/val, 3 px weighs them best (1.5
    /// px pulls the height off: docs/log/2026-12-15.md, "Motion compensation and boundaries along
    /// columns").
    pub column_sigma_px: f64,
    /// Log-depth jump across `2 * camera_span_px` pixels of a row that makes a camera edge.
    pub camera_jump: f64,
    /// Half-width of the window an edge is judged over, pixels (wider than the estimator's
    /// smeared band).
    pub camera_span_px: usize,
    /// Pixels per side of a row edge fitted with a line to read that side's level at the
    /// edge. 0 or 1: each side's level is the one pixel just beyond the band (the default:
    /// along rows the sides are mostly flat, and a fit only adds noise to x and z; measured
    /// in docs/log/2026-12-15.md).
    pub row_level_fit_px: usize,
    /// The same along columns, where one side often slopes (the road seen above a low
    /// object, below a car): the level read beyond the band is off by the slope, and moved
    /// the halfway crossing toward that side, which biased the height by -0.8 cm; a line
    /// through 8 pixels reads the level at the edge.
    pub column_level_fit_px: usize,
    /// A fitted side whose pixels leave their line by more than this fraction of their depth
    /// is not one surface (another edge within reach, a thin object): no edge there. The
    /// estimator's pixel noise is 1%.
    pub level_fit_tolerance: f64,
    /// Boundaries whose nearer side is farther than this are not used, metres.
    pub max_depth_m: f64,
    /// A boundary matches the nearest camera edge of its sign in its row within this, pixels.
    pub search_px: f64,
    /// Where the search ends: the reach shrinks linearly from `search_px` in the first round
    /// to this in the last, so that a start far off finds its edges and the end is not pulled
    /// by edges that only a wide search reaches (None: `search_px` in every round).
    pub final_search_px: Option<f64>,
    /// The camera's depth on the nearer side must agree with the LiDAR's within this
    /// log-ratio (the estimator's scale and warp errors fit inside).
    pub max_log_depth_ratio: f64,
    /// Huber threshold of the horizontal residual, pixels.
    pub huber_px: f64,
    /// Standard deviation of one match's residual, pixels: how much the matches weigh
    /// against the prior.
    pub sigma_px: f64,
    /// Prior standard deviation of the estimate being refined along the camera's x (right), y
    /// (down) and z (forward), metres: the networks' own error differs per axis (on
    /// datasets/val, RMS 4.1 / 1.05 / 4.6 cm: the height is well seen, the depth and the side
    /// least), and the prior follows it, times 0.73, since the edge matches' errors are
    /// correlated along an edge, so that their information is overcounted (measured in
    /// docs/log/2026-12-15.md, "Per-axis prior").
    pub prior_trans_m: [f64; 3],
    /// The same about the camera's x, y and z, degrees: the networks' RMS 0.045 / 0.117 /
    /// 0.071 deg, times 0.89.
    pub prior_rot_deg: [f64; 3],
    /// Match / solve rounds.
    pub iterations: usize,
    /// Fewer matches than this: the estimate is kept ([`EdgeRefineError::InsufficientMatches`]).
    pub min_matches: usize,
    /// Also hold the LiDAR's ground plane's normal to the camera depth's
    /// ([`crate::ground`]): the rotation across the normal that far edges confuse with the
    /// height. Standard deviation of each frame's normal agreement, degrees (None: not used).
    pub ground_sigma_deg: Option<f64>,
    /// How the ground is found in both sensors.
    pub ground: GroundParams,
}

impl EdgeRefineParams {
    pub const DEFAULT: EdgeRefineParams = EdgeRefineParams {
        lidar_jump: 0.08,
        lidar_jump_min_m: 0.3,
        max_azimuth_gap_deg: 0.4,
        ring_tolerance_deg: 0.1,
        column_edges: true,
        column_tolerance_deg: 0.09,
        max_elevation_gap_deg: 0.6,
        surface_tolerance_m: None,
        creases: false,
        column_sigma_px: 3.0,
        camera_jump: 0.08,
        camera_span_px: 3,
        row_level_fit_px: 0,
        column_level_fit_px: 8,
        level_fit_tolerance: 0.04,
        max_depth_m: 60.0,
        search_px: 4.0,
        final_search_px: None,
        max_log_depth_ratio: 0.3,
        huber_px: 1.0,
        sigma_px: 1.0,
        prior_trans_m: [0.03, 0.0075, 0.0335],
        prior_rot_deg: [0.04, 0.104, 0.063],
        iterations: 10,
        min_matches: 30,
        ground_sigma_deg: None,
        ground: GroundParams::DEFAULT,
    };
}

impl EdgeRefineParams {
    /// For passes that end decimetres off: the networks on a realistic estimator's depth
    /// (`MonoDepthErrorModel::realistic`, its boundaries image-guided:
    /// [`crate::depth::guided`]). Chosen on `datasets/val-world` and `datasets/val-heldout`
    /// with the world cascade (docs/results.md, "The edge step and the passes" and "The edge
    /// step's search shrinks over its rounds"): the search reaches 12 px in the first of 20
    /// rounds and shrinks to 3 px in the last, the prior is 5 times
    /// [`EdgeRefineParams::DEFAULT`]'s, the column matches weigh more (2 px), and a column's
    /// pair on one surface within 0.5 m, or on two meeting between its rings, is no boundary
    /// (docs/results.md, "The ground between sparse rings is no boundary").
    pub const REALISTIC: EdgeRefineParams = EdgeRefineParams {
        search_px: 12.0,
        surface_tolerance_m: Some(0.5),
        creases: true,
        final_search_px: Some(3.0),
        iterations: 20,
        prior_trans_m: [0.15, 0.0375, 0.17],
        prior_rot_deg: [0.2, 0.52, 0.32],
        column_sigma_px: 2.0,
        ..EdgeRefineParams::DEFAULT
    };

    /// The presets by name: `default`, `realistic`.
    pub fn preset(name: &str) -> Option<EdgeRefineParams> {
        match name {
            "default" => Some(Self::DEFAULT),
            "realistic" => Some(Self::REALISTIC),
            _ => None,
        }
    }

    /// Settings a refinement can run with: the priors' and the residuals' standard deviations
    /// positive and finite (a zero prior would make the normal equations infinite).
    pub fn validate(&self) -> Result<(), EdgeRefineError> {
        let spreads = [
            ("prior_trans_m", &self.prior_trans_m[..]),
            ("prior_rot_deg", &self.prior_rot_deg[..]),
            ("sigma_px", std::slice::from_ref(&self.sigma_px)),
            (
                "column_sigma_px",
                std::slice::from_ref(&self.column_sigma_px),
            ),
            ("huber_px", std::slice::from_ref(&self.huber_px)),
            ("ground_sigma_deg", self.ground_sigma_deg.as_slice()),
        ];
        for (field, values) in spreads {
            if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(EdgeRefineError::InvalidParams {
                    field,
                    reason: format!("{v} is not a positive, finite standard deviation"),
                });
            }
        }
        if let Some(v) = self
            .surface_tolerance_m
            .filter(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(EdgeRefineError::InvalidParams {
                field: "surface_tolerance_m",
                reason: format!("{v} is not a positive, finite distance"),
            });
        }
        if let Some(v) = self
            .final_search_px
            .filter(|v| !(v.is_finite() && *v >= 0.0))
        {
            return Err(EdgeRefineError::InvalidParams {
                field: "final_search_px",
                reason: format!("{v} is not a finite, non-negative reach"),
            });
        }
        Ok(())
    }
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
    #[error("edge refinement setting {field}: {reason}")]
    InvalidParams { field: &'static str, reason: String },
    #[error("edge refinement: a depth map of {width}x{height} needs {} values, got {actual}", (*width as usize) * (*height as usize))]
    DepthSize {
        width: u32,
        height: u32,
        actual: usize,
    },
}

/// Which neighbours a boundary lies between, and so which image coordinate it fixes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Along {
    /// Two returns of one ring (neighbouring azimuths): a near-vertical edge, matched along
    /// its image row (its column is the evidence).
    Ring,
    /// Two returns of one column (neighbouring rings): a near-horizontal edge, matched along
    /// its image column (its row is the evidence).
    Column,
}

/// A LiDAR boundary: where the range jumps between two neighbouring returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Boundary {
    /// LiDAR frame: the direction halfway between the two returns, at the nearer range.
    pub point: DVec3,
    /// +1 when the nearer return is on the left (along a ring) or on top (along a column) in
    /// the image.
    pub sign: i8,
    pub along: Along,
}

/// Finds the boundaries whose nearer return the camera sees under `cam_from_lidar` (an
/// estimate: which side is left or on top does not change under a small error).
///
/// `points` are where the returns are (motion-compensated, if they were: [`crate::depth::deskew`]);
/// `measured` is the same cloud as the sensor gave it, whose azimuths and elevations say which
/// returns are neighbours (compensation moves a near return of a column more than a far one,
/// so the compensated cloud's columns no longer line up), point for point (a point past the
/// shorter of the two is not used). Pass the same cloud twice when it was not compensated.
///
/// `rings`, when the data has them (one per point, top ring 0), say which returns are one
/// laser's: a ring's neighbours are then its consecutive returns and the ring above is the
/// next laser up. Without them returns are grouped by their elevation seen from the origin,
/// which only holds for a head whose lasers all sit at the origin: the real HDL-64E's sit
/// 0.14-0.22 m above it, so one laser's near and far returns look 1-2 deg apart.
pub fn lidar_boundaries(
    points: &[[f32; 4]],
    measured: &[[f32; 4]],
    rings: Option<&[u16]>,
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
    p: &EdgeRefineParams,
) -> Vec<Boundary> {
    // Returns in view, with the measured (azimuth, elevation) from the LiDAR origin.
    struct Ret {
        az: f64,
        el: f64,
        range: f64,
        dir: DVec3,
        uv: DVec2,
        ring: u16,
    }
    /// Without rings: the return of the next ring up (or down) from `a` nearest to it in
    /// azimuth within `column_tolerance_deg`, the rings told apart by elevation (`rets`
    /// sorted by azimuth).
    fn next_ring<'r>(rets: &'r [Ret], a: &Ret, up: bool, p: &EdgeRefineParams) -> Option<&'r Ret> {
        let tol = p.column_tolerance_deg;
        let from = rets.partition_point(|b| b.az < a.az - tol);
        let to = rets.partition_point(|b| b.az <= a.az + tol);
        // Elevation above `a` (below, going down), beyond one ring's spread.
        let rise = |b: &Ret| if up { b.el - a.el } else { a.el - b.el };
        let beyond = || (rets[from..to].iter()).filter(|b| rise(b) > p.ring_tolerance_deg);
        let next = beyond().map(rise).min_by(f64::total_cmp)?;
        beyond()
            .filter(|b| rise(b) - next <= p.ring_tolerance_deg)
            .min_by(|x, y| (x.az - a.az).abs().total_cmp(&(y.az - a.az).abs()))
    }
    /// Whether a column's pair `a` (lower), `b` (upper) is one surface at a grazing angle or
    /// two meeting between its rays ([`EdgeRefineParams::surface_tolerance_m`], `creases`),
    /// by the returns of the rings past them (below `a`, above `b`), looked up only when the
    /// settings ask.
    fn grazing<'r>(
        a: &Ret,
        b: &Ret,
        beyond: impl FnOnce() -> [Option<&'r Ret>; 2],
        p: &EdgeRefineParams,
    ) -> bool {
        let Some(tol) = p.surface_tolerance_m else {
            return false;
        };
        let at = |r: &Ret| r.dir * r.range;
        let (near, far, [beyond_near, beyond_far]) = match (a.range < b.range, beyond()) {
            (true, bs) => (a, b, bs),
            (false, [below, above]) => (b, a, [above, below]),
        };
        // The line through either side's two returns reaches the other side's.
        let on_line = |c: Option<&Ret>, from: &Ret, to: &Ret| {
            c.is_some_and(|c| one_surface(at(c), at(from), at(to), tol))
        };
        if on_line(beyond_near, near, far) || on_line(beyond_far, far, near) {
            return true;
        }
        match (p.creases, beyond_near, beyond_far) {
            (true, Some(bn), Some(bf)) => crease_between(at(bn), at(near), at(far), at(bf)),
            _ => false,
        }
    }
    let rings = rings.filter(|r| r.len() >= points.len().min(measured.len()));
    let vec3 = |q: &[f32; 4]| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64);
    let mut rets: Vec<Ret> = (points.iter().zip(measured).enumerate())
        .filter_map(|(i, (q, m))| {
            let (x, m) = (vec3(q), vec3(m));
            let (range, measured_range) = (x.length(), m.length());
            if !(range > 1e-3 && range.is_finite() && measured_range > 1e-3) {
                return None;
            }
            let uv = camera.project(cam_from_lidar.transform_point(x), 0.5)?;
            camera.pixel_of(uv)?;
            Some(Ret {
                az: m.y.atan2(m.x).to_degrees(),
                el: (m.z / measured_range).asin().to_degrees(),
                range,
                dir: x / range,
                uv,
                ring: rings.map_or(0, |r| r[i]),
            })
        })
        .collect();
    rets.sort_by(|a, b| a.az.total_cmp(&b.az));
    let mut out = vec![];
    // A range jump between two neighbouring returns: a boundary's candidate.
    let jumps = |a: &Ret, b: &Ret| {
        let near = a.range.min(b.range);
        let jump = (a.range - b.range).abs();
        jump >= p.lidar_jump_min_m.max(p.lidar_jump * near) && near <= p.max_depth_m
    };
    let mut push = |a: &Ret, b: &Ret, along: Along| {
        let (near, far) = if a.range < b.range { (a, b) } else { (b, a) };
        let first = match along {
            Along::Ring => near.uv.x < far.uv.x,
            Along::Column => near.uv.y < far.uv.y,
        };
        out.push(Boundary {
            point: (a.dir + b.dir).normalize() * near.range,
            sign: if first { 1 } else { -1 },
            along,
        });
    };
    if rings.is_some() {
        // Each laser's returns in azimuth order (`rets` is sorted).
        let n = rets.iter().map(|r| r.ring as usize + 1).max().unwrap_or(0);
        let mut by_ring: Vec<Vec<usize>> = vec![vec![]; n];
        for (i, r) in rets.iter().enumerate() {
            by_ring[r.ring as usize].push(i);
        }
        for ring in 0..n {
            let list = &by_ring[ring];
            for w in list.windows(2) {
                let (a, b) = (&rets[w[0]], &rets[w[1]]);
                if b.az - a.az <= p.max_azimuth_gap_deg && jumps(a, b) {
                    push(a, b, Along::Ring);
                }
            }
            if !p.column_edges || ring == 0 {
                continue;
            }
            // Ring `r`'s return nearest in azimuth to `az`, within tolerance.
            let nearest_of = |r: Option<usize>, az: f64| {
                let list = &by_ring[r.filter(|&r| r < n)?];
                let k = list.partition_point(|&j| rets[j].az < az);
                [k.wrapping_sub(1), k]
                    .into_iter()
                    .filter_map(|k| list.get(k).map(|&j| &rets[j]))
                    .filter(|b| (b.az - az).abs() <= p.column_tolerance_deg)
                    .min_by(|x, y| (x.az - az).abs().total_cmp(&(y.az - az).abs()))
            };
            for &i in list {
                let a = &rets[i];
                // The next laser up's return; the rings past the pair are looked up only
                // for a jump.
                let Some(b) = nearest_of(Some(ring - 1), a.az).filter(|b| jumps(a, b)) else {
                    continue;
                };
                let beyond = || {
                    [
                        nearest_of(Some(ring + 1), a.az),
                        nearest_of(ring.checked_sub(2), b.az),
                    ]
                };
                if !grazing(a, b, beyond, p) {
                    push(a, b, Along::Column);
                }
            }
        }
        return out;
    }
    for i in 0..rets.len() {
        let a = &rets[i];
        // The next return of the same ring in azimuth (the camera sees less than 180
        // degrees, so the wrap at +-180 never matters).
        let next = rets[i + 1..]
            .iter()
            .take_while(|b| b.az - a.az <= p.max_azimuth_gap_deg)
            .find(|b| (b.el - a.el).abs() <= p.ring_tolerance_deg);
        if let Some(b) = next.filter(|b| jumps(a, b)) {
            push(a, b, Along::Ring);
        }
        if !p.column_edges {
            continue;
        }
        // The return of the next ring up nearest in azimuth (within tolerance: a head whose
        // lasers have their own azimuth offsets puts the next ring's returns up to half a
        // column step to either side).
        let candidate = |b: &&Ret| b.el - a.el <= p.max_elevation_gap_deg && jumps(a, b);
        if let Some(b) = next_ring(&rets, a, true, p).filter(candidate) {
            let beyond = || [next_ring(&rets, a, false, p), next_ring(&rets, b, true, p)];
            if !grazing(a, b, beyond, p) {
                push(a, b, Along::Column);
            }
        }
    }
    out
}

/// Whether `to` lies on the line from `beyond` through `from`, ahead of `from`, within `tol`
/// metres (three returns of one column, `from` in the middle): one surface seen at a grazing
/// angle, such as the ground between sparse rings, whose range jumps from ring to ring
/// without an edge.
fn one_surface(beyond: DVec3, from: DVec3, to: DVec3, tol: f64) -> bool {
    let along = from - beyond;
    let len = along.length();
    if len < 1e-6 {
        return false;
    }
    let u = along / len;
    let off = to - from;
    // Only ahead along the line: the surface goes on the way it came.
    off.dot(u) > 0.0 && (off - u * off.dot(u)).length() <= tol
}

/// Whether the near side's surface (the line through `beyond_near` and `near`) and the far
/// side's (through `beyond_far` and `far`) meet between the two rays, ahead of both samples,
/// in the column's vertical plane: a concave crease (the ground meeting a wall's foot), where
/// the camera's depth is continuous, not an occluding boundary.
fn crease_between(beyond_near: DVec3, near: DVec3, far: DVec3, beyond_far: DVec3) -> bool {
    // (horizontal distance, height) in the column's plane.
    let plane = |q: DVec3| DVec2::new(q.x.hypot(q.y), q.z);
    let (bn, n, f, bf) = (
        plane(beyond_near),
        plane(near),
        plane(far),
        plane(beyond_far),
    );
    let (d1, d2) = (n - bn, f - bf);
    let denom = d1.perp_dot(d2);
    if denom.abs() < 1e-9 * d1.length() * d2.length() {
        return false;
    }
    // n + s d1 = f + t d2, both ahead (s, t > 0).
    let s = (f - n).perp_dot(d2) / denom;
    let t = (f - n).perp_dot(d1) / denom;
    let x = n + s * d1;
    let el = |q: DVec2| q.y.atan2(q.x);
    let (lo, hi) = (el(n).min(el(f)), el(n).max(el(f)));
    s > 0.0 && t > 0.0 && (lo..hi).contains(&el(x))
}

/// One camera depth edge along a row or a column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// Where along its line the boundary is, sub-pixel (pixel centres at integers): the
    /// column of an edge in a row, the row of an edge in a column.
    pub at: f32,
    pub sign: i8,
    /// Depth on the nearer side, metres.
    pub near_depth: f32,
}

/// A depth map's edges along its rows (each sorted by column) and along its columns (each
/// sorted by row; empty without [`EdgeRefineParams::column_edges`]).
#[derive(Clone, Debug, PartialEq)]
pub struct DepthEdges {
    pub rows: Vec<Vec<Edge>>,
    pub cols: Vec<Vec<Edge>>,
}

impl DepthEdges {
    /// Edges along every row (and column) where the log-depth across `2 * camera_span_px`
    /// pixels jumps by `camera_jump`, at a local maximum of the log-depth gradient
    /// (placed as `line_edges` says). Pixels without depth (0) make no edge.
    pub fn detect(
        depth: &[f32],
        width: u32,
        height: u32,
        p: &EdgeRefineParams,
    ) -> Result<DepthEdges, EdgeRefineError> {
        let (w, h) = (width as usize, height as usize);
        if depth.len() != w * h {
            return Err(EdgeRefineError::DepthSize {
                width,
                height,
                actual: depth.len(),
            });
        }
        // Each line on its own, in parallel (collected in order).
        let rows = (0..h)
            .into_par_iter()
            .map(|y| line_edges(&depth[y * w..(y + 1) * w], p, p.row_level_fit_px))
            .collect();
        let cols = match p.column_edges {
            true => (0..w)
                .into_par_iter()
                .map(|x| {
                    let col: Vec<f32> = (0..h).map(|y| depth[y * w + x]).collect();
                    line_edges(&col, p, p.column_level_fit_px)
                })
                .collect(),
            false => vec![vec![]; w],
        };
        Ok(DepthEdges { rows, cols })
    }
}

/// The edges along one line of a depth map, in order. The boundary is where the depth
/// crosses halfway between the two sides: an estimator's smeared band (a symmetric blur)
/// keeps that crossing where the step was. Each side's level is the pixel just beyond the
/// band, or with `level_fit_px` > 1 a line through that many pixels (a sloping side read at
/// the edge instead of a few pixels out).
pub(crate) fn line_edges(d: &[f32], p: &EdgeRefineParams, level_fit_px: usize) -> Vec<Edge> {
    let (n, s) = (d.len(), p.camera_span_px.max(1));
    // Missing depth (0) gives -inf, and the validity check below skips it.
    let ln: Vec<f32> = d.iter().map(|v| v.ln()).collect();
    let mut line: Vec<Edge> = vec![];
    let grad = |x: usize| (ln[x + 1] - ln[x - 1]).abs();
    // The two sides' levels are read this far out: beyond a smeared band, even when the
    // gradient's maximum sits a pixel or two off the step (toward the near side).
    let l = s + 2;
    let m = level_fit_px.max(1);
    let reach = l + m - 1;
    for x in reach..n.saturating_sub(reach) {
        if d[x - reach..=x + reach]
            .iter()
            .any(|&v| v.is_nan() || v <= 0.0)
        {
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
        let (before, after) = (d[x - l], d[x + l]);
        // Each side's level as a line through its m pixels beyond the band (the pixel just
        // beyond the band for m = 1). A side whose pixels leave their line is not one surface
        // (another edge within reach, a thin object): no edge.
        let side = |first: usize| {
            let px = &d[first..first + m];
            let centre = first as f32 + 0.5 * (m - 1) as f32;
            let level = px.iter().sum::<f32>() / m as f32;
            let (mut sxy, mut sxx) = (0.0f32, 0.0f32);
            for (k, v) in px.iter().enumerate() {
                let dx = first as f32 + k as f32 - centre;
                sxy += dx * (v - level);
                sxx += dx * dx;
            }
            let fit = SideLevel {
                centre,
                slope: if sxx > 0.0 { sxy / sxx } else { 0.0 },
                level,
            };
            let worst = (px.iter().enumerate())
                .map(|(k, &v)| (v - fit.at(first + k)).abs() / v)
                .fold(0.0f32, f32::max);
            ((worst as f64) <= p.level_fit_tolerance).then_some(fit)
        };
        let (Some(b), Some(a)) = (side(x - reach), side(x + l)) else {
            continue;
        };
        let mid = |k: usize| 0.5 * (b.at(k) + a.at(k));
        let off = |k: usize| d[k] - mid(k);
        // The crossing nearest to x.
        let crossing = (x - s..x + s + 1)
            .filter(|&k| off(k) * off(k + 1) <= 0.0 && off(k) != off(k + 1))
            .map(|k| k as f32 + off(k) / (off(k) - off(k + 1)))
            .min_by(|a, b| (a - x as f32).abs().total_cmp(&(b - x as f32).abs()));
        let Some(at) = crossing else { continue };
        let sign = if jump > 0.0 { 1 } else { -1 };
        // Noise can make two maxima of one smeared edge: keep one.
        if line
            .last()
            .is_some_and(|e| e.sign == sign && (at - e.at).abs() < 1.0)
        {
            continue;
        }
        line.push(Edge {
            at,
            sign,
            near_depth: before.min(after),
        });
    }
    line
}

/// One side's level along a line: `level + slope * (k - centre)`.
#[derive(Clone, Copy)]
struct SideLevel {
    centre: f32,
    slope: f32,
    level: f32,
}

impl SideLevel {
    fn at(&self, k: usize) -> f32 {
        self.level + self.slope * (k as f32 - self.centre)
    }
}

/// The nearest edge of `sign` to position `at` on line `k` of `lines`, within `radius`.
fn nearest(lines: &[Vec<Edge>], k: usize, at: f64, sign: i8, radius: f64) -> Option<&Edge> {
    let line = lines.get(k)?;
    let i = line.partition_point(|e| (e.at as f64) < at);
    let lo = line[..i]
        .iter()
        .rev()
        .take_while(|e| at - e.at as f64 <= radius)
        .find(|e| e.sign == sign);
    let hi = line[i..]
        .iter()
        .take_while(|e| e.at as f64 - at <= radius)
        .find(|e| e.sign == sign);
    match (lo, hi) {
        (Some(a), Some(b)) => Some(if at - a.at as f64 <= b.at as f64 - at {
            a
        } else {
            b
        }),
        (a, b) => a.or(b),
    }
}

/// One frame's evidence: its LiDAR boundaries and its camera's depth edges.
pub struct FrameEdges<'a> {
    pub boundaries: &'a [Boundary],
    pub edges: &'a DepthEdges,
    /// The frame's ground in both sensors, where it was found and is used
    /// ([`EdgeRefineParams::ground_sigma_deg`]).
    pub ground: Option<GroundTilt>,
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
        let sigma = |k: usize| match k {
            0..3 => p.prior_trans_m[k],
            _ => p.prior_rot_deg[k - 3].to_radians(),
        };
        Matrix6::from_diagonal(&Vector6::from_fn(|k, _| 1.0 / sigma(k).powi(2)))
    };
    let mut pose = *init;
    let (mut matches, mut rms, mut rounds) = (0, 0.0, 0);
    let rounds_max = p.iterations.max(1);
    for round in 0..rounds_max {
        let search = match p.final_search_px {
            Some(end) if rounds_max > 1 => {
                let f = round as f64 / (rounds_max - 1) as f64;
                p.search_px + (end - p.search_px) * f
            }
            _ => p.search_px,
        };
        let mut h = Matrix6::zeros();
        let mut g = Vector6::zeros();
        let (mut n, mut sq) = (0usize, 0.0);
        for f in frames {
            for b in f.boundaries {
                let x = pose.transform_point(b.point);
                let Some(uv) = camera.project(x, 0.5) else {
                    continue;
                };
                // A ring's boundary is sought along its row, a column's along its column.
                let (lines, line, at, sigma) = match b.along {
                    Along::Ring => (&f.edges.rows, uv.y, uv.x, p.sigma_px),
                    Along::Column => (&f.edges.cols, uv.x, uv.y, p.column_sigma_px),
                };
                let k = (line + 0.5).floor();
                if k < 0.0 {
                    continue;
                }
                let Some(e) = nearest(lines, k as usize, at, b.sign, search) else {
                    continue;
                };
                if ((e.near_depth as f64) / x.z).ln().abs() > p.max_log_depth_ratio {
                    continue;
                }
                let res = at - e.at as f64;
                // The Huber threshold scales with the residual's spread.
                let huber = p.huber_px * sigma / p.sigma_px;
                let hw = if res.abs() <= huber {
                    1.0
                } else {
                    huber / res.abs()
                };
                let (ju, jv) = projection_jacobian(camera, x);
                let j = Vector6::from_row_slice(match b.along {
                    Along::Ring => &ju,
                    Along::Column => &jv,
                });
                let inv_var = 1.0 / (sigma * sigma);
                h += (hw * inv_var) * j * j.transpose();
                g += (hw * inv_var * res) * j;
                n += 1;
                sq += res * res;
            }
            if let (Some(t), Some(sd)) = (&f.ground, p.ground_sigma_deg) {
                let (r, j) = t.residual(&pose);
                let inv_var = 1.0 / sd.to_radians().powi(2);
                for (res, row) in r.to_array().into_iter().zip(j) {
                    let j = Vector6::from_row_slice(&row);
                    h += inv_var * j * j.transpose();
                    g += (inv_var * res) * j;
                }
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
        // Settled, unless the reach is still shrinking: a narrower one may let go of matches.
        let shrinking = p.final_search_px.is_some_and(|end| search > end);
        if delta.norm() < 1e-8 && !shrinking {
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
                    (edge.at - 20.5).abs() < 1e-4,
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
        assert_eq!(nearest(&e.rows, 0, 22.0, 1, 4.0).map(|e| e.at), Some(20.5));
        assert!(nearest(&e.rows, 0, 22.0, -1, 4.0).is_none(), "wrong sign");
        assert!(
            nearest(&e.rows, 0, 25.0, 1, 4.0).is_none(),
            "beyond the radius"
        );
        assert!(nearest(&e.rows, 7, 20.0, 1, 4.0).is_none(), "no such row");
    }

    #[test]
    fn a_depth_step_down_a_column_is_a_column_edge_and_columns_can_be_left_out() {
        // The step map transposed: 3 columns of 40 rows, near on top.
        let rows = step(true, true);
        let d: Vec<f32> = (0..40).flat_map(|y| [rows[y]; 3]).collect();
        let e = DepthEdges::detect(&d, 3, 40, &EdgeRefineParams::DEFAULT).unwrap();
        assert!(
            e.rows.iter().all(|r| r.is_empty()),
            "no edge along the rows"
        );
        for col in &e.cols {
            assert_eq!(col.len(), 1, "{col:?}");
            assert!(
                (col[0].at - 20.5).abs() < 1e-4 && col[0].sign == 1,
                "{col:?}"
            );
        }
        let p = EdgeRefineParams {
            column_edges: false,
            ..EdgeRefineParams::DEFAULT
        };
        let e = DepthEdges::detect(&d, 3, 40, &p).unwrap();
        assert!(e.cols.iter().all(|c| c.is_empty()));
    }

    #[test]
    fn a_sloping_side_is_read_at_the_edge_when_its_level_is_fitted() {
        // Near at 10 m up to pixel 20, then a side sloping away by 1 m per pixel from 20 m (the
        // road seen above a low object): the level read one pixel out beyond the band is too
        // far, and moves the halfway crossing toward that side; a line through 8 pixels reads
        // it at the edge.
        let d: Vec<f32> = (0..48)
            .map(|k| {
                if k <= 20 {
                    10.0
                } else {
                    20.0 + (k - 21) as f32
                }
            })
            .collect();
        let p = EdgeRefineParams::DEFAULT;
        let at = |m: usize| {
            let e = line_edges(&d, &p, m);
            assert_eq!(e.len(), 1, "{e:?}");
            e[0].at
        };
        assert!(at(1) > 20.7, "{}", at(1));
        assert!((at(8) - 20.5).abs() < 0.05, "{}", at(8));
        // A flat side is read the same either way.
        let flat: Vec<f32> = (0..48).map(|k| if k <= 20 { 10.0 } else { 20.0 }).collect();
        assert_eq!(line_edges(&flat, &p, 1)[0].at, 20.5);
        assert!((line_edges(&flat, &p, 8)[0].at - 20.5).abs() < 1e-5);
        // A side that is not one surface within reach (a thin object: another step 6 pixels
        // on) has no level to fit: that edge is left out.
        let thin: Vec<f32> = (0..48)
            .map(|k| match k {
                ..=20 => 10.0,
                21..=26 => 20.0,
                _ => 40.0,
            })
            .collect();
        assert!(line_edges(&thin, &p, 1).iter().any(|e| e.at == 20.5));
        assert!(line_edges(&thin, &p, 8)
            .iter()
            .all(|e| (e.at - 20.5).abs() > 1.0));
    }

    /// A 200 x 100 camera with KITTI's axes looking along the LiDAR's x, at its origin.
    fn looking_forward() -> (PinholeCamera, Se3) {
        let cam = PinholeCamera::new(200, 100, 100.0, 100.0, 99.5, 49.5).unwrap();
        let cam_from_lidar = Se3::from_row_major_3x4(&[
            0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0,
        ])
        .unwrap();
        (cam, cam_from_lidar)
    }

    /// The boundaries of an uncompensated cloud seen by [`looking_forward`]'s camera.
    fn boundaries_looking_forward(points: &[[f32; 4]]) -> Vec<Boundary> {
        let (cam, cam_from_lidar) = looking_forward();
        lidar_boundaries(
            points,
            points,
            None,
            &cam,
            &cam_from_lidar,
            &EdgeRefineParams::DEFAULT,
        )
    }

    /// The return of ring `i` (rings every 0.4 deg) at azimuth `az_deg` from a wall 5 m away
    /// whose top is at 1 deg, the background at 20 m above it.
    fn wall_top_return(i: i32, az_deg: f64) -> [f32; 4] {
        let (el, az) = ((i as f64 * 0.4).to_radians(), az_deg.to_radians());
        let r = if i as f64 * 0.4 < 1.0 { 5.0 } else { 20.0 };
        let (x, y, z) = (
            r * el.cos() * az.cos(),
            r * el.cos() * az.sin(),
            r * el.sin(),
        );
        [x as f32, y as f32, z as f32, 0.5]
    }

    #[test]
    fn a_range_jump_between_rings_of_a_column_is_a_boundary_on_the_nearer_side() {
        // One column looking forward (LiDAR x), rings every 0.4 deg: a wall 5 m away whose top
        // is at 1 deg, the background at 20 m above it; KITTI's camera axes.
        let points: Vec<[f32; 4]> = (-10..=10).map(|i| wall_top_return(i, 0.0)).collect();
        let b = boundaries_looking_forward(&points);
        assert_eq!(b.len(), 1, "{b:?}");
        let el = b[0].point.z.atan2(b[0].point.x).to_degrees();
        assert!((el - 1.0).abs() < 1e-6 && (b[0].point.length() - 5.0).abs() < 1e-6);
        // The near side (the wall) is below in the image: the boundary's sign is -1.
        assert_eq!((b[0].along, b[0].sign), (Along::Column, -1));
        // A ring missing in between: the gap is too wide to place the boundary.
        let gappy: Vec<[f32; 4]> = (points.iter().enumerate())
            .filter(|(i, _)| *i != 12 && *i != 13)
            .map(|(_, p)| *p)
            .collect();
        assert!(boundaries_looking_forward(&gappy).is_empty());
    }

    #[test]
    fn rings_with_their_own_azimuth_offsets_pair_with_the_nearest_return_of_the_next_ring() {
        // Three columns 0.173 deg apart, rings every 0.4 deg, each ring shifted by its own
        // fraction of a column step (a real head's per-laser offsets); the wall's top at 1 deg.
        let step = 0.173;
        let points: Vec<[f32; 4]> = (-1..=1)
            .flat_map(|col| {
                (-10i32..=10).map(move |i| {
                    wall_top_return(i, (col as f64 + 0.2 * i.rem_euclid(3) as f64) * step)
                })
            })
            .collect();
        let columns: Vec<Boundary> = (boundaries_looking_forward(&points).into_iter())
            .filter(|b| b.along == Along::Column)
            .collect();
        // One boundary per column, between the rings at 0.8 and 1.2 deg, whose returns are 0.4
        // of a column step apart in azimuth.
        assert_eq!(columns.len(), 3, "{columns:?}");
        for b in &columns {
            let el = b.point.z.atan2(b.point.x.hypot(b.point.y)).to_degrees();
            assert!((el - 1.0).abs() < 1e-3 && b.sign == -1, "{b:?}");
        }
    }

    #[test]
    fn the_ground_between_sparse_rings_is_one_surface_and_a_wall_top_is_a_boundary() {
        // One column looking forward of a head with 16 rings 2 deg apart (a VLP-16), 1.7 m
        // above flat ground; a wall 30 m ahead, its top 1 m above the head, nothing behind
        // it closer than 60 m. The ground's ranges jump 12-36% from ring to ring.
        let (cam, cam_from_lidar) = looking_forward();
        let mut points = vec![];
        let mut rings = vec![];
        for k in 0..16u16 {
            let el = (-15.0 + 2.0 * k as f64).to_radians();
            let ground = (el < 0.0).then(|| 1.7 / el.tan().abs());
            let r = match ground {
                Some(x) if x < 30.0 => x / el.cos(),
                _ if 30.0 * el.tan() < 1.0 => 30.0 / el.cos(),
                _ => 60.0,
            };
            points.push([(r * el.cos()) as f32, 0.0, (r * el.sin()) as f32, 0.5]);
            rings.push(15 - k);
        }
        // With the rings, and without them (told apart by elevation, the gap allowed).
        let columns_of = |rings: Option<&[u16]>, (surface_tolerance_m, creases)| {
            let p = EdgeRefineParams {
                surface_tolerance_m,
                creases,
                max_elevation_gap_deg: 2.5,
                ..EdgeRefineParams::DEFAULT
            };
            let b = lidar_boundaries(&points, &points, rings, &cam, &cam_from_lidar, &p);
            let mut el: Vec<f64> = (b.into_iter())
                .filter(|b| b.along == Along::Column)
                .map(|b| b.point.z.atan2(b.point.x).to_degrees())
                .collect();
            el.sort_by(f64::total_cmp);
            el
        };
        let columns = |tol| {
            let with = columns_of(Some(&rings), tol);
            assert_eq!(with, columns_of(None, tol), "rings or elevations");
            with
        };
        // Every pair of ground rings is taken for a boundary...
        assert!(
            columns((None, false)).len() >= 6,
            "{:?}",
            columns((None, false))
        );
        // ...unless the farther return lies on the line through the two nearer ones: then
        // only the wall's top is left (between its rings at 1 and 3 deg), with the ground's
        // meeting the wall's foot (13 cm above the ground's line at 30 m) once the
        // tolerance takes it in...
        let tops = columns((Some(0.3), false));
        assert_eq!(tops.len(), 1, "{tops:?}");
        assert!((tops[0] - 2.0).abs() < 1e-6, "{tops:?}");
        let foot = columns((Some(0.05), false));
        assert_eq!(foot.len(), 2, "{foot:?}");
        // ...or the ground and the wall seen as lines meet between the rings (at the foot,
        // -3.2 deg, between the rings at -5 and -3): a crease, not an occluding edge.
        assert_eq!(columns((Some(0.05), true)), tops);
    }

    #[test]
    fn a_range_jump_along_a_ring_is_a_boundary_on_the_nearer_side() {
        // One ring at elevation 0 looking forward (LiDAR x): a post at 5 m on the left of the
        // view (y > 0), the wall at 20 m elsewhere; KITTI's camera axes.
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
        let b = boundaries_looking_forward(&points);
        assert_eq!(b.len(), 2, "{b:?}");
        for x in &b {
            assert!((x.point.length() - 5.0).abs() < 1e-6);
        }
        // Sorted by azimuth: the post's right side first (near on the left: +1), then its left.
        let az = |x: &Boundary| x.point.y.atan2(x.point.x).to_degrees();
        assert!((az(&b[0]) - 3.9).abs() < 1e-6 && b[0].sign == 1, "{b:?}");
        assert!((az(&b[1]) - 7.9).abs() < 1e-6 && b[1].sign == -1, "{b:?}");
    }

    #[test]
    fn the_prior_is_per_axis_and_bad_settings_are_named() {
        let p: EdgeRefineParams =
            toml::from_str("prior_trans_m = [0.05, 0.01, 0.05]\nsigma_px = 1.5").unwrap();
        assert_eq!(p.prior_trans_m, [0.05, 0.01, 0.05]);
        assert_eq!(p.prior_rot_deg, EdgeRefineParams::DEFAULT.prior_rot_deg);
        assert!(p.validate().is_ok() && EdgeRefineParams::DEFAULT.validate().is_ok());
        // The ground's settings are a table of their own; unknown fields are refused there too.
        let g: EdgeRefineParams =
            toml::from_str("ground_sigma_deg = 0.2\n[ground]\nmax_depth_m = 20.0").unwrap();
        assert_eq!(
            (g.ground_sigma_deg, g.ground.max_depth_m),
            (Some(0.2), 20.0)
        );
        assert_eq!(g.ground.min_points, GroundParams::DEFAULT.min_points);
        assert!(toml::from_str::<EdgeRefineParams>("[ground]\nmax_depth = 20.0").is_err());
        // One number for three axes is a parse error, not a silent default.
        assert!(toml::from_str::<EdgeRefineParams>("prior_trans_m = 0.05").is_err());
        for (field, bad) in [
            ("prior_rot_deg", "prior_rot_deg = [0.04, 0.0, 0.06]"),
            ("prior_trans_m", "prior_trans_m = [0.03, nan, 0.03]"),
            ("column_sigma_px", "column_sigma_px = -1.0"),
            ("final_search_px", "final_search_px = -1.0"),
            ("ground_sigma_deg", "ground_sigma_deg = 0.0"),
            ("surface_tolerance_m", "surface_tolerance_m = -0.3"),
        ] {
            let p: EdgeRefineParams = toml::from_str(bad).unwrap();
            match p.validate() {
                Err(EdgeRefineError::InvalidParams { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{bad}: {other:?}"),
            }
        }
    }
}
