//! glTF 2.0 loading (`.gltf` + `.bin` + images, or `.glb`) into a [`Scene`].
//!
//! What is read: the default scene's node hierarchy with TRS or matrix transforms; triangle
//! primitives (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN; indexed or not); base colour factor and
//! texture (UV set 0); `extras.lidar_reflectivity` on materials; translation, rotation and
//! scale animation channels. What is skipped with a warning: points and lines, morph-target
//! weights, unreadable textures (the material falls back to its factor). What is an error:
//! unparsable JSON, missing or truncated buffers, accessors that point outside their buffers,
//! indices past the vertex count, bad animation keys, a scene without triangles.
//!
//! glTF is Y-up; unicalib's world is Z-up (see the crate docs): every root node is placed below
//! a fixed rotation of +90 degrees about x, so a glTF point (x, y, z) lands at (x, -z, y).
use super::animation::{Channel, Interpolation, Keys, Trs};
use super::material::{Material, Texture};
use super::mesh::TriAttr;
use super::{MeshData, Node, Scene, SceneBuilder};
use crate::error::SceneError;
use glam::{Affine3A, Quat, Vec2, Vec3, Vec3A};
use gltf::mesh::Mode;
use obvhs::triangle::Triangle;
use std::path::Path;
use unicalib_core::hash::fnv1a64;

/// World (Z-up) from glTF (Y-up).
pub fn world_from_gltf() -> Affine3A {
    Affine3A::from_rotation_x(std::f32::consts::FRAC_PI_2)
}

