//! `unicalib bench render`: ray-casting throughput on a scene, printed as JSON.
use crate::render::camera::{area_depth, render_depth, AreaDepthParams};
use crate::render::{render_camera, scan_rig, CameraRenderOptions, Lighting};
use crate::rig_file::RigFile;
use crate::scene::{RayHint, PACKET};
use serde::Serialize;
use std::time::Instant;
use unicalib_core::timing::median;

#[derive(Debug, Serialize)]
pub struct RenderBench {
    pub scene: String,
    pub threads: usize,
    pub static_triangles: usize,
    pub dynamic_triangles: usize,
    pub dynamic_objects: usize,
    /// glTF parsing + BVH builds.
    pub scene_load_ms: f64,
    pub camera_width: u32,
    pub camera_height: u32,
    pub lidar: String,
    pub lidar_rays_per_sweep: u64,
    pub frames: u32,
    /// Closest-hit rays only (depth, no shading): the geometry figure comparable to Embree.
    pub camera_geometry_mrays_per_s: f64,
    /// Primary rays with shading and texturing but no shadow rays.
    pub camera_primary_mrays_per_s: f64,
    /// Full camera frames (primary + shadow rays + texturing), without the area depth.
    pub camera_shaded_frame_ms: f64,
    /// The area-averaged depth of a frame (sub-rays at the pixels beside depth jumps).
    pub area_depth_ms: f64,
    /// The sweep's rays from one pose against the scene at one time, closest hit only (no
    /// per-column motion, intensity, noise or dropout): the LiDAR figure comparable to Embree.
    pub lidar_geometry_mrays_per_s: f64,
    /// Full sweeps: per-column pose and scene state, intensity, noise, dropout.
    pub lidar_mrays_per_s: f64,
    pub lidar_sweep_ms: f64,
    /// Camera frame (shaded, area depth) + LiDAR sweep.
    pub frame_ms: f64,
    pub frames_per_s: f64,
}

pub fn bench_render(
    scene_path: &std::path::Path,
    config: &RigFile,
    frames: u32,
) -> anyhow::Result<RenderBench> {
    let t0 = Instant::now();
    let scene = crate::scene::load_gltf(scene_path)?;
    let build_ms = t0.elapsed().as_secs_f64() * 1e3;
    let rig = config.build_rig(&scene)?;
    let cam = &rig.camera;
    let no_shadow = Lighting {
        shadows: false,
        ..config.lighting.clone()
    };
    let (mut geom, mut prim, mut shaded, mut lidar, mut area, mut lidar_geom) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for f in 0..frames.max(1) {
        let t = rig.camera_time(f);
        let state = scene.state_at(t);
        let pose = rig.world_from_cam(&scene, t);
        let s = Instant::now();
        let _ = render_depth(&scene, cam, &pose, &state, 1000.0);
        geom.push(s.elapsed().as_secs_f64());
        let s = Instant::now();
        // Flat lighting without shadows: close to primary rays only.
        let _ = render_camera(
            &scene,
            cam,
            &pose,
            &state,
            &no_shadow,
            &CameraRenderOptions {
                area_depth_grid: 0,
                ..Default::default()
            },
            0,
        );
        prim.push(s.elapsed().as_secs_f64());
        let s = Instant::now();
        let frame = render_camera(
            &scene,
            cam,
            &pose,
            &state,
            &config.lighting,
            &CameraRenderOptions {
                area_depth_grid: 0,
                ..config.render
            },
            0,
        );
        shaded.push(s.elapsed().as_secs_f64());
        let s = Instant::now();
        let grid = config.render.area_depth_grid.max(1);
        let p = AreaDepthParams {
            grid,
            ..AreaDepthParams::DEFAULT
        };
        let max_depth = config.render.max_depth;
        let _ = area_depth(&scene, cam, &pose, &state, &frame.depth, max_depth, &p);
        area.push(s.elapsed().as_secs_f64());
        let s = Instant::now();
        let _ = scan_rig(&scene, &rig, f, config.seed);
        lidar.push(s.elapsed().as_secs_f64());
        let t = rig.sweep_start(f);
        let s = Instant::now();
        std::hint::black_box(lidar_geometry_hits(
            &scene,
            &rig.lidar,
            &rig.world_from_lidar(&scene, t),
            &scene.state_at(t),
        ));
        lidar_geom.push(s.elapsed().as_secs_f64());
    }
    let (p, sh, l, a) = (median(prim), median(shaded), median(lidar), median(area));
    let cam_rays = (cam.width * cam.height) as f64;
    let lidar_rays = rig.lidar.rings() as u64 * rig.lidar.columns() as u64;
    Ok(RenderBench {
        scene: scene_path.display().to_string(),
        threads: rayon::current_num_threads(),
        static_triangles: scene.static_triangle_count(),
        dynamic_triangles: scene.dynamic_triangle_count(),
        dynamic_objects: scene.instances.len(),
        scene_load_ms: build_ms,
        camera_width: cam.width,
        camera_height: cam.height,
        lidar: rig.lidar.params.name.clone(),
        lidar_rays_per_sweep: lidar_rays,
        frames: frames.max(1),
        camera_geometry_mrays_per_s: cam_rays / median(geom) / 1e6,
        camera_primary_mrays_per_s: cam_rays / p / 1e6,
        camera_shaded_frame_ms: sh * 1e3,
        area_depth_ms: a * 1e3,
        lidar_geometry_mrays_per_s: lidar_rays as f64 / median(lidar_geom) / 1e6,
        lidar_mrays_per_s: lidar_rays as f64 / l / 1e6,
        lidar_sweep_ms: l * 1e3,
        frame_ms: (sh + a + l) * 1e3,
        frames_per_s: 1.0 / (sh + a + l),
    })
}

