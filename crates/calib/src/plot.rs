//! Small raster plots (PNG) with a built-in 3x5 pixel font, so pictures need no system fonts:
//! line charts for learning curves and cumulative error distributions, scatter plots of
//! errors against what a sample holds.
use std::path::Path;
use unicalib_core::error::IoError;

/// 3x5 glyphs, one row per u8 (low 3 bits, leftmost pixel = bit 2).
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        ',' => [0, 0, 0, 2, 4],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        ':' => [0, 2, 0, 2, 0],
        '%' => [5, 1, 2, 4, 5],
        '/' => [1, 1, 2, 4, 4],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '=' => [0, 7, 0, 7, 0],
        '_' => [0, 0, 0, 0, 7],
        _ => [0, 0, 0, 0, 0],
    }
}

/// An RGB canvas.
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[u8; 3]>,
}

impl Canvas {
    pub fn new(width: u32, height: u32) -> Self {
        Canvas {
            width,
            height,
            rgb: vec![[255, 255, 255]; (width * height) as usize],
        }
    }
    pub fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.rgb[(y as u32 * self.width + x as u32) as usize] = c;
        }
    }
    /// Text at (x, y) (top-left), `scale` pixels per font pixel.
    pub fn text(&mut self, x: i64, y: i64, s: &str, scale: i64, c: [u8; 3]) {
        for (i, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.set(
                                    x + (i as i64 * 4 + col) * scale + dx,
                                    y + row as i64 * scale + dy,
                                    c,
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3]) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
            self.set(x.round() as i64, y.round() as i64, c);
            self.set(x.round() as i64, y.round() as i64 + 1, c);
        }
    }
    pub fn save(&self, path: &Path) -> Result<(), IoError> {
        unicalib_core::io::images::write_rgb_png(path, self.width, self.height, &self.rgb)
    }
}

/// Colours for successive series.
pub const PALETTE: [[u8; 3]; 5] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
];

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else if v.abs() >= 0.01 {
        format!("{v:.2}")
    } else {
        format!("{v:.0E}")
    }
}

/// How a panel draws its series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mark {
    /// Consecutive points joined by lines.
    Line,
    /// A dot per point, unjoined (a scatter plot).
    Dot,
}

/// A panel of line series (x, y) with axes, ticks, title and axis labels, drawn at (ox, oy).
#[allow(clippy::too_many_arguments)]
pub fn line_panel(
    c: &mut Canvas,
    ox: i64,
    oy: i64,
    w: i64,
    h: i64,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[(&str, Vec<(f64, f64)>)],
    log_y: bool,
) {
    panel(
        c,
        ox,
        oy,
        w,
        h,
        title,
        xlabel,
        ylabel,
        series,
        log_y,
        Mark::Line,
    )
}

