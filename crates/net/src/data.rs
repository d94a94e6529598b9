//! Training and evaluation samples from rendered frames (paper section 3.2 and 4.1).
//!
//! A [`FrameData`] is one frame at the camera's full resolution: the LiDAR points, the camera
//! depth source (ground truth to emulate a monocular estimator from, or a real estimator's
//! map) and the calibration. [`make_sample`] brings it to the network's resolution (each
//! config's `downscale`, so the stages of one cascade may see the frame at different
//! resolutions), perturbs the extrinsic, projects and completes the LiDAR depth under T_init,
//! builds the camera depth, crops (intrinsics adjusted), optionally flips, and computes the
//! ground-truth flow at the LiDAR pixels.
use super::config::DataConfig;
use super::model::NetInput;
use crate::error::NetError;
use std::borrow::Cow;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;
use tch::Tensor;
use unicalib_calib::depth::completion::{fill_in_fast, DepthImage, FastOptions};
use unicalib_calib::depth::deskew::SweepMotion;
use unicalib_calib::depth::normalize_log_depth;
use unicalib_calib::flow::{
    crop_camera, crop_map, flip_flow, flip_map, ground_truth_flow, FlowSample,
};
use unicalib_calib::perturb::Perturbation;
use unicalib_core::geometry::Se3;
use unicalib_core::hash::Rng;
use unicalib_core::io::images::read_depth_exr;
use unicalib_core::io::kitti::read_velodyne_bin;
use unicalib_core::io::sequence::{read_calib, SequenceLayout};
use unicalib_core::sensor::PinholeCamera;

/// Where a frame's camera depth comes from.
#[derive(Clone, Debug)]
pub enum CameraDepthSource {
    /// Ground truth; the config's monocular error model is applied per sample.
    Emulate(Vec<f32>),
    /// A real estimator's output, used as is but for depth the network never saw (beyond the
    /// config's `mono_depth.max_depth`: [`MonoDepthErrorModel::cut`]).
    ///
    /// [`MonoDepthErrorModel::cut`]: unicalib_calib::depth::camera_depth::MonoDepthErrorModel::cut
    Given(Vec<f32>),
}

/// One frame at the camera's full resolution.
#[derive(Clone, Debug)]
pub struct FrameData {
    /// A name for reports: `<sequence folder>/<frame>`.
    pub name: String,
    pub points: Vec<[f32; 4]>,
    /// The camera at full resolution ([`FrameData::camera_at`] gives a network's).
    pub camera: PinholeCamera,
    pub cam_from_lidar: Se3,
    pub depth: CameraDepthSource,
    /// Stream index for the emulator's draws.
    pub index: u32,
    /// The sweep's timing and the rig's motion, when the data has them: calibration then
    /// compensates the points for the motion under its current estimate
    /// ([`FrameData::compensated`]). Training uses the points as they are.
    pub sweep: Option<SweepMotion>,
    /// The ground truth averaged over each pixel's area, where the data has it
    /// (`depth_area_2/`, [`unicalib_core::measurement::CameraImage::depth_area`]): for the depth-edge
    /// refinement's estimator ([`edge_depth_at`]). Shared, as the passes copy the frame.
    pub depth_area: Option<Arc<[f32]>>,
}

/// Intrinsics of an image downscaled by an integer factor (pixel centres at integers:
/// u' = (u + 0.5) / k - 0.5).
pub fn downscale_camera(cam: &PinholeCamera, k: u32) -> PinholeCamera {
    let kf = k as f64;
    PinholeCamera {
        width: cam.width / k,
        height: cam.height / k,
        fx: cam.fx / kf,
        fy: cam.fy / kf,
        cx: (cam.cx + 0.5) / kf - 0.5,
        cy: (cam.cy + 0.5) / kf - 0.5,
    }
}

/// Downscales a depth map by an integer factor: the nearest valid depth of each k x k block
/// (foreground wins, as it would in an estimator run at the lower resolution); 0 if none.
pub fn downscale_depth(depth: &[f32], width: u32, height: u32, k: u32) -> Vec<f32> {
    if k == 1 {
        return depth.to_vec();
    }
    let (w2, h2) = (width / k, height / k);
    let mut out = vec![0f32; (w2 * h2) as usize];
    for r in 0..h2 {
        for c in 0..w2 {
            let mut best = f32::INFINITY;
            for dr in 0..k {
                let row = ((r * k + dr) * width) as usize;
                for dc in 0..k {
                    let d = depth[row + (c * k + dc) as usize];
                    if d > 0.0 && d < best {
                        best = d;
                    }
                }
            }
            out[(r * w2 + c) as usize] = if best.is_finite() { best } else { 0.0 };
        }
    }
    out
}

