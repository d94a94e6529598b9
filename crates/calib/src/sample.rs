//! Samples from frames (paper sections 3.2 and 4.1): [`make_sample`] brings a [`CalibFrame`]
//! to a network's resolution (each config's `downscale`, so the stages of one cascade may
//! see the frame at different resolutions), perturbs the extrinsic, projects and completes
//! the LiDAR depth under T_init, builds the camera depth, crops (intrinsics adjusted),
//! optionally flips, and computes the ground-truth flow at the LiDAR pixels. Plain vectors:
//! the network crate stacks them into tensors.
use crate::depth::camera_depth::MonoDepthErrorModel;
use crate::depth::completion::{fill_in_fast, DepthImage, FastOptions};
use crate::depth::guided::{downscale_luminance, sharpen_boundaries};
use crate::depth::normalize_log_depth;
use crate::flow::{crop_camera, crop_map, flip_flow, flip_map, ground_truth_flow, FlowSample};
use crate::frame::{downscale_camera, downscale_depth, CalibFrame, CameraDepthSource, FrameError};
use crate::perturb::{PerturbRange, Perturbation};
use serde::{Deserialize, Serialize};
use std::time::Instant;
use unicalib_core::hash::Rng;
use unicalib_core::sensor::PinholeCamera;

/// How samples are made from frames: the `[data]` section of a stage config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// The network sees the camera downscaled by this integer factor (intrinsics scaled).
    pub downscale: u32,
    /// Crop at the network's resolution (multiples of 8).
    pub crop_width: u32,
    pub crop_height: u32,
    /// Complete the LiDAR depth with IP-Basic ("D"); false feeds the sparse depth.
    pub completion: bool,
    /// Probability of a horizontal flip in training.
    pub flip_probability: f64,
    /// Perturbation range of the training samples (degrees, metres).
    pub perturbation: PerturbRange,
    /// The emulated monocular depth estimator's error model.
    #[serde(default)]
    pub mono_depth: MonoDepthErrorModel,
    /// Training frames guided by their images (`[data.guided_boundaries]`, its fields as
    /// `--guided-params`): the camera depth's boundaries are moved onto the image's edges
    /// ([`crate::depth::guided`]) before the network sees them, as `eval --guided-boundaries`
    /// does. Absent: the depth as the estimator gives it. Training reads it; at evaluation the
    /// frames' own setting (`--guided-boundaries`) applies to every stage.
    #[serde(default)]
    pub guided_boundaries: Option<crate::depth::guided::GuidedBoundaries>,
}

impl CalibFrame {
    /// The camera as a network of that config sees it (downscaled intrinsics).
    pub fn camera_at(&self, cfg: &DataConfig) -> PinholeCamera {
        downscale_camera(&self.camera, cfg.downscale)
    }
}

/// The crop window and flip of one sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct View {
    pub x0: u32,
    pub y0: u32,
    pub flip: bool,
}

impl View {
    /// The evaluation view: horizontally centred, at the bottom (where the LiDAR sees).
    pub fn centre_bottom(camera: &PinholeCamera, cfg: &DataConfig) -> Result<View, FrameError> {
        check_fits(camera, cfg)?;
        Ok(View {
            x0: (camera.width - cfg.crop_width) / 2,
            y0: camera.height - cfg.crop_height,
            flip: false,
        })
    }

    pub fn random(
        camera: &PinholeCamera,
        cfg: &DataConfig,
        rng: &mut Rng,
    ) -> Result<View, FrameError> {
        check_fits(camera, cfg)?;
        Ok(View {
            x0: rng.below((camera.width - cfg.crop_width + 1) as u64) as u32,
            y0: rng.below((camera.height - cfg.crop_height + 1) as u64) as u32,
            flip: rng.uniform() < cfg.flip_probability,
        })
    }
}

