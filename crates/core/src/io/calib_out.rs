//! A calibration written back in the layout it was read from: the input's own calibration
//! file with its extrinsic replaced and every other entry kept, so a KITTI tool (or
//! [`read_frame`](super::frame::read_frame)) reads the new extrinsic where it read the old.
//!
//! The readers fold each layout's rectification and P's baseline column into
//! `cam_from_lidar` ([`super::frame`]); this undoes the same factors, read from the same files:
//! - odometry `calib.txt`: `Tr = B^-1 * cam_from_lidar` (B: P2's baseline);
//! - raw `calib_velo_to_cam.txt`: `[R | T] = R_rect_00^-1 * B^-1 * cam_from_lidar` (B: P_rect_02's);
//! - object `calib/NNNNNN.txt`: `Tr_velo_to_cam = R0_rect^-1 * B^-1 * cam_from_lidar`;
//! - KITTI-360 `calibration/calib_cam_to_velo.txt`: `(R_rect_00^-1 * B^-1 * cam_from_lidar)^-1`;
//! - a rig folder's `rig.json` or `rig.yaml`: `cam_from_lidar` itself (its camera and lens
//!   kept, in the input's format).
use super::atomic::write_atomic;
use super::frame::{rotation_from_rows, Layout, OBJECT_CALIB_KEYS};
use super::kitti::CalibFile;
use crate::error::IoError;
use crate::geometry::Se3;
use crate::sensor::PinholeCamera;
use std::path::{Path, PathBuf};

/// P's baseline column as the translation it folds in (the image size does not enter).
fn baseline(p: &[f64; 12], path: &Path) -> Result<Se3, IoError> {
    // Any size that holds the principal point: from_kitti_p checks K, not the image.
    let (w, h) = ((2.0 * p[2]).ceil().max(1.0), (2.0 * p[6]).ceil().max(1.0));
    let (_, b) = PinholeCamera::from_kitti_p(p, w as u32, h as u32)
        .map_err(|e| IoError::format(path, e.to_string()))?;
    Ok(Se3::from_translation(b))
}

fn rectification(c: &CalibFile, key: &str, path: &Path) -> Result<Se3, IoError> {
    rotation_from_rows(c.get(key, 9, path)?, path)
}

/// The file (relative to a layout's root) that holds frame `index`'s extrinsic, as
/// [`write_calibration`] names it under its output folder (a rig folder's: the name of its
/// own rig file, `root`'s, [`super::frame::RigFolder::path`]).
pub fn calibration_file(layout: Layout, root: &Path, index: u32) -> Result<PathBuf, IoError> {
    Ok(match layout {
        Layout::Odometry => "calib.txt".into(),
        Layout::Raw => "calib_velo_to_cam.txt".into(),
        Layout::Object => format!("calib/{index:06}.txt").into(),
        Layout::Kitti360 => "calibration/calib_cam_to_velo.txt".into(),
        Layout::Folder => {
            let path = super::frame::RigFolder::path(root)?;
            PathBuf::from(path.file_name().unwrap_or_default())
        }
    })
}