impl FrameData {
    /// A frame from full-resolution parts (`depth` of the camera's size).
    pub fn new(
        name: String,
        index: u32,
        points: Vec<[f32; 4]>,
        camera: &PinholeCamera,
        cam_from_lidar: Se3,
        depth: CameraDepthSource,
    ) -> Result<Self, NetError> {
        let (w, h) = (camera.width, camera.height);
        let (CameraDepthSource::Emulate(d) | CameraDepthSource::Given(d)) = &depth;
        if d.len() != (w * h) as usize {
            return Err(NetError::Shape {
                expected: format!("camera depth of {w}x{h} (the image size)"),
                actual: format!("{} values", d.len()),
            });
        }
        if points.is_empty() {
            return Err(NetError::Data(format!("{name}: empty point cloud")));
        }
        if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(NetError::Data(format!("{name}: point {i} is not finite")));
        }
        Ok(FrameData {
            name,
            points,
            camera: *camera,
            cam_from_lidar,
            depth,
            index,
            sweep: None,
            depth_area: None,
        })
    }

    /// The frame with its area-averaged ground-truth depth (of the camera's size).
    pub fn with_depth_area(mut self, depth_area: Option<Vec<f32>>) -> Result<Self, NetError> {
        if let Some(d) = &depth_area {
            let (w, h) = (self.camera.width, self.camera.height);
            if d.len() != (w * h) as usize {
                return Err(NetError::Shape {
                    expected: format!("area depth of {w}x{h} (the image size)"),
                    actual: format!("{} values", d.len()),
                });
            }
        }
        self.depth_area = depth_area.map(Arc::from);
        Ok(self)
    }

    /// The frame with only the points where `keep` is true (one flag per point; their
    /// sweep times with them).
    pub fn retain_points(mut self, keep: &[bool]) -> Result<Self, NetError> {
        if keep.len() != self.points.len() {
            return Err(NetError::Data(format!(
                "{}: {} flags for {} points",
                self.name,
                keep.len(),
                self.points.len()
            )));
        }
        let mut flags = keep.iter();
        self.points.retain(|_| *flags.next().unwrap_or(&false));
        if let Some(s) = &mut self.sweep {
            let mut flags = keep.iter();
            s.dt.retain(|_| *flags.next().unwrap_or(&false));
        }
        if self.points.is_empty() {
            return Err(NetError::Data(format!("{}: no point left", self.name)));
        }
        Ok(self)
    }

    /// The frame with its sweep's motion (one time per point).
    pub fn with_sweep(mut self, sweep: Option<SweepMotion>) -> Result<Self, NetError> {
        if let Some(s) = &sweep {
            if s.dt.len() != self.points.len() {
                return Err(NetError::Data(format!(
                    "{}: {} point times for {} points",
                    self.name,
                    s.dt.len(),
                    self.points.len()
                )));
            }
        }
        self.sweep = sweep;
        Ok(self)
    }

    /// The frame's points in the LiDAR frame at the camera's exposure, the motion taken
    /// through the extrinsic estimate `cam_from_lidar` ([`SweepMotion::compensate`]); the
    /// points as measured when it has no sweep motion.
    pub fn compensated_points(&self, cam_from_lidar: &Se3) -> Cow<'_, [[f32; 4]]> {
        match &self.sweep {
            None => Cow::Borrowed(&self.points),
            Some(s) => Cow::Owned(s.compensate(&self.points, cam_from_lidar)),
        }
    }

    /// The frame with [`FrameData::compensated_points`]; the frame itself when it has no
    /// sweep motion.
    pub fn compensated(&self, cam_from_lidar: &Se3) -> Cow<'_, FrameData> {
        match &self.sweep {
            None => Cow::Borrowed(self),
            // Compensated once: the copy has no motion left to take out.
            Some(_) => Cow::Owned(FrameData {
                name: self.name.clone(),
                points: self.compensated_points(cam_from_lidar).into_owned(),
                camera: self.camera,
                cam_from_lidar: self.cam_from_lidar,
                depth: self.depth.clone(),
                index: self.index,
                sweep: None,
                depth_area: self.depth_area.clone(),
            }),
        }
    }

    /// The camera as a network of that config sees it (downscaled intrinsics).
    pub fn camera_at(&self, cfg: &DataConfig) -> PinholeCamera {
        downscale_camera(&self.camera, cfg.downscale)
    }

    /// Reads frame `i` of a rendered sequence (velodyne, GT depth EXR to emulate the
    /// monocular estimator from, calib, and the sweep's motion where the sequence has it).
    pub fn from_sequence(layout: &SequenceLayout, i: u32) -> Result<Self, NetError> {
        let frame = Self::from_sequence_as_measured(layout, i)?;
        let sweep = SweepMotion::from_sequence(layout, i, frame.points.len())?;
        let path = layout.depth_area(i);
        let area = match path.exists() {
            true => {
                let (w, h, d) = read_depth_exr(&path)?;
                let c = frame.camera;
                unicalib_calib::depth::camera_depth::check_size(
                    &path,
                    (w, h),
                    (c.width, c.height),
                )?;
                Some(d)
            }
            false => None,
        };
        frame.with_sweep(sweep)?.with_depth_area(area)
    }

    /// Frame `i` of a rendered sequence without its sweep's motion (training's view).
    fn from_sequence_as_measured(layout: &SequenceLayout, i: u32) -> Result<Self, NetError> {
        let points = read_velodyne_bin(&layout.velodyne(i))?;
        let (w, h, depth) = read_depth_exr(&layout.depth(i))?;
        let (camera, cam_from_lidar) = read_calib(&layout.calib(), w, h)?;
        FrameData::new(
            format!("{}/{i:06}", layout.root.display()),
            i,
            points,
            &camera,
            cam_from_lidar,
            CameraDepthSource::Emulate(depth),
        )
    }
}

