//! Dense camera depth, the network's second input. UniCalib runs a monocular estimator (MoGe)
//! on the image; here a [`CameraDepth`] is either an emulator of such an estimator built from
//! the simulator's ground-truth depth, or depth maps read from files, so a user can plug in any
//! real estimator's output (EXR, KITTI-style 16-bit PNG, or `.npy`).
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use unicalib_core::error::IoError;
use unicalib_core::hash::Rng;

/// A source of dense camera depth for frame `index` (planar metres, 0 = invalid).
pub trait CameraDepth {
    fn depth(&self, index: u32, width: u32, height: u32) -> Result<Vec<f32>, IoError>;
}

/// Error model of a monocular depth estimator, applied to ground-truth depth.
///
/// Defaults follow what is published for metric monocular estimators on KITTI-like street
/// scenes (Depth Anything v2 metric, MoGe, ZoeDepth: AbsRel about 0.05-0.07, delta<1.25 above
/// 0.95): a per-frame global scale error of 4% (1 sigma), a smooth low-frequency warp of up to
/// 3%, depth-proportional pixel noise of 1%, edges smeared over 2 pixels with flying pixels
/// between foreground and background, and no depth beyond 80 m or on the sky.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonoDepthErrorModel {
    /// Standard deviation of the per-frame multiplicative scale error.
    pub scale_sigma: f64,
    /// Amplitude of the smooth multiplicative warp (sum of a few random low-frequency waves).
    pub warp_amplitude: f64,
    /// Number of waves in the warp.
    pub warp_waves: u32,
    /// Standard deviation of per-pixel noise, as a fraction of depth.
    pub noise_rel_sigma: f64,
    /// Half-width in pixels of the band around depth edges that is blurred (flying pixels).
    pub edge_blur_px: u32,
    /// Relative depth jump between neighbours that counts as an edge.
    pub edge_threshold: f64,
    /// Depths beyond this are invalid (estimators saturate), metres.
    pub max_depth: f64,
    /// The pixel noise grows with depth: its sigma is `noise_rel_sigma * (1 + d / this)`,
    /// metres (0: the same at every depth).
    pub noise_growth_m: f64,
    /// Foreground fattening: at a depth jump the nearer surface spreads this many pixels over
    /// the farther one, as estimators' object boundaries bulge into the background.
    pub fatten_px: u32,
    /// Near structures at most this many pixels wide (poles, limbs, thin branches) are lost
    /// to what is behind them (a morphological opening of the inverse depth along rows); 0:
    /// kept.
    pub thin_lost_px: u32,
    /// Sky pixels within this many pixels of a surface take that surface's depth: the
    /// estimator's sky mask is not exact and surfaces bleed into it.
    pub sky_bleed_px: u32,
    /// The pixel noise is spatially correlated over this radius, pixels (a box-filtered white
    /// field rescaled to unit variance): a real estimator errs smoothly over a surface, not
    /// independently per pixel. 0: white.
    pub noise_correlation_px: u32,
    /// Far range compressed: depth d is underestimated by this fraction of d / max_depth
    /// (estimators squash the distance; 0: none).
    pub far_compression: f64,
}

impl Default for MonoDepthErrorModel {
    fn default() -> Self {
        MonoDepthErrorModel {
            scale_sigma: 0.04,
            warp_amplitude: 0.03,
            warp_waves: 4,
            noise_rel_sigma: 0.01,
            edge_blur_px: 2,
            edge_threshold: 0.1,
            max_depth: 80.0,
            noise_growth_m: 0.0,
            fatten_px: 0,
            thin_lost_px: 0,
            sky_bleed_px: 0,
            noise_correlation_px: 0,
            far_compression: 0.0,
        }
    }
}

impl MonoDepthErrorModel {
    /// No error at all: the estimate is the ground truth (cut at max_depth).
    pub fn perfect() -> Self {
        MonoDepthErrorModel {
            scale_sigma: 0.0,
            warp_amplitude: 0.0,
            warp_waves: 0,
            noise_rel_sigma: 0.0,
            edge_blur_px: 0,
            edge_threshold: 0.1,
            max_depth: f64::INFINITY,
            noise_growth_m: 0.0,
            fatten_px: 0,
            thin_lost_px: 0,
            sky_bleed_px: 0,
            noise_correlation_px: 0,
            far_compression: 0.0,
        }
    }

