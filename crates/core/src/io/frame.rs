//! One `Frame` type out of every supported layout: unicalib's own sequences (KITTI odometry
//! layout), KITTI odometry, KITTI raw, KITTI object, KITTI-360 perspective cameras, and a
//! plain rig folder ([`RigFolder`]: images, scans and a `rig.json`) for any other rig.
//!
//! Every reader folds the rectification into `cam_from_lidar`, so projecting with K and
//! `cam_from_lidar` is exactly KITTI's `P_rect * R_rect * Tr_velo_to_cam`:
//! - odometry: `cam2_from_velo = [P2 baseline] * Tr`;
//! - raw: `[P_rect_02 baseline] * R_rect_00 * [R | T]` of `calib_velo_to_cam.txt`;
//! - object: `[P2 baseline] * R0_rect * Tr_velo_to_cam`;
//! - KITTI-360: `[P_rect_00 baseline] * R_rect_00 * inv(cam0_to_velo)`.
use super::images::read_rgb_png;
use super::kitti::{read_velodyne_bin, CalibFile};
use crate::error::IoError;
use crate::geometry::Se3;
use crate::sensor::PinholeCamera;
use glam::{DMat3, DQuat};
use std::path::{Path, PathBuf};

/// An image, a LiDAR cloud and the calibration between them.
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[u8; 3]>,
    /// x, y, z, reflectance in the LiDAR frame.
    pub points: Vec<[f32; 4]>,
    pub camera: PinholeCamera,
    /// Ground-truth (or dataset-provided) extrinsic, when known.
    pub cam_from_lidar: Option<Se3>,
    /// Camera timestamp in seconds, when the layout has one.
    pub timestamp: Option<f64>,
    pub image_path: PathBuf,
    pub velodyne_path: PathBuf,
}

/// Supported layouts.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
pub enum Layout {
    /// `SEQ/{image_2, velodyne, calib.txt, times.txt}` (also what `unicalib render` writes).
    Odometry,
    /// `DATE/{calib_cam_to_cam.txt, calib_velo_to_cam.txt}`, `DATE/DRIVE/{image_02, velodyne_points}/data`.
    Raw,
    /// `SPLIT/{image_2, velodyne, calib}/NNNNNN.*`.
    Object,
    /// `ROOT/{calibration, data_2d_raw/SEQ/image_00/data_rect, data_3d_raw/SEQ/velodyne_points/data}`.
    Kitti360,
    /// `ROOT/{rig.json or rig.yaml, images/NNNNNN.{png,jpg}, scans/NNNNNN.{bin,pcd,ply}}`
    /// ([`RigFolder`]).
    Folder,
}

impl Layout {
    /// The layout of the dataset at `root` (as [`read_frame`] takes it), where its files say
    /// so unambiguously: `calib.txt` (odometry), `calib/` (object), the date folder's
    /// `calib_velo_to_cam.txt` (raw), `calibration/perspective.txt` (KITTI-360), `rig.json`
    /// (a rig folder).
    pub fn detect(root: &Path) -> Option<Layout> {
        let found: Vec<Layout> = [
            (Layout::Odometry, root.join("calib.txt").is_file()),
            (Layout::Object, root.join("calib").is_dir()),
            (
                Layout::Raw,
                root.join("image_02").is_dir()
                    && (root.parent()).is_some_and(|d| d.join("calib_velo_to_cam.txt").is_file()),
            ),
            (
                Layout::Kitti360,
                root.join("calibration/perspective.txt").is_file(),
            ),
            (
                Layout::Folder,
                RIG_FILES.iter().any(|f| root.join(f).is_file()),
            ),
        ]
        .into_iter()
        .filter_map(|(l, here)| here.then_some(l))
        .collect();
        match found[..] {
            [one] => Some(one),
            _ => None,
        }
    }

