//! Calibration error metrics: one function used by every evaluator and test.
//!
//! The error transform is `E = inv(T_gt_correction) * T_pred`. Per axis: |translation of E| in
//! cm and |Euler roll, pitch, yaw of E| in degrees; "mean" is the average of the three axes (the
//! paper's number); the vector norm and the geodesic angle are reported too (LCCNet and others
//! report those).
use serde::{Deserialize, Serialize};
use unicalib_core::geometry::Se3;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibError {
    /// |x|, |y|, |z| of the error translation, cm.
    pub trans_cm: [f64; 3],
    /// |roll|, |pitch|, |yaw| of the error rotation, degrees.
    pub rot_deg: [f64; 3],
    pub trans_mean_cm: f64,
    pub rot_mean_deg: f64,
    pub trans_norm_cm: f64,
    pub geodesic_deg: f64,
    /// x, y, z of the error translation with their signs, cm: a bias shows in their means.
    #[serde(default)]
    pub trans_signed_cm: [f64; 3],
    /// Roll, pitch, yaw of the error rotation with their signs, degrees.
    #[serde(default)]
    pub rot_signed_deg: [f64; 3],
}

/// The error of a predicted correction against the true one.
pub fn calib_error(gt: &Se3, pred: &Se3) -> CalibError {
    let e = gt.inverse() * *pred;
    let t = e.translation * 100.0;
    let (r, p, y) = e.euler_xyz();
    let trans_signed_cm = [t.x, t.y, t.z];
    let rot_signed_deg = [r.to_degrees(), p.to_degrees(), y.to_degrees()];
    let trans_cm = trans_signed_cm.map(f64::abs);
    let rot_deg = rot_signed_deg.map(f64::abs);
    CalibError {
        trans_cm,
        rot_deg,
        trans_mean_cm: trans_cm.iter().sum::<f64>() / 3.0,
        rot_mean_deg: rot_deg.iter().sum::<f64>() / 3.0,
        trans_norm_cm: t.length(),
        geodesic_deg: e.angle().to_degrees(),
        trans_signed_cm,
        rot_signed_deg,
    }
}

/// Statistics of one quantity over a test set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub mean: f64,
    pub median: f64,
    pub p90: f64,
    pub p95: f64,
    pub max: f64,
}

/// The median of `v` (the mean of the middle two for an even count; NaN for none), sorting it.
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

pub fn stats(values: &[f64]) -> Stats {
    if values.is_empty() {
        return Stats::default();
    }
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    Stats {
        mean: v.iter().sum::<f64>() / v.len() as f64,
        median: q(0.5),
        p90: q(0.9),
        p95: q(0.95),
        max: *v.last().unwrap(),
    }
}

/// The paper's table row plus distributions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorSummary {
    pub count: usize,
    /// Mean over samples of the three-axis mean, and of each axis (x, y, z), cm.
    pub trans_mean_cm: f64,
    pub trans_axes_cm: [f64; 3],
    /// Mean over samples of the three-axis mean, and of each axis (roll, pitch, yaw), degrees.
    pub rot_mean_deg: f64,
    pub rot_axes_deg: [f64; 3],
    pub trans_mean_stats: Stats,
    pub rot_mean_stats: Stats,
    pub trans_norm_cm: Stats,
    pub geodesic_deg: Stats,
}

pub fn summarize(errors: &[CalibError]) -> ErrorSummary {
    let n = errors.len().max(1) as f64;
    let axis = |f: &dyn Fn(&CalibError) -> f64| errors.iter().map(f).sum::<f64>() / n;
    let col = |f: &dyn Fn(&CalibError) -> f64| errors.iter().map(f).collect::<Vec<_>>();
    ErrorSummary {
        count: errors.len(),
        trans_mean_cm: axis(&|e| e.trans_mean_cm),
        trans_axes_cm: [
            axis(&|e| e.trans_cm[0]),
            axis(&|e| e.trans_cm[1]),
            axis(&|e| e.trans_cm[2]),
        ],
        rot_mean_deg: axis(&|e| e.rot_mean_deg),
        rot_axes_deg: [
            axis(&|e| e.rot_deg[0]),
            axis(&|e| e.rot_deg[1]),
            axis(&|e| e.rot_deg[2]),
        ],
        trans_mean_stats: stats(&col(&|e| e.trans_mean_cm)),
        rot_mean_stats: stats(&col(&|e| e.rot_mean_deg)),
        trans_norm_cm: stats(&col(&|e| e.trans_norm_cm)),
        geodesic_deg: stats(&col(&|e| e.geodesic_deg)),
    }
}

