//! Ground-truth depth flow and the geometric augmentations (crop, flip) that keep it exact.
//!
//! With `T_init = dT^-1 T_gt`, LiDAR points are first moved into the initial camera frame
//! (`X = T_init p`). A point's pixel under the initial extrinsic is `pi(X)`; under the true one
//! it is `pi(dT X)`. The flow at the pixel the point wins is `pi(dT X) - pi(X)`.
use crate::depth::projection::{project_to_sparse_depth, SparseDepth, NO_POINT};
use glam::{DVec2, DVec3};
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

/// Sparse depth under the initial extrinsic and the ground-truth flow at its pixels.
#[derive(Clone, Debug)]
pub struct FlowSample {
    pub sparse: SparseDepth,
    /// Every LiDAR point in the initial camera frame (`X = T_init p`).
    pub points_init: Vec<DVec3>,
    /// Flow (du, dv) per pixel; meaningful where `valid`.
    pub flow: Vec<[f32; 2]>,
    /// Pixels with a LiDAR point whose true projection is in front of the camera.
    pub valid: Vec<bool>,
    /// Exact sub-pixel projection of each valid pixel's point under the initial extrinsic.
    pub uv_init: Vec<DVec2>,
}

impl FlowSample {
    pub fn valid_count(&self) -> usize {
        self.valid.iter().filter(|&&v| v).count()
    }
}