/// Loads a glTF 2.0 file. Warnings (skipped parts) are in `Scene::warnings`.
pub fn load_gltf(path: &Path) -> Result<Scene, SceneError> {
    let read_err = |source| SceneError::Read {
        path: path.to_path_buf(),
        source,
    };
    // Read once: the bytes are parsed and go into the scene's digest.
    let file = std::fs::read(path).map_err(|e| read_err(gltf::Error::Io(e)))?;
    let gltf = gltf::Gltf::from_slice(&file).map_err(read_err)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone()).map_err(
        |e| match e {
            gltf::Error::BufferLength {
                buffer,
                expected,
                actual,
            } => SceneError::Buffer {
                path: path.to_path_buf(),
                index: buffer,
                reason: format!("truncated: {actual} bytes, {expected} declared"),
            },
            other => SceneError::Read {
                path: path.to_path_buf(),
                source: other,
            },
        },
    )?;
    let doc = &gltf.document;
    let mut b = SceneBuilder::new();
    b.root = world_from_gltf();
    // What the scene is made of, byte for byte: the file, its buffers and its images.
    let mut digest = vec![fnv1a64(&file)];
    digest.extend(buffers.iter().map(|d| fnv1a64(d)));

    // Textures: each glTF image decoded once; failures fall back to the factor.
    let mut image_to_texture = vec![None; doc.images().count()];
    for image in doc.images() {
        match decode_image(&image, base, &buffers, &mut digest) {
            Ok(tex) => {
                b.textures.push(tex);
                image_to_texture[image.index()] = Some(b.textures.len() - 1);
            }
            Err(reason) => b.warnings.push(format!(
                "image {} ({}): {reason}; materials using it fall back to their colour factor",
                image.index(),
                image.name().unwrap_or("unnamed")
            )),
        }
    }

    for m in doc.materials() {
        let pbr = m.pbr_metallic_roughness();
        let f = pbr.base_color_factor();
        let mut mat = Material::new(m.name().unwrap_or("unnamed"), Vec3::new(f[0], f[1], f[2]));
        if let Some(info) = pbr.base_color_texture() {
            if info.tex_coord() != 0 {
                b.warnings.push(format!(
                    "material {:?}: base colour texture uses UV set {}, only set 0 is read",
                    mat.name,
                    info.tex_coord()
                ));
            }
            mat.texture = image_to_texture
                .get(info.texture().source().index())
                .copied()
                .flatten();
        }
        if let Some(r) = m
            .extras()
            .as_ref()
            .and_then(|raw| serde_json::from_str::<serde_json::Value>(raw.get()).ok())
            .and_then(|v| v.get("lidar_reflectivity").and_then(|x| x.as_f64()))
        {
            mat.lidar_reflectivity = (r as f32).clamp(0.0, 1.0);
        }
        b.add_material(mat);
    }
    let default_material = b.add_material(Material::new("default", Vec3::splat(0.6)));

    // Nodes reachable from the default (or first) scene, parents recorded on the way down.
    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| SceneError::Empty {
            path: path.to_path_buf(),
        })?;
    let mut our_index = vec![None; doc.nodes().count()];
    let mut stack: Vec<(gltf::Node, Option<usize>)> = scene.nodes().map(|n| (n, None)).collect();
    let mut visited = 0usize;
    while let Some((node, parent)) = stack.pop() {
        visited += 1;
        if our_index[node.index()].is_some() || visited > 4 * our_index.len() + 16 {
            return Err(SceneError::Node {
                node: node.index(),
                reason: "node is reached twice (it has two parents or the hierarchy loops)".into(),
            });
        }
        let (t, r, s) = node.transform().decomposed();
        let rest = Trs {
            translation: Vec3::from(t),
            rotation: Quat::from_array(r).normalize(),
            scale: Vec3::from(s),
        };
        if !rest.translation.is_finite() || !rest.rotation.is_finite() || !rest.scale.is_finite() {
            return Err(SceneError::Node {
                node: node.index(),
                reason: "non-finite transform".into(),
            });
        }
        b.nodes.push(Node {
            name: node.name().map(str::to_string),
            parent,
            rest,
        });
        let me = b.nodes.len() - 1;
        our_index[node.index()] = Some(me);
        if let Some(mesh) = node.mesh() {
            let data = read_mesh(&mesh, &buffers, default_material, &mut b.warnings)?;
            if !data.tris.is_empty() {
                b.add_mesh(me, data);
            }
        }
        for child in node.children() {
            stack.push((child, Some(me)));
        }
    }

    for anim in doc.animations() {
        for (ci, ch) in anim.channels().enumerate() {
            let err = |reason: String| SceneError::Animation {
                animation: anim.index(),
                channel: ci,
                reason,
            };
            let Some(node) = our_index.get(ch.target().node().index()).copied().flatten() else {
                continue; // targets a node outside the rendered scene
            };
            let sampler = ch.sampler();
            check_accessor(&sampler.input(), &buffers).map_err(&err)?;
            check_accessor(&sampler.output(), &buffers).map_err(&err)?;
            let interpolation = match sampler.interpolation() {
                gltf::animation::Interpolation::Linear => Interpolation::Linear,
                gltf::animation::Interpolation::Step => Interpolation::Step,
                gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
            };
            let reader = ch.reader(|buf| buffers.get(buf.index()).map(|d| &d[..]));
            let times: Vec<f32> = reader
                .read_inputs()
                .ok_or_else(|| err("no key times".into()))?
                .collect();
            use gltf::animation::util::ReadOutputs;
            let keys = match reader.read_outputs() {
                Some(ReadOutputs::Translations(it)) => {
                    Keys::Translation(it.map(Vec3::from).collect())
                }
                Some(ReadOutputs::Scales(it)) => Keys::Scale(it.map(Vec3::from).collect()),
                Some(ReadOutputs::Rotations(it)) => {
                    Keys::Rotation(it.into_f32().map(Quat::from_array).collect())
                }
                Some(ReadOutputs::MorphTargetWeights(_)) => {
                    b.warnings.push(format!(
                        "animation {} channel {ci}: morph-target weights are not supported, skipped",
                        anim.index()
                    ));
                    continue;
                }
                None => return Err(err("no key values".into())),
            };
            let channel = Channel::new(node, interpolation, times, keys).map_err(&err)?;
            b.channels.push(channel);
        }
    }
    let mut scene = b.build(path)?;
    let bytes: Vec<u8> = digest.iter().flat_map(|d| d.to_le_bytes()).collect();
    scene.source_digest = fnv1a64(&bytes);
    Ok(scene)
}

