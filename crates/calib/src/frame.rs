//! A frame as calibration holds it: the LiDAR points, the camera at full resolution, the
//! reference extrinsic (the ground truth of a rendered frame, the initial guess of a
//! recording), the camera depth source and the sweep's motion. The sample module brings it to
//! a network's resolution; the pipeline calibrates it.
use crate::depth::deskew::SweepMotion;
use std::borrow::Cow;
use std::sync::Arc;
use unicalib_core::error::IoError;
use unicalib_core::geometry::Se3;
use unicalib_core::io::images::read_depth_exr;
use unicalib_core::io::kitti::read_velodyne_bin;
use unicalib_core::io::sequence::{frame_extrinsic, read_calib, SequenceLayout};
use unicalib_core::sensor::PinholeCamera;

/// Why a frame or a sample cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error("input shape: expected {expected}, got {actual}")]
    Shape { expected: String, actual: String },
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Guided(#[from] crate::depth::guided::GuidedError),
}

/// Where a frame's camera depth comes from.
#[derive(Clone, Debug)]
pub enum CameraDepthSource {
    /// Ground truth; the config's monocular error model is applied per sample.
    Emulate(Vec<f32>),
    /// A real estimator's output, used as is but for depth the network never saw (beyond the
    /// config's `mono_depth.max_depth`: [`MonoDepthErrorModel::cut`]).
    ///
    /// [`MonoDepthErrorModel::cut`]: crate::depth::camera_depth::MonoDepthErrorModel::cut
    Given(Vec<f32>),
    /// None (a recording without a depth map): the frame calibrates with the oracle's flow,
    /// and a step that needs camera depth says so.
    Absent,
}

/// One frame at the camera's full resolution.
#[derive(Clone, Debug)]
pub struct CalibFrame {
    /// A name for reports: `<sequence folder>/<frame>`.
    pub name: String,
    pub points: Vec<[f32; 4]>,
    /// The camera at full resolution ([`CalibFrame::camera_at`] gives a network's).
    pub camera: PinholeCamera,
    pub cam_from_lidar: Se3,
    pub depth: CameraDepthSource,
    /// Stream index for the emulator's draws.
    pub index: u32,
    /// The sweep's timing and the rig's motion, when the data has them: calibration then
    /// compensates the points for the motion under its current estimate
    /// ([`CalibFrame::compensated`]). Training uses the points as they are.
    pub sweep: Option<SweepMotion>,
    /// The ground truth averaged over each pixel's area, where the data has it
    /// (`depth_area_2/`, [`unicalib_core::measurement::CameraImage::depth_area`]): for the depth-edge
    /// refinement's estimator (`sample::edge_depth`). Shared, as the passes copy the frame.
    pub depth_area: Option<Arc<[f32]>>,
    /// Camera depth values that were not finite or negative, taken as no depth (0).
    pub masked_depth: usize,
    /// The ring (laser) of each point, top ring 0, when the data says (`velodyne_meta/`): the
    /// edge step then tells a ring's neighbours by their laser, which a head whose lasers sit
    /// off the axis needs ([`crate::edges::lidar_boundaries`]).
    pub rings: Option<Arc<[u16]>>,
    /// The camera image's luminance (0-1, row-major, the camera's size), where the frame is
    /// to be guided by its image ([`CalibFrame::guided_boundaries`]). Shared, as the passes
    /// copy the frame.
    pub luminance: Option<Arc<[f32]>>,
    /// With an image, the camera depth's boundaries are moved onto its intensity edges
    /// before the networks and the edge step read them ([`crate::depth::guided`]).
    pub guided_boundaries: Option<crate::depth::guided::GuidedBoundaries>,
}

/// A PNG image's luminance (Rec. 601 weights, 0-1), refused unless it is `size`.
pub fn read_luminance(path: &std::path::Path, size: (u32, u32)) -> Result<Vec<f32>, FrameError> {
    let (w, h, rgb) = unicalib_core::io::images::read_rgb_png(path)?;
    if (w, h) != size {
        return Err(FrameError::Shape {
            expected: format!("an image of {}x{} (the camera's size)", size.0, size.1),
            actual: format!("{}: {w}x{h}", path.display()),
        });
    }
    Ok(luminance_of(&rgb))
}

