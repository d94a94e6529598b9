//! Scenes: static geometry in one world-space BVH, dynamic objects each in their own
//! local-space BVH, intersected through their transform at the ray's own time.
//!
//! A node is *dynamic* when an animation channel targets it or any of its ancestors. Every
//! dynamic mesh carries the instance id of its top-most animated ancestor (a car and its wheels
//! share one id); static geometry has instance id 0. Rays query a [`SceneState`], the dynamic
//! transforms sampled at one time: the camera takes one state per exposure, the LiDAR one per
//! firing column, so a moving car is where it was when each ray left the sensor.
//!
//! A skinned mesh ([`skin`]) is posed by its joints: static when no joint moves, otherwise
//! posed in world space at the state's time (on a fine time grid) with the instance id of its
//! moving joints' top-most animated ancestor.
pub mod analytic;
pub mod animation;
pub mod bvh8;
pub mod generate;
pub mod gltf_loader;
pub mod material;
pub mod mesh;
pub mod skin;

use crate::error::SceneError;
use animation::{Channel, Trs};
pub use bvh8::PACKET;
use glam::{Affine3A, Vec2, Vec3A};
use material::{Material, Texture};
use mesh::{TriAttr, TriangleMesh};
use obvhs::{ray::Ray, triangle::Triangle, BvhBuildParams};
use skin::{PoseCache, PosedSkins, SkinnedMesh, SkinnedMeshData};

pub use gltf_loader::load_gltf;

/// A node of the scene graph.
#[derive(Clone, Debug)]
pub struct Node {
    pub name: Option<String>,
    pub parent: Option<usize>,
    /// Rest-pose local transform (what animations start from).
    pub rest: Trs,
}

/// Triangles of one mesh in its node's local space, with their attributes.
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    pub tris: Vec<Triangle>,
    pub attrs: Vec<TriAttr>,
}

/// One dynamic object's mesh.
pub struct DynamicMesh {
    pub mesh: TriangleMesh,
    pub node: usize,
    pub instance_id: u16,
}

/// A moving object (an animated subtree), as reported in masks and point labels.
#[derive(Clone, Debug)]
pub struct Instance {
    pub id: u16,
    pub node: usize,
    pub name: String,
}

/// A ray's closest hit, in world space.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub position: Vec3A,
    /// Unit geometric normal, facing the ray's origin.
    pub normal: Vec3A,
    pub uv: Vec2,
    pub material: u32,
    /// 0 for static geometry, otherwise the dynamic object's id.
    pub instance_id: u16,
}

/// Dynamic transforms sampled at one time.
#[derive(Clone)]
pub struct SceneState {
    pub time: f64,
    local_from_world: Vec<Affine3A>,
    /// World-space bounds of each dynamic mesh, tested before a ray is transformed.
    world_bounds: Vec<(Vec3A, Vec3A)>,
    /// Moving skinned meshes posed at this time, in world space (None: the scene has none,
    /// so that a state costs no allocation there).
    skins: Option<PosedSkins>,
}

impl SceneState {
    fn skins(&self) -> &[Option<TriangleMesh>] {
        self.skins.as_deref().map_or(&[], Vec::as_slice)
    }
}

impl std::fmt::Debug for SceneState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneState")
            .field("time", &self.time)
            .field("local_from_world", &self.local_from_world)
            .field("skins", &self.skins().len())
            .finish()
    }
}

/// Which part of the scene a hit lies on.
#[derive(Clone, Copy, Debug)]
enum Part {
    Static,
    /// A rigid dynamic mesh, by index.
    Rigid(usize),
    /// A moving skinned mesh, by index.
    Skinned(usize),
}

/// What an earlier ray of a coherent sequence hit in the static geometry (the pixel to the
/// left in an image row, the same beam one column earlier in a sweep; in a packet, the same
/// lane of the packet before): tested first, it bounds the traversal (closest hit) or ends it
/// (shadow rays). Exact: closest hits equal those without a hint (of surfaces at exactly the
/// same distance the lowest triangle index wins either way). Keep one per sequence that a
/// single thread walks in a fixed order, so output does not depend on threads.
#[derive(Clone, Copy, Debug, Default)]
pub struct RayHint {
    static_prim: Option<u32>,
}