    /// Frame `index`'s image, where [`read_frame`] looks for it.
    pub fn image_path(self, root: &Path, index: u32, sequence: Option<&str>) -> PathBuf {
        match self {
            Layout::Odometry | Layout::Object => root.join(format!("image_2/{index:06}.png")),
            Layout::Raw => root.join(format!("image_02/data/{index:010}.png")),
            Layout::Kitti360 => root.join(format!(
                "data_2d_raw/{}/image_00/data_rect/{index:010}.png",
                sequence.unwrap_or("")
            )),
            Layout::Folder => first_existing(root, "images", index, &["png", "jpg", "jpeg"]),
        }
    }

    /// Frame `index`'s scan, where [`read_frame`] looks for it.
    pub fn velodyne_path(self, root: &Path, index: u32, sequence: Option<&str>) -> PathBuf {
        match self {
            Layout::Odometry | Layout::Object => root.join(format!("velodyne/{index:06}.bin")),
            Layout::Raw => root.join(format!("velodyne_points/data/{index:010}.bin")),
            Layout::Kitti360 => root.join(format!(
                "data_3d_raw/{}/velodyne_points/data/{index:010}.bin",
                sequence.unwrap_or("")
            )),
            Layout::Folder => first_existing(root, "scans", index, &["bin", "pcd", "ply"]),
        }
    }

    /// How many frames the dataset has: its images numbered from 0 without a gap (at most
    /// `limit`, so a huge folder is not walked to the end).
    pub fn frame_count(self, root: &Path, sequence: Option<&str>, limit: u32) -> u32 {
        (0..limit)
            .find(|&i| !self.image_path(root, i, sequence).is_file())
            .unwrap_or(limit)
    }
}

/// A rig folder's calibration file as unicalib writes it.
pub const RIG_FILE: &str = "rig.json";

/// The names a rig folder's calibration file may have: JSON, or the same fields in YAML.
pub const RIG_FILES: [&str; 3] = [RIG_FILE, "rig.yaml", "rig.yml"];

/// `ROOT/DIR/NNNNNN.EXT` for the first of `exts` that exists (the first if none does, so
/// that the error names a file).
fn first_existing(root: &Path, dir: &str, index: u32, exts: &[&str]) -> PathBuf {
    let at = |e: &str| root.join(format!("{dir}/{index:06}.{e}"));
    (exts.iter().map(|e| at(e)))
        .find(|p| p.is_file())
        .unwrap_or_else(|| at(exts[0]))
}

/// A rig folder's `rig.json`: the camera's intrinsics (the image gives its size), its lens
/// distortion, and the extrinsic where one is known (the initial guess of `calibrate`).
///
/// ```json
/// {
///   "camera": { "fx": 721.5, "fy": 721.5, "cx": 609.6, "cy": 172.9,
///               "distortion": [-0.37, 0.20, 0.0002, -0.0004, -0.07] },
///   "cam_from_lidar": [0.0, -1.0, 0.0, 0.0,  0.0, 0.0, -1.0, -0.08,  1.0, 0.0, 0.0, -0.27]
/// }
/// ```
/// or the same fields as YAML in `rig.yaml` (or `rig.yml`; a folder holds one of the three):
///
/// ```yaml
/// camera:
///   fx: 721.5
///   fy: 721.5
///   cx: 609.6
///   cy: 172.9
///   distortion: [-0.37, 0.20, 0.0002, -0.0004, -0.07]
/// cam_from_lidar: [0.0, -1.0, 0.0, 0.0,  0.0, 0.0, -1.0, -0.08,  1.0, 0.0, 0.0, -0.27]
/// ```
/// `distortion` is OpenCV's k1, k2, p1, p2[, k3] (left out: none); with `"model": "fisheye"`
/// it is OpenCV `cv::fisheye`'s k1, k2, k3, k4 (left out: the equidistant fisheye). Images are
/// undistorted to the pinhole of the same K on reading. `cam_from_lidar` is 3x4 row-major, LiDAR to camera
/// (x right, y down, z forward), metres.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFolder {
    pub camera: RigCamera,
    #[serde(default)]
    pub cam_from_lidar: Option<Vec<f64>>,
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigCamera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// The lens model `distortion` is for.
    #[serde(default)]
    pub model: LensModel,
    #[serde(default)]
    pub distortion: Vec<f64>,
}

