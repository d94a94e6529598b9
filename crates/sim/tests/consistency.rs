//! Camera-LiDAR ground-truth consistency on the bundled street scene.
use glam::DVec3;
use obvhs::ray::Ray;
use unicalib_core::check::depth_consistency;
use unicalib_sim::render::{render_rig_camera, scan_rig};
use unicalib_sim::rig_file::RigFile;
use unicalib_sim::scene::load_gltf;

/// A KITTI-like rig parked at the ego start, with an ideal LiDAR and a smaller camera.
fn config() -> RigFile {
    let mut c: RigFile = toml::from_str(
        r#"
        seed = 11
        [camera]
        width = 620
        height = 188
        kitti_p = [359.428, 0, 303.5964, 0, 0, 359.428, 92.60785, 0, 0, 0, 1, 0]
        [lidar]
        preset = "hdl64e"
        range_noise_sigma = 0.0
        dropout_prob = 0.0
        low_intensity_dropout = 0.0
        [trajectory]
        kind = "static"
        position = [-80.0, -2.5, 0.0]
        "#,
    )
    .unwrap();
    c.render.samples_per_pixel = 1;
    c
}

fn check(
    scene: &unicalib_sim::scene::Scene,
    frame: u32,
) -> unicalib_core::check::ConsistencyReport {
    let cfg = config();
    let rig = cfg.build_rig(scene).unwrap();
    let cam = render_rig_camera(scene, &rig, frame, &cfg.lighting, &cfg.render, cfg.seed);
    let scan = scan_rig(scene, &rig, frame, cfg.seed);
    // Keep the points the camera can see past static geometry: a point hidden from the camera
    // by parallax (the LiDAR sits 27 cm behind and 8 cm above it) is not a disagreement.
    let t = rig.camera_time(frame);
    let world_from_cam = rig.world_from_cam(scene, t);
    let origin = world_from_cam.translation;
    let visible: Vec<_> = scan
        .points
        .iter()
        .filter(|p| {
            let world_from_lidar =
                rig.world_from_lidar(scene, rig.sweep_start(frame) + p.time as f64);
            let w =
                world_from_lidar.transform_point(DVec3::new(p.x as f64, p.y as f64, p.z as f64));
            let d = w - origin;
            let dist = d.length();
            let ray = Ray::new(
                origin.as_vec3a(),
                (d / dist).as_vec3a(),
                0.0,
                (dist - 0.02) as f32,
            );
            !scene.occluded_static(&ray)
        })
        .collect();
    let pts: Vec<[f32; 4]> = visible
        .iter()
        .map(|p| [p.x, p.y, p.z, p.intensity])
        .collect();
    let ids: Vec<u16> = visible.iter().map(|p| p.instance).collect();
    depth_consistency(
        &pts,
        &ids,
        &rig.camera,
        &rig.cam_from_lidar,
        &cam.depth,
        &cam.instance,
        0.01,
        1,
    )
    .unwrap()
}

#[test]
fn static_scene_lidar_agrees_with_camera_depth() {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap())
        .unwrap()
        .frozen();
    let r = check(&scene, 0);
    println!("{r:?}");
    assert!(r.visible > 5000, "{r:?}");
    assert!(
        r.agree_fraction() >= 0.99,
        "only {:.4} agree: {r:?}",
        r.agree_fraction()
    );
}

#[test]
fn moving_objects_are_where_camera_and_lidar_disagree() {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    // Frame 55 (t = 5.5 s): an oncoming car 15 m ahead and a pedestrian crossing 28 m ahead
    // move while the sweep runs.
    let r = check(&scene, 55);
    println!("{r:?}");
    assert!(
        r.disagree_dynamic > 20,
        "expected moving objects to disagree: {r:?}"
    );
    let disagree = r.disagree_dynamic + r.disagree_static;
    assert!(
        r.disagree_dynamic as f64 >= 0.9 * disagree as f64,
        "disagreeing points should be the dynamic ones: {r:?}"
    );
    assert!(r.agree_fraction() >= 0.9, "{r:?}");
}
