//! The UniCalib network: unified depth encoder (+ reliability map on the LiDAR branch),
//! context encoder, correlation pyramid, iterative updates and convex x8 upsampling. The
//! forward pass returns every iteration's prediction (the context's initial flow first).
use super::config::NetConfig;
use super::corr::CorrPyramid;
use super::extractor::{conv, Norm, ResNetFpn};
use super::reliability::ReliabilityMap;
use super::update::{FlowHead, MaskHead, UpdateBlock};
use crate::error::NetError;
use tch::nn::{self, Module, ModuleT};
use tch::{Device, Kind, Tensor};

/// The network's inputs, normalised log depth in [-1, 1] ([`unicalib_calib::depth::normalize_log_depth`]),
/// all [B, 1, H, W] with H and W multiples of 8.
#[derive(Debug)]
pub struct NetInput {
    /// Completed (dense) LiDAR depth under the initial extrinsic.
    pub lidar_dense: Tensor,
    /// Sparse LiDAR depth (-1 where no point), for the reliability map.
    pub lidar_sparse: Tensor,
    /// Camera depth (from a monocular estimator).
    pub camera: Tensor,
}

/// One iteration's prediction at full resolution.
#[derive(Debug)]
pub struct Prediction {
    /// Flow mean (du, dv) in pixels [B, 2, H, W]: where each LiDAR pixel's point should be.
    pub flow: Tensor,
    /// Raw distribution channels [B, 2, H, W]: log-variance (unclamped) and outlier logit.
    pub info: Tensor,
}

impl Prediction {
    /// log sigma^2, clamped to the configured range.
    pub fn log_var(&self, min: f64, max: f64) -> Tensor {
        self.info.narrow(1, 0, 1).clamp(min, max)
    }

    /// log sigma^2 of the mixture's learned (wide) component: `ln 2 + softplus(raw)`, at
    /// least the fixed component's ln 2 and clamped above at `max`. Smooth, not a clamp at
    /// ln 2: a clamp has no gradient below it, and a head that starts near 0 never leaves
    /// it (the component then stays at the fixed one's b = 1, and the variance and alpha
    /// learn nothing).
    pub fn mixture_log_var(&self, max: f64) -> Tensor {
        (self.info.narrow(1, 0, 1).softplus() + std::f64::consts::LN_2).clamp_max(max)
    }

    pub fn alpha_logit(&self) -> Tensor {
        self.info.narrow(1, 1, 1)
    }
}

/// Camera-branch features of earlier eval-mode calls, for later calls of the same network on
/// the same camera maps: the passes of a cascade that repeat a stage see one camera depth (it
/// does not depend on the extrinsic estimate), so its encoding need not run again. Only the
/// camera's features are kept (the LiDAR maps and the context change every pass); an entry
/// is used only when the camera maps are equal, so the digits are those of a fresh encoding.
#[derive(Debug, Default)]
pub struct CameraFeatureCache {
    /// Address of the network the entries belong to; another network clears them.
    network: usize,
    /// (camera maps, their features).
    entries: Vec<(Tensor, Tensor)>,
}

impl CameraFeatureCache {
    /// Camera maps whose features are kept.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn features(
        &mut self,
        net: &UniCalibNet,
        cam: &Tensor,
        encode: impl FnOnce() -> Tensor,
    ) -> Tensor {
        let id = net as *const UniCalibNet as usize;
        if self.network != id {
            self.network = id;
            self.entries.clear();
        }
        if let Some((_, f)) = self
            .entries
            .iter()
            .find(|(c, _)| c.size() == cam.size() && c.equal(cam))
        {
            return f.shallow_clone();
        }
        let f = encode();
        self.entries.push((cam.shallow_clone(), f.shallow_clone()));
        f
    }
}

