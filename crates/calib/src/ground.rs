//! The ground's tilt: evidence for the edge step that depth edges can lack.
//!
//! Far away, a camera that sits too high and looks down a little projects every edge where
//! the true one would: height and pitch trade against each other, and an open road or a sparse
//! LiDAR (a VLP-16's rings are 2 deg apart) gives too few near horizontal edges to tell them
//! apart. The ground tells them apart without
//! edges. Its plane, fitted once to the LiDAR returns the camera sees and once to the camera
//! depth at the same pixels, has one normal in both sensors: the camera-frame normal of the
//! LiDAR's plane, `R n_lidar`, must equal the camera's. That fixes the rotation about the
//! two axes across the normal (the camera's x and z), and nothing else: a height error only
//! moves the plane, and a monocular estimator's scale error only scales the camera's plane's
//! offset, so neither enters.
//!
//! Both planes come from a seeded RANSAC over 3-point planes ([`crate::pnp::ransac`]) whose
//! normal lies within [`GroundParams::max_tilt_deg`] of the camera's up, refitted by least
//! squares over the inliers.
use crate::pnp::ransac::{msac_score, ransac, Consensus, Estimator, RansacParams, UniformSampler};
use glam::DVec3;
use nalgebra::{Matrix3, SymmetricEigen};
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

/// How the ground is found in both sensors.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundParams {
    /// Returns nearer than this (camera depth, metres) are left out: the ego's own hood and
    /// the LiDAR's near blind ring.
    pub min_depth_m: f64,
    /// ...and farther than this: far ground is sparse and the estimator's noise grows.
    pub max_depth_m: f64,
    /// A point within this of a plane (metres) is on it. The camera's points scatter off the
    /// plane by about the estimator's relative noise times the camera's height (1% x 1.65 m),
    /// whatever their distance, since its rays meet the ground at the height-to-range slope.
    pub inlier_m: f64,
    /// A plane whose normal leaves the camera's up (its -y axis) by more than this is not the
    /// ground (a wall, a car's side), degrees.
    pub max_tilt_deg: f64,
    /// Fewer inliers than this in either sensor: no ground evidence for the frame.
    pub min_points: usize,
    /// At most this share of the points may be off the plane (kerbs, cars, walls).
    pub min_inlier_share: f64,
    /// RANSAC draws at most this many 3-point samples.
    pub max_iterations: usize,
}

impl GroundParams {
    pub const DEFAULT: GroundParams = GroundParams {
        min_depth_m: 4.0,
        max_depth_m: 30.0,
        inlier_m: 0.05,
        max_tilt_deg: 15.0,
        min_points: 200,
        min_inlier_share: 0.3,
        max_iterations: 200,
    };
}

impl Default for GroundParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum GroundError {
    #[error("ground plane ({sensor}): {actual} points on it, at least {required} needed")]
    InsufficientPoints {
        sensor: &'static str,
        required: usize,
        actual: usize,
    },
    #[error("ground plane: a depth map of {width}x{height} needs {} values, got {actual}", (*width as usize) * (*height as usize))]
    DepthSize {
        width: u32,
        height: u32,
        actual: usize,
    },
}

/// A plane `normal . x = offset`, the normal a unit vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub normal: DVec3,
    pub offset: f64,
}

/// One frame's ground, in both sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundTilt {
    /// The LiDAR ground's normal, LiDAR frame, pointing up.
    pub lidar_normal: DVec3,
    /// The camera depth's ground normal, camera frame, pointing up (-y).
    pub camera_normal: DVec3,
}

impl GroundTilt {
    /// The residual `(R n_lidar) x n_camera` (zero when the normals agree; its length is the
    /// sine of the angle between them) and its Jacobian, 3x6, under a left-multiplied twist
    /// (translation first): the translation does not enter.
    pub fn residual(&self, cam_from_lidar: &Se3) -> (DVec3, [[f64; 6]; 3]) {
        let a = cam_from_lidar.transform_vector(self.lidar_normal);
        let b = self.camera_normal;
        // d/dw ((a + w x a) x b) = a b^T - (a . b) I.
        let ab = a.dot(b);
        let (av, bv) = (a.to_array(), b.to_array());
        let mut j = [[0.0; 6]; 3];
        for (r, row) in j.iter_mut().enumerate() {
            for c in 0..3 {
                row[3 + c] = av[r] * bv[c] - if r == c { ab } else { 0.0 };
            }
        }
        (a.cross(b), j)
    }
}