    /// The errors of a real monocular estimator beyond the default's gentle ones: a larger
    /// scale and warp error, noise that doubles by 40 m, foreground fattened by 3 px at depth
    /// jumps, structures up to 3 px wide lost, surfaces bleeding 3 px into the sky (what MoGe,
    /// Depth Anything V2 and Depth Pro show on street scenes; the default is what the bundled
    /// networks were trained on).
    pub fn realistic() -> Self {
        MonoDepthErrorModel {
            scale_sigma: 0.06,
            warp_amplitude: 0.05,
            noise_growth_m: 40.0,
            fatten_px: 3,
            thin_lost_px: 3,
            sky_bleed_px: 3,
            ..Self::default()
        }
    }

    /// An estimator anchored on Depth Anything (V1)'s metric model fine-tuned on KITTI and
    /// tested there (AbsRel 0.046, delta1 0.982): the easiest real case, in-domain.
    pub fn da1_kitti() -> Self {
        MonoDepthErrorModel {
            scale_sigma: 0.038,
            warp_amplitude: 0.03,
            noise_rel_sigma: 0.025,
            noise_growth_m: 40.0,
            noise_correlation_px: 8,
            far_compression: 0.05,
            fatten_px: 2,
            thin_lost_px: 3,
            sky_bleed_px: 3,
            ..Self::default()
        }
    }

    /// Anchored on Depth Anything (V1)'s metric model zero-shot on Virtual KITTI 2, a driving
    /// domain it was not tuned on (AbsRel 0.085, delta1 0.913).
    pub fn da1_zero_shot() -> Self {
        MonoDepthErrorModel {
            scale_sigma: 0.05,
            warp_amplitude: 0.08,
            noise_rel_sigma: 0.03,
            noise_growth_m: 30.0,
            noise_correlation_px: 8,
            far_compression: 0.3,
            fatten_px: 3,
            thin_lost_px: 3,
            sky_bleed_px: 3,
            ..Self::default()
        }
    }

    /// Anchored on ZoeDepth zero-shot on Virtual KITTI 2 (AbsRel 0.106, delta1 0.844).
    pub fn zoedepth_zero_shot() -> Self {
        MonoDepthErrorModel {
            scale_sigma: 0.055,
            warp_amplitude: 0.08,
            noise_rel_sigma: 0.04,
            noise_growth_m: 30.0,
            noise_correlation_px: 8,
            far_compression: 0.42,
            fatten_px: 4,
            thin_lost_px: 3,
            sky_bleed_px: 3,
            ..Self::default()
        }
    }

    /// Worse than any published figure on driving data: for stress tests.
    pub fn harsh() -> Self {
        MonoDepthErrorModel {
            scale_sigma: 0.15,
            warp_amplitude: 0.1,
            noise_rel_sigma: 0.05,
            noise_growth_m: 20.0,
            noise_correlation_px: 8,
            far_compression: 0.5,
            fatten_px: 5,
            thin_lost_px: 4,
            sky_bleed_px: 6,
            ..Self::default()
        }
    }

    /// The names [`Self::preset`] knows.
    pub const PRESETS: [&'static str; 7] = [
        "perfect",
        "default",
        "realistic",
        "da1-kitti",
        "da1-zero-shot",
        "zoedepth-zero-shot",
        "harsh",
    ];

    /// A preset by name (see [`Self::PRESETS`]).
    pub fn preset(name: &str) -> Option<Self> {
        Some(match name {
            "perfect" => Self::perfect(),
            "default" => Self::default(),
            "realistic" => Self::realistic(),
            "da1-kitti" => Self::da1_kitti(),
            "da1-zero-shot" => Self::da1_zero_shot(),
            "zoedepth-zero-shot" => Self::zoedepth_zero_shot(),
            "harsh" => Self::harsh(),
            _ => return None,
        })
    }

    /// Whether an estimator with this model reports depth `d` at all (positive, finite, not
    /// beyond `max_depth`); elsewhere its map holds 0.
    #[inline]
    pub fn reports(&self, d: f64) -> bool {
        d > 0.0 && d <= self.max_depth && d.is_finite()
    }

