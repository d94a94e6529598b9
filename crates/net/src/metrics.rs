//! Flow metrics at valid LiDAR pixels, one function for the trainer and the evaluator.
use tch::{Kind, Tensor};
pub use unicalib_calib::metrics::{combine, FlowMetrics};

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