fn check_fits(camera: &PinholeCamera, cfg: &DataConfig) -> Result<(), FrameError> {
    if camera.width < cfg.crop_width || camera.height < cfg.crop_height {
        return Err(FrameError::Shape {
            expected: format!(
                "an image of at least {}x{} at the network's scale",
                cfg.crop_width, cfg.crop_height
            ),
            actual: format!("{}x{}", camera.width, camera.height),
        });
    }
    Ok(())
}

/// Milliseconds of each depth-generation stage of one sample.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct DepthTimes {
    pub projection_ms: f64,
    pub completion_ms: f64,
    pub camera_depth_ms: f64,
}

/// One sample: network inputs (normalised), target flow and what PnP needs afterwards.
#[derive(Clone, Debug)]
pub struct Sample {
    pub width: u32,
    pub height: u32,
    pub lidar_dense: Vec<f32>,
    pub lidar_sparse: Vec<f32>,
    pub camera_depth: Vec<f32>,
    pub flow: Vec<[f32; 2]>,
    /// 1 at LiDAR pixels with a ground-truth flow.
    pub valid: Vec<f32>,
    /// The cropped camera (before any flip) and the projection with its point indices.
    pub camera: PinholeCamera,
    pub flow_sample: FlowSample,
    pub times: DepthTimes,
}

/// The camera depth of the whole frame as a network of this config sees it: the estimator runs
/// at the network's resolution, so ground truth (or a given map) is brought down to it, then
/// the emulated estimator's errors are applied (seeded: the same map for the same seed).
pub fn camera_depth_at(
    frame: &CalibFrame,
    cfg: &DataConfig,
    mono_seed: u64,
) -> Result<Vec<f32>, FrameError> {
    camera_depth_with(frame, cfg.downscale, &cfg.mono_depth, mono_seed)
}

fn camera_depth_with(
    frame: &CalibFrame,
    downscale: u32,
    mono: &MonoDepthErrorModel,
    mono_seed: u64,
) -> Result<Vec<f32>, FrameError> {
    let camera = crate::frame::downscale_camera(&frame.camera, downscale);
    let down = |d: &[f32]| downscale_depth(d, frame.camera.width, frame.camera.height, downscale);
    let mut d = match &frame.depth {
        CameraDepthSource::Emulate(gt) => mono.apply(
            &down(gt),
            camera.width,
            camera.height,
            mono_seed,
            frame.index,
        ),
        CameraDepthSource::Given(d) => {
            let mut d = down(d);
            mono.cut(&mut d);
            d
        }
        CameraDepthSource::Absent => {
            return Err(FrameError::Invalid(format!(
                "{}: no camera depth (neither a depth map nor --camera-depth)",
                frame.name
            )))
        }
    };
    guide_boundaries(frame, &mut d, downscale)?;
    Ok(d)
}

/// Moves a camera depth's boundaries onto the frame's image edges
/// ([`crate::depth::guided`]) where the frame asks for it and has an image; `depth` is at
/// the camera's resolution brought down by `downscale`.
fn guide_boundaries(
    frame: &CalibFrame,
    depth: &mut [f32],
    downscale: u32,
) -> Result<(), FrameError> {
    let (Some(p), Some(lum)) = (&frame.guided_boundaries, &frame.luminance) else {
        return Ok(());
    };
    let c = crate::frame::downscale_camera(&frame.camera, downscale);
    let lum = downscale_luminance(lum, frame.camera.width, frame.camera.height, downscale);
    sharpen_boundaries(depth, &lum, c.width, c.height, p)?;
    Ok(())
}

