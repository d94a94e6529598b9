//! Ground-truth consistency between a LiDAR sweep and a camera frame: does each LiDAR point,
//! projected with an extrinsic, land on a pixel whose depth is the point's depth? On a still
//! scene with the true extrinsic nearly every point agrees; the points that disagree are those
//! on (or hidden by) moving objects, and those seen by one sensor but hidden from the other by
//! parallax. This is the inconsistency UniCalib's reliability map and PWSF loss are built for.
use crate::geometry::Se3;
use crate::sensor::PinholeCamera;
use glam::DVec3;
use serde::Serialize;

#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ConsistencyReport {
    /// Points that project into the image onto a pixel with a surface.
    pub visible: usize,
    /// Visible points whose depth matches the surface reconstructed under them.
    pub agree: usize,
    /// Points within the edge tolerance of a depth discontinuity whose depth lies between the
    /// depths on either side of it (agreeing within one pixel of edge tolerance).
    pub edge: usize,
    /// Disagreeing points on a moving object or landing next to one in the camera's mask.
    pub disagree_dynamic: usize,
    /// Disagreeing points with static geometry on both sides (parallax occlusion, edges).
    pub disagree_static: usize,
}

impl ConsistencyReport {
    /// Fraction of visible points that agree, counting edge points as agreeing.
    pub fn agree_fraction(&self) -> f64 {
        (self.agree + self.edge) as f64 / self.visible.max(1) as f64
    }
}

/// Checks points (LiDAR frame) against a planar depth map and instance mask.
///
/// The depth map is sampled at pixel centres, while a point projects anywhere inside a pixel;
/// on a surface seen at a grazing angle (the road a few metres ahead) depth changes by several
/// centimetres from one pixel to the next. So the surface depth under the point is
/// reconstructed exactly where it is planar: inverse depth is affine in image coordinates on a
/// plane, and is extrapolated from a pixel centre with its one-sided finite differences. A
/// point agrees when such a reconstruction from some pixel within `edge_px` (plus the pixel's
/// own cell) matches its camera z within `tol_m`: at an edge the pixels on the point's own
/// side of it do. A point that is not reconstructed but whose depth lies within the depth range
/// of a neighbourhood that spans a discontinuity (over 2% depth change) is an `edge` point: it
/// sits on a silhouette the pixel grid cannot resolve. `point_instance[i]` is point i's object
/// id (0 = static).
/// A map whose size is not the camera's.
#[derive(Debug, thiserror::Error)]
#[error("the {what} holds {actual} values, the {width}x{height} camera's image {}", *width as usize * *height as usize)]
pub struct SizeMismatch {
    pub what: &'static str,
    pub actual: usize,
    pub width: u32,
    pub height: u32,
}

#[allow(clippy::too_many_arguments)]
pub fn depth_consistency(
    points: &[[f32; 4]],
    point_instance: &[u16],
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
    depth: &[f32],
    mask: &[u16],
    tol_m: f64,
    edge_px: i64,
) -> Result<ConsistencyReport, SizeMismatch> {
    let n = camera.width as usize * camera.height as usize;
    for (what, actual) in [("depth map", depth.len()), ("instance mask", mask.len())] {
        if actual != n {
            return Err(SizeMismatch {
                what,
                actual,
                width: camera.width,
                height: camera.height,
            });
        }
    }
    let (w, h) = (camera.width as i64, camera.height as i64);
    let mut r = ConsistencyReport::default();
    for (i, p) in points.iter().enumerate() {
        let pc = cam_from_lidar.transform_point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        let Some(uv) = camera.project(pc, 0.1) else {
            continue;
        };
        let Some((c, row)) = camera.pixel_of(uv) else {
            continue;
        };
        let idx = (row as i64 * w + c as i64) as usize;
        if depth[idx] <= 0.0 {
            continue;
        }
        r.visible += 1;
        let mut agree = false;
        let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
        let mut near_dynamic = point_instance.get(i).copied().unwrap_or(0) != 0;
        let inv = |x: i64, y: i64| -> Option<f64> {
            if x < 0 || y < 0 || x >= w || y >= h {
                return None;
            }
            let d = depth[(y * w + x) as usize];
            (d > 0.0).then(|| 1.0 / d as f64)
        };
        for dv in -edge_px..=edge_px {
            for du in -edge_px..=edge_px {
                let (x, y) = (c as i64 + du, row as i64 + dv);
                let Some(i0) = inv(x, y) else { continue };
                near_dynamic |= mask[(y * w + x) as usize] != 0;
                dmin = dmin.min(1.0 / i0);
                dmax = dmax.max(1.0 / i0);
                if agree {
                    continue;
                }
                // One-sided differences from either side; zero for surfaces one pixel wide.
                let gx = [
                    inv(x + 1, y).map(|v| v - i0),
                    inv(x - 1, y).map(|v| i0 - v),
                    Some(0.0),
                ];
                let gy = [
                    inv(x, y + 1).map(|v| v - i0),
                    inv(x, y - 1).map(|v| i0 - v),
                    Some(0.0),
                ];
                for gx in gx.iter().flatten() {
                    for gy in gy.iter().flatten() {
                        let pred = i0 + gx * (uv.x - x as f64) + gy * (uv.y - y as f64);
                        if pred > 0.0 && (1.0 / pred - pc.z).abs() <= tol_m {
                            agree = true;
                        }
                    }
                }
            }
        }
        let on_edge = dmax > 1.02 * dmin && pc.z >= dmin - tol_m && pc.z <= dmax + tol_m;
        if agree {
            r.agree += 1;
        } else if on_edge {
            r.edge += 1;
        } else if near_dynamic {
            r.disagree_dynamic += 1;
        } else {
            r.disagree_static += 1;
        }
    }
    Ok(r)
}

