//! Image-guided depth boundaries: a monocular estimator spreads the nearer surface a few
//! pixels over the farther one at every depth jump (foreground fattening; the realistic
//! emulator does it, `MonoDepthErrorModel::fatten_px`), and both the networks and the edge step
//! read those boundaries. The camera image has the object's own silhouette: each depth edge
//! moves back to the strongest intensity edge on its nearer side within reach, and the pixels
//! it leaves take the farther side's depth. Rows first, then columns.
//!
//! ```
//! use unicalib_calib::depth::guided::{sharpen_boundaries, GuidedBoundaries};
//! // Three rows of 40 pixels: 5 m up to pixel 19 (fattened: the object ends at pixel 16),
//! // then 10 m; the image's silhouette is between pixels 16 and 17.
//! let row = |end: usize, near: f32, far: f32| -> Vec<f32> {
//!     (0..40).map(|x| if x <= end { near } else { far }).collect::<Vec<_>>().repeat(3)
//! };
//! let (mut depth, image) = (row(19, 5.0, 10.0), row(16, 0.2, 0.6));
//! let moved = sharpen_boundaries(&mut depth, &image, 40, 3, &GuidedBoundaries::DEFAULT);
//! assert_eq!(moved, Ok(3));
//! assert_eq!(depth, row(16, 5.0, 10.0));
//! ```
use crate::edges::{line_edges, EdgeRefineParams};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How far the boundaries may move and what counts as an intensity edge.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuidedBoundaries {
    /// How far an edge may move back towards its nearer side, pixels of the map: a few more
    /// than the estimator fattens (real ones by 2-5 px at KITTI's resolution).
    pub reach_px: f64,
    /// The smallest luminance step (0-1, between two neighbouring pixels, averaged over the
    /// line and its two neighbours) that is an intensity edge; the sensor's noise is about
    /// 0.01.
    pub min_step: f64,
}

impl GuidedBoundaries {
    pub const DEFAULT: GuidedBoundaries = GuidedBoundaries {
        reach_px: 5.0,
        min_step: 0.03,
    };

    /// The settings a correction can run with.
    pub fn validate(&self) -> Result<(), GuidedError> {
        for (field, v) in [("reach_px", self.reach_px), ("min_step", self.min_step)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(GuidedError::InvalidParams {
                    field,
                    reason: format!("{v} is not a finite, non-negative number"),
                });
            }
        }
        Ok(())
    }
}