/// Writes `cam_from_lidar` (as the readers give it: rectified camera from LiDAR) into a copy
/// of frame `index`'s calibration file of the dataset at `root` (the same arguments as
/// `read_frame`), under `out` at [`calibration_file`]'s path; returns that path.
pub fn write_calibration(
    layout: Layout,
    root: &Path,
    index: u32,
    cam_from_lidar: &Se3,
    out: &Path,
) -> Result<PathBuf, IoError> {
    let file = calibration_file(layout, root, index)?;
    let dest = out.join(&file);
    match layout {
        Layout::Odometry => {
            let path = root.join("calib.txt");
            let mut c = CalibFile::read(&path)?;
            let b = baseline(&c.get_3x4("P2", &path)?, &path)?;
            c.set("Tr", &(b.inverse() * *cam_from_lidar).to_row_major_3x4());
            c.write(&dest, &["P0", "P1", "P2", "P3", "Tr"])?;
        }
        Layout::Raw => {
            let date = root.parent().ok_or_else(|| {
                IoError::format(root, "a raw drive folder sits inside its date folder")
            })?;
            let cc_path = date.join("calib_cam_to_cam.txt");
            let cc = CalibFile::read(&cc_path)?;
            let b = baseline(&cc.get_3x4("P_rect_02", &cc_path)?, &cc_path)?;
            let r = rectification(&cc, "R_rect_00", &cc_path)?;
            let m = ((b * r).inverse() * *cam_from_lidar).to_row_major_3x4();
            let vc_path = date.join("calib_velo_to_cam.txt");
            let mut v = CalibFile::read(&vc_path)?;
            v.set(
                "R",
                &[m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]],
            );
            v.set("T", &[m[3], m[7], m[11]]);
            // KITTI's text field (calib_time) keeps its key; its text is not kept.
            v.write(&dest, &["calib_time", "R", "T", "delta_f", "delta_c"])?;
        }
        Layout::Object => {
            let path = root.join(&file);
            let mut c = CalibFile::read(&path)?;
            let b = baseline(&c.get_3x4("P2", &path)?, &path)?;
            let r0 = rectification(&c, "R0_rect", &path)?;
            let tr = (b * r0).inverse() * *cam_from_lidar;
            c.set("Tr_velo_to_cam", &tr.to_row_major_3x4());
            c.write(&dest, &OBJECT_CALIB_KEYS)?;
        }
        Layout::Kitti360 => {
            let persp = root.join("calibration/perspective.txt");
            let c = CalibFile::read(&persp)?;
            let b = baseline(&c.get_3x4("P_rect_00", &persp)?, &persp)?;
            let r = rectification(&c, "R_rect_00", &persp)?;
            let velo_from_cam0 = ((b * r).inverse() * *cam_from_lidar).inverse();
            let text: Vec<String> = (velo_from_cam0.to_row_major_3x4().iter())
                .map(|v| format!("{v:.12e}"))
                .collect();
            write_atomic(&dest, (text.join(" ") + "\n").as_bytes())?;
        }
        Layout::Folder => {
            let mut rig = super::frame::RigFolder::read_file(&root.join(&file))?;
            rig.cam_from_lidar = Some(cam_from_lidar.to_row_major_3x4().to_vec());
            write_atomic(&dest, rig.to_text(&dest).as_bytes())?;
        }
    }
    Ok(dest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::frame::{read_frame, small_rotation, write_frame, Frame};
    use glam::DVec3;

    /// A rig folder's frame (a textured 64x48 image, two points), its true extrinsic and an
    /// estimate to write back.
    fn rig_frame() -> (Frame, Se3, Se3) {
        let camera = PinholeCamera::new(64, 48, 50.0, 51.0, 31.5, 23.5).unwrap();
        let truth = Se3::from_euler_xyz(-1.5, 0.01, -1.6, DVec3::new(0.1, -0.08, -0.27));
        let estimate = Se3::from_euler_xyz(-1.52, 0.02, -1.58, DVec3::new(0.05, -0.1, -0.2));
        let frame = Frame {
            width: 64,
            height: 48,
            rgb: (0..64 * 48).map(|i| [(i % 251) as u8, 40, 90]).collect(),
            points: vec![[5.0, 0.0, 0.0, 0.5], [6.0, 1.0, 0.5, 0.2]],
            camera,
            cam_from_lidar: Some(truth),
            timestamp: None,
            image_path: PathBuf::new(),
            velodyne_path: PathBuf::new(),
        };
        (frame, truth, estimate)
    }

    /// A rig folder: the written rig.json keeps the camera and lens and reads back as the
    /// estimate; a lens model undistorts the image on reading.
    #[test]
    fn a_rig_folder_round_trips_its_calibration() {
        let (frame, truth, estimate) = rig_frame();
        let (camera, rgb) = (frame.camera, frame.rgb.clone());
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("rig");
        write_frame(Layout::Folder, &root, 0, None, &frame, &Se3::IDENTITY).unwrap();
        assert_eq!(Layout::detect(&root), Some(Layout::Folder));
        assert_eq!(Layout::Folder.frame_count(&root, None, 100), 1);
        let back = read_frame(Layout::Folder, &root, 0, None).unwrap();
        assert_eq!(
            (back.camera, back.points.len(), &back.rgb),
            (camera, 2, &rgb)
        );
        let d = back.cam_from_lidar.unwrap().inverse() * truth;
        assert!(d.angle() < 1e-12 && d.translation.length() < 1e-12);
        // A lens: kept through the calibration's rewrite, and it changes the image read.
        let rig_path = root.join(super::super::frame::RIG_FILE);
        let mut rig: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&rig_path).unwrap()).unwrap();
        rig["camera"]["distortion"] = serde_json::json!([-0.2, 0.05, 0.0, 0.0]);
        std::fs::write(&rig_path, rig.to_string()).unwrap();
        let out = dir.path().join("out");
        let written = write_calibration(Layout::Folder, &root, 0, &estimate, &out).unwrap();
        std::fs::copy(&written, &rig_path).unwrap();
        let back = read_frame(Layout::Folder, &root, 0, None).unwrap();
        let d = back.cam_from_lidar.unwrap().inverse() * estimate;
        assert!(d.angle() < 1e-12 && d.translation.length() < 1e-12);
        assert_ne!(back.rgb, rgb, "the lens undistorts the image");
        let kept: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&rig_path).unwrap()).unwrap();
        assert_eq!(kept["camera"]["distortion"][0], -0.2);
        // Bad rig files name what is wrong.
        std::fs::write(
            &rig_path,
            r#"{"camera": {"fx": 50, "fy": 50, "cx": 31.5, "cy": 23.5}, "cam_from_lidar": [1, 2]}"#,
        )
        .unwrap();
        let e = read_frame(Layout::Folder, &root, 0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("cam_from_lidar has 2 values"), "{e}");
        std::fs::write(
            &rig_path,
            r#"{"camera": {"fx": 50, "fy": 50, "cx": 31.5, "cy": 23.5, "k1": 0.1}}"#,
        )
        .unwrap();
        let e = read_frame(Layout::Folder, &root, 0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a rig file") && e.contains("k1"), "{e}");
    }

    /// A rig folder's calibration in YAML reads as its JSON does, the calibration is written
    /// back as YAML under the input's name, and a folder with two rig files is refused.
    #[test]
    fn a_yaml_rig_file_reads_and_writes_back_as_yaml() {
        let (frame, truth, estimate) = rig_frame();
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("rig");
        write_frame(Layout::Folder, &root, 0, None, &frame, &Se3::IDENTITY).unwrap();
        let json = root.join("rig.json");
        let from_json = read_frame(Layout::Folder, &root, 0, None).unwrap();
        let m = truth
            .to_row_major_3x4()
            .map(|v| format!("{v:.17e}"))
            .join(", ");
        let yaml = format!(
            "# the rig of a test\ncamera:\n  fx: 50.0\n  fy: 51.0\n  cx: 31.5\n  cy: 23.5\n  distortion: [-0.2, 0.05, 0.0, 0.0]\ncam_from_lidar: [{m}]\n"
        );
        let yaml_path = root.join("rig.yaml");
        std::fs::write(&yaml_path, &yaml).unwrap();
        let e = read_frame(Layout::Folder, &root, 0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not 2") && e.contains("rig.yaml"), "{e}");
        assert_eq!(Layout::detect(&root), Some(Layout::Folder));
        std::fs::remove_file(&json).unwrap();
        assert_eq!(Layout::detect(&root), Some(Layout::Folder));
        let from_yaml = read_frame(Layout::Folder, &root, 0, None).unwrap();
        assert_eq!(from_yaml.camera, from_json.camera);
        let d = from_yaml.cam_from_lidar.unwrap().inverse() * truth;
        assert!(d.angle() < 1e-12 && d.translation.length() < 1e-12);
        assert_ne!(
            from_yaml.rgb, from_json.rgb,
            "the YAML's lens undistorts the image"
        );
        let out = dir.path().join("out");
        let written = write_calibration(Layout::Folder, &root, 0, &estimate, &out).unwrap();
        assert_eq!(written, out.join("rig.yaml"));
        let text = std::fs::read_to_string(&written).unwrap();
        assert!(text.contains("fy: 51.0") && !text.contains('{'), "{text}");
        std::fs::copy(&written, &yaml_path).unwrap();
        let back = read_frame(Layout::Folder, &root, 0, None).unwrap();
        let d = back.cam_from_lidar.unwrap().inverse() * estimate;
        assert!(d.angle() < 1e-12 && d.translation.length() < 1e-12);
        assert!(back.rgb == from_yaml.rgb, "the lens is kept");
        std::fs::write(
            &yaml_path,
            "camera:\n  fx: 50\n  fy: 50\n  cx: 31.5\n  cy: 23.5\n  k1: 0.1\n",
        )
        .unwrap();
        let e = read_frame(Layout::Folder, &root, 0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a rig file") && e.contains("k1"), "{e}");
        std::fs::remove_file(&yaml_path).unwrap();
        let e = read_frame(Layout::Folder, &root, 0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("rig.json, rig.yaml, rig.yml"), "{e}");
    }

    /// Written in each layout and read back in place of the input's file, the new extrinsic
    /// is what the reader gives, with a rectification and a baseline column in the files.
    #[test]
    fn a_written_calibration_reads_back_as_the_estimate() {
        let camera = PinholeCamera::new(64, 48, 50.0, 50.0, 32.0, 24.0).unwrap();
        let truth = Se3::from_euler_xyz(-1.5, 0.01, -1.6, DVec3::new(0.1, -0.08, -0.27));
        let estimate = Se3::from_euler_xyz(-1.52, 0.02, -1.58, DVec3::new(0.05, -0.1, -0.2));
        let r_rect = small_rotation(0.004, -0.006, 0.003);
        for layout in [
            Layout::Odometry,
            Layout::Raw,
            Layout::Object,
            Layout::Kitti360,
        ] {
            let dir = tempfile::tempdir().unwrap();
            let root = dir.path().join("date/drive");
            let seq = Some("s");
            let frame = Frame {
                width: 64,
                height: 48,
                rgb: vec![[9, 9, 9]; 64 * 48],
                points: vec![[5.0, 0.0, 0.0, 0.5]],
                camera,
                cam_from_lidar: Some(truth),
                timestamp: None,
                image_path: PathBuf::new(),
                velodyne_path: PathBuf::new(),
            };
            write_frame(layout, &root, 3, seq, &frame, &r_rect).unwrap();
            // A baseline column in P, as KITTI's colour camera has (P2: -0.06 m).
            let (file, key) = match layout {
                Layout::Odometry => (root.join("calib.txt"), "P2"),
                Layout::Raw => (
                    root.parent().unwrap().join("calib_cam_to_cam.txt"),
                    "P_rect_02",
                ),
                Layout::Object => (root.join("calib/000003.txt"), "P2"),
                Layout::Kitti360 => (root.join("calibration/perspective.txt"), "P_rect_00"),
                Layout::Folder => unreachable!("not in this list"),
            };
            let mut c = CalibFile::read(&file).unwrap();
            let mut p = c.get_3x4(key, &file).unwrap();
            p[3] = 50.0 * 0.06;
            c.set(key, &p);
            c.write(&file, &[]).unwrap();
            let out = dir.path().join("out");
            let written = write_calibration(layout, &root, 3, &estimate, &out).unwrap();
            assert_eq!(
                written,
                out.join(calibration_file(layout, &root, 3).unwrap())
            );
            // The written file takes the input's place.
            let place = match layout {
                Layout::Raw => root
                    .parent()
                    .unwrap()
                    .join(calibration_file(layout, &root, 3).unwrap()),
                _ => root.join(calibration_file(layout, &root, 3).unwrap()),
            };
            std::fs::copy(&written, &place).unwrap();
            let back = read_frame(layout, &root, 3, seq).unwrap();
            let got = back.cam_from_lidar.unwrap();
            let d = got.inverse() * estimate;
            assert!(d.angle() < 1e-9, "{layout:?}: {:?}", d);
            assert!(d.translation.length() < 1e-9, "{layout:?}: {:?}", d);
            assert_eq!(back.camera, camera, "{layout:?}");
        }
    }
}