/// Every frame of every sequence under `dir` (a dataset or one sequence), at most
/// `max_per_sequence` per sequence (evenly spaced), for training: without their sweeps'
/// motion ([`FrameData::sweep`]).
pub fn load_frames(
    dir: &Path,
    max_per_sequence: Option<u32>,
    mut progress: impl FnMut(usize, usize),
) -> anyhow::Result<Vec<FrameData>> {
    let seqs = unicalib_sim::dataset::sequence_folders(dir)?;
    let mut jobs = vec![];
    for s in &seqs {
        let layout = SequenceLayout::new(s);
        let n = layout.frame_count()?;
        let take = max_per_sequence.unwrap_or(n).min(n).max(1);
        for j in 0..take {
            jobs.push((s.clone(), (j as u64 * n as u64 / take as u64) as u32));
        }
    }
    let mut out = Vec::with_capacity(jobs.len());
    for (k, (s, i)) in jobs.iter().enumerate() {
        // Training samples use the sweeps as measured (the bundled networks were trained so):
        // their times and the poses are not even read.
        out.push(FrameData::from_sequence_as_measured(
            &SequenceLayout::new(s),
            *i,
        )?);
        progress(k + 1, jobs.len());
    }
    Ok(out)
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
    pub fn centre_bottom(camera: &PinholeCamera, cfg: &DataConfig) -> Result<View, NetError> {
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
    ) -> Result<View, NetError> {
        check_fits(camera, cfg)?;
        Ok(View {
            x0: rng.below((camera.width - cfg.crop_width + 1) as u64) as u32,
            y0: rng.below((camera.height - cfg.crop_height + 1) as u64) as u32,
            flip: rng.uniform() < cfg.flip_probability,
        })
    }
}

