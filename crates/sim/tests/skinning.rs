//! Skinned meshes: an analytic two-bone model with known poses, a model exported by Blender
//! checked against Blender's own evaluation of it, what rays and LiDAR sweeps see of them, and
//! the skin errors a file can make.
use base64::Engine;
use glam::Vec3A;
use obvhs::ray::Ray;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::{SpinningLidar, SpinningLidarParams};
use unicalib_sim::render::lidar::scan_lidar;
use unicalib_sim::scene::gltf_loader::world_from_gltf;
use unicalib_sim::scene::{load_gltf, Scene};

/// The analytic arm, in glTF coordinates: a strip 0.2 m wide along +x from 0 to 2 m, vertices
/// at x = 0, 0.5, 1, 1.5, 2 (y = -0.1, +0.1). Joint "shoulder" at the origin, joint "elbow" at
/// x = 1, its child; weights (shoulder, elbow): (1, 0) up to x = 0.5, (0.5, 0.5) at x = 1,
/// (0, 1) beyond. The elbow turns 90 degrees about z over the first second (LINEAR).
fn arm_gltf() -> Value {
    let xs = [0.0f32, 0.5, 1.0, 1.5, 2.0];
    let mut pos = vec![];
    let mut joints = vec![];
    let mut weights = vec![];
    for &x in &xs {
        for y in [-0.1f32, 0.1] {
            pos.extend([x, y, 0.0]);
            joints.extend([0u8, 1, 0, 0]);
            let w = if x <= 0.5 {
                [1.0f32, 0.0]
            } else if x == 1.0 {
                [0.5, 0.5]
            } else {
                [0.0, 1.0]
            };
            weights.extend([w[0], w[1], 0.0, 0.0]);
        }
    }
    let mut idx: Vec<u16> = vec![];
    for i in 0..4u16 {
        let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
        idx.extend([a, c, b, b, c, d]);
    }
    // Inverse bind matrices, column-major: identity, and a translation by -1 along x.
    let ibm: [f32; 32] = [
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 1.0,
    ];
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let times = [0.0f32, 1.0];
    let rots = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, h, h];
    let mut bin: Vec<u8> = vec![];
    let mut views = vec![];
    let mut push = |bytes: Vec<u8>| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        bin.extend(bytes);
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    push(f32s(&pos));
    push(joints.clone());
    push(f32s(&weights));
    push(idx.iter().flat_map(|x| x.to_le_bytes()).collect());
    push(f32s(&ibm));
    push(f32s(&times));
    push(f32s(&rots));
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    json!({
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": [0, 2]}],
        "nodes": [
            {"name": "shoulder", "children": [1]},
            {"name": "elbow", "translation": [1.0, 0.0, 0.0]},
            {"name": "arm", "mesh": 0, "skin": 0, "translation": [50.0, 0.0, 0.0]}
        ],
        "skins": [{"joints": [0, 1], "inverseBindMatrices": 4}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2},
            "indices": 3
        }]}],
        "animations": [{
            "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}}],
            "samplers": [{"input": 5, "output": 6, "interpolation": "LINEAR"}]
        }],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 10, "type": "VEC3", "min": [0.0, -0.1, 0.0], "max": [2.0, 0.1, 0.0]},
            {"bufferView": 1, "componentType": 5121, "count": 10, "type": "VEC4"},
            {"bufferView": 2, "componentType": 5126, "count": 10, "type": "VEC4"},
            {"bufferView": 3, "componentType": 5123, "count": 24, "type": "SCALAR"},
            {"bufferView": 4, "componentType": 5126, "count": 2, "type": "MAT4"},
            {"bufferView": 5, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]},
            {"bufferView": 6, "componentType": 5126, "count": 2, "type": "VEC4"}
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len(), "uri": uri}]
    })
}

fn write(dir: &Path, doc: &Value) -> PathBuf {
    let p = dir.join("arm.gltf");
    std::fs::write(&p, doc.to_string()).unwrap();
    p
}

/// Every vertex of every triangle a state shows (static and moving, world space).
fn vertices(scene: &Scene, t: f64) -> Vec<Vec3A> {
    (scene.world_triangles(&scene.state_at(t)).iter())
        .flat_map(|t| [t.v0, t.v1, t.v2])
        .collect()
}

/// The largest distance from an expected vertex to the nearest vertex shown.
fn worst_match(expected: &[Vec3A], got: &[Vec3A]) -> f32 {
    expected
        .iter()
        .map(|e| {
            got.iter()
                .map(|g| g.distance(*e))
                .fold(f32::INFINITY, f32::min)
        })
        .fold(0.0, f32::max)
}

