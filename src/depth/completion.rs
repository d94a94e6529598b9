//! IP-Basic depth completion (Ku, Harakeh and Waslander, 2018): classical morphology that turns
//! a sparse LiDAR depth map into a dense one. Both of its variants, `fill_in_fast` and
//! `fill_in_multiscale`, with our own kernels: separable rectangle max/min, crosses and the
//! 5x5 diamond as Minkowski sums of lines, a 5x5 median as a pruned sorting network evaluated
//! on 8 pixels at once, Gaussian and bilateral blurs.
//!
//! As in IP-Basic, depths are inverted (d -> max_depth - d) before dilation so that near
//! surfaces win over far ones, and inverted back at the end; 0 marks "no depth".
use serde::{Deserialize, Serialize};

/// A single-channel f32 image, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl DepthImage {
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), width * height, "pixel count matches the size");
        DepthImage { width, height, data }
    }
}

/// The structuring element of the first dilation in `fill_in_fast`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kernel {
    /// 5x5 diamond (IP-Basic's default).
    Diamond5,
    /// k x k square.
    Full(usize),
    /// Cross with arms of length k / 2.
    Cross(usize),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Blur {
    None,
    /// 5x5 Gaussian on valid pixels.
    Gaussian,
    /// 5-pixel bilateral filter (IP-Basic's sigma_color 1.5 / 0.5, sigma_space 2.0).
    Bilateral,
}

/// Options of `fill_in_fast`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FastOptions {
    /// Depths are inverted against this value (metres).
    pub max_depth: f32,
    pub kernel: Kernel,
    /// Extend the topmost depth of each column to the top of the image, then fill with a
    /// 31x31 dilation.
    pub extrapolate: bool,
    pub blur: Blur,
}

impl FastOptions {
    /// IP-Basic's published defaults: diamond kernel, no extrapolation, bilateral blur.
    pub const fn ip_basic() -> Self {
        FastOptions {
            max_depth: 100.0,
            kernel: Kernel::Diamond5,
            extrapolate: false,
            blur: Blur::Bilateral,
        }
    }
    /// IP-Basic's timed configuration (11 ms in its paper): extrapolation and Gaussian blur.
    pub const fn ip_basic_timed() -> Self {
        FastOptions {
            extrapolate: true,
            blur: Blur::Gaussian,
            ..Self::ip_basic()
        }
    }
    /// What the UniCalib authors use: no extrapolation, no blur.
    pub const fn unicalib() -> Self {
        FastOptions {
            blur: Blur::None,
            ..Self::ip_basic()
        }
    }
}

impl Default for FastOptions {
    fn default() -> Self {
        Self::unicalib()
    }
}

/// Options of `fill_in_multiscale`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultiscaleOptions {
    pub max_depth: f32,
    pub extrapolate: bool,
    pub blur: Blur,
}

impl Default for MultiscaleOptions {
    fn default() -> Self {
        MultiscaleOptions {
            max_depth: 100.0,
            extrapolate: false,
            blur: Blur::Bilateral,
        }
    }
}

const VALID: f32 = 0.1;

fn invert(img: &mut [f32], max_depth: f32) {
    for v in img.iter_mut() {
        if *v > VALID {
            *v = max_depth - *v;
        }
    }
}

/// IP-Basic `fill_in_fast`.
pub fn fill_in_fast(sparse: &DepthImage, o: &FastOptions) -> DepthImage {
    let (w, h) = (sparse.width, sparse.height);
    let mut d = sparse.data.clone();
    invert(&mut d, o.max_depth);
    d = match o.kernel {
        Kernel::Diamond5 => dilate_diamond5(&d, w, h),
        Kernel::Full(k) => dilate_rect(&d, w, h, k, k),
        Kernel::Cross(k) => dilate_cross(&d, w, h, k / 2),
    };
    d = close_rect(&d, w, h, 5);
    let dilated = dilate_rect(&d, w, h, 7, 7);
    fill_empty(&mut d, &dilated, None);
    if o.extrapolate {
        extend_to_top(&mut d, w, h);
        let dilated = dilate_rect(&d, w, h, 31, 31);
        fill_empty(&mut d, &dilated, None);
    }
    d = median5(&d, w, h);
    match o.blur {
        Blur::None => {}
        Blur::Gaussian => {
            let b = gaussian5(&d, w, h);
            copy_where_valid(&mut d, &b, None);
        }
        Blur::Bilateral => d = bilateral5(&d, w, h, 1.5, 2.0),
    }
    invert(&mut d, o.max_depth);
    DepthImage::new(w, h, d)
}

