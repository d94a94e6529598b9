//! The iterative update block (SEA-RAFT style): a RAFT motion encoder turns correlation
//! samples and the current flow into motion features; ConvNeXt blocks on [hidden, context,
//! motion] update the hidden state (no GRU); heads predict the flow delta with the
//! distribution parameters and the convex-upsampling mask.
use super::extractor::conv;
use tch::nn::{self, Module};
use tch::Tensor;

#[derive(Debug)]
pub struct MotionEncoder {
    convc1: nn::Conv2D,
    convc2: nn::Conv2D,
    convf1: nn::Conv2D,
    convf2: nn::Conv2D,
    conv: nn::Conv2D,
}

impl MotionEncoder {
    /// `dim` motion features (the last 2 of them are the flow itself).
    pub fn new(p: nn::Path, corr_channels: i64, dim: i64) -> Self {
        MotionEncoder {
            convc1: conv(&p / "convc1", corr_channels, 2 * dim, 1, 1),
            convc2: conv(&p / "convc2", 2 * dim, dim + dim / 2, 3, 1),
            convf1: conv(&p / "convf1", 2, dim, 7, 1),
            convf2: conv(&p / "convf2", dim, dim / 2, 3, 1),
            conv: conv(&p / "conv", 2 * dim, dim - 2, 3, 1),
        }
    }

    pub fn forward(&self, flow: &Tensor, corr: &Tensor) -> Tensor {
        let c = corr.apply(&self.convc1).relu().apply(&self.convc2).relu();
        let f = flow.apply(&self.convf1).relu().apply(&self.convf2).relu();
        let m = Tensor::cat(&[c, f], 1).apply(&self.conv).relu();
        Tensor::cat(&[m, flow.shallow_clone()], 1)
    }
}

/// Depthwise 7x7, LayerNorm over channels, 4x MLP with GELU, layer scale, residual, then a
/// 1x1 conv to the output width.
#[derive(Debug)]
pub struct ConvNextBlock {
    dwconv: nn::Conv2D,
    norm: nn::LayerNorm,
    pwconv1: nn::Linear,
    pwconv2: nn::Linear,
    gamma: Tensor,
    last: nn::Conv2D,
}

impl ConvNextBlock {
    pub fn new(p: nn::Path, dim: i64, out_dim: i64) -> Self {
        ConvNextBlock {
            dwconv: nn::conv2d(
                &p / "dwconv",
                dim,
                dim,
                7,
                nn::ConvConfig {
                    padding: 3,
                    groups: dim,
                    ..Default::default()
                },
            ),
            norm: nn::layer_norm(
                &p / "norm",
                vec![dim],
                nn::LayerNormConfig {
                    eps: 1e-6,
                    ..Default::default()
                },
            ),
            pwconv1: nn::linear(&p / "pwconv1", dim, 4 * out_dim, Default::default()),
            pwconv2: nn::linear(&p / "pwconv2", 4 * out_dim, dim, Default::default()),
            gamma: p.var("gamma", &[dim], nn::Init::Const(1e-6)),
            last: conv(&p / "final", dim, out_dim, 1, 1),
        }
    }
}

impl Module for ConvNextBlock {
    fn forward(&self, x: &Tensor) -> Tensor {
        let y = x
            .apply(&self.dwconv)
            .permute([0, 2, 3, 1])
            .apply(&self.norm)
            .apply(&self.pwconv1)
            .gelu("none")
            .apply(&self.pwconv2)
            * &self.gamma;
        (x + y.permute([0, 3, 1, 2])).apply(&self.last)
    }
}

/// Predicts 4 channels per pixel at 1/8: flow (2), log-variance (1), outlier logit (1).
#[derive(Debug)]
pub struct FlowHead {
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
}

impl FlowHead {
    pub fn new(p: nn::Path, dim: i64, hidden: i64) -> Self {
        FlowHead {
            conv1: conv(&p / "conv1", dim, hidden, 3, 1),
            // Zero-initialised: the first predictions are zero flow and unit variance, not
            // random hundreds of pixels that the first steps would have to unlearn.
            conv2: nn::conv2d(
                &p / "conv2",
                hidden,
                4,
                3,
                nn::ConvConfig {
                    padding: 1,
                    ws_init: nn::Init::Const(0.0),
                    bs_init: nn::Init::Const(0.0),
                    ..Default::default()
                },
            ),
        }
    }
}

impl Module for FlowHead {
    fn forward(&self, x: &Tensor) -> Tensor {
        x.apply(&self.conv1).relu().apply(&self.conv2)
    }
}

/// The convex-upsampling mask head: 9 weights for each of the 8x8 sub-pixels.
#[derive(Debug)]
pub struct MaskHead {
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
}

impl MaskHead {
    pub fn new(p: nn::Path, dim: i64) -> Self {
        MaskHead {
            conv1: conv(&p / "0", dim, 2 * dim, 3, 1),
            conv2: conv(&p / "2", 2 * dim, 64 * 9, 1, 1),
        }
    }
}

impl Module for MaskHead {
    fn forward(&self, x: &Tensor) -> Tensor {
        // Scaled by 0.25 as in RAFT, so the initial softmax is nearly uniform.
        x.apply(&self.conv1).relu().apply(&self.conv2) * 0.25
    }
}

#[derive(Debug)]
pub struct UpdateBlock {
    encoder: MotionEncoder,
    refine: Vec<ConvNextBlock>,
}

impl UpdateBlock {
    pub fn new(p: nn::Path, corr_channels: i64, hidden: i64, context: i64, blocks: usize) -> Self {
        let motion = context;
        UpdateBlock {
            encoder: MotionEncoder::new(&p / "encoder", corr_channels, motion),
            refine: (0..blocks)
                .map(|i| ConvNextBlock::new(&p / "refine" / i, hidden + context + motion, hidden))
                .collect(),
        }
    }

    /// The new hidden state.
    pub fn forward(&self, net: &Tensor, context: &Tensor, corr: &Tensor, flow: &Tensor) -> Tensor {
        let motion = self.encoder.forward(flow, corr);
        let inp = Tensor::cat(&[context.shallow_clone(), motion], 1);
        let mut net = net.shallow_clone();
        for blk in &self.refine {
            net = blk.forward(&Tensor::cat(&[net, inp.shallow_clone()], 1));
        }
        net
    }
}
