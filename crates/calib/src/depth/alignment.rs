//! A monocular estimator's output as metric depth. Many estimators give depth only up to a
//! scale (relative depth) or an affine-invariant inverse depth (disparity up to scale and
//! shift, MiDaS and Depth Anything's relative models); the LiDAR fixes the unknowns: each
//! point projected under the initial extrinsic is a metric sample of the map.
//!
//! Relative depth: the scale is the median of LiDAR depth over map depth. Disparity: the
//! scale and shift map disparity to 1 / depth by least squares, refitted once without the
//! pairs whose residual exceeds three median absolute deviations (points on the wrong side of
//! an edge under an initial extrinsic that is a few pixels off).
use serde::{Deserialize, Serialize};

/// What a depth map holds (`--camera-depth-kind`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DepthKind {
    /// Metres.
    Metric,
    /// Depth up to an unknown scale.
    Relative,
    /// Inverse depth up to an unknown scale and shift.
    Disparity,
}

/// Why a map cannot be made metric.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AlignmentError {
    #[error("too few LiDAR points on the depth map to fit its {what}: {actual} of {required}")]
    InsufficientCorrespondences {
        what: &'static str,
        required: usize,
        actual: usize,
    },
    #[error("the fit maps the depth map to no positive depth (scale {scale}, shift {shift})")]
    Degenerate { scale: f64, shift: f64 },
}

/// The fewest LiDAR samples a fit takes.
pub const MIN_SAMPLES: usize = 50;

/// How a map became metric: `metric = 1 / (scale x disparity + shift)` or `scale x depth`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Alignment {
    pub kind: DepthKind,
    pub scale: f64,
    pub shift: f64,
    /// LiDAR samples the final fit used.
    pub samples: usize,
}

/// Makes `map` metric in place from `samples` (pixel index, LiDAR depth in metres); values
/// of 0 or below (no estimate) stay 0. A metric map is left as it is.
pub fn align(
    map: &mut [f32],
    kind: DepthKind,
    samples: &[(usize, f32)],
) -> Result<Alignment, AlignmentError> {
    let pairs: Vec<(f64, f64)> = samples
        .iter()
        .filter_map(|&(i, z)| {
            let v = *map.get(i)? as f64;
            (v > 0.0 && v.is_finite() && z > 0.0 && z.is_finite()).then_some((v, z as f64))
        })
        .collect();
    let need = |what| {
        if pairs.len() < MIN_SAMPLES {
            return Err(AlignmentError::InsufficientCorrespondences {
                what,
                required: MIN_SAMPLES,
                actual: pairs.len(),
            });
        }
        Ok(())
    };
    let a = match kind {
        DepthKind::Metric => Alignment {
            kind,
            scale: 1.0,
            shift: 0.0,
            samples: 0,
        },
        DepthKind::Relative => {
            need("scale")?;
            let mut r: Vec<f64> = pairs.iter().map(|(v, z)| z / v).collect();
            Alignment {
                kind,
                scale: median(&mut r),
                shift: 0.0,
                samples: pairs.len(),
            }
        }
        DepthKind::Disparity => {
            need("scale and shift")?;
            let inv: Vec<(f64, f64)> = pairs.iter().map(|(v, z)| (*v, 1.0 / z)).collect();
            let (s, t) = least_squares(&inv);
            let mut res: Vec<f64> = inv.iter().map(|(x, y)| (s * x + t - y).abs()).collect();
            let cut = 3.0 * median(&mut res.clone()).max(1e-12);
            let kept: Vec<(f64, f64)> = inv
                .iter()
                .zip(&res)
                .filter(|(_, r)| **r <= cut)
                .map(|(p, _)| *p)
                .collect();
            res.clear();
            let (s, t) = match kept.len() >= MIN_SAMPLES {
                true => least_squares(&kept),
                false => (s, t),
            };
            Alignment {
                kind,
                scale: s,
                shift: t,
                samples: kept.len(),
            }
        }
    };
    let to_metric = |v: f32| -> f32 {
        if !(v > 0.0 && v.is_finite()) {
            return 0.0;
        }
        match kind {
            DepthKind::Metric => v,
            DepthKind::Relative => (a.scale * v as f64) as f32,
            DepthKind::Disparity => {
                let inv = a.scale * v as f64 + a.shift;
                if inv > 0.0 {
                    (1.0 / inv) as f32
                } else {
                    0.0
                }
            }
        }
    };
    let mapped: Vec<f32> = map.iter().map(|&v| to_metric(v)).collect();
    if kind != DepthKind::Metric && !mapped.iter().any(|&d| d > 0.0) {
        return Err(AlignmentError::Degenerate {
            scale: a.scale,
            shift: a.shift,
        });
    }
    map.copy_from_slice(&mapped);
    Ok(a)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// y = s x + t by least squares.
fn least_squares(p: &[(f64, f64)]) -> (f64, f64) {
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let sxx: f64 = p.iter().map(|q| (q.0 - mx) * (q.0 - mx)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let s = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (s, my - s * mx)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map of depths 2-80 m and LiDAR samples of it, every 7th pixel.
    fn scene() -> (Vec<f32>, Vec<(usize, f32)>) {
        let depth: Vec<f32> = (0..4000).map(|i| 2.0 + (i % 397) as f32 * 0.2).collect();
        let samples = (0..4000).step_by(7).map(|i| (i, depth[i])).collect();
        (depth, samples)
    }

    #[test]
    fn a_disparity_map_up_to_scale_and_shift_becomes_the_metric_depth() {
        let (depth, mut samples) = scene();
        let mut map: Vec<f32> = depth.iter().map(|d| 3.0 / d + 0.25).collect();
        // A tenth of the samples on the wrong side of an edge: twice as far.
        for s in samples.iter_mut().step_by(10) {
            s.1 *= 2.0;
        }
        let a = align(&mut map, DepthKind::Disparity, &samples).unwrap();
        assert!(
            (a.scale - 1.0 / 3.0).abs() < 1e-3 && (a.shift + 0.25 / 3.0).abs() < 1e-3,
            "{a:?}"
        );
        for (m, d) in map.iter().zip(&depth) {
            assert!((m / d - 1.0).abs() < 1e-3, "{m} vs {d}");
        }
    }

    #[test]
    fn a_relative_map_takes_the_lidars_scale_and_a_metric_one_is_kept() {
        let (depth, samples) = scene();
        let mut map: Vec<f32> = depth.iter().map(|d| d * 0.037).collect();
        let a = align(&mut map, DepthKind::Relative, &samples).unwrap();
        assert!((a.scale - 1.0 / 0.037).abs() < 1e-3, "{a:?}");
        assert!(map
            .iter()
            .zip(&depth)
            .all(|(m, d)| (m - d).abs() < 1e-3 * d));
        let mut metric = depth.clone();
        align(&mut metric, DepthKind::Metric, &[]).unwrap();
        assert_eq!(metric, depth);
    }

    #[test]
    fn too_few_lidar_samples_is_an_error_naming_the_counts() {
        let (depth, samples) = scene();
        let mut map = depth.clone();
        let e = align(&mut map, DepthKind::Disparity, &samples[..10]).unwrap_err();
        assert_eq!(
            e,
            AlignmentError::InsufficientCorrespondences {
                what: "scale and shift",
                required: MIN_SAMPLES,
                actual: 10
            }
        );
        assert_eq!(map, depth);
    }
}
