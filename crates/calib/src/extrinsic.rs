//! The extrinsic as a user gives it and as `calibrate` hands it back: the initial guess of an
//! uncalibrated rig ([`parse_extrinsic`]) and the calibration record ([`CalibrationRecord`],
//! `calibration.json`), which parses back as an initial guess.
//!
//! Every form means `cam_from_lidar` (a LiDAR point to the camera frame: x right, y down,
//! z along the optical axis), except `mount:`, which says where the camera sits on the
//! vehicle in the LiDAR frame (x forward, y left, z up), as one measures a rig with a tape.
use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};
use std::path::Path;
use unicalib_core::Se3;

/// A bad extrinsic given on the command line or in a file.
#[derive(Debug, thiserror::Error)]
pub enum ExtrinsicError {
    #[error("extrinsic {text:?}: {reason}")]
    Parse { text: String, reason: String },
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error(transparent)]
    Io(#[from] unicalib_core::error::IoError),
}

/// The camera axes of a forward-looking camera in the LiDAR frame: its x (right) is the
/// LiDAR's -y, its y (down) the LiDAR's -z, its z (optical axis) the LiDAR's x.
fn lidar_from_forward_camera() -> DQuat {
    DQuat::from_mat3(&DMat3::from_cols(
        DVec3::new(0.0, -1.0, 0.0),
        DVec3::new(0.0, 0.0, -1.0),
        DVec3::new(1.0, 0.0, 0.0),
    ))
}

/// A camera mounted on the vehicle at `position` (LiDAR frame, metres) looking forward, then
/// turned by yaw about the LiDAR's z (up; positive turns it left), pitch about its y (left;
/// positive tilts it down) and roll about its x (forward): `cam_from_lidar`.
pub fn cam_from_mount(position: DVec3, roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Se3 {
    let turn = DQuat::from_rotation_z(yaw_deg.to_radians())
        * DQuat::from_rotation_y(pitch_deg.to_radians())
        * DQuat::from_rotation_x(roll_deg.to_radians());
    Se3::new(turn * lidar_from_forward_camera(), position).inverse()
}

fn numbers(text: &str, body: &str) -> Result<Vec<f64>, ExtrinsicError> {
    let bad = |reason: String| ExtrinsicError::Parse {
        text: text.into(),
        reason,
    };
    let v: Vec<f64> = (body.split([',', ' ']).filter(|t| !t.is_empty()))
        .map(|t| t.parse::<f64>().map_err(|e| bad(format!("{t:?}: {e}"))))
        .collect::<Result<_, _>>()?;
    if v.iter().any(|x| !x.is_finite()) {
        return Err(bad("numbers must be finite".into()));
    }
    Ok(v)
}

/// Parses an initial extrinsic:
/// - a file: a `calibration.json` that `calibrate` wrote ([`CalibrationRecord`]);
/// - 12 numbers: `cam_from_lidar` as a 3x4 row-major matrix (KITTI's `Tr`);
/// - 7 numbers: `x,y,z,qx,qy,qz,qw`, the translation (metres) and rotation of `cam_from_lidar`;
/// - `mount:x,y,z,roll,pitch,yaw`: the camera's position on the vehicle in the LiDAR frame
///   (metres) and its turn from looking forward (degrees, [`cam_from_mount`]).
pub fn parse_extrinsic(text: &str) -> Result<Se3, ExtrinsicError> {
    let bad = |reason: &str| ExtrinsicError::Parse {
        text: text.into(),
        reason: reason.into(),
    };
    if let Some(body) = text.strip_prefix("mount:") {
        let v = numbers(text, body)?;
        if v.len() != 6 {
            return Err(bad("mount: takes x,y,z (m),roll,pitch,yaw (deg)"));
        }
        return Ok(cam_from_mount(
            DVec3::new(v[0], v[1], v[2]),
            v[3],
            v[4],
            v[5],
        ));
    }
    let path = Path::new(text);
    if path.is_file() {
        return CalibrationRecord::read(path)?.cam_from_lidar();
    }
    let v = numbers(text, text)?;
    match v.len() {
        12 => {
            let m: [f64; 12] = std::array::from_fn(|i| v[i]);
            Se3::from_row_major_3x4(&m).ok_or_else(|| bad("the 3x4 matrix is not a rotation and a translation"))
        }
        7 => {
            let q = DQuat::from_xyzw(v[3], v[4], v[5], v[6]);
            let n = q.length();
            if (n - 1.0).abs() > 1e-3 {
                return Err(bad("the quaternion qx,qy,qz,qw must have unit length"));
            }
            Ok(Se3::new(q / n, DVec3::new(v[0], v[1], v[2])))
        }
        _ => Err(bad(
            "expected a calibration.json, 12 numbers (3x4 cam_from_lidar), 7 (x,y,z,qx,qy,qz,qw) or mount:x,y,z,roll,pitch,yaw",
        )),
    }
}

/// One standard deviation per axis of an estimate, as the camera sees it: translation along
/// its x (right), y (down), z (optical axis), centimetres; rotation about the same axes,
/// degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisStd {
    pub trans_cm: [f64; 3],
    pub rot_deg: [f64; 3],
    /// Where it comes from (e.g. "spread of 20 frames' estimates").
    pub source: String,
}

