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

/// Sliding max (or min) over a window of `k` along rows (`horizontal`) or columns; pixels
/// outside the image are ignored (OpenCV's default morphology border). Written as whole-row
/// operations on shifted slices so the compiler vectorises them.
fn line_filter(src: &[f32], w: usize, h: usize, k: usize, horizontal: bool, max: bool) -> Vec<f32> {
    let r = k / 2;
    if r == 0 || w == 0 || h == 0 {
        return src.to_vec();
    }
    // Plain comparisons (no NaN handling: depth maps hold none) compile to vmaxps / vminps.
    #[inline(always)]
    fn combine(o: &mut [f32], s: &[f32], max: bool) {
        if max {
            o.iter_mut()
                .zip(s)
                .for_each(|(a, &b)| *a = if b > *a { b } else { *a });
        } else {
            o.iter_mut()
                .zip(s)
                .for_each(|(a, &b)| *a = if b < *a { b } else { *a });
        }
    }
    #[inline(always)]
    fn pick(o: &mut [f32], a: &[f32], b: &[f32], max: bool) {
        if max {
            o.iter_mut()
                .zip(a.iter().zip(b))
                .for_each(|(o, (&x, &y))| *o = if y > x { y } else { x });
        } else {
            o.iter_mut()
                .zip(a.iter().zip(b))
                .for_each(|(o, (&x, &y))| *o = if y < x { y } else { x });
        }
    }
    let mut out = vec![0.0f32; w * h];
    if horizontal {
        // Sparse table per row, in L1: t[i] = extreme of p[i .. i + m) for the largest power
        // of two m <= k, doubled up from pairs; then each window [x, x + k) of the padded row
        // is the extreme of two overlapping m-windows. k = 5 or 7 take 3 passes instead of
        // 4 or 6 (exact: max and min are exact).
        let n = w + 2 * r;
        let fill = if max {
            f32::NEG_INFINITY
        } else {
            f32::INFINITY
        };
        let (mut pad, mut t, mut u) = (vec![fill; n], vec![0.0f32; n], vec![0.0f32; n]);
        let mut m = 1;
        while m * 2 <= k {
            m *= 2;
        }
        for y in 0..h {
            pad[r..r + w].copy_from_slice(&src[y * w..(y + 1) * w]);
            // Pairs straight from the padded row (k >= 3, so m >= 2).
            pick(&mut t[..n - 1], &pad[..n - 1], &pad[1..], max);
            let mut len = 2;
            while len < m {
                // t[i] covers [i, i + len) -> [i, i + 2 len).
                let valid = n - 2 * len + 1;
                pick(&mut u[..valid], &t[..valid], &t[len..len + valid], max);
                std::mem::swap(&mut t, &mut u);
                len *= 2;
            }
            pick(
                &mut out[y * w..(y + 1) * w],
                &t[..w],
                &t[k - m..k - m + w],
                max,
            );
        }
    } else if k > 3 {
        // Windows of 5 rows or more: van Herk / Gil-Werman over whole rows, three passes
        // whatever k is (k - 1 for the direct way below).
        // Padded row p is image row p - r (rows outside are `fill`); g holds extremes from the
        // start of p's block of k rows, e from p to the block's end; window [p, p + 2r] is
        // e[p] with g[p + 2r].
        let fill = if max {
            f32::NEG_INFINITY
        } else {
            f32::INFINITY
        };
        let n = h + 2 * r;
        let row = |p: usize| {
            (r..r + h)
                .contains(&p)
                .then(|| &src[(p - r) * w..(p - r + 1) * w])
        };
        let (mut g, mut e) = (vec![fill; n * w], vec![fill; n * w]);
        for p in 0..n {
            let (before, cur) = g.split_at_mut(p * w);
            let cur = &mut cur[..w];
            match (p % k == 0, row(p)) {
                (true, Some(s)) => cur.copy_from_slice(s),
                (true, None) => {}
                (false, Some(s)) => pick(cur, &before[(p - 1) * w..], s, max),
                (false, None) => cur.copy_from_slice(&before[(p - 1) * w..]),
            }
        }
        for p in (0..n).rev() {
            let (cur, after) = e.split_at_mut((p + 1) * w);
            let cur = &mut cur[p * w..];
            match (p % k == k - 1 || p == n - 1, row(p)) {
                (true, Some(s)) => cur.copy_from_slice(s),
                (true, None) => {}
                (false, Some(s)) => pick(cur, &after[..w], s, max),
                (false, None) => cur.copy_from_slice(&after[..w]),
            }
        }
        for y in 0..h {
            pick(
                &mut out[y * w..(y + 1) * w],
                &e[y * w..(y + 1) * w],
                &g[(y + 2 * r) * w..(y + 2 * r + 1) * w],
                max,
            );
        }
    } else {
        for y in 0..h {
            let lo = y.saturating_sub(r);
            let hi = (y + r).min(h - 1);
            let o = &mut out[y * w..(y + 1) * w];
            if hi == lo {
                o.copy_from_slice(&src[lo * w..(lo + 1) * w]);
                continue;
            }
            // The first two rows written at once, no copy of the image first.
            pick(
                o,
                &src[lo * w..(lo + 1) * w],
                &src[(lo + 1) * w..(lo + 2) * w],
                max,
            );
            for yy in lo + 2..=hi {
                combine(o, &src[yy * w..(yy + 1) * w], max);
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

/// Dilation with the 5x5 diamond (|dx| + |dy| <= 2): row y takes the 5-wide max of itself,
/// the 3-wide max of rows y +- 1 and rows y +- 2 as they are.
pub fn dilate_diamond5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    let h1 = line_filter(src, w, h, 3, true, true);
    // The 5-wide max is the 3-wide max at x - 1 and x + 1 together.
    let mut out = if w > 1 { vec![0.0; w * h] } else { h1.clone() };
    if w > 1 {
        for (o, r) in out.chunks_exact_mut(w).zip(h1.chunks_exact(w)) {
            for x in 1..w - 1 {
                o[x] = if r[x + 1] > r[x - 1] {
                    r[x + 1]
                } else {
                    r[x - 1]
                };
            }
            o[0] = if r[1] > r[0] { r[1] } else { r[0] };
            o[w - 1] = if r[w - 2] > r[w - 1] {
                r[w - 2]
            } else {
                r[w - 1]
            };
        }
    }
    for y in 0..h {
        let o = &mut out[y * w..(y + 1) * w];
        for (dy, plane) in [(-1isize, &h1[..]), (1, &h1[..]), (-2, src), (2, src)] {
            let yy = y as isize + dy;
            if yy < 0 || yy >= h as isize {
                continue;
            }
            let r = &plane[yy as usize * w..(yy as usize + 1) * w];
            o.iter_mut()
                .zip(r)
                .for_each(|(a, &b)| *a = if b > *a { b } else { *a });
        }
    }
    out
}

/// Median-of-25 selection network: Batcher's odd-even merge sort on 32 wires with the 7
/// padding wires (+inf) propagated away and pruned to the comparators output 12 depends on
/// (113 comparators; generated, then written out so every index is a constant and the 25
/// vectors stay in registers).
macro_rules! median25_network {
    ($v:ident; $(($a:literal, $b:literal))*) => {
        $( {
            let (p, q) = ($v[$a], $v[$b]);
            let (mut lo, mut hi) = ([0.0f32; LANES], [0.0f32; LANES]);
            for l in 0..LANES {
                lo[l] = if p[l] < q[l] { p[l] } else { q[l] };
                hi[l] = if p[l] < q[l] { q[l] } else { p[l] };
            }
            $v[$a] = lo;
            $v[$b] = hi;
        } )*
    };
}

const LANES: usize = 16;

/// The same network on AVX registers: 8 pixels per pass, all 25 vectors as locals.
#[cfg(target_arch = "x86_64")]
macro_rules! median25_network_avx {
    ($v:ident; $(($a:literal, $b:literal))*) => {
        $( {
            let (p, q) = ($v[$a], $v[$b]);
            $v[$a] = _mm256_min_ps(p, q);
            $v[$b] = _mm256_max_ps(p, q);
        } )*
    };
}

/// The network on AVX-512 registers: 16 pixels per pass, all 25 vectors in the 32 registers.
#[cfg(target_arch = "x86_64")]
macro_rules! median25_network_avx512 {
    ($v:ident; $(($a:literal, $b:literal))*) => {
        $( {
            let (p, q) = ($v[$a], $v[$b]);
            $v[$a] = _mm512_min_ps(p, q);
            $v[$b] = _mm512_max_ps(p, q);
        } )*
    };
}

/// [`median5_row_avx`] on AVX-512.
///
/// # Safety
/// The CPU must support AVX-512F; `pad` rows must extend at least 16 floats past `w + 4`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn median5_row_avx512(pad: &[f32], pw: usize, y: usize, w: usize, out: &mut [f32]) {
    use std::arch::x86_64::*;
    let mut x0 = 0;
    while x0 < w {
        let mut v = [_mm512_setzero_ps(); 25];
        for dy in 0..5 {
            let base = (y + dy) * pw + x0;
            debug_assert!(base + 4 + 16 <= pad.len());
            for dx in 0..5 {
                v[dy * 5 + dx] = _mm512_loadu_ps(pad.as_ptr().add(base + dx));
            }
        }
        // Flat windows (plateaus the dilations leave, empty margins) are their own median:
        // a cheap test on four samples first, then on all 25 before skipping the network.
        let eq = |a: usize, b: usize| _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(v[a], v[b]);
        let flat = eq(0, 24) & eq(0, 4) & eq(0, 20) & eq(0, 12) == 0xFFFF
            && (1..24).fold(0xFFFFu16, |m, i| m & eq(0, i)) == 0xFFFF;
        let median = if flat {
            v[0]
        } else {
            median25_network_avx512!(v; (0,1) (2,3) (4,5) (6,7) (8,9) (10,11) (12,13) (14,15) (16,17) (18,19) (20,21) (22,23) (0,2) (1,3) (4,6) (5,7) (8,10) (9,11) (12,14) (13,15) (16,18) (17,19) (20,22) (21,23) (1,2) (5,6) (9,10) (13,14) (17,18) (21,22) (0,4) (1,5) (2,6) (3,7) (8,12) (9,13) (10,14) (11,15) (16,20) (17,21) (18,22) (19,23) (2,4) (3,5) (10,12) (11,13) (18,20) (19,21) (1,2) (3,4) (5,6) (9,10) (11,12) (13,14) (17,18) (19,20) (21,22) (0,8) (1,9) (2,10) (3,11) (4,12) (5,13) (6,14) (7,15) (16,24) (4,8) (5,9) (6,10) (7,11) (20,24) (2,4) (3,5) (6,8) (7,9) (10,12) (11,13) (18,20) (19,21) (22,24) (1,2) (3,4) (5,6) (7,8) (9,10) (11,12) (13,14) (17,18) (19,20) (21,22) (23,24) (0,16) (1,17) (2,18) (3,19) (4,20) (5,21) (6,22) (7,23) (8,24) (8,16) (9,17) (10,18) (11,19) (12,20) (13,21) (6,10) (7,11) (12,16) (13,17) (10,12) (11,13) (11,12));
            v[12]
        };
        let lanes = 16.min(w - x0);
        if lanes == 16 {
            _mm512_storeu_ps(out.as_mut_ptr().add(x0), median);
        } else {
            let mut tmp = [0.0f32; 16];
            _mm512_storeu_ps(tmp.as_mut_ptr(), median);
            out[x0..x0 + lanes].copy_from_slice(&tmp[..lanes]);
        }
        x0 += 16;
    }
}

/// One output row of the 5x5 median from padded rows (`pad` row y is output row y - 2).
///
/// The five rows' columns are sorted first (9 comparators per column, shared by the five
/// windows that hold it), so the network is the 113-comparator one pruned of every comparator
/// that never swaps on column-sorted input (checked on all 6^5 such 0-1 inputs, which the 0-1
/// principle makes enough) and then of those output 12 does not depend on: 85 comparators.
/// Wire `5 dx + r` is rank r of column dx.
///
/// # Safety
/// The CPU must support AVX; `pad` rows must extend at least 8 floats past `w + 4`, and
/// `cols` must hold 5 rows of `pw` floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn median5_row_avx(
    pad: &[f32],
    pw: usize,
    y: usize,
    w: usize,
    cols: &mut [f32],
    out: &mut [f32],
) {
    use std::arch::x86_64::*;
    debug_assert!(cols.len() >= 5 * pw && pad.len() >= (y + 5) * pw);
    let mut x = 0;
    while x < w + 4 {
        let mut c = [_mm256_setzero_ps(); 5];
        for (dy, c) in c.iter_mut().enumerate() {
            *c = _mm256_loadu_ps(pad.as_ptr().add((y + dy) * pw + x));
        }
        // The optimal 9-comparator sorting network for 5.
        for (a, b) in [
            (0, 3),
            (1, 4),
            (0, 2),
            (1, 3),
            (0, 1),
            (2, 4),
            (1, 2),
            (3, 4),
            (2, 3),
        ] {
            let (p, q) = (c[a], c[b]);
            c[a] = _mm256_min_ps(p, q);
            c[b] = _mm256_max_ps(p, q);
        }
        for (r, c) in c.iter().enumerate() {
            _mm256_storeu_ps(cols.as_mut_ptr().add(r * pw + x), *c);
        }
        x += 8;
    }
    let mut x0 = 0;
    while x0 < w {
        let mut v = [_mm256_setzero_ps(); 25];
        for dx in 0..5 {
            for r in 0..5 {
                v[dx * 5 + r] = _mm256_loadu_ps(cols.as_ptr().add(r * pw + x0 + dx));
            }
        }
        median25_network_avx!(v; (4,5) (14,15) (5,7) (8,10) (9,11) (12,14) (5,6) (9,10) (13,14) (0,4) (1,5) (2,6) (8,12) (10,14) (11,15) (16,20) (17,21) (18,22) (19,23) (2,4) (3,5) (10,12) (11,13) (18,20) (19,21) (1,2) (3,4) (5,6) (9,10) (11,12) (13,14) (17,18) (19,20) (21,22) (0,8) (1,9) (2,10) (3,11) (4,12) (5,13) (6,14) (7,15) (4,8) (5,9) (6,10) (7,11) (20,24) (2,4) (3,5) (6,8) (7,9) (10,12) (11,13) (22,24) (1,2) (3,4) (5,6) (7,8) (9,10) (11,12) (13,14) (21,22) (23,24) (0,16) (1,17) (2,18) (3,19) (4,20) (5,21) (6,22) (7,23) (8,24) (8,16) (9,17) (10,18) (11,19) (12,20) (13,21) (6,10) (7,11) (12,16) (13,17) (10,12) (11,13) (11,12));
        let lanes = 8.min(w - x0);
        if lanes == 8 {
            _mm256_storeu_ps(out.as_mut_ptr().add(x0), v[12]);
        } else {
            let mut tmp = [0.0f32; 8];
            _mm256_storeu_ps(tmp.as_mut_ptr(), v[12]);
            out[x0..x0 + lanes].copy_from_slice(&tmp[..lanes]);
        }
        x0 += 8;
    }
}

/// 5x5 median with replicated borders (OpenCV's medianBlur), 16 pixels per network pass.
/// Rows whose whole 5-row band holds one value (the empty top of a LiDAR depth map) are that
/// value: the network is skipped there.
pub fn median5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    median5_with(src, w, h, SimdLevel::Best)
}

