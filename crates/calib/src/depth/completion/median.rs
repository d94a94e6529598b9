//! The 5x5 median as a pruned sorting network on 8 or 16 pixels at once, after a shared sort
//! of the columns (AVX / AVX-512 where the CPU has them, scalar otherwise).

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
pub(super) unsafe fn median5_row_avx512(
    pad: &[f32],
    pw: usize,
    y: usize,
    w: usize,
    out: &mut [f32],
) {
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
pub(super) unsafe fn median5_row_avx(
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
