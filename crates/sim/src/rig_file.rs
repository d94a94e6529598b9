//! Rig configuration files (TOML). Unknown keys are rejected, so a typo is an error, not a
//! silently ignored setting. Every field is optional; the defaults give a KITTI-like rig
//! (sequence 00's camera 2 and extrinsic, an HDL-64E 1.73 m above the ground).
//!
//! ```toml
//! seed = 7
//! [camera]            # either all of width/height/fx/fy/cx/cy, or kitti_p + width/height
//! width = 620
//! height = 188
//! kitti_p = [359.428, 0, 303.5964, 0,  0, 359.428, 92.60785, 0,  0, 0, 1, 0]
//! [lidar]
//! preset = "hdl64e"   # hdl64e | hdl64e-ideal | hdl32e | vlp16 | vlp32c | os1-64 | os1-128 | pandar64;
//!                       # any field may follow
//! columns = 1024
//! range_noise_sigma = 0.0
//! [extrinsic]
//! cam_from_lidar = [ ...12 values, row-major 3x4... ]
//! lidar_position = [0.0, 0.0, 1.73]   # in the vehicle frame
//! [extrinsic.change]  # the camera bumped (ramp_s = 0) or working loose during the sequence
//! at_s = 8.0          # seconds after frame 0's sweep start
//! ramp_s = 0.0
//! rotation_deg = [0.3, -0.5, 0.2]     # roll, pitch, yaw about the camera's x, y, z
//! translation_m = [0.0, 0.02, 0.0]    # along the camera's x, y, z
//! [trajectory]
//! kind = "auto"       # auto (the scene's "ego" node if any, else static) | node | static | linear
//! node = "ego"
//! position = [0.0, 0.0, 0.0]
//! yaw_deg = 0.0
//! velocity = [10.0, 0.0, 0.0]
//! [timing]
//! start_time = 0.0
//! [render]
//! samples_per_pixel = 1
//! exposure_time_s = 0.0   # motion blur over this exposure (needs samples_per_pixel >= 2)
//! [render.imaging]    # the image sensor; default: KITTI-like (the sky saturates)
//! exposure = 1.6
//! vignetting = 0.25
//! shot_noise = 0.011
//! read_noise = 0.003
//! [lighting]
//! sun_elevation_deg = 40.0
//! [ego_body]
//! kind = "kitti"      # kitti (KITTI's car, the default) | none | boxes
//! boxes = [[[-2.75, -0.91, 0.25], [2.02, 0.91, 0.95]]]   # [min, max] in the vehicle frame
//! return_prob = 0.01
//! ```
use crate::render::{CameraRenderOptions, Lighting};
use crate::rig::{pose_from_position_yaw, KITTI_LIDAR_HEIGHT};
use crate::rig::{EgoBody, ExtrinsicChange, Rig, Trajectory};
use crate::scene::Scene;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;
use unicalib_core::error::SensorError;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::kitti_00::kitti_00_camera;
use unicalib_core::sensor::{PinholeCamera, SpinningLidar, SpinningLidarParams};

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigFile {
    pub seed: u64,
    pub camera: CameraConfig,
    pub lidar: LidarConfig,
    pub extrinsic: ExtrinsicConfig,
    pub trajectory: TrajectoryConfig,
    pub timing: TimingConfig,
    pub render: CameraRenderOptions,
    pub lighting: Lighting,
    pub ego_body: EgoBodyConfig,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub fx: Option<f64>,
    pub fy: Option<f64>,
    pub cx: Option<f64>,
    pub cy: Option<f64>,
    pub kitti_p: Option<Vec<f64>>,
}

/// A preset plus optional overrides of any of its fields.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    pub preset: Option<String>,
    pub elevations_deg: Option<Vec<f64>>,
    pub columns: Option<u32>,
    pub rotation_hz: Option<f64>,
    pub start_azimuth_deg: Option<f64>,
    pub min_range: Option<f64>,
    pub max_range: Option<f64>,
    pub range_noise_sigma: Option<f64>,
    pub dropout_prob: Option<f64>,
    pub low_intensity_dropout: Option<f64>,
    pub low_intensity: Option<f64>,
    pub attenuation_per_m: Option<f64>,
    pub azimuth_offsets_deg: Option<Vec<f64>>,
    pub vertical_offsets_m: Option<Vec<f64>>,
    pub horizontal_offsets_m: Option<Vec<f64>>,
    pub azimuth_jitter_deg: Option<f64>,
    pub intensity_gain: Option<f64>,
    pub intensity_incidence_exponent: Option<f64>,
    pub intensity_falloff_start_m: Option<f64>,
    pub intensity_floor: Option<f64>,
    pub intensity_noise: Option<f64>,
    pub intensity_quantum: Option<f64>,
    pub frame_tilt_deg: Option<[f64; 2]>,
}

