//! Lens distortion: the Brown-Conrady model in OpenCV's order (k1, k2, p1, p2, k3), the
//! Kannala-Brandt fisheye model of OpenCV's `cv::fisheye` (k1..k4), and the undistortion of an
//! image to the pinhole camera of the same K, which is what the rest of unicalib projects
//! with.
//!
//! A point at normalised image coordinates (x, y) = ((u - cx) / fx, (v - cy) / fy) of the
//! ideal pinhole lands, through a Brown-Conrady lens, at
//! `x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)` and
//! `y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y`, `r^2 = x^2 + y^2`;
//! through a fisheye, at `(x, y) theta_d / r` with `theta = atan(r)` the ray's angle from the
//! axis and `theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)` (all
//! k zero: the equidistant fisheye, image radius f theta).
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
    /// through this lens (see [`undistort_image`]).
    pub fn undistort_image(&self, camera: &PinholeCamera, rgb: &[[u8; 3]]) -> Vec<[u8; 3]> {
        undistort_image(|x, y| self.distort(x, y), camera, rgb)
    }
}

/// Kannala-Brandt fisheye coefficients, OpenCV `cv::fisheye`'s `D = (k1, k2, k3, k4)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fisheye {
    pub k: [f64; 4],
}

impl Fisheye {
    /// From OpenCV's list (4 values; none: the equidistant fisheye).
    pub fn from_opencv(c: &[f64]) -> Result<Self, SensorError> {
        if !(c.is_empty() || c.len() == 4) || c.iter().any(|v| !v.is_finite()) {
            return Err(SensorError::Camera(format!(
                "a fisheye's distortion takes OpenCV's k1, k2, k3, k4 (4 finite values), not {c:?}"
            )));
        }
        let mut k = [0.0; 4];
        k[..c.len()].copy_from_slice(c);
        Ok(Fisheye { k })
    }

    /// Where the lens puts the ideal normalised point (x, y).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r = (x * x + y * y).sqrt();
        if r < 1e-12 {
            return (x, y);
        }
        let t = r.atan();
        let t2 = t * t;
        let [k1, k2, k3, k4] = self.k;
        let td = t * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))));
        (x * td / r, y * td / r)
    }

    /// The image an ideal pinhole with `camera`'s K and size would have taken, from one taken
    /// through this lens (see [`undistort_image`]): the pinhole of the fisheye's K sees only
    /// its middle (a 1280-pixel-wide image at f = 400 px keeps 116 deg of the field across).
    pub fn undistort_image(&self, camera: &PinholeCamera, rgb: &[[u8; 3]]) -> Vec<[u8; 3]> {
        undistort_image(|x, y| self.distort(x, y), camera, rgb)
    }
}

/// The image an ideal pinhole with `camera`'s K and size would have taken, from one taken
/// through a lens that puts the ideal normalised point (x, y) at `distort(x, y)`: each output
/// pixel samples the input where the lens put it (bilinear); pixels whose source lies outside
/// the input are black.
pub fn undistort_image(
    distort: impl Fn(f64, f64) -> (f64, f64),
    camera: &PinholeCamera,
    rgb: &[[u8; 3]],
) -> Vec<[u8; 3]> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = vec![[0u8; 3]; w * h];
    for v in 0..h {
        for u in 0..w {
            // Pixel centres at integer coordinates, as PinholeCamera::project gives them.
            let x = (u as f64 - camera.cx) / camera.fx;
            let y = (v as f64 - camera.cy) / camera.fy;
            let (xd, yd) = distort(x, y);
            let (su, sv) = (camera.fx * xd + camera.cx, camera.fy * yd + camera.cy);
            if let Some(p) = bilinear(rgb, w, h, su, sv) {
                out[v * w + u] = p;
            }
        }
    }
    out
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

    /// An equidistant fisheye images a ray theta off the axis at radius f theta; undistorted,
    /// the spot moves to the pinhole's f tan(theta). With k1 the radius follows the
    /// polynomial.
    #[test]
    fn a_fisheye_spot_moves_to_its_pinhole_pixel() {
        let cam = PinholeCamera::new(240, 160, 100.0, 100.0, 119.5, 80.0).unwrap();
        let theta = 40f64.to_radians();
        for k1 in [0.0, -0.05] {
            let lens = Fisheye::from_opencv(&[k1, 0.0, 0.0, 0.0]).unwrap();
            let (xd, _) = lens.distort(theta.tan(), 0.0);
            let td = theta * (1.0 + k1 * theta * theta);
            assert!((xd - td).abs() < 1e-12, "{xd} against {td}");
            let du = cam.fx * xd + cam.cx;
            let mut img = vec![[0u8; 3]; 240 * 160];
            for v in 0..160 {
                for u in 0..240 {
                    let d2 = (u as f64 - du).powi(2) + (v as f64 - cam.cy).powi(2);
                    let g = (255.0 * (-d2 / 2.0).exp()) as u8;
                    img[v * 240 + u] = [g, g, g];
                }
            }
            let out = lens.undistort_image(&cam, &img);
            let at = (0..240 * 160).max_by_key(|&i| out[i][0]).unwrap();
            assert_eq!(at / 240, 80, "k1 {k1}: on the middle row");
            // The spot's centre along that row lands on the ray's pinhole column:
            // 119.5 + 100 tan(40 deg) = 203.41.
            let row = &out[80 * 240..81 * 240];
            let (sum, mass) = (row.iter().enumerate())
                .map(|(u, p)| (u as f64 * p[0] as f64, p[0] as f64))
                .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
            let expected = cam.cx + cam.fx * theta.tan();
            assert!(
                (sum / mass - expected).abs() < 0.25,
                "k1 {k1}: {} against {expected}",
                sum / mass
            );
        }
        assert_eq!(Fisheye::from_opencv(&[]).unwrap(), Fisheye::default());
        assert!(Fisheye::from_opencv(&[0.1, 0.2, 0.3]).is_err());
        assert!(Fisheye::from_opencv(&[0.0, f64::INFINITY, 0.0, 0.0]).is_err());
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
