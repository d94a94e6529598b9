//! Bit-identical renders for a seed whatever the thread count, and golden hashes of tiny
//! renders (a change in any sensor model or in the bundled scene shows up here).
use unicalib_core::hash::fnv1a64;
use unicalib_sim::render::{render_rig_camera, scan_rig, CameraImage, LidarScan};
use unicalib_sim::rig_file::RigFile;
use unicalib_sim::scene::load_gltf;

fn tiny_config() -> RigFile {
    toml::from_str(
        r#"
        seed = 42
        [camera]
        width = 96
        height = 32
        fx = 60.0
        fy = 60.0
        cx = 47.5
        cy = 15.5
        [lidar]
        preset = "vlp16"
        columns = 256
        [render]
        samples_per_pixel = 4
        "#,
    )
    .unwrap()
}

fn render(threads: usize, frame: u32) -> (CameraImage, LidarScan) {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let cfg = tiny_config();
    let rig = cfg.build_rig(&scene).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        (
            render_rig_camera(&scene, &rig, frame, &cfg.lighting, &cfg.render, cfg.seed),
            scan_rig(&scene, &rig, frame, cfg.seed),
        )
    })
}

fn digest(cam: &CameraImage, scan: &LidarScan) -> u64 {
    let mut bytes: Vec<u8> = cam.rgb.iter().flatten().copied().collect();
    bytes.extend(cam.depth.iter().flat_map(|d| d.to_le_bytes()));
    bytes.extend(cam.instance.iter().flat_map(|d| d.to_le_bytes()));
    let area = cam.depth_area.as_ref().expect("rendered by default");
    bytes.extend(area.iter().flat_map(|d| d.to_le_bytes()));
    for p in &scan.points {
        for v in [p.x, p.y, p.z, p.intensity, p.time] {
            bytes.extend(v.to_le_bytes());
        }
        bytes.extend(p.ring.to_le_bytes());
        bytes.extend(p.instance.to_le_bytes());
    }
    fnv1a64(&bytes)
}

#[test]
fn same_seed_same_bits_for_any_thread_count() {
    let one = render(1, 30);
    let two = render(2, 30);
    let four = render(4, 30);
    assert_eq!(one, two);
    assert_eq!(one, four);
    assert!(!one.1.points.is_empty());
}

/// Auto exposure meters the whole frame before the sensor records it: the same bits on any
/// thread count, and another image than the fixed exposure's.
#[test]
fn an_auto_exposed_frame_is_the_same_for_any_thread_count() {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let mut cfg = tiny_config();
    cfg.render.imaging.auto_exposure_grey = 90.0;
    let rig = cfg.build_rig(&scene).unwrap();
    let shot = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| render_rig_camera(&scene, &rig, 30, &cfg.lighting, &cfg.render, cfg.seed))
    };
    let one = shot(1);
    assert_eq!(one, shot(2));
    assert_eq!(one, shot(4));
    assert_ne!(one.rgb, render(1, 30).0.rgb);
}

#[test]
fn different_seed_changes_noise_only() {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let mut cfg = tiny_config();
    let rig = cfg.build_rig(&scene).unwrap();
    let a = scan_rig(&scene, &rig, 3, cfg.seed);
    cfg.seed += 1;
    let b = scan_rig(&scene, &rig, 3, cfg.seed);
    assert_ne!(a, b);
    // Same geometry: point counts within dropout noise.
    let (na, nb) = (a.points.len() as f64, b.points.len() as f64);
    assert!((na - nb).abs() < 0.05 * na, "{na} vs {nb}");
}

/// Golden digests of tiny renders of the bundled scene. If a deliberate change to a sensor
/// model, the lighting or the bundled scene moves them, update the constants in the same
/// commit and say why.
#[test]
fn golden_hashes_of_tiny_renders() {
    let (cam, scan) = render(2, 30);
    let got = digest(&cam, &scan);
    println!("golden digest: {got:#018x} ({} points)", scan.points.len());
    assert_eq!(got, GOLDEN_FRAME_30, "tiny render changed: {got:#018x}");
}

/// The digest of the tiny render, the area-averaged depth included; the VLP-16 sees KITTI's
/// car (the default ego body) under it, and the camera has the KITTI-like image sensor
/// (exposure, saturation, vignetting, noise: `render::imaging`).
const GOLDEN_FRAME_30: u64 = 0x9641b95a4eb48688;

/// The real HDL-64E's features (per-laser origins, azimuth jitter, quantised intensity with
/// its floor and speckle, the 80 m cap, the reported frame's tilt) in a digest of a thin
/// sweep of frame 30.
#[test]
fn golden_hash_of_a_thin_real_hdl64e_sweep() {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let cfg: RigFile =
        toml::from_str("seed = 42\n[lidar]\npreset = 'hdl64e'\ncolumns = 200").unwrap();
    let rig = cfg.build_rig(&scene).unwrap();
    let scan = scan_rig(&scene, &rig, 30, cfg.seed);
    let mut bytes = vec![];
    for p in &scan.points {
        for v in [p.x, p.y, p.z, p.intensity, p.time] {
            bytes.extend(v.to_le_bytes());
        }
        bytes.extend(p.ring.to_le_bytes());
        bytes.extend(p.instance.to_le_bytes());
    }
    let got = fnv1a64(&bytes);
    println!("golden digest: {got:#018x} ({} points)", scan.points.len());
    assert_eq!(
        got, GOLDEN_HDL64E_30,
        "thin HDL-64E sweep changed: {got:#018x}"
    );
}

const GOLDEN_HDL64E_30: u64 = 0xaca47feade591fcf;
