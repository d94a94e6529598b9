//! IP-Basic depth completion (Ku, Harakeh and Waslander, 2018): classical morphology that turns
//! a sparse LiDAR depth map into a dense one. Both of its variants, `fill_in_fast` and
//! `fill_in_multiscale`, with our own kernels: separable rectangle max/min (per-row sparse
//! tables along rows, van Herk / Gil-Werman along columns), crosses and the 5x5 diamond as
//! Minkowski sums of lines, a 5x5 median as a pruned sorting network evaluated on 8 or 16
//! pixels at once (after a shared sort of the columns on AVX), a Gaussian blur, and a
//! bilateral blur that evaluates each symmetric pair's weight once with a vectorisable
//! `exp2`. Every kernel is tested against its direct definition.
//!
//! As in IP-Basic, depths are inverted (d -> max_depth - d) before dilation so that near
//! surfaces win over far ones, and inverted back at the end; 0 marks "no depth".
use serde::{Deserialize, Serialize};

mod blur;
mod median;
mod morphology;

pub use blur::{bilateral5, gaussian5};
pub use median::{median5, median5_with, SimdLevel};
pub use morphology::{close_rect, dilate_cross, dilate_diamond5, dilate_rect, erode_rect};
#[cfg(test)]
use {blur::exp2_nonpositive, blur::reflect101, morphology::line_filter};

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
        DepthImage {
            width,
            height,
            data,
        }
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

/// One pixel of [`invert`].
#[inline(always)]
fn invert_one(v: f32, max_depth: f32) -> f32 {
    if v > VALID {
        max_depth - v
    } else {
        v
    }
}

/// [`invert`] into a new image.
fn inverted(img: &[f32], max_depth: f32) -> Vec<f32> {
    img.iter().map(|&v| invert_one(v, max_depth)).collect()
}

fn invert(img: &mut [f32], max_depth: f32) {
    for v in img.iter_mut() {
        *v = invert_one(*v, max_depth);
    }
}

/// Rows above the first row with a valid depth, less a margin wider than every kernel's reach
/// (diamond 2 + close 2 + fill 3 + median 2 = 9, or multiscale's 3 + 2 + 4 + 2 = 11): without
/// extrapolation they come out empty, so the work can start below them. A LiDAR covers only
/// the lower part of a camera image, so this skips a third to a half of the frame.
fn empty_top_rows(d: &[f32], w: usize, h: usize) -> usize {
    const MARGIN: usize = 12;
    let top = (0..h)
        .find(|&r| d[r * w..(r + 1) * w].iter().any(|&v| v > VALID))
        .unwrap_or(h);
    top.saturating_sub(MARGIN)
}

/// Runs `f` on the rows below `skip` and pads the result with empty rows above.
fn below_rows(
    sparse: &DepthImage,
    skip: usize,
    f: impl FnOnce(&DepthImage) -> DepthImage,
) -> DepthImage {
    let (w, h) = (sparse.width, sparse.height);
    if skip == 0 || skip >= h {
        return f(sparse);
    }
    let sub = DepthImage::new(w, h - skip, sparse.data[skip * w..].to_vec());
    let out = f(&sub);
    let mut data = vec![0.0; w * h];
    data[skip * w..].copy_from_slice(&out.data);
    DepthImage::new(w, h, data)
}

/// IP-Basic `fill_in_fast`.
pub fn fill_in_fast(sparse: &DepthImage, o: &FastOptions) -> DepthImage {
    if sparse.width == 0 || sparse.height == 0 {
        return sparse.clone();
    }
    if !o.extrapolate {
        let skip = empty_top_rows(&sparse.data, sparse.width, sparse.height);
        if skip > 0 {
            return below_rows(sparse, skip, |s| fill_in_fast_full(s, o));
        }
    }
    fill_in_fast_full(sparse, o)
}

fn fill_in_fast_full(sparse: &DepthImage, o: &FastOptions) -> DepthImage {
    let (w, h) = (sparse.width, sparse.height);
    let mut d = inverted(&sparse.data, o.max_depth);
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
            // The blur where valid and the inversion back in one pass.
            let b = gaussian5(&d, w, h);
            for (p, &v) in d.iter_mut().zip(&b) {
                if *p > VALID {
                    *p = invert_one(v, o.max_depth);
                }
            }
            return DepthImage::new(w, h, d);
        }
        Blur::Bilateral => d = bilateral5(&d, w, h, 1.5, 2.0),
    }
    invert(&mut d, o.max_depth);
    DepthImage::new(w, h, d)
}