    /// A given estimator's map limited to what this model reports: a network trained on
    /// emulated depth never saw depth beyond `max_depth`, and such depth hurts it (measured:
    /// docs/log/2026-12-15.md, "Camera depth quality"), so a real estimator's map is cut the same way.
    pub fn cut(&self, depth: &mut [f32]) {
        for d in depth {
            if !self.reports(*d as f64) {
                *d = 0.0;
            }
        }
    }

    /// Applies the model to a ground-truth depth map; all draws come from (seed, frame).
    pub fn apply(&self, gt: &[f32], width: u32, height: u32, seed: u64, frame: u32) -> Vec<f32> {
        let (w, h) = (width as usize, height as usize);
        let mut rng = Rng::for_index(seed, 0x004D_30D3, frame as u64);
        let scale = 1.0 + self.scale_sigma * rng.normal();
        let waves: Vec<(f64, f64, f64, f64)> = (0..self.warp_waves)
            .map(|_| {
                let fx = rng.range(0.3, 2.0) / w as f64;
                let fy = rng.range(0.3, 2.0) / h as f64;
                let ph = rng.range(0.0, std::f64::consts::TAU);
                (fx, fy, ph, rng.range(-1.0, 1.0))
            })
            .collect();
        let norm = waves.iter().map(|w| w.3.abs()).sum::<f64>().max(1e-9);
        // What the estimator gets wrong about the scene's shape, before the smearing.
        let shaped = self.shape_errors(gt, w, h);
        let gt = &shaped[..];
        // Edge smearing: each pixel near a depth jump is replaced by the mean of its
        // neighbourhood, which mixes foreground and background (flying pixels).
        let mut src = gt.to_vec();
        if self.edge_blur_px > 0 {
            let r = self.edge_blur_px as isize;
            let is_edge = |x: usize, y: usize| -> bool {
                let d = gt[y * w + x];
                [(1isize, 0isize), (0, 1), (-1, 0), (0, -1)]
                    .iter()
                    .any(|&(dx, dy)| {
                        let (xx, yy) = (x as isize + dx, y as isize + dy);
                        if xx < 0 || yy < 0 || xx >= w as isize || yy >= h as isize {
                            return false;
                        }
                        let e = gt[yy as usize * w + xx as usize];
                        (d > 0.0) != (e > 0.0)
                            || (d - e).abs() as f64
                                > self.edge_threshold * d.min(e).max(1e-3) as f64
                    })
            };
            let edge: Vec<f32> = (0..w * h)
                .into_par_iter()
                .map(|i| if is_edge(i % w, i / w) { 1.0 } else { 0.0 })
                .collect();
            // Within r of an edge pixel (a square): a separable max of the edge map.
            let near_edge = square_pick(&edge, w, h, r as usize, 0.0, f32::max);
            src.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
                for (x, v) in row.iter_mut().enumerate() {
                    if near_edge[y * w + x] == 0.0 || gt[y * w + x] <= 0.0 {
                        continue;
                    }
                    let (mut s, mut n) = (0.0f64, 0.0f64);
                    for v in window(gt, w, h, x, y, r).filter(|&v| v > 0.0) {
                        s += v as f64;
                        n += 1.0;
                    }
                    *v = (s / n) as f32;
                }
            });
        }
        let field =
            (self.noise_correlation_px > 0).then(|| self.correlated_noise(w, h, seed, frame));
        let mut out = vec![0.0f32; w * h];
        // Rows in parallel: every pixel's value depends on its own inputs only.
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let d = src[y * w + x] as f64;
                if !self.reports(d) {
                    continue;
                }
                let warp: f64 = waves
                    .iter()
                    .map(|&(fx, fy, ph, a)| {
                        a * (std::f64::consts::TAU * (fx * x as f64 + fy * y as f64) + ph).cos()
                    })
                    .sum::<f64>()
                    / norm;
                let z = match &field {
                    Some(f) => f[y * w + x] as f64,
                    None => Self::pixel_normal(seed, frame, y * w + x),
                };
                let growth = match self.noise_growth_m > 0.0 {
                    true => 1.0 + d / self.noise_growth_m,
                    false => 1.0,
                };
                let noise = self.noise_rel_sigma * growth * z;
                let squash = match self.far_compression > 0.0 && self.max_depth.is_finite() {
                    true => 1.0 - self.far_compression * (d / self.max_depth).min(1.0),
                    false => 1.0,
                };
                let v = d * scale * squash * (1.0 + self.warp_amplitude * warp) * (1.0 + noise);
                *o = v.max(0.0) as f32;
            }
        });
        out
    }
}

