//! A vehicle carrying one camera and one spinning LiDAR: the ground-truth extrinsic, the
//! vehicle's trajectory through the scene and the sensors' timing.
use crate::scene::Scene;
use glam::{Affine3A, DQuat, DVec3, Vec3A};
use serde::{Deserialize, Serialize};
use unicalib_core::error::SensorError;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::camera::PinholeCamera;
use unicalib_core::sensor::kitti_00::kitti_00_camera;
use unicalib_core::sensor::lidar::{SpinningLidar, SpinningLidarParams};

/// The frame rates a rig may have, Hz.
pub const MIN_FRAME_RATE: f64 = 1e-3;
pub const MAX_FRAME_RATE: f64 = 1e4;
/// The largest start time, seconds (about four months of scene time: f64 keeps microseconds).
pub const MAX_START_TIME: f64 = 1e7;

/// Velodyne mounting height on the KITTI car, metres above the ground.
pub const KITTI_LIDAR_HEIGHT: f64 = 1.73;

/// How the vehicle moves: `world_from_vehicle(t)`; the vehicle frame is x forward, y left, z up.
#[derive(Clone, Debug)]
pub enum Trajectory {
    Static(Se3),
    /// Constant velocity (world frame, m/s) from a start pose at t = 0.
    Linear {
        start: Se3,
        velocity: DVec3,
    },
    /// Follows a scene node (e.g. an animated "ego" empty) whose axes are the vehicle's.
    Node(usize),
}

/// The ego vehicle's body as boxes in the vehicle frame (x forward, y left, z up from the
/// ground under the LiDAR): it hides what lies behind it from the LiDAR, and a few of the
/// rays that hit it come back as points (most are closer than the sensor's minimum range or
/// too oblique to return).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoBody {
    /// Axis-aligned boxes, each `[min, max]` corner in the vehicle frame, metres.
    pub boxes: Vec<[[f64; 3]; 2]>,
    /// Probability that a ray hitting the body (beyond the sensor's minimum range) returns a
    /// point; KITTI's sweeps hold about 40 returns off the car at 1.5-3 m.
    pub return_prob: f64,
}

impl EgoBody {
    /// KITTI's VW Passat B6 wagon (4.77 x 1.82 x 1.47 m) under its roof-mounted HDL-64E at
    /// 1.73 m: [`Self::kitti_passat_under`] KITTI's own LiDAR.
    pub fn kitti_passat() -> Self {
        Self::kitti_passat_under(
            [0.0, 0.0, KITTI_LIDAR_HEIGHT],
            &SpinningLidarParams::hdl64e(),
        )
    }

    /// KITTI's car under a LiDAR at `lidar_position` (vehicle frame): the lower body to the
    /// belt line (bonnet and boot lid), the cabin to the roof at 1.47 m (narrower at its
    /// rounded rear) and, on the roof, the bar ahead of the LiDAR that carries the cameras.
    /// Where the roof ends and the bar's size are fitted to the shadow the car casts on real
    /// KITTI sweeps (`tools/ego_body_fit.py`): nothing below -20 deg ahead within +-15 deg,
    /// nothing below -17.7 deg behind, the ground to the sides down to the lowest laser. The
    /// bar is the sensor mount's, so it keeps its place below and ahead of the lasers: its
    /// top as far under the lowest laser's origin as under KITTI's HDL-64E's (0.207 m), and
    /// it is left out where that would put it into the roof. The car stays where it is.
    pub fn kitti_passat_under(lidar_position: [f64; 3], lidar: &SpinningLidarParams) -> Self {
        const ROOF: f64 = 1.47;
        const BAR_TOP_ON_KITTI: f64 = 1.665;
        let kitti = SpinningLidarParams::hdl64e();
        let bar_top = BAR_TOP_ON_KITTI + (lidar_position[2] + lidar.lowest_laser_origin_m())
            - (KITTI_LIDAR_HEIGHT + kitti.lowest_laser_origin_m());
        let [x, y, _] = lidar_position;
        let mut boxes = vec![
            [[-2.75, -0.91, 0.25], [2.02, 0.91, 0.95]],
            [[-0.73, -0.74, 0.95], [0.66, 0.74, ROOF]],
            [[-1.15, -0.45, 0.95], [-0.73, 0.45, ROOF]],
        ];
        if bar_top > ROOF + 0.01 {
            boxes.push([[x + 0.44, y - 0.155, ROOF], [x + 0.59, y + 0.155, bar_top]]);
        }
        EgoBody {
            boxes,
            return_prob: 0.045,
        }
    }

