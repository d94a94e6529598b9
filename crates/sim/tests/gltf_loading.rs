//! glTF loading: the bundled scene, animation through the loader, .glb, third-party files,
//! and every kind of bad input giving a clear error (never a panic).
use base64::Engine;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use unicalib_sim::scene::load_gltf;
use unicalib_sim::SceneError;

/// Copies the bundled scene (json, bin, textures) into a temp folder; returns the .gltf path.
fn copy_bundled(dir: &Path) -> PathBuf {
    let src = unicalib_core::bundled::scene().unwrap();
    for e in std::fs::read_dir(src.parent().unwrap()).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if name.starts_with("urban") {
            std::fs::copy(&p, dir.join(&name)).unwrap();
        }
    }
    dir.join("urban.gltf")
}

/// Little-endian f32 values as a buffer's bytes and its base64 data URI.
fn f32_buffer(values: &[f32]) -> (Vec<u8>, String) {
    let bin: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    (bin, uri)
}

fn edit_json(path: &Path, f: impl FnOnce(&mut Value)) {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_string(&v).unwrap()).unwrap();
}

#[test]
fn bundled_scene_loads_with_its_moving_objects() {
    let s = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    assert!(s.static_triangle_count() > 5000);
    assert!(s.dynamic_triangle_count() > 100);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let names: Vec<&str> = s.instances.iter().map(|i| i.name.as_str()).collect();
    assert!(
        names.contains(&"pedestrian") && names.contains(&"moving_car_1"),
        "{names:?}"
    );
    assert!(s.find_node("ego").is_some());
    assert!((s.duration - 20.0).abs() < 1e-4);
}

#[test]
fn animations_sample_through_the_loader_in_world_coordinates() {
    let s = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    // moving_car_1: LINEAR from x = -10 at 10 m/s towards -x, lane y = +2.5 (world, z up).
    let car = s.find_node("moving_car_1").unwrap();
    let p = s.node_world(car, 2.0).translation;
    assert!(
        (p.x + 30.0).abs() < 1e-3 && (p.y - 2.5).abs() < 1e-4 && p.z.abs() < 1e-4,
        "{p:?}"
    );
    // The pedestrian: CUBICSPLINE with tangents equal to the secant, so y = -9 + 1.3 t exactly.
    let ped = s.find_node("pedestrian").unwrap();
    let p = s.node_world(ped, 5.0).translation;
    assert!((p.y - (-9.0 + 1.3 * 5.0)).abs() < 1e-3, "{p:?}");
    // STEP heading: facing +y (yaw 90 deg) while crossing, -y after turning at 13.85 s.
    let fwd = |t: f64| s.node_world(ped, t).transform_vector3(glam::Vec3::X);
    assert!(fwd(3.0).y > 0.99 && fwd(16.0).y < -0.99);
    // Ego: 1 m/s^2 for 4 s from x = -80.
    let ego = s.find_node("ego").unwrap();
    assert!((s.node_world(ego, 2.0).translation.x + 76.0).abs() < 1e-3);
}

#[test]
fn glb_loads_like_gltf() {
    let dir = tempfile::tempdir().unwrap();
    let gltf = copy_bundled(dir.path());
    let mut doc: Value = serde_json::from_str(&std::fs::read_to_string(&gltf).unwrap()).unwrap();
    let bin = std::fs::read(dir.path().join("urban.bin")).unwrap();
    doc["buffers"][0].as_object_mut().unwrap().remove("uri");
    let mut j = serde_json::to_vec(&doc).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.clone();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let mut glb = vec![];
    glb.extend(0x4654_6C67u32.to_le_bytes());
    glb.extend(2u32.to_le_bytes());
    glb.extend(((12 + 8 + j.len() + 8 + b.len()) as u32).to_le_bytes());
    glb.extend((j.len() as u32).to_le_bytes());
    glb.extend(0x4E4F_534Au32.to_le_bytes());
    glb.extend(&j);
    glb.extend((b.len() as u32).to_le_bytes());
    glb.extend(0x004E_4942u32.to_le_bytes());
    glb.extend(&b);
    let path = dir.path().join("urban.glb");
    std::fs::write(&path, glb).unwrap();
    let a = load_gltf(&gltf).unwrap();
    let g = load_gltf(&path).unwrap();
    assert_eq!(a.static_triangle_count(), g.static_triangle_count());
    assert_eq!(a.instances.len(), g.instances.len());
}

/// A minimal third-party file: one non-indexed triangle and one triangle strip, buffer as a
/// data URI, no materials, no scene-level extras.
#[test]
fn third_party_minimal_file_loads() {
    let verts: [f32; 21] = [
        0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, // triangle
        0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, // strip of 2
    ];
    let (bin, uri) = f32_buffer(&verts);
    let doc = json!({
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 5,0,0,1]}],
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": 0}},
            {"attributes": {"POSITION": 1}, "mode": 5}
        ]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]},
            {"bufferView": 0, "byteOffset": 36, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0,0,1], "max": [1,1,1]}
        ],
        "bufferViews": [{"buffer": 0, "byteLength": bin.len()}],
        "buffers": [{"byteLength": bin.len(), "uri": uri}]
    });
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tri.gltf");
    std::fs::write(&p, doc.to_string()).unwrap();
    let s = load_gltf(&p).unwrap();
    assert_eq!(s.static_triangle_count(), 3);
    assert!(s.instances.is_empty());
}

