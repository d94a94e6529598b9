//! The trained depth network as a camera-depth source: depth maps at the camera's own
//! resolution from its RGB image.
use super::data::{focal_scale, input_rgb};
use super::model::{metric_depth, DepthPrediction, MonoDepthNet};
use super::train::DepthMeta;
use crate::checkpoint;
use crate::NetError;
use std::path::{Path, PathBuf};
use tch::{nn, Device, Tensor};
use unicalib_calib::depth::camera_depth::CameraDepth;
use unicalib_core::error::IoError;
use unicalib_core::io::images::read_rgb_png;
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_core::sensor::PinholeCamera;

/// The bundled depth network's weights (`unicalib train-depth`; docs/simulator.md).
pub const BUNDLED_WEIGHTS: &str = "weights/mono-depth.safetensors";

/// A trained depth network ready for inference.
pub struct LearnedDepth {
    _vs: nn::VarStore,
    pub net: MonoDepthNet,
    pub meta: DepthMeta,
    pub device: Device,
    /// The file the weights came from, for reports.
    pub path: PathBuf,
}

impl LearnedDepth {
    /// Loads a weights file strictly (its own config builds the network).
    pub fn load(path: &Path, device: Device) -> Result<Self, NetError> {
        let (meta, tensors) = checkpoint::read::<DepthMeta>(path)?;
        let (mut vs, net) = {
            let _generator = crate::torch_rng();
            let vs = nn::VarStore::new(device);
            let net = MonoDepthNet::new(&vs.root(), &meta.config);
            (vs, net)
        };
        checkpoint::load_model(path, &mut vs, &tensors)?;
        Ok(LearnedDepth {
            _vs: vs,
            net,
            meta,
            device,
            path: path.into(),
        })
    }

    /// The bundled network ([`BUNDLED_WEIGHTS`]).
    pub fn bundled(device: Device) -> Result<Self, NetError> {
        let path = unicalib_core::bundled::locate(BUNDLED_WEIGHTS)
            .map_err(|e| NetError::Data(e.to_string()))?;
        Self::load(&path, device)
    }

    /// Metric depth of an RGB image (`width` x `height`, row-major) seen by `camera`, at the
    /// image's resolution: the prediction's log depth and sky logit upsampled bilinearly,
    /// then rescaled to the camera's focal length; 0 on the sky and beyond the range.
    pub fn predict(
        &self,
        rgb: &[[u8; 3]],
        width: u32,
        height: u32,
        camera: &PinholeCamera,
    ) -> Result<Vec<f32>, NetError> {
        if rgb.len() != (width as usize) * (height as usize) || width == 0 || height == 0 {
            return Err(NetError::Shape {
                expected: format!("{width}x{height} pixels"),
                actual: format!("{}", rgb.len()),
            });
        }
        let cfg = &self.net.config;
        let scale = focal_scale(camera, cfg) as f32;
        tch::no_grad(|| {
            let x = input_rgb(rgb, width, height, cfg).to_device(self.device);
            let p = self.net.forward_t(&x, false);
            let up = |t: &Tensor| {
                t.upsample_bilinear2d([height as i64, width as i64], false, None, None)
            };
            let full = DepthPrediction {
                log_depth: up(&p.log_depth),
                sky_logit: up(&p.sky_logit),
            };
            let s = Tensor::from_slice(&[scale]).to_device(self.device);
            let d = metric_depth(&full, &s, cfg)
                .flatten(0, -1)
                .to_device(Device::Cpu);
            Ok(Vec::<f32>::try_from(d)?)
        })
    }
}

/// The network over a sequence's images (`image_2/NNNNNN.png`), as a [`CameraDepth`].
pub struct LearnedDepthFiles<'a> {
    pub model: &'a LearnedDepth,
    pub layout: &'a SequenceLayout,
    pub camera: PinholeCamera,
}

impl CameraDepth for LearnedDepthFiles<'_> {
    fn depth(&self, index: u32, width: u32, height: u32) -> Result<Vec<f32>, IoError> {
        let path = self.layout.image(index);
        let (w, h, rgb) = read_rgb_png(&path)?;
        unicalib_calib::depth::camera_depth::check_size(&path, (w, h), (width, height))?;
        self.model
            .predict(&rgb, w, h, &self.camera)
            .map_err(|e| IoError::format(&path, format!("the learned camera depth: {e}")))
    }
}