    pub fn validate(&self) -> Result<(), SensorError> {
        let bad = |s: String| Err(SensorError::Rig(format!("ego body: {s}")));
        if self.boxes.len() > 64 {
            return bad(format!("{} boxes (at most 64)", self.boxes.len()));
        }
        for [lo, hi] in &self.boxes {
            if lo
                .iter()
                .chain(hi)
                .any(|v| !v.is_finite() || v.abs() > 100.0)
            {
                return bad(format!("box {lo:?}..{hi:?} is not finite within 100 m"));
            }
            if (0..3).any(|k| lo[k] >= hi[k]) {
                return bad(format!("box {lo:?}..{hi:?} has min >= max"));
            }
        }
        if !(0.0..=1.0).contains(&self.return_prob) {
            return bad(format!("return_prob {} outside [0, 1]", self.return_prob));
        }
        Ok(())
    }

    /// Distance along the ray `origin + t dir` (vehicle frame, unit `dir`) at which it enters
    /// the body, if it does within `t_max`. A ray starting inside a box is not hidden by it.
    pub fn hit(&self, origin: DVec3, dir: DVec3, t_max: f64) -> Option<f64> {
        let mut best: Option<f64> = None;
        for [lo, hi] in &self.boxes {
            let (mut t0, mut t1) = (0.0f64, t_max);
            let mut inside = true;
            for k in 0..3 {
                let (o, d) = (origin[k], dir[k]);
                inside &= o > lo[k] && o < hi[k];
                if d.abs() < 1e-12 {
                    if o < lo[k] || o > hi[k] {
                        t1 = -1.0;
                    }
                    continue;
                }
                let (a, b) = ((lo[k] - o) / d, (hi[k] - o) / d);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            if !inside && t0 <= t1 && best.is_none_or(|b| t0 < b) {
                best = Some(t0);
            }
        }
        best
    }

    /// The body prepared for a sweep's rays, which come in the LiDAR frame.
    pub fn for_rays(&self, vehicle_from_lidar: &Se3) -> EgoShadow {
        let v = |a: [f64; 3]| Vec3A::new(a[0] as f32, a[1] as f32, a[2] as f32);
        let boxes: Vec<(Vec3A, Vec3A)> =
            self.boxes.iter().map(|[lo, hi]| (v(*lo), v(*hi))).collect();
        let all = boxes.iter().fold(
            (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |(lo, hi), b| (lo.min(b.0), hi.max(b.1)),
        );
        EgoShadow {
            boxes,
            all,
            vehicle_from_lidar: vehicle_from_lidar.to_affine_f32(),
            return_prob: self.return_prob,
        }
    }
}

/// [`EgoBody`] ready for ray casting in f32: its boxes, their union, and the LiDAR's mount.
#[derive(Clone, Debug)]
pub struct EgoShadow {
    boxes: Vec<(Vec3A, Vec3A)>,
    all: (Vec3A, Vec3A),
    vehicle_from_lidar: Affine3A,
    pub return_prob: f64,
}

impl EgoShadow {
    /// [`EgoBody::hit`] for a ray in the LiDAR frame.
    #[inline]
    pub fn hit(&self, origin: Vec3A, dir: Vec3A, t_max: f32) -> Option<f32> {
        let o = self.vehicle_from_lidar.transform_point3a(origin);
        let inv = self.vehicle_from_lidar.transform_vector3a(dir).recip();
        let slab = |(lo, hi): (Vec3A, Vec3A)| {
            let (a, b) = ((lo - o) * inv, (hi - o) * inv);
            (
                a.min(b).max_element().max(0.0),
                a.max(b).min_element().min(t_max),
            )
        };
        let (t0, t1) = slab(self.all);
        if t0 > t1 {
            return None;
        }
        let mut best: Option<f32> = None;
        for &(lo, hi) in &self.boxes {
            let inside = o.cmpgt(lo).all() && o.cmplt(hi).all();
            let (t0, t1) = slab((lo, hi));
            if !inside && t0 <= t1 && best.is_none_or(|b| t0 < b) {
                best = Some(t0);
            }
        }
        best
    }
}

/// The camera's mounting changing during a sequence: a bumped camera (a jump) or one working
/// loose (a ramp). The change is applied in the camera frame, as a perturbation is:
/// `cam_from_lidar(t) = delta(a(t)) * cam_from_lidar`, with `a` rising from 0 to 1 over
/// `ramp_s` from `at_s` (the rotation slerped, the translation scaled). The LiDAR, the
/// camera's trigger and the sequence's `calib.txt` keep the mounting before the change; each
/// frame's true extrinsic is in `sequence.json`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtrinsicChange {
    /// When the change starts, seconds after frame 0's sweep start.
    pub at_s: f64,
    /// Seconds it takes; 0 is a jump.
    #[serde(default)]
    pub ramp_s: f64,
    /// Roll, pitch, yaw about the camera's x (right), y (down), z (optical axis), degrees.
    #[serde(default)]
    pub rotation_deg: [f64; 3],
    /// Along the camera's x, y, z, metres.
    #[serde(default)]
    pub translation_m: [f64; 3],
}

impl ExtrinsicChange {
    /// Beyond these a change is no longer a bumped camera but another rig.
    pub const MAX_ROTATION_DEG: f64 = 30.0;
    pub const MAX_TRANSLATION_M: f64 = 2.0;

