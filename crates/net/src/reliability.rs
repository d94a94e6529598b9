//! The reliability map (paper section 3.3, the authors' code): the sparse LiDAR depth goes
//! through a 7x7 stride-2 conv, batch norm and ReLU, and the result multiplies the LiDAR
//! branch's stem features element-wise, so features from pixels that IP-Basic only guessed
//! can be damped where no real return backs them.
use super::extractor::conv;
use tch::nn::{self, ModuleT};
use tch::Tensor;

#[derive(Debug)]
pub struct ReliabilityMap {
    conv: nn::Conv2D,
    norm: nn::BatchNorm,
}

impl ReliabilityMap {
    pub fn new(p: nn::Path, stem_width: i64) -> Self {
        ReliabilityMap {
            conv: conv(&p / "conv", 1, stem_width, 7, 2),
            norm: nn::batch_norm2d(&p / "norm", stem_width, Default::default()),
        }
    }
}

impl ModuleT for ReliabilityMap {
    /// `sparse` [B, 1, H, W] (normalised log depth) to [B, stem, H/2, W/2].
    fn forward_t(&self, sparse: &Tensor, train: bool) -> Tensor {
        self.norm.forward_t(&sparse.apply(&self.conv), train).relu()
    }
}