/// Checks that an accessor's bytes lie inside its buffer view and the view inside its buffer,
/// so reading it cannot go out of bounds.
fn check_accessor(acc: &gltf::Accessor, buffers: &[gltf::buffer::Data]) -> Result<(), String> {
    let too_big = || format!("accessor {}: its sizes overflow", acc.index());
    let Some(view) = acc.view() else {
        let Some(sparse) = acc.sparse() else {
            return Err(format!("accessor {} has no buffer view", acc.index()));
        };
        // Without a view the dense part is all zeros the reader allocates: its size must be
        // one the file could describe, not a count that asks for gigabytes.
        let total: usize = buffers.iter().map(|b| b.len()).sum();
        let dense = (acc.count().checked_mul(acc.size())).ok_or_else(too_big)?;
        if dense > total {
            return Err(format!(
                "accessor {} (sparse, no buffer view) declares {} elements ({dense} bytes), more than the file's buffers hold ({total} bytes)",
                acc.index(),
                acc.count()
            ));
        }
        if sparse.count() > acc.count() {
            return Err(format!(
                "accessor {}: {} sparse elements of {}",
                acc.index(),
                sparse.count(),
                acc.count()
            ));
        }
        let index_size = match sparse.indices().index_type() {
            gltf::accessor::sparse::IndexType::U8 => 1,
            gltf::accessor::sparse::IndexType::U16 => 2,
            gltf::accessor::sparse::IndexType::U32 => 4,
        };
        let parts = [
            (
                sparse.indices().view(),
                sparse.indices().offset(),
                index_size,
            ),
            (sparse.values().view(), sparse.values().offset(), acc.size()),
        ];
        for (v, offset, size) in parts {
            let need = (sparse.count().checked_mul(size))
                .and_then(|n| n.checked_add(offset))
                .ok_or_else(too_big)?;
            check_view(&v, buffers)?;
            if need > v.length() {
                return Err(format!(
                    "accessor {}: its sparse part needs {need} bytes of buffer view {}, which has {}",
                    acc.index(),
                    v.index(),
                    v.length()
                ));
            }
        }
        return Ok(());
    };
    check_view(&view, buffers)?;
    if acc.count() > 0 {
        let elem = acc.size();
        let stride = view.stride().unwrap_or(elem).max(elem);
        let need = (stride.checked_mul(acc.count() - 1))
            .and_then(|n| n.checked_add(acc.offset()))
            .and_then(|n| n.checked_add(elem))
            .ok_or_else(too_big)?;
        if need > view.length() {
            return Err(format!(
                "accessor {} needs {need} bytes, its view has {}",
                acc.index(),
                view.length()
            ));
        }
    }
    Ok(())
}

/// A buffer view must lie inside its buffer.
fn check_view(view: &gltf::buffer::View, buffers: &[gltf::buffer::Data]) -> Result<(), String> {
    let buf = buffers
        .get(view.buffer().index())
        .ok_or_else(|| format!("buffer {} missing", view.buffer().index()))?;
    let end = view.offset().checked_add(view.length());
    if end.is_none_or(|end| end > buf.len()) {
        return Err(format!(
            "buffer view {} (bytes {}..{}) lies outside buffer {} ({} bytes)",
            view.index(),
            view.offset(),
            view.offset().saturating_add(view.length()),
            view.buffer().index(),
            buf.len()
        ));
    }
    Ok(())
}

