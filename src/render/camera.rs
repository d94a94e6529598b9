//! Camera rendering: RGB (base colour x sun + sky, with shadow rays), planar depth and an
//! instance mask, one image row per parallel task. The primary ray of every pixel goes
//! through its centre; extra anti-aliasing samples are jittered by a hash of (seed, pixel,
//! sample), so the output is bit-identical whatever the thread count.
use crate::geometry::Se3;
use crate::hash::Rng;
use crate::scene::material::linear_to_srgb8;
use crate::scene::{RayHint, Scene, SceneState};
use crate::sensor::PinholeCamera;
use glam::{Vec3, Vec3A};
use obvhs::ray::Ray;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Sun and sky lighting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lighting {
    /// Sun azimuth in the world frame, degrees from +x towards +y.
    pub sun_azimuth_deg: f64,
    /// Sun elevation above the horizon, degrees.
    pub sun_elevation_deg: f64,
    /// Linear sun irradiance colour.
    pub sun_color: [f32; 3],
    /// Linear sky colour at the zenith (ambient light and background).
    pub sky_color: [f32; 3],
    /// Cast shadow rays towards the sun.
    pub shadows: bool,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            sun_azimuth_deg: 135.0,
            sun_elevation_deg: 40.0,
            sun_color: [1.0, 0.95, 0.85],
            sky_color: [0.35, 0.5, 0.75],
            shadows: true,
        }
    }
}

impl Lighting {
    pub fn sun_direction(&self) -> Vec3A {
        let (az, el) = (
            self.sun_azimuth_deg.to_radians(),
            self.sun_elevation_deg.to_radians(),
        );
        Vec3A::new(
            (el.cos() * az.cos()) as f32,
            (el.cos() * az.sin()) as f32,
            el.sin() as f32,
        )
    }
}

/// Rendering options.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraRenderOptions {
    /// Colour samples per pixel (1 = centre only). Depth and mask always use the centre ray.
    pub samples_per_pixel: u32,
    /// Rays hitting nothing within this distance are sky (depth 0).
    pub max_depth: f32,
}

impl Default for CameraRenderOptions {
    fn default() -> Self {
        CameraRenderOptions {
            samples_per_pixel: 1,
            max_depth: 1000.0,
        }
    }
}

/// One rendered camera frame. Row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraFrame {
    pub width: u32,
    pub height: u32,
    /// sRGB, 8 bits per channel.
    pub rgb: Vec<[u8; 3]>,
    /// Planar depth (camera z) in metres; 0 where the ray hit nothing (sky).
    pub depth: Vec<f32>,
    /// Instance id of the visible surface; 0 for static geometry and sky.
    pub instance: Vec<u16>,
}

impl CameraFrame {
    pub fn depth_at(&self, col: u32, row: u32) -> f32 {
        self.depth[(row * self.width + col) as usize]
    }
    pub fn instance_at(&self, col: u32, row: u32) -> u16 {
        self.instance[(row * self.width + col) as usize]
    }
}

