//! Sensor simulation: what the camera and the LiDAR of a rig see in a scene.
pub mod camera;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod lidar;
pub mod sequence;

pub use camera::{render_camera, CameraFrame, CameraRenderOptions, Lighting};
pub use lidar::{scan_lidar, scan_rig, LidarPoint, LidarScan};

use crate::scene::Scene;
use crate::sensor::Rig;

/// The camera frame of frame i for a rig: exposure at the rig's trigger time.
pub fn render_rig_camera(
    scene: &Scene,
    rig: &Rig,
    frame: u32,
    lighting: &Lighting,
    options: &CameraRenderOptions,
    seed: u64,
) -> CameraFrame {
    let t = rig.camera_time(frame);
    let state = scene.state_at(t);
    render_camera(
        scene,
        &rig.camera,
        &rig.world_from_cam(scene, t),
        &state,
        lighting,
        options,
        crate::hash::hash4(seed, 0xCA3E, frame as u64, 0),
    )
}
