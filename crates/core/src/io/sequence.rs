//! A rendered sequence on disk, in KITTI odometry's layout with unicalib's ground truth beside
//! it:
//!
//! ```text
//! OUT/calib.txt                P0..P3 (= K [I|0] of the simulated camera) and Tr (= cam_from_lidar)
//! OUT/times.txt                camera exposure time of each frame, seconds
//! OUT/poses.txt                camera pose of each frame in the first camera's frame (KITTI style)
//! OUT/image_2/NNNNNN.png       RGB
//! OUT/velodyne/NNNNNN.bin      N x (x, y, z, reflectance) f32, LiDAR frame, not motion compensated
//! OUT/velodyne_meta/NNNNNN.bin per-point time, ring, instance id (see io::point_meta)
//! OUT/depth_2/NNNNNN.exr       GT planar depth at the pixel centres (f32, 0 = sky)
//! OUT/depth_area_2/NNNNNN.exr  the same averaged over each pixel's area (edges sub-pixel)
//! OUT/instance_2/NNNNNN.png    GT instance ids (u16, 0 = static or sky)
//! OUT/sequence.json            rig, sensor config, per-frame poses and times, seed, scene, version
//! OUT/render_job.json          what decides the frames (crate::render::sequence::RenderSettings)
//! ```
use super::images::{write_depth_exr, write_rgb_png, write_u16_png};
use super::kitti::{write_velodyne_bin, CalibFile};
use super::point_meta::{write_point_meta, PointMeta};
use crate::error::IoError;
use crate::geometry::Se3;
use crate::measurement::{CameraImage, LidarScan};
use crate::sensor::{PinholeCamera, SpinningLidarParams};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Paths of one sequence folder.
#[derive(Clone, Debug)]
pub struct SequenceLayout {
    pub root: PathBuf,
}

impl SequenceLayout {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        SequenceLayout { root: root.into() }
    }
    fn frame_file(&self, dir: &str, i: u32, ext: &str) -> PathBuf {
        self.root.join(dir).join(format!("{i:06}.{ext}"))
    }
    pub fn image(&self, i: u32) -> PathBuf {
        self.frame_file("image_2", i, "png")
    }
    pub fn velodyne(&self, i: u32) -> PathBuf {
        self.frame_file("velodyne", i, "bin")
    }
    pub fn velodyne_meta(&self, i: u32) -> PathBuf {
        self.frame_file("velodyne_meta", i, "bin")
    }
    pub fn depth(&self, i: u32) -> PathBuf {
        self.frame_file("depth_2", i, "exr")
    }
    /// [`crate::measurement::CameraImage::depth_area`]; sequences rendered with
    /// `area_depth_grid = 0` have none.
    pub fn depth_area(&self, i: u32) -> PathBuf {
        self.frame_file("depth_area_2", i, "exr")
    }
    pub fn instance(&self, i: u32) -> PathBuf {
        self.frame_file("instance_2", i, "png")
    }
    pub fn calib(&self) -> PathBuf {
        self.root.join("calib.txt")
    }
    pub fn times(&self) -> PathBuf {
        self.root.join("times.txt")
    }
    pub fn poses(&self) -> PathBuf {
        self.root.join("poses.txt")
    }
    pub fn info(&self) -> PathBuf {
        self.root.join("sequence.json")
    }
    /// The settings the frames were rendered with ([`crate::render::sequence`]).
    pub fn render_job(&self) -> PathBuf {
        self.root.join("render_job.json")
    }
    /// The per-frame folders, each frame a file named by its index.
    pub fn frame_dirs(&self) -> Vec<PathBuf> {
        [
            "image_2",
            "velodyne",
            "velodyne_meta",
            "depth_2",
            "depth_area_2",
            "instance_2",
        ]
        .iter()
        .map(|d| self.root.join(d))
        .chain([self.root.join("depth_2_png16")])
        .collect()
    }
}

/// Per-frame ground truth.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrameInfo {
    pub index: u32,
    pub sweep_start: f64,
    pub camera_time: f64,
    /// LiDAR pose at the sweep start and at the camera exposure, world frame, 3x4 row-major.
    pub world_from_lidar_at_sweep_start: [f64; 12],
    pub world_from_lidar_at_camera: [f64; 12],
    pub world_from_cam: [f64; 12],
    pub points: usize,
    /// The true extrinsic at this frame's exposure where the rig's camera mounting changes
    /// during the sequence (`calib.txt` holds the one before the change); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cam_from_lidar: Option<[f64; 12]>,
    /// Fraction of points on dynamic objects.
    pub dynamic_point_fraction: f64,
    pub dynamic_pixel_fraction: f64,
}

/// `sequence.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SequenceInfo {
    pub unicalib_version: String,
    pub scene: String,
    pub seed: u64,
    pub camera: PinholeCamera,
    pub lidar: SpinningLidarParams,
    pub cam_from_lidar: [f64; 12],
    pub vehicle_from_lidar: [f64; 12],
    pub frame_rate: f64,
    pub instances: Vec<(u16, String)>,
    pub frames: Vec<FrameInfo>,
}