/// Ground-truth flow for LiDAR-frame points, the true extrinsic and a perturbation dT.
pub fn ground_truth_flow(
    points: &[[f32; 4]],
    camera: &PinholeCamera,
    cam_from_lidar_gt: &Se3,
    delta: &Se3,
) -> FlowSample {
    let t_init = delta.inverse() * *cam_from_lidar_gt;
    let sparse = project_to_sparse_depth(points, camera, &t_init, 0.1);
    let points_init: Vec<DVec3> = points
        .iter()
        .map(|p| t_init.transform_point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
        .collect();
    let n = sparse.index.len();
    let mut flow = vec![[0.0f32; 2]; n];
    let mut valid = vec![false; n];
    let mut uv_init = vec![DVec2::ZERO; n];
    for (k, &i) in sparse.index.iter().enumerate() {
        if i == NO_POINT {
            continue;
        }
        let x = points_init[i as usize];
        let (Some(a), Some(b)) = (
            camera.project(x, 0.1),
            camera.project(delta.transform_point(x), 0.1),
        ) else {
            continue;
        };
        flow[k] = [(b.x - a.x) as f32, (b.y - a.y) as f32];
        valid[k] = true;
        uv_init[k] = a;
    }
    FlowSample {
        sparse,
        points_init,
        flow,
        valid,
        uv_init,
    }
}

/// Intrinsics after cropping the window starting at (x0, y0) to width x height.
pub fn crop_camera(
    cam: &PinholeCamera,
    x0: u32,
    y0: u32,
    width: u32,
    height: u32,
) -> PinholeCamera {
    PinholeCamera {
        width,
        height,
        cx: cam.cx - x0 as f64,
        cy: cam.cy - y0 as f64,
        ..*cam
    }
}

/// Intrinsics after a horizontal flip (u -> W - 1 - u with pixel centres at integers); the
/// flipped image is that of a mirrored world (x -> -x in the camera frame).
pub fn flip_camera(cam: &PinholeCamera) -> PinholeCamera {
    PinholeCamera {
        cx: (cam.width - 1) as f64 - cam.cx,
        ..*cam
    }
}

/// Crops a row-major map.
pub fn crop_map<T: Copy>(data: &[T], width: u32, x0: u32, y0: u32, w: u32, h: u32) -> Vec<T> {
    let mut out = Vec::with_capacity((w * h) as usize);
    for r in y0..y0 + h {
        let start = (r * width + x0) as usize;
        out.extend_from_slice(&data[start..start + w as usize]);
    }
    out
}

/// Flips a row-major map left to right.
pub fn flip_map<T: Copy>(data: &[T], width: u32) -> Vec<T> {
    let mut out = data.to_vec();
    for row in out.chunks_mut(width as usize) {
        row.reverse();
    }
    out
}

/// Flips a flow map: the pixels move and the horizontal component changes sign.
pub fn flip_flow(flow: &[[f32; 2]], width: u32) -> Vec<[f32; 2]> {
    flip_map(flow, width)
        .into_iter()
        .map(|[u, v]| [-u, v])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use unicalib_core::hash::Rng;

    fn cloud(rng: &mut Rng) -> Vec<[f32; 4]> {
        (0..3000)
            .map(|_| {
                [
                    rng.range(3.0, 60.0) as f32,
                    rng.range(-20.0, 20.0) as f32,
                    rng.range(-1.7, 3.0) as f32,
                    0.5,
                ]
            })
            .collect()
    }

    #[test]
    fn flow_moves_init_pixels_onto_true_pixels() {
        let (cam, gt) = unicalib_core::sensor::kitti_00::kitti_00_camera();
        let mut rng = Rng::new(8);
        let pts = cloud(&mut rng);
        let delta = crate::perturb::PerturbRange::EXP2.sample(&mut rng).to_se3();
        let s = ground_truth_flow(&pts, &cam, &gt, &delta);
        assert!(s.valid_count() > 200);
        for k in 0..s.valid.len() {
            if !s.valid[k] {
                continue;
            }
            let i = s.sparse.index[k] as usize;
            let p = pts[i];
            let truth = cam
                .project(
                    gt.transform_point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)),
                    0.1,
                )
                .unwrap();
            let moved = s.uv_init[k] + DVec2::new(s.flow[k][0] as f64, s.flow[k][1] as f64);
            assert!((moved - truth).length() < 1e-3, "{moved} vs {truth}");
        }
    }

    #[test]
    fn crop_and_flip_keep_projection_consistent() {
        let (cam, gt) = unicalib_core::sensor::kitti_00::kitti_00_camera();
        let mut rng = Rng::new(3);
        let pts = cloud(&mut rng);
        let full = project_to_sparse_depth(&pts, &cam, &gt, 0.1);
        // Crop: projecting with cropped intrinsics = cropping the projection.
        let (x0, y0, w, h) = (140u32, 40u32, 960u32, 320u32);
        let c = crop_camera(&cam, x0, y0, w, h);
        let cropped = project_to_sparse_depth(&pts, &c, &gt, 0.1);
        assert_eq!(
            cropped.depth,
            crop_map(&full.depth, cam.width, x0, y0, w, h)
        );
        // Flip: projecting the mirrored cloud with flipped intrinsics = flipping the map.
        let mirror = Se3::new(glam::DQuat::IDENTITY, DVec3::ZERO);
        let pts_cam: Vec<[f32; 4]> = pts
            .iter()
            .map(|p| {
                let q = gt.transform_point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                [-q.x as f32, q.y as f32, q.z as f32, p[3]]
            })
            .collect();
        let f = flip_camera(&c);
        let flipped = project_to_sparse_depth(&pts_cam, &f, &mirror, 0.1);
        let expect = flip_map(
            &project_to_sparse_depth(
                &pts_cam
                    .iter()
                    .map(|p| [-p[0], p[1], p[2], p[3]])
                    .collect::<Vec<_>>(),
                &c,
                &mirror,
                0.1,
            )
            .depth,
            w,
        );
        let same = flipped
            .depth
            .iter()
            .zip(&expect)
            .filter(|(a, b)| a == b)
            .count();
        assert!(
            same as f64 >= 0.999 * expect.len() as f64,
            "{same} of {}",
            expect.len()
        );
        assert_eq!(
            flip_flow(&[[1.0, 2.0], [3.0, 4.0]], 2),
            vec![[-3.0, 4.0], [-1.0, 2.0]]
        );
    }
}