/// Casts a sweep's rays from one pose, in the sweep's blocks, beams and packets with hints per
/// beam and lane (as `scan_lidar` walks them), and counts the hits.
fn lidar_geometry_hits(
    scene: &crate::scene::Scene,
    lidar: &unicalib_core::sensor::SpinningLidar,
    world_from_lidar: &unicalib_core::geometry::Se3,
    state: &crate::scene::SceneState,
) -> usize {
    use rayon::prelude::*;
    let pose = world_from_lidar.to_affine_f32();
    let max_range = lidar.params.max_range as f32;
    let columns = lidar.columns();
    let per_block = crate::render::lidar::COLUMNS_PER_BLOCK;
    (0..columns.div_ceil(per_block))
        .into_par_iter()
        .map(|block| {
            let mut hits = 0;
            let cols: Vec<u32> =
                (block * per_block..((block + 1) * per_block).min(columns)).collect();
            let states = [state; PACKET];
            // Ring by ring along the block, a packet of neighbouring columns at a time, as
            // `scan_lidar` casts.
            for ring in 0..lidar.rings() {
                let mut hints = [RayHint::default(); PACKET];
                for packet in cols.chunks(PACKET) {
                    let rays = std::array::from_fn(|k| {
                        let col = packet[k.min(packet.len() - 1)];
                        let dir = pose.transform_vector3a(lidar.generate_ray(ring, col));
                        obvhs::ray::Ray::new(pose.translation, dir, 0.0, max_range)
                    });
                    let found =
                        scene.closest_distance_packet(&rays, packet.len(), &states, &mut hints);
                    hits += found.iter().flatten().count();
                }
            }
            hits
        })
        .sum()
}

/// Per-stage pipeline timings at one resolution (single thread).
/// `unicalib bench gpu`: camera ground-truth depth on the GPU path against the CPU renderer,
/// the same frames and rays.
#[cfg(feature = "gpu")]
#[derive(Debug, Serialize)]
pub struct GpuBench {
    pub scene: String,
    pub adapter: String,
    pub camera_width: u32,
    pub camera_height: u32,
    pub frames: u32,
    /// Triangles uploaded per frame (the scene at that frame's time).
    pub triangles: usize,
    /// BVH build and upload per frame, ms (the moving objects move).
    pub gpu_upload_ms: f64,
    /// Ray upload, dispatch and readback per frame, ms.
    pub gpu_cast_ms: f64,
    pub gpu_mrays_per_s: f64,
    pub cpu_depth_ms: f64,
    pub cpu_mrays_per_s: f64,
    /// Pixels whose depths agree to 1e-3 (relative), over all frames.
    pub agreement: f64,
}