    pub fn validate(&self) -> Result<(), SensorError> {
        let bad = |m: String| Err(SensorError::Rig(format!("extrinsic change: {m}")));
        let all = [self.at_s, self.ramp_s]
            .into_iter()
            .chain(self.rotation_deg)
            .chain(self.translation_m);
        if all.into_iter().any(|v| !v.is_finite()) {
            return bad(format!("{self:?} is not finite"));
        }
        if !(0.0..=MAX_START_TIME).contains(&self.at_s)
            || !(0.0..=MAX_START_TIME).contains(&self.ramp_s)
        {
            return bad(format!(
                "at_s {} and ramp_s {} must lie within [0, {MAX_START_TIME}] s",
                self.at_s, self.ramp_s
            ));
        }
        if self
            .rotation_deg
            .iter()
            .any(|a| a.abs() > Self::MAX_ROTATION_DEG)
            || self
                .translation_m
                .iter()
                .any(|t| t.abs() > Self::MAX_TRANSLATION_M)
        {
            return bad(format!(
                "rotation {:?} deg or translation {:?} m beyond +-{} deg / +-{} m per axis",
                self.rotation_deg,
                self.translation_m,
                Self::MAX_ROTATION_DEG,
                Self::MAX_TRANSLATION_M
            ));
        }
        Ok(())
    }

    /// The whole change as a transform of the camera frame.
    pub fn delta(&self) -> Se3 {
        let [r, p, y] = self.rotation_deg.map(f64::to_radians);
        Se3::from_euler_xyz(r, p, y, DVec3::from_array(self.translation_m))
    }

    /// How much of the change has happened `since_start` seconds after frame 0's sweep start.
    pub fn progress(&self, since_start: f64) -> f64 {
        let t = since_start - self.at_s;
        match (t < 0.0, self.ramp_s > 0.0) {
            (true, _) => 0.0,
            (false, false) => 1.0,
            (false, true) => (t / self.ramp_s).min(1.0),
        }
    }

    /// The part of the change that has happened: `delta` at `progress` `a`.
    pub fn delta_at(&self, a: f64) -> Se3 {
        let d = self.delta();
        Se3::new(DQuat::IDENTITY.slerp(d.rotation, a), d.translation * a)
    }
}

/// The sensor rig.
#[derive(Clone, Debug)]
pub struct Rig {
    pub camera: PinholeCamera,
    pub lidar: SpinningLidar,
    /// Ground-truth extrinsic: p_cam = cam_from_lidar * p_lidar.
    pub cam_from_lidar: Se3,
    pub vehicle_from_lidar: Se3,
    pub trajectory: Trajectory,
    /// Time of frame 0's sweep start, seconds (scene time).
    pub start_time: f64,
    /// Frames per second (one LiDAR sweep per frame).
    pub frame_rate: f64,
    /// The vehicle's body as the LiDAR sees it; `None`: no body.
    pub ego_body: Option<EgoBody>,
    /// The camera's mounting changing during the sequence; `None`: it holds.
    pub extrinsic_change: Option<ExtrinsicChange>,
}

impl Rig {
    /// A KITTI-like rig: sequence 00's camera and extrinsic, LiDAR 1.73 m above the ground.
    pub fn kitti_like(lidar: SpinningLidar, trajectory: Trajectory) -> Rig {
        let (camera, cam_from_lidar) = kitti_00_camera();
        let frame_rate = lidar.params.rotation_hz;
        Rig {
            camera,
            lidar,
            cam_from_lidar,
            vehicle_from_lidar: Se3::from_translation(DVec3::new(0.0, 0.0, KITTI_LIDAR_HEIGHT)),
            trajectory,
            start_time: 0.0,
            frame_rate,
            ego_body: None,
            extrinsic_change: None,
        }
    }