impl SequenceInfo {
    pub fn write(&self, layout: &SequenceLayout) -> Result<(), IoError> {
        let path = layout.info();
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| IoError::format(&path, e.to_string()))?;
        super::atomic::write_atomic(&path, text.as_bytes())
    }
    pub fn read(layout: &SequenceLayout) -> Result<Self, IoError> {
        let path = layout.info();
        let text = std::fs::read_to_string(&path).map_err(|e| IoError::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| IoError::format(&path, e.to_string()))
    }
}

/// The most `sequence.json` may hold (a million frames' entries take about 1 GB).
pub const MAX_INFO_BYTES: u64 = 1 << 30;

/// Frame `i`'s true extrinsic where `sequence.json` records one per frame (a rig whose camera
/// mounting changes during the sequence; `calib.txt` holds the mounting before the change);
/// `None` where it records none, or the folder has no `sequence.json` (a recording), and the
/// calibration file's extrinsic holds for every frame.
pub fn frame_extrinsic(layout: &SequenceLayout, i: u32) -> Result<Option<Se3>, IoError> {
    let path = layout.info();
    if !path.exists() {
        return Ok(None);
    }
    let text = super::read_text_bounded(&path, MAX_INFO_BYTES)?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| IoError::format(&path, e.to_string()))?;
    let Some(m) = v["frames"].get(i as usize).map(|f| &f["cam_from_lidar"]) else {
        return Ok(None);
    };
    if m.is_null() {
        return Ok(None);
    }
    let m: [f64; 12] = serde_json::from_value(m.clone())
        .map_err(|e| IoError::format(&path, format!("frame {i}'s cam_from_lidar: {e}")))?;
    Se3::from_row_major_3x4(&m).map(Some).ok_or_else(|| {
        IoError::format(
            &path,
            format!("frame {i}'s cam_from_lidar is not a rigid transform"),
        )
    })
}

/// Writes `calib.txt` for a camera and an extrinsic (KITTI odometry keys).
pub fn write_calib(
    layout: &SequenceLayout,
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
) -> Result<(), IoError> {
    let mut c = CalibFile::default();
    for k in ["P0", "P1", "P2", "P3"] {
        c.set(k, &camera.p_matrix());
    }
    c.set("Tr", &cam_from_lidar.to_row_major_3x4());
    c.write(&layout.calib(), &["P0", "P1", "P2", "P3", "Tr"])
}

/// Reads `calib.txt` (KITTI odometry): camera 2's K from P2 and cam2_from_velo = [P2's
/// baseline] * Tr. The image size must be given (KITTI's calib files have none).
pub fn read_calib(path: &Path, width: u32, height: u32) -> Result<(PinholeCamera, Se3), IoError> {
    let c = CalibFile::read(path)?;
    let p2 = c.get_3x4("P2", path)?;
    let tr = c.get_3x4("Tr", path)?;
    let (cam, t) = PinholeCamera::from_kitti_p(&p2, width, height)
        .map_err(|e| IoError::format(path, e.to_string()))?;
    super::frame::check_principal_point(&cam, path)?;
    let cam0_from_velo = Se3::from_row_major_3x4(&tr)
        .ok_or_else(|| IoError::format(path, "Tr is not a rigid transform"))?;
    Ok((cam, Se3::from_translation(t) * cam0_from_velo))
}

/// Writes one frame's files.
pub fn write_frame(
    layout: &SequenceLayout,
    index: u32,
    cam: &CameraImage,
    scan: &LidarScan,
) -> Result<(), IoError> {
    write_rgb_png(&layout.image(index), cam.width, cam.height, &cam.rgb)?;
    write_depth_exr(&layout.depth(index), cam.width, cam.height, &cam.depth)?;
    if let Some(d) = &cam.depth_area {
        write_depth_exr(&layout.depth_area(index), cam.width, cam.height, d)?;
    }
    write_u16_png(
        &layout.instance(index),
        cam.width,
        cam.height,
        &cam.instance,
    )?;
    let pts: Vec<[f32; 4]> = scan
        .points
        .iter()
        .map(|p| [p.x, p.y, p.z, p.intensity])
        .collect();
    write_velodyne_bin(&layout.velodyne(index), &pts)?;
    let meta: Vec<PointMeta> = scan
        .points
        .iter()
        .map(|p| PointMeta {
            time: p.time,
            ring: p.ring,
            instance: p.instance,
        })
        .collect();
    write_point_meta(&layout.velodyne_meta(index), &meta)
}

impl SequenceLayout {
    /// How many frames the sequence holds: its `velodyne/*.bin` files; none is an error.
    pub fn frame_count(&self) -> Result<u32, IoError> {
        let dir = self.root.join("velodyne");
        let n = std::fs::read_dir(&dir)
            .map_err(|e| IoError::io(&dir, e))?
            .filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "bin"))
            })
            .count();
        if n == 0 {
            return Err(IoError::format(&dir, "no scans: empty sequence"));
        }
        u32::try_from(n).map_err(|_| IoError::format(&dir, format!("{n} scans: too many")))
    }
}
