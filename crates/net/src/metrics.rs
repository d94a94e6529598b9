//! Flow metrics at valid LiDAR pixels, one function for the trainer and the evaluator.
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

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

/// EPE, 1px and 3px accuracy of `flow` [B, 2, H, W] against `flow_gt` where `valid` [B, 1, H, W].
pub fn flow_metrics(flow: &Tensor, flow_gt: &Tensor, valid: &Tensor) -> FlowMetrics {
    tch::no_grad(|| {
        let epe = (flow - flow_gt)
            .square()
            .sum_dim_intlist(1, true, Kind::Float)
            .sqrt();
        let n = valid.sum(Kind::Double).double_value(&[]);
        if n == 0.0 {
            return FlowMetrics::default();
        }
        let mean = |t: &Tensor| (t * valid).sum(Kind::Double).double_value(&[]) / n;
        FlowMetrics {
            epe: mean(&epe),
            px1: mean(&epe.lt(1.0).to_kind(Kind::Float)),
            px3: mean(&epe.lt(3.0).to_kind(Kind::Float)),
            pixels: n,
        }
    })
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