/// IP-Basic `fill_in_multiscale`.
pub fn fill_in_multiscale(sparse: &DepthImage, o: &MultiscaleOptions) -> DepthImage {
    let (w, h) = (sparse.width, sparse.height);
    let src = &sparse.data;
    let mut inv = src.clone();
    invert(&mut inv, o.max_depth);
    // Bin by depth before dilating: near surfaces get larger kernels.
    let bin = |lo: f32, hi: f32| -> Vec<f32> {
        src.iter()
            .zip(&inv)
            .map(|(&d, &i)| if d > lo && d <= hi { i } else { 0.0 })
            .collect()
    };
    let far = dilate_cross(&bin(30.0, f32::INFINITY), w, h, 1);
    let med = dilate_cross(&bin(15.0, 30.0), w, h, 2);
    let near = dilate_cross(&bin(VALID, 15.0), w, h, 3);
    let mut d = inv;
    for layer in [&far, &med, &near] {
        for (o, &v) in d.iter_mut().zip(layer.iter()) {
            if v > VALID {
                *o = v;
            }
        }
    }
    d = close_rect(&d, w, h, 5);
    let m = median5(&d, w, h);
    copy_where_valid(&mut d, &m, None);
    // Top mask: nothing above the topmost valid pixel of each column.
    let top = top_mask(&d, w, h);
    let dilated = dilate_rect(&d, w, h, 9, 9);
    fill_empty(&mut d, &dilated, Some(&top));
    let top = if o.extrapolate {
        extend_to_top(&mut d, w, h);
        vec![true; w * h]
    } else {
        top_mask(&d, w, h)
    };
    for _ in 0..6 {
        let dilated = dilate_rect(&d, w, h, 5, 5);
        fill_empty(&mut d, &dilated, Some(&top));
    }
    let m = median5(&d, w, h);
    copy_where_valid(&mut d, &m, Some(&top));
    match o.blur {
        Blur::None => {}
        Blur::Gaussian => {
            let b = gaussian5(&d, w, h);
            copy_where_valid(&mut d, &b, Some(&top));
        }
        Blur::Bilateral => {
            let b = bilateral5(&d, w, h, 0.5, 2.0);
            copy_where_valid(&mut d, &b, Some(&top));
        }
    }
    invert(&mut d, o.max_depth);
    DepthImage::new(w, h, d)
}

/// Empty pixels (<= 0.1) take the value of `src`; only where `mask` allows, if given.
fn fill_empty(d: &mut [f32], src: &[f32], mask: Option<&[bool]>) {
    for (i, (o, &v)) in d.iter_mut().zip(src).enumerate() {
        if *o < VALID && mask.is_none_or(|m| m[i]) {
            *o = v;
        }
    }
}

/// Valid pixels (> 0.1) take the value of `src`; only where `mask` allows, if given.
fn copy_where_valid(d: &mut [f32], src: &[f32], mask: Option<&[bool]>) {
    for (i, (o, &v)) in d.iter_mut().zip(src).enumerate() {
        if *o > VALID && mask.is_none_or(|m| m[i]) {
            *o = v;
        }
    }
}

fn top_rows(d: &[f32], w: usize, h: usize) -> Vec<usize> {
    (0..w)
        .map(|c| (0..h).find(|&r| d[r * w + c] > VALID).unwrap_or(0))
        .collect()
}

fn top_mask(d: &[f32], w: usize, h: usize) -> Vec<bool> {
    let top = top_rows(d, w, h);
    let mut m = vec![true; w * h];
    for (c, &t) in top.iter().enumerate() {
        for r in 0..t {
            m[r * w + c] = false;
        }
    }
    m
}

fn extend_to_top(d: &mut [f32], w: usize, h: usize) {
    let top = top_rows(d, w, h);
    for (c, &t) in top.iter().enumerate() {
        let v = d[t * w + c];
        for r in 0..t {
            d[r * w + c] = v;
        }
    }
}

