//! # unicalib
//!
//! Targetless LiDAR-camera calibration (UniCalib) that brings its own world: a ray-cast
//! simulator of a camera and a spinning LiDAR in glTF scenes with moving objects, with exact
//! ground truth, feeding the calibration pipeline and its self-tests.
//!
//! The library is laid out by idea: [`scene`] (glTF loading, animation, BVHs, procedural
//! scenes), [`sensor`] (one file per sensor model, and the rig), [`render`] (what each sensor
//! sees), [`io`] (file formats), [`overlay`] (LiDAR on the image), [`geometry`] (SE(3)),
//! [`depth`] and [`calib`] (the classical geometry around the network), [`net`] (the UniCalib
//! network, its training and inference), [`bundled`] (finding the shipped scene and weights
//! from wherever the binary runs).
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
//! - **Time**: scene time in seconds. A LiDAR sweep starts at `Rig::sweep_start(i)`; each
//!   point carries its offset from that start. The camera exposes (global shutter) when the
//!   LiDAR faces along the camera's axis, as on KITTI. Calibration moves each point to the
//!   exposure ([`depth::deskew`]) under its current extrinsic estimate, where the sequence
//!   has the points' times and the rig's poses.
//! - **Depth flow** (the network's output) lives on the LiDAR depth image under T_init: at a
//!   LiDAR pixel p it is where p's point appears in the camera image minus p, in pixels of the
//!   network's resolution (`p_gt - p`); the true correction is dT with `T_init = dT^-1 T_gt`.
//! - **Instance ids**: 0 is static geometry (and sky); 1.. are the dynamic objects of a scene.
//! - **Randomness**: every draw is a pure function of (seed, stream, index) ([`hash`]), so
//!   renders are bit-identical for a seed whatever the thread count.
pub mod bench;
pub mod bundled;
pub mod calib;
pub mod check;
pub mod config;
pub mod dataset;
pub mod depth;
pub mod error;
pub mod geometry;
pub mod hash;
pub mod io;
pub mod net;
pub mod overlay;
pub mod plot;
pub mod render;
pub mod scene;
pub mod sensor;

pub use error::{IoError, NetError, SceneError, SensorError};
pub use geometry::Se3;

/// Whether this process has libtorch's CUDA library loaded (a `make build-cuda` binary), read
/// from the process's own memory map: libtorch itself has no query that answers it without a
/// GPU (`tch::Cuda::is_available` is false both without the library and without a device).
pub fn libtorch_has_cuda_library() -> bool {
    std::fs::read_to_string("/proc/self/maps")
        .map(|maps| maps.contains("libtorch_cuda.so"))
        .unwrap_or(false)
}

/// A tensor op through libtorch, to check that the native libraries load (used by tests and
/// `unicalib doctor`).
pub fn libtorch_check() -> Result<f64, tch::TchError> {
    let a = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).reshape([2, 2]);
    let b = a.f_matmul(&a.f_transpose(0, 1)?)?;
    b.f_sum(tch::Kind::Double)?.f_double_value(&[])
}
