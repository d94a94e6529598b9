//! What a camera's images look like, as numbers: the statistics that tell a real camera's
//! frames from rendered ones (saturation, the tone distribution, colour balance, sensor noise,
//! texture). `unicalib camera compare A B` prints them side by side for any two datasets, as
//! `lidar compare` does for the sweeps.
//!
//! Grey is the mean of the three 8-bit channels as stored (gamma-encoded). Each statistic is
//! measured per frame; a set of frames gives the median over frames with the least and most.
use crate::lidar_stats::{median, quantile};
use std::collections::HashSet;
use std::path::Path;
use unicalib_core::error::IoError;
use unicalib_core::io::frame::Layout;
use unicalib_core::io::images::read_rgb_png;

/// One frame's statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct FrameImageStats {
    /// Share of pixels with a channel at 255 (blown out: the sky on a bright day).
    pub saturated_share: f64,
    /// Share of pixels with every channel at most 2 (crushed to black).
    pub black_share: f64,
    pub grey_mean: f64,
    pub grey_p05: f64,
    pub grey_p95: f64,
    /// Distinct RGB triples: a few thousand for flat shading, 10^5 with noise and texture.
    pub distinct_colours: f64,
    /// Median |4-neighbour Laplacian| of the grey image: noise and fine texture together.
    pub laplacian_median: f64,
    /// The sensor noise's standard deviation in grey levels: Immerkaer's 3x3 operator (blind
    /// to planes and linear ramps), robustly (1.4826 x its median / 6), over pixels whose 3x3
    /// neighbourhood is neither saturated nor black, so that texture and clipping do not
    /// count as noise.
    pub noise_sigma: f64,
    /// Median Sobel gradient magnitude of the grey image (grey levels per pixel / 8).
    pub gradient_median: f64,
    /// Share of pixels whose Sobel magnitude exceeds 32: edges and strong texture.
    pub edge_share: f64,
    /// Mean HSV saturation (max - min) / max of the pixels that are not black.
    pub colour_saturation: f64,
    /// Mean red and blue over mean green: the white balance.
    pub red_over_green: f64,
    pub blue_over_green: f64,
}