/// Sliding max (or min) over a window of `k` along rows (`horizontal`) or columns; pixels
/// outside the image are ignored (OpenCV's default morphology border).
fn line_filter(src: &[f32], w: usize, h: usize, k: usize, horizontal: bool, max: bool) -> Vec<f32> {
    let r = (k / 2) as isize;
    let mut out = vec![0.0; w * h];
    let pick = |a: f32, b: f32| if max { a.max(b) } else { a.min(b) };
    if horizontal {
        for y in 0..h {
            let row = &src[y * w..(y + 1) * w];
            let o = &mut out[y * w..(y + 1) * w];
            for x in 0..w {
                let lo = (x as isize - r).max(0) as usize;
                let hi = ((x as isize + r) as usize).min(w - 1);
                let mut v = row[lo];
                for &s in &row[lo + 1..=hi] {
                    v = pick(v, s);
                }
                o[x] = v;
            }
        }
    } else {
        for y in 0..h {
            let lo = (y as isize - r).max(0) as usize;
            let hi = ((y as isize + r) as usize).min(h - 1);
            let o = &mut out[y * w..(y + 1) * w];
            o.copy_from_slice(&src[lo * w..(lo + 1) * w]);
            for yy in lo + 1..=hi {
                let s = &src[yy * w..(yy + 1) * w];
                for (a, &b) in o.iter_mut().zip(s) {
                    *a = pick(*a, b);
                }
            }
        }
    }
    out
}

pub fn dilate_rect(src: &[f32], w: usize, h: usize, kx: usize, ky: usize) -> Vec<f32> {
    let t = line_filter(src, w, h, kx, true, true);
    line_filter(&t, w, h, ky, false, true)
}

pub fn erode_rect(src: &[f32], w: usize, h: usize, kx: usize, ky: usize) -> Vec<f32> {
    let t = line_filter(src, w, h, kx, true, false);
    line_filter(&t, w, h, ky, false, false)
}

/// Morphological closing with a k x k square.
pub fn close_rect(src: &[f32], w: usize, h: usize, k: usize) -> Vec<f32> {
    erode_rect(&dilate_rect(src, w, h, k, k), w, h, k, k)
}

/// Dilation with a cross whose arms are `arm` pixels long.
pub fn dilate_cross(src: &[f32], w: usize, h: usize, arm: usize) -> Vec<f32> {
    let a = line_filter(src, w, h, 2 * arm + 1, true, true);
    let b = line_filter(src, w, h, 2 * arm + 1, false, true);
    a.iter().zip(&b).map(|(x, y)| x.max(*y)).collect()
}

/// Dilation with the 5x5 diamond: the 3x3 cross applied twice (their Minkowski sum).
pub fn dilate_diamond5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    let once = dilate_cross(src, w, h, 1);
    dilate_cross(&once, w, h, 1)
}

/// Comparators of Batcher's odd-even merge sort on 32 inputs, pruned to those that the
/// element of rank 12 (the median of 25 real inputs padded with +inf) depends on.
fn median25_network() -> &'static [(u8, u8)] {
    static NET: std::sync::OnceLock<Vec<(u8, u8)>> = std::sync::OnceLock::new();
    NET.get_or_init(|| {
        let n = 32usize;
        let mut net = vec![];
        let mut p = 1;
        while p < n {
            let mut k = p;
            while k >= 1 {
                let mut j = k % p;
                while j + k < n {
                    for i in 0..k.min(n - j - k) {
                        if (i + j) / (2 * p) == (i + j + k) / (2 * p) {
                            net.push(((i + j) as u8, (i + j + k) as u8));
                        }
                    }
                    j += 2 * k;
                }
                k /= 2;
            }
            p *= 2;
        }
        let mut needed = [false; 32];
        needed[12] = true;
        let mut kept = vec![];
        for &(a, b) in net.iter().rev() {
            if needed[a as usize] || needed[b as usize] {
                needed[a as usize] = true;
                needed[b as usize] = true;
                kept.push((a, b));
            }
        }
        kept.reverse();
        kept
    })
}

/// 5x5 median with replicated borders (OpenCV's medianBlur), 8 pixels per network pass.
pub fn median5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    const L: usize = 8;
    let net = median25_network();
    let pw = w + 4;
    let mut pad = vec![0.0f32; pw * (h + 4)];
    for y in 0..h + 4 {
        let sy = (y as isize - 2).clamp(0, h as isize - 1) as usize;
        for x in 0..pw {
            let sx = (x as isize - 2).clamp(0, w as isize - 1) as usize;
            pad[y * pw + x] = src[sy * w + sx];
        }
    }
    let mut out = vec![0.0f32; w * h];
    let mut v = [[f32::INFINITY; L]; 32];
    for y in 0..h {
        let mut x0 = 0;
        while x0 < w {
            let lanes = L.min(w - x0);
            for dy in 0..5 {
                let row = &pad[(y + dy) * pw..];
                for dx in 0..5 {
                    let slot = &mut v[dy * 5 + dx];
                    for l in 0..lanes {
                        slot[l] = row[x0 + l + dx];
                    }
                }
            }
            for s in v.iter_mut().skip(25) {
                *s = [f32::INFINITY; L];
            }
            for &(a, b) in net {
                let (a, b) = (a as usize, b as usize);
                let (lo, hi) = v.split_at_mut(b);
                let (va, vb) = (&mut lo[a], &mut hi[0]);
                for l in 0..L {
                    let (p, q) = (va[l], vb[l]);
                    va[l] = p.min(q);
                    vb[l] = p.max(q);
                }
            }
            out[y * w + x0..y * w + x0 + lanes].copy_from_slice(&v[12][..lanes]);
            x0 += L;
        }
    }
    out
}