#[test]
fn the_two_bone_arm_bends_as_linear_blend_skinning_says() {
    let dir = tempfile::tempdir().unwrap();
    let scene = load_gltf(&write(dir.path(), &arm_gltf())).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    // A skinned mesh moves with its joints: one instance, named by its animated joint.
    assert_eq!(scene.instances.len(), 1);
    assert_eq!(scene.instances[0].name, "elbow");
    assert_eq!(scene.skinned_triangle_count(), 8);
    assert_eq!(scene.static_triangle_count(), 0);

    let world = world_from_gltf();
    let w = |x: f32, y: f32| world.transform_point3a(Vec3A::new(x, y, 0.0));
    // Bind pose at t = 0 (the arm node's own translation by 50 m plays no part).
    let bind: Vec<Vec3A> = [0.0f32, 0.5, 1.0, 1.5, 2.0]
        .iter()
        .flat_map(|&x| [w(x, -0.1), w(x, 0.1)])
        .collect();
    assert!(worst_match(&bind, &vertices(&scene, 0.0)) < 1e-6);
    // At t = 1 the elbow has turned 90 degrees: a vertex on the forearm at (x, y) goes to
    // (1 - y, x - 1); one weighted half and half at the elbow averages both bones' images.
    let bent: Vec<Vec3A> = [-0.1f32, 0.1]
        .iter()
        .flat_map(|&y| {
            [
                w(0.0, y),
                w(0.5, y),
                w(1.0 - 0.5 * y, 0.5 * y),
                w(1.0 - y, 0.5),
                w(1.0 - y, 1.0),
            ]
        })
        .collect();
    let got = vertices(&scene, 1.0);
    assert_eq!(got.len(), 24);
    let worst = worst_match(&bent, &got);
    assert!(worst < 1e-5, "worst vertex {worst} m off");
    // Half way (slerp at 45 degrees) the tip corners are at (1 + c (1 - y), c (1 + y)), c = cos 45.
    let c = std::f32::consts::FRAC_1_SQRT_2;
    let tip = [w(1.0 + 1.1 * c, 0.9 * c), w(1.0 + 0.9 * c, 1.1 * c)];
    assert!(worst_match(&tip, &vertices(&scene, 0.5)) < 1e-5);

    // Rays see the bent arm: the forearm's place at t = 1 is empty in the bind pose.
    let tip_world = w(1.0, 0.75);
    let ray = Ray::new(tip_world - Vec3A::new(0.0, 5.0, 0.0), Vec3A::Y, 0.0, 100.0);
    let hit = scene
        .closest_hit(&ray, &scene.state_at(1.0))
        .expect("the bent tip is hit");
    assert!((hit.t - 5.0).abs() < 1e-4, "{}", hit.t);
    assert_eq!(hit.instance_id, scene.instances[0].id);
    assert!(scene.occluded(&ray, &scene.state_at(1.0)));
    assert!(scene.closest_hit(&ray, &scene.state_at(0.0)).is_none());
    // A frozen scene stays in the bind pose.
    let frozen = scene.frozen();
    assert!(frozen.closest_hit(&ray, &frozen.state_at(1.0)).is_none());
}

#[test]
fn a_skin_whose_joints_never_move_is_static_geometry_in_its_bind_pose() {
    let mut doc = arm_gltf();
    doc.as_object_mut().unwrap().remove("animations");
    let dir = tempfile::tempdir().unwrap();
    let scene = load_gltf(&write(dir.path(), &doc)).unwrap();
    assert!(scene.instances.is_empty());
    assert_eq!(scene.static_triangle_count(), 8);
    assert_eq!(scene.dynamic_triangle_count(), 0);
}

/// Blender's glTF exporter wrote the model (tools/make_skinned_sample.py) and Blender's
/// depsgraph evaluated its vertices at five frames: the loader's skinning lands on them.
#[test]
fn a_blender_export_poses_where_blender_puts_it() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data");
    let scene = load_gltf(&data.join("blender_two_bone.glb")).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let names: Vec<&str> = scene.instances.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(names, ["walker"]);
    assert_eq!(scene.skinned_triangle_count(), 8 * 12 * 2);
    let poses: Value = serde_json::from_str(
        &std::fs::read_to_string(data.join("blender_two_bone_poses.json")).unwrap(),
    )
    .unwrap();
    for pose in poses["poses"].as_array().unwrap() {
        let t = pose["time"].as_f64().unwrap();
        let expected: Vec<Vec3A> = (pose["vertices"].as_array().unwrap().iter())
            .map(|v| {
                let c: Vec<f32> = v
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap() as f32)
                    .collect();
                Vec3A::new(c[0], c[1], c[2])
            })
            .collect();
        assert_eq!(expected.len(), 9 * 12);
        let worst = worst_match(&expected, &vertices(&scene, t));
        // Frames on the 2 ms pose grid match to float precision (measured at most 4e-7 m);
        // frames 5 and 17 lie 1/3 ms off the grid, where the tube's tip moves at about 4 m/s
        // (measured 1.4 and 0.8 mm).
        let on_grid = (t * 500.0 - (t * 500.0).round()).abs() < 1e-9;
        let tol = if on_grid { 5e-6 } else { 2e-3 };
        assert!(
            worst < tol,
            "frame {}: worst vertex {worst} m off",
            pose["frame"]
        );
    }
}