fn read_mesh(
    mesh: &gltf::Mesh,
    buffers: &[gltf::buffer::Data],
    default_material: u32,
    warnings: &mut Vec<String>,
) -> Result<MeshData, SceneError> {
    let mut out = MeshData::default();
    let mesh_name = mesh.name().map(str::to_string);
    for (pi, prim) in mesh.primitives().enumerate() {
        let mode = prim.mode();
        if !matches!(
            mode,
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            warnings.push(format!(
                "mesh {:?} primitive {pi}: mode {mode:?} is not triangles, skipped",
                mesh_name.as_deref().unwrap_or("unnamed")
            ));
            continue;
        }
        let Some(pos_acc) = prim.get(&gltf::Semantic::Positions) else {
            warnings.push(format!(
                "mesh {mesh_name:?} primitive {pi}: no POSITION, skipped"
            ));
            continue;
        };
        let acc_err = |acc: &gltf::Accessor, reason: String| SceneError::Accessor {
            accessor: acc.index(),
            mesh: mesh_name.clone(),
            reason,
        };
        check_accessor(&pos_acc, buffers).map_err(|r| acc_err(&pos_acc, r))?;
        if let Some(idx) = prim.indices() {
            check_accessor(&idx, buffers).map_err(|r| acc_err(&idx, r))?;
        }
        let uv_acc = prim.get(&gltf::Semantic::TexCoords(0));
        if let Some(a) = &uv_acc {
            check_accessor(a, buffers).map_err(|r| acc_err(a, r))?;
        }
        let reader = prim.reader(|buf| buffers.get(buf.index()).map(|d| &d[..]));
        let positions: Vec<Vec3A> = reader
            .read_positions()
            .ok_or_else(|| acc_err(&pos_acc, "positions unreadable".into()))?
            .map(Vec3A::from)
            .collect();
        let uvs: Option<Vec<Vec2>> = reader
            .read_tex_coords(0)
            .map(|t| t.into_f32().map(Vec2::from).collect());
        if let Some(u) = &uvs {
            if u.len() != positions.len() {
                return Err(acc_err(
                    uv_acc.as_ref().unwrap(),
                    format!("{} UVs for {} vertices", u.len(), positions.len()),
                ));
            }
        }
        let indices: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..positions.len() as u32).collect(),
        };
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(acc_err(
                &prim.indices().unwrap_or(pos_acc.clone()),
                format!("index {bad} past the {} vertices", positions.len()),
            ));
        }
        let corners: Vec<[u32; 3]> = match mode {
            Mode::Triangles => indices
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect(),
            Mode::TriangleStrip => (2..indices.len())
                .map(|i| {
                    if i % 2 == 0 {
                        [indices[i - 2], indices[i - 1], indices[i]]
                    } else {
                        [indices[i - 1], indices[i - 2], indices[i]]
                    }
                })
                .collect(),
            _ => (2..indices.len())
                .map(|i| [indices[0], indices[i - 1], indices[i]])
                .collect(),
        };
        let material = prim
            .material()
            .index()
            .map_or(default_material, |i| i as u32);
        for c in corners {
            out.tris.push(Triangle {
                v0: positions[c[0] as usize],
                v1: positions[c[1] as usize],
                v2: positions[c[2] as usize],
            });
            let uv = uvs.as_ref().map_or([Vec2::ZERO; 3], |u| {
                [u[c[0] as usize], u[c[1] as usize], u[c[2] as usize]]
            });
            out.attrs.push(TriAttr { uv, material });
        }
    }
    Ok(out)
}

/// Decodes one image; the digest of its bytes goes into `digest` (also when it does not decode).
fn decode_image(
    image: &gltf::Image,
    base: &Path,
    buffers: &[gltf::buffer::Data],
    digest: &mut Vec<u64>,
) -> Result<Texture, String> {
    let bytes: Vec<u8> = match image.source() {
        gltf::image::Source::View { view, .. } => {
            let buf = buffers.get(view.buffer().index()).ok_or("buffer missing")?;
            let end = view.offset() + view.length();
            if end > buf.len() {
                return Err("image view lies outside its buffer".into());
            }
            buf[view.offset()..end].to_vec()
        }
        gltf::image::Source::Uri { uri, .. } => {
            if let Some(rest) = uri.strip_prefix("data:") {
                let b64 = rest
                    .split_once(";base64,")
                    .ok_or("data URI is not base64")?
                    .1;
                use base64::Engine;
                base64::engine::general_purpose::STANDARD
                    .decode(b64)
                    .map_err(|e| format!("bad base64: {e}"))?
            } else {
                let file = base.join(percent_decode(uri));
                std::fs::read(&file).map_err(|e| format!("cannot read {}: {e}", file.display()))?
            }
        }
    };
    digest.push(fnv1a64(&bytes));
    let img = image::load_from_memory(&bytes).map_err(|e| format!("cannot decode: {e}"))?;
    let rgb = img.to_rgb8();
    Texture::from_srgb8(rgb.width(), rgb.height(), rgb.as_raw()).ok_or_else(|| "empty image".into())
}

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            // Bytes, not a str slice: "%" before a multi-byte character must not split it.
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).ok();
            if let Some(v) = hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::percent_decode;

    #[test]
    fn percent_decoding_of_uris() {
        assert_eq!(percent_decode("my%20scene.bin"), "my scene.bin");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("a%zzb"), "a%zzb");
        // A '%' before a multi-byte character is kept, not a panic on a char boundary.
        assert_eq!(percent_decode("%aé.bin"), "%aé.bin");
        assert_eq!(percent_decode("caf%C3%A9.png"), "café.png");
    }
}
