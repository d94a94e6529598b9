//! Training losses over the network's iterations, at valid LiDAR pixels only.
//!
//! With the Laplace NLL of a 2-D flow with one shared variance sigma^2 (log-variance s),
//! `L(s) = log(2 sigma^2) + sqrt(2 / sigma^2) * |f_gt - mu|_1` (the sum of the two
//! components' `log(sqrt(2 sigma^2)) + sqrt(2 / sigma^2) |x - mu|`):
//!
//! - **PWSF** (the paper's equation 4): `(1 - alpha) L(log 2) + alpha L(s)`, i.e. plain L1
//!   (plus a constant) where the network calls a pixel an inlier, variance-weighted NLL where
//!   it calls it an outlier. The paper prints the log term as `log(1 / (2 sigma^2))`; with that
//!   sign the loss falls without bound as sigma grows, so we use the NLL's own sign.
//! - **L1**: `|f_gt - mu|_1`.
//! - **NLL**: `L(s)`.
//! - **Mixture** (SEA-RAFT, the authors' code): `-log((1 - alpha) p(f | 2) + alpha p(f | sigma^2))`
//!   with the second component at least as wide as the first
//!   ([`Prediction::mixture_log_var`]; [`learned_log_var`] is the one mapping the loss and
//!   inference share).
//!
//! The total is `sum_i gamma^(N - i) L_i` over the N + 1 predictions.
pub use super::config::LossKind;
use super::model::Prediction;
use std::f64::consts::LN_2;
use tch::{Kind, Tensor};

/// `L(s)` per pixel: [B, 1, H, W].
fn laplace_nll(abs_err: &Tensor, log_var: &Tensor) -> Tensor {
    (log_var + LN_2) + abs_err * (log_var * -0.5).exp() * 2f64.sqrt()
}

/// The learned log-variance as `kind` trains it (the mixture's wide component, or the one
/// distribution of NLL / PWSF): what inference reads as the network's uncertainty.
pub fn learned_log_var(kind: LossKind, pred: &Prediction, log_var_range: (f64, f64)) -> Tensor {
    let (lo, hi) = log_var_range;
    match kind {
        LossKind::Mixture => pred.mixture_log_var(hi),
        LossKind::L1 | LossKind::Nll | LossKind::Pwsf => pred.log_var(lo, hi),
    }
}

/// The per-pixel loss of one prediction [B, 1, H, W].
pub fn pixel_loss(
    kind: LossKind,
    pred: &Prediction,
    flow_gt: &Tensor,
    log_var_range: (f64, f64),
) -> Tensor {
    let abs_err = (&pred.flow - flow_gt)
        .abs()
        .sum_dim_intlist(1, true, Kind::Float);
    let learned = || learned_log_var(kind, pred, log_var_range);
    match kind {
        LossKind::L1 => abs_err,
        LossKind::Nll => laplace_nll(&abs_err, &learned()),
        LossKind::Pwsf => {
            let alpha = pred.alpha_logit().sigmoid();
            let fixed = &abs_err + 2.0 * LN_2; // L(log 2)
            (1.0 - &alpha) * fixed + alpha * laplace_nll(&abs_err, &learned())
        }
        LossKind::Mixture => {
            let a = pred.alpha_logit();
            let inlier = a.neg().log_sigmoid() - (&abs_err + 2.0 * LN_2);
            let outlier = a.log_sigmoid() - laplace_nll(&abs_err, &learned());
            Tensor::stack(&[inlier, outlier], 0)
                .logsumexp([0], false)
                .neg()
        }
    }
}

/// Mean of a per-pixel map over valid pixels (`valid` [B, 1, H, W] of 0/1 floats).
pub fn masked_mean(x: &Tensor, valid: &Tensor) -> Tensor {
    (x * valid).sum(Kind::Float) / valid.sum(Kind::Float).clamp_min(1.0)
}

/// The exponentially weighted sequence loss over all predictions.
pub fn sequence_loss(
    kind: LossKind,
    preds: &[Prediction],
    flow_gt: &Tensor,
    valid: &Tensor,
    gamma: f64,
    log_var_range: (f64, f64),
) -> Tensor {
    let n = preds.len() as i32 - 1;
    let mut total = Tensor::zeros([], (Kind::Float, flow_gt.device()));
    for (i, p) in preds.iter().enumerate() {
        let w = gamma.powi(n - i as i32);
        let l = masked_mean(&pixel_loss(kind, p, flow_gt, log_var_range), valid);
        // Not `+=` (tch's in-place add_ on a tensor outside the graph): a new node each time.
        #[allow(clippy::assign_op_pattern)]
        {
            total = total + l * w;
        }
    }
    total
}
