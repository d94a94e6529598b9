//! A small glTF 2.0 writer for generated scenes: one `.gltf` (JSON), one `.bin` and PNG
//! textures beside it, all written atomically. Content is authored in unicalib's Z-up frame
//! and placed under a root node that turns it into glTF's Y-up, so viewers show it upright and
//! the loader's Y-up to Z-up conversion gives the authored coordinates back.
use super::builder::MeshBuilder;
use glam::{Quat, Vec3};
use serde_json::{json, Value};
use std::path::Path;
use unicalib_core::io::atomic::write_atomic;

pub struct GltfWriter {
    bin: Vec<u8>,
    buffer_views: Vec<Value>,
    accessors: Vec<Value>,
    meshes: Vec<Value>,
    materials: Vec<Value>,
    images: Vec<Value>,
    textures: Vec<Value>,
    nodes: Vec<Value>,
    animations: Vec<Value>,
    texture_files: Vec<(String, Vec<u8>)>,
    root_children: Vec<usize>,
    stem: String,
}

/// An animation channel to write: node, property ("translation" | "rotation" | "scale"),
/// interpolation ("LINEAR" | "STEP" | "CUBICSPLINE"), key times and flattened values.
pub struct ChannelSpec {
    pub node: usize,
    pub path: &'static str,
    pub interpolation: &'static str,
    pub times: Vec<f32>,
    pub values: Vec<f32>,
}

impl GltfWriter {
    pub fn new(stem: &str) -> Self {
        GltfWriter {
            bin: vec![],
            buffer_views: vec![],
            accessors: vec![],
            meshes: vec![],
            materials: vec![],
            images: vec![],
            textures: vec![],
            nodes: vec![],
            animations: vec![],
            texture_files: vec![],
            root_children: vec![],
            stem: stem.into(),
        }
    }

