//! The depth network: a U-Net. Five encoder levels (a stride-2 conv-BN-ReLU then a
//! conv-BN-ReLU, to 1/32 resolution), a decoder that upsamples, concatenates the skip and
//! convolves back to half resolution, and a head with two outputs: the canonical camera's log
//! depth and the sky's logit, upsampled to the input size.
use super::config::MonoDepthConfig;
use crate::extractor::conv;
use tch::nn::{self, ModuleT};
use tch::{Kind, Tensor};

/// Log depth the head's zero output means (20 m): training starts near typical depths.
pub const LOG_DEPTH_OFFSET: f64 = 3.0;

/// conv-BN-ReLU.
#[derive(Debug)]
struct ConvBn {
    conv: nn::Conv2D,
    bn: nn::BatchNorm,
}

impl ConvBn {
    fn new(p: nn::Path, cin: i64, cout: i64, stride: i64) -> Self {
        ConvBn {
            conv: conv(&p / "conv", cin, cout, 3, stride),
            bn: nn::batch_norm2d(&p / "bn", cout, Default::default()),
        }
    }
    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        self.bn.forward_t(&x.apply(&self.conv), train).relu()
    }
}

/// The network; its variables are named `enc.<level>.{0,1}.*`, `dec.<level>.*`, `head.*`.
#[derive(Debug)]
pub struct MonoDepthNet {
    encoder: Vec<(ConvBn, ConvBn)>,
    decoder: Vec<ConvBn>,
    head: nn::Conv2D,
    pub config: MonoDepthConfig,
}

/// What the network predicts at the input size.
#[derive(Debug)]
pub struct DepthPrediction {
    /// Log depth for the canonical camera, [B, 1, H, W].
    pub log_depth: Tensor,
    /// Sky logit, [B, 1, H, W].
    pub sky_logit: Tensor,
}

impl MonoDepthNet {
    pub fn new(p: &nn::Path, config: &MonoDepthConfig) -> Self {
        let c = config.channels;
        let mut cin = 3;
        let encoder = (0..5)
            .map(|l| {
                let q = p / "enc" / l;
                let level = (
                    ConvBn::new(&q / 0, cin, c[l], 2),
                    ConvBn::new(&q / 1, c[l], c[l], 1),
                );
                cin = c[l];
                level
            })
            .collect();
        // From 1/32 up to 1/2: level l takes the coarser level's output and level l's skip.
        let decoder = (0..4)
            .rev()
            .map(|l| ConvBn::new(p / "dec" / l, c[l + 1] + c[l], c[l], 1))
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        let head = conv(p / "head", c[0], 2, 3, 1);
        MonoDepthNet {
            encoder,
            decoder,
            head,
            config: config.clone(),
        }
    }

    /// `rgb`: [B, 3, H, W] at the input size, values in [0, 1].
    pub fn forward_t(&self, rgb: &Tensor, train: bool) -> DepthPrediction {
        let (h, w) = (rgb.size()[2], rgb.size()[3]);
        let mut x = (rgb - 0.45) / 0.25;
        let mut skips = vec![];
        for (a, b) in &self.encoder {
            x = b.forward_t(&a.forward_t(&x, train), train);
            skips.push(x.shallow_clone());
        }
        let mut y = skips.pop().expect("five levels");
        for (l, dec) in self.decoder.iter().enumerate().rev() {
            let skip = &skips[l];
            let up = y.upsample_bilinear2d([skip.size()[2], skip.size()[3]], false, None, None);
            y = dec.forward_t(&Tensor::cat(&[up, skip.shallow_clone()], 1), train);
        }
        let out = y
            .apply(&self.head)
            .upsample_bilinear2d([h, w], false, None, None);
        DepthPrediction {
            log_depth: out.narrow(1, 0, 1) + LOG_DEPTH_OFFSET,
            sky_logit: out.narrow(1, 1, 1),
        }
    }
}

/// Metric depth from a prediction: the canonical depth times `focal_scale` (`f /
/// f_canonical`, [B] or broadcastable), none (0) on the sky and beyond `max_depth`.
pub fn metric_depth(p: &DepthPrediction, focal_scale: &Tensor, cfg: &MonoDepthConfig) -> Tensor {
    let d = p.log_depth.exp() * focal_scale.view([-1, 1, 1, 1]);
    let sky = p.sky_logit.sigmoid().gt(cfg.sky_threshold);
    let far = d.gt(cfg.max_depth);
    d.masked_fill(&sky.logical_or(&far), 0.0)
        .to_kind(Kind::Float)
}