    pub fn validate(&self, scene: &Scene) -> Result<(), SensorError> {
        self.camera.validate()?;
        // Beyond these, frame times lose their precision (a frame rate of 1e-300 puts frame 1
        // at 1e300 s) or frames fall within one LiDAR firing.
        if !(MIN_FRAME_RATE..=MAX_FRAME_RATE).contains(&self.frame_rate) {
            return Err(SensorError::Rig(format!(
                "frame rate {} Hz outside [{MIN_FRAME_RATE}, {MAX_FRAME_RATE}]",
                self.frame_rate
            )));
        }
        if self.start_time.is_nan() || self.start_time.abs() > MAX_START_TIME {
            return Err(SensorError::Rig(format!(
                "start time {} s beyond +-{MAX_START_TIME} s (a scene's clock in seconds)",
                self.start_time
            )));
        }
        if let Some(body) = &self.ego_body {
            body.validate()?;
        }
        if let Some(c) = &self.extrinsic_change {
            c.validate()?;
        }
        if let Trajectory::Node(n) = self.trajectory {
            if n >= scene.nodes.len() {
                return Err(SensorError::Rig(format!(
                    "trajectory node {n} does not exist"
                )));
            }
        }
        Ok(())
    }

    pub fn world_from_vehicle(&self, scene: &Scene, t: f64) -> Se3 {
        match &self.trajectory {
            Trajectory::Static(p) => *p,
            Trajectory::Linear { start, velocity } => {
                Se3::new(start.rotation, start.translation + *velocity * t)
            }
            Trajectory::Node(n) => Se3::from_affine_f32(&scene.node_world(*n, t)),
        }
    }

    pub fn world_from_lidar(&self, scene: &Scene, t: f64) -> Se3 {
        self.world_from_vehicle(scene, t) * self.vehicle_from_lidar
    }

    pub fn world_from_cam(&self, scene: &Scene, t: f64) -> Se3 {
        self.world_from_lidar(scene, t) * self.cam_from_lidar_at(t).inverse()
    }

    /// The true extrinsic at scene time `t`: `cam_from_lidar` changed by the part of
    /// [`Rig::extrinsic_change`] that has happened by then.
    pub fn cam_from_lidar_at(&self, t: f64) -> Se3 {
        match &self.extrinsic_change {
            None => self.cam_from_lidar,
            Some(c) => c.delta_at(c.progress(t - self.start_time)) * self.cam_from_lidar,
        }
    }

    /// Scene time at which frame i's LiDAR sweep starts.
    pub fn sweep_start(&self, frame: u32) -> f64 {
        self.start_time + frame as f64 / self.frame_rate
    }

    /// Azimuth (LiDAR frame, radians) of the camera's optical axis.
    pub fn camera_azimuth(&self) -> f64 {
        let axis = self.cam_from_lidar.inverse().transform_vector(DVec3::Z);
        axis.y.atan2(axis.x)
    }

