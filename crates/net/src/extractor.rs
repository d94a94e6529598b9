//! The depth encoders: a ResNet-FPN to 1/8 resolution as in SEA-RAFT (7x7 stride-2 stem without
//! max-pool, three stages of basic residual blocks at strides 1, 2, 2, a 1x1 output conv).
//! The feature encoder uses instance norm (features for matching should not depend on the
//! batch); the context encoder uses batch norm, as in the authors' code.
use tch::nn::{self, ModuleT};
use tch::Tensor;

/// Normalisation inside an encoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Norm {
    Instance,
    Batch,
}

/// A normalisation layer; instance norm has no parameters (SEA-RAFT's InstanceNorm2d).
#[derive(Debug)]
pub enum NormLayer {
    Instance,
    Batch(nn::BatchNorm),
}

impl NormLayer {
    pub fn new(p: nn::Path, norm: Norm, dim: i64) -> Self {
        match norm {
            Norm::Instance => NormLayer::Instance,
            Norm::Batch => NormLayer::Batch(nn::batch_norm2d(p, dim, Default::default())),
        }
    }
}

impl ModuleT for NormLayer {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        match self {
            NormLayer::Instance => {
                xs.instance_norm::<Tensor>(None, None, None, None, true, 0.1, 1e-5, false)
            }
            NormLayer::Batch(b) => b.forward_t(xs, train),
        }
    }
}

pub fn conv(p: nn::Path, cin: i64, cout: i64, k: i64, stride: i64) -> nn::Conv2D {
    nn::conv2d(
        p,
        cin,
        cout,
        k,
        nn::ConvConfig {
            stride,
            padding: k / 2,
            ..Default::default()
        },
    )
}

/// conv3x3-norm-relu, conv3x3-norm-relu, with a 1x1 conv + norm shortcut when the shape
/// changes; relu(x + y).
#[derive(Debug)]
pub struct BasicBlock {
    conv1: nn::Conv2D,
    norm1: NormLayer,
    conv2: nn::Conv2D,
    norm2: NormLayer,
    downsample: Option<(nn::Conv2D, NormLayer)>,
    /// Per-channel scale of the residual branch (`NetConfig::block_scale`).
    scale: Option<Tensor>,
}

impl BasicBlock {
    pub fn new(
        p: nn::Path,
        cin: i64,
        cout: i64,
        stride: i64,
        norm: Norm,
        block_scale: bool,
    ) -> Self {
        let downsample = (stride != 1 || cin != cout).then(|| {
            (
                conv(&p / "downsample" / "0", cin, cout, 1, stride),
                NormLayer::new(&p / "downsample" / "1", norm, cout),
            )
        });
        BasicBlock {
            conv1: conv(&p / "conv1", cin, cout, 3, stride),
            norm1: NormLayer::new(&p / "norm1", norm, cout),
            conv2: conv(&p / "conv2", cout, cout, 3, 1),
            norm2: NormLayer::new(&p / "norm2", norm, cout),
            downsample,
            scale: block_scale.then(|| p.var("scale", &[1, cout, 1, 1], nn::Init::Const(1.0))),
        }
    }
}

impl ModuleT for BasicBlock {
    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let y = self.norm1.forward_t(&x.apply(&self.conv1), train).relu();
        let mut y = self.norm2.forward_t(&y.apply(&self.conv2), train).relu();
        if let Some(g) = &self.scale {
            // Not `*=` (tch's in-place mul_): the ReLU's backward needs `y`.
            #[allow(clippy::assign_op_pattern)]
            {
                y = y * g;
            }
        }
        let x = match &self.downsample {
            Some((c, n)) => n.forward_t(&x.apply(c), train),
            None => x.shallow_clone(),
        };
        (x + y).relu()
    }
}

/// ResNet-FPN encoder to 1/8 resolution.
#[derive(Debug)]
pub struct ResNetFpn {
    conv1: nn::Conv2D,
    norm1: NormLayer,
    layers: Vec<Vec<BasicBlock>>,
    conv2: nn::Conv2D,
}

impl ResNetFpn {
    pub fn new(
        p: nn::Path,
        in_channels: i64,
        blocks: [usize; 3],
        widths: [i64; 3],
        out_dim: i64,
        norm: Norm,
        block_scale: bool,
    ) -> Self {
        let mut layers = vec![];
        let mut cin = widths[0];
        for (i, (&n, &w)) in blocks.iter().zip(widths.iter()).enumerate() {
            let stride = if i == 0 { 1 } else { 2 };
            let lp = &p / format!("layer{}", i + 1);
            let layer = (0..n)
                .map(|b| {
                    let s = if b == 0 { stride } else { 1 };
                    let blk = BasicBlock::new(&lp / b, cin, w, s, norm, block_scale);
                    cin = w;
                    blk
                })
                .collect();
            layers.push(layer);
        }
        ResNetFpn {
            conv1: conv(&p / "conv1", in_channels, widths[0], 7, 2),
            norm1: NormLayer::new(&p / "norm1", norm, widths[0]),
            layers,
            conv2: conv(&p / "conv2", cin, out_dim, 1, 1),
        }
    }

    /// Width of the stem's output (what a reliability map must match).
    pub fn stem_width(&self) -> i64 {
        self.conv1.ws.size()[0]
    }

    /// Encodes `x` [B, C, H, W] to [B, out_dim, H/8, W/8]. `stem_gain` [B, stem, H/2, W/2]
    /// multiplies the stem's output (the reliability map of the LiDAR branch).
    pub fn forward_with(&self, x: &Tensor, stem_gain: Option<&Tensor>, train: bool) -> Tensor {
        let mut y = self.norm1.forward_t(&x.apply(&self.conv1), train).relu();
        if let Some(g) = stem_gain {
            // Not `*=`: in tch that is the in-place mul_, and the ReLU's backward needs `y`.
            #[allow(clippy::assign_op_pattern)]
            {
                y = y * g;
            }
        }
        for layer in &self.layers {
            for blk in layer {
                y = blk.forward_t(&y, train);
            }
        }
        y.apply(&self.conv2)
    }
}

impl ModuleT for ResNetFpn {
    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        self.forward_with(x, None, train)
    }
}
