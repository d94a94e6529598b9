//! LiDAR scanning. Each firing column has its own time: the sensor pose comes from the
//! vehicle trajectory at that time and dynamic objects are sampled at that time, so a sweep
//! shows the motion distortion a real spinning LiDAR has. Noise and dropout draws come from a
//! hash of (seed, frame, ring, column): bit-identical output for any thread count.
use crate::rig::Rig;
use crate::scene::{RayHint, Scene};
use obvhs::ray::Ray;
use rayon::prelude::*;
use unicalib_core::hash::Rng;
use unicalib_core::measurement::{LidarPoint, LidarScan};
use unicalib_core::sensor::SpinningLidar;

/// Random stream ids, so that noise and dropout never share draws with other streams.
const STREAM_LIDAR: u64 = 0x4C49_4441_5200;

/// Columns per parallel task: enough for the beam hints to pay, few enough to balance 2+ cores
/// (an HDL-64E sweep has about 65 blocks).
pub(crate) const COLUMNS_PER_BLOCK: u32 = 32;

/// Casts one full sweep starting at `sweep_start`. `world_from_lidar(t)` gives the sensor pose.
pub fn scan_lidar<F>(
    scene: &Scene,
    lidar: &SpinningLidar,
    world_from_lidar: F,
    sweep_start: f64,
    seed: u64,
    frame: u64,
) -> LidarScan
where
    F: Fn(f64) -> unicalib_core::geometry::Se3 + Sync,
{
    let p = &lidar.params;
    let rings = lidar.rings();
    let (min_r, max_r) = (p.min_range as f32, p.max_range as f32);
    // Columns in fixed blocks, each walked in order by one thread with one hint per beam: a
    // beam's consecutive rays hit the same surfaces. Fixed blocks keep output thread-independent.
    let n_columns = lidar.columns();
    let blocks: Vec<Vec<LidarPoint>> = (0..n_columns.div_ceil(COLUMNS_PER_BLOCK))
        .into_par_iter()
        .map(|block| {
            let first = block * COLUMNS_PER_BLOCK;
            let mut hints = vec![RayHint::default(); rings];
            let mut out = Vec::with_capacity(COLUMNS_PER_BLOCK as usize * rings);
            for col in first..(first + COLUMNS_PER_BLOCK).min(n_columns) {
                let dt = lidar.column_time(col);
                let t = sweep_start + dt;
                let state = scene.state_at(t);
                let pose = world_from_lidar(t).to_affine_f32();
                let origin = pose.translation;
                for (ring, hint) in hints.iter_mut().enumerate() {
                    let d_local = lidar.generate_ray(ring, col);
                    let dir = pose.transform_vector3a(d_local);
                    let ray = Ray::new(origin, dir, 0.0, max_r);
                    let Some(hit) = scene
                        .closest_hit_hinted(&ray, &state, hint)
                        .filter(|h| h.t >= min_r)
                    else {
                        continue;
                    };
                    let mut rng = Rng::for_index(
                        seed ^ STREAM_LIDAR,
                        frame,
                        col as u64 * rings as u64 + ring as u64,
                    );
                    let cos_inc = -hit.normal.dot(dir);
                    let intensity = lidar.intensity(scene.lidar_reflectivity(&hit), cos_inc, hit.t);
                    if rng.uniform() < lidar.dropout_probability(intensity) {
                        continue;
                    }
                    let range = hit.t + (p.range_noise_sigma * rng.normal()) as f32;
                    if !(range > min_r && range < max_r) {
                        continue;
                    }
                    let q = d_local * range;
                    out.push(LidarPoint {
                        x: q.x,
                        y: q.y,
                        z: q.z,
                        intensity,
                        ring: ring as u16,
                        time: dt as f32,
                        instance: hit.instance_id,
                    });
                }
            }
            out
        })
        .collect();
    LidarScan {
        sweep_start,
        points: blocks.into_iter().flatten().collect(),
    }
}

/// The sweep of frame i for a rig.
pub fn scan_rig(scene: &Scene, rig: &Rig, frame: u32, seed: u64) -> LidarScan {
    scan_lidar(
        scene,
        &rig.lidar,
        |t| rig.world_from_lidar(scene, t),
        rig.sweep_start(frame),
        seed,
        frame as u64,
    )
}