/// Slab test of a ray against a box within the ray's [tmin, tmax].
#[inline]
fn ray_hits_box(ray: &Ray, lo: Vec3A, hi: Vec3A, tmax: f32) -> bool {
    let t1 = (lo - ray.origin) * ray.inv_direction;
    let t2 = (hi - ray.origin) * ray.inv_direction;
    let tnear = t1.min(t2).max_element().max(ray.tmin);
    let tfar = t1.max(t2).min_element().min(tmax);
    tnear <= tfar
}

/// A loaded, ray-queryable scene.
pub struct Scene {
    pub nodes: Vec<Node>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub instances: Vec<Instance>,
    /// Non-fatal problems met while loading (skipped primitives, missing textures, ...).
    pub warnings: Vec<String>,
    /// Last key time over all animation channels (0 for a static scene).
    pub duration: f32,
    /// World-from-file transform applied above every root node (glTF Y-up to our Z-up).
    pub root: Affine3A,
    /// Digest of the files the scene was loaded from (glTF, buffers, images); 0 for a scene
    /// built in code. Renders record it, so that frames of another scene are never resumed.
    pub source_digest: u64,
    static_mesh: Option<TriangleMesh>,
    dynamic_meshes: Vec<DynamicMesh>,
    skinned_meshes: Vec<SkinnedMesh>,
    pose_cache: PoseCache,
    channels: Vec<Channel>,
    node_channels: Vec<Vec<usize>>,
    /// Dynamic nodes, parents before children.
    dynamic_order: Vec<usize>,
    /// Slot of each node in `dynamic_order`, if dynamic.
    dynamic_slot: Vec<Option<usize>>,
    /// World transform of every node in its rest pose.
    rest_world: Vec<Affine3A>,
}

/// Assembles a scene from nodes, meshes, materials and channels; shared by the glTF loader and
/// by tests that build analytic scenes in code.
pub struct SceneBuilder {
    pub nodes: Vec<Node>,
    pub meshes: Vec<(usize, MeshData)>,
    /// Skinned meshes (their node's own transform plays no part: joints place them).
    pub skinned: Vec<SkinnedMeshData>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub channels: Vec<Channel>,
    pub warnings: Vec<String>,
    pub root: Affine3A,
    pub bvh_params: BvhBuildParams,
}

impl Default for SceneBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl SceneBuilder {
    pub fn new() -> Self {
        SceneBuilder {
            nodes: vec![],
            meshes: vec![],
            skinned: vec![],
            materials: vec![],
            textures: vec![],
            channels: vec![],
            warnings: vec![],
            root: Affine3A::IDENTITY,
            // The fastest-traversal preset: build time is paid once per scene.
            bvh_params: BvhBuildParams::slow_build(),
        }
    }

    pub fn add_material(&mut self, m: Material) -> u32 {
        self.materials.push(m);
        (self.materials.len() - 1) as u32
    }

    pub fn add_node(&mut self, name: &str, parent: Option<usize>, rest: Trs) -> usize {
        self.nodes.push(Node {
            name: Some(name.to_string()),
            parent,
            rest,
        });
        self.nodes.len() - 1
    }

    pub fn add_mesh(&mut self, node: usize, mesh: MeshData) {
        self.meshes.push((node, mesh));
    }

    pub fn add_skinned_mesh(&mut self, mesh: SkinnedMeshData) {
        self.skinned.push(mesh);
    }