/// Which lens model a rig folder's `distortion` is for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LensModel {
    /// OpenCV's `distCoeffs`: k1, k2, p1, p2[, k3].
    #[default]
    BrownConrady,
    /// OpenCV `cv::fisheye`: k1, k2, k3, k4 (Kannala-Brandt).
    Fisheye,
}

impl RigFolder {
    /// The rig folder's calibration file: the one of [`RIG_FILES`] it holds (none, or more
    /// than one, is an error).
    pub fn path(root: &Path) -> Result<PathBuf, IoError> {
        let found: Vec<PathBuf> = (RIG_FILES.iter().map(|f| root.join(f)))
            .filter(|p| p.is_file())
            .collect();
        match &found[..] {
            [one] => Ok(one.clone()),
            [] => Err(IoError::format(
                root,
                format!("a rig folder needs one of {}", RIG_FILES.join(", ")),
            )),
            _ => Err(IoError::format(
                root,
                format!(
                    "a rig folder holds one calibration file, not {} ({})",
                    found.len(),
                    (found.iter().filter_map(|p| p.file_name()?.to_str()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )),
        }
    }

    /// Reads the folder's calibration file ([`RigFolder::path`]).
    pub fn read(root: &Path) -> Result<Self, IoError> {
        Self::read_file(&Self::path(root)?)
    }

    /// Reads a rig file, JSON or YAML by its name.
    pub fn read_file(path: &Path) -> Result<Self, IoError> {
        // A rig file is a few hundred bytes.
        let text = super::read_text_bounded(path, 1 << 20)?;
        let bad = |e: String| IoError::format(path, format!("not a rig file: {e}"));
        match is_yaml(path) {
            true => serde_yaml::from_str(&text).map_err(|e| bad(e.to_string())),
            false => serde_json::from_str(&text).map_err(|e| bad(e.to_string())),
        }
    }

    /// The rig as the text of a file named `path`: YAML for `.yaml` / `.yml`, else JSON.
    pub fn to_text(&self, path: &Path) -> String {
        match is_yaml(path) {
            true => serde_yaml::to_string(self).expect("a rig serialises"),
            false => serde_json::to_string_pretty(self).expect("a rig serialises"),
        }
    }

    /// The extrinsic it holds, if any.
    pub fn extrinsic(&self, path: &Path) -> Result<Option<Se3>, IoError> {
        let Some(v) = &self.cam_from_lidar else {
            return Ok(None);
        };
        let m: [f64; 12] = v.as_slice().try_into().map_err(|_| {
            IoError::format(
                path,
                format!(
                    "cam_from_lidar has {} values, 12 expected (3x4 row-major)",
                    v.len()
                ),
            )
        })?;
        rigid(&m, path, "cam_from_lidar").map(Some)
    }
}

/// Reads a rig folder's frame: the image (undistorted where the rig has a lens model), the
/// scan (KITTI `.bin`, or unicalib's PCD or PLY).
fn read_folder_frame(root: &Path, index: u32) -> Result<Frame, IoError> {
    let rig_path = RigFolder::path(root)?;
    let rig = RigFolder::read_file(&rig_path)?;
    let image = Layout::Folder.image_path(root, index, None);
    let scan = Layout::Folder.velodyne_path(root, index, None);
    let (width, height, rgb) = read_rgb_png(&image)?;
    let c = &rig.camera;
    let camera = PinholeCamera::new(width, height, c.fx, c.fy, c.cx, c.cy)
        .map_err(|e| IoError::format(&rig_path, e.to_string()))?;
    check_principal_point(&camera, &rig_path)?;
    let bad = |e: crate::error::SensorError| IoError::format(&rig_path, e.to_string());
    let rgb = match c.model {
        LensModel::BrownConrady => {
            let lens =
                crate::sensor::distortion::BrownConrady::from_opencv(&c.distortion).map_err(bad)?;
            match lens.is_identity() {
                true => rgb,
                false => lens.undistort_image(&camera, &rgb),
            }
        }
        LensModel::Fisheye => crate::sensor::distortion::Fisheye::from_opencv(&c.distortion)
            .map_err(bad)?
            .undistort_image(&camera, &rgb),
    };
    let points = match scan.extension().and_then(|e| e.to_str()) {
        Some("bin") => read_velodyne_bin(&scan)?,
        _ => (crate::io::export::read_points(&scan)?.0.iter())
            .map(|p| [p.x, p.y, p.z, p.intensity])
            .collect(),
    };
    Ok(Frame {
        width,
        height,
        rgb,
        points,
        camera,
        cam_from_lidar: rig.extrinsic(&rig_path)?,
        timestamp: None,
        image_path: image,
        velodyne_path: scan,
    })
}

fn is_yaml(path: &Path) -> bool {
    matches!(
        path.extension().and_then(|e| e.to_str()),
        Some("yaml" | "yml")
    )
}

/// A principal point outside the image means the image and the calibration do not belong
/// together (a KITTI calib file carries no image size).
pub fn check_principal_point(camera: &PinholeCamera, calib_path: &Path) -> Result<(), IoError> {
    let (w, h) = (camera.width, camera.height);
    if !(0.0..=w as f64).contains(&camera.cx) || !(0.0..=h as f64).contains(&camera.cy) {
        return Err(IoError::format(
            calib_path,
            format!("principal point ({:.1}, {:.1}) lies outside the {w}x{h} image: image and calibration do not match", camera.cx, camera.cy),
        ));
    }
    Ok(())
}

/// The keys of a KITTI object `calib/NNNNNN.txt`, in the order KITTI writes them.
pub const OBJECT_CALIB_KEYS: [&str; 7] = [
    "P0",
    "P1",
    "P2",
    "P3",
    "R0_rect",
    "Tr_velo_to_cam",
    "Tr_imu_to_velo",
];

pub(crate) fn rotation_from_rows(m: &[f64], path: &Path) -> Result<Se3, IoError> {
    let full = [
        m[0], m[1], m[2], 0.0, m[3], m[4], m[5], 0.0, m[6], m[7], m[8], 0.0,
    ];
    Se3::from_row_major_3x4(&full)
        .ok_or_else(|| IoError::format(path, "rectifying rotation is not a rotation"))
}

fn rigid(m: &[f64; 12], path: &Path, key: &str) -> Result<Se3, IoError> {
    Se3::from_row_major_3x4(m)
        .ok_or_else(|| IoError::format(path, format!("{key} is not a rigid transform")))
}

fn load(
    image: PathBuf,
    velodyne: PathBuf,
    camera_p: &[f64; 12],
    cam0_from_velo: Se3,
    timestamp: Option<f64>,
    calib_path: &Path,
) -> Result<Frame, IoError> {
    let (width, height, rgb) = read_rgb_png(&image)?;
    let points = read_velodyne_bin(&velodyne)?;
    let (camera, baseline) = PinholeCamera::from_kitti_p(camera_p, width, height)
        .map_err(|e| IoError::format(calib_path, e.to_string()))?;
    check_principal_point(&camera, calib_path)?;
    Ok(Frame {
        width,
        height,
        rgb,
        points,
        camera,
        cam_from_lidar: Some(Se3::from_translation(baseline) * cam0_from_velo),
        timestamp,
        image_path: image,
        velodyne_path: velodyne,
    })
}

/// What unicalib writes beside an odometry frame must fit the frame, whichever command reads
/// it: the points' side file has one entry per point, the depth maps and the instance mask
/// have the image's size, and `sequence.json`'s camera is the image's size. Files that are
/// not there are not checked (a user's KITTI data has none of them); sizes come from the
/// headers, so the check costs a few small reads.
fn check_side_files(root: &Path, index: u32, frame: &Frame) -> Result<(), IoError> {
    let meta = root.join(format!("velodyne_meta/{index:06}.bin"));
    // An empty scan is its own error, which calibration reports per frame ("empty point
    // cloud"); it is not compared with its side file here.
    if meta.exists() && !frame.points.is_empty() {
        let n = crate::io::point_meta::point_meta_count(&meta)?;
        if n != frame.points.len() {
            return Err(IoError::format(
                &meta,
                format!(
                    "describes {n} points, {} holds {}",
                    frame.velodyne_path.display(),
                    frame.points.len()
                ),
            ));
        }
    }
    let image = (frame.width, frame.height);
    let fits = |path: PathBuf, size: (u32, u32)| -> Result<(), IoError> {
        if size != image {
            return Err(IoError::format(
                &path,
                format!(
                    "is {}x{}, the frame's image {}x{}",
                    size.0, size.1, image.0, image.1
                ),
            ));
        }
        Ok(())
    };
    for dir in ["depth_2", "depth_area_2"] {
        let p = root.join(format!("{dir}/{index:06}.exr"));
        if p.exists() {
            let size = crate::io::images::exr_size(&p)?;
            fits(p, size)?;
        }
    }
    let p = root.join(format!("instance_2/{index:06}.png"));
    if p.exists() {
        let size = crate::io::images::png_size(&p)?;
        fits(p, size)?;
    }
    let info = root.join("sequence.json");
    if info.exists() {
        #[derive(serde::Deserialize)]
        struct Camera {
            width: u32,
            height: u32,
        }
        #[derive(serde::Deserialize)]
        struct Info {
            camera: Camera,
        }
        // A sequence.json that does not parse is its readers' to report (`dataset stats`
        // says which figures it cannot give); the frame's own files are still checked.
        let text = std::fs::read_to_string(&info).map_err(|e| IoError::io(&info, e))?;
        let Ok(i) = serde_json::from_str::<Info>(&text) else {
            return Ok(());
        };
        if (i.camera.width, i.camera.height) != image {
            return Err(IoError::format(
                &frame.image_path,
                format!(
                    "is {}x{}, sequence.json's camera {}x{}",
                    image.0, image.1, i.camera.width, i.camera.height
                ),
            ));
        }
    }
    Ok(())
}

/// Parses KITTI raw's "2011-09-26 13:02:25.964389445" into seconds of the day.
fn raw_timestamp(line: &str) -> Option<f64> {
    let t = line.split_whitespace().nth(1)?;
    let mut it = t.split(':');
    let (h, m, s) = (
        it.next()?.parse::<f64>().ok()?,
        it.next()?.parse::<f64>().ok()?,
        it.next()?.parse::<f64>().ok()?,
    );
    let t = h * 3600.0 + m * 60.0 + s;
    t.is_finite().then_some(t)
}

/// Reads frame `index` of a dataset folder in `layout`.
///
/// `root` is: the sequence folder (odometry), the drive folder `DATE/DATE_drive_NNNN_sync`
/// (raw; calibration files in its parent), the split folder, e.g. `training` (object), or the
/// KITTI-360 root with `sequence` naming `2013_05_28_drive_NNNN_sync` (KITTI-360).
pub fn read_frame(
    layout: Layout,
    root: &Path,
    index: u32,
    sequence: Option<&str>,
) -> Result<Frame, IoError> {
    match layout {
        Layout::Odometry => {
            let calib_path = root.join("calib.txt");
            let c = CalibFile::read(&calib_path)?;
            let p2 = c.get_3x4("P2", &calib_path)?;
            let tr = rigid(&c.get_3x4("Tr", &calib_path)?, &calib_path, "Tr")?;
            let ts = root.join("times.txt");
            let t = if ts.exists() {
                crate::io::kitti::read_times(&ts)?
                    .get(index as usize)
                    .copied()
            } else {
                None
            };
            let frame = load(
                layout.image_path(root, index, sequence),
                layout.velodyne_path(root, index, sequence),
                &p2,
                tr,
                t,
                &calib_path,
            )?;
            check_side_files(root, index, &frame)?;
            Ok(frame)
        }
        Layout::Raw => {
            let date = root.parent().ok_or_else(|| {
                IoError::format(root, "a raw drive folder sits inside its date folder")
            })?;
            let cc_path = date.join("calib_cam_to_cam.txt");
            let vc_path = date.join("calib_velo_to_cam.txt");
            let cc = CalibFile::read(&cc_path)?;
            let vc = CalibFile::read(&vc_path)?;
            let p2 = cc.get_3x4("P_rect_02", &cc_path)?;
            let r_rect = rotation_from_rows(cc.get("R_rect_00", 9, &cc_path)?, &cc_path)?;
            let r = vc.get("R", 9, &vc_path)?;
            let t = vc.get("T", 3, &vc_path)?;
            let m = [
                r[0], r[1], r[2], t[0], r[3], r[4], r[5], t[1], r[6], r[7], r[8], t[2],
            ];
            let velo = rigid(&m, &vc_path, "R|T")?;
            let ts_path = root.join("image_02/timestamps.txt");
            let ts = if ts_path.exists() {
                let text =
                    std::fs::read_to_string(&ts_path).map_err(|e| IoError::io(&ts_path, e))?;
                let line = text.lines().nth(index as usize).ok_or_else(|| {
                    IoError::format(&ts_path, format!("no line for frame {index}"))
                })?;
                Some(raw_timestamp(line).ok_or_else(|| IoError::Line {
                    path: ts_path.clone(),
                    line: index as usize + 1,
                    reason: format!("not a KITTI raw timestamp: {line:?}"),
                })?)
            } else {
                None
            };
            load(
                layout.image_path(root, index, sequence),
                layout.velodyne_path(root, index, sequence),
                &p2,
                r_rect * velo,
                ts,
                &cc_path,
            )
        }
        Layout::Object => {
            let calib_path = root.join(format!("calib/{index:06}.txt"));
            let c = CalibFile::read(&calib_path)?;
            let p2 = c.get_3x4("P2", &calib_path)?;
            let r0 = rotation_from_rows(c.get("R0_rect", 9, &calib_path)?, &calib_path)?;
            let tr = rigid(
                &c.get_3x4("Tr_velo_to_cam", &calib_path)?,
                &calib_path,
                "Tr_velo_to_cam",
            )?;
            load(
                layout.image_path(root, index, sequence),
                layout.velodyne_path(root, index, sequence),
                &p2,
                r0 * tr,
                None,
                &calib_path,
            )
        }
        Layout::Kitti360 => {
            let seq = sequence.ok_or_else(|| {
                IoError::format(
                    root,
                    "KITTI-360 needs a sequence name (e.g. 2013_05_28_drive_0000_sync)",
                )
            })?;
            let persp = root.join("calibration/perspective.txt");
            let c2v_path = root.join("calibration/calib_cam_to_velo.txt");
            let c = CalibFile::read(&persp)?;
            let p0 = c.get_3x4("P_rect_00", &persp)?;
            let r_rect = rotation_from_rows(c.get("R_rect_00", 9, &persp)?, &persp)?;
            let text = std::fs::read_to_string(&c2v_path).map_err(|e| IoError::io(&c2v_path, e))?;
            let v = (text.split_whitespace())
                .map(|t| {
                    t.parse::<f64>()
                        .map_err(|_| IoError::format(&c2v_path, format!("{t:?} is not a number")))
                })
                .collect::<Result<Vec<f64>, IoError>>()?;
            if v.len() != 12 {
                return Err(IoError::format(
                    &c2v_path,
                    format!("{} values, expected 12 (3x4 cam0 -> velo)", v.len()),
                ));
            }
            let m: [f64; 12] = std::array::from_fn(|i| v[i]);
            let velo_from_cam0 = rigid(&m, &c2v_path, "cam_to_velo")?;
            load(
                layout.image_path(root, index, Some(seq)),
                layout.velodyne_path(root, index, Some(seq)),
                &p0,
                r_rect * velo_from_cam0.inverse(),
                None,
                &persp,
            )
        }
        Layout::Folder => read_folder_frame(root, index),
    }
}

/// A rectifying rotation as the 9 row-major values KITTI stores.
pub fn rotation_rows(r: &Se3) -> [f64; 9] {
    let m = DMat3::from_quat(r.rotation);
    [
        m.x_axis.x, m.y_axis.x, m.z_axis.x, m.x_axis.y, m.y_axis.y, m.z_axis.y, m.x_axis.z,
        m.y_axis.z, m.z_axis.z,
    ]
}

/// A small rectifying rotation for tests and writers (R_rect of KITTI is about 0.5 deg).
pub fn small_rotation(roll: f64, pitch: f64, yaw: f64) -> Se3 {
    Se3::new(
        DQuat::from_euler(glam::EulerRot::ZYX, yaw, pitch, roll),
        glam::DVec3::ZERO,
    )
}

/// Writes a frame in `layout` under `root` (same arguments as [`read_frame`]), splitting
/// `cam_from_lidar` into the layout's rectifying rotation `r_rect` and extrinsic so that
/// reading it back gives the same projection. The camera's P has no baseline column.
pub fn write_frame(
    layout: Layout,
    root: &Path,
    index: u32,
    sequence: Option<&str>,
    frame: &Frame,
    r_rect: &Se3,
) -> Result<(), IoError> {
    use super::images::write_rgb_png;
    use super::kitti::write_velodyne_bin;
    let ext = frame
        .cam_from_lidar
        .ok_or_else(|| IoError::format(root, "frame has no extrinsic to write"))?;
    let unrect = r_rect.inverse() * ext; // cam0 (unrectified) from velo
    let p = frame.camera.p_matrix();
    let rr = rotation_rows(r_rect);
    let mut c = CalibFile::default();
    let (image, velodyne) = match layout {
        Layout::Odometry => {
            for k in ["P0", "P1", "P2", "P3"] {
                c.set(k, &p);
            }
            c.set("Tr", &ext.to_row_major_3x4());
            c.write(&root.join("calib.txt"), &["P0", "P1", "P2", "P3", "Tr"])?;
            (
                root.join(format!("image_2/{index:06}.png")),
                root.join(format!("velodyne/{index:06}.bin")),
            )
        }
        Layout::Raw => {
            let date = root.parent().ok_or_else(|| {
                IoError::format(root, "a raw drive folder sits inside its date folder")
            })?;
            c.set("P_rect_02", &p);
            c.set("R_rect_00", &rr);
            c.write(
                &date.join("calib_cam_to_cam.txt"),
                &["R_rect_00", "P_rect_02"],
            )?;
            let m = unrect.to_row_major_3x4();
            let mut v = CalibFile::default();
            v.set(
                "R",
                &[m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]],
            );
            v.set("T", &[m[3], m[7], m[11]]);
            v.write(&date.join("calib_velo_to_cam.txt"), &["R", "T"])?;
            (
                root.join(format!("image_02/data/{index:010}.png")),
                root.join(format!("velodyne_points/data/{index:010}.bin")),
            )
        }
        Layout::Object => {
            for k in ["P0", "P1", "P2", "P3"] {
                c.set(k, &p);
            }
            c.set("R0_rect", &rr);
            c.set("Tr_velo_to_cam", &unrect.to_row_major_3x4());
            c.set("Tr_imu_to_velo", &Se3::IDENTITY.to_row_major_3x4());
            c.write(
                &root.join(format!("calib/{index:06}.txt")),
                &OBJECT_CALIB_KEYS,
            )?;
            (
                root.join(format!("image_2/{index:06}.png")),
                root.join(format!("velodyne/{index:06}.bin")),
            )
        }
        Layout::Folder => write_folder_frame(root, index, frame)?,
        Layout::Kitti360 => {
            let seq =
                sequence.ok_or_else(|| IoError::format(root, "KITTI-360 needs a sequence name"))?;
            c.set("P_rect_00", &p);
            c.set("R_rect_00", &rr);
            c.write(
                &root.join("calibration/perspective.txt"),
                &["P_rect_00", "R_rect_00"],
            )?;
            let m = unrect.inverse().to_row_major_3x4();
            let text: Vec<String> = m.iter().map(|v| format!("{v:.12e}")).collect();
            super::atomic::write_atomic(
                &root.join("calibration/calib_cam_to_velo.txt"),
                (text.join(" ") + "\n").as_bytes(),
            )?;
            (
                root.join(format!(
                    "data_2d_raw/{seq}/image_00/data_rect/{index:010}.png"
                )),
                root.join(format!(
                    "data_3d_raw/{seq}/velodyne_points/data/{index:010}.bin"
                )),
            )
        }
    };
    write_rgb_png(&image, frame.width, frame.height, &frame.rgb)?;
    write_velodyne_bin(&velodyne, &frame.points)
}

/// Writes a frame as a rig folder (`write_frame`'s counterpart for [`Layout::Folder`]: the
/// rectification is folded into the extrinsic, there is none to keep apart).
fn write_folder_frame(
    root: &Path,
    index: u32,
    frame: &Frame,
) -> Result<(PathBuf, PathBuf), IoError> {
    let c = &frame.camera;
    let rig = RigFolder {
        camera: RigCamera {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            model: LensModel::BrownConrady,
            distortion: vec![],
        },
        cam_from_lidar: frame.cam_from_lidar.map(|e| e.to_row_major_3x4().to_vec()),
    };
    let path = root.join(RIG_FILE);
    super::atomic::write_atomic(&path, rig.to_text(&path).as_bytes())?;
    Ok((
        root.join(format!("images/{index:06}.png")),
        root.join(format!("scans/{index:06}.bin")),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rig folder whose rig.json names a fisheye lens: its image is undistorted with the
    /// fisheye model (the middle pixel stays, the edge moves inwards), and a fisheye with the
    /// Brown-Conrady model's five coefficients is refused by name.
    #[test]
    fn a_rig_folder_with_a_fisheye_lens_is_undistorted_by_it() {
        let dir = tempfile::tempdir().unwrap();
        let camera = PinholeCamera::new(64, 48, 30.0, 30.0, 31.5, 23.5).unwrap();
        let rgb: Vec<[u8; 3]> = (0..64 * 48)
            .map(|i| [(i % 64 * 4) as u8, (i / 64 * 5) as u8, 9])
            .collect();
        let frame = Frame {
            width: 64,
            height: 48,
            rgb: rgb.clone(),
            points: vec![[5.0, 0.0, 0.0, 0.5]],
            camera,
            cam_from_lidar: Some(Se3::IDENTITY),
            timestamp: None,
            image_path: PathBuf::new(),
            velodyne_path: PathBuf::new(),
        };
        write_frame(Layout::Folder, dir.path(), 0, None, &frame, &Se3::IDENTITY).unwrap();
        let plain = read_frame(Layout::Folder, dir.path(), 0, None).unwrap();
        assert_eq!(plain.rgb, rgb);
        let rig_json = |model: &str, d: &str| {
            format!(
                r#"{{"camera": {{"fx": 30, "fy": 30, "cx": 31.5, "cy": 23.5, "model": "{model}", "distortion": {d}}}}}"#
            )
        };
        std::fs::write(
            dir.path().join(RIG_FILE),
            rig_json("fisheye", "[0.01, 0, 0, 0]"),
        )
        .unwrap();
        let f = read_frame(Layout::Folder, dir.path(), 0, None).unwrap();
        let lens = crate::sensor::distortion::Fisheye::from_opencv(&[0.01, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(f.rgb, lens.undistort_image(&camera, &rgb));
        assert_ne!(f.rgb, rgb);
        std::fs::write(
            dir.path().join(RIG_FILE),
            rig_json("fisheye", "[-0.3, 0.1, 0, 0, 0]"),
        )
        .unwrap();
        let e = read_frame(Layout::Folder, dir.path(), 0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fisheye") && e.contains("k4"), "{e}");
        std::fs::write(dir.path().join(RIG_FILE), rig_json("kannala", "[]")).unwrap();
        let e = read_frame(Layout::Folder, dir.path(), 0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("kannala"), "{e}");
    }
}