impl MonoDepthErrorModel {
    /// The white noise draw of pixel i.
    fn pixel_normal(seed: u64, frame: u32, i: usize) -> f64 {
        Rng::for_index(seed ^ 0x006E_015E, frame as u64, i as u64).normal()
    }

    /// The pixels' white draws box-filtered over `noise_correlation_px` (rows, then columns)
    /// and rescaled to unit variance.
    fn correlated_noise(&self, w: usize, h: usize, seed: u64, frame: u32) -> Vec<f32> {
        let r = self.noise_correlation_px as usize;
        let white: Vec<f32> = (0..w * h)
            .into_par_iter()
            .map(|i| Self::pixel_normal(seed, frame, i) as f32)
            .collect();
        // Divided by sqrt(count), a sum of unit-variance draws keeps unit variance.
        let blur = |src: &[f32], along_rows: bool| {
            along_lines(src, w, h, r, along_rows, |values, n| {
                values.sum::<f32>() / (n as f32).sqrt()
            })
        };
        let rows = blur(&white, true);
        blur(&rows, false)
    }

    /// Thin structures lost, then sky bleed, then foreground fattening, on ground truth of
    /// `w` x `h` (0 = sky); the identity when all three are off.
    fn shape_errors(&self, gt: &[f32], w: usize, h: usize) -> Vec<f32> {
        let mut d = gt.to_vec();
        if self.thin_lost_px > 0 {
            // Opening of the inverse depth along rows: peaks (near things) narrower than the
            // window go, wider ones keep their extent; the sky (0) counts as infinitely far.
            let k = self.thin_lost_px as usize + 1;
            let inv: Vec<f32> = d
                .iter()
                .map(|&v| if v > 0.0 { 1.0 / v } else { 0.0 })
                .collect();
            let opened = row_window(&row_window(&inv, w, h, k, f32::min), w, h, k, f32::max);
            for (v, (&o, &i)) in d.iter_mut().zip(opened.iter().zip(&inv)) {
                if o < i {
                    *v = if o > 0.0 { 1.0 / o } else { 0.0 };
                }
            }
        }
        if self.sky_bleed_px > 0 {
            // A sky pixel near a surface takes the farthest depth around it (0 if none).
            let surfaces: Vec<f32> = d.iter().map(|&v| if v > 0.0 { v } else { 0.0 }).collect();
            let far = square_pick(&surfaces, w, h, self.sky_bleed_px as usize, 0.0, f32::max);
            for (v, &f) in d.iter_mut().zip(&far) {
                if v.is_nan() || *v <= 0.0 {
                    *v = f;
                }
            }
        }
        if self.fatten_px > 0 {
            // A pixel within reach of a nearer surface across a jump takes that surface's
            // depth.
            let jump = self.edge_threshold as f32;
            let inf = f32::INFINITY;
            let surfaces: Vec<f32> = d.iter().map(|&v| if v > 0.0 { v } else { inf }).collect();
            let nearest = square_pick(&surfaces, w, h, self.fatten_px as usize, inf, f32::min);
            for (v, &near) in d.iter_mut().zip(&nearest) {
                let here = *v;
                if near.is_finite() && (here <= 0.0 || here > near * (1.0 + jump)) {
                    *v = near;
                }
            }
        }
        d
    }
}

/// The values within `r` pixels (a square) of pixel (x, y), inside the image.
fn window(
    d: &[f32],
    w: usize,
    h: usize,
    x: usize,
    y: usize,
    r: isize,
) -> impl Iterator<Item = f32> + '_ {
    (-r..=r).flat_map(move |dy| {
        (-r..=r).filter_map(move |dx| {
            let (xx, yy) = (x as isize + dx, y as isize + dy);
            (xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h)
                .then(|| d[yy as usize * w + xx as usize])
        })
    })
}

