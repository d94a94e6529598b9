//! The optional GPU path (`cargo test --release --features gpu`, `make test-gpu`): the wgpu
//! compute shader's depths against the CPU renderer's. Without an adapter (no Vulkan driver)
//! each test says so and returns.
#![cfg(feature = "gpu")]
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;
use unicalib_sim::render::camera::render_depth;
use unicalib_sim::render::gpu::{GpuError, GpuRaycaster};
use unicalib_sim::rig_file::RigFile;
use unicalib_sim::scene::analytic::*;

fn raycaster() -> Option<GpuRaycaster> {
    match GpuRaycaster::new() {
        Ok(g) => {
            eprintln!("GPU adapter: {}", g.adapter);
            Some(g)
        }
        Err(e) => {
            eprintln!("skipped: {e}");
            None
        }
    }
}

#[test]
fn a_plane_at_known_distance_on_the_gpu() {
    let Some(gpu) = raycaster() else { return };
    let cam = PinholeCamera::new(160, 96, 120.0, 110.0, 79.3, 47.8).unwrap();
    for z in [0.7f32, 7.5, 63.0] {
        let mut b = builder();
        add_static(&mut b, "plane", &horizontal_plane(z, 1000.0));
        let scene = build(b).unwrap();
        let state = scene.state_at(0.0);
        let d = gpu
            .render_depth(&scene, &cam, &Se3::IDENTITY, &state, 100.0)
            .unwrap();
        let worst = d.iter().map(|d| (d - z).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "plane at {z} m: worst depth error {worst}");
        // Beyond the range nothing is hit.
        let far = gpu
            .render_depth(&scene, &cam, &Se3::IDENTITY, &state, z * 0.5)
            .unwrap();
        assert!(
            far.iter().all(|&d| d == 0.0),
            "plane at {z} m seen within {}",
            z * 0.5
        );
    }
}

#[test]
fn the_bundled_scene_with_its_moving_objects_matches_the_cpu_renderer() {
    let Some(gpu) = raycaster() else { return };
    let scene = unicalib_sim::scene::load_gltf(
        &unicalib_core::bundled::scene()
            .unwrap()
            .canonicalize()
            .unwrap(),
    )
    .unwrap();
    let rig = RigFile::default().build_rig(&scene).unwrap();
    // A quarter-size KITTI camera at frame 3 (the moving objects away from their rest poses).
    let c = rig.camera;
    let cam = PinholeCamera::new(
        c.width / 4,
        c.height / 4,
        c.fx / 4.0,
        c.fy / 4.0,
        c.cx / 4.0,
        c.cy / 4.0,
    )
    .unwrap();
    let t = rig.camera_time(3);
    let (pose, state) = (rig.world_from_cam(&scene, t), scene.state_at(t));
    let cpu = render_depth(&scene, &cam, &pose, &state, 120.0);
    let gpu_depth = gpu
        .render_depth(&scene, &cam, &pose, &state, 120.0)
        .unwrap();
    let n = cpu.len();
    let (mut agree, mut hits) = (0, 0);
    for (a, b) in cpu.iter().zip(&gpu_depth) {
        hits += (*a > 0.0) as usize;
        if (a - b).abs() <= 1e-3 * a.max(1.0) {
            agree += 1;
        }
    }
    assert!(
        hits > n / 2,
        "the camera sees the scene: {hits} of {n} pixels"
    );
    // Rays that graze a shared edge may hit the neighbouring triangle: a few pixels at most.
    assert!(agree * 1000 >= n * 998, "{agree} of {n} pixels agree");
}

#[test]
fn an_empty_scene_is_an_error() {
    let Some(gpu) = raycaster() else { return };
    assert!(matches!(gpu.upload(&[]), Err(GpuError::EmptyScene)));
}

#[test]
fn bench_gpu_prints_json_or_says_there_is_no_adapter() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_unicalib"))
        .args(["bench", "gpu", "--frames", "1"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        assert!(stderr.contains("no GPU adapter"), "{stderr}");
        return;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["agreement"].as_f64().unwrap() > 0.999, "{v}");
    assert!(v["gpu_mrays_per_s"].as_f64().unwrap() > 0.0);
}
