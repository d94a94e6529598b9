//! `unicalib bench pipeline`: per-stage milliseconds of the classical pipeline (projection,
//! depth completion, PnP + RANSAC) and the completion's accuracy, printed as JSON.
use crate::depth::completion::{
    fill_in_fast, fill_in_multiscale, Blur, DepthImage, FastOptions, MultiscaleOptions,
};
use crate::depth::projection::project_to_sparse_depth;
use crate::flow::{crop_camera, crop_map, ground_truth_flow};
use crate::oracle::{correspondences, oracle_flow, OracleNoise};
use crate::pnp::PnpError;
use crate::pnp::{solve_pnp_ransac, PnpParams};
use serde::Serialize;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;
use unicalib_core::timing::time_ms;

/// Why a pipeline benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("the pipeline benchmark needs a camera of at least 960x320, not {width}x{height}")]
    CameraTooSmall { width: u32, height: u32 },
    #[error("thread pool: {0}")]
    ThreadPool(String),
    #[error(transparent)]
    Pnp(PnpError),
}

#[derive(Debug, Serialize)]
pub struct PipelineBench {
    pub resolution: String,
    pub lidar_points: usize,
    pub valid_pixels: usize,
    pub projection_ms: f64,
    /// IP-Basic fill_in_fast as the UniCalib authors use it (no extrapolation, no blur).
    pub completion_fast_ms: f64,
    /// fill_in_fast as timed in IP-Basic's paper (extrapolation, Gaussian blur).
    pub completion_fast_timed_ms: f64,
    /// fill_in_fast with IP-Basic's default bilateral blur.
    pub completion_fast_bilateral_ms: f64,
    pub completion_multiscale_ms: f64,
    /// Accuracy of the authors' variant against the simulator's GT depth, on pixels with both.
    pub completion_rmse_m: f64,
    pub completion_mae_m: f64,
    pub completion_coverage: f64,
    pub pnp_ms: f64,
    pub pnp_correspondences: usize,
    pub pnp_error_cm: f64,
    pub pnp_error_deg: f64,
}

/// Benchmarks projection, completion and PnP on one frame at KITTI size and at the paper's
/// 960x320 crop: `points` (x, y, z, intensity) in the LiDAR frame, the full-size `camera`, the
/// true `cam_from_lidar` and the camera's ground-truth depth `gt_depth` (for the completion's
/// accuracy). Runs on one thread.
pub fn bench_pipeline(
    points: &[[f32; 4]],
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
    gt_depth: &[f32],
    reps: usize,
) -> Result<Vec<PipelineBench>, BenchError> {
    let full = *camera;
    if full.width < 960 || full.height < 320 {
        return Err(BenchError::CameraTooSmall {
            width: full.width,
            height: full.height,
        });
    }
    let (x0, y0) = ((full.width - 960) / 2, full.height - 320);
    let cases = [
        ("1241x376", full, gt_depth.to_vec()),
        (
            "960x320",
            crop_camera(&full, x0, y0, 960, 320),
            crop_map(gt_depth, full.width, x0, y0, 960, 320),
        ),
    ];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| BenchError::ThreadPool(e.to_string()))?;
    pool.install(|| {
        let mut out = vec![];
        for (name, cam, gt) in cases {
            let (w, h) = (cam.width as usize, cam.height as usize);
            let (projection_ms, sparse) = time_ms(reps, || {
                project_to_sparse_depth(points, &cam, cam_from_lidar, 0.1)
            });
            let img = DepthImage::new(w, h, sparse.depth.clone());
            let (fast_ms, dense) = time_ms(reps, || fill_in_fast(&img, &FastOptions::unicalib()));
            let (timed_ms, _) =
                time_ms(reps, || fill_in_fast(&img, &FastOptions::ip_basic_timed()));
            let (bil_ms, _) = time_ms(reps.min(5), || {
                fill_in_fast(
                    &img,
                    &FastOptions {
                        blur: Blur::Bilateral,
                        ..FastOptions::unicalib()
                    },
                )
            });
            let (ms_ms, _) = time_ms(reps.min(5), || {
                fill_in_multiscale(&img, &MultiscaleOptions::default())
            });
            let (mut se, mut ae, mut n, mut gt_n) = (0.0f64, 0.0f64, 0usize, 0usize);
            for (d, g) in dense.data.iter().zip(&gt) {
                if *g > 0.0 {
                    gt_n += 1;
                    if *d > 0.0 {
                        let e = (*d - *g) as f64;
                        se += e * e;
                        ae += e.abs();
                        n += 1;
                    }
                }
            }
            let delta = crate::perturb::PerturbRange::EXP1.test_list(5, 1)[0].to_se3();
            let sample = ground_truth_flow(points, &cam, cam_from_lidar, &delta);
            let flow = oracle_flow(
                &sample,
                &OracleNoise {
                    noise_px: 0.5,
                    outlier_fraction: 0.2,
                    ..OracleNoise::default()
                },
                0,
            );
            let corr = correspondences(&sample, &flow, None);
            let (pnp_ms, r) = time_ms(reps, || {
                solve_pnp_ransac(&corr, &cam, &PnpParams::default())
            });
            let e = crate::metrics::calib_error(&delta, &r.map_err(BenchError::Pnp)?.pose);
            out.push(PipelineBench {
                resolution: name.into(),
                lidar_points: points.len(),
                valid_pixels: sparse.valid_count(),
                projection_ms,
                completion_fast_ms: fast_ms,
                completion_fast_timed_ms: timed_ms,
                completion_fast_bilateral_ms: bil_ms,
                completion_multiscale_ms: ms_ms,
                completion_rmse_m: (se / n.max(1) as f64).sqrt(),
                completion_mae_m: ae / n.max(1) as f64,
                completion_coverage: n as f64 / gt_n.max(1) as f64,
                pnp_ms,
                pnp_correspondences: corr.len(),
                pnp_error_cm: e.trans_mean_cm,
                pnp_error_deg: e.rot_mean_deg,
            });
        }
        Ok(out)
    })
}