/// What moves in a frame's view, from its ground truth: of the LiDAR points that project into
/// the image (at least 0.1 m in front of the camera, under `cam_from_lidar`), the fraction on
/// moving objects (`point_instance[i] != 0`). `None` when no point lands in the image. The
/// evaluator reports it per sample, so calibration error can be read against how much of
/// what both sensors see is moving ([`moving_pixel_fraction`] is the camera's side).
pub fn moving_points_in_view(
    points: &[[f32; 4]],
    point_instance: &[u16],
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
) -> Option<f64> {
    let (mut moving, mut in_view) = (0usize, 0usize);
    for (i, p) in points.iter().enumerate() {
        let pc = cam_from_lidar.transform_point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        let Some(uv) = camera.project(pc, 0.1) else {
            continue;
        };
        if camera.pixel_of(uv).is_none() {
            continue;
        }
        in_view += 1;
        moving += usize::from(point_instance.get(i).is_some_and(|&id| id != 0));
    }
    (in_view > 0).then(|| moving as f64 / in_view as f64)
}

/// Fraction of an instance mask's pixels that show a moving object (id != 0); 0 for an empty
/// mask.
pub fn moving_pixel_fraction(mask: &[u16]) -> f64 {
    mask.iter().filter(|&&v| v != 0).count() as f64 / mask.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_points_count_only_what_lands_in_the_image() {
        let camera = PinholeCamera::new(100, 50, 50.0, 50.0, 49.5, 24.5).unwrap();
        // Camera looking along the LiDAR's x axis (z forward, x right, y down).
        let cam_from_lidar = Se3::from_row_major_3x4(&[
            0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0,
        ])
        .unwrap();
        let points = [
            [10.0, 0.0, 0.0, 0.5],  // ahead, in view, static
            [10.0, 1.0, 0.0, 0.5],  // ahead, in view, moving
            [10.0, -1.0, 0.0, 0.5], // ahead, in view, moving
            [-10.0, 0.0, 0.0, 0.5], // behind the camera, moving: not counted
            [10.0, 50.0, 0.0, 0.5], // far outside the image, moving: not counted
        ];
        let ids = [0, 3, 7, 3, 3];
        let f = moving_points_in_view(&points, &ids, &camera, &cam_from_lidar).unwrap();
        assert!((f - 2.0 / 3.0).abs() < 1e-12, "{f}");
        // Nothing in view: no fraction rather than 0 of 0.
        assert_eq!(
            moving_points_in_view(&points[3..], &ids[3..], &camera, &cam_from_lidar),
            None
        );
        assert_eq!(moving_pixel_fraction(&[0, 0, 4, 0]), 0.25);
        assert_eq!(moving_pixel_fraction(&[]), 0.0);
    }
}
