//! glTF 2.0 loading (`.gltf` + `.bin` + images, or `.glb`) into a [`Scene`].
//!
//! What is read: the default scene's node hierarchy with TRS or matrix transforms; triangle
//! primitives (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN; indexed or not); base colour factor and
//! texture (UV set 0); `extras.lidar_reflectivity` on materials; translation, rotation and
//! scale animation channels; skins (every JOINTS_n / WEIGHTS_n set, inverse bind matrices),
//! rendered by linear-blend skinning ([`super::skin`]). What is skipped with a warning: points
//! and lines, unreadable textures (the material falls back to its factor). What is an error:
//! unparsable JSON, missing or truncated buffers, accessors that point outside their buffers,
//! indices past the vertex count, bad animation keys, a skin whose joints lie outside the scene
//! or whose weights do not sum to one, morph targets with a nonzero or animated weight (not
//! rendered: refused rather than drawn in a shape the file does not mean; at weight 0 they
//! are left out with a warning), a scene without triangles.
//!
//! glTF is Y-up; unicalib's world is Z-up (see the crate docs): every root node is placed below
//! a fixed rotation of +90 degrees about x, so a glTF point (x, y, z) lands at (x, -z, y).
use super::animation::{Channel, Interpolation, Keys, Trs};
use super::material::{Material, Texture};
use super::mesh::{TriAttr, MAX_COORDINATE};
use super::skin::{SkinnedMeshData, INFLUENCES_PER_SET};
use super::{MeshData, Node, Scene, SceneBuilder};
use crate::error::SceneError;
use glam::{Affine3A, Mat4, Quat, Vec2, Vec3, Vec3A};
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
    // gltf-json's validation indexes a primitive's POSITION accessor before checking that it
    // exists: indices are checked first, then the document is validated.
    let unchecked = gltf::Gltf::from_slice_without_validation(&file).map_err(read_err)?;
    check_before_validation(&unchecked.document, path)?;
    let gltf = gltf::Gltf {
        document: gltf::Document::from_json(unchecked.document.into_json()).map_err(read_err)?,
        blob: unchecked.blob,
    };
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
    check_unvalidated(doc)?;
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
    // Skinned meshes wait for the whole hierarchy: their joints may come later.
    let mut skinned: Vec<(gltf::Node, gltf::Skin)> = vec![];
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
        match (node.mesh(), node.skin()) {
            (Some(_), Some(skin)) => skinned.push((node.clone(), skin)),
            (Some(mesh), None) => {
                let w = node.weights().or(mesh.weights()).unwrap_or(&[]);
                let v = read_mesh(&mesh, &buffers, default_material, false, w, &mut b.warnings)?;
                if !v.corners.is_empty() {
                    b.add_mesh(me, v.rigid());
                }
            }
            _ => {}
        }
        for child in node.children() {
            stack.push((child, Some(me)));
        }
    }

    for (node, skin) in skinned {
        let mesh = node.mesh().expect("collected with a mesh");
        let w = node.weights().or(mesh.weights()).unwrap_or(&[]);
        let v = read_mesh(&mesh, &buffers, default_material, true, w, &mut b.warnings)?;
        if !v.corners.is_empty() {
            let data = read_skin(&node, &skin, v, &buffers, &our_index)?;
            b.add_skinned_mesh(data);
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
            check_accessor_of(&sampler.input(), &buffers, kinds::KEY_TIMES).map_err(&err)?;
            let output = match ch.target().property() {
                gltf::animation::Property::Translation | gltf::animation::Property::Scale => {
                    kinds::VEC3_KEYS
                }
                gltf::animation::Property::Rotation => kinds::ROTATION_KEYS,
                gltf::animation::Property::MorphTargetWeights => {
                    return Err(err(
                        "animates morph-target weights, which unicalib does not render".into(),
                    ));
                }
            };
            check_accessor_of(&sampler.output(), &buffers, output).map_err(&err)?;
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
                // Refused above; kept as an error, not a panic, whatever the reader does.
                Some(ReadOutputs::MorphTargetWeights(_)) => {
                    return Err(err("animates morph-target weights".into()))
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

/// What gltf-json's validation itself assumes: a primitive's attribute, index and
/// morph-target accessors exist.
fn check_before_validation(doc: &gltf::Document, path: &Path) -> Result<(), SceneError> {
    let json = doc.as_json();
    let n = json.accessors.len();
    for (mi, m) in json.meshes.iter().enumerate() {
        for (pi, p) in m.primitives.iter().enumerate() {
            let targets = (p.targets.iter().flatten())
                .flat_map(|t| [&t.positions, &t.normals, &t.tangents])
                .flatten();
            let indices = (p.attributes.values())
                .chain(p.indices.iter())
                .chain(targets)
                .map(|i| i.value());
            if let Some(bad) = indices.into_iter().find(|&i| i >= n) {
                return Err(SceneError::Accessor {
                    accessor: bad,
                    mesh: m.name.clone(),
                    reason: format!(
                        "{}: mesh {mi} primitive {pi} names accessor {bad}; the file has {n}",
                        path.display()
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Checks what gltf-json's validation leaves out and the gltf crate then unwraps: an animation
/// channel's target node and property.
fn check_unvalidated(doc: &gltf::Document) -> Result<(), SceneError> {
    let json = doc.as_json();
    for (animation, a) in json.animations.iter().enumerate() {
        for (channel, c) in a.channels.iter().enumerate() {
            let err = |reason: String| SceneError::Animation {
                animation,
                channel,
                reason,
            };
            let node = c.target.node.value();
            if node >= json.nodes.len() {
                return Err(err(format!(
                    "targets node {node}; the file has {}",
                    json.nodes.len()
                )));
            }
            if matches!(c.target.path, gltf::json::validation::Checked::Invalid) {
                return Err(err("targets an unknown property".into()));
            }
        }
    }
    Ok(())
}

/// The component types and shapes the glTF specification allows for what an accessor holds:
/// the gltf crate's readers assume them (an unexpected type is `unreachable!` there), and
/// gltf-json's validation does not check them.
mod kinds {
    use gltf::accessor::{DataType as T, Dimensions as D};
    pub type Kind = (&'static [T], D);
    pub const POSITION: Kind = (&[T::F32], D::Vec3);
    pub const TEXCOORD: Kind = (&[T::F32, T::U8, T::U16], D::Vec2);
    pub const INDICES: Kind = (&[T::U8, T::U16, T::U32], D::Scalar);
    pub const JOINTS: Kind = (&[T::U8, T::U16], D::Vec4);
    pub const WEIGHTS: Kind = (&[T::F32, T::U8, T::U16], D::Vec4);
    pub const INVERSE_BIND: Kind = (&[T::F32], D::Mat4);
    pub const KEY_TIMES: Kind = (&[T::F32], D::Scalar);
    pub const VEC3_KEYS: Kind = (&[T::F32], D::Vec3);
    pub const ROTATION_KEYS: Kind = (&[T::F32, T::I8, T::U8, T::I16, T::U16], D::Vec4);
}

/// [`check_accessor`], and that the accessor holds what `kind` says.
fn check_accessor_of(
    acc: &gltf::Accessor,
    buffers: &[gltf::buffer::Data],
    (types, dims): kinds::Kind,
) -> Result<(), String> {
    if !types.contains(&acc.data_type()) || acc.dimensions() != dims {
        return Err(format!(
            "accessor {} holds {:?} {:?}, where {:?} of {:?} belong",
            acc.index(),
            acc.dimensions(),
            acc.data_type(),
            dims,
            types
        ));
    }
    check_accessor(acc, buffers)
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

/// A mesh's primitives merged: vertices, triangles by vertex index, and for a skinned mesh the
/// joint influences of every vertex.
#[derive(Default)]
struct MeshVertices {
    positions: Vec<Vec3A>,
    corners: Vec<[u32; 3]>,
    attrs: Vec<TriAttr>,
    /// (joint slot, weight) sets of four per vertex, `sets` of them.
    influences: Vec<[(u16, f32); INFLUENCES_PER_SET]>,
    sets: usize,
}

impl MeshVertices {
    /// The triangles themselves, for a mesh its node places rigidly.
    fn rigid(self) -> MeshData {
        let p = &self.positions;
        let tris = (self.corners.iter())
            .map(|c| Triangle {
                v0: p[c[0] as usize],
                v1: p[c[1] as usize],
                v2: p[c[2] as usize],
            })
            .collect();
        MeshData {
            tris,
            attrs: self.attrs,
        }
    }
}

fn read_mesh(
    mesh: &gltf::Mesh,
    buffers: &[gltf::buffer::Data],
    default_material: u32,
    skinned: bool,
    morph_weights: &[f32],
    warnings: &mut Vec<String>,
) -> Result<MeshVertices, SceneError> {
    let mut out = MeshVertices::default();
    let mesh_name = mesh.name().map(str::to_string);
    let acc_err = |acc: &gltf::Accessor, reason: String| SceneError::Accessor {
        accessor: acc.index(),
        mesh: mesh_name.clone(),
        reason,
    };
    // Sets of joint influences: the most any triangle primitive of the mesh has.
    let sets_of = |prim: &gltf::Primitive| {
        (0..)
            .take_while(|&s| prim.get(&gltf::Semantic::Joints(s)).is_some())
            .count()
    };
    out.sets = mesh.primitives().map(|p| sets_of(&p)).max().unwrap_or(0);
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
        if prim.morph_targets().next().is_some() {
            if let Some(w) = morph_weights.iter().find(|w| **w != 0.0) {
                return Err(acc_err(
                    &pos_acc,
                    format!("primitive {pi} has morph targets weighted {w}: unicalib does not render morph targets"),
                ));
            }
            warnings.push(format!(
                "mesh {:?} primitive {pi}: morph targets at weight 0 left out",
                mesh_name.as_deref().unwrap_or("unnamed")
            ));
        }
        check_accessor_of(&pos_acc, buffers, kinds::POSITION).map_err(|r| acc_err(&pos_acc, r))?;
        if let Some(idx) = prim.indices() {
            check_accessor_of(&idx, buffers, kinds::INDICES).map_err(|r| acc_err(&idx, r))?;
        }
        let uv_acc = prim.get(&gltf::Semantic::TexCoords(0));
        if let Some(a) = &uv_acc {
            check_accessor_of(a, buffers, kinds::TEXCOORD).map_err(|r| acc_err(a, r))?;
        }
        let reader = prim.reader(|buf| buffers.get(buf.index()).map(|d| &d[..]));
        let positions: Vec<Vec3A> = reader
            .read_positions()
            .ok_or_else(|| acc_err(&pos_acc, "positions unreadable".into()))?
            .map(Vec3A::from)
            .collect();
        if let Some((i, v)) = (positions.iter().enumerate())
            .find(|(_, v)| !v.is_finite() || v.abs().max_element() > MAX_COORDINATE)
        {
            return Err(acc_err(
                &pos_acc,
                format!("vertex {i} at {v} is not finite or lies beyond {MAX_COORDINATE} m"),
            ));
        }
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
        if skinned {
            if sets_of(&prim) == 0 {
                return Err(acc_err(
                    &pos_acc,
                    format!("primitive {pi} of a skinned mesh has no JOINTS_0 / WEIGHTS_0"),
                ));
            }
            let mut rows = vec![[(0u16, 0f32); INFLUENCES_PER_SET]; positions.len() * out.sets];
            for set in 0..sets_of(&prim) {
                let (Some(ja), Some(wa)) = (
                    prim.get(&gltf::Semantic::Joints(set as u32)),
                    prim.get(&gltf::Semantic::Weights(set as u32)),
                ) else {
                    return Err(acc_err(
                        &pos_acc,
                        format!("primitive {pi}: JOINTS_{set} without WEIGHTS_{set}"),
                    ));
                };
                check_accessor_of(&ja, buffers, kinds::JOINTS).map_err(|r| acc_err(&ja, r))?;
                check_accessor_of(&wa, buffers, kinds::WEIGHTS).map_err(|r| acc_err(&wa, r))?;
                let joints: Vec<[u16; 4]> = (reader.read_joints(set as u32))
                    .ok_or_else(|| acc_err(&ja, "joints unreadable".into()))?
                    .into_u16()
                    .collect();
                let weights: Vec<[f32; 4]> = (reader.read_weights(set as u32))
                    .ok_or_else(|| acc_err(&wa, "weights unreadable".into()))?
                    .into_f32()
                    .collect();
                if joints.len() != positions.len() || weights.len() != positions.len() {
                    return Err(acc_err(
                        &ja,
                        format!(
                            "{} joint and {} weight entries in set {set} for {} vertices",
                            joints.len(),
                            weights.len(),
                            positions.len()
                        ),
                    ));
                }
                for (v, (j, w)) in joints.iter().zip(&weights).enumerate() {
                    rows[v * out.sets + set] = std::array::from_fn(|k| (j[k], w[k]));
                }
            }
            out.influences.extend(rows);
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
        let base = u32::try_from(out.positions.len())
            .ok()
            .filter(|b| b.checked_add(positions.len() as u32).is_some())
            .ok_or_else(|| acc_err(&pos_acc, "more than 2^32 vertices in one mesh".into()))?;
        for c in corners {
            let uv = uvs.as_ref().map_or([Vec2::ZERO; 3], |u| {
                [u[c[0] as usize], u[c[1] as usize], u[c[2] as usize]]
            });
            out.corners.push(c.map(|i| base + i));
            out.attrs.push(TriAttr { uv, material });
        }
        out.positions.extend(positions);
    }
    Ok(out)
}

/// A skinned mesh's joints (as scene nodes) and inverse bind matrices, joined to its vertices.
fn read_skin(
    node: &gltf::Node,
    skin: &gltf::Skin,
    v: MeshVertices,
    buffers: &[gltf::buffer::Data],
    our_index: &[Option<usize>],
) -> Result<SkinnedMeshData, SceneError> {
    let bad = |reason: String| SceneError::Skin {
        mesh: node.index(),
        reason: format!(
            "node {} ({}), skin {}: {reason}",
            node.index(),
            node.name().unwrap_or("unnamed"),
            skin.index()
        ),
    };
    let joints: Vec<usize> = skin
        .joints()
        .map(|j| {
            our_index.get(j.index()).copied().flatten().ok_or_else(|| {
                bad(format!(
                    "joint node {} is not in the rendered scene",
                    j.index()
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    if joints.is_empty() || joints.len() > u16::MAX as usize {
        return Err(bad(format!("{} joints", joints.len())));
    }
    let inverse_bind: Vec<Affine3A> = match skin.inverse_bind_matrices() {
        None => vec![Affine3A::IDENTITY; joints.len()],
        Some(acc) => {
            check_accessor_of(&acc, buffers, kinds::INVERSE_BIND).map_err(&bad)?;
            if acc.count() != joints.len() {
                return Err(bad(format!(
                    "{} inverse bind matrices for {} joints",
                    acc.count(),
                    joints.len()
                )));
            }
            let reader = skin.reader(|buf| buffers.get(buf.index()).map(|d| &d[..]));
            let mats = (reader.read_inverse_bind_matrices())
                .ok_or_else(|| bad("inverse bind matrices unreadable".into()))?;
            mats.enumerate()
                .map(|(i, m)| {
                    let m = Mat4::from_cols_array_2d(&m);
                    let last = m.row(3);
                    if !m.is_finite() || (last - glam::Vec4::W).abs().max_element() > 1e-5 {
                        return Err(bad(format!(
                            "inverse bind matrix {i} is not a finite affine transform"
                        )));
                    }
                    Ok(Affine3A::from_mat4(m))
                })
                .collect::<Result<_, _>>()?
        }
    };
    // Slots whose weight is zero need not name a joint; a weighted slot must.
    let k = v.sets * INFLUENCES_PER_SET;
    let mut influences: Vec<(u16, f32)> = v.influences.into_iter().flatten().collect();
    for (vi, row) in influences.chunks_exact_mut(k).enumerate() {
        if let Some(&(j, w)) = row
            .iter()
            .find(|(j, w)| *w != 0.0 && *j as usize >= joints.len())
        {
            return Err(bad(format!(
                "vertex {vi} weighs joint {j} ({w}) of {}",
                joints.len()
            )));
        }
        // Exporters round weights; within 1% of one they are renormalised, as viewers do.
        let sum: f32 = row.iter().map(|(_, w)| *w).sum();
        if row.iter().any(|(_, w)| !w.is_finite() || *w < 0.0) || (sum - 1.0).abs() > 0.01 {
            return Err(bad(format!("vertex {vi}: weights sum to {sum}, not 1")));
        }
        row.iter_mut().for_each(|(_, w)| *w /= sum);
    }
    // SceneBuilder::build validates the whole (SkinnedMeshData::validate).
    Ok(SkinnedMeshData {
        positions: v.positions,
        influences,
        influences_per_vertex: k,
        corners: v.corners,
        attrs: v.attrs,
        joints,
        inverse_bind,
    })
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