impl Default for GuidedBoundaries {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum GuidedError {
    #[error("image-guided boundaries: a {width}x{height} map needs {} values, got {depth} depths and {image} pixels", (*width as usize) * (*height as usize))]
    Size {
        width: u32,
        height: u32,
        depth: usize,
        image: usize,
    },
    #[error("image-guided boundaries setting {field}: {reason}")]
    InvalidParams { field: &'static str, reason: String },
}

/// Moves `depth`'s boundaries (`width` x `height`, 0 = no depth) onto the intensity edges of
/// `luminance` (the same size, 0-1), in place; returns how many boundaries moved.
///
/// A boundary is a depth edge as the edge step finds it ([`crate::edges::DepthEdges::detect`]'s
/// detector, at its default settings). Along its line the strongest intensity step between
/// `reach_px` on its nearer side and one pixel on its farther side is the silhouette; the
/// pixels from there to the far end of the estimator's smeared band take the farther side's
/// level (the pixel the detector reads it from). A boundary without an intensity step in
/// reach is left as it is.
pub fn sharpen_boundaries(
    depth: &mut [f32],
    luminance: &[f32],
    width: u32,
    height: u32,
    p: &GuidedBoundaries,
) -> Result<usize, GuidedError> {
    let (w, h) = (width as usize, height as usize);
    if depth.len() != w * h || luminance.len() != w * h {
        return Err(GuidedError::Size {
            width,
            height,
            depth: depth.len(),
            image: luminance.len(),
        });
    }
    p.validate()?;
    if p.reach_px == 0.0 || w < 3 || h < 3 {
        return Ok(0);
    }
    let rows = sharpen_lines(depth, luminance, h, w, |line, k| line * w + k, p);
    let cols = sharpen_lines(depth, luminance, w, h, |line, k| k * w + line, p);
    Ok(rows + cols)
}

/// [`sharpen_boundaries`] along one direction: `n_lines` lines of `len` pixels, pixel k of
/// line l at `index(l, k)`. A line reads and writes only its own depth (and the image), so the
/// lines run in parallel and are written back in order.
fn sharpen_lines(
    depth: &mut [f32],
    luminance: &[f32],
    n_lines: usize,
    len: usize,
    index: impl Fn(usize, usize) -> usize + Sync,
    p: &GuidedBoundaries,
) -> usize {
    let source: &[f32] = depth;
    let lines: Vec<Option<(Vec<f32>, usize)>> = (0..n_lines)
        .into_par_iter()
        .map(|l| sharpen_line(source, luminance, n_lines, len, l, &index, p))
        .collect();
    let mut moved = 0;
    for (l, line) in lines.into_iter().enumerate() {
        let Some((out, n)) = line else { continue };
        for (k, v) in out.iter().enumerate() {
            depth[index(l, k)] = *v;
        }
        moved += n;
    }
    moved
}

/// Line `l` of [`sharpen_lines`]: its new depths and how many boundaries moved, or None where
/// it has no depth edge.
fn sharpen_line(
    depth: &[f32],
    luminance: &[f32],
    n_lines: usize,
    len: usize,
    l: usize,
    index: &impl Fn(usize, usize) -> usize,
    p: &GuidedBoundaries,
) -> Option<(Vec<f32>, usize)> {
    let ep = EdgeRefineParams::DEFAULT;
    // The detector's band half-width and where it reads each side's level.
    let s = ep.camera_span_px.max(1);
    let level_at = s + 2;
    let line: Vec<f32> = (0..len).map(|k| depth[index(l, k)]).collect();
    let edges = line_edges(&line, &ep, 1);
    if edges.is_empty() {
        return None;
    }
    let near = l.saturating_sub(1)..=(l + 1).min(n_lines - 1);
    let count = near.clone().count() as f32;
    let step = |k: usize| -> f32 {
        let sum: f32 = (near.clone())
            .map(|m| luminance[index(m, k + 1)] - luminance[index(m, k)])
            .sum();
        (sum / count).abs()
    };
    let mut out = line.clone();
    let mut moved = 0;
    for e in edges {
        let at = e.at as f64;
        // Near side first (depth grows along the line): the silhouette lies before the
        // depth edge, the fattened pixels after it.
        let near_first = e.sign > 0;
        let (lo, hi) = match near_first {
            true => (at - p.reach_px, at + 1.0),
            false => (at - 1.0, at + p.reach_px),
        };
        let Some(t) = strongest_step(lo, hi, len, p.min_step, step) else {
            continue;
        };
        let c = at.round() as isize;
        let (far_px, range) = match near_first {
            true => (c + level_at as isize, (t.ceil() as isize, c + s as isize)),
            false => (c - level_at as isize, (c - s as isize, t.floor() as isize)),
        };
        if far_px < 0 || far_px >= len as isize || range.0 > range.1 {
            continue;
        }
        let far = line[far_px as usize];
        if far <= 0.0 {
            continue;
        }
        for k in range.0.max(0)..=range.1.min(len as isize - 1) {
            out[k as usize] = far;
        }
        moved += 1;
    }
    Some((out, moved))
}

/// Where the strongest intensity step between positions `lo` and `hi` lies on a line of `len`
/// pixels whose step between pixels k and k + 1 is `step(k)` (placed at k + 0.5): the centroid
/// of the three steps around the largest local maximum of at least `min_step` (exact for a
/// silhouette that covers part of one pixel: its step splits between that pixel's two sides
/// by the covered share).
fn strongest_step(
    lo: f64,
    hi: f64,
    len: usize,
    min_step: f64,
    step: impl Fn(usize) -> f32,
) -> Option<f64> {
    let first = (lo - 0.5).ceil().max(1.0) as usize;
    let last = ((hi - 0.5).floor() as isize).min(len as isize - 3);
    if last < first as isize {
        return None;
    }
    let mut best: Option<(usize, f32)> = None;
    for k in first..=last as usize {
        let s = step(k);
        if (s as f64) < min_step || s < step(k - 1) || s < step(k + 1) {
            continue;
        }
        if best.is_none_or(|(_, b)| s > b) {
            best = Some((k, s));
        }
    }
    let (k, _) = best?;
    let (mut sum, mut moment) = (0.0, 0.0);
    for j in k - 1..=k + 1 {
        let s = step(j) as f64;
        sum += s;
        moment += s * (j as f64 + 0.5);
    }
    Some(moment / sum)
}

/// A luminance image brought down by an integer factor like the depth it guides (the mean of
/// each k x k block).
pub fn downscale_luminance(luminance: &[f32], width: u32, height: u32, k: u32) -> Vec<f32> {
    if k <= 1 {
        return luminance.to_vec();
    }
    let (w, k) = (width as usize, k as usize);
    let (w2, h2) = (w / k, height as usize / k);
    let mut out = vec![0f32; w2 * h2];
    for (i, v) in out.iter_mut().enumerate() {
        let (r, c) = (i / w2, i % w2);
        let mut sum = 0.0;
        for dr in 0..k {
            let row = (r * k + dr) * w + c * k;
            sum += luminance[row..row + k].iter().sum::<f32>();
        }
        *v = sum / (k * k) as f32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w` x 5 scene: a near object (5 m, luminance 0.2) up to `object_end` (a boundary
    /// position between pixels), the background (10 m, 0.6) after; the depth is fattened by
    /// `fatten` pixels, the image's silhouette is where the object ends.
    fn scene(object_end: f32, fatten: f32, near_left: bool) -> (Vec<f32>, Vec<f32>) {
        let w = 40;
        let mut depth = vec![0.0; w];
        let mut image = vec![0.0; w];
        for x in 0..w {
            // Position of the pixel's centre measured from the object's side.
            let xc = if near_left {
                x as f32
            } else {
                (w - 1 - x) as f32
            };
            depth[x] = if xc + 0.5 <= object_end + fatten {
                5.0
            } else {
                10.0
            };
            image[x] = if xc + 0.5 <= object_end { 0.2 } else { 0.6 };
        }
        (depth.repeat(5), image.repeat(5))
    }

    #[test]
    fn every_thread_count_moves_the_same_boundaries() {
        // Rows of objects fattened by 0-4 px, shifted row by row, so rows and columns both
        // have edges to move.
        let (w, h) = (40usize, 30usize);
        let (mut depth, mut image) = (vec![], vec![]);
        for y in 0..h {
            let (d, i) = scene(8.0 + (y % 7) as f32, (y % 5) as f32, y % 2 == 0);
            depth.extend_from_slice(&d[..w]);
            image.extend_from_slice(&i[..w]);
        }
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut d = depth.clone();
                let g = GuidedBoundaries::DEFAULT;
                let moved = sharpen_boundaries(&mut d, &image, w as u32, h as u32, &g).unwrap();
                let edges = crate::edges::DepthEdges::detect(
                    &d,
                    w as u32,
                    h as u32,
                    &EdgeRefineParams::DEFAULT,
                )
                .unwrap();
                (moved, d, edges)
            })
        };
        let one = on(1);
        assert!(one.0 > 10, "{} boundaries moved", one.0);
        assert_eq!(one, on(2));
        assert_eq!(one, on(3));
    }

    #[test]
    fn a_fattened_foreground_goes_back_to_its_silhouette_on_either_side() {
        for near_left in [true, false] {
            let (mut d, img) = scene(17.0, 3.0, near_left);
            let moved = sharpen_boundaries(&mut d, &img, 40, 5, &GuidedBoundaries::DEFAULT);
            assert_eq!(moved, Ok(5), "one boundary per row");
            let (want, _) = scene(17.0, 0.0, near_left);
            assert_eq!(d, want, "{near_left}");
        }
    }

    #[test]
    fn boundaries_out_of_reach_or_without_an_image_edge_stay() {
        let (d0, img) = scene(17.0, 3.0, true);
        let short = GuidedBoundaries {
            reach_px: 2.0,
            ..GuidedBoundaries::DEFAULT
        };
        let mut d = d0.clone();
        assert_eq!(sharpen_boundaries(&mut d, &img, 40, 5, &short), Ok(0));
        assert_eq!(d, d0);
        // An image without the silhouette (a flat object against a wall of its colour).
        let flat = vec![0.4; 200];
        let mut d = d0.clone();
        let p = GuidedBoundaries::DEFAULT;
        assert_eq!(sharpen_boundaries(&mut d, &flat, 40, 5, &p), Ok(0));
        assert_eq!(d, d0);
        // The silhouette on the far side of the depth edge (the estimator shrank the object):
        // not a fattening, left alone beyond a pixel.
        let (d0, _) = scene(14.0, 0.0, true);
        let mut d = d0.clone();
        assert_eq!(sharpen_boundaries(&mut d, &img, 40, 5, &p), Ok(0));
        assert_eq!(d, d0);
    }

    #[test]
    fn sizes_and_settings_are_checked() {
        let (mut d, img) = scene(17.0, 3.0, true);
        let p = GuidedBoundaries::DEFAULT;
        assert!(matches!(
            sharpen_boundaries(&mut d, &img[1..], 40, 5, &p),
            Err(GuidedError::Size { image: 199, .. })
        ));
        let bad = GuidedBoundaries {
            reach_px: f64::NAN,
            ..p
        };
        let e = sharpen_boundaries(&mut d, &img, 40, 5, &bad).unwrap_err();
        assert!(e.to_string().contains("reach_px"), "{e}");
    }

    #[test]
    fn luminance_is_brought_down_by_block_means() {
        let l: Vec<f32> = (0..16).map(|v| v as f32).collect();
        assert_eq!(downscale_luminance(&l, 4, 4, 2), vec![2.5, 4.5, 10.5, 12.5]);
        assert_eq!(downscale_luminance(&l, 4, 4, 1), l);
    }
}