/// The ego vehicle's body: `kind = "kitti"` (KITTI's car, the default), `"none"`, or
/// `"boxes"` with `boxes` (and optionally `return_prob`) given.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgoBodyConfig {
    pub kind: String,
    pub boxes: Option<Vec<[[f64; 3]; 2]>>,
    pub return_prob: Option<f64>,
}

impl Default for EgoBodyConfig {
    fn default() -> Self {
        EgoBodyConfig {
            kind: "kitti".into(),
            boxes: None,
            return_prob: None,
        }
    }
}

impl EgoBodyConfig {
    /// The body under a LiDAR `lidar` at `lidar_position` (vehicle frame): KITTI's car keeps
    /// its sensor bar under the lasers ([`EgoBody::kitti_passat_under`]).
    pub fn build(
        &self,
        lidar_position: [f64; 3],
        lidar: &SpinningLidarParams,
    ) -> Result<Option<EgoBody>, SensorError> {
        let mut body = match self.kind.as_str() {
            "none" => {
                if self.boxes.is_some() || self.return_prob.is_some() {
                    return Err(SensorError::Rig(
                        "ego_body: kind \"none\" takes no boxes or return_prob".into(),
                    ));
                }
                return Ok(None);
            }
            "kitti" => EgoBody::kitti_passat_under(lidar_position, lidar),
            "boxes" => EgoBody {
                boxes: self.boxes.clone().ok_or_else(|| {
                    SensorError::Rig("ego_body: kind \"boxes\" needs boxes".into())
                })?,
                return_prob: 0.0,
            },
            other => {
                return Err(SensorError::Rig(format!(
                    "ego_body kind {other:?} (expected kitti, none or boxes)"
                )))
            }
        };
        if let Some(b) = &self.boxes {
            body.boxes = b.clone();
        }
        if let Some(p) = self.return_prob {
            body.return_prob = p;
        }
        body.validate()?;
        Ok(Some(body))
    }
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExtrinsicConfig {
    pub cam_from_lidar: Option<Vec<f64>>,
    pub lidar_position: Option<[f64; 3]>,
    /// The camera's mounting changing during the sequence (`[extrinsic.change]`).
    pub change: Option<ExtrinsicChange>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    pub kind: String,
    pub node: String,
    pub position: [f64; 3],
    pub yaw_deg: f64,
    pub velocity: [f64; 3],
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig {
            kind: "auto".into(),
            node: "ego".into(),
            position: [0.0; 3],
            yaw_deg: 0.0,
            velocity: [0.0; 3],
        }
    }
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingConfig {
    pub start_time: f64,
    /// Frames per second; defaults to the LiDAR's rotation rate (one sweep per frame).
    pub frame_rate: Option<f64>,
}

impl RigFile {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("parsing rig config {}", path.display()))
    }

    pub fn lidar_params(&self) -> Result<SpinningLidarParams, SensorError> {
        let l = &self.lidar;
        let mut p = SpinningLidarParams::preset(l.preset.as_deref().unwrap_or("hdl64e"))?;
        macro_rules! over {
            ($($f:ident),*) => { $( if let Some(v) = &l.$f { p.$f = v.clone(); } )* };
        }
        over!(
            elevations_deg,
            columns,
            rotation_hz,
            start_azimuth_deg,
            min_range,
            max_range,
            range_noise_sigma,
            dropout_prob,
            low_intensity_dropout,
            low_intensity,
            attenuation_per_m,
            azimuth_offsets_deg,
            vertical_offsets_m,
            horizontal_offsets_m,
            azimuth_jitter_deg,
            intensity_gain,
            intensity_incidence_exponent,
            intensity_falloff_start_m,
            intensity_floor,
            intensity_noise,
            intensity_quantum,
            frame_tilt_deg
        );
        // The preset's per-laser tables belong to its lasers: other lasers without their own
        // have none.
        if l.elevations_deg.is_some() {
            if l.azimuth_offsets_deg.is_none() {
                p.azimuth_offsets_deg.clear();
            }
            if l.vertical_offsets_m.is_none() {
                p.vertical_offsets_m.clear();
            }
            if l.horizontal_offsets_m.is_none() {
                p.horizontal_offsets_m.clear();
            }
        }
        p.validate()?;
        Ok(p)
    }

    pub fn camera_and_extrinsic(&self) -> Result<(PinholeCamera, Se3), SensorError> {
        let c = &self.camera;
        let (kitti_cam, kitti_ext) = kitti_00_camera();
        let cam = if let Some(p) = &c.kitti_p {
            let p: [f64; 12] = p.as_slice().try_into().map_err(|_| {
                SensorError::Camera(format!("kitti_p has {} values, expected 12", p.len()))
            })?;
            let (w, h) = (
                c.width.unwrap_or(kitti_cam.width),
                c.height.unwrap_or(kitti_cam.height),
            );
            PinholeCamera::from_kitti_p(&p, w, h)?.0
        } else {
            PinholeCamera::new(
                c.width.unwrap_or(kitti_cam.width),
                c.height.unwrap_or(kitti_cam.height),
                c.fx.unwrap_or(kitti_cam.fx),
                c.fy.unwrap_or(kitti_cam.fy),
                c.cx.unwrap_or(kitti_cam.cx),
                c.cy.unwrap_or(kitti_cam.cy),
            )?
        };
        let ext = match &self.extrinsic.cam_from_lidar {
            None => kitti_ext,
            Some(v) => {
                let m: [f64; 12] = v.as_slice().try_into().map_err(|_| {
                    SensorError::Rig(format!(
                        "cam_from_lidar has {} values, expected 12",
                        v.len()
                    ))
                })?;
                Se3::from_row_major_3x4(&m).ok_or_else(|| {
                    SensorError::Rig("cam_from_lidar is not a rigid transform".into())
                })?
            }
        };
        Ok((cam, ext))
    }

    /// Builds the rig for a scene.
    pub fn build_rig(&self, scene: &Scene) -> Result<Rig, SensorError> {
        let lidar = SpinningLidar::new(self.lidar_params()?)?;
        self.render
            .imaging
            .validate()
            .map_err(SensorError::Camera)?;
        let e = self.render.exposure_time_s;
        if !(e.is_finite() && (0.0..=1.0).contains(&e)) {
            return Err(SensorError::Camera(format!(
                "render.exposure_time_s {e}: within [0, 1] s"
            )));
        }
        if e > 0.0 && self.render.samples_per_pixel < 2 {
            return Err(SensorError::Camera(format!(
                "render.exposure_time_s {e} blurs over colour samples: samples_per_pixel must be at least 2 (it is {})",
                self.render.samples_per_pixel
            )));
        }
        let (camera, cam_from_lidar) = self.camera_and_extrinsic()?;
        let t = &self.trajectory;
        let lidar_position = self.extrinsic.lidar_position.unwrap_or_default();
        for (name, v) in [
            ("extrinsic.lidar_position", &lidar_position[..]),
            ("trajectory.position", &t.position[..]),
            ("trajectory.velocity", &t.velocity[..]),
            ("trajectory.yaw_deg", &[t.yaw_deg][..]),
            ("timing.start_time", &[self.timing.start_time][..]),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(SensorError::Rig(format!("{name} {v:?} is not finite")));
            }
        }
        let trajectory = match t.kind.as_str() {
            "auto" => match scene.find_node(&t.node) {
                Some(n) => Trajectory::Node(n),
                None => Trajectory::Static(pose_from_position_yaw(t.position, t.yaw_deg)),
            },
            "node" => Trajectory::Node(scene.find_node(&t.node).ok_or_else(|| {
                SensorError::Rig(format!("trajectory node {:?} is not in the scene", t.node))
            })?),
            "static" => Trajectory::Static(pose_from_position_yaw(t.position, t.yaw_deg)),
            "linear" => Trajectory::Linear {
                start: pose_from_position_yaw(t.position, t.yaw_deg),
                velocity: DVec3::from_array(t.velocity),
            },
            other => {
                return Err(SensorError::Rig(format!(
                    "trajectory kind {other:?} (expected auto, node, static or linear)"
                )))
            }
        };
        let lidar_pos = self
            .extrinsic
            .lidar_position
            .unwrap_or([0.0, 0.0, KITTI_LIDAR_HEIGHT]);
        let frame_rate = self.timing.frame_rate.unwrap_or(lidar.params.rotation_hz);
        let ego_body = self.ego_body.build(lidar_pos, &lidar.params)?;
        let rig = Rig {
            camera,
            lidar,
            cam_from_lidar,
            vehicle_from_lidar: Se3::from_translation(DVec3::from_array(lidar_pos)),
            trajectory,
            start_time: self.timing.start_time,
            frame_rate,
            ego_body,
            extrinsic_change: self.extrinsic.change,
        };
        rig.validate(scene)?;
        Ok(rig)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    /// Values that would end in a panic, a wrong render or an allocation the machine cannot
    /// make are refused when the rig is built, each naming itself.
    #[test]
    fn a_rig_of_impossible_values_is_refused_by_name() {
        let scene = crate::scene::load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
        let build = |text: &str| {
            let c: RigFile = toml::from_str(text).unwrap();
            c.build_rig(&scene).err().map(|e| e.to_string())
        };
        assert_eq!(build("[lidar]\npreset = 'vlp16'\ncolumns = 360"), None);
        for (text, says) in [
            ("[timing]\nstart_time = nan", "timing.start_time"),
            ("[timing]\nstart_time = 1e300", "start time"),
            ("[timing]\nframe_rate = 1e-300", "frame rate"),
            ("[timing]\nframe_rate = inf", "frame rate"),
            (
                "[extrinsic]\nlidar_position = [0.0, nan, 1.7]",
                "lidar_position",
            ),
            ("[trajectory]\nkind = 'static'\nyaw_deg = inf", "yaw_deg"),
            (
                "[trajectory]\nkind = 'linear'\nvelocity = [nan, 0, 0]",
                "velocity",
            ),
            (
                "[extrinsic]\ncam_from_lidar = [2.0,0,0,0, 0,2,0,0, 0,0,2,0]",
                "not a rigid transform",
            ),
            ("[camera]\nwidth = 4000000000\nheight = 48", "pixels"),
            ("[lidar]\npreset = 'vlp16'\ncolumns = 4000000000", "firings"),
        ] {
            let e = build(text).unwrap_or_else(|| panic!("{text:?} was accepted"));
            assert!(e.contains(says), "{text:?}: {e}");
        }
    }

    #[test]
    fn unknown_keys_are_rejected() {
        assert!(toml::from_str::<RigFile>("[lidar]\ncolums = 3").is_err());
        assert!(toml::from_str::<RigFile>("sed = 3").is_err());
        let c: RigFile =
            toml::from_str("seed = 3\n[lidar]\npreset = 'vlp16'\ncolumns = 100").unwrap();
        let p = c.lidar_params().unwrap();
        assert_eq!((p.columns, p.elevations_deg.len()), (100, 16));
    }

    #[test]
    fn the_presets_laser_offsets_go_with_its_lasers() {
        let rig = |text: &str| toml::from_str::<RigFile>(text).unwrap().lidar_params();
        assert_eq!(rig("").unwrap().azimuth_offsets_deg.len(), 64);
        // Other lasers without offsets of their own: none.
        let p = rig("[lidar]\nelevations_deg = [1.0, -1.0]").unwrap();
        assert!(p.azimuth_offsets_deg.is_empty());
        let p = rig("[lidar]\nelevations_deg = [1.0, -1.0]\nazimuth_offsets_deg = [0.5, -0.5]");
        assert_eq!(p.unwrap().azimuth_offsets_deg, vec![0.5, -0.5]);
        // Offsets that do not fit the lasers are an error naming both counts.
        let e = rig("[lidar]\npreset = 'vlp16'\nazimuth_offsets_deg = [0.5]").unwrap_err();
        assert!(
            e.to_string().contains("1 azimuth offsets for 16 lasers"),
            "{e}"
        );
    }
}