#[cfg(feature = "gpu")]
pub fn bench_gpu(
    scene_path: &std::path::Path,
    config: &RigFile,
    frames: u32,
) -> anyhow::Result<GpuBench> {
    use crate::render::gpu::{camera_rays, GpuRaycaster};
    let scene = crate::scene::load_gltf(scene_path)?;
    let rig = config.build_rig(&scene)?;
    let gpu = GpuRaycaster::new()?;
    let cam = &rig.camera;
    let (mut up, mut cast, mut cpu, mut agree, mut total, mut tris) = (0.0, 0.0, 0.0, 0, 0, 0);
    // One warm-up frame: the first dispatch compiles the shader for the adapter.
    for f in 0..=frames.max(1) {
        let t = rig.camera_time(f.saturating_sub(1));
        let (state, pose) = (scene.state_at(t), rig.world_from_cam(&scene, t));
        let s = Instant::now();
        let uploaded = gpu.upload(&scene.world_triangles(&state))?;
        let upload_s = s.elapsed().as_secs_f64();
        let rays = camera_rays(cam, &pose, 1000.0);
        let s = Instant::now();
        let g = gpu.cast(&uploaded, &rays)?;
        let cast_s = s.elapsed().as_secs_f64();
        let s = Instant::now();
        let c = render_depth(&scene, cam, &pose, &state, 1000.0);
        let cpu_s = s.elapsed().as_secs_f64();
        if f == 0 {
            continue;
        }
        up += upload_s;
        cast += cast_s;
        cpu += cpu_s;
        tris = uploaded.triangles;
        total += c.len();
        agree += c
            .iter()
            .zip(&g)
            .filter(|(a, b)| (*a - *b).abs() <= 1e-3 * a.max(1.0))
            .count();
    }
    let n = frames.max(1) as f64;
    let rays = (cam.width * cam.height) as f64;
    Ok(GpuBench {
        scene: scene_path.display().to_string(),
        adapter: gpu.adapter.clone(),
        camera_width: cam.width,
        camera_height: cam.height,
        frames: frames.max(1),
        triangles: tris,
        gpu_upload_ms: up / n * 1e3,
        gpu_cast_ms: cast / n * 1e3,
        gpu_mrays_per_s: rays * n / cast / 1e6,
        cpu_depth_ms: cpu / n * 1e3,
        cpu_mrays_per_s: rays * n / cpu / 1e6,
        agreement: agree as f64 / total.max(1) as f64,
    })
}

/// The frame `unicalib bench pipeline` times the classical pipeline on (frame 0 of a scene
/// under the default rig): the sweep's points (x, y, z, intensity), the camera, the true
/// extrinsic and the camera's ground-truth depth.
pub struct PipelineFrame {
    pub points: Vec<[f32; 4]>,
    pub camera: unicalib_core::sensor::PinholeCamera,
    pub cam_from_lidar: unicalib_core::geometry::Se3,
    pub gt_depth: Vec<f32>,
}

pub fn pipeline_frame(scene_path: &std::path::Path) -> anyhow::Result<PipelineFrame> {
    let scene = crate::scene::load_gltf(scene_path)?;
    let rig = RigFile::default().build_rig(&scene)?;
    let scan = scan_rig(&scene, &rig, 0, 0);
    let points = scan
        .points
        .iter()
        .map(|p| [p.x, p.y, p.z, p.intensity])
        .collect();
    let t = rig.camera_time(0);
    let gt_depth = render_depth(
        &scene,
        &rig.camera,
        &rig.world_from_cam(&scene, t),
        &scene.state_at(t),
        1000.0,
    );
    Ok(PipelineFrame {
        points,
        camera: rig.camera,
        cam_from_lidar: rig.cam_from_lidar,
        gt_depth,
    })
}