/// Planes through three points whose normal is within `max_tilt` of `up`.
struct PlaneEstimator {
    up: DVec3,
    min_cos: f64,
}

impl Estimator<DVec3> for PlaneEstimator {
    type Model = Plane;
    fn min_samples(&self) -> usize {
        3
    }
    fn fit(&self, data: &[DVec3], s: &[usize]) -> Vec<Plane> {
        let (p, q, r) = (data[s[0]], data[s[1]], data[s[2]]);
        let n = (q - p).cross(r - p);
        let len = n.length();
        if len < 1e-9 {
            return vec![];
        }
        let n = if n.dot(self.up) < 0.0 { -n } else { n } / len;
        match n.dot(self.up) >= self.min_cos {
            true => vec![Plane {
                normal: n,
                offset: n.dot(p),
            }],
            false => vec![],
        }
    }
}

/// MSAC on the point-to-plane distance.
struct PlaneConsensus {
    threshold: f64,
}

impl Consensus<DVec3, Plane> for PlaneConsensus {
    fn score(&self, m: &Plane, data: &[DVec3], inliers: &mut Vec<usize>, bound: f64) -> f64 {
        msac_score(data, self.threshold, inliers, bound, |x| {
            (m.normal.dot(*x) - m.offset).powi(2)
        })
    }
}

/// The least-squares plane through `points` (the covariance's least eigenvector), its normal
/// turned toward `up`.
fn least_squares_plane(points: &[DVec3], up: DVec3) -> Option<Plane> {
    let n = points.len() as f64;
    let c = points.iter().copied().sum::<DVec3>() / n;
    let mut m = Matrix3::zeros();
    for p in points {
        let d = *p - c;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        m += v * v.transpose();
    }
    let e = SymmetricEigen::new(m);
    let k = e.eigenvalues.imin();
    let v = e.eigenvectors.column(k);
    let normal = DVec3::new(v[0], v[1], v[2]);
    if !normal.is_finite() || normal.length() < 0.5 {
        return None;
    }
    let normal = if normal.dot(up) < 0.0 {
        -normal
    } else {
        normal
    }
    .normalize();
    Some(Plane {
        normal,
        offset: normal.dot(c),
    })
}

/// The ground plane among `points` and its inliers' indices: RANSAC, then least squares over
/// its inliers and once more over the refitted plane's.
pub fn fit_ground(
    points: &[DVec3],
    up: DVec3,
    p: &GroundParams,
    seed: u64,
    sensor: &'static str,
) -> Result<(Plane, Vec<usize>), GroundError> {
    let short = |actual| GroundError::InsufficientPoints {
        sensor,
        required: p.min_points,
        actual,
    };
    if points.len() < p.min_points {
        return Err(short(points.len()));
    }
    let est = PlaneEstimator {
        up,
        min_cos: p.max_tilt_deg.to_radians().cos(),
    };
    let cons = PlaneConsensus {
        threshold: p.inlier_m,
    };
    let rp = RansacParams {
        max_iterations: p.max_iterations,
        confidence: 0.999,
    };
    let found = ransac(points, &est, &cons, &mut UniformSampler::new(seed), &rp).ok_or(short(0))?;
    let mut plane = found.model;
    let mut inliers = found.inliers;
    for _ in 0..2 {
        let on: Vec<DVec3> = inliers.iter().map(|&i| points[i]).collect();
        if on.len() < 3 {
            break;
        }
        let Some(refit) = least_squares_plane(&on, up) else {
            break;
        };
        plane = refit;
        cons.score(&plane, points, &mut inliers, f64::INFINITY);
    }
    let needed = p
        .min_points
        .max((p.min_inlier_share * points.len() as f64).ceil() as usize);
    if inliers.len() < needed || plane.normal.dot(up) < est.min_cos {
        return Err(GroundError::InsufficientPoints {
            sensor,
            required: needed,
            actual: inliers.len(),
        });
    }
    Ok((plane, inliers))
}

