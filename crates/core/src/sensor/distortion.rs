//! Lens distortion: the Brown-Conrady model in OpenCV's order (k1, k2, p1, p2, k3), and the
//! undistortion of an image to the pinhole camera of the same K, which is what the rest of
//! unicalib projects with.
//!
//! A point at normalised image coordinates (x, y) = ((u - cx) / fx, (v - cy) / fy) of the
//! ideal pinhole lands, through the lens, at
//! `x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)` and
//! `y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y`, `r^2 = x^2 + y^2`.
use crate::error::SensorError;
use crate::sensor::PinholeCamera;

/// Brown-Conrady coefficients, OpenCV's `distCoeffs` order.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BrownConrady {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl BrownConrady {
    /// From OpenCV's list (4 or 5 values; none or all zeros: no distortion).
    pub fn from_opencv(c: &[f64]) -> Result<Self, SensorError> {
        let bad = || {
            SensorError::Camera(format!(
                "distortion takes OpenCV's k1, k2, p1, p2[, k3] (4 or 5 finite values), not {c:?}"
            ))
        };
        if !(c.is_empty() || c.len() == 4 || c.len() == 5) || c.iter().any(|v| !v.is_finite()) {
            return Err(bad());
        }
        let at = |i: usize| c.get(i).copied().unwrap_or(0.0);
        Ok(BrownConrady {
            k1: at(0),
            k2: at(1),
            p1: at(2),
            p2: at(3),
            k3: at(4),
        })
    }

    pub fn is_identity(&self) -> bool {
        *self == BrownConrady::default()
    }

    /// Where the lens puts the ideal normalised point (x, y).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The image an ideal pinhole with `camera`'s K and size would have taken, from one taken
    /// through this lens: each output pixel samples the input where the lens put it
    /// (bilinear); pixels whose source lies outside the input are black.
    pub fn undistort_image(&self, camera: &PinholeCamera, rgb: &[[u8; 3]]) -> Vec<[u8; 3]> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut out = vec![[0u8; 3]; w * h];
        for v in 0..h {
            for u in 0..w {
                // Pixel centres at integer coordinates, as PinholeCamera::project gives them.
                let x = (u as f64 - camera.cx) / camera.fx;
                let y = (v as f64 - camera.cy) / camera.fy;
                let (xd, yd) = self.distort(x, y);
                let (su, sv) = (camera.fx * xd + camera.cx, camera.fy * yd + camera.cy);
                if let Some(p) = bilinear(rgb, w, h, su, sv) {
                    out[v * w + u] = p;
                }
            }
        }
        out
    }
}

fn bilinear(rgb: &[[u8; 3]], w: usize, h: usize, u: f64, v: f64) -> Option<[u8; 3]> {
    if !(u >= 0.0 && v >= 0.0 && u <= (w - 1) as f64 && v <= (h - 1) as f64) {
        return None;
    }
    let (u0, v0) = (u.floor() as usize, v.floor() as usize);
    let (u1, v1) = ((u0 + 1).min(w - 1), (v0 + 1).min(h - 1));
    let (a, b) = (u - u0 as f64, v - v0 as f64);
    let px = |x: usize, y: usize, c: usize| rgb[y * w + x][c] as f64;
    Some(std::array::from_fn(|c| {
        let top = px(u0, v0, c) * (1.0 - a) + px(u1, v0, c) * a;
        let bottom = px(u0, v1, c) * (1.0 - a) + px(u1, v1, c) * a;
        (top * (1.0 - b) + bottom * b).round().clamp(0.0, 255.0) as u8
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright spot placed where the lens images a known ray moves, undistorted, to where the
    /// pinhole images it.
    #[test]
    fn undistortion_moves_a_spot_to_its_pinhole_pixel() {
        let cam = PinholeCamera::new(200, 120, 150.0, 150.0, 99.5, 59.5).unwrap();
        let lens = BrownConrady::from_opencv(&[-0.3, 0.1, 0.001, -0.002, 0.0]).unwrap();
        // The ray through pinhole pixel (170, 100).
        let (x, y) = ((170.0 - cam.cx) / cam.fx, (100.0 - cam.cy) / cam.fy);
        let (xd, yd) = lens.distort(x, y);
        let (du, dv) = (cam.fx * xd + cam.cx, cam.fy * yd + cam.cy);
        // Barrel distortion pulls it towards the centre.
        assert!(du < 168.0 && dv < 98.5, "({du}, {dv})");
        let mut img = vec![[0u8; 3]; 200 * 120];
        for v in 0..120 {
            for u in 0..200 {
                let d2 = (u as f64 - du).powi(2) + (v as f64 - dv).powi(2);
                let g = (255.0 * (-d2 / 2.0).exp()) as u8;
                img[v * 200 + u] = [g, g, g];
            }
        }
        let out = lens.undistort_image(&cam, &img);
        let (mut best, mut at) = (0u8, (0, 0));
        for v in 0..120 {
            for u in 0..200 {
                if out[v * 200 + u][0] > best {
                    (best, at) = (out[v * 200 + u][0], (u, v));
                }
            }
        }
        assert_eq!(at, (170, 100));
        assert!(best > 200);
    }

    #[test]
    fn no_distortion_leaves_the_image_as_it_is() {
        let cam = PinholeCamera::new(8, 4, 5.0, 5.0, 3.5, 1.5).unwrap();
        let img: Vec<[u8; 3]> = (0..32).map(|i| [i as u8, 2 * i as u8, 7]).collect();
        assert_eq!(BrownConrady::default().undistort_image(&cam, &img), img);
        assert!(BrownConrady::from_opencv(&[]).unwrap().is_identity());
        assert!(BrownConrady::from_opencv(&[0.1, 0.2, 0.3]).is_err());
        assert!(BrownConrady::from_opencv(&[f64::NAN, 0.0, 0.0, 0.0]).is_err());
    }
}