/// `pick` (min or max) over the square of radius `r` around each pixel, inside the image:
/// along rows, then along columns (exact for min and max); `empty` is the fold's start.
fn square_pick(
    d: &[f32],
    w: usize,
    h: usize,
    r: usize,
    empty: f32,
    pick: fn(f32, f32) -> f32,
) -> Vec<f32> {
    let pass = |src: &[f32], along_rows: bool| {
        along_lines(src, w, h, r, along_rows, |values, _| {
            values.fold(empty, pick)
        })
    };
    pass(&pass(d, true), false)
}

/// Each pixel of a `w` x `h` map reduced from the values within `r` of it along its row
/// (`along_rows`) or its column, inside the image, in order along the line; `reduce` also gets
/// their count. Output rows in parallel: the same digits at any thread count.
fn along_lines(
    src: &[f32],
    w: usize,
    h: usize,
    r: usize,
    along_rows: bool,
    reduce: impl Fn(&mut dyn Iterator<Item = f32>, usize) -> f32 + Sync,
) -> Vec<f32> {
    let mut out = vec![0f32; src.len()];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let (i, n) = if along_rows { (x, w) } else { (y, h) };
            let (lo, hi) = (i.saturating_sub(r), (i + r).min(n - 1));
            let mut values = (lo..=hi).map(|k| match along_rows {
                true => src[y * w + k],
                false => src[k * w + x],
            });
            *o = reduce(&mut values, hi - lo + 1);
        }
    });
    out
}

/// A sliding `pick` (min or max) over `k` pixels of each row, the window starting at the
/// pixel for the first pass and ending at it for the second, so that min then max is an
/// opening.
fn row_window(d: &[f32], w: usize, h: usize, k: usize, pick: fn(f32, f32) -> f32) -> Vec<f32> {
    let mut out = vec![0.0; d.len()];
    let forward = pick(0.0, 1.0) == 0.0;
    for y in 0..h {
        let row = &d[y * w..(y + 1) * w];
        for x in 0..w {
            let (a, b) = match forward {
                true => (x, (x + k).min(w)),
                false => (x.saturating_sub(k - 1), x + 1),
            };
            out[y * w + x] = row[a..b].iter().copied().reduce(pick).unwrap_or(row[x]);
        }
    }
    out
}

/// The emulated estimator over a rendered sequence's ground-truth depth (`depth_2/*.exr`).
pub struct EmulatedMonoDepth {
    pub gt_dir: PathBuf,
    pub model: MonoDepthErrorModel,
    pub seed: u64,
}

impl CameraDepth for EmulatedMonoDepth {
    fn depth(&self, index: u32, width: u32, height: u32) -> Result<Vec<f32>, IoError> {
        let path = self.gt_dir.join(format!("{index:06}.exr"));
        let (w, h, gt) = unicalib_core::io::images::read_depth_exr(&path)?;
        check_size(&path, (w, h), (width, height))?;
        Ok(self.model.apply(&gt, w, h, self.seed, index))
    }
}

/// Depth maps from files named `NNNNNN.<ext>` in a folder: `.exr` (metres), `.png` (16-bit,
/// metres x 256, KITTI depth-completion style), or `.npy` (2-D float32/float64, metres).
pub struct DepthFiles {
    pub dir: PathBuf,
    pub extension: String,
}

impl CameraDepth for DepthFiles {
    fn depth(&self, index: u32, width: u32, height: u32) -> Result<Vec<f32>, IoError> {
        let path = self.dir.join(format!("{index:06}.{}", self.extension));
        let (w, h, d) = read_depth_file(&path)?;
        check_size(&path, (w, h), (width, height))?;
        Ok(d)
    }
}

/// A depth map read from `path` must have the size its frame has: an error naming both.
pub fn check_size(path: &Path, got: (u32, u32), want: (u32, u32)) -> Result<(), IoError> {
    if got != want {
        return Err(IoError::format(
            path,
            format!(
                "depth map is {}x{}, the image is {}x{}",
                got.0, got.1, want.0, want.1
            ),
        ));
    }
    Ok(())
}