/// One frame's estimate, 3x4 row-major `cam_from_lidar`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameEstimate {
    pub frame: u32,
    pub cam_from_lidar: [f64; 12],
}

/// Several frames' estimates of one rig as one: the per-axis median of their translations
/// and of their rotations about the camera axes (robust to a frame gone wrong), and the
/// spread of the estimates about it (the sample standard deviation per axis: one frame's
/// 1-sigma where the frames' errors are alike). `None` for no estimates.
pub fn combine(estimates: &[Se3]) -> Option<(Se3, AxisStd)> {
    let first = estimates.first()?;
    let median = |mut v: Vec<f64>| crate::metrics::median(&mut v);
    // Rotations as vectors about the camera axes, relative to a reference near the answer.
    let about = |r: DQuat| -> Vec<DVec3> {
        estimates
            .iter()
            .map(|e| (e.rotation * r.inverse()).normalize().to_scaled_axis())
            .collect()
    };
    let mut rotation = first.rotation;
    for _ in 0..2 {
        let v = about(rotation);
        let m = DVec3::new(
            median(v.iter().map(|a| a.x).collect()),
            median(v.iter().map(|a| a.y).collect()),
            median(v.iter().map(|a| a.z).collect()),
        );
        rotation = (DQuat::from_scaled_axis(m) * rotation).normalize();
    }
    let t: Vec<DVec3> = estimates.iter().map(|e| e.translation).collect();
    let translation = DVec3::new(
        median(t.iter().map(|a| a.x).collect()),
        median(t.iter().map(|a| a.y).collect()),
        median(t.iter().map(|a| a.z).collect()),
    );
    let std = |v: &[f64]| {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        match v.len() {
            1 => 0.0,
            _ => (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
        }
    };
    let r = about(rotation);
    let axis = |k: usize, of: &[DVec3]| -> Vec<f64> { of.iter().map(|a| a[k]).collect() };
    let spread = AxisStd {
        trans_cm: std::array::from_fn(|k| 100.0 * std(&axis(k, &t))),
        rot_deg: std::array::from_fn(|k| std(&axis(k, &r)).to_degrees()),
        source: format!("spread of {} frames' estimates", estimates.len()),
    };
    Some((Se3::new(rotation, translation), spread))
}

/// `calibrate`'s output, `calibration.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationRecord {
    /// The estimate, 3x4 row-major, LiDAR to (rectified) camera.
    pub cam_from_lidar: [f64; 12],
    pub translation_m: [f64; 3],
    pub quaternion_xyzw: [f64; 4],
    /// The initial guess it started from.
    pub initial_cam_from_lidar: [f64; 12],
    /// The frames it was estimated from.
    pub frames: Vec<u32>,
    /// Each frame's own estimate, where frames were calibrated one by one (`--all`); the
    /// record's estimate is then their per-axis median.
    pub per_frame: Vec<FrameEstimate>,
    /// `None` where a single estimate has nothing to be compared with.
    pub uncertainty: Option<AxisStd>,
    /// The calibration file in the input's layout, where one was written.
    pub layout_file: Option<String>,
    /// The stated 1-sigma and verdict (`crate::confidence`), where a model was at hand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<crate::confidence::StatedConfidence>,
}

impl CalibrationRecord {
    pub fn new(estimate: &Se3, initial: &Se3, frames: Vec<u32>) -> Self {
        let (t, q) = (estimate.translation, estimate.rotation);
        CalibrationRecord {
            cam_from_lidar: estimate.to_row_major_3x4(),
            translation_m: [t.x, t.y, t.z],
            quaternion_xyzw: [q.x, q.y, q.z, q.w],
            initial_cam_from_lidar: initial.to_row_major_3x4(),
            frames,
            per_frame: vec![],
            uncertainty: None,
            layout_file: None,
            confidence: None,
        }
    }

    pub fn cam_from_lidar(&self) -> Result<Se3, ExtrinsicError> {
        Se3::from_row_major_3x4(&self.cam_from_lidar).ok_or_else(|| ExtrinsicError::Parse {
            text: "cam_from_lidar".into(),
            reason: "not a rotation and a translation".into(),
        })
    }