/// A sparse accessor without a buffer view whose count asks for gigabytes is refused before
/// anything is allocated (it was 32 GiB for a count of 2^31).
#[test]
fn a_sparse_accessor_larger_than_the_file_is_refused() {
    let mut bin = vec![];
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        bin.extend(v.to_le_bytes());
    }
    bin.extend(0u32.to_le_bytes());
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let doc = |count: u64| {
        json!({
            "asset": {"version": "2.0"},
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
            "accessors": [{
                "componentType": 5126, "count": count, "type": "VEC3",
                "min": [0, 0, 0], "max": [1, 1, 0],
                "sparse": {
                    "count": 1,
                    "indices": {"bufferView": 1, "componentType": 5125},
                    "values": {"bufferView": 0}
                }
            }],
            "bufferViews": [
                {"buffer": 0, "byteLength": 12},
                {"buffer": 0, "byteOffset": 36, "byteLength": 4}
            ],
            "buffers": [{"byteLength": bin.len(), "uri": uri}]
        })
    };
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sparse.gltf");
    std::fs::write(&p, doc(1 << 31).to_string()).unwrap();
    let e = load_gltf(&p).err().expect("refused").to_string();
    assert!(e.contains("more than the file's buffers hold"), "{e}");
    // The same accessor at a count the file can describe passes the check (its triangle is
    // degenerate, which is an error of its own if it leaves the scene empty).
    std::fs::write(&p, doc(3).to_string()).unwrap();
    if let Err(e) = load_gltf(&p) {
        assert!(!e.to_string().contains("buffers hold"), "{e}");
    }
}

#[test]
fn malformed_json_is_a_read_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.gltf");
    std::fs::write(&p, "{ this is not json").unwrap();
    let e = load_gltf(&p).err().unwrap();
    assert!(matches!(e, SceneError::Read { .. }), "{e}");
    assert!(e.to_string().contains("bad.gltf"));
    assert!(load_gltf(&dir.path().join("missing.gltf")).is_err());
}

#[test]
fn truncated_bin_is_a_buffer_error() {
    let dir = tempfile::tempdir().unwrap();
    let gltf = copy_bundled(dir.path());
    let bin = dir.path().join("urban.bin");
    let bytes = std::fs::read(&bin).unwrap();
    std::fs::write(&bin, &bytes[..bytes.len() / 2]).unwrap();
    let e = load_gltf(&gltf).err().unwrap();
    assert!(matches!(e, SceneError::Buffer { .. }), "{e}");
    assert!(e.to_string().contains("truncated"), "{e}");
    std::fs::remove_file(&bin).unwrap();
    let e = load_gltf(&gltf).err().unwrap();
    assert!(
        format!("{e:?}").contains("Io") || e.to_string().contains("urban"),
        "{e:?}"
    );
}

#[test]
fn missing_texture_falls_back_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let gltf = copy_bundled(dir.path());
    std::fs::remove_file(dir.path().join("urban_asphalt.png")).unwrap();
    let s = load_gltf(&gltf).unwrap();
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    assert!(s.warnings[0].contains("fall back"), "{:?}", s.warnings);
}

#[test]
fn non_triangle_primitives_are_skipped_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let gltf = copy_bundled(dir.path());
    let before = load_gltf(&gltf).unwrap().static_triangle_count();
    edit_json(&gltf, |v| {
        v["meshes"][0]["primitives"][1]["mode"] = json!(0)
    });
    let s = load_gltf(&gltf).unwrap();
    assert!(s.static_triangle_count() < before);
    assert!(
        s.warnings.iter().any(|w| w.contains("not triangles")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn accessor_past_its_buffer_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let gltf = copy_bundled(dir.path());
    edit_json(&gltf, |v| v["accessors"][0]["count"] = json!(100_000_000));
    let e = load_gltf(&gltf).err().unwrap();
    assert!(matches!(e, SceneError::Accessor { .. }), "{e}");
}

#[test]
fn bad_animation_keys_are_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let gltf = copy_bundled(dir.path());
    // Point the first sampler's input at a non-monotonic accessor (the positions' x values).
    edit_json(&gltf, |v| {
        let out = v["animations"][0]["samplers"][0]["output"].clone();
        v["animations"][0]["samplers"][0]["input"] = out;
    });
    assert!(load_gltf(&gltf).is_err());
}