/// Measures one frame. Frames smaller than 3x3 give zeros for the neighbourhood statistics.
///
/// # Panics
/// If `rgb` does not hold `width` x `height` pixels (the readers return matching sizes).
pub fn frame_image_stats(width: u32, height: u32, rgb: &[[u8; 3]]) -> FrameImageStats {
    let (w, h) = (width as usize, height as usize);
    assert_eq!(
        rgb.len(),
        w * h,
        "an image of {w}x{h} needs {} pixels",
        w * h
    );
    let n = rgb.len().max(1) as f64;
    let grey: Vec<f64> = rgb
        .iter()
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
        .collect();
    let saturated: Vec<bool> = rgb.iter().map(|p| p.contains(&255)).collect();
    let black: Vec<bool> = rgb.iter().map(|p| p.iter().all(|&c| c <= 2)).collect();
    let mut s = FrameImageStats {
        saturated_share: saturated.iter().filter(|&&b| b).count() as f64 / n,
        black_share: black.iter().filter(|&&b| b).count() as f64 / n,
        grey_mean: grey.iter().sum::<f64>() / n,
        distinct_colours: rgb.iter().copied().collect::<HashSet<_>>().len() as f64,
        ..Default::default()
    };
    let mut sorted = grey.clone();
    s.grey_p05 = quantile(&mut sorted, 0.05).unwrap_or(0.0);
    s.grey_p95 = quantile(&mut sorted, 0.95).unwrap_or(0.0);
    let sum = |c: usize| rgb.iter().map(|p| p[c] as f64).sum::<f64>();
    let green = sum(1).max(1.0);
    s.red_over_green = sum(0) / green;
    s.blue_over_green = sum(2) / green;
    let (mut sat_sum, mut sat_n) = (0.0, 0usize);
    for (p, &b) in rgb.iter().zip(&black) {
        if !b {
            let (mx, mn) = (*p.iter().max().unwrap(), *p.iter().min().unwrap());
            sat_sum += (mx - mn) as f64 / mx.max(1) as f64;
            sat_n += 1;
        }
    }
    s.colour_saturation = sat_sum / sat_n.max(1) as f64;
    if w < 3 || h < 3 {
        return s;
    }
    let g = |x: usize, y: usize| grey[y * w + x];
    let (mut lap, mut noise, mut grad) = (vec![], vec![], vec![]);
    let mut edges = 0usize;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            lap.push((4.0 * g(x, y) - g(x - 1, y) - g(x + 1, y) - g(x, y - 1) - g(x, y + 1)).abs());
            let gx = g(x + 1, y - 1) + 2.0 * g(x + 1, y) + g(x + 1, y + 1)
                - g(x - 1, y - 1)
                - 2.0 * g(x - 1, y)
                - g(x - 1, y + 1);
            let gy = g(x - 1, y + 1) + 2.0 * g(x, y + 1) + g(x + 1, y + 1)
                - g(x - 1, y - 1)
                - 2.0 * g(x, y - 1)
                - g(x + 1, y - 1);
            let m = (gx * gx + gy * gy).sqrt() / 8.0;
            grad.push(m);
            edges += (m * 8.0 > 32.0) as usize;
            let clipped = (y - 1..=y + 1)
                .any(|yy| (x - 1..=x + 1).any(|xx| saturated[yy * w + xx] || black[yy * w + xx]));
            if !clipped {
                let corners = g(x - 1, y - 1) + g(x + 1, y - 1) + g(x - 1, y + 1) + g(x + 1, y + 1);
                let cross = g(x - 1, y) + g(x + 1, y) + g(x, y - 1) + g(x, y + 1);
                noise.push((corners - 2.0 * cross + 4.0 * g(x, y)).abs());
            }
        }
    }
    let mid = |v: &mut Vec<f64>| median(v).unwrap_or(0.0);
    s.laplacian_median = mid(&mut lap);
    s.noise_sigma = 1.4826 * mid(&mut noise) / 6.0;
    s.gradient_median = mid(&mut grad);
    s.edge_share = edges as f64 / ((w - 2) * (h - 2)) as f64;
    s
}

/// A statistic over frames: the median with the least and the most.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Spread {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    fn of(mut v: Vec<f64>) -> Spread {
        if v.is_empty() {
            return Spread::default();
        }
        v.sort_by(f64::total_cmp);
        let m = v.len() / 2;
        let median = if v.len() % 2 == 1 {
            v[m]
        } else {
            0.5 * (v[m - 1] + v[m])
        };
        Spread {
            median,
            min: v[0],
            max: v[v.len() - 1],
        }
    }
}

/// A set of frames' statistics, each a [`Spread`] over the frames.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ImageStats {
    pub frames: usize,
    pub width: Spread,
    pub height: Spread,
    pub per_frame: Vec<FrameImageStats>,
}