#[derive(Debug)]
pub struct UniCalibNet {
    pub config: NetConfig,
    fnet: ResNetFpn,
    /// The camera's own encoder when the unified encoder is switched off (ablation).
    fnet_camera: Option<ResNetFpn>,
    reliability: Option<ReliabilityMap>,
    cnet: ResNetFpn,
    init_conv: nn::Conv2D,
    flow_head: FlowHead,
    upsample_weight: MaskHead,
    update: UpdateBlock,
}

impl UniCalibNet {
    pub fn new(p: &nn::Path, c: &NetConfig) -> Self {
        let fd = c.feature_dim;
        let fnet = ResNetFpn::new(
            p / "fnet",
            1,
            c.encoder_blocks,
            c.encoder_widths,
            fd,
            Norm::Instance,
            c.block_scale,
        );
        let fnet_camera = (!c.unified_encoder).then(|| {
            ResNetFpn::new(
                p / "fnet_camera",
                1,
                c.encoder_blocks,
                c.encoder_widths,
                fd,
                Norm::Instance,
                c.block_scale,
            )
        });
        let reliability = c
            .reliability_map
            .then(|| ReliabilityMap::new(p / "reliability", fnet.stem_width()));
        let hc = c.hidden_dim + c.context_dim;
        let cnet = ResNetFpn::new(
            p / "cnet",
            2,
            c.encoder_blocks,
            c.encoder_widths,
            hc,
            Norm::Batch,
            c.block_scale,
        );
        let corr_ch = CorrPyramid::channels(c.corr_levels, c.corr_radius);
        UniCalibNet {
            config: c.clone(),
            fnet,
            fnet_camera,
            reliability,
            cnet,
            init_conv: conv(p / "init_conv", hc, hc, 3, 1),
            flow_head: FlowHead::new(p / "flow_head", c.hidden_dim, 2 * c.hidden_dim),
            upsample_weight: MaskHead::new(p / "upsample_weight", c.hidden_dim),
            update: UpdateBlock::new(
                p / "update_block",
                corr_ch,
                c.hidden_dim,
                c.context_dim,
                c.update_blocks,
            ),
        }
    }

    /// Checks the inputs' shapes: a clear error instead of a libtorch abort.
    pub fn check_input(input: &NetInput) -> Result<(), NetError> {
        let s = input.lidar_dense.size();
        let ok = s.len() == 4
            && s[1] == 1
            && s[2] > 0
            && s[3] > 0
            && s[2] % 8 == 0
            && s[3] % 8 == 0
            && input.lidar_sparse.size() == s
            && input.camera.size() == s;
        if !ok {
            return Err(NetError::Shape {
                expected: "three [B, 1, H, W] maps, H and W multiples of 8".into(),
                actual: format!(
                    "{:?}, {:?}, {:?}",
                    s,
                    input.lidar_sparse.size(),
                    input.camera.size()
                ),
            });
        }
        Ok(())
    }

    /// Runs `iters` refinement iterations; returns iters + 1 predictions.
    pub fn forward_t(&self, input: &NetInput, iters: usize, train: bool) -> Vec<Prediction> {
        self.run(input, iters, train, true, None)
    }

    /// Eval mode, the last iteration's prediction only: the same digits as the last of
    /// [`UniCalibNet::forward_t`], without upsampling the iterations inference throws away.
    pub fn forward_last(&self, input: &NetInput, iters: usize) -> Prediction {
        let mut preds = self.run(input, iters, false, false, None);
        preds.pop().expect("the last prediction")
    }

    /// [`UniCalibNet::forward_last`] taking the camera's features from `cache` where an
    /// earlier call of this network saw the same camera maps (the same digits).
    pub fn forward_last_cached(
        &self,
        input: &NetInput,
        iters: usize,
        cache: &mut CameraFeatureCache,
    ) -> Prediction {
        let mut preds = self.run(input, iters, false, false, Some(cache));
        preds.pop().expect("the last prediction")
    }

