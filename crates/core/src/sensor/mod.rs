//! Sensor models, one file each: the pinhole camera and the spinning LiDAR (their parameters,
//! projection and firing geometry). The rig that carries them through a scene is the
//! simulator's (`unicalib_sim::rig`).
pub mod beam_tables;
pub mod camera;
pub mod distortion;
pub mod kitti_00;
pub mod lidar;

pub use camera::PinholeCamera;
pub use lidar::{SpinningLidar, SpinningLidarParams};