fn check_fits(camera: &PinholeCamera, cfg: &DataConfig) -> Result<(), NetError> {
    if camera.width < cfg.crop_width || camera.height < cfg.crop_height {
        return Err(NetError::Shape {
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
pub fn camera_depth_at(frame: &FrameData, cfg: &DataConfig, mono_seed: u64) -> Vec<f32> {
    let camera = frame.camera_at(cfg);
    let down =
        |d: &[f32]| downscale_depth(d, frame.camera.width, frame.camera.height, cfg.downscale);
    match &frame.depth {
        CameraDepthSource::Emulate(gt) => cfg.mono_depth.apply(
            &down(gt),
            camera.width,
            camera.height,
            mono_seed,
            frame.index,
        ),
        CameraDepthSource::Given(d) => {
            let mut d = down(d);
            cfg.mono_depth.cut(&mut d);
            d
        }
    }
}

/// The camera depth at the camera's own resolution for the depth-edge refinement
/// ([`unicalib_calib::edges`]): [`camera_depth_at`] at `downscale` 1, but emulated from the
/// area-averaged ground truth where the frame has it ([`FrameData::depth_area`]). An
/// estimator that sees the anti-aliased image places an edge within a pixel; the centre
/// samples put every edge on the pixel grid, one error shared by all of a straight edge's
/// matches. The networks keep the centre samples they were trained on.
pub fn edge_depth_at(frame: &FrameData, cfg: &DataConfig, mono_seed: u64) -> Vec<f32> {
    let full = DataConfig {
        downscale: 1,
        ..cfg.clone()
    };
    match (&frame.depth, &frame.depth_area) {
        (CameraDepthSource::Emulate(_), Some(area)) => {
            let c = frame.camera;
            (full.mono_depth).apply(area, c.width, c.height, mono_seed, frame.index)
        }
        _ => camera_depth_at(frame, &full, mono_seed),
    }
}

/// Builds one sample under perturbation `p` (T_init = dT^-1 T_gt).
pub fn make_sample(
    frame: &FrameData,
    p: &Perturbation,
    view: View,
    cfg: &DataConfig,
    mono_seed: u64,
) -> Result<Sample, NetError> {
    let t = Instant::now();
    let depth = camera_depth_at(frame, cfg, mono_seed);
    let depth_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut s = make_sample_with_depth(frame, p, view, cfg, &depth)?;
    s.times.camera_depth_ms += depth_ms;
    Ok(s)
}

/// [`make_sample`] with the frame's camera depth already made ([`camera_depth_at`]): the
/// passes of a cascade at one resolution share it.
pub fn make_sample_with_depth(
    frame: &FrameData,
    p: &Perturbation,
    view: View,
    cfg: &DataConfig,
    frame_depth: &[f32],
) -> Result<Sample, NetError> {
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
        return Err(NetError::Shape {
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

/// A batch as tensors.
#[derive(Debug)]
pub struct Batch {
    pub input: NetInput,
    pub flow: Tensor,
    pub valid: Tensor,
}

/// Stacks samples of one size into tensors on `device`.
pub fn collate(samples: &[Sample], device: tch::Device) -> Batch {
    let (b, h, w) = (
        samples.len() as i64,
        samples[0].height as i64,
        samples[0].width as i64,
    );
    let stack = |f: &dyn Fn(&Sample) -> &[f32], c: i64| {
        let v: Vec<f32> = samples.iter().flat_map(|s| f(s).iter().copied()).collect();
        Tensor::from_slice(&v).view([b, c, h, w]).to_device(device)
    };
    let flow: Vec<f32> = samples
        .iter()
        .flat_map(|s| {
            let (u, v): (Vec<f32>, Vec<f32>) = s.flow.iter().map(|f| (f[0], f[1])).unzip();
            u.into_iter().chain(v)
        })
        .collect();
    Batch {
        input: NetInput {
            lidar_dense: stack(&|s| &s.lidar_dense, 1),
            lidar_sparse: stack(&|s| &s.lidar_sparse, 1),
            camera: stack(&|s| &s.camera_depth, 1),
        },
        flow: Tensor::from_slice(&flow)
            .view([b, 2, h, w])
            .to_device(device),
        valid: stack(&|s| &s.valid, 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retained_points_keep_their_sweep_times() {
        let camera = PinholeCamera::new(4, 2, 2.0, 2.0, 1.5, 0.5).unwrap();
        let points = vec![
            [1.0, 0.0, 0.0, 0.1],
            [2.0, 0.0, 0.0, 0.2],
            [3.0, 0.0, 0.0, 0.3],
        ];
        let depth = CameraDepthSource::Given(vec![5.0; 8]);
        let frame = FrameData::new("f".into(), 0, points, &camera, Se3::IDENTITY, depth)
            .unwrap()
            .with_sweep(Some(SweepMotion {
                dt: vec![-0.01, 0.0, 0.01],
                cam_twist: [0.0; 6],
            }))
            .unwrap();
        let kept = frame.clone().retain_points(&[true, false, true]).unwrap();
        assert_eq!(
            kept.points,
            vec![[1.0, 0.0, 0.0, 0.1], [3.0, 0.0, 0.0, 0.3]]
        );
        assert_eq!(kept.sweep.unwrap().dt, vec![-0.01, 0.01]);
        let e = frame
            .clone()
            .retain_points(&[true])
            .unwrap_err()
            .to_string();
        assert!(e.contains("1 flags for 3 points"), "{e}");
        let e = frame.retain_points(&[false; 3]).unwrap_err().to_string();
        assert!(e.contains("no point left"), "{e}");
    }
}
