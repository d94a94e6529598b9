//! # unicalib-core
//!
//! The layer every other unicalib crate shares: geometry ([`geometry::Se3`]) and the
//! conventions below, the measurements ([`measurement`]: a camera exposure, a LiDAR sweep),
//! the sensor models' parameters and geometry ([`sensor`]: pinhole camera, spinning LiDAR),
//! the file formats ([`io`]: KITTI layouts, EXR/PNG/NPY depth, PLY/PCD, atomic writes),
//! ground-truth consistency checks ([`check`]), typed errors ([`error`]), deterministic
//! random draws ([`hash`]), bench timing ([`timing`]) and the bundled files' lookup
//! ([`bundled`]).
//!
//! It depends on no other unicalib crate, and on nothing heavy: no ray tracer, no libtorch.
//!
//! # Conventions
//!
//! - **World frame**: right-handed, **z up**, metres. glTF files are y up; the loader rotates
//!   every root node by +90 degrees about x, so a glTF point (x, y, z) is world (x, -z, y).
//! - **Vehicle and LiDAR frames**: x forward, y left, z up (KITTI's velodyne frame).
//! - **Camera frame**: x right, y down, z forward (KITTI / OpenCV).
//! - **Transforms** are named target-from-source: `cam_from_lidar` maps a LiDAR-frame point to
//!   the camera frame, `p_cam = cam_from_lidar * p_lidar`; `world_from_cam` is the camera's
//!   pose. [`geometry::Se3`] composes as `c_from_b * b_from_a = c_from_a`.
//! - **Units**: metres and seconds; radians everywhere inside the library, degrees only at the
//!   edges (config files, CLI flags, printed reports), and named `*_deg` there.
//! - **Euler angles**: roll about x, pitch about y, yaw about z, applied about fixed axes in
//!   that order: R = Rz(yaw) Ry(pitch) Rx(roll).
//! - **Pixels**: integer coordinates are pixel centres (OpenCV, KITTI's P matrices); pixel
//!   (c, r) covers [c - 0.5, c + 0.5) x [r - 0.5, r + 0.5). Images are row-major, top row
//!   first. A projected point (u, v) belongs to pixel (floor(u + 0.5), floor(v + 0.5)).
//! - **Depth** is planar: the camera-frame z of the surface, not the distance along the ray.
//!   0 means no surface (sky) in depth maps.
//! - **Time**: scene time in seconds. A LiDAR sweep starts at the rig's `sweep_start(i)`; each
//!   point carries its offset from that start. The camera exposes (global shutter) when the
//!   LiDAR faces along the camera's axis, as on KITTI. Calibration moves each point to the
//!   exposure (`unicalib_calib::depth::deskew`) under its current extrinsic estimate, where the sequence
//!   has the points' times and the rig's poses.
//! - **Depth flow** (the network's output) lives on the LiDAR depth image under T_init: at a
//!   LiDAR pixel p it is where p's point appears in the camera image minus p, in pixels of the
//!   network's resolution (`p_gt - p`); the true correction is dT with `T_init = dT^-1 T_gt`.
//! - **Instance ids**: 0 is static geometry (and sky); 1.. are the dynamic objects of a scene.
//! - **Randomness**: every draw is a pure function of (seed, stream, index) ([`hash`]), so
//!   renders are bit-identical for a seed whatever the thread count.
pub mod bundled;
pub mod check;
pub mod error;
pub mod geometry;
pub mod hash;
pub mod io;
pub mod measurement;
pub mod sensor;
pub mod timing;

pub use error::{IoError, SensorError};
pub use geometry::Se3;
pub use measurement::{CameraImage, LidarPoint, LidarScan};