/// The ground in both sensors for one frame: the LiDAR's returns (LiDAR frame) that the
/// camera sees under `cam_from_lidar` within the depth range, their plane, and the plane of
/// the camera depth (`depth`, row-major, 0 where unknown) read at the pixels of that plane's
/// inliers.
pub fn ground_tilt(
    points: &[[f32; 4]],
    depth: &[f32],
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
    p: &GroundParams,
    seed: u64,
) -> Result<GroundTilt, GroundError> {
    let (w, h) = (camera.width, camera.height);
    if depth.len() != w as usize * h as usize {
        return Err(GroundError::DepthSize {
            width: w,
            height: h,
            actual: depth.len(),
        });
    }
    let up = DVec3::NEG_Y;
    // The returns the camera sees, camera frame, and their pixels.
    let (seen, pixels): (Vec<DVec3>, Vec<(u32, u32)>) = points
        .iter()
        .map(|q| cam_from_lidar.transform_point(DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)))
        .filter(|x| x.z >= p.min_depth_m && x.z <= p.max_depth_m)
        .filter_map(|x| Some((x, camera.pixel_of(camera.project(x, 0.5)?)?)))
        .unzip();
    let (lidar, on_ground) = fit_ground(&seen, up, p, seed, "LiDAR")?;
    // The camera's depth at the pixels of the LiDAR's ground, back-projected.
    let cam: Vec<DVec3> = on_ground
        .iter()
        .filter_map(|&i| {
            let (c, r) = pixels[i];
            let d = depth[r as usize * w as usize + c as usize] as f64;
            (d > 0.0).then(|| {
                DVec3::new(
                    (c as f64 - camera.cx) / camera.fx * d,
                    (r as f64 - camera.cy) / camera.fy * d,
                    d,
                )
            })
        })
        .collect();
    let (camera_plane, _) = fit_ground(&cam, up, p, seed ^ 0x6A09_E667, "camera")?;
    Ok(GroundTilt {
        lidar_normal: cam_from_lidar.inverse().transform_vector(lidar.normal),
        camera_normal: camera_plane.normal,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera 1.65 m above flat ground, pitched down by `pitch` rad, and the ground points
    /// (camera frame) of a grid ahead of it.
    fn ground_points(pitch: f64) -> Vec<DVec3> {
        let r = Se3::from_euler_xyz(pitch, 0.0, 0.0, DVec3::ZERO);
        let mut v = vec![];
        for i in 0..40 {
            for j in 0..30 {
                // World: x right, y down, z forward; the ground at y = 1.65.
                let world = DVec3::new(-7.5 + 0.5 * j as f64, 1.65, 4.0 + 0.6 * i as f64);
                v.push(r.transform_point(world));
            }
        }
        v
    }

    #[test]
    fn the_plane_of_tilted_ground_is_found_through_clutter() {
        let pitch = 0.02;
        let mut pts = ground_points(pitch);
        // A wall of clutter off the plane: a third of the points.
        for k in 0..400 {
            pts.push(DVec3::new(
                3.0,
                -1.0 + 0.005 * k as f64,
                10.0 + 0.02 * k as f64,
            ));
        }
        let (plane, on) =
            fit_ground(&pts, DVec3::NEG_Y, &GroundParams::DEFAULT, 1, "LiDAR").unwrap();
        assert_eq!(on.len(), 1200);
        let truth =
            Se3::from_euler_xyz(pitch, 0.0, 0.0, DVec3::ZERO).transform_vector(DVec3::NEG_Y);
        assert!(
            plane.normal.angle_between(truth) < 1e-9,
            "{:?}",
            plane.normal
        );
        assert!((plane.offset + 1.65).abs() < 1e-9, "{}", plane.offset);
    }

    #[test]
    fn flat_ground_seen_by_both_sensors_measures_the_estimates_tilt() {
        // A 480 x 160 camera 1.65 m above flat ground (camera frame: y = 1.65), its depth map
        // rendered exactly; the LiDAR 0.3 m behind and 0.1 m above it, axes x forward, z up.
        let cam = PinholeCamera::new(480, 160, 240.0, 240.0, 240.0, 60.0).unwrap();
        let truth = Se3::from_euler_xyz(
            -std::f64::consts::FRAC_PI_2,
            0.0,
            -std::f64::consts::FRAC_PI_2,
            DVec3::new(0.0, -0.1, -0.3),
        );
        let depth: Vec<f32> = (0..cam.width * cam.height)
            .map(|i| {
                let ray_y = ((i / cam.width) as f64 - cam.cy) / cam.fy;
                if ray_y > 1e-3 {
                    (1.65 / ray_y) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let lidar_from_cam = truth.inverse();
        let points: Vec<[f32; 4]> = (0..60)
            .flat_map(|i| (0..40).map(move |j| (i, j)))
            .map(|(i, j)| {
                let x = DVec3::new(-8.0 + 0.4 * j as f64, 1.65, 4.5 + 0.4 * i as f64);
                let q = lidar_from_cam.transform_point(x);
                [q.x as f32, q.y as f32, q.z as f32, 0.5]
            })
            .collect();
        // The estimate looks 0.5 deg too far down and sits 10 cm too high.
        let err = Se3::exp([0.0, -0.1, 0.0, -0.5f64.to_radians(), 0.0, 0.0]);
        let t = ground_tilt(
            &points,
            &depth,
            &cam,
            &(err * truth),
            &GroundParams::DEFAULT,
            3,
        )
        .unwrap();
        assert!(
            t.camera_normal.angle_between(DVec3::NEG_Y).to_degrees() < 0.02,
            "{:?}",
            t.camera_normal
        );
        let seen = truth.transform_vector(t.lidar_normal);
        assert!(
            seen.angle_between(DVec3::NEG_Y).to_degrees() < 1e-6,
            "{seen:?}"
        );
        // The residual is the estimate's tilt; the truth's is (nearly) none.
        let tilt = t.residual(&(err * truth)).0.length().asin().to_degrees();
        assert!((tilt - 0.5).abs() < 0.02, "{tilt}");
        assert!(t.residual(&truth).0.length().asin().to_degrees() < 0.02);
    }

    #[test]
    fn too_few_points_on_a_plane_is_a_typed_error() {
        let pts: Vec<DVec3> = (0..50).map(|k| DVec3::new(k as f64, 1.0, 5.0)).collect();
        assert_eq!(
            fit_ground(&pts, DVec3::NEG_Y, &GroundParams::DEFAULT, 1, "LiDAR"),
            Err(GroundError::InsufficientPoints {
                sensor: "LiDAR",
                required: 200,
                actual: 50
            })
        );
    }

    #[test]
    fn the_residual_vanishes_at_agreement_and_its_jacobian_matches_finite_differences() {
        let lidar_normal = DVec3::new(0.05, 0.02, 1.0).normalize();
        let truth = Se3::from_euler_xyz(-1.55, 0.01, -1.58, DVec3::new(0.0, -0.08, -0.27));
        let tilt = GroundTilt {
            lidar_normal,
            camera_normal: truth.transform_vector(lidar_normal),
        };
        assert!(tilt.residual(&truth).0.length() < 1e-12);
        let pose = Se3::exp([0.1, 0.0, 0.0, 0.01, -0.02, 0.005]) * truth;
        let (r0, j) = tilt.residual(&pose);
        for k in 0..6 {
            let mut d = [0.0; 6];
            d[k] = 1e-6;
            let (r1, _) = tilt.residual(&(Se3::exp(d) * pose));
            let fd = (r1 - r0) / 1e-6;
            for (row, v) in j.iter().zip(fd.to_array()) {
                assert!((row[k] - v).abs() < 1e-5, "column {k}: {} vs {v}", row[k]);
            }
        }
    }
}
