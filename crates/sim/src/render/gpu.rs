//! The optional GPU path (`--features gpu`): closest-hit ray casting in a wgpu compute shader
//! (`raycast.wgsl`), for camera ground-truth depth. The scene's triangles at one scene state
//! (moving objects where they are at that time) go into one BVH2 built on the CPU by obvhs,
//! flattened into two storage buffers; each invocation walks it for one ray with a stack,
//! nearer child first. It runs on any Vulkan adapter wgpu finds, a real GPU or Mesa's CPU
//! rasteriser llvmpipe (Debian's `mesa-vulkan-drivers`, installed by `make setup-gpu`).
//!
//! The CPU renderer stays the reference: the GPU's depths agree with
//! [`super::camera::render_depth`] to float rounding (tests/gpu.rs), but its triangle test
//! is its own, so a ray that grazes a shared edge may hit the neighbour the CPU did not.
use crate::scene::mesh::is_usable;
use crate::scene::{Scene, SceneState};
use glam::Vec3A;
use obvhs::{bvh2::builder::build_bvh2_from_tris, triangle::Triangle, BvhBuildParams};
use std::borrow::Cow;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;
use wgpu::util::DeviceExt;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter: {0} (install a Vulkan driver; for the CPU one, `make setup-gpu`)")]
    NoAdapter(String),
    #[error("the GPU adapter refused a device: {0}")]
    Device(String),
    #[error("the scene has no triangles to cast rays against")]
    EmptyScene,
    #[error("the BVH is {depth} levels deep; the shader's stack holds {max}")]
    TreeTooDeep { depth: usize, max: usize },
    #[error("{what} needs {bytes} bytes, over the adapter's storage-buffer limit of {limit}")]
    TooLarge {
        what: &'static str,
        bytes: u64,
        limit: u64,
    },
    #[error("reading the results back failed: {0}")]
    Readback(String),
}

/// Deepest tree the shader's 64-entry stack can walk (one entry per level, plus one).
const MAX_DEPTH: usize = 62;
const WORKGROUP: u32 = 64;

/// A world-space ray: origin, direction (need not be unit) and [tmin, tmax].
#[derive(Clone, Copy, Debug)]
pub struct GpuRay {
    pub origin: Vec3A,
    pub direction: Vec3A,
    pub tmin: f32,
    pub tmax: f32,
}

/// Triangles flattened for the shader: BVH2 nodes and the triangles in leaf order.
pub struct GpuScene {
    nodes: wgpu::Buffer,
    tris: wgpu::Buffer,
    /// Triangles uploaded (spatial splits may list one in several leaves).
    pub triangles: usize,
}

/// A wgpu device with the ray-casting pipeline.
pub struct GpuRaycaster {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::ComputePipeline,
    limits: wgpu::Limits,
    /// The adapter, as wgpu names it (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)").
    pub adapter: String,
}