/// Rec. 601 luminance of 8-bit RGB pixels, 0-1.
pub fn luminance_of(rgb: &[[u8; 3]]) -> Vec<f32> {
    (rgb.iter())
        .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0)
        .collect()
}

/// The fewest pixels with camera depth a usable map has, as a share of the image.
const MIN_VALID_DEPTH_SHARE: f64 = 0.01;

/// Takes a depth map's non-finite and negative values as no depth (0) and counts them; a map
/// with almost no valid depth left is refused.
fn mask_invalid_depth(name: &str, depth: &mut CameraDepthSource) -> Result<usize, FrameError> {
    let (CameraDepthSource::Emulate(d) | CameraDepthSource::Given(d)) = depth else {
        return Ok(0);
    };
    let mut masked = 0;
    for v in d.iter_mut() {
        if !(v.is_finite() && *v >= 0.0) {
            *v = 0.0;
            masked += 1;
        }
    }
    let valid = d.iter().filter(|&&v| v > 0.0).count();
    if !d.is_empty() && (valid as f64) < MIN_VALID_DEPTH_SHARE * d.len() as f64 {
        return Err(FrameError::Invalid(format!(
            "{name}: the camera depth is unusable: {valid} of {} values are valid depths ({masked} not finite or negative)",
            d.len()
        )));
    }
    Ok(masked)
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

impl CalibFrame {
    /// A frame from full-resolution parts (`depth` of the camera's size).
    pub fn new(
        name: String,
        index: u32,
        points: Vec<[f32; 4]>,
        camera: &PinholeCamera,
        cam_from_lidar: Se3,
        depth: CameraDepthSource,
    ) -> Result<Self, FrameError> {
        let (w, h) = (camera.width, camera.height);
        let mut depth = depth;
        let masked_depth = mask_invalid_depth(&name, &mut depth)?;
        let d = match &depth {
            CameraDepthSource::Emulate(d) | CameraDepthSource::Given(d) => d.as_slice(),
            CameraDepthSource::Absent => &[][..],
        };
        if !matches!(depth, CameraDepthSource::Absent) && d.len() != (w * h) as usize {
            return Err(FrameError::Shape {
                expected: format!("camera depth of {w}x{h} (the image size)"),
                actual: format!("{} values", d.len()),
            });
        }
        if points.is_empty() {
            return Err(FrameError::Invalid(format!("{name}: empty point cloud")));
        }
        if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(FrameError::Invalid(format!(
                "{name}: point {i} is not finite"
            )));
        }
        Ok(CalibFrame {
            name,
            points,
            camera: *camera,
            cam_from_lidar,
            depth,
            index,
            sweep: None,
            depth_area: None,
            masked_depth,
            rings: None,
            luminance: None,
            guided_boundaries: None,
        })
    }

    /// The frame with the ring of each of its points.
    pub fn with_rings(mut self, rings: Option<Vec<u16>>) -> Result<Self, FrameError> {
        if let Some(r) = &rings {
            if r.len() != self.points.len() {
                return Err(FrameError::Invalid(format!(
                    "{}: {} rings for {} points",
                    self.name,
                    r.len(),
                    self.points.len()
                )));
            }
        }
        self.rings = rings.map(Arc::from);
        Ok(self)
    }

    /// The frame with its area-averaged ground-truth depth (of the camera's size).
    pub fn with_depth_area(mut self, depth_area: Option<Vec<f32>>) -> Result<Self, FrameError> {
        if let Some(d) = &depth_area {
            let (w, h) = (self.camera.width, self.camera.height);
            if d.len() != (w * h) as usize {
                return Err(FrameError::Shape {
                    expected: format!("area depth of {w}x{h} (the image size)"),
                    actual: format!("{} values", d.len()),
                });
            }
        }
        self.depth_area = depth_area.map(Arc::from);
        Ok(self)
    }

    /// The frame guided by its image: `luminance` (of the camera's size, [`luminance_of`])
    /// moves its camera depth's boundaries onto the image's edges with `guided`.
    pub fn with_guidance(
        mut self,
        luminance: Vec<f32>,
        guided: crate::depth::guided::GuidedBoundaries,
    ) -> Result<Self, FrameError> {
        let (w, h) = (self.camera.width, self.camera.height);
        if luminance.len() != (w * h) as usize {
            return Err(FrameError::Shape {
                expected: format!("an image of {w}x{h} (the camera's size)"),
                actual: format!("{} pixels", luminance.len()),
            });
        }
        self.luminance = Some(Arc::from(luminance));
        self.guided_boundaries = Some(guided);
        Ok(self)
    }

    /// The frame with only the points where `keep` is true (one flag per point; their
    /// sweep times with them).
    pub fn retain_points(mut self, keep: &[bool]) -> Result<Self, FrameError> {
        if keep.len() != self.points.len() {
            return Err(FrameError::Invalid(format!(
                "{}: {} flags for {} points",
                self.name,
                keep.len(),
                self.points.len()
            )));
        }
        let mut flags = keep.iter();
        self.points.retain(|_| *flags.next().unwrap_or(&false));
        if let Some(r) = &self.rings {
            let kept: Vec<u16> = (r.iter().zip(keep))
                .filter(|(_, k)| **k)
                .map(|(r, _)| *r)
                .collect();
            self.rings = Some(Arc::from(kept));
        }
        if let Some(s) = &mut self.sweep {
            let mut flags = keep.iter();
            s.dt.retain(|_| *flags.next().unwrap_or(&false));
        }
        if self.points.is_empty() {
            return Err(FrameError::Invalid(format!("{}: no point left", self.name)));
        }
        Ok(self)
    }

    /// The frame with its sweep's motion (one time per point).
    pub fn with_sweep(mut self, sweep: Option<SweepMotion>) -> Result<Self, FrameError> {
        if let Some(s) = &sweep {
            if s.dt.len() != self.points.len() {
                return Err(FrameError::Invalid(format!(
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

    /// The frame with [`CalibFrame::compensated_points`]; the frame itself when it has no
    /// sweep motion.
    pub fn compensated(&self, cam_from_lidar: &Se3) -> Cow<'_, CalibFrame> {
        match &self.sweep {
            None => Cow::Borrowed(self),
            // Compensated once: the copy has no motion left to take out.
            Some(_) => Cow::Owned(CalibFrame {
                name: self.name.clone(),
                points: self.compensated_points(cam_from_lidar).into_owned(),
                camera: self.camera,
                cam_from_lidar: self.cam_from_lidar,
                depth: self.depth.clone(),
                index: self.index,
                sweep: None,
                depth_area: self.depth_area.clone(),
                masked_depth: self.masked_depth,
                rings: self.rings.clone(),
                luminance: self.luminance.clone(),
                guided_boundaries: self.guided_boundaries,
            }),
        }
    }

    /// Reads frame `i` of a rendered sequence (velodyne, GT depth EXR to emulate the
    /// monocular estimator from, calib, and the sweep's motion where the sequence has it).
    pub fn from_sequence(layout: &SequenceLayout, i: u32) -> Result<Self, FrameError> {
        let frame = Self::from_sequence_as_measured(layout, i)?.with_sequence_meta(layout, i)?;
        let path = layout.depth_area(i);
        let area = match path.exists() {
            true => {
                let (w, h, d) = read_depth_exr(&path)?;
                let c = frame.camera;
                crate::depth::camera_depth::check_size(&path, (w, h), (c.width, c.height))?;
                Some(d)
            }
            false => None,
        };
        frame.with_depth_area(area)
    }

    /// The frame guided by its sequence's image (`image_2/`, where there is one): its
    /// camera depth's boundaries are moved onto the image's edges with `guided`
    /// ([`CalibFrame::guided_boundaries`]). None leaves the frame as it is.
    pub fn with_sequence_guidance(
        self,
        layout: &SequenceLayout,
        i: u32,
        guided: Option<crate::depth::guided::GuidedBoundaries>,
    ) -> Result<Self, FrameError> {
        let image = layout.image(i);
        let Some(p) = guided.filter(|_| image.exists()) else {
            return Ok(self);
        };
        let size = (self.camera.width, self.camera.height);
        self.with_guidance(read_luminance(&image, size)?, p)
    }

    /// The frame with what its sequence's `velodyne_meta/` says of its points, read once:
    /// each point's ring, and the sweep's motion where the sequence also has its poses and
    /// times ([`SweepMotion::from_sequence`]). The frame as it is without a side file.
    pub fn with_sequence_meta(self, layout: &SequenceLayout, i: u32) -> Result<Self, FrameError> {
        let path = layout.velodyne_meta(i);
        if !path.exists() {
            return Ok(self);
        }
        let meta = unicalib_core::io::point_meta::read_point_meta(&path)?;
        let sweep = SweepMotion::from_sequence(layout, i, &meta, self.points.len())?;
        let rings = meta.iter().map(|m| m.ring).collect();
        self.with_sweep(sweep)?.with_rings(Some(rings))
    }

    /// Frame `i` of a rendered sequence without its sweep's motion (training's view).
    /// A sequence without depth maps (a recording) gives [`CameraDepthSource::Absent`], its
    /// image size from `image_2/`.
    pub fn from_sequence_as_measured(layout: &SequenceLayout, i: u32) -> Result<Self, FrameError> {
        let points = read_velodyne_bin(&layout.velodyne(i))?;
        let depth_path = layout.depth(i);
        let (w, h, depth) = match depth_path.exists() {
            true => {
                let (w, h, d) = read_depth_exr(&depth_path)?;
                (w, h, CameraDepthSource::Emulate(d))
            }
            false => {
                let image = layout.image(i);
                let (w, h) = image::image_dimensions(&image)
                    .map_err(|e| IoError::format(&image, e.to_string()))?;
                (w, h, CameraDepthSource::Absent)
            }
        };
        let (camera, calibrated) = read_calib(&layout.calib(), w, h)?;
        // A rig whose camera mounting changes: the frame's own truth, not calib.txt's.
        let cam_from_lidar = frame_extrinsic(layout, i)?.unwrap_or(calibrated);
        let name = format!("{}/{i:06}", layout.root.display());
        CalibFrame::new(name, i, points, &camera, cam_from_lidar, depth)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera depth with a block of NaN is masked and counted; one that is all NaN, or
    /// holds almost no valid depth, is refused by name.
    #[test]
    fn invalid_camera_depth_is_masked_and_an_unusable_one_refused() {
        let camera = PinholeCamera::new(10, 10, 5.0, 5.0, 4.5, 4.5).unwrap();
        let points = vec![[1.0, 0.0, 0.0, 0.1]];
        let make = |d: Vec<f32>| {
            let depth = CameraDepthSource::Given(d);
            CalibFrame::new("f".into(), 0, points.clone(), &camera, Se3::IDENTITY, depth)
        };
        let mut d = vec![5.0f32; 100];
        d[..30].fill(f32::NAN);
        d[30] = -1.0;
        d[31] = f32::INFINITY;
        let f = make(d).unwrap();
        assert_eq!(f.masked_depth, 32);
        let CameraDepthSource::Given(kept) = &f.depth else {
            panic!("given depth")
        };
        assert!(kept[..32].iter().all(|&v| v == 0.0) && kept[32] == 5.0);
        let e = make(vec![f32::NAN; 100]).unwrap_err().to_string();
        assert!(
            e.contains("unusable") && e.contains("100 not finite"),
            "{e}"
        );
        assert!(make(vec![0.0; 100]).is_err(), "no depth at all");
    }

    #[test]
    fn retained_points_keep_their_sweep_times() {
        let camera = PinholeCamera::new(4, 2, 2.0, 2.0, 1.5, 0.5).unwrap();
        let points = vec![
            [1.0, 0.0, 0.0, 0.1],
            [2.0, 0.0, 0.0, 0.2],
            [3.0, 0.0, 0.0, 0.3],
        ];
        let depth = CameraDepthSource::Given(vec![5.0; 8]);
        let frame = CalibFrame::new("f".into(), 0, points, &camera, Se3::IDENTITY, depth)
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