/// The camera depth at the camera's own resolution for the depth-edge refinement
/// ([`crate::edges`]), through the estimator model `mono`: emulated from the area-averaged
/// ground truth where the frame has it ([`CalibFrame::depth_area`]). An estimator that sees
/// the anti-aliased image places an edge within a pixel; the centre samples put every edge on
/// the pixel grid, one error shared by all of a straight edge's matches. The networks keep
/// the centre samples they were trained on.
pub fn edge_depth(
    frame: &CalibFrame,
    mono: &MonoDepthErrorModel,
    mono_seed: u64,
) -> Result<Vec<f32>, FrameError> {
    match (&frame.depth, &frame.depth_area) {
        (CameraDepthSource::Emulate(_), Some(area)) => {
            let c = frame.camera;
            let mut d = mono.apply(area, c.width, c.height, mono_seed, frame.index);
            guide_boundaries(frame, &mut d, 1)?;
            Ok(d)
        }
        _ => camera_depth_with(frame, 1, mono, mono_seed),
    }
}

/// Builds one sample under perturbation `p` (T_init = dT^-1 T_gt).
pub fn make_sample(
    frame: &CalibFrame,
    p: &Perturbation,
    view: View,
    cfg: &DataConfig,
    mono_seed: u64,
) -> Result<Sample, FrameError> {
    let t = Instant::now();
    let depth = camera_depth_at(frame, cfg, mono_seed)?;
    let depth_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut s = make_sample_with_depth(frame, p, view, cfg, &depth)?;
    s.times.camera_depth_ms += depth_ms;
    Ok(s)
}

/// [`make_sample`] with the frame's camera depth already made ([`camera_depth_at`]): the
/// passes of a cascade at one resolution share it.
pub fn make_sample_with_depth(
    frame: &CalibFrame,
    p: &Perturbation,
    view: View,
    cfg: &DataConfig,
    frame_depth: &[f32],
) -> Result<Sample, FrameError> {
    let camera = frame.camera_at(cfg);
    check_fits(&camera, cfg)?;
    let (w, h) = (cfg.crop_width, cfg.crop_height);
    let cam = crop_camera(&camera, view.x0, view.y0, w, h);
    let t = Instant::now();
    let fs = ground_truth_flow(&frame.points, &cam, &frame.cam_from_lidar, &p.to_se3());
    let projection_ms = t.elapsed().as_secs_f64() * 1e3;

    let t = Instant::now();
    let dense = if cfg.completion {
        fill_in_fast(
            &DepthImage::new(w as usize, h as usize, fs.sparse.depth.clone()),
            &FastOptions::unicalib(),
        )
        .data
    } else {
        fs.sparse.depth.clone()
    };
    let completion_ms = t.elapsed().as_secs_f64() * 1e3;

    let t = Instant::now();
    let (fw, fh) = (camera.width, camera.height);
    if frame_depth.len() != (fw * fh) as usize {
        return Err(FrameError::Shape {
            expected: format!("camera depth of {fw}x{fh}"),
            actual: format!("{} values", frame_depth.len()),
        });
    }
    let camera_depth = crop_map(frame_depth, fw, view.x0, view.y0, w, h);
    let camera_depth_ms = t.elapsed().as_secs_f64() * 1e3;

    let norm = |v: &[f32]| {
        v.iter()
            .map(|&d| normalize_log_depth(d))
            .collect::<Vec<f32>>()
    };
    let valid: Vec<f32> = fs.valid.iter().map(|&v| v as u8 as f32).collect();
    let (mut ld, mut ls, mut cd, mut flow, mut valid) = (
        norm(&dense),
        norm(&fs.sparse.depth),
        norm(&camera_depth),
        fs.flow.clone(),
        valid,
    );
    if view.flip {
        ld = flip_map(&ld, w);
        ls = flip_map(&ls, w);
        cd = flip_map(&cd, w);
        flow = flip_flow(&flow, w);
        valid = flip_map(&valid, w);
    }
    Ok(Sample {
        width: w,
        height: h,
        lidar_dense: ld,
        lidar_sparse: ls,
        camera_depth: cd,
        flow,
        valid,
        camera: cam,
        flow_sample: fs,
        times: DepthTimes {
            projection_ms,
            completion_ms,
            camera_depth_ms,
        },
    })
}
