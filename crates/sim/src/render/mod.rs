//! Sensor simulation: what the camera and the LiDAR of a rig see in a scene.
pub mod camera;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod imaging;
pub mod lidar;
pub mod sequence;

pub use camera::{render_camera, render_camera_moving, CameraRenderOptions, Lighting};
pub use imaging::Imaging;
pub use lidar::{scan_lidar, scan_rig};
pub use unicalib_core::measurement::{CameraImage, LidarPoint, LidarScan};

use crate::rig::Rig;
use crate::scene::Scene;

/// The camera frame of frame i for a rig: exposure at the rig's trigger time.
pub fn render_rig_camera(
    scene: &Scene,
    rig: &Rig,
    frame: u32,
    lighting: &Lighting,
    options: &CameraRenderOptions,
    seed: u64,
) -> CameraImage {
    let t = rig.camera_time(frame);
    let state = scene.state_at(t);
    let half = options.exposure_time_s / 2.0;
    let exposure = [
        rig.world_from_cam(scene, t - half),
        rig.world_from_cam(scene, t + half),
    ];
    render_camera_moving(
        scene,
        &rig.camera,
        &exposure,
        &state,
        lighting,
        options,
        unicalib_core::hash::hash4(seed, 0xCA3E, frame as u64, 0),
    )
}