    pub fn read(path: &Path) -> Result<Self, ExtrinsicError> {
        let file = |reason: String| ExtrinsicError::File {
            path: path.display().to_string(),
            reason,
        };
        // A calibration record is a few hundred bytes; anything large is not one.
        let text =
            unicalib_core::io::read_text_bounded(path, 1 << 20).map_err(|e| file(e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| file(format!("not a calibration.json: {e}")))
    }

    pub fn write(&self, path: &Path) -> Result<(), unicalib_core::error::IoError> {
        let text = serde_json::to_string_pretty(self).expect("a record serialises");
        unicalib_core::io::atomic::write_atomic(path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Se3, b: &Se3) -> bool {
        let d = a.inverse() * *b;
        d.angle() < 1e-9 && d.translation.length() < 1e-9
    }

    /// A camera 0.27 m ahead of the LiDAR and 0.08 m below it, level and facing forward
    /// (about KITTI's mounting), as a tape measure and a level give it.
    #[test]
    fn a_forward_mount_maps_the_vehicle_axes_to_the_camera_axes() {
        let c = cam_from_mount(DVec3::new(0.27, 0.0, -0.08), 0.0, 0.0, 0.0);
        // A point 10 m ahead of the camera lies on its optical axis.
        let p = c.transform_point(DVec3::new(10.27, 0.0, -0.08));
        assert!((p - DVec3::new(0.0, 0.0, 10.0)).length() < 1e-12, "{p}");
        // Left of the vehicle is the image's left (negative x); up is the image's up.
        let left = c.transform_vector(DVec3::Y);
        let up = c.transform_vector(DVec3::Z);
        assert!((left - DVec3::new(-1.0, 0.0, 0.0)).length() < 1e-12);
        assert!((up - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-12);
        // Pitched down by 10 deg, a point ahead on the camera's height appears above centre.
        let down = cam_from_mount(DVec3::ZERO, 0.0, 10.0, 0.0);
        let q = down.transform_point(DVec3::new(10.0, 0.0, 0.0));
        assert!(q.y < 0.0 && (q.y / q.z + 10f64.to_radians().tan()).abs() < 1e-12);
        // Yawed left by 90 deg, it looks along the LiDAR's y.
        let l = cam_from_mount(DVec3::ZERO, 0.0, 0.0, 90.0);
        let r = l.transform_point(DVec3::new(0.0, 5.0, 0.0));
        assert!((r - DVec3::new(0.0, 0.0, 5.0)).length() < 1e-12, "{r}");
    }

    /// Five frames about one extrinsic and a sixth gone wrong: the median is the five's centre
    /// and the spread their known one plus the outlier's share.
    #[test]
    fn frames_combine_to_their_median_with_their_spread() {
        let truth = cam_from_mount(DVec3::new(0.27, 0.0, -0.08), 0.0, 0.0, 0.0);
        let offsets: [f64; 5] = [-0.02, -0.01, 0.0, 0.01, 0.02];
        let mut estimates: Vec<Se3> = offsets
            .iter()
            .map(|&o| {
                let turn = DQuat::from_rotation_y((10.0 * o).to_radians());
                Se3::new(
                    turn * truth.rotation,
                    truth.translation + DVec3::new(o, 0.0, 0.0),
                )
            })
            .collect();
        let (c, spread) = combine(&estimates).unwrap();
        assert!(close(&c, &truth), "{c:?}");
        let s = (offsets.iter().map(|o| o * o).sum::<f64>() / 4.0).sqrt();
        assert!((spread.trans_cm[0] - 100.0 * s).abs() < 1e-9, "{spread:?}");
        assert!((spread.rot_deg[1] - 10.0 * s).abs() < 1e-9, "{spread:?}");
        assert!(spread.trans_cm[1].abs() < 1e-12 && spread.rot_deg[0].abs() < 1e-9);
        estimates.push(Se3::new(truth.rotation, truth.translation + DVec3::X));
        let (c, _) = combine(&estimates).unwrap();
        assert!(
            (c.translation - truth.translation).length() < 0.006,
            "{c:?}"
        );
        assert!(combine(&[]).is_none());
    }

    #[test]
    fn every_form_parses_to_the_same_extrinsic_and_bad_ones_are_refused() {
        let e = cam_from_mount(DVec3::new(0.3, -0.1, -0.05), 1.0, -2.0, 3.0);
        let m = e.to_row_major_3x4();
        let matrix: Vec<String> = m.iter().map(|v| format!("{v:.15}")).collect();
        assert!(close(&parse_extrinsic(&matrix.join(",")).unwrap(), &e));
        let (t, q) = (e.translation, e.rotation);
        let quat = format!("{},{},{},{},{},{},{}", t.x, t.y, t.z, q.x, q.y, q.z, q.w);
        assert!(close(&parse_extrinsic(&quat).unwrap(), &e));
        let mount = parse_extrinsic("mount:0.3,-0.1,-0.05,1,-2,3").unwrap();
        assert!(close(&mount, &e));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calibration.json");
        CalibrationRecord::new(&e, &Se3::IDENTITY, vec![0])
            .write(&path)
            .unwrap();
        assert!(close(&parse_extrinsic(path.to_str().unwrap()).unwrap(), &e));
        for bad in [
            "1,2,3",
            "mount:1,2",
            "0,0,0,0,0,0,2",
            "1,2,3,4,5,6,7,8,9,10,11,12",
            "x",
        ] {
            assert!(parse_extrinsic(bad).is_err(), "{bad}");
        }
        std::fs::write(&path, "{}").unwrap();
        let e = parse_extrinsic(path.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a calibration.json"), "{e}");
    }
}