fn reflect101(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let mut i = i;
    while i < 0 || i >= n {
        i = if i < 0 { -i } else { 2 * n - 2 - i };
    }
    i as usize
}

/// 5x5 Gaussian (OpenCV's fixed kernel [1 4 6 4 1] / 16, reflect-101 borders).
pub fn gaussian5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    const K: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (k, &c) in K.iter().enumerate() {
                s += c * src[y * w + reflect101(x as isize + k as isize - 2, w)];
            }
            tmp[y * w + x] = s;
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (k, &c) in K.iter().enumerate() {
                s += c * tmp[reflect101(y as isize + k as isize - 2, h) * w + x];
            }
            out[y * w + x] = s;
        }
    }
    out
}

/// Bilateral filter over a disc of radius 2 (OpenCV's d = 5).
pub fn bilateral5(src: &[f32], w: usize, h: usize, sigma_color: f32, sigma_space: f32) -> Vec<f32> {
    let mut taps = vec![];
    for dy in -2isize..=2 {
        for dx in -2isize..=2 {
            let r2 = (dx * dx + dy * dy) as f32;
            if r2 <= 4.0 {
                taps.push((dx, dy, (-r2 / (2.0 * sigma_space * sigma_space)).exp()));
            }
        }
    }
    let cc = -1.0 / (2.0 * sigma_color * sigma_color);
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let c = src[y * w + x];
            let (mut s, mut ws) = (0.0, 0.0);
            for &(dx, dy, sw) in &taps {
                let v = src[reflect101(y as isize + dy, h) * w + reflect101(x as isize + dx, w)];
                let wgt = sw * (cc * (v - c) * (v - c)).exp();
                s += wgt * v;
                ws += wgt;
            }
            out[y * w + x] = s / ws;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hash::Rng;

    #[test]
    fn median_network_matches_sorting() {
        let (w, h) = (23, 11);
        let mut r = Rng::new(3);
        let img: Vec<f32> = (0..w * h).map(|_| r.uniform() as f32 * 50.0).collect();
        let fast = median5(&img, w, h);
        for y in 0..h {
            for x in 0..w {
                let mut win = vec![];
                for dy in -2isize..=2 {
                    for dx in -2isize..=2 {
                        let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                        let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
                        win.push(img[yy * w + xx]);
                    }
                }
                win.sort_by(|a, b| a.total_cmp(b));
                assert_eq!(fast[y * w + x], win[12], "({x},{y})");
            }
        }
        assert!(median25_network().len() < 191);
    }

    #[test]
    fn diamond_is_the_l1_ball_of_radius_two() {
        let (w, h) = (9, 9);
        let mut img = vec![0.0; w * h];
        img[4 * w + 4] = 1.0;
        let d = dilate_diamond5(&img, w, h);
        for y in 0..h {
            for x in 0..w {
                let l1 = (x as i32 - 4).abs() + (y as i32 - 4).abs();
                assert_eq!(d[y * w + x], if l1 <= 2 { 1.0 } else { 0.0 }, "({x},{y})");
            }
        }
    }

    #[test]
    fn fills_a_constant_plane_exactly() {
        // Sparse samples of a constant depth fill to exactly that depth below the top row.
        let (w, h) = (64, 32);
        let mut s = vec![0.0; w * h];
        for y in (8..h).step_by(3) {
            for x in (0..w).step_by(4) {
                s[y * w + x] = 12.5;
            }
        }
        let sparse = DepthImage::new(w, h, s);
        for out in [
            fill_in_fast(&sparse, &FastOptions::unicalib()).data,
            fill_in_fast(&sparse, &FastOptions::ip_basic_timed()).data,
            fill_in_multiscale(&sparse, &MultiscaleOptions::default()).data,
        ] {
            for y in 10..h {
                for x in 0..w {
                    assert!((out[y * w + x] - 12.5).abs() < 1e-4, "({x},{y}) = {}", out[y * w + x]);
                }
            }
        }
    }
}
