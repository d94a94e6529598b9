//! A vehicle carrying one camera and one spinning LiDAR: the ground-truth extrinsic, the
//! vehicle's trajectory through the scene and the sensors' timing.
use crate::scene::Scene;
use glam::{DQuat, DVec3};
use unicalib_core::error::SensorError;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::camera::PinholeCamera;
use unicalib_core::sensor::kitti_00::kitti_00_camera;
use unicalib_core::sensor::lidar::SpinningLidar;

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
