//! KITTI odometry sequence 00's calibration: the camera and extrinsic the default rig, the
//! tests and the examples start from.
use super::camera::PinholeCamera;
use crate::geometry::Se3;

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
/// KITTI sequence 00's camera 2 and `cam2_from_velo` = (cam2_from_cam0) * Tr.
pub fn kitti_00_camera() -> (PinholeCamera, Se3) {
    let (cam, t) = PinholeCamera::from_kitti_p(&KITTI_00_P2, KITTI_00_SIZE.0, KITTI_00_SIZE.1)
        .expect("KITTI P2 is valid");
    let cam0_from_velo = Se3::from_row_major_3x4(&KITTI_00_TR).expect("KITTI Tr is a rotation");
    (cam, Se3::from_translation(t) * cam0_from_velo)
}