/// Renders the scene from a camera pose at one scene state (global shutter).
pub fn render_camera(
    scene: &Scene,
    camera: &PinholeCamera,
    world_from_cam: &Se3,
    state: &SceneState,
    lighting: &Lighting,
    options: &CameraRenderOptions,
    seed: u64,
) -> CameraFrame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let pose = world_from_cam.to_affine_f32();
    let origin = pose.translation;
    let sun = lighting.sun_direction();
    let spp = options.samples_per_pixel.max(1);
    let mut rgb = vec![[0u8; 3]; w * h];
    let mut depth = vec![0f32; w * h];
    let mut instance = vec![0u16; w * h];
    rgb.par_chunks_mut(w)
        .zip(depth.par_chunks_mut(w))
        .zip(instance.par_chunks_mut(w))
        .enumerate()
        .for_each(|(row, ((rgb_row, depth_row), inst_row))| {
            // Walked left to right by one thread: neighbours share surfaces and occluders.
            let (mut primary_hint, mut shadow_hint) = (RayHint::default(), RayHint::default());
            for col in 0..w {
                let pixel = (row * w + col) as u64;
                let mut color = Vec3::ZERO;
                for s in 0..spp {
                    let (du, dv) = if s == 0 {
                        (0.0, 0.0)
                    } else {
                        let mut r = Rng::for_index(seed, s as u64, pixel);
                        (r.uniform() - 0.5, r.uniform() - 0.5)
                    };
                    let d_cam = camera.generate_ray(col as f64 + du, row as f64 + dv);
                    let dir = pose.transform_vector3a(d_cam);
                    let ray = Ray::new(origin, dir, 0.0, options.max_depth);
                    match scene.closest_hit_hinted(&ray, state, &mut primary_hint) {
                        Some(hit) => {
                            if s == 0 {
                                depth_row[col] = hit.t; // direction has camera z = 1
                                inst_row[col] = hit.instance_id;
                            }
                            color +=
                                shade(scene, state, &hit, &ray, sun, lighting, &mut shadow_hint);
                        }
                        None => color += sky(dir, lighting),
                    }
                }
                let c = color / spp as f32;
                rgb_row[col] = [
                    linear_to_srgb8(c.x),
                    linear_to_srgb8(c.y),
                    linear_to_srgb8(c.z),
                ];
            }
        });
    CameraFrame {
        width: camera.width,
        height: camera.height,
        rgb,
        depth,
        instance,
    }
}

/// Planar depth only (no shading, no shadow rays): the geometry pass, e.g. for benchmarks
/// against geometry-only ray casters.
pub fn render_depth(
    scene: &Scene,
    camera: &PinholeCamera,
    world_from_cam: &Se3,
    state: &SceneState,
    max_depth: f32,
) -> Vec<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let pose = world_from_cam.to_affine_f32();
    let origin = pose.translation;
    let mut depth = vec![0f32; w * h];
    depth.par_chunks_mut(w).enumerate().for_each(|(row, out)| {
        let mut hint = RayHint::default();
        for (col, d) in out.iter_mut().enumerate() {
            let dir = pose.transform_vector3a(camera.generate_ray(col as f64, row as f64));
            let ray = Ray::new(origin, dir, 0.0, max_depth);
            if let Some(hit) = scene.closest_hit_hinted(&ray, state, &mut hint) {
                *d = hit.t;
            }
        }
    });
    depth
}

fn shade(
    scene: &Scene,
    state: &SceneState,
    hit: &crate::scene::Hit,
    ray: &Ray,
    sun: Vec3A,
    lighting: &Lighting,
    shadow_hint: &mut RayHint,
) -> Vec3 {
    let albedo = scene.albedo(hit);
    let n = hit.normal;
    let sky = Vec3::from(lighting.sky_color);
    // Hemispherical sky light: full from above, a third from the horizon down.
    let ambient = sky * (0.55 + 0.45 * n.z.max(-0.5));
    let cos_sun = n.dot(sun);
    let mut direct = 0.0;
    if cos_sun > 0.0 {
        direct = cos_sun;
        if lighting.shadows {
            // Offset along the normal, scaled by distance, to avoid self-shadowing.
            let eps = 1e-3 * (1.0 + hit.t * ray.direction.length());
            let shadow = Ray::new(hit.position + n * eps, sun, 0.0, 1e4);
            if scene.occluded_hinted(&shadow, state, shadow_hint) {
                direct = 0.0;
            }
        }
    }
    albedo * (ambient + Vec3::from(lighting.sun_color) * direct)
}

fn sky(dir: Vec3A, lighting: &Lighting) -> Vec3 {
    let up = (dir.normalize().z).clamp(-1.0, 1.0);
    let zenith = Vec3::from(lighting.sky_color);
    let horizon = Vec3::new(0.75, 0.8, 0.85);
    if up < 0.0 {
        horizon * 0.5
    } else {
        horizon.lerp(zenith, up.sqrt())
    }
}
