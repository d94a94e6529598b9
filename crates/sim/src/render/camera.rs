//! Camera rendering: RGB (base colour x sun + sky, with shadow rays), planar depth and an
//! instance mask, one image row per parallel task, its primary rays cast in packets of
//! neighbouring pixels. The primary ray of every pixel goes through its centre; extra
//! anti-aliasing samples are jittered by a hash of (seed, pixel, sample), so the output is
//! bit-identical whatever the thread count.
use crate::render::imaging::{corner_r2, Imaging};
use crate::scene::material::linear_to_srgb8;
use crate::scene::{RayHint, Scene, SceneState, PACKET};
use glam::{Vec3, Vec3A};
use obvhs::ray::Ray;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unicalib_core::geometry::Se3;
use unicalib_core::hash::Rng;
use unicalib_core::measurement::CameraImage;
use unicalib_core::sensor::PinholeCamera;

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
    /// Sub-rays per pixel side of the area-averaged depth (`area_depth`,
    /// [`CameraImage::depth_area`]); 0: none.
    pub area_depth_grid: u32,
    /// The image sensor (exposure, saturation, vignetting, noise); `[render.imaging]` in a
    /// rig file.
    pub imaging: Imaging,
    /// How long the shutter stays open around the camera time, seconds (0: an instant). With
    /// it, the colour samples spread over the exposure along the rig's own motion (motion
    /// blur from the ego motion; the scene's state is the camera time's), so it needs
    /// `samples_per_pixel` of at least 2; depth and mask stay the camera time's.
    #[serde(skip_serializing_if = "is_zero")]
    pub exposure_time_s: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Default for CameraRenderOptions {
    fn default() -> Self {
        CameraRenderOptions {
            samples_per_pixel: 1,
            max_depth: 1000.0,
            area_depth_grid: AreaDepthParams::DEFAULT.grid,
            imaging: Imaging::default(),
            exposure_time_s: 0.0,
        }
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
) -> CameraImage {
    let still = [*world_from_cam; 2];
    render_camera_moving(scene, camera, &still, state, lighting, options, seed)
}

/// The pose of colour sample `s` of `spp` during an exposure from pose `exposure[0]` to
/// `exposure[1]`: sample 0 (whose ray also gives depth and mask) at the middle, the others
/// evenly over the whole exposure.
fn sample_pose(exposure: &[Se3; 2], s: u32, spp: u32) -> glam::Affine3A {
    let f = match (s, spp) {
        (0, _) | (_, 1) => 0.5,
        _ => (s as f64 - 0.5) / (spp - 1) as f64,
    };
    exposure_pose(exposure, f).to_affine_f32()
}

/// The pose at fraction `f` of an exposure (exactly the pose itself for a camera at rest).
fn exposure_pose(exposure: &[Se3; 2], f: f64) -> Se3 {
    let (a, b) = (&exposure[0], &exposure[1]);
    if a == b {
        return *a;
    }
    Se3 {
        rotation: a.rotation.slerp(b.rotation, f),
        translation: a.translation.lerp(b.translation, f),
    }
}

/// [`render_camera`] with the camera moving from `exposure[0]` to `exposure[1]` while the
/// shutter is open: each colour sample sees the scene from its own time's pose (motion
/// blur); depth, mask and area depth come from the middle pose.
pub fn render_camera_moving(
    scene: &Scene,
    camera: &PinholeCamera,
    exposure: &[Se3; 2],
    state: &SceneState,
    lighting: &Lighting,
    options: &CameraRenderOptions,
    seed: u64,
) -> CameraImage {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let spp = options.samples_per_pixel.max(1);
    let poses: Vec<glam::Affine3A> = (0..spp).map(|s| sample_pose(exposure, s, spp)).collect();
    let world_from_cam = &exposure_pose(exposure, 0.5);
    let sun = lighting.sun_direction();
    let imaging = options.imaging;
    let mut radiance = vec![[0f32; 3]; w * h];
    let mut depth = vec![0f32; w * h];
    let mut instance = vec![0u16; w * h];
    radiance
        .par_chunks_mut(w)
        .zip(depth.par_chunks_mut(w))
        .zip(instance.par_chunks_mut(w))
        .enumerate()
        .for_each(|(row, ((radiance_row, depth_row), inst_row))| {
            // Walked left to right by one thread, a packet of neighbouring pixels at a time
            // (one per sample index): neighbours share nodes, surfaces and occluders.
            let mut primary_hints = vec![[RayHint::default(); PACKET]; spp as usize];
            let mut shadow_hint = RayHint::default();
            let states = [state; PACKET];
            for first in (0..w).step_by(PACKET) {
                let lanes = PACKET.min(w - first);
                let mut color = [Vec3::ZERO; PACKET];
                for (s, hints) in primary_hints.iter_mut().enumerate() {
                    let pose = &poses[s];
                    let rays: [Ray; PACKET] = std::array::from_fn(|k| {
                        let col = first + k.min(lanes - 1);
                        let (du, dv) = if s == 0 {
                            (0.0, 0.0)
                        } else {
                            let mut r = Rng::for_index(seed, s as u64, (row * w + col) as u64);
                            (r.uniform() - 0.5, r.uniform() - 0.5)
                        };
                        let d_cam = camera.generate_ray(col as f64 + du, row as f64 + dv);
                        let dir = pose.transform_vector3a(d_cam);
                        Ray::new(pose.translation, dir, 0.0, options.max_depth)
                    });
                    let hits = scene.closest_hit_packet(&rays, lanes, &states, hints);
                    for (k, hit) in hits.iter().enumerate().take(lanes) {
                        let ray = &rays[k];
                        match hit {
                            Some(hit) => {
                                if s == 0 {
                                    depth_row[first + k] = hit.t; // direction has camera z = 1
                                    inst_row[first + k] = hit.instance_id;
                                }
                                color[k] +=
                                    shade(scene, state, hit, ray, sun, lighting, &mut shadow_hint);
                            }
                            None => color[k] += sky(ray.direction, lighting),
                        }
                    }
                }
                for (k, color) in color.iter().enumerate().take(lanes) {
                    let c = *color / spp as f32;
                    radiance_row[first + k] = [c.x, c.y, c.z];
                }
            }
        });
    // The sensor records the frame once its exposure is known (metered on the whole frame).
    let imaging = imaging.metered(&radiance, w);
    let r2 = corner_r2(w, h);
    let mut rgb = vec![[0u8; 3]; w * h];
    rgb.par_chunks_mut(w)
        .zip(radiance.par_chunks(w))
        .enumerate()
        .for_each(|(row, (rgb_row, radiance_row))| {
            for (col, (out, c)) in rgb_row.iter_mut().zip(radiance_row).enumerate() {
                let r2 = r2(col, row);
                let mut noise = Imaging::rng(seed, (row * w + col) as u64);
                *out = c.map(|v| linear_to_srgb8(imaging.record(v, r2, &mut noise)));
            }
        });
    let depth_area = (options.area_depth_grid > 0).then(|| {
        let p = AreaDepthParams {
            grid: options.area_depth_grid,
            ..AreaDepthParams::DEFAULT
        };
        area_depth(
            scene,
            camera,
            world_from_cam,
            state,
            &depth,
            options.max_depth,
            &p,
        )
    });
    CameraImage {
        width: camera.width,
        height: camera.height,
        rgb,
        depth,
        instance,
        depth_area,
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
        let mut hints = [RayHint::default(); PACKET];
        let states = [state; PACKET];
        for (p, chunk) in out.chunks_mut(PACKET).enumerate() {
            let lanes = chunk.len();
            let rays = std::array::from_fn(|k| {
                let col = p * PACKET + k.min(lanes - 1);
                let dir = pose.transform_vector3a(camera.generate_ray(col as f64, row as f64));
                Ray::new(origin, dir, 0.0, max_depth)
            });
            let found = scene.closest_distance_packet(&rays, lanes, &states, &mut hints);
            for (d, t) in chunk.iter_mut().zip(found) {
                if let Some(t) = t {
                    *d = t;
                }
            }
        }
    });
    depth
}

