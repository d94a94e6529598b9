//! Morphology on depth maps: separable rectangle max/min (per-row sparse tables along rows,
//! van Herk / Gil-Werman along columns), closing, crosses and the 5x5 diamond as Minkowski
//! sums of lines. Pixels outside the image are ignored (OpenCV's default border).

/// Sliding max (or min) over a window of `k` along rows (`horizontal`) or columns; pixels
/// outside the image are ignored (OpenCV's default morphology border). Written as whole-row
/// operations on shifted slices so the compiler vectorises them.
pub(super) fn line_filter(
    src: &[f32],
    w: usize,
    h: usize,
    k: usize,
    horizontal: bool,
    max: bool,
) -> Vec<f32> {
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
