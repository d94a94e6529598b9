//! A vehicle carrying one camera and one spinning LiDAR: the ground-truth extrinsic, the
//! vehicle's trajectory through the scene and the sensors' timing.
use super::camera::PinholeCamera;
use super::lidar::SpinningLidar;
use crate::error::SensorError;
use crate::geometry::Se3;
use crate::scene::Scene;
use glam::{DQuat, DVec3};

/// KITTI odometry sequence 00, `Tr` (velodyne to cam0), row-major 3x4.
pub const KITTI_00_TR: [f64; 12] = [
    4.276802385584e-04,
    -9.999672484946e-01,
    -8.084491683471e-03,
    -1.198459927713e-02,
    -7.210626507497e-03,
    8.081198471645e-03,
    -9.999413164504e-01,
    -5.403984729748e-02,
    9.999738645903e-01,
    4.859485810390e-04,
    -7.206933692422e-03,
    -2.921968648686e-01,
];
/// KITTI odometry sequence 00, `P2` (left colour camera), row-major 3x4.
pub const KITTI_00_P2: [f64; 12] = [
    7.188560000000e+02,
    0.0,
    6.071928000000e+02,
    4.538225000000e+01,
    0.0,
    7.188560000000e+02,
    1.852157000000e+02,
    -1.130887000000e-01,
    0.0,
    0.0,
    1.0,
    3.779761000000e-03,
];
/// KITTI odometry image size (sequence 00).
pub const KITTI_00_SIZE: (u32, u32) = (1241, 376);
/// Velodyne mounting height on the KITTI car, metres above the ground.
pub const KITTI_LIDAR_HEIGHT: f64 = 1.73;

/// KITTI sequence 00's camera 2 and `cam2_from_velo` = (cam2_from_cam0) * Tr.
pub fn kitti_00_camera() -> (PinholeCamera, Se3) {
    let (cam, t) = PinholeCamera::from_kitti_p(&KITTI_00_P2, KITTI_00_SIZE.0, KITTI_00_SIZE.1)
        .expect("KITTI P2 is valid");
    let cam0_from_velo = Se3::from_row_major_3x4(&KITTI_00_TR).expect("KITTI Tr is a rotation");
    (cam, Se3::from_translation(t) * cam0_from_velo)
}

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
        }
    }

    pub fn validate(&self, scene: &Scene) -> Result<(), SensorError> {
        self.camera.validate()?;
        if !(self.frame_rate > 0.0 && self.frame_rate.is_finite()) {
            return Err(SensorError::Rig(format!("frame rate {}", self.frame_rate)));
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
        self.world_from_lidar(scene, t) * self.cam_from_lidar.inverse()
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