    /// Validates the graph, splits static from dynamic geometry and builds the BVHs.
    pub fn build(self, source: &std::path::Path) -> Result<Scene, SceneError> {
        let n = self.nodes.len();
        // Depth of each node, with cycle detection (a malformed file may link nodes in a loop).
        let mut depth = vec![0usize; n];
        for (i, d) in depth.iter_mut().enumerate() {
            let mut cur = self.nodes[i].parent;
            let mut steps = 0;
            while let Some(p) = cur {
                if p >= n {
                    return Err(SceneError::Node {
                        node: i,
                        reason: format!("parent {p} does not exist"),
                    });
                }
                steps += 1;
                if steps > n {
                    return Err(SceneError::Node {
                        node: i,
                        reason: "node hierarchy has a cycle".into(),
                    });
                }
                cur = self.nodes[p].parent;
            }
            *d = steps;
        }
        let mut node_channels = vec![Vec::new(); n];
        for (ci, c) in self.channels.iter().enumerate() {
            if c.node >= n {
                return Err(SceneError::Node {
                    node: c.node,
                    reason: "animation targets a missing node".into(),
                });
            }
            node_channels[c.node].push(ci);
        }
        let animated: Vec<bool> = node_channels.iter().map(|c| !c.is_empty()).collect();
        let mut by_depth: Vec<usize> = (0..n).collect();
        by_depth.sort_by_key(|&i| (depth[i], i));
        // Dynamic flag and instance root, parents first.
        let mut dynamic = vec![false; n];
        let mut instance_root = vec![usize::MAX; n];
        for &i in &by_depth {
            let parent_dyn = self.nodes[i].parent.map(|p| dynamic[p]).unwrap_or(false);
            dynamic[i] = animated[i] || parent_dyn;
            if parent_dyn {
                instance_root[i] = instance_root[self.nodes[i].parent.unwrap()];
            } else if animated[i] {
                instance_root[i] = i;
            }
        }
        let mut rest_world = vec![Affine3A::IDENTITY; n];
        for &i in &by_depth {
            let parent = self.nodes[i]
                .parent
                .map(|p| rest_world[p])
                .unwrap_or(self.root);
            rest_world[i] = parent * self.nodes[i].rest.to_affine();
        }
        let dynamic_order: Vec<usize> = by_depth.iter().copied().filter(|&i| dynamic[i]).collect();
        let mut dynamic_slot = vec![None; n];
        for (s, &i) in dynamic_order.iter().enumerate() {
            dynamic_slot[i] = Some(s);
        }

        // Instances: one per animated subtree root that carries geometry, ids from 1.
        let mut instances: Vec<Instance> = vec![];
        let mut instance_of_root = std::collections::HashMap::new();
        let mut instance_id = |root: usize| -> u16 {
            *instance_of_root.entry(root).or_insert_with(|| {
                let id = (instances.len() + 1) as u16;
                instances.push(Instance {
                    id,
                    node: root,
                    name: self.nodes[root]
                        .name
                        .clone()
                        .unwrap_or_else(|| format!("node{root}")),
                });
                id
            })
        };
        let mut static_tris = vec![];
        let mut static_attrs = vec![];
        let mut dynamic_meshes = vec![];
        let mut skinned_meshes = vec![];
        let mut total = 0usize;
        for (si, data) in self.skinned.into_iter().enumerate() {
            let bad = |reason: String| SceneError::Skin { mesh: si, reason };
            if let Some(&j) = data.joints.iter().find(|&&j| j >= n) {
                return Err(bad(format!("joint node {j} does not exist")));
            }
            data.validate().map_err(bad)?;
            total += data.corners.len();
            match data.joints.iter().find(|&&j| dynamic[j]) {
                None => {
                    let rest: Vec<Affine3A> = data.joints.iter().map(|&j| rest_world[j]).collect();
                    static_tris.extend(data.posed_triangles(&rest));
                    static_attrs.extend(data.attrs);
                }
                Some(&moving) => skinned_meshes.push(SkinnedMesh {
                    instance_id: instance_id(instance_root[moving]),
                    data,
                }),
            }
        }
        for (node, data) in self.meshes {
            if node >= n {
                return Err(SceneError::Node {
                    node,
                    reason: "mesh attached to a missing node".into(),
                });
            }
            total += data.tris.len();
            if !dynamic[node] {
                let m = rest_world[node];
                static_tris.extend(data.tris.iter().map(|t| Triangle {
                    v0: m.transform_point3a(t.v0),
                    v1: m.transform_point3a(t.v1),
                    v2: m.transform_point3a(t.v2),
                }));
                static_attrs.extend(data.attrs);
                continue;
            }
            let id = instance_id(instance_root[node]);
            if let Some(mesh) = TriangleMesh::build(data.tris, data.attrs, self.bvh_params) {
                dynamic_meshes.push(DynamicMesh {
                    mesh,
                    node,
                    instance_id: id,
                });
            }
        }
        if total == 0 {
            return Err(SceneError::Empty {
                path: source.to_path_buf(),
            });
        }
        let static_mesh = TriangleMesh::build(static_tris, static_attrs, self.bvh_params);
        if static_mesh.is_none() && dynamic_meshes.is_empty() && skinned_meshes.is_empty() {
            return Err(SceneError::Empty {
                path: source.to_path_buf(),
            });
        }
        let duration = self
            .channels
            .iter()
            .map(|c| c.end_time())
            .fold(0.0f32, f32::max);
        Ok(Scene {
            nodes: self.nodes,
            materials: self.materials,
            textures: self.textures,
            instances,
            warnings: self.warnings,
            duration,
            root: self.root,
            source_digest: 0,
            static_mesh,
            dynamic_meshes,
            skinned_meshes,
            pose_cache: PoseCache::default(),
            channels: self.channels,
            node_channels,
            dynamic_order,
            dynamic_slot,
            rest_world,
        })
    }
}

