//! LiDAR points into a sparse depth map (paper section 3.2): nearest point wins per pixel;
//! points behind the camera or outside the image are dropped. Each valid pixel keeps the
//! index of its 3D point, so flow at that pixel can be turned back into a 2D-3D match.
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

/// Marks a pixel without a LiDAR point in [`SparseDepth::index`].
pub const NO_POINT: u32 = u32::MAX;

/// A sparse depth map with the point index behind every valid pixel. Row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct SparseDepth {
    pub width: u32,
    pub height: u32,
    /// Planar depth in metres, 0 where no point landed.
    pub depth: Vec<f32>,
    /// Index of the input point that won the pixel, or [`NO_POINT`].
    pub index: Vec<u32>,
}

impl SparseDepth {
    pub fn valid_count(&self) -> usize {
        self.index.iter().filter(|&&i| i != NO_POINT).count()
    }
}

/// Projects LiDAR-frame points with `cam_from_lidar` and K. Points closer than `min_depth`
/// to the image plane are dropped.
pub fn project_to_sparse_depth(
    points: &[[f32; 4]],
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
    min_depth: f64,
) -> SparseDepth {
    let (w, h) = (camera.width, camera.height);
    let n = (w * h) as usize;
    let mut depth = vec![f32::INFINITY; n];
    let mut index = vec![NO_POINT; n];
    // The transform as a 3x4 matrix: one multiply-add chain per point.
    let m = cam_from_lidar.to_row_major_3x4();
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
    let (wf, hf) = (w as f64, h as f64);
    for (i, p) in points.iter().enumerate() {
        let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
        // Depth first: about half of a spinning LiDAR's points are behind the camera.
        let zc = m[8] * x + m[9] * y + m[10] * z + m[11];
        if zc.is_nan() || zc <= min_depth {
            continue;
        }
        let inv = 1.0 / zc;
        let u = fx * (m[0] * x + m[1] * y + m[2] * z + m[3]) * inv + cx;
        let v = fy * (m[4] * x + m[5] * y + m[6] * z + m[7]) * inv + cy;
        // Pixel (c, r) covers [c - 0.5, c + 0.5) x [r - 0.5, r + 0.5) (see PinholeCamera::pixel_of).
        let (c, r) = ((u + 0.5).floor(), (v + 0.5).floor());
        if !(c >= 0.0 && r >= 0.0 && c < wf && r < hf) {
            continue;
        }
        let k = r as usize * w as usize + c as usize;
        let d = zc as f32;
        if d < depth[k] {
            depth[k] = d;
            index[k] = i as u32;
        }
    }
    for d in depth.iter_mut() {
        if !d.is_finite() {
            *d = 0.0;
        }
    }
    SparseDepth {
        width: w,
        height: h,
        depth,
        index,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn nearest_point_wins_and_behind_is_dropped() {
        let cam = PinholeCamera::new(10, 10, 10.0, 10.0, 4.5, 4.5).unwrap();
        // Identity extrinsic: LiDAR frame = camera frame here.
        let pts = [
            [0.0, 0.0, 5.0, 0.0],
            [0.0, 0.0, 3.0, 0.0],
            [0.0, 0.0, -3.0, 0.0],
            [100.0, 0.0, 1.0, 0.0],
        ];
        let s = project_to_sparse_depth(&pts, &cam, &Se3::IDENTITY, 0.1);
        let k = (4 * 10 + 4) as usize; // (4.5, 4.5) rounds to pixel (5, 5)? floor(4.5 + 0.5) = 5
        let k5 = (5 * 10 + 5) as usize;
        assert_eq!(s.valid_count(), 1);
        assert_eq!(s.index[k5], 1);
        assert_eq!(s.depth[k5], 3.0);
        assert_eq!(s.index[k], NO_POINT);
    }
}
