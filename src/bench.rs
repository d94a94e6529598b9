//! `unicalib bench render`: ray-casting throughput on a scene, printed as JSON.
use crate::config::RigConfig;
use crate::render::camera::render_depth;
use crate::render::{render_camera, scan_rig, CameraRenderOptions, Lighting};
use serde::Serialize;
use std::time::Instant;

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
    /// Full camera frames (primary + shadow rays + texturing).
    pub camera_shaded_frame_ms: f64,
    pub lidar_mrays_per_s: f64,
    pub lidar_sweep_ms: f64,
    /// Camera frame (shaded) + LiDAR sweep.
    pub frame_ms: f64,
    pub frames_per_s: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

pub fn bench_render(
    scene_path: &std::path::Path,
    config: &RigConfig,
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
    let (mut geom, mut prim, mut shaded, mut lidar) = (vec![], vec![], vec![], vec![]);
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
            &CameraRenderOptions::default(),
            0,
        );
        prim.push(s.elapsed().as_secs_f64());
        let s = Instant::now();
        let _ = render_camera(
            &scene,
            cam,
            &pose,
            &state,
            &config.lighting,
            &config.render,
            0,
        );
        shaded.push(s.elapsed().as_secs_f64());
        let s = Instant::now();
        let _ = scan_rig(&scene, &rig, f, config.seed);
        lidar.push(s.elapsed().as_secs_f64());
    }
    let (p, sh, l) = (median(prim), median(shaded), median(lidar));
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
        lidar_mrays_per_s: lidar_rays as f64 / l / 1e6,
        lidar_sweep_ms: l * 1e3,
        frame_ms: (sh + l) * 1e3,
        frames_per_s: 1.0 / (sh + l),
    })
}