impl Scene {
    /// The same scene with every animation removed: dynamic objects stay at their rest pose
    /// (and keep their instance ids). For tests and ground-truth checks on a still world.
    pub fn frozen(mut self) -> Self {
        self.channels.clear();
        self.node_channels.iter_mut().for_each(Vec::clear);
        self.duration = 0.0;
        self.pose_cache.clear();
        self
    }

    pub fn static_triangle_count(&self) -> usize {
        self.static_mesh.as_ref().map_or(0, |m| m.triangle_count())
    }
    /// Triangles of rigid moving meshes, plus those of moving skinned meshes.
    pub fn dynamic_triangle_count(&self) -> usize {
        let rigid: usize = (self.dynamic_meshes.iter())
            .map(|m| m.mesh.triangle_count())
            .sum();
        rigid + self.skinned_triangle_count()
    }
    /// Triangles of skinned meshes with a moving joint.
    pub fn skinned_triangle_count(&self) -> usize {
        (self.skinned_meshes.iter())
            .map(|m| m.data.corners.len())
            .sum()
    }
    pub fn find_node(&self, name: &str) -> Option<usize> {
        self.nodes
            .iter()
            .position(|n| n.name.as_deref() == Some(name))
    }
    pub fn is_dynamic(&self, node: usize) -> bool {
        self.dynamic_slot.get(node).copied().flatten().is_some()
    }

    /// World transforms of all dynamic nodes at time t (by slot in `dynamic_order`).
    fn dynamic_world(&self, t: f32) -> Vec<Affine3A> {
        let mut world = Vec::with_capacity(self.dynamic_order.len());
        for &i in &self.dynamic_order {
            let mut trs = self.nodes[i].rest;
            for &c in &self.node_channels[i] {
                self.channels[c].apply(t, &mut trs);
            }
            let parent = match self.nodes[i].parent {
                Some(p) => match self.dynamic_slot[p] {
                    Some(s) => world[s],
                    None => self.rest_world[p],
                },
                None => self.root,
            };
            world.push(parent * trs.to_affine());
        }
        world
    }

    /// World transform of any node at time t.
    pub fn node_world(&self, node: usize, t: f64) -> Affine3A {
        match self.dynamic_slot[node] {
            Some(s) => self.dynamic_world(t as f32)[s],
            None => self.rest_world[node],
        }
    }

    /// The moving skinned meshes posed at `t`'s grid tick (built once per tick).
    fn posed_skins(&self, t: f64) -> Option<PosedSkins> {
        if self.skinned_meshes.is_empty() {
            return None;
        }
        let (tick, tick_time) = skin::pose_tick(t);
        Some(self.pose_cache.get_or_build(tick, || {
            let world = self.dynamic_world(tick_time as f32);
            let node_world = |j: usize| match self.dynamic_slot[j] {
                Some(s) => world[s],
                None => self.rest_world[j],
            };
            let posed = (self.skinned_meshes.iter())
                .map(|m| {
                    let joints: Vec<Affine3A> =
                        m.data.joints.iter().map(|&j| node_world(j)).collect();
                    skin::posed_mesh(&m.data, &joints)
                })
                .collect();
            std::sync::Arc::new(posed)
        }))
    }