/// IP-Basic `fill_in_multiscale`.
pub fn fill_in_multiscale(sparse: &DepthImage, o: &MultiscaleOptions) -> DepthImage {
    if sparse.width == 0 || sparse.height == 0 {
        return sparse.clone();
    }
    if !o.extrapolate {
        let skip = empty_top_rows(&sparse.data, sparse.width, sparse.height);
        if skip > 0 {
            return below_rows(sparse, skip, |s| fill_in_multiscale_full(s, o));
        }
    }
    fill_in_multiscale_full(sparse, o)
}

fn fill_in_multiscale_full(sparse: &DepthImage, o: &MultiscaleOptions) -> DepthImage {
    let (w, h) = (sparse.width, sparse.height);
    let src = &sparse.data;
    let inv = inverted(src, o.max_depth);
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

/// The first row with a valid depth in each column (0 where the column has none). Read row
/// by row (a column-wise scan strides through memory), stopping once every column is found.
fn top_rows(d: &[f32], w: usize, h: usize) -> Vec<usize> {
    let mut top = vec![usize::MAX; w];
    let mut missing = w;
    for y in 0..h {
        if missing == 0 {
            break;
        }
        for (t, &v) in top.iter_mut().zip(&d[y * w..(y + 1) * w]) {
            if *t == usize::MAX && v > VALID {
                *t = y;
                missing -= 1;
            }
        }
    }
    top.iter()
        .map(|&t| if t == usize::MAX { 0 } else { t })
        .collect()
}

fn top_mask(d: &[f32], w: usize, h: usize) -> Vec<bool> {
    let top = top_rows(d, w, h);
    let mut m = vec![true; w * h];
    for (y, row) in m.chunks_exact_mut(w).enumerate() {
        for (m, &t) in row.iter_mut().zip(&top) {
            *m = y >= t;
        }
    }
    m
}

/// Every column's topmost depth copied up to the first row, row by row.
fn extend_to_top(d: &mut [f32], w: usize, h: usize) {
    let top = top_rows(d, w, h);
    let value: Vec<f32> = top.iter().enumerate().map(|(c, &t)| d[t * w + c]).collect();
    let highest = top.iter().copied().max().unwrap_or(0);
    for (y, row) in d.chunks_exact_mut(w).take(highest).enumerate() {
        for ((o, &t), &v) in row.iter_mut().zip(&top).zip(&value) {
            if y < t {
                *o = v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unicalib_core::hash::Rng;

    #[test]
    fn median_network_matches_sorting() {
        let (w, h) = (23, 11);
        let mut r = Rng::new(3);
        // Distinct values, then few values with many ties.
        for levels in [0.0f64, 3.0] {
            let img: Vec<f32> = (0..w * h)
                .map(|_| {
                    let u = r.uniform() * 50.0;
                    (if levels > 0.0 {
                        (u / 50.0 * levels).round()
                    } else {
                        u
                    }) as f32
                })
                .collect();
            let fast = median5(&img, w, h);
            assert_eq!(fast, median5_with(&img, w, h, SimdLevel::Avx));
            assert_eq!(fast, median5_with(&img, w, h, SimdLevel::Portable));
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
        }
    }

    #[test]
    fn gaussian_matches_its_direct_definition() {
        let mut r = Rng::new(9);
        const K: [f64; 5] = [1.0, 4.0, 6.0, 4.0, 1.0];
        for (w, h) in [(1usize, 1usize), (2, 3), (17, 9)] {
            let img: Vec<f32> = (0..w * h).map(|_| r.range(0.0, 9.0) as f32).collect();
            let fast = gaussian5(&img, w, h);
            for y in 0..h {
                for x in 0..w {
                    let mut e = 0.0f64;
                    for (j, ky) in K.iter().enumerate() {
                        for (i, kx) in K.iter().enumerate() {
                            let yy = reflect101(y as isize + j as isize - 2, h);
                            let xx = reflect101(x as isize + i as isize - 2, w);
                            e += ky * kx / 256.0 * img[yy * w + xx] as f64;
                        }
                    }
                    let got = fast[y * w + x] as f64;
                    assert!((got - e).abs() < 1e-5, "{w}x{h} ({x},{y}): {got} vs {e}");
                }
            }
        }
    }

    #[test]
    fn skipping_empty_top_rows_changes_nothing() {
        let (w, h) = (61, 80);
        let mut r = Rng::new(5);
        let img: Vec<f32> = (0..w * h)
            .map(|i| {
                if i > 40 * w && r.uniform() < 0.1 {
                    r.range(1.0, 70.0) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let sparse = DepthImage::new(w, h, img);
        for blur in [Blur::None, Blur::Gaussian, Blur::Bilateral] {
            let o = FastOptions {
                blur,
                ..FastOptions::ip_basic()
            };
            assert_eq!(fill_in_fast(&sparse, &o), fill_in_fast_full(&sparse, &o));
            let m = MultiscaleOptions {
                blur,
                ..MultiscaleOptions::default()
            };
            assert_eq!(
                fill_in_multiscale(&sparse, &m),
                fill_in_multiscale_full(&sparse, &m)
            );
        }
    }

    #[test]
    fn bilateral_matches_its_direct_definition() {
        let mut r = Rng::new(7);
        for (w, h) in [(1usize, 1usize), (3, 2), (29, 13)] {
            let img: Vec<f32> = (0..w * h)
                .map(|_| {
                    if r.uniform() < 0.3 {
                        0.0
                    } else {
                        r.range(1.0, 6.0) as f32
                    }
                })
                .collect();
            for (sc, ss) in [(1.5f64, 2.0f64), (0.5, 2.0)] {
                let fast = bilateral5(&img, w, h, sc as f32, ss as f32);
                for y in 0..h {
                    for x in 0..w {
                        let c = img[y * w + x] as f64;
                        let (mut s, mut ws) = (0.0f64, 0.0f64);
                        for dy in -2isize..=2 {
                            for dx in -2isize..=2 {
                                if dx * dx + dy * dy > 4 {
                                    continue;
                                }
                                let v = img[reflect101(y as isize + dy, h) * w
                                    + reflect101(x as isize + dx, w)]
                                    as f64;
                                let d2 = (v - c) * (v - c);
                                if d2 > 9.0 * sc * sc {
                                    continue;
                                }
                                let wgt = (-((dx * dx + dy * dy) as f64) / (2.0 * ss * ss)
                                    - d2 / (2.0 * sc * sc))
                                    .exp();
                                s += wgt * v;
                                ws += wgt;
                            }
                        }
                        let e = s / ws;
                        let got = fast[y * w + x] as f64;
                        assert!(
                            (got - e).abs() < 1e-5 * e.abs().max(1.0),
                            "{w}x{h} ({x},{y}): {got} vs {e}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fast_exp2_matches_the_library_exp2() {
        for i in 0..=12_000 {
            let t = -(i as f32) * 0.01;
            let (got, e) = (exp2_nonpositive(t) as f64, (t as f64).exp2());
            assert!((got - e).abs() <= 3e-7 * e, "2^{t} = {got}, want {e}");
        }
    }

    #[test]
    fn line_filters_match_the_direct_window_extremes() {
        let mut rng = Rng::new(3);
        for (w, h) in [
            (1usize, 1usize),
            (2, 7),
            (5, 3),
            (37, 11),
            (19, 40),
            (40, 31),
        ] {
            let img: Vec<f32> = (0..w * h).map(|_| rng.uniform() as f32 * 10.0).collect();
            for k in [1usize, 3, 5, 7, 9, 11, 15, 31] {
                let r = k / 2;
                for (horizontal, max) in
                    [(true, true), (true, false), (false, true), (false, false)]
                {
                    let fast = line_filter(&img, w, h, k, horizontal, max);
                    for y in 0..h {
                        for x in 0..w {
                            let window: Vec<f32> = if horizontal {
                                (x.saturating_sub(r)..=(x + r).min(w - 1))
                                    .map(|xx| img[y * w + xx])
                                    .collect()
                            } else {
                                (y.saturating_sub(r)..=(y + r).min(h - 1))
                                    .map(|yy| img[yy * w + x])
                                    .collect()
                            };
                            let e = if max {
                                window.iter().cloned().fold(f32::MIN, f32::max)
                            } else {
                                window.iter().cloned().fold(f32::MAX, f32::min)
                            };
                            assert_eq!(
                                fast[y * w + x],
                                e,
                                "{w}x{h} k {k} h {horizontal} max {max} at {x},{y}"
                            );
                        }
                    }
                }
            }
        }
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
    fn empty_images_are_returned_unchanged() {
        let e = DepthImage::new(0, 0, vec![]);
        assert_eq!(fill_in_fast(&e, &FastOptions::ip_basic_timed()), e);
        assert_eq!(fill_in_multiscale(&e, &MultiscaleOptions::default()), e);
        let row = DepthImage::new(7, 1, vec![0.0, 3.0, 0.0, 0.0, 5.0, 0.0, 0.0]);
        assert_eq!(fill_in_fast(&row, &FastOptions::ip_basic()).data.len(), 7);
        assert_eq!(
            fill_in_multiscale(&row, &MultiscaleOptions::default())
                .data
                .len(),
            7
        );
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
                    assert!(
                        (out[y * w + x] - 12.5).abs() < 1e-4,
                        "({x},{y}) = {}",
                        out[y * w + x]
                    );
                }
            }
        }
    }
}
