//! Pinhole camera (KITTI style: x right, y down, z forward; integer pixel coordinates are pixel
//! centres, as in OpenCV and KITTI's P matrices).
use crate::error::SensorError;
use glam::{DVec2, DVec3, Vec3A};
use serde::{Deserialize, Serialize};

/// An ideal pinhole camera with intrinsics K = [fx 0 cx; 0 fy cy; 0 0 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl PinholeCamera {
    /// The most pixels an image may have (8192 x 8192): a size beyond it is a typo or a unit
    /// mistake, and would otherwise end in an allocation the machine cannot make.
    pub const MAX_PIXELS: u64 = 1 << 26;

    pub fn new(
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
    ) -> Result<Self, SensorError> {
        let c = PinholeCamera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
        };
        c.validate()?;
        Ok(c)
    }

    /// From a KITTI 3x4 projection matrix P (row-major): K is its left 3x3 block. The fourth
    /// column (the stereo baseline term) is returned as the translation `cam_from_ref` that P
    /// folds in: P = K [I | t], t = K^-1 p4.
    pub fn from_kitti_p(
        p: &[f64; 12],
        width: u32,
        height: u32,
    ) -> Result<(Self, DVec3), SensorError> {
        if p[1].abs() > 1e-9 || p[4].abs() > 1e-9 || p[8].abs() > 1e-9 || p[9].abs() > 1e-9 {
            return Err(SensorError::Camera(
                "P's left 3x3 block is not an upper-triangular K with zero skew".into(),
            ));
        }
        if (p[10] - 1.0).abs() > 1e-9 {
            return Err(SensorError::Camera(format!(
                "P[2][2] is {}, expected 1",
                p[10]
            )));
        }
        let cam = PinholeCamera::new(width, height, p[0], p[5], p[2], p[6])?;
        let tz = p[11];
        let ty = (p[7] - cam.cy * tz) / cam.fy;
        let tx = (p[3] - cam.cx * tz) / cam.fx;
        Ok((cam, DVec3::new(tx, ty, tz)))
    }

    pub fn validate(&self) -> Result<(), SensorError> {
        if self.width == 0 || self.height == 0 {
            return Err(SensorError::Camera(format!(
                "image size {}x{} is empty",
                self.width, self.height
            )));
        }
        if self.width as u64 * self.height as u64 > Self::MAX_PIXELS {
            return Err(SensorError::Camera(format!(
                "image size {}x{} has more than {} pixels",
                self.width,
                self.height,
                Self::MAX_PIXELS
            )));
        }
        let vals = [self.fx, self.fy, self.cx, self.cy];
        if vals.iter().any(|v| !v.is_finite()) || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(SensorError::Camera(format!(
                "focal lengths must be positive and finite (fx {}, fy {})",
                self.fx, self.fy
            )));
        }
        Ok(())
    }

    /// Row-major 3x3 K.
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// Row-major 3x4 P = K [I | 0].
    pub fn p_matrix(&self) -> [f64; 12] {
        [
            self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ]
    }

    /// Direction through pixel coordinates (u, v) in the camera frame, scaled so z = 1: the
    /// ray parameter of a hit is then its planar depth.
    #[inline]
    pub fn generate_ray(&self, u: f64, v: f64) -> Vec3A {
        Vec3A::new(
            ((u - self.cx) / self.fx) as f32,
            ((v - self.cy) / self.fy) as f32,
            1.0,
        )
    }

    /// Pixel coordinates of a camera-frame point, or `None` behind the camera (z <= min_depth).
    #[inline]
    pub fn project(&self, p_cam: DVec3, min_depth: f64) -> Option<DVec2> {
        if p_cam.z <= min_depth || !p_cam.is_finite() {
            return None;
        }
        Some(DVec2::new(
            self.fx * p_cam.x / p_cam.z + self.cx,
            self.fy * p_cam.y / p_cam.z + self.cy,
        ))
    }

    /// The pixel (column, row) whose area contains (u, v), if inside the image.
    #[inline]
    pub fn pixel_of(&self, uv: DVec2) -> Option<(u32, u32)> {
        let (c, r) = ((uv.x + 0.5).floor(), (uv.y + 0.5).floor());
        if c < 0.0 || r < 0.0 || c >= self.width as f64 || r >= self.height as f64 {
            return None;
        }
        Some((c as u32, r as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn ray_projects_back_to_its_pixel() {
        let c = PinholeCamera::new(100, 50, 80.0, 70.0, 49.5, 24.5).unwrap();
        let d = c.generate_ray(10.0, 40.0);
        let p = DVec3::new(d.x as f64, d.y as f64, d.z as f64) * 7.0;
        let uv = c.project(p, 0.0).unwrap();
        assert!((uv - DVec2::new(10.0, 40.0)).length() < 1e-4);
        assert_eq!(c.pixel_of(uv), Some((10, 40)));
        assert_eq!(c.pixel_of(DVec2::new(-0.6, 3.0)), None);
        assert_eq!(c.pixel_of(DVec2::new(-0.4, 3.0)), Some((0, 3)));
    }
    #[test]
    fn kitti_p2_gives_k_and_baseline() {
        let p2 = [
            718.856,
            0.0,
            607.1928,
            45.38225,
            0.0,
            718.856,
            185.2157,
            -0.1130887,
            0.0,
            0.0,
            1.0,
            0.003779761,
        ];
        let (c, t) = PinholeCamera::from_kitti_p(&p2, 1241, 376).unwrap();
        assert_eq!((c.fx, c.cx, c.cy), (718.856, 607.1928, 185.2157));
        assert!((t.x - 0.05998).abs() < 1e-4, "{t}"); // ~6 cm left-camera offset
        assert!(PinholeCamera::new(0, 10, 1.0, 1.0, 0.0, 0.0).is_err());
        assert!(PinholeCamera::new(10, 10, -1.0, 1.0, 0.0, 0.0).is_err());
        assert!(PinholeCamera::new(10, 10, f64::NAN, 1.0, 0.0, 0.0).is_err());
    }
}