/// [`line_panel`] with the choice of how the series are drawn (`Mark::Dot`: a scatter plot).
#[allow(clippy::too_many_arguments)]
pub fn panel(
    c: &mut Canvas,
    ox: i64,
    oy: i64,
    w: i64,
    h: i64,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[(&str, Vec<(f64, f64)>)],
    log_y: bool,
    mark: Mark,
) {
    let (l, r, t, b) = (ox + 60, ox + w - 15, oy + 44, oy + h - 45);
    let pts = series
        .iter()
        .flat_map(|s| s.1.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0));
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in pts {
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        let y = if log_y { p.1.log10() } else { p.1 };
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    if !log_y && y0 > 0.0 {
        y0 = 0.0;
    }
    if mark == Mark::Dot {
        // A margin, so that the dots at the extremes are not cut by the axes.
        let (mx, my) = (0.04 * (x1 - x0), 0.04 * (y1 - y0));
        (x0, x1, y0, y1) = (x0 - mx, x1 + mx, y0 - my, y1 + my);
    }
    let px = |x: f64| l as f64 + (x - x0) / (x1 - x0) * (r - l) as f64;
    let py = |y: f64| b as f64 - (y - y0) / (y1 - y0) * (b - t) as f64;
    let grey = [200, 200, 200];
    for k in 0..=5 {
        let fy = y0 + (y1 - y0) * k as f64 / 5.0;
        let yy = py(fy);
        c.line(l as f64, yy, r as f64, yy, grey);
        let label = if log_y {
            fmt_tick(10f64.powf(fy))
        } else {
            fmt_tick(fy)
        };
        c.text(ox + 4, yy as i64 - 5, &label, 2, [0, 0, 0]);
        let fx = x0 + (x1 - x0) * k as f64 / 5.0;
        let xx = px(fx);
        c.line(xx, t as f64, xx, b as f64, grey);
        // Kept inside the panel (the last tick's label would run into the next one).
        let label = fmt_tick(fx);
        let lx = (xx as i64 - 10).min(ox + w - 8 * label.len() as i64);
        c.text(lx, b + 6, &label, 2, [0, 0, 0]);
    }
    c.line(l as f64, b as f64, r as f64, b as f64, [0, 0, 0]);
    c.line(l as f64, t as f64, l as f64, b as f64, [0, 0, 0]);
    c.text(l, oy + 4, title, 3, [0, 0, 0]);
    c.text(
        l + (r - l) / 2 - 4 * xlabel.len() as i64,
        b + 24,
        xlabel,
        2,
        [60, 60, 60],
    );
    c.text(ox + 4, oy + 26, ylabel, 2, [60, 60, 60]);
    for (i, (name, s)) in series.iter().enumerate() {
        let col = PALETTE[i % PALETTE.len()];
        let mut prev: Option<(f64, f64)> = None;
        for &(x, y) in s {
            if !(x.is_finite() && y.is_finite()) || (log_y && y <= 0.0) {
                // A gap: the line resumes at the next point.
                prev = None;
                continue;
            }
            let p = (px(x), py(if log_y { y.log10() } else { y }));
            match mark {
                Mark::Line => {
                    if let Some(q) = prev {
                        c.line(q.0, q.1, p.0, p.1, col);
                    }
                    prev = Some(p);
                }
                Mark::Dot => {
                    let (x, y) = (p.0.round() as i64, p.1.round() as i64);
                    for (dx, dy) in (-2..=2).flat_map(|dx| (-2..=2).map(move |dy| (dx, dy))) {
                        if dx * dx + dy * dy <= 5 {
                            c.set(x + dx, y + dy, col);
                        }
                    }
                }
            }
        }
        c.text(r - 150, t + 6 + 16 * i as i64, name, 2, col);
    }
}

/// Cumulative distribution points (value, percent at or below) of a sample.
pub fn cdf(values: &[f64]) -> Vec<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len() as f64;
    let mut out = vec![(0.0, 0.0)];
    out.extend(
        v.iter()
            .enumerate()
            .map(|(i, &x)| (x, 100.0 * (i + 1) as f64 / n)),
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn draws_a_panel() {
        let mut c = Canvas::new(400, 300);
        line_panel(
            &mut c,
            0,
            0,
            400,
            300,
            "TEST",
            "X",
            "Y",
            &[("A", cdf(&[1.0, 2.0, 3.0]))],
            false,
        );
        assert!(c.rgb.iter().any(|p| *p == PALETTE[0]));
        assert!(c.rgb.contains(&[0, 0, 0]));
    }

    #[test]
    fn a_scatter_panel_draws_dots_not_lines() {
        let colour = |mark| {
            let mut c = Canvas::new(400, 300);
            let pts = vec![(0.0, 0.0), (1.0, 1.0)];
            panel(
                &mut c,
                0,
                0,
                400,
                300,
                "",
                "",
                "",
                &[("", pts)],
                false,
                mark,
            );
            // The series colour, away from the legend (top right).
            (c.rgb.iter().enumerate())
                .filter(|&(i, p)| *p == PALETTE[0] && (i as u32 % 400) < 200)
                .count()
        };
        // Two dots of 21 pixels; the line between them is longer than that.
        assert_eq!(colour(Mark::Dot), 21);
        assert!(colour(Mark::Line) > 200);
    }
}
