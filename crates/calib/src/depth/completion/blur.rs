//! Gaussian and bilateral 5x5 blurs with reflect-101 borders (OpenCV's), the bilateral one
//! evaluating each symmetric pair's weight once with a vectorisable `exp2`.

pub(super) fn reflect101(i: isize, n: usize) -> usize {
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
pub(super) fn pad_row_reflect2(row: &[f32], dst: &mut [f32]) {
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
pub(super) fn exp2_nonpositive(t: f32) -> f32 {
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