/// Which vector unit the median network runs on (tests compare them all).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimdLevel {
    /// The widest the CPU has.
    Best,
    /// AVX (8 lanes) if present.
    Avx,
    /// Portable code.
    Portable,
}

pub fn median5_with(src: &[f32], w: usize, h: usize, level: SimdLevel) -> Vec<f32> {
    if w == 0 || h == 0 {
        return src.to_vec();
    }
    // Padded rows: 2 replicated pixels left, 2 + LANES right (so full-width loads stay inside).
    let pw = w + 4 + LANES;
    let mut pad = vec![0.0f32; pw * (h + 4)];
    for y in 0..h + 4 {
        let sy = (y as isize - 2).clamp(0, h as isize - 1) as usize;
        let row = &src[sy * w..(sy + 1) * w];
        let dst = &mut pad[y * pw..(y + 1) * pw];
        dst[..2].fill(row[0]);
        dst[2..2 + w].copy_from_slice(row);
        dst[2 + w..].fill(row[w - 1]);
    }
    let row_constant: Vec<Option<f32>> = (0..h)
        .map(|y| {
            let v = src[y * w];
            src[y * w..(y + 1) * w].iter().all(|&x| x == v).then_some(v)
        })
        .collect();
    let mut out = vec![0.0f32; w * h];
    let mut cols = vec![0.0f32; 5 * pw];
    for y in 0..h {
        let band = |k: isize| row_constant[(y as isize + k - 2).clamp(0, h as isize - 1) as usize];
        if let Some(c) = band(0) {
            if (1..5).all(|k| band(k) == Some(c)) {
                out[y * w..(y + 1) * w].fill(c);
                continue;
            }
        }
        #[cfg(target_arch = "x86_64")]
        if level == SimdLevel::Best && std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: AVX-512F is present and every padded row has LANES (16) spare floats.
            unsafe { median5_row_avx512(&pad, pw, y, w, &mut out[y * w..(y + 1) * w]) };
            continue;
        }
        #[cfg(target_arch = "x86_64")]
        if level != SimdLevel::Portable && std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: AVX is present, every padded row has LANES (>= 8) spare floats and
            // `cols` holds 5 padded rows.
            unsafe { median5_row_avx(&pad, pw, y, w, &mut cols, &mut out[y * w..(y + 1) * w]) };
            continue;
        }
        let mut x0 = 0;
        while x0 < w {
            let mut v = [[0.0f32; LANES]; 25];
            for dy in 0..5 {
                let base = (y + dy) * pw + x0;
                for dx in 0..5 {
                    v[dy * 5 + dx].copy_from_slice(&pad[base + dx..base + dx + LANES]);
                }
            }
            median25_network!(v; (0,1) (2,3) (4,5) (6,7) (8,9) (10,11) (12,13) (14,15) (16,17) (18,19) (20,21) (22,23) (0,2) (1,3) (4,6) (5,7) (8,10) (9,11) (12,14) (13,15) (16,18) (17,19) (20,22) (21,23) (1,2) (5,6) (9,10) (13,14) (17,18) (21,22) (0,4) (1,5) (2,6) (3,7) (8,12) (9,13) (10,14) (11,15) (16,20) (17,21) (18,22) (19,23) (2,4) (3,5) (10,12) (11,13) (18,20) (19,21) (1,2) (3,4) (5,6) (9,10) (11,12) (13,14) (17,18) (19,20) (21,22) (0,8) (1,9) (2,10) (3,11) (4,12) (5,13) (6,14) (7,15) (16,24) (4,8) (5,9) (6,10) (7,11) (20,24) (2,4) (3,5) (6,8) (7,9) (10,12) (11,13) (18,20) (19,21) (22,24) (1,2) (3,4) (5,6) (7,8) (9,10) (11,12) (13,14) (17,18) (19,20) (21,22) (23,24) (0,16) (1,17) (2,18) (3,19) (4,20) (5,21) (6,22) (7,23) (8,24) (8,16) (9,17) (10,18) (11,19) (12,20) (13,21) (6,10) (7,11) (12,16) (13,17) (10,12) (11,13) (11,12));
            let lanes = LANES.min(w - x0);
            out[y * w + x0..y * w + x0 + lanes].copy_from_slice(&v[12][..lanes]);
            x0 += LANES;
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

/// `row` with two reflect-101 pixels each side written to `dst[..w + 4]`.
fn pad_row_reflect2(row: &[f32], dst: &mut [f32]) {
    let w = row.len();
    dst[2..2 + w].copy_from_slice(row);
    for k in 0..2 {
        dst[1 - k] = row[reflect101(k as isize + 1, w)];
        dst[w + 2 + k] = row[reflect101(w as isize - 2 - k as isize, w)];
    }
}

/// 5x5 Gaussian (OpenCV's fixed kernel [1 4 6 4 1] / 16, reflect-101 borders), as weighted
/// sums of shifted rows.
pub fn gaussian5(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    const K: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
    let pw = w + 4;
    let mut tmp = vec![0.0f32; w * h];
    let mut pad = vec![0.0f32; pw];
    for y in 0..h {
        pad_row_reflect2(&src[y * w..(y + 1) * w], &mut pad);
        let o = &mut tmp[y * w..(y + 1) * w];
        for (k, &c) in K.iter().enumerate() {
            o.iter_mut()
                .zip(&pad[k..k + w])
                .for_each(|(a, &b)| *a += c * b);
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let o = &mut out[y * w..(y + 1) * w];
        for (k, &c) in K.iter().enumerate() {
            let sy = reflect101(y as isize + k as isize - 2, h);
            o.iter_mut()
                .zip(&tmp[sy * w..(sy + 1) * w])
                .for_each(|(a, &b)| *a += c * b);
        }
    }
    out
}

/// `2^t` for `t` in [-120, 0], to about 2e-7 relative: `2^n * 2^f` with `n` rounded by the
/// float "magic number" trick and `2^f`, `f` in [-0.5, 0.5], as Cephes' degree-6 polynomial
/// (`exp2f`). Only float multiply-adds and bit moves, so a loop over it vectorises (unlike
/// `f32::exp`).
#[inline(always)]
fn exp2_nonpositive(t: f32) -> f32 {
    // 1.5 * 2^23: adding it leaves round(t) in the low mantissa bits.
    const MAGIC: f32 = 12_582_912.0;
    // A plain compare (no NaN rule, unlike f32::max) compiles to one vmaxps.
    let t = if t < -120.0 { -120.0 } else { t };
    let y = t + MAGIC;
    let f = t - (y - MAGIC);
    let mut p = 1.535_336_2e-4f32;
    for c in [
        1.339_887_4e-3,
        9.618_437e-3,
        5.550_332_5e-2,
        2.402_264_8e-1,
        6.931_472e-1,
        1.0,
    ] {
        p = p.mul_add(f, c);
    }
    // The low bits of y hold n; n + 127 shifted into the exponent field is 2^n.
    let biased = y.to_bits().wrapping_sub(MAGIC.to_bits() - 127);
    p * f32::from_bits(biased << 23)
}

/// Bilateral filter over a disc of radius 2 (OpenCV's d = 5, reflect-101 borders): each pixel
/// the average of its 21 neighbours weighted by `exp(-r^2 / 2 sigma_space^2)` and `exp(-dv^2 /
/// 2 sigma_color^2)`, the latter zero past `dv^2 > 9 sigma_color^2` (below 1.2%).
///
/// A pair's weight is symmetric, so each of the 10 offsets of one half-disc is evaluated once
/// per pair of pixels and added to both; rows of the padded image go in order, so a row's sums
/// are complete once it has been the first of its pairs. Every step is a whole-row vector
/// operation; both weights are one power of two.
pub fn bilateral5(src: &[f32], w: usize, h: usize, sigma_color: f32, sigma_space: f32) -> Vec<f32> {
    use std::f32::consts::LOG2_E;
    let s2 = sigma_color * sigma_color;
    let (cut, range_k) = (9.0 * s2, -LOG2_E / (2.0 * s2));
    let (pw, ph) = (w + 4, h + 4);
    // The half-disc (dy > 0, or dy = 0 and dx > 0): (dx, dy, log2 of the spatial weight).
    let mut half = vec![];
    for dy in 0isize..=2 {
        for dx in -2isize..=2 {
            let r2 = dx * dx + dy * dy;
            if r2 <= 4 && (dy > 0 || dx > 0) {
                half.push((
                    dx,
                    dy as usize,
                    -(r2 as f32) * LOG2_E / (2.0 * sigma_space * sigma_space),
                ));
            }
        }
    }
    let mut pad = vec![0.0f32; pw * ph];
    for y in 0..ph {
        let row = &src[reflect101(y as isize - 2, h) * w..][..w];
        pad_row_reflect2(row, &mut pad[y * pw..(y + 1) * pw]);
    }
    let weight = |vp: f32, vq: f32, spatial: f32| {
        let d2 = (vq - vp) * (vq - vp);
        let e = exp2_nonpositive(d2.mul_add(range_k, spatial));
        if d2 <= cut {
            e
        } else {
            0.0
        }
    };
    // The centre tap: weight 1, so every weight sum is at least 1.
    let mut sum = pad.clone();
    let mut wsum = vec![1.0f32; pw * ph];
    let mut tmp = vec![0.0f32; pw];
    let mut out = vec![0.0f32; w * h];
    for py in 0..ph {
        for &(dx, dy, spatial) in &half {
            if py + dy >= ph {
                continue;
            }
            // Pixels p = (x, py) and q = (x + dx, py + dy), both inside the padded image.
            let x0 = (-dx).max(0) as usize;
            let len = pw - dx.unsigned_abs();
            let (p0, q0) = (py * pw + x0, (py + dy) * pw + (x0 as isize + dx) as usize);
            let (vp, vq) = (&pad[p0..p0 + len], &pad[q0..q0 + len]);
            if dy == 0 {
                // p and q on one row: weights first, then each side's sums.
                let t = &mut tmp[..len];
                for ((t, &a), &b) in t.iter_mut().zip(vp).zip(vq) {
                    *t = weight(a, b, spatial);
                }
                for i in 0..len {
                    sum[p0 + i] = t[i].mul_add(vq[i], sum[p0 + i]);
                    wsum[p0 + i] += t[i];
                }
                for i in 0..len {
                    sum[q0 + i] = t[i].mul_add(vp[i], sum[q0 + i]);
                    wsum[q0 + i] += t[i];
                }
            } else {
                let (sp, sq) = sum.split_at_mut(q0);
                let (wp, wq) = wsum.split_at_mut(q0);
                let (sp, wp) = (&mut sp[p0..p0 + len], &mut wp[p0..p0 + len]);
                let (sq, wq) = (&mut sq[..len], &mut wq[..len]);
                for i in 0..len {
                    let (a, b) = (vp[i], vq[i]);
                    let t = weight(a, b, spatial);
                    sp[i] = t.mul_add(b, sp[i]);
                    wp[i] += t;
                    sq[i] = t.mul_add(a, sq[i]);
                    wq[i] += t;
                }
            }
        }
        // Row py has had every pair it is in: write it out if it is an image row.
        if (2..h + 2).contains(&py) {
            let y = py - 2;
            let (s, ws) = (&sum[py * pw + 2..][..w], &wsum[py * pw + 2..][..w]);
            for ((o, &s), &ws) in out[y * w..(y + 1) * w].iter_mut().zip(s).zip(ws) {
                *o = s / ws;
            }
        }
    }
    out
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
