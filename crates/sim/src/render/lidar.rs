//! LiDAR scanning. Each firing column has its own time: the sensor pose comes from the
//! vehicle trajectory at that time and dynamic objects are sampled at that time, so a sweep
//! shows the motion distortion a real spinning LiDAR has. Noise and dropout draws come from a
//! hash of (seed, frame, ring, column): bit-identical output for any thread count.
use crate::rig::{EgoBody, Rig};
use crate::scene::{RayHint, Scene, PACKET};
use obvhs::ray::Ray;
use rayon::prelude::*;
use unicalib_core::geometry::Se3;
use unicalib_core::hash::Rng;
use unicalib_core::measurement::{LidarPoint, LidarScan};
use unicalib_core::sensor::SpinningLidar;

/// Random stream ids, so that noise and dropout never share draws with other streams.
const STREAM_LIDAR: u64 = 0x4C49_4441_5200;
const STREAM_JITTER: u64 = 0x4C49_4441_5201;

/// Columns per parallel task: enough for the beam hints to pay, few enough to balance 2+ cores
/// (an HDL-64E sweep has about 65 blocks).
pub(crate) const COLUMNS_PER_BLOCK: u32 = 32;

/// Casts one full sweep starting at `sweep_start`. `world_from_lidar(t)` gives the sensor pose;
/// `ego` is the vehicle's body with `vehicle_from_lidar`, when the rig has one.
pub fn scan_lidar<F>(
    scene: &Scene,
    lidar: &SpinningLidar,
    world_from_lidar: F,
    ego: Option<(&EgoBody, Se3)>,
    sweep_start: f64,
    seed: u64,
    frame: u64,
) -> LidarScan
where
    F: Fn(f64) -> Se3 + Sync,
{
    let p = &lidar.params;
    let rings = lidar.rings();
    let (min_r, max_r) = (p.min_range as f32, p.max_range as f32);
    let jitter_sigma = p.azimuth_jitter_deg.to_radians();
    let shadow = ego.map(|(body, vehicle_from_lidar)| body.for_rays(&vehicle_from_lidar));
    // Columns in fixed blocks, each cast by one thread, ring by ring along the block in
    // packets of neighbouring columns (`Scene::closest_hit_packet`: a node fetched once for
    // the packet) with hints per beam and lane: a beam's consecutive rays hit the same
    // surfaces, and rays neighbouring in azimuth walk the same part of the tree, which stays
    // in cache (the tree of a large scene does not). The points come out column by column, as
    // the sensor fires them. Fixed blocks keep output thread-independent.
    let n_columns = lidar.columns();
    let blocks: Vec<Vec<LidarPoint>> = (0..n_columns.div_ceil(COLUMNS_PER_BLOCK))
        .into_par_iter()
        .map(|block| {
            let first = block * COLUMNS_PER_BLOCK;
            // Each column's time, scene state, sensor pose and azimuth jitter.
            let columns: Vec<_> = (first..(first + COLUMNS_PER_BLOCK).min(n_columns))
                .map(|col| {
                    let dt = lidar.column_time(col);
                    let t = sweep_start + dt;
                    let jitter = if jitter_sigma > 0.0 {
                        let a = jitter_sigma
                            * Rng::for_index(seed ^ STREAM_JITTER, frame, col as u64).normal();
                        (a.cos() as f32, a.sin() as f32)
                    } else {
                        (1.0, 0.0)
                    };
                    let pose = world_from_lidar(t).to_affine_f32();
                    (col, dt, scene.state_at(t), pose, jitter)
                })
                .collect();
            let mut slots = vec![None; columns.len() * rings];
            for ring in 0..rings {
                let mut hints = [RayHint::default(); PACKET];
                for (p_index, packet) in columns.chunks(PACKET).enumerate() {
                    let lanes = packet.len();
                    let lane = |k: usize| &packet[k.min(lanes - 1)];
                    // Each lane's firing in the sensor frame, and where the ego body stops it.
                    let firings: [_; PACKET] = std::array::from_fn(|k| {
                        let (col, _, _, _, jitter) = lane(k);
                        let (o_local, d_local) = lidar.firing(ring, *col, *jitter);
                        let body_t = shadow.as_ref().and_then(|b| {
                            b.hit(o_local, d_local, max_r).map(|t| (t, b.return_prob))
                        });
                        (o_local, d_local, body_t)
                    });
                    let rays: [Ray; PACKET] = std::array::from_fn(|k| {
                        let (o_local, d_local, body_t) = firings[k];
                        let pose = &lane(k).3;
                        Ray::new(
                            pose.transform_point3a(o_local),
                            pose.transform_vector3a(d_local),
                            0.0,
                            body_t.map_or(max_r, |b| b.0),
                        )
                    });
                    let states: [_; PACKET] = std::array::from_fn(|k| &lane(k).2);
                    let hits = scene.closest_hit_packet(&rays, lanes, &states, &mut hints);
                    for (k, hit) in hits.into_iter().enumerate().take(lanes) {
                        let i = p_index * PACKET + k;
                        let (col, dt, ..) = &packet[k];
                        let (o_local, d_local, body_t) = firings[k];
                        let dir = rays[k].direction;
                        let mut rng = Rng::for_index(
                            seed ^ STREAM_LIDAR,
                            frame,
                            *col as u64 * rings as u64 + ring as u64,
                        );
                        let (range_true, signal, instance) = match hit {
                            Some(hit) => {
                                if hit.t < min_r {
                                    continue;
                                }
                                let cos_inc = -hit.normal.dot(dir);
                                let signal =
                                    lidar.signal(scene.lidar_reflectivity(&hit), cos_inc, hit.t);
                                if rng.uniform() < lidar.dropout_probability(signal) {
                                    continue;
                                }
                                (hit.t, signal, hit.instance_id)
                            }
                            None => match body_t {
                                // A ray that reaches the body returns off it now and then.
                                Some((t_body, prob)) if t_body >= min_r && rng.uniform() < prob => {
                                    (t_body, lidar.signal(0.5, 0.5, t_body), 0)
                                }
                                _ => continue,
                            },
                        };
                        let range = range_true + (p.range_noise_sigma * rng.normal()) as f32;
                        // Drawn after the range noise, so the other draws stay what they are.
                        let speckle = if p.intensity_noise > 0.0 {
                            (1.0 + p.intensity_noise as f32 * rng.normal_fast()).max(0.0)
                        } else {
                            1.0
                        };
                        let intensity = lidar.reported_intensity(signal * speckle);
                        if !(range > min_r && range < max_r) {
                            continue;
                        }
                        let q = o_local + d_local * range;
                        slots[i * rings + ring] = Some(LidarPoint {
                            x: q.x,
                            y: q.y,
                            z: q.z,
                            intensity,
                            ring: ring as u16,
                            time: *dt as f32,
                            instance,
                        });
                    }
                }
            }
            slots.into_iter().flatten().collect()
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
        rig.ego_body.as_ref().map(|b| (b, rig.vehicle_from_lidar)),
        rig.sweep_start(frame),
        seed,
        frame as u64,
    )
}