impl GpuRaycaster {
    /// The first adapter wgpu offers (high-performance preference).
    pub fn new() -> Result<Self, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("unicalib raycast"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("raycast.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(include_str!("raycast.wgsl"))),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("raycast"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(GpuRaycaster {
            device,
            queue,
            pipeline,
            limits,
            adapter: format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend),
        })
    }

    fn storage(&self, what: &'static str, bytes: &[u8]) -> Result<wgpu::Buffer, GpuError> {
        let limit = self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size);
        if bytes.len() as u64 > limit {
            return Err(GpuError::TooLarge {
                what,
                bytes: bytes.len() as u64,
                limit,
            });
        }
        Ok(self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(what),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE,
            }))
    }

    /// Builds the BVH of `tris` and uploads it.
    pub fn upload(&self, tris: &[Triangle]) -> Result<GpuScene, GpuError> {
        let tris: Vec<Triangle> = tris.iter().filter(|t| is_usable(t)).copied().collect();
        if tris.is_empty() {
            return Err(GpuError::EmptyScene);
        }
        let mut build_time = std::time::Duration::ZERO;
        let bvh = build_bvh2_from_tris(&tris, BvhBuildParams::medium_build(), &mut build_time);
        let depth = tree_depth(&bvh.nodes);
        if depth > MAX_DEPTH {
            return Err(GpuError::TreeTooDeep {
                depth,
                max: MAX_DEPTH,
            });
        }
        let mut nodes = Vec::with_capacity(bvh.nodes.len() * 8);
        for n in &bvh.nodes {
            let (lo, hi) = (n.aabb.min, n.aabb.max);
            nodes.extend_from_slice(&[lo.x, lo.y, lo.z, f32::from_bits(n.prim_count)]);
            nodes.extend_from_slice(&[hi.x, hi.y, hi.z, f32::from_bits(n.first_index)]);
        }
        // Leaves index triangles directly: lay them out in the BVH's primitive order.
        let mut flat = Vec::with_capacity(bvh.primitive_indices.len() * 12);
        for &i in &bvh.primitive_indices {
            let t = &tris[i as usize];
            let (e1, e2) = (t.v1 - t.v0, t.v2 - t.v0);
            for v in [t.v0, e1, e2] {
                flat.extend_from_slice(&[v.x, v.y, v.z, 0.0]);
            }
        }
        Ok(GpuScene {
            nodes: self.storage("bvh nodes", bytemuck::cast_slice(&nodes))?,
            tris: self.storage("triangles", bytemuck::cast_slice(&flat))?,
            triangles: bvh.primitive_indices.len(),
        })
    }

    /// Closest-hit distance of every ray (0 where it hits nothing within [tmin, tmax]).
    pub fn cast(&self, scene: &GpuScene, rays: &[GpuRay]) -> Result<Vec<f32>, GpuError> {
        if rays.is_empty() {
            return Ok(vec![]);
        }
        let mut flat = Vec::with_capacity(rays.len() * 8);
        for r in rays {
            let (o, d) = (r.origin, r.direction);
            flat.extend_from_slice(&[o.x, o.y, o.z, r.tmin, d.x, d.y, d.z, r.tmax]);
        }
        let ray_buf = self.storage("rays", bytemuck::cast_slice(&flat))?;
        let out_bytes = (rays.len() * 4) as u64;
        let out = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("hits"),
            size: out_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("hits readback"),
            size: out_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        // A 2-D grid of workgroups: one dimension holds at most 65,535 of them.
        let groups = (rays.len() as u32).div_ceil(WORKGROUP);
        let max_x = self.limits.max_compute_workgroups_per_dimension.max(1);
        let (gx, gy) = (groups.min(max_x), groups.div_ceil(max_x));
        let params: [u32; 4] = [rays.len() as u32, gx * WORKGROUP, 0, 0];
        let params = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck::cast_slice(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
        let layout = self.pipeline.get_bind_group_layout(0);
        let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raycast"),
            layout: &layout,
            entries: &[
                entry(0, &scene.nodes),
                entry(1, &scene.tris),
                entry(2, &ray_buf),
                entry(3, &out),
                entry(4, &params),
            ],
        });
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("raycast"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
        }
        encoder.copy_buffer_to_buffer(&out, 0, &staging, 0, out_bytes);
        self.queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let view = slice
            .get_mapped_range()
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let hits = bytemuck::cast_slice::<u8, f32>(&view).to_vec();
        drop(view);
        staging.unmap();
        Ok(hits)
    }

    /// [`super::camera::render_depth`] on the GPU: planar depth per pixel (0 where nothing
    /// lies within `max_depth`), the same rays.
    pub fn render_depth(
        &self,
        scene: &Scene,
        camera: &PinholeCamera,
        world_from_cam: &Se3,
        state: &SceneState,
        max_depth: f32,
    ) -> Result<Vec<f32>, GpuError> {
        let uploaded = self.upload(&scene.world_triangles(state))?;
        self.cast(&uploaded, &camera_rays(camera, world_from_cam, max_depth))
    }
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// The camera's rays in row-major pixel order, as the CPU renderer casts them (direction with
/// z = 1 in the camera frame, so the hit distance is the planar depth).
pub fn camera_rays(camera: &PinholeCamera, world_from_cam: &Se3, max_depth: f32) -> Vec<GpuRay> {
    let pose = world_from_cam.to_affine_f32();
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut rays = Vec::with_capacity(w * h);
    for row in 0..h {
        for col in 0..w {
            rays.push(GpuRay {
                origin: pose.translation,
                direction: pose.transform_vector3a(camera.generate_ray(col as f64, row as f64)),
                tmin: 0.0,
                tmax: max_depth,
            });
        }
    }
    rays
}

/// Levels from the root to the deepest leaf (1 for a lone leaf).
fn tree_depth(nodes: &[obvhs::bvh2::node::Bvh2Node]) -> usize {
    if nodes.is_empty() {
        return 0;
    }
    let mut deepest = 0;
    let mut stack = vec![(0usize, 1usize)];
    while let Some((i, d)) = stack.pop() {
        deepest = deepest.max(d);
        let n = &nodes[i];
        if n.prim_count == 0 {
            let c = n.first_index as usize;
            stack.push((c, d + 1));
            stack.push((c + 1, d + 1));
        }
    }
    deepest
}