#[test]
fn scenes_without_triangles_and_cyclic_graphs_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("empty.gltf");
    std::fs::write(
        &p,
        json!({"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{}]}).to_string(),
    )
    .unwrap();
    assert!(matches!(
        load_gltf(&p).err().unwrap(),
        SceneError::Empty { .. }
    ));
    std::fs::write(&p, json!({"asset": {"version": "2.0"}}).to_string()).unwrap();
    assert!(load_gltf(&p).is_err());
    let cyc = json!({"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}],
        "nodes": [{"children": [1]}, {"children": [0]}]});
    std::fs::write(&p, cyc.to_string()).unwrap();
    assert!(load_gltf(&p).is_err());
}

#[test]
fn generated_scenes_depend_on_the_seed_and_reload() {
    let dir = tempfile::tempdir().unwrap();
    let a = unicalib_sim::scene::generate::generate_scene("urban", 1, &dir.path().join("a.gltf"))
        .unwrap();
    let b = unicalib_sim::scene::generate::generate_scene("urban", 2, &dir.path().join("b.gltf"))
        .unwrap();
    let (sa, sb) = (load_gltf(&a).unwrap(), load_gltf(&b).unwrap());
    assert_ne!(sa.static_triangle_count(), sb.static_triangle_count());
    assert!(
        unicalib_sim::scene::generate::generate_scene("lunar", 1, &dir.path().join("c.gltf"))
            .is_err()
    );
    // No temporary files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| {
            let n = e.unwrap().file_name().to_string_lossy().to_string();
            n.ends_with(".tmp").then_some(n)
        })
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// The committed scenes are exactly what the generator writes (they cannot go stale).
#[test]
fn bundled_scenes_match_the_generator() {
    let dir = tempfile::tempdir().unwrap();
    let scenes = unicalib_core::bundled::scene()
        .unwrap()
        .parent()
        .unwrap()
        .to_path_buf();
    for (kind, seed) in [
        ("urban", 0u64),
        ("suburban", 1),
        ("highway", 1),
        ("parking", 1),
        ("intersection", 1),
    ] {
        let out = dir.path().join(format!("{kind}.gltf"));
        unicalib_sim::scene::generate::generate_scene(kind, seed, &out).unwrap();
        for ext in ["gltf", "bin"] {
            let a = std::fs::read(dir.path().join(format!("{kind}.{ext}"))).unwrap();
            let b = std::fs::read(scenes.join(format!("{kind}.{ext}"))).unwrap();
            assert!(a == b, "scenes/{kind}.{ext} differs from the generator: run `unicalib scene generate --kind {kind} --seed {seed} --out scenes/{kind}.gltf`");
        }
    }
}

/// Found by the gltf fuzz target: a vertex at 7e22 m passed to the BVH builder, whose box
/// arithmetic overflowed (an assertion in obvhs). A file's vertex beyond 1e7 m is an error;
/// triangles that transforms carry beyond it are left out.
#[test]
fn vertices_beyond_ten_thousand_km_are_refused_or_left_out() {
    let crash =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/regressions/gltf/vertex_at_7e22");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("crash.glb");
    std::fs::copy(crash, &p).unwrap();
    let e = load_gltf(&p).err().expect("refused");
    assert!(
        matches!(&e, SceneError::Accessor { reason, .. } if reason.contains("lies beyond 10000000 m")),
        "{e:?}"
    );
    // A node scaling a unit triangle by 1e30: nothing usable is left.
    let (bin, uri) = f32_buffer(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let doc = json!({
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "scale": [1e30, 1e30, 1e30]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]}],
        "bufferViews": [{"buffer": 0, "byteLength": bin.len()}],
        "buffers": [{"byteLength": bin.len(), "uri": uri}]
    });
    let p = dir.path().join("huge.gltf");
    std::fs::write(&p, doc.to_string()).unwrap();
    assert!(matches!(load_gltf(&p), Err(SceneError::Empty { .. })));
}

/// Found by the gltf fuzz target: an animation channel aimed at a node past the file's nodes
/// (or at an unknown property) passes gltf-json's validation and panicked in the gltf crate.
#[test]
fn an_animation_channel_aimed_past_the_nodes_is_an_error() {
    let crash = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/regressions/gltf/channel_target_past_nodes");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("crash.glb");
    std::fs::copy(crash, &p).unwrap();
    let e = load_gltf(&p).err().expect("refused");
    assert!(matches!(&e, SceneError::Animation { .. }), "{e:?}");
    let p = copy_bundled(dir.path());
    for (field, value, says) in [
        ("node", json!(100000), "targets node 100000"),
        ("path", json!("colour"), "unknown property"),
    ] {
        edit_json(&p, |v| {
            v["animations"][0]["channels"][0]["target"][field] = value.clone()
        });
        let e = load_gltf(&p).err().expect("refused").to_string();
        assert!(e.contains(says), "{e}");
        let _ = copy_bundled(dir.path());
    }
}

/// Found by the gltf fuzz target: a primitive whose POSITION names an accessor past the file's
/// accessors panicked inside gltf-json's own validation, which indexes it unchecked.
#[test]
fn a_primitive_naming_a_missing_accessor_is_an_error() {
    let crash = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/regressions/gltf/position_accessor_past_accessors");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("crash.gltf");
    std::fs::copy(crash, &p).unwrap();
    assert!(load_gltf(&p).is_err());
    let p = copy_bundled(dir.path());
    edit_json(&p, |v| {
        v["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(99999)
    });
    let e = load_gltf(&p).err().expect("refused").to_string();
    assert!(e.contains("names accessor 99999"), "{e}");
}