/// Reads a depth map by extension (see [`DepthFiles`]).
pub fn read_depth_file(path: &Path) -> Result<(u32, u32, Vec<f32>), IoError> {
    match path.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "exr" => unicalib_core::io::images::read_depth_exr(path),
        "png" => {
            let (w, h, v) = unicalib_core::io::images::read_u16_png(path)?;
            Ok((w, h, v.iter().map(|&x| x as f32 / 256.0).collect()))
        }
        "npy" => read_npy_2d(path),
        other => Err(IoError::format(
            path,
            format!("unknown depth file type {other:?} (exr, png, npy)"),
        )),
    }
}

/// Minimal `.npy` reader for 2-D little-endian float32 / float64 arrays in C order.
pub fn read_npy_2d(path: &Path) -> Result<(u32, u32, Vec<f32>), IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    let bad = |r: &str| IoError::format(path, format!("not a supported .npy file: {r}"));
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("missing magic"));
    }
    let (hlen, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
            12,
        ),
        _ => return Err(bad("unknown version")),
    };
    let header = std::str::from_utf8(
        bytes
            .get(start..start + hlen)
            .ok_or_else(|| bad("short header"))?,
    )
    .map_err(|_| bad("header not UTF-8"))?;
    let size = if header.contains("'<f4'") {
        4
    } else if header.contains("'<f8'") {
        8
    } else {
        return Err(bad("dtype must be <f4 or <f8"));
    };
    if header.contains("'fortran_order': True") {
        return Err(bad("Fortran order"));
    }
    let shape = header
        .split("'shape':")
        .nth(1)
        .and_then(|s| s.split('(').nth(1))
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("no shape"))?;
    let dims: Vec<usize> = shape
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    if dims.len() != 2 {
        return Err(bad("array is not 2-D"));
    }
    let (h, w) = (dims[0], dims[1]);
    // The shape comes from the file: checked, so that a product that wraps is not taken for
    // a small image.
    let (Ok(w32), Ok(h32)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(bad(&format!("shape ({h}, {w}) is too large for an image")));
    };
    let want = (w.checked_mul(h))
        .and_then(|n| n.checked_mul(size))
        .ok_or_else(|| bad(&format!("shape ({h}, {w}) is too large for an image")))?;
    let data = &bytes[start + hlen..];
    if data.len() != want {
        return Err(bad(&format!(
            "{} data bytes for shape ({h}, {w})",
            data.len()
        )));
    }
    let v = if size == 4 {
        data.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    } else {
        data.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32)
            .collect()
    };
    Ok((w32, h32, v))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A street-like map: a far background, sky rows on top, near boxes of 1-9 px width
    /// (some thinner than the opening), seeded.
    fn boxes(w: usize, h: usize, seed: u64) -> Vec<f32> {
        let mut rng = Rng::for_index(seed, 1, 2);
        let mut d: Vec<f32> = (0..w * h)
            .map(|i| {
                if i / w < h / 5 {
                    0.0
                } else {
                    30.0 + (i % w) as f32 * 0.01
                }
            })
            .collect();
        for _ in 0..25 {
            let (x0, y0) = (rng.below(w as u64) as usize, rng.below(h as u64) as usize);
            let (bw, bh) = (1 + rng.below(9) as usize, 2 + rng.below(12) as usize);
            let z = rng.range(3.0, 25.0) as f32;
            for y in y0..(y0 + bh).min(h) {
                for x in x0..(x0 + bw).min(w) {
                    d[y * w + x] = z;
                }
            }
        }
        d
    }

    #[test]
    fn separable_windows_equal_the_square_and_every_thread_count_gives_the_same_map() {
        let (w, h) = (97usize, 41usize);
        let d = boxes(w, h, 3);
        for r in [1usize, 3, 5] {
            for (empty, pick) in [
                (f32::INFINITY, f32::min as fn(f32, f32) -> f32),
                (0.0, f32::max),
            ] {
                let fast = square_pick(&d, w, h, r, empty, pick);
                for y in 0..h {
                    for x in 0..w {
                        let slow = window(&d, w, h, x, y, r as isize).fold(empty, pick);
                        assert_eq!(fast[y * w + x], slow, "r {r} at ({x}, {y})");
                    }
                }
            }
        }
        // Every preset's map is the same on 1, 2 and 3 threads.
        for name in MonoDepthErrorModel::PRESETS {
            let m = MonoDepthErrorModel::preset(name).unwrap();
            let on = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| m.apply(&d, w as u32, h as u32, 11, 4))
            };
            let one = on(1);
            assert!(one.iter().any(|&v| v > 0.0), "{name}");
            assert_eq!(one, on(2), "{name}");
            assert_eq!(one, on(3), "{name}");
        }
    }
    #[test]
    fn perfect_model_is_identity_and_default_has_bounded_error() {
        let (w, h) = (40u32, 20u32);
        let gt: Vec<f32> = (0..w * h)
            .map(|i| {
                if i < 40 {
                    0.0
                } else {
                    5.0 + (i % 40) as f32 * 0.5
                }
            })
            .collect();
        assert_eq!(MonoDepthErrorModel::perfect().apply(&gt, w, h, 1, 0), gt);
        let est = MonoDepthErrorModel::default().apply(&gt, w, h, 1, 0);
        let rel: Vec<f64> = gt
            .iter()
            .zip(&est)
            .filter(|(g, _)| **g > 0.0)
            .map(|(g, e)| ((e - g) / g).abs() as f64)
            .collect();
        let mean = rel.iter().sum::<f64>() / rel.len() as f64;
        assert!(mean > 0.001 && mean < 0.3, "mean relative error {mean}");
        assert!(est[..40].iter().all(|&d| d == 0.0), "sky stays invalid");
        // Deterministic per (seed, frame).
        assert_eq!(est, MonoDepthErrorModel::default().apply(&gt, w, h, 1, 0));
        assert_ne!(est, MonoDepthErrorModel::default().apply(&gt, w, h, 1, 1));
    }

    #[test]
    fn a_given_map_is_cut_where_the_emulated_estimator_reports_nothing() {
        let m = MonoDepthErrorModel::default();
        let mut d = vec![5.0, 80.0, 80.5, 300.0, 0.0, -1.0, f32::NAN, f32::INFINITY];
        m.cut(&mut d);
        assert_eq!(d, vec![5.0, 80.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        // The emulated estimator drops the same pixels (no edge smear, so each pixel is its own).
        let m = MonoDepthErrorModel {
            edge_blur_px: 0,
            ..m
        };
        let gt = [5.0, 80.0, 80.5, 300.0];
        let e = m.apply(&gt, 4, 1, 3, 0);
        assert!(
            e[0] > 0.0 && e[1] > 0.0 && e[2] == 0.0 && e[3] == 0.0,
            "{e:?}"
        );
    }

    /// The shape errors on an analytic scene: a wall at 20 m, a 2 px pole and a 10 px box at
    /// 5 m in front of it, sky above row 5.
    #[test]
    fn thin_things_are_lost_foreground_fattens_and_surfaces_bleed_into_the_sky() {
        let (w, h) = (40usize, 12usize);
        let mut gt = vec![20.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let v = &mut gt[y * w + x];
                if y < 5 {
                    *v = 0.0;
                } else if (5..7).contains(&x) || (20..30).contains(&x) {
                    *v = 5.0;
                }
            }
        }
        let at = |d: &[f32], x: usize, y: usize| d[y * w + x];
        let apply = |m: MonoDepthErrorModel| m.apply(&gt, w as u32, h as u32, 1, 0);
        let base = MonoDepthErrorModel::perfect();
        let same = apply(base.clone());
        assert_eq!(same, gt, "all off: the ground truth");
        let thin = apply(MonoDepthErrorModel {
            thin_lost_px: 3,
            ..base.clone()
        });
        assert_eq!(
            (at(&thin, 5, 8), at(&thin, 6, 8)),
            (20.0, 20.0),
            "the pole is lost"
        );
        assert_eq!(at(&thin, 20, 8), 5.0, "the box stays");
        let fat = apply(MonoDepthErrorModel {
            fatten_px: 3,
            ..base.clone()
        });
        assert_eq!(
            (at(&fat, 17, 8), at(&fat, 16, 8)),
            (5.0, 20.0),
            "3 px wider"
        );
        assert_eq!(at(&fat, 32, 8), 5.0);
        let bleed = apply(MonoDepthErrorModel {
            sky_bleed_px: 3,
            ..base
        });
        assert_eq!(
            (at(&bleed, 35, 2), at(&bleed, 35, 1)),
            (20.0, 0.0),
            "3 rows into the sky"
        );
        // The default model has none of them: the networks were trained on it.
        let d = MonoDepthErrorModel::default();
        assert_eq!((d.fatten_px, d.thin_lost_px, d.sky_bleed_px), (0, 0, 0));
        assert_eq!(d.noise_growth_m, 0.0);
    }

    /// An `.npy` of `h` x `w` (as its header says) holding `data`.
    fn npy(h: usize, w: usize, data: &[f32]) -> Vec<u8> {
        let header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
        let mut hdr = header.into_bytes();
        while (10 + hdr.len() + 1) % 64 != 0 {
            hdr.push(b' ');
        }
        hdr.push(b'\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend((hdr.len() as u16).to_le_bytes());
        bytes.extend(hdr);
        bytes.extend(data.iter().flat_map(|v| v.to_le_bytes()));
        bytes
    }

    /// A shape whose byte count wraps around to a real image's is refused, not read as that
    /// image (376 x (1241 + 2^59) x 4 bytes is 376 x 1241 x 4 modulo 2^64).
    #[test]
    fn an_npy_shape_that_overflows_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("000000.npy");
        let data = vec![1.0f32; 376 * 1241];
        std::fs::write(&p, npy(376, 1241 + (1 << 59), &data)).unwrap();
        let e = read_npy_2d(&p).unwrap_err().to_string();
        assert!(e.contains("too large"), "{e}");
        std::fs::write(&p, npy(376, 1241, &data)).unwrap();
        assert_eq!(read_npy_2d(&p).unwrap().0, 1241);
    }

    #[test]
    fn npy_and_png16_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (5usize, 3usize);
        let vals: Vec<f32> = (0..w * h).map(|i| i as f32 * 1.25).collect();
        let bytes = npy(h, w, &vals);
        let p = dir.path().join("000000.npy");
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(
            read_depth_file(&p).unwrap(),
            (w as u32, h as u32, vals.clone())
        );
        std::fs::write(&p, &bytes[..bytes.len() - 4]).unwrap();
        assert!(read_depth_file(&p).is_err());
        let q = dir.path().join("000000.png");
        unicalib_core::io::images::write_depth_png16(&q, w as u32, h as u32, &vals).unwrap();
        let (_, _, back) = read_depth_file(&q).unwrap();
        for (a, b) in vals.iter().zip(&back) {
            assert!((a - b).abs() <= 0.5 / 256.0);
        }
        let files = DepthFiles {
            dir: dir.path().into(),
            extension: "png".into(),
        };
        assert!(files.depth(0, 7, 3).is_err(), "wrong size is an error");
    }
}

/// A real estimator's published figures that a preset is anchored on.
#[derive(Clone, Copy, Debug)]
pub struct EstimatorTarget {
    pub preset: &'static str,
    pub abs_rel: f64,
    pub delta1: f64,
    /// Where the figures come from.
    pub source: &'static str,
}

/// The anchored presets' targets (metric, no alignment), each from its model's publication.
pub const ESTIMATOR_TARGETS: [EstimatorTarget; 3] = [
    EstimatorTarget {
        preset: "da1-kitti",
        abs_rel: 0.046,
        delta1: 0.982,
        source:
            "Depth Anything V1 metric, fine-tuned and tested on KITTI (its metric_depth README)",
    },
    EstimatorTarget {
        preset: "da1-zero-shot",
        abs_rel: 0.085,
        delta1: 0.913,
        source: "Depth Anything V1 metric, zero-shot on Virtual KITTI 2 (its metric_depth README)",
    },
    EstimatorTarget {
        preset: "zoedepth-zero-shot",
        abs_rel: 0.106,
        delta1: 0.844,
        source: "ZoeDepth, zero-shot on Virtual KITTI 2 (Depth Anything's metric_depth README)",
    },
];