/// The rows of the comparison table: (name, how to read one frame's value, decimals).
type Row = (&'static str, fn(&FrameImageStats) -> f64, usize);
const ROWS: [Row; 13] = [
    ("pixels with a channel at 255", |s| s.saturated_share, 3),
    ("pixels at black (every channel <= 2)", |s| s.black_share, 4),
    ("grey mean", |s| s.grey_mean, 1),
    ("grey 5th percentile", |s| s.grey_p05, 1),
    ("grey 95th percentile", |s| s.grey_p95, 1),
    ("distinct colours", |s| s.distinct_colours, 0),
    ("median abs Laplacian of grey", |s| s.laplacian_median, 2),
    (
        "noise sigma (Immerkaer, robust), grey levels",
        |s| s.noise_sigma,
        2,
    ),
    ("median Sobel magnitude / 8", |s| s.gradient_median, 2),
    ("pixels with Sobel magnitude > 32", |s| s.edge_share, 3),
    ("mean HSV saturation", |s| s.colour_saturation, 3),
    ("mean red / mean green", |s| s.red_over_green, 3),
    ("mean blue / mean green", |s| s.blue_over_green, 3),
];

impl ImageStats {
    /// One statistic over the frames.
    pub fn spread(&self, of: fn(&FrameImageStats) -> f64) -> Spread {
        Spread::of(self.per_frame.iter().map(of).collect())
    }
}

/// Reads the images of frames 0, 1, ... of `root` in `layout` until one is missing (at most
/// `max_frames`, every `stride`-th) and measures them.
pub fn image_stats(
    root: &Path,
    layout: Layout,
    max_frames: u32,
    stride: u32,
) -> Result<ImageStats, IoError> {
    let count = layout.frame_count(root, None, max_frames.saturating_mul(stride.max(1)));
    if count == 0 {
        return Err(IoError::format(
            layout.image_path(root, 0, None),
            "no image (is the layout right?)",
        ));
    }
    let (mut per_frame, mut widths, mut heights) = (vec![], vec![], vec![]);
    for index in (0..count).step_by(stride.max(1) as usize) {
        let (w, h, rgb) = read_rgb_png(&layout.image_path(root, index, None))?;
        per_frame.push(frame_image_stats(w, h, &rgb));
        widths.push(w as f64);
        heights.push(h as f64);
    }
    Ok(ImageStats {
        frames: per_frame.len(),
        width: Spread::of(widths),
        height: Spread::of(heights),
        per_frame,
    })
}

/// The comparison table: (statistic, A as "median (min-max)", B likewise, B's median / A's).
pub fn compare_rows(a: &ImageStats, b: &ImageStats) -> Vec<(String, String, String, Option<f64>)> {
    let cell = |s: Spread, d: usize| format!("{:.d$} ({:.d$}-{:.d$})", s.median, s.min, s.max);
    ROWS.iter()
        .map(|&(name, of, d)| {
            let (x, y) = (a.spread(of), b.spread(of));
            let ratio = (x.median.abs() > 1e-12).then(|| y.median / x.median);
            (name.to_string(), cell(x, d), cell(y, d), ratio)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat grey image with seeded Gaussian noise of a known sigma: the noise estimate
    /// recovers it, a linear ramp adds nothing to it, and the Laplacian of a flat image is 0.
    #[test]
    fn the_noise_estimate_recovers_a_known_sigma_and_ignores_ramps() {
        let (w, h) = (200u32, 150u32);
        let mut rng = unicalib_core::hash::Rng::new(7);
        for sigma in [2.0f64, 5.0] {
            let rgb: Vec<[u8; 3]> = (0..w * h)
                .map(|i| {
                    let ramp = 60.0 + 0.4 * (i % w) as f64 + 0.2 * (i / w) as f64;
                    let n = rng.normal();
                    let v = (ramp + sigma * n).round().clamp(0.0, 255.0) as u8;
                    [v, v, v]
                })
                .collect();
            let s = frame_image_stats(w, h, &rgb);
            assert!(
                (s.noise_sigma - sigma).abs() < 0.1 * sigma,
                "{} vs {sigma}",
                s.noise_sigma
            );
        }
        let flat = vec![[100u8, 100, 100]; (w * h) as usize];
        let s = frame_image_stats(w, h, &flat);
        assert_eq!(
            (s.noise_sigma, s.laplacian_median, s.edge_share),
            (0.0, 0.0, 0.0)
        );
        assert_eq!((s.distinct_colours, s.colour_saturation), (1.0, 0.0));
    }

    /// Saturated and black pixels are counted exactly, and the white balance of a tinted
    /// image is its tint.
    #[test]
    fn clipping_shares_and_white_balance_are_exact() {
        let (w, h) = (10u32, 10u32);
        let mut rgb = vec![[100u8, 50, 150]; 100];
        rgb[..7].fill([255, 200, 100]);
        rgb[7..10].fill([0, 1, 2]);
        let s = frame_image_stats(w, h, &rgb);
        assert!((s.saturated_share - 0.07).abs() < 1e-12);
        assert!((s.black_share - 0.03).abs() < 1e-12);
        let (r, g, b) = (
            7.0 * 255.0 + 9000.0,
            7.0 * 200.0 + 3.0 + 4500.0,
            700.0 + 6.0 + 13500.0,
        );
        assert!((s.red_over_green - r / g).abs() < 1e-12);
        assert!((s.blue_over_green - b / g).abs() < 1e-12);
        assert_eq!(s.distinct_colours, 3.0);
    }
}