/// A VLP-16 beside the walking tube: its points carry the tube's instance id, and the sweep is
/// the same bit for bit on 1 and 3 threads (poses are cached per tick, whoever builds them).
#[test]
fn a_lidar_sweep_sees_the_skinned_walker_the_same_on_any_thread_count() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data");
    let scene = load_gltf(&data.join("blender_two_bone.glb")).unwrap();
    let lidar = SpinningLidar::new(SpinningLidarParams::preset("vlp16").unwrap()).unwrap();
    let pose = Se3::from_translation(glam::DVec3::new(0.5, -4.0, 1.0));
    let sweep = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| scan_lidar(&scene, &lidar, |_| pose, None, 0.3, 7, 0))
    };
    let (a, b) = (sweep(1), sweep(3));
    let id = scene.instances[0].id;
    let on_walker = a.points.iter().filter(|p| p.instance == id).count();
    assert!(on_walker > 50, "{on_walker} points on the walker");
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        assert_eq!(
            (p.x.to_bits(), p.y.to_bits(), p.z.to_bits(), p.instance),
            (q.x.to_bits(), q.y.to_bits(), q.z.to_bits(), q.instance)
        );
    }
}

fn load_err(doc: &Value) -> String {
    let dir = tempfile::tempdir().unwrap();
    match load_gltf(&write(dir.path(), doc)) {
        Ok(_) => panic!("loaded"),
        Err(e) => {
            let mut s = e.to_string();
            let mut src = std::error::Error::source(&e);
            while let Some(c) = src {
                s += &format!(": {c}");
                src = c.source();
            }
            s
        }
    }
}

#[test]
fn skin_errors_name_the_problem() {
    // A joint that is not part of the rendered scene.
    let mut doc = arm_gltf();
    doc["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!({"name": "stray"}));
    doc["skins"][0]["joints"] = json!([0, 3]);
    assert!(load_err(&doc).contains("joint node 3 is not in the rendered scene"));
    // Fewer inverse bind matrices than joints.
    let mut doc = arm_gltf();
    doc["accessors"][4]["count"] = json!(1);
    assert!(load_err(&doc).contains("1 inverse bind matrices for 2 joints"));
    // A skinned mesh without weights.
    let mut doc = arm_gltf();
    let attrs = &mut doc["meshes"][0]["primitives"][0]["attributes"];
    attrs.as_object_mut().unwrap().remove("JOINTS_0");
    attrs.as_object_mut().unwrap().remove("WEIGHTS_0");
    assert!(load_err(&doc).contains("has no JOINTS_0 / WEIGHTS_0"));
    // Found by the gltf fuzz target: WEIGHTS_0 of a component type glTF does not allow (the
    // gltf crate's reader hit `unreachable!`); the fuzzer's input, and the same by hand.
    let crash = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/regressions/gltf/weights_component_type");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("crash.glb");
    std::fs::copy(crash, &p).unwrap();
    assert!(load_gltf(&p).is_err());
    let mut doc = arm_gltf();
    doc["accessors"][2]["componentType"] = json!(5125);
    let e = load_err(&doc);
    assert!(e.contains("where Vec4 of [F32, U8, U16] belong"), "{e}");
    // Morph targets that would change the shape are refused, not drawn in the base shape.
    let mut doc = arm_gltf();
    doc["meshes"][0]["primitives"][0]["targets"] = json!([{"POSITION": 0}]);
    doc["meshes"][0]["weights"] = json!([0.5]);
    let e = load_err(&doc);
    assert!(e.contains("morph targets weighted 0.5"), "{e}");
    // A weighted slot naming a joint the skin does not have: set the weights of the first
    // vertex to (0, 0, 0, 1) with joint slot 3 (joints are 0, 1, 0, 0 per vertex).
    let mut doc = arm_gltf();
    let uri = doc["buffers"][0]["uri"].as_str().unwrap().to_string();
    let b64 = uri.split_once(";base64,").unwrap().1;
    let mut bin = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .unwrap();
    let joints_at = doc["bufferViews"][1]["byteOffset"].as_u64().unwrap() as usize;
    bin[joints_at + 3] = 7;
    let weights_at = doc["bufferViews"][2]["byteOffset"].as_u64().unwrap() as usize;
    bin[weights_at..weights_at + 16].copy_from_slice(
        &[0.0f32, 0.0, 0.0, 1.0]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect::<Vec<u8>>(),
    );
    let edited = |bin: &[u8]| {
        format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(bin)
        )
    };
    doc["buffers"][0]["uri"] = json!(edited(&bin));
    let e = load_err(&doc);
    assert!(e.contains("vertex 0 weighs joint 7"), "{e}");
    // Weights that sum to 2.
    bin[joints_at + 3] = 0;
    bin[weights_at..weights_at + 16].copy_from_slice(
        &[1.0f32, 1.0, 0.0, 0.0]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect::<Vec<u8>>(),
    );
    doc["buffers"][0]["uri"] = json!(edited(&bin));
    let e = load_err(&doc);
    assert!(e.contains("vertex 0: weights sum to 2"), "{e}");
}

#[test]
fn animated_morph_weights_are_refused() {
    let mut doc = arm_gltf();
    doc["animations"][0]["channels"][0]["target"]["path"] = json!("weights");
    let e = load_err(&doc);
    assert!(e.contains("morph-target weights"), "{e}");
}
