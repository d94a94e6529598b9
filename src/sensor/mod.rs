//! Sensor models, one file each: pinhole camera, spinning LiDAR, and the rig that carries them.
pub mod camera;
pub mod lidar;
pub mod rig;

pub use camera::PinholeCamera;
pub use lidar::{SpinningLidar, SpinningLidarParams};
pub use rig::{Rig, Trajectory};
