//! Analytic scenes with known answers: planes at known distances, a LiDAR at a known height,
//! a box that occludes exactly what geometry says, a moving wall.
mod common;
use common::*;
use glam::{DVec3, Vec3};
use unicalib::geometry::Se3;
use unicalib::render::{render_camera, scan_lidar, CameraRenderOptions, Lighting};
use unicalib::scene::generate::builder::MeshBuilder;
use unicalib::sensor::{PinholeCamera, SpinningLidar, SpinningLidarParams};

fn camera() -> PinholeCamera {
    PinholeCamera::new(160, 96, 120.0, 110.0, 79.3, 47.8).unwrap()
}

#[test]
fn plane_at_known_distance_gives_exact_depth_everywhere() {
    for z in [0.7f32, 7.5, 63.0] {
        let mut b = builder();
        add_static(&mut b, "plane", &horizontal_plane(z, 1000.0));
        let scene = build(b);
        // Camera at the origin looking along world +z (identity pose): camera z = world z.
        let state = scene.state_at(0.0);
        let f = render_camera(
            &scene,
            &camera(),
            &Se3::IDENTITY,
            &state,
            &Lighting::default(),
            &CameraRenderOptions::default(),
            1,
        );
        let worst = f.depth.iter().map(|d| (d - z).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "plane at {z} m: worst depth error {worst}");
        assert!(f.instance.iter().all(|&i| i == 0));
    }
}

#[test]
fn lidar_at_known_height_gives_each_rings_range() {
    let h = 1.73f64;
    let mut b = builder();
    add_static(&mut b, "ground", &horizontal_plane(0.0, 2000.0));
    let scene = build(b);
    let mut params = SpinningLidarParams::hdl64e().ideal();
    params.columns = 360;
    let lidar = SpinningLidar::new(params.clone()).unwrap();
    let pose = Se3::from_translation(DVec3::new(3.0, -2.0, h));
    let scan = scan_lidar(&scene, &lidar, |_| pose, 0.0, 5, 0);
    let mut per_ring = vec![0usize; 64];
    for p in &scan.points {
        let e = params.elevations_deg[p.ring as usize].to_radians();
        assert!(e < 0.0, "upward ring {} returned a point", p.ring);
        let expect = h / (-e).sin();
        let r = p.range() as f64;
        assert!(
            (r - expect).abs() < 2e-5 * expect + 1e-4,
            "ring {}: {r} vs {expect}",
            p.ring
        );
        assert!(
            (p.z as f64 + h).abs() < 1e-3,
            "point not on the ground: z {}",
            p.z
        );
        per_ring[p.ring as usize] += 1;
    }
    for (ring, &n) in per_ring.iter().enumerate() {
        let e = params.elevations_deg[ring].to_radians();
        let expect_hit = e < 0.0 && h / (-e).sin() < params.max_range;
        assert_eq!(
            n,
            if expect_hit { 360 } else { 0 },
            "ring {ring} (elevation {:.2} deg)",
            e.to_degrees()
        );
    }
}

#[test]
fn box_occludes_exactly_what_geometry_says() {
    let mut b = builder();
    add_static(&mut b, "back", &horizontal_plane(10.0, 1000.0));
    let mut cube = MeshBuilder::default();
    cube.box_(Vec3::ZERO, Vec3::new(2.0, 2.0, 1.0), 0.0, 1.0, true);
    // The box sits still but is animated, so it is a dynamic object with instance id 1.
    let at = Vec3::new(0.0, 0.0, 4.0);
    add_moving(&mut b, "box", &cube, at, at, 1.0);
    let scene = build(b);
    let cam = camera();
    let state = scene.state_at(0.5);
    let f = render_camera(
        &scene,
        &cam,
        &Se3::IDENTITY,
        &state,
        &Lighting::default(),
        &CameraRenderOptions::default(),
        1,
    );
    let (mut inside, mut outside) = (0, 0);
    for r in 0..cam.height {
        for c in 0..cam.width {
            let d = cam.generate_ray(c as f64, r as f64);
            let (x, y) = (4.0 * d.x, 4.0 * d.y);
            if (x.abs() - 1.0).abs() < 1e-3 || (y.abs() - 1.0).abs() < 1e-3 {
                continue; // exactly on the silhouette
            }
            let hidden = x.abs() < 1.0 && y.abs() < 1.0;
            let (depth, id) = (f.depth_at(c, r), f.instance_at(c, r));
            if hidden {
                inside += 1;
                assert!(
                    (depth - 4.0).abs() < 1e-4 && id == 1,
                    "pixel ({c},{r}) depth {depth} id {id}"
                );
            } else {
                outside += 1;
                assert!(
                    (depth - 10.0).abs() < 1e-4 && id == 0,
                    "pixel ({c},{r}) depth {depth} id {id}"
                );
            }
        }
    }
    assert!(inside > 1000 && outside > 1000, "{inside} / {outside}");
}

#[test]
fn moving_wall_shows_the_expected_displacement_along_the_sweep() {
    let (d, v) = (20.0f32, 12.0f32); // wall 20 m ahead, receding at 12 m/s
    let mut b = builder();
    add_moving(
        &mut b,
        "wall",
        &wall_x(0.0, 200.0),
        Vec3::new(d, 0.0, 0.0),
        Vec3::new(d + v * 10.0, 0.0, 0.0),
        10.0,
    );
    let scene = build(b);
    let mut params = SpinningLidarParams::vlp16().ideal();
    params.columns = 720;
    let lidar = SpinningLidar::new(params).unwrap();
    let sweep_start = 2.0;
    let scan = scan_lidar(&scene, &lidar, |_| Se3::IDENTITY, sweep_start, 1, 0);
    assert!(scan.points.len() > 1000);
    let (mut tmin, mut tmax) = (f32::MAX, f32::MIN);
    for p in &scan.points {
        let expect = d + v * (sweep_start as f32 + p.time);
        assert!(
            (p.x - expect).abs() < 2e-3,
            "x {} at t {} expected {}",
            p.x,
            p.time,
            expect
        );
        assert_eq!(p.instance, 1);
        tmin = tmin.min(p.time);
        tmax = tmax.max(p.time);
    }
    // The wall is seen for about half the sweep: displacement v * 0.05 s = 0.6 m across it.
    let xs: Vec<f32> = scan.points.iter().map(|p| p.x).collect();
    let spread =
        xs.iter().cloned().fold(f32::MIN, f32::max) - xs.iter().cloned().fold(f32::MAX, f32::min);
    assert!((spread - v * (tmax - tmin)).abs() < 5e-3, "spread {spread}");
    assert!(spread > 0.4, "spread {spread}");
}

#[test]
fn ego_motion_distorts_a_static_wall() {
    // The sensor drives towards a static wall at 15 m/s: the wall's x in the LiDAR frame
    // shrinks with each column's time.
    let (d, v) = (30.0, 15.0);
    let mut b = builder();
    add_static(&mut b, "wall", &wall_x(d as f32, 200.0));
    let scene = build(b);
    let lidar = SpinningLidar::new(SpinningLidarParams::vlp16().ideal()).unwrap();
    let scan = scan_lidar(
        &scene,
        &lidar,
        |t| Se3::from_translation(DVec3::new(v * t, 0.0, 0.0)),
        0.0,
        1,
        0,
    );
    assert!(!scan.points.is_empty());
    for p in &scan.points {
        let expect = d - v * p.time as f64;
        assert!(
            (p.x as f64 - expect).abs() < 2e-3,
            "x {} at t {}: expected {expect}",
            p.x,
            p.time
        );
    }
}