impl ErrorSummary {
    /// The paper's table: translation mean / X / Y / Z (cm), rotation mean / roll / pitch / yaw (deg).
    pub fn table(&self, label: &str) -> String {
        let mut s = String::new();
        s.push_str("| run | n | trans mean cm | X | Y | Z | rot mean deg | roll | pitch | yaw | median trans norm cm | median geodesic deg |\n");
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        s.push_str(&format!(
            "| {label} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {:.4} |\n",
            self.count,
            self.trans_mean_cm,
            self.trans_axes_cm[0],
            self.trans_axes_cm[1],
            self.trans_axes_cm[2],
            self.rot_mean_deg,
            self.rot_axes_deg[0],
            self.rot_axes_deg[1],
            self.rot_axes_deg[2],
            self.trans_norm_cm.median,
            self.geodesic_deg.median
        ));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    #[test]
    fn known_errors() {
        let gt = Se3::from_euler_xyz(0.1, 0.0, 0.0, DVec3::new(0.1, 0.0, 0.0));
        let e = calib_error(&gt, &gt);
        assert!(e.trans_mean_cm < 1e-12 && e.rot_mean_deg < 1e-12);
        let off = gt * Se3::from_euler_xyz(0.0, 0.0, 1f64.to_radians(), DVec3::new(0.0, 0.03, 0.0));
        let e = calib_error(&gt, &off);
        assert!((e.rot_deg[2] - 1.0).abs() < 1e-9 && e.rot_deg[0] < 1e-9);
        assert!((e.trans_cm[1] - 3.0).abs() < 1e-9 && (e.trans_mean_cm - 1.0).abs() < 1e-9);
        assert!((e.geodesic_deg - 1.0).abs() < 1e-9);
        // The signs survive in the signed fields: -3 cm in y, -1 deg in yaw.
        let under =
            gt * Se3::from_euler_xyz(0.0, 0.0, -1f64.to_radians(), DVec3::new(0.0, -0.03, 0.0));
        let e = calib_error(&gt, &under);
        assert!(
            (e.trans_signed_cm[1] + 3.0).abs() < 1e-9 && (e.rot_signed_deg[2] + 1.0).abs() < 1e-9
        );
        assert_eq!(e.trans_signed_cm.map(f64::abs), e.trans_cm);
        assert_eq!(e.rot_signed_deg.map(f64::abs), e.rot_deg);
        let s = stats(&[3.0, 1.0, 2.0]);
        assert_eq!((s.median, s.max, s.mean), (2.0, 3.0, 2.0));
    }
}

/// Flow accuracy at valid LiDAR pixels (the network crate measures it; the evaluation reports it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FlowMetrics {
    /// Mean end-point error, pixels.
    pub epe: f64,
    /// Fraction of pixels with EPE under 1 and 3 pixels.
    pub px1: f64,
    pub px3: f64,
    /// Valid pixels counted.
    pub pixels: f64,
}

/// Pixel-weighted mean of several batches' metrics.
pub fn combine(ms: &[FlowMetrics]) -> FlowMetrics {
    let n: f64 = ms.iter().map(|m| m.pixels).sum();
    if n == 0.0 {
        return FlowMetrics::default();
    }
    let w = |f: fn(&FlowMetrics) -> f64| ms.iter().map(|m| f(m) * m.pixels).sum::<f64>() / n;
    FlowMetrics {
        epe: w(|m| m.epe),
        px1: w(|m| m.px1),
        px3: w(|m| m.px3),
        pixels: n,
    }
}
