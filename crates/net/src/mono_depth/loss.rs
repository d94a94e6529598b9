//! The depth network's loss: the scale-invariant log loss (Eigen et al.; `lambda` below 1
//! keeps part of the scale in it) per image, gradient matching of the log-depth error at
//! three scales (MiDaS's: sharp and placed boundaries), and the sky's binary cross-entropy.
use super::config::MonoDepthConfig;
use super::model::DepthPrediction;
use tch::{Kind, Reduction, Tensor};

/// The terms of one batch's loss (the total is what is minimised).
#[derive(Debug)]
pub struct DepthLoss {
    pub total: Tensor,
    pub silog: f64,
    pub gradient: f64,
    pub sky: f64,
}

/// Depths beyond this are trained as this, metres: past the range the estimator reports,
/// only "far" matters.
const FAR_M: f64 = 200.0;

/// The loss of `p` against ground truth `depth` ([B, 1, H, W], 0: sky) seen through cameras of
/// `focal_scale` ([B]).
pub fn depth_loss(
    p: &DepthPrediction,
    depth: &Tensor,
    focal_scale: &Tensor,
    cfg: &MonoDepthConfig,
) -> DepthLoss {
    let valid = depth.gt(0.0).to_kind(Kind::Float);
    let target = depth.clamp(0.5, FAR_M).log() - focal_scale.log().view([-1, 1, 1, 1]);
    let d = (&p.log_depth - target) * &valid;
    let n = valid
        .sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float)
        .clamp_min(1.0);
    let mean = d.sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float) / &n;
    let mean_sq = d
        .square()
        .sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float)
        / &n;
    let silog = (mean_sq - mean.square() * cfg.silog_lambda)
        .clamp_min(1e-8)
        .sqrt()
        .mean(Kind::Float);
    let gradient = [1i64, 2, 4]
        .iter()
        .map(|&s| gradient_term(&d, &valid, s))
        .fold(Tensor::zeros([], (Kind::Float, d.device())), |a, b| a + b);
    let sky = p.sky_logit.binary_cross_entropy_with_logits::<Tensor>(
        &depth.eq(0.0).to_kind(Kind::Float),
        None,
        None,
        Reduction::Mean,
    );
    let total = &silog + &gradient * cfg.gradient_weight + &sky * cfg.sky_weight;
    DepthLoss {
        silog: silog.double_value(&[]),
        gradient: gradient.double_value(&[]),
        sky: sky.double_value(&[]),
        total,
    }
}

/// Mean |horizontal and vertical difference| of the error `d` over pixel pairs both valid, on
/// every `s`-th pixel.
fn gradient_term(d: &Tensor, valid: &Tensor, s: i64) -> Tensor {
    let (d, v) = (
        d.slice(2, 0, None, s).slice(3, 0, None, s),
        valid.slice(2, 0, None, s).slice(3, 0, None, s),
    );
    let pair = |t: &Tensor, dim: i64| {
        let len = t.size()[dim as usize];
        (t.narrow(dim, 1, len - 1), t.narrow(dim, 0, len - 1))
    };
    let mut sum = Tensor::zeros([], (Kind::Float, d.device()));
    let mut count = Tensor::zeros([], (Kind::Float, d.device()));
    for dim in [2, 3] {
        let ((d1, d0), (v1, v0)) = (pair(&d, dim), pair(&v, dim));
        let both = v1 * v0;
        sum += ((d1 - d0).abs() * &both).sum(Kind::Float);
        count += both.sum(Kind::Float);
    }
    sum / count.clamp_min(1.0)
}