    fn push_view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        let mut v = json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.buffer_views.push(v);
        self.buffer_views.len() - 1
    }

    fn push_f32_accessor(
        &mut self,
        data: &[f32],
        comps: usize,
        ty: &str,
        target: Option<u32>,
        minmax: bool,
    ) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.push_view(&bytes, target);
        let mut acc = json!({"bufferView": view, "componentType": 5126, "count": data.len() / comps, "type": ty});
        if minmax {
            let mut lo = vec![f32::INFINITY; comps];
            let mut hi = vec![f32::NEG_INFINITY; comps];
            for c in data.chunks_exact(comps) {
                for k in 0..comps {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            acc["min"] = json!(lo);
            acc["max"] = json!(hi);
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }

    /// A material: linear base colour, optional texture, LiDAR reflectivity in `extras`.
    pub fn material(
        &mut self,
        name: &str,
        color: [f32; 3],
        texture: Option<usize>,
        reflectivity: f32,
    ) -> usize {
        let mut pbr = json!({"baseColorFactor": [color[0], color[1], color[2], 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.9});
        if let Some(t) = texture {
            pbr["baseColorTexture"] = json!({"index": t});
        }
        self.materials.push(json!({
            "name": name, "pbrMetallicRoughness": pbr, "doubleSided": true,
            "extras": {"lidar_reflectivity": reflectivity}
        }));
        self.materials.len() - 1
    }

    /// A PNG texture stored beside the .gltf as `<stem>_<name>.png`.
    pub fn texture_png(&mut self, name: &str, png: Vec<u8>) -> usize {
        let file = format!("{}_{name}.png", self.stem);
        self.images.push(json!({"uri": file, "name": name}));
        self.texture_files.push((file, png));
        if self.textures.is_empty() {
            // sampler 0: linear filtering, repeat wrapping
        }
        self.textures
            .push(json!({"source": self.images.len() - 1, "sampler": 0}));
        self.textures.len() - 1
    }

    /// A mesh with one primitive per (builder, material).
    pub fn mesh(&mut self, name: &str, parts: &[(&MeshBuilder, usize)]) -> Option<usize> {
        let mut prims = vec![];
        for (b, mat) in parts.iter().filter(|(b, _)| !b.is_empty()) {
            let pos: Vec<f32> = b.positions.iter().flat_map(|p| p.to_array()).collect();
            let nrm: Vec<f32> = b.normals.iter().flat_map(|p| p.to_array()).collect();
            let uv: Vec<f32> = b.uvs.iter().flat_map(|p| p.to_array()).collect();
            let p = self.push_f32_accessor(&pos, 3, "VEC3", Some(34962), true);
            let n = self.push_f32_accessor(&nrm, 3, "VEC3", Some(34962), false);
            let t = self.push_f32_accessor(&uv, 2, "VEC2", Some(34962), false);
            let ib: Vec<u8> = b.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
            let iv = self.push_view(&ib, Some(34963));
            self.accessors.push(json!({"bufferView": iv, "componentType": 5125, "count": b.indices.len(), "type": "SCALAR"}));
            let ia = self.accessors.len() - 1;
            prims.push(json!({"attributes": {"POSITION": p, "NORMAL": n, "TEXCOORD_0": t}, "indices": ia, "material": mat, "mode": 4}));
        }
        if prims.is_empty() {
            return None;
        }
        self.meshes.push(json!({"name": name, "primitives": prims}));
        Some(self.meshes.len() - 1)
    }

    /// A node; `parent` None puts it under the scene root.
    pub fn node(
        &mut self,
        name: &str,
        mesh: Option<usize>,
        translation: Vec3,
        rotation: Quat,
        parent: Option<usize>,
    ) -> usize {
        let mut n = json!({"name": name, "translation": translation.to_array(), "rotation": rotation.to_array()});
        if let Some(m) = mesh {
            n["mesh"] = json!(m);
        }
        self.nodes.push(n);
        let id = self.nodes.len() - 1;
        match parent {
            None => self.root_children.push(id),
            Some(p) => {
                let children = self.nodes[p]
                    .as_object_mut()
                    .unwrap()
                    .entry("children")
                    .or_insert(json!([]));
                children.as_array_mut().unwrap().push(json!(id));
            }
        }
        id
    }

    pub fn animation(&mut self, name: &str, channels: Vec<ChannelSpec>) {
        let mut samplers = vec![];
        let mut chans = vec![];
        for (i, c) in channels.into_iter().enumerate() {
            let comps = match c.path {
                "rotation" => 4,
                _ => 3,
            };
            let input = self.push_f32_accessor(&c.times, 1, "SCALAR", None, true);
            let ty = if comps == 4 { "VEC4" } else { "VEC3" };
            let output = self.push_f32_accessor(&c.values, comps, ty, None, false);
            samplers
                .push(json!({"input": input, "output": output, "interpolation": c.interpolation}));
            chans.push(json!({"sampler": i, "target": {"node": c.node, "path": c.path}}));
        }
        self.animations
            .push(json!({"name": name, "samplers": samplers, "channels": chans}));
    }

    /// Writes `<dir>/<stem>.gltf`, `<stem>.bin` and the textures. Returns the .gltf path.
    pub fn write(
        mut self,
        dir: &Path,
        extras: Value,
    ) -> Result<std::path::PathBuf, unicalib_core::error::IoError> {
        // Root: Z-up content to glTF's Y-up (-90 degrees about x).
        let root = json!({
            "name": "unicalib_zup_to_yup",
            "rotation": Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2).to_array(),
            "children": self.root_children,
        });
        self.nodes.push(root);
        let root_id = self.nodes.len() - 1;
        let bin_name = format!("{}.bin", self.stem);
        let mut doc = json!({
            "asset": {"version": "2.0", "generator": format!("unicalib {}", env!("CARGO_PKG_VERSION"))},
            "scene": 0,
            "scenes": [{"nodes": [root_id], "extras": extras}],
            "nodes": self.nodes,
            "meshes": self.meshes,
            "materials": self.materials,
            "accessors": self.accessors,
            "bufferViews": self.buffer_views,
            "buffers": [{"uri": bin_name, "byteLength": self.bin.len()}],
        });
        if !self.textures.is_empty() {
            doc["images"] = json!(self.images);
            doc["textures"] = json!(self.textures);
            doc["samplers"] =
                json!([{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]);
        }
        if !self.animations.is_empty() {
            doc["animations"] = json!(self.animations);
        }
        for (file, png) in &self.texture_files {
            write_atomic(&dir.join(file), png)?;
        }
        write_atomic(&dir.join(&bin_name), &self.bin)?;
        let path = dir.join(format!("{}.gltf", self.stem));
        let text = serde_json::to_string(&doc).expect("JSON serialises");
        write_atomic(&path, text.as_bytes())?;
        Ok(path)
    }
}

/// Encodes an RGB8 image as PNG bytes.
pub fn png_bytes(width: u32, height: u32, rgb: Vec<u8>) -> Vec<u8> {
    let img = image::RgbImage::from_raw(width, height, rgb).expect("size matches");
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("PNG encodes to memory");
    out.into_inner()
}
