//! The depth network's data: frames of rendered sequences at the input size ([`load`]), and
//! batches of them with seeded augmentation ([`batch`]).
use super::config::MonoDepthConfig;
use crate::NetError;
use std::path::Path;
use tch::{Kind, Tensor};
use unicalib_core::hash::Rng;
use unicalib_core::io::images::{read_depth_exr, read_rgb_png};
use unicalib_core::io::sequence::{read_calib, SequenceLayout};
use unicalib_core::sensor::PinholeCamera;

/// One frame at the network's input size.
pub struct DepthFrame {
    /// `<sequence folder>/<frame>`, for reports.
    pub name: String,
    /// RGB, [3, H, W], values in [0, 1].
    pub rgb: Tensor,
    /// Ground-truth depth, [1, H, W], metres (0: sky, nothing hit).
    pub depth: Tensor,
    /// `f / f_canonical`: the camera's focal length at the input size over the canonical one.
    pub focal_scale: f64,
}

/// The focal length of `camera` at the input size over the canonical camera's (the geometric
/// mean of the two axes' scales, as an image whose aspect differs is stretched).
pub fn focal_scale(camera: &PinholeCamera, cfg: &MonoDepthConfig) -> f64 {
    let fx = camera.fx * cfg.input_width as f64 / camera.width as f64;
    let fy = camera.fy * cfg.input_height as f64 / camera.height as f64;
    (fx * fy).sqrt() / cfg.canonical_focal_px
}

/// An RGB image as the network's input: [1, 3, H, W] at the input size (area average).
pub fn input_rgb(rgb: &[[u8; 3]], width: u32, height: u32, cfg: &MonoDepthConfig) -> Tensor {
    let flat: Vec<u8> = rgb.iter().flatten().copied().collect();
    Tensor::from_slice(&flat)
        .view([1, height as i64, width as i64, 3])
        .permute([0, 3, 1, 2])
        .to_kind(Kind::Float)
        .divide_scalar(255.0)
        .adaptive_avg_pool2d([cfg.input_height as i64, cfg.input_width as i64])
}

/// Ground-truth depth at the input size, [1, 1, H, W]: the nearest pixel's (so no depth is
/// made up between a foreground and a background).
pub fn input_depth(depth: &[f32], width: u32, height: u32, cfg: &MonoDepthConfig) -> Tensor {
    Tensor::from_slice(depth)
        .view([1, 1, height as i64, width as i64])
        .upsample_nearest2d(
            [cfg.input_height as i64, cfg.input_width as i64],
            None,
            None,
        )
}

/// One frame of a rendered sequence (`image_2/`, `depth_2/`, `calib.txt`) at the input size.
pub fn load_frame(
    layout: &SequenceLayout,
    index: u32,
    cfg: &MonoDepthConfig,
) -> Result<DepthFrame, NetError> {
    let (w, h, rgb) = read_rgb_png(&layout.image(index))?;
    let depth_path = layout.depth(index);
    let (dw, dh, depth) = read_depth_exr(&depth_path)?;
    if (dw, dh) != (w, h) {
        return Err(NetError::Data(format!(
            "{}: {dw}x{dh}, its image is {w}x{h}",
            depth_path.display()
        )));
    }
    let (camera, _) = read_calib(&layout.calib(), w, h)?;
    Ok(DepthFrame {
        name: format!("{}/{index:06}", layout.root.display()),
        rgb: input_rgb(&rgb, w, h, cfg).squeeze_dim(0),
        depth: input_depth(&depth, w, h, cfg).squeeze_dim(0),
        focal_scale: focal_scale(&camera, cfg),
    })
}

/// Frames of every sequence under `dir` (a dataset or one sequence), at most
/// `max_per_sequence` of each, evenly spaced.
pub fn load(
    dir: &Path,
    max_per_sequence: Option<u32>,
    cfg: &MonoDepthConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<DepthFrame>, NetError> {
    let jobs = crate::data::frame_jobs(dir, max_per_sequence)?;
    let mut out = Vec::with_capacity(jobs.len());
    for (k, (s, i)) in jobs.iter().enumerate() {
        out.push(load_frame(&SequenceLayout::new(s), *i, cfg)?);
        progress(k + 1, jobs.len());
    }
    Ok(out)
}

/// A batch: RGB [B, 3, H, W], depth [B, 1, H, W], focal scales [B].
pub struct DepthBatch {
    pub rgb: Tensor,
    pub depth: Tensor,
    pub focal_scale: Tensor,
}

/// The batch of training step `step`: each sample's frame, mirror image and photometric
/// change (brightness, gamma, per-channel gain) drawn from `Rng::for_index(seed, step, k)`.
pub fn batch(frames: &[DepthFrame], cfg: &MonoDepthConfig, step: u64) -> DepthBatch {
    let (mut rgb, mut depth, mut scale) = (vec![], vec![], vec![]);
    for k in 0..cfg.batch_size {
        let mut rng = Rng::for_index(cfg.seed, step, k as u64);
        let f = &frames[rng.below(frames.len() as u64) as usize];
        let flip = rng.uniform() < 0.5;
        let brightness = rng.range(0.75, 1.25);
        let gamma = rng.range(0.85, 1.15);
        let gain: Vec<f32> = (0..3).map(|_| rng.range(0.92, 1.08) as f32).collect();
        let mut x = (f.rgb.pow_tensor_scalar(gamma) * brightness)
            * Tensor::from_slice(&gain).view([3, 1, 1]);
        let mut d = f.depth.shallow_clone();
        if flip {
            x = x.flip([2]);
            d = d.flip([2]);
        }
        rgb.push(x.clamp(0.0, 1.0));
        depth.push(d);
        scale.push(f.focal_scale as f32);
    }
    DepthBatch {
        rgb: Tensor::stack(&rgb, 0),
        depth: Tensor::stack(&depth, 0),
        focal_scale: Tensor::from_slice(&scale),
    }
}