/// How [`area_depth`] samples a pixel's area where its centre ray is not enough.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct AreaDepthParams {
    /// Sub-rays per pixel side (a stratified `grid` x `grid` lattice): the area is known to
    /// 1 / `grid` of a pixel.
    pub(crate) grid: u32,
    /// A pixel is sampled over its area when a 4-neighbour's centre depth differs from its
    /// own by more than this fraction of the nearer one (or one of them is sky): a depth
    /// edge may cross it.
    pub(crate) jump: f32,
}

impl AreaDepthParams {
    /// 4 x 4 sub-rays at pixels beside a 5% depth jump: an edge's position to a quarter
    /// pixel, at 16 rays for the few percent of pixels along edges.
    pub(crate) const DEFAULT: AreaDepthParams = AreaDepthParams {
        grid: 4,
        jump: 0.05,
    };
}

/// Planar depth averaged over each pixel's area (a box filter), from `point_depth` (the
/// centre rays of [`render_camera`]): pixels beside a depth jump are traced again on a
/// stratified sub-pixel grid and hold the mean depth of the sub-rays that hit; elsewhere the
/// centre's depth is kept. A depth edge then lies where it crosses the pixel, not on the
/// pixel grid: what an estimator that sees the anti-aliased image can place (the centre
/// samples put every edge halfway between two pixel centres). Sky sub-rays are left out of
/// the mean (an estimator reports no depth there either); a pixel all of whose sub-rays
/// miss is sky (0). No random draws: bit-identical for any thread count. `point_depth` is
/// of the camera's size (the renderer's own centre samples: [`render_camera`] calls this).
pub(crate) fn area_depth(
    scene: &Scene,
    camera: &PinholeCamera,
    world_from_cam: &Se3,
    state: &SceneState,
    point_depth: &[f32],
    max_depth: f32,
    p: &AreaDepthParams,
) -> Vec<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    debug_assert_eq!(point_depth.len(), w * h, "point depth of another size");
    let pose = world_from_cam.to_affine_f32();
    let origin = pose.translation;
    let n = p.grid.max(1);
    let offsets: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) / n as f64 - 0.5).collect();
    let sub: Vec<(f64, f64)> = offsets
        .iter()
        .flat_map(|&dv| offsets.iter().map(move |&du| (du, dv)))
        .collect();
    let jump = |a: f32, b: f32| (a > 0.0) != (b > 0.0) || (a - b).abs() > p.jump * a.min(b);
    let mut out = point_depth.to_vec();
    out.par_chunks_mut(w)
        .enumerate()
        .for_each(|(row, out_row)| {
            let mut hints = [RayHint::default(); PACKET];
            let states = [state; PACKET];
            let at = |c: usize, r: usize| point_depth[r * w + c];
            for (col, d) in out_row.iter_mut().enumerate() {
                let centre = at(col, row);
                let edge = (col > 0 && jump(centre, at(col - 1, row)))
                    || (col + 1 < w && jump(centre, at(col + 1, row)))
                    || (row > 0 && jump(centre, at(col, row - 1)))
                    || (row + 1 < h && jump(centre, at(col, row + 1)));
                if !edge {
                    continue;
                }
                // The sub-rays row by row, a packet at a time; summed in that order.
                let (mut sum, mut hits) = (0.0f64, 0u32);
                for first in (0..sub.len()).step_by(PACKET) {
                    let lanes = PACKET.min(sub.len() - first);
                    let rays = std::array::from_fn(|k| {
                        let (du, dv) = sub[first + k.min(lanes - 1)];
                        let d_cam = camera.generate_ray(col as f64 + du, row as f64 + dv);
                        Ray::new(origin, pose.transform_vector3a(d_cam), 0.0, max_depth)
                    });
                    let found = scene.closest_distance_packet(&rays, lanes, &states, &mut hints);
                    for t in found.into_iter().flatten() {
                        sum += t as f64; // direction has camera z = 1
                        hits += 1;
                    }
                }
                *d = if hits == 0 {
                    0.0
                } else {
                    (sum / hits as f64) as f32
                };
            }
        });
    out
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