    /// Scene time of frame i's exposure: the camera is triggered when the spinning LiDAR
    /// faces along the camera's axis (as on KITTI).
    pub fn camera_time(&self, frame: u32) -> f64 {
        self.sweep_start(frame) + self.lidar.time_facing(self.camera_azimuth())
    }
}

/// A static pose from a position and a heading (yaw about z, degrees).
pub fn pose_from_position_yaw(position: [f64; 3], yaw_deg: f64) -> Se3 {
    Se3::new(
        DQuat::from_rotation_z(yaw_deg.to_radians()),
        DVec3::from_array(position),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    fn d_or(d: DVec3) -> DVec3 {
        d.normalize()
    }

    #[test]
    fn kittis_sensor_bar_stays_under_any_lidar_and_the_car_stays_put() {
        let kitti = EgoBody::kitti_passat();
        assert_eq!(kitti.boxes.len(), 4);
        let bar = kitti.boxes[3];
        assert_eq!(bar[0], [0.44, -0.155, 1.47]);
        assert!((bar[1][2] - 1.665).abs() < 1e-12, "{bar:?}");
        // A VLP-16 (lasers at its origin) at KITTI's height: the bar's top as far under its
        // lasers as under the HDL-64E's lowest one.
        let vlp16 = SpinningLidarParams::vlp16();
        assert_eq!(vlp16.lowest_laser_origin_m(), 0.0);
        let lowest_hdl = SpinningLidarParams::hdl64e().lowest_laser_origin_m();
        let under = KITTI_LIDAR_HEIGHT + lowest_hdl - 1.665;
        assert!((under - 0.207).abs() < 0.001, "{under}");
        let v = EgoBody::kitti_passat_under([0.0, 0.0, KITTI_LIDAR_HEIGHT], &vlp16);
        assert!((v.boxes[3][1][2] - (KITTI_LIDAR_HEIGHT - under)).abs() < 1e-12);
        // Moved forward with the LiDAR; the car's boxes where they were.
        let fwd = EgoBody::kitti_passat_under([0.3, 0.1, 1.9], &vlp16);
        assert_eq!(fwd.boxes[..3], kitti.boxes[..3]);
        let [x, y, _] = fwd.boxes[3][0];
        assert!(
            (x - 0.74).abs() < 1e-12 && (y + 0.055).abs() < 1e-12,
            "{x} {y}"
        );
        // Low enough that the bar would sink into the roof: no bar.
        assert_eq!(
            EgoBody::kitti_passat_under([0.0, 0.0, 1.6], &vlp16)
                .boxes
                .len(),
            3
        );
    }

    #[test]
    fn a_ray_into_the_body_stops_at_its_face() {
        let body = EgoBody {
            boxes: vec![[[-2.0, -1.0, 0.0], [2.0, 1.0, 1.0]]],
            return_prob: 0.0,
        };
        // From 1.7 m up, 45 deg down towards the front: the roof (z = 1) at 0.7 m drop.
        let d = DVec3::new(1.0, 0.0, -1.0).normalize();
        let t = body.hit(DVec3::new(0.0, 0.0, 1.7), d, 80.0).unwrap();
        assert!((t - 0.7 * 2f64.sqrt()).abs() < 1e-12, "{t}");
        // Past the front face, over it, or beyond t_max: no hit.
        assert_eq!(body.hit(DVec3::new(3.0, 0.0, 1.7), d, 80.0), None);
        assert_eq!(body.hit(DVec3::new(0.0, 0.0, 1.7), DVec3::X, 80.0), None);
        assert_eq!(body.hit(DVec3::new(0.0, 0.0, 1.7), d, 0.5), None);
        // Nearest of two boxes; a ray from inside a box is not hidden by that box.
        let two = EgoBody {
            boxes: vec![body.boxes[0], [[-0.5, -0.5, 1.2], [0.5, 0.5, 1.5]]],
            return_prob: 0.0,
        };
        let t = two.hit(DVec3::new(0.0, 0.0, 1.7), -DVec3::Z, 80.0).unwrap();
        assert!((t - 0.2).abs() < 1e-12);
        assert_eq!(body.hit(DVec3::new(0.0, 0.0, 0.5), DVec3::X, 80.0), None);
        // The f32 form for a sweep's rays (LiDAR frame, mounted 1.7 m up) agrees.
        let mount = Se3::from_translation(DVec3::new(0.0, 0.0, 1.7));
        let shadow = two.for_rays(&mount);
        for (o, d) in [
            (DVec3::ZERO, -DVec3::Z),
            (DVec3::ZERO, d),
            (DVec3::ZERO, DVec3::X),
            (DVec3::new(3.0, 0.0, 0.0), d),
        ] {
            let f64_hit = two.hit(mount.transform_point(o), d_or(d), 80.0);
            let f32_hit = shadow.hit(o.as_vec3a(), d_or(d).as_vec3a(), 80.0);
            assert_eq!(f64_hit.is_some(), f32_hit.is_some(), "{o} {d}");
            if let (Some(a), Some(b)) = (f64_hit, f32_hit) {
                assert!((a - b as f64).abs() < 1e-5, "{a} vs {b}");
            }
        }
        EgoBody::kitti_passat().validate().unwrap();
        let mut bad = EgoBody::kitti_passat();
        bad.boxes[0][0][2] = 5.0;
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("min >= max"));
    }

    #[test]
    fn kitti_extrinsic_looks_forward() {
        let (_, cam_from_velo) = kitti_00_camera();
        // The velodyne's x (forward) is the camera's z (forward).
        let z = cam_from_velo.transform_vector(DVec3::X);
        assert!(z.z > 0.999, "{z}");
        // LiDAR up is camera -y.
        assert!(cam_from_velo.transform_vector(DVec3::Z).y < -0.999);
    }
}