    /// Samples every dynamic object's transform at time t (seconds).
    pub fn state_at(&self, t: f64) -> SceneState {
        let world = self.dynamic_world(t as f32);
        let world_from_local: Vec<Affine3A> = self
            .dynamic_meshes
            .iter()
            .map(|d| world[self.dynamic_slot[d.node].unwrap()])
            .collect();
        let world_bounds = self
            .dynamic_meshes
            .iter()
            .zip(&world_from_local)
            .map(|(d, m)| {
                let (lo, hi) = d.mesh.bounds();
                let (mut wlo, mut whi) =
                    (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
                for i in 0..8 {
                    let c = Vec3A::new(
                        if i & 1 == 0 { lo.x } else { hi.x },
                        if i & 2 == 0 { lo.y } else { hi.y },
                        if i & 4 == 0 { lo.z } else { hi.z },
                    );
                    let w = m.transform_point3a(c);
                    wlo = wlo.min(w);
                    whi = whi.max(w);
                }
                (wlo, whi)
            })
            .collect();
        SceneState {
            time: t,
            local_from_world: world_from_local.iter().map(|m| m.inverse()).collect(),
            world_bounds,
            skins: self.posed_skins(t),
        }
    }

    /// Every triangle in world space at `state` (moving objects where they are then), for
    /// another ray caster (the GPU path). Spatial splits may list a triangle twice.
    pub fn world_triangles(&self, state: &SceneState) -> Vec<Triangle> {
        let mesh_tris = |m: &TriangleMesh| {
            (0..m.triangle_count() as u32)
                .map(|i| *m.triangle(i))
                .collect::<Vec<_>>()
        };
        let mut out = self.static_mesh.as_ref().map(mesh_tris).unwrap_or_default();
        for (d, local_from_world) in self.dynamic_meshes.iter().zip(&state.local_from_world) {
            let world = local_from_world.inverse();
            out.extend(mesh_tris(&d.mesh).into_iter().map(|t| Triangle {
                v0: world.transform_point3a(t.v0),
                v1: world.transform_point3a(t.v1),
                v2: world.transform_point3a(t.v2),
            }));
        }
        out.extend(state.skins().iter().flatten().flat_map(mesh_tris));
        out
    }

    /// Closest hit of a world-space ray against static and dynamic geometry.
    pub fn closest_hit(&self, ray: &Ray, state: &SceneState) -> Option<Hit> {
        self.closest_hit_hinted(ray, state, &mut RayHint::default())
    }

    /// `closest_hit` for one ray of a coherent sequence; updates the hint for the next.
    pub fn closest_hit_hinted(
        &self,
        ray: &Ray,
        state: &SceneState,
        hint: &mut RayHint,
    ) -> Option<Hit> {
        let (t, part, prim) = self.closest_primitive(ray, state, hint)?;
        Some(self.hit_of(ray, state, t, part, prim))
    }

    /// [`Scene::closest_hit_hinted`] of the first `lanes` rays of a packet (rays that
    /// neighbour in an image row or a LiDAR ring), ray k with state k (`states` has `lanes`
    /// entries) and hint k, which it updates as the single-ray query does: each answer is
    /// the one that ray gets alone, bit for bit. The slots from `lanes` on are `None`.
    pub fn closest_hit_packet(
        &self,
        rays: &[Ray; PACKET],
        lanes: usize,
        states: &[&SceneState],
        hints: &mut [RayHint; PACKET],
    ) -> [Option<Hit>; PACKET] {
        let found = self.closest_primitive_packet(rays, lanes, states, hints);
        std::array::from_fn(|k| {
            found[k].map(|(t, part, prim)| self.hit_of(&rays[k], states[k], t, part, prim))
        })
    }

    /// [`Scene::closest_distance_hinted`] of a packet, as [`Scene::closest_hit_packet`].
    #[inline]
    pub fn closest_distance_packet(
        &self,
        rays: &[Ray; PACKET],
        lanes: usize,
        states: &[&SceneState],
        hints: &mut [RayHint; PACKET],
    ) -> [Option<f32>; PACKET] {
        self.closest_primitive_packet(rays, lanes, states, hints)
            .map(|f| f.map(|(t, _, _)| t))
    }

    /// The hit record of primitive `prim` of `part`, met at distance `tmax` along `ray`.
    fn hit_of(&self, ray: &Ray, state: &SceneState, tmax: f32, part: Part, prim: u32) -> Hit {
        let position = ray.origin + ray.direction * tmax;
        let (mesh, instance_id, to_world) = match part {
            Part::Static => (self.static_mesh.as_ref().unwrap(), 0, None),
            Part::Rigid(i) => (
                &self.dynamic_meshes[i].mesh,
                self.dynamic_meshes[i].instance_id,
                Some(i),
            ),
            Part::Skinned(i) => (
                state.skins()[i].as_ref().unwrap(),
                self.skinned_meshes[i].instance_id,
                None,
            ),
        };
        let attr = mesh.attr(prim);
        let (local_pos, normal) = match to_world {
            None => (position, mesh.normal(prim)),
            Some(i) => {
                let inv = &state.local_from_world[i];
                // Normals transform by the inverse transpose of the linear part.
                let n = inv.matrix3.transpose() * mesh.normal(prim);
                (inv.transform_point3a(position), n.normalize_or_zero())
            }
        };
        let normal = if normal.dot(ray.direction) > 0.0 {
            -normal
        } else {
            normal
        };
        let [b0, b1, b2] = mesh.barycentric(prim, local_pos);
        let uv = attr.uv[0] * b0 + attr.uv[1] * b1 + attr.uv[2] * b2;
        Hit {
            t: tmax,
            position,
            normal,
            uv,
            material: attr.material,
            instance_id,
        }
    }

    /// The distance of the closest hit alone (depth maps): `closest_hit_hinted(..).t`
    /// without the hit's normal, texture coordinates and material.
    #[inline]
    pub fn closest_distance_hinted(
        &self,
        ray: &Ray,
        state: &SceneState,
        hint: &mut RayHint,
    ) -> Option<f32> {
        self.closest_primitive(ray, state, hint).map(|(t, _, _)| t)
    }

    /// Distance, part and primitive of the closest hit.
    #[inline]
    fn closest_primitive(
        &self,
        ray: &Ray,
        state: &SceneState,
        hint: &mut RayHint,
    ) -> Option<(f32, Part, u32)> {
        let mut tmax = ray.tmax;
        let mut best: Option<(Part, u32)> = None;
        if let Some(m) = &self.static_mesh {
            let h = m.closest_hit_hinted(ray, hint.static_prim);
            hint.static_prim = h.map(|h| h.prim);
            if let Some(h) = h {
                tmax = h.t;
                best = Some((Part::Static, h.prim));
            }
        }
        self.nearer_moving(ray, state, tmax, best)
    }

    /// [`Scene::closest_primitive`] of the first `lanes` rays of a packet, ray k with
    /// state k and hint k: the static mesh walked as a packet, the few moving objects ray
    /// by ray (each lane may have its own time, and so its own object poses).
    #[inline]
    fn closest_primitive_packet(
        &self,
        rays: &[Ray; PACKET],
        lanes: usize,
        states: &[&SceneState],
        hints: &mut [RayHint; PACKET],
    ) -> [Option<(f32, Part, u32)>; PACKET] {
        assert!((1..=PACKET).contains(&lanes) && states.len() >= lanes);
        let all = (1u32 << lanes) - 1;
        let mut tmax: [f32; PACKET] = std::array::from_fn(|k| rays[k].tmax);
        let mut best: [Option<(Part, u32)>; PACKET] = [None; PACKET];
        if let Some(m) = &self.static_mesh {
            let hits = m.closest_hit_packet(rays, all, &hints.map(|h| h.static_prim));
            for k in 0..lanes {
                hints[k].static_prim = hits[k].map(|h| h.prim);
                if let Some(h) = hits[k] {
                    (tmax[k], best[k]) = (h.t, Some((Part::Static, h.prim)));
                }
            }
        }
        std::array::from_fn(|k| {
            if k < lanes {
                self.nearer_moving(&rays[k], states[k], tmax[k], best[k])
            } else {
                None
            }
        })
    }

    /// The closest hit among the moving (rigid and skinned) objects if nearer than `tmax`,
    /// else `best` at `tmax`.
    #[inline]
    fn nearer_moving(
        &self,
        ray: &Ray,
        state: &SceneState,
        mut tmax: f32,
        mut best: Option<(Part, u32)>,
    ) -> Option<(f32, Part, u32)> {
        for (i, d) in self.dynamic_meshes.iter().enumerate() {
            let (lo, hi) = state.world_bounds[i];
            if !ray_hits_box(ray, lo, hi, tmax) {
                continue;
            }
            let inv = &state.local_from_world[i];
            let local = Ray::new(
                inv.transform_point3a(ray.origin),
                inv.transform_vector3a(ray.direction),
                ray.tmin,
                tmax,
            );
            if let Some(h) = d.mesh.closest_hit(&local) {
                if h.t < tmax {
                    tmax = h.t;
                    best = Some((Part::Rigid(i), h.prim));
                }
            }
        }
        for (i, m) in state.skins().iter().enumerate() {
            let Some(m) = m else { continue };
            let (lo, hi) = m.bounds();
            if !ray_hits_box(ray, lo, hi, tmax) {
                continue;
            }
            let bounded = Ray::new(ray.origin, ray.direction, ray.tmin, tmax);
            if let Some(h) = m.closest_hit(&bounded) {
                if h.t < tmax {
                    tmax = h.t;
                    best = Some((Part::Skinned(i), h.prim));
                }
            }
        }
        best.map(|(part, prim)| (tmax, part, prim))
    }

    /// Whether anything lies on the ray within [tmin, tmax] (shadow and visibility rays).
    pub fn occluded(&self, ray: &Ray, state: &SceneState) -> bool {
        self.occluded_hinted(ray, state, &mut RayHint::default())
    }

    /// `occluded` for one ray of a coherent sequence (a hint of its own, not the primary
    /// rays'); remembers the static occluder for the next ray.
    pub fn occluded_hinted(&self, ray: &Ray, state: &SceneState, hint: &mut RayHint) -> bool {
        if let Some(m) = &self.static_mesh {
            if let Some(prim) = m.occluder(ray, hint.static_prim) {
                hint.static_prim = Some(prim);
                return true;
            }
        }
        self.dynamic_meshes.iter().enumerate().any(|(i, d)| {
            let (lo, hi) = state.world_bounds[i];
            if !ray_hits_box(ray, lo, hi, ray.tmax) {
                return false;
            }
            let inv = &state.local_from_world[i];
            let local = Ray::new(
                inv.transform_point3a(ray.origin),
                inv.transform_vector3a(ray.direction),
                ray.tmin,
                ray.tmax,
            );
            d.mesh.occluded(&local)
        }) || state.skins().iter().flatten().any(|m| {
            let (lo, hi) = m.bounds();
            ray_hits_box(ray, lo, hi, ray.tmax) && m.occluded(ray)
        })
    }

    /// Whether static geometry alone lies on the ray (ignores dynamic objects).
    pub fn occluded_static(&self, ray: &Ray) -> bool {
        self.static_mesh.as_ref().is_some_and(|m| m.occluded(ray))
    }

    /// Linear albedo of a hit: material factor times texture.
    pub fn albedo(&self, hit: &Hit) -> glam::Vec3 {
        let Some(m) = self.materials.get(hit.material as usize) else {
            return glam::Vec3::splat(0.5);
        };
        match m.texture.and_then(|t| self.textures.get(t)) {
            Some(tex) => m.base_color * tex.sample(hit.uv),
            None => m.base_color,
        }
    }

    pub fn lidar_reflectivity(&self, hit: &Hit) -> f32 {
        self.materials
            .get(hit.material as usize)
            .map_or(0.2, |m| m.lidar_reflectivity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_distance_is_the_closest_hits_distance() {
        // The bundled scene with its moving objects at two times, rays fanned from the street.
        let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
        let mut hits = 0;
        for t in [0.0, 2.5] {
            let state = scene.state_at(t);
            let (mut h1, mut h2) = (RayHint::default(), RayHint::default());
            for k in 0..2000 {
                let az = k as f32 * 0.0031;
                let el = -0.3 + (k % 40) as f32 * 0.01;
                let d = Vec3A::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin());
                let ray = Ray::new(Vec3A::new(-20.0, -2.5, 1.7), d, 0.0, 120.0);
                let full = scene.closest_hit_hinted(&ray, &state, &mut h1).map(|h| h.t);
                let dist = scene.closest_distance_hinted(&ray, &state, &mut h2);
                assert_eq!(full, dist, "ray {k} at t = {t}");
                hits += full.is_some() as u32;
            }
        }
        assert!(hits > 2000, "most rays hit ({hits})");
    }
}