    /// The forward pass; `every` upsamples every iteration's flow (training's loss needs them
    /// all), otherwise only the last one's.
    fn run(
        &self,
        input: &NetInput,
        iters: usize,
        train: bool,
        every: bool,
        cache: Option<&mut CameraFeatureCache>,
    ) -> Vec<Prediction> {
        let (ld, cam) = (&input.lidar_dense, &input.camera);
        let [b, _, h, w] = ld.size()[..] else {
            unreachable!("checked by check_input")
        };
        let (h8, w8) = (h / 8, w / 8);

        let cnet = self
            .cnet
            .forward_t(&Tensor::cat(&[ld, cam], 1), train)
            .apply(&self.init_conv);
        let parts = cnet.split_with_sizes([self.config.hidden_dim, self.config.context_dim], 1);
        let (mut net, context) = (parts[0].shallow_clone(), parts[1].shallow_clone());

        let mut preds = Vec::with_capacity(iters + 1);
        let out = self.flow_head.forward(&net);
        let mut flow8 = out.narrow(1, 0, 2);
        if every || iters == 0 {
            let info8 = out.narrow(1, 2, 2);
            let mask = self.upsample_weight.forward(&net);
            preds.push(convex_upsample(&flow8, &info8, &mask));
        }
        if iters == 0 {
            return preds;
        }

        let gain = self
            .reliability
            .as_ref()
            .map(|r| r.forward_t(&input.lidar_sparse, train));
        let f1 = self.fnet.forward_with(ld, gain.as_ref(), train);
        let encode = || {
            self.fnet_camera
                .as_ref()
                .unwrap_or(&self.fnet)
                .forward_t(cam, train)
        };
        let f2 = match cache {
            Some(c) if !train => c.features(self, cam, encode),
            _ => encode(),
        };
        let corr = CorrPyramid::new(&f1, &f2, self.config.corr_levels, self.config.corr_radius);
        let grid = coords_grid(b, h8, w8, ld.device());
        for i in 0..iters {
            // Gradients do not flow through the previous estimate (RAFT).
            flow8 = flow8.detach();
            let c = corr.lookup(&(&grid + &flow8));
            net = self.update.forward(&net, &context, &c, &flow8);
            let out = self.flow_head.forward(&net);
            flow8 = &flow8 + out.narrow(1, 0, 2);
            if every || i + 1 == iters {
                let info8 = out.narrow(1, 2, 2);
                let mask = self.upsample_weight.forward(&net);
                preds.push(convex_upsample(&flow8, &info8, &mask));
            }
        }
        preds
    }
}

/// Pixel coordinates (x, y) [B, 2, H, W].
pub fn coords_grid(b: i64, h: i64, w: i64, device: Device) -> Tensor {
    let opts = (Kind::Float, device);
    let ys = Tensor::arange(h, opts)
        .view([1, 1, h, 1])
        .expand([b, 1, h, w], false);
    let xs = Tensor::arange(w, opts)
        .view([1, 1, 1, w])
        .expand([b, 1, h, w], false);
    Tensor::cat(&[xs, ys], 1)
}

/// Convex x8 upsampling: every full-resolution pixel is a softmax-weighted combination of the
/// 3x3 coarse neighbours; flow is scaled by 8 into full-resolution pixels, info is not.
pub fn convex_upsample(flow8: &Tensor, info8: &Tensor, mask: &Tensor) -> Prediction {
    let [b, _, h, w] = flow8.size()[..] else {
        unreachable!()
    };
    let mask = mask
        .view(&[b, 1, 9, 8, 8, h, w][..])
        .softmax(2, Kind::Float);
    let up = |x: &Tensor, c: i64| {
        let u = x
            .im2col([3, 3], [1, 1], [1, 1], [1, 1])
            .view(&[b, c, 9, 1, 1, h, w][..]);
        (&mask * u)
            .sum_dim_intlist(2, false, Kind::Float)
            .permute([0, 1, 4, 2, 5, 3])
            .reshape([b, c, 8 * h, 8 * w])
    };
    Prediction {
        flow: up(&(flow8 * 8.0), 2),
        info: up(info8, 2),
    }
}

/// Trainable parameter count.
pub fn parameter_count(vs: &nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}
