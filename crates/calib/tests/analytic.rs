//! Analytic scenes with known answers: planes at known distances, a LiDAR at a known height,
//! a box that occludes exactly what geometry says, a moving wall.
use glam::{DVec3, Vec3};
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::{PinholeCamera, SpinningLidar, SpinningLidarParams};
use unicalib_sim::render::{render_camera, scan_lidar, CameraRenderOptions, Lighting};
use unicalib_sim::scene::analytic::*;
use unicalib_sim::scene::generate::builder::MeshBuilder;

fn camera() -> PinholeCamera {
    PinholeCamera::new(160, 96, 120.0, 110.0, 79.3, 47.8).unwrap()
}

#[test]
fn plane_at_known_distance_gives_exact_depth_everywhere() {
    for z in [0.7f32, 7.5, 63.0] {
        let mut b = builder();
        add_static(&mut b, "plane", &horizontal_plane(z, 1000.0));
        let scene = build(b).unwrap();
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
fn area_depth_puts_an_edge_where_it_crosses_its_pixel() {
    // A box 4 m away whose left edge (x = -0.5 m) projects to u = 64.3, in front of a plane at
    // 10 m: pixel 64 (u 63.5 to 64.5) is 0.2 box and 0.8 plane.
    let mut b = builder();
    add_static(&mut b, "back", &horizontal_plane(10.0, 1000.0));
    let mut cube = MeshBuilder::default();
    cube.box_(
        Vec3::new(1.5, 0.0, 4.0),
        Vec3::new(4.0, 6.0, 1.0),
        0.0,
        1.0,
        true,
    );
    add_static(&mut b, "box", &cube);
    let scene = build(b).unwrap();
    let (cam, state) = (camera(), scene.state_at(0.0));
    let render = |grid| {
        let options = CameraRenderOptions {
            area_depth_grid: grid,
            ..Default::default()
        };
        render_camera(
            &scene,
            &cam,
            &Se3::IDENTITY,
            &state,
            &Lighting::default(),
            &options,
            1,
        )
    };
    let f = render(4);
    assert!(render(0).depth_area.is_none());
    let area = f.depth_area.as_ref().expect("the default renders it");
    let at = |d: &[f32], c: u32| d[(40 * cam.width + c) as usize];
    // The centre samples: plane up to pixel 64 (its centre is left of the edge), box after.
    assert_eq!((at(&f.depth, 64), at(&f.depth, 65)), (10.0, 4.0));
    // Over the area, 4 x 4 sub-rays see a quarter of pixel 64 as box (the sub-ray at 64.375),
    // 16 x 16 three sixteenths (the exact 0.2 to a sixteenth); pixels off the edge keep the
    // centre's depth.
    let mixed = |q: f32| q * 4.0 + (1.0 - q) * 10.0;
    assert!(
        (at(area, 64) - mixed(0.25)).abs() < 1e-4,
        "{}",
        at(area, 64)
    );
    let fine = render(16).depth_area.unwrap();
    assert!(
        (at(&fine, 64) - mixed(3.0 / 16.0)).abs() < 1e-4,
        "{}",
        at(&fine, 64)
    );
    for c in [10, 62, 65, 66, 120] {
        assert_eq!(at(area, c), at(&f.depth, c), "column {c}");
    }
    // A depth edge read from the area depth lies within the pixel, near 64.3 (64.375 from the
    // exact 0.2 by the halfway crossing's interpolation); the centre samples put it halfway
    // between pixels 64 and 65.
    let p = unicalib_calib::edges::EdgeRefineParams::DEFAULT;
    let edge = |d: &[f32]| {
        let e = unicalib_calib::edges::DepthEdges::detect(d, cam.width, cam.height, &p).unwrap();
        assert_eq!(e.rows[40].len(), 1, "{:?}", e.rows[40]);
        e.rows[40][0].at as f64
    };
    assert!((edge(&f.depth) - 64.5).abs() < 1e-4, "{}", edge(&f.depth));
    assert!((edge(&fine) - 64.3).abs() < 0.1, "{}", edge(&fine));
}

/// The HDL-64E's lasers sit off the axis (vertical offsets of 0.14-0.22 m, horizontal ones
/// of 2.6 cm): laser i, at elevation e and vertical offset v, meets the ground H below the
/// sensor at beam range t = (H + v cos e) / sin(-e), so its point lies
/// sqrt((t cos e - v sin e)^2 + h^2) from the axis, h its horizontal offset.
#[test]
fn lidar_at_known_height_gives_each_rings_range() {
    let h = 1.73f64;
    let mut b = builder();
    add_static(&mut b, "ground", &horizontal_plane(0.0, 2000.0));
    let scene = build(b).unwrap();
    let mut params = SpinningLidarParams::hdl64e().ideal();
    params.columns = 360;
    // In the spin's own frame: the preset's tilted reported frame moves each ring's range
    // with its azimuth (its own test is in the sensor's module).
    params.frame_tilt_deg = [0.0, 0.0];
    let lidar = SpinningLidar::new(params.clone()).unwrap();
    let pose = Se3::from_translation(DVec3::new(3.0, -2.0, h));
    let scan = scan_lidar(&scene, &lidar, |_| pose, None, 0.0, 5, 0);
    let beam_range = |ring: usize| {
        let e = params.elevations_deg[ring].to_radians();
        (h + params.vertical_offsets_m[ring] * e.cos()) / (-e).sin()
    };
    let mut per_ring = vec![0usize; 64];
    for p in &scan.points {
        let ring = p.ring as usize;
        let e = params.elevations_deg[ring].to_radians();
        assert!(e < 0.0, "upward ring {ring} returned a point");
        let (v, side) = (
            params.vertical_offsets_m[ring],
            params.horizontal_offsets_m[ring],
        );
        let along = beam_range(ring) * e.cos() - v * e.sin();
        let expect = along.hypot(side);
        let r = (p.x as f64).hypot(p.y as f64);
        assert!(
            (r - expect).abs() < 2e-5 * expect + 2e-4,
            "ring {ring}: {r} m from the axis, expected {expect}"
        );
        assert!(
            (p.z as f64 + h).abs() < 1e-3,
            "point not on the ground: z {}",
            p.z
        );
        per_ring[ring] += 1;
    }
    for (ring, &n) in per_ring.iter().enumerate() {
        let e = params.elevations_deg[ring].to_radians();
        let expect_hit = e < 0.0 && beam_range(ring) < params.max_range;
        assert_eq!(
            n,
            if expect_hit { 360 } else { 0 },
            "ring {ring} (elevation {:.2} deg)",
            e.to_degrees()
        );
    }
    // Without its offsets the same laser would land elsewhere: the test sees them.
    let (ring, v) = (40, params.vertical_offsets_m[40]);
    let e = params.elevations_deg[ring].to_radians();
    let no_offset = h / (-e).tan();
    assert!((beam_range(ring) * e.cos() - v * e.sin() - no_offset).abs() > 0.3);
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
    let scene = build(b).unwrap();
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
    let scene = build(b).unwrap();
    let mut params = SpinningLidarParams::vlp16().ideal();
    params.columns = 720;
    let lidar = SpinningLidar::new(params).unwrap();
    let sweep_start = 2.0;
    let scan = scan_lidar(&scene, &lidar, |_| Se3::IDENTITY, None, sweep_start, 1, 0);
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
    let scene = build(b).unwrap();
    let lidar = SpinningLidar::new(SpinningLidarParams::vlp16().ideal()).unwrap();
    let scan = scan_lidar(
        &scene,
        &lidar,
        |t| Se3::from_translation(DVec3::new(v * t, 0.0, 0.0)),
        None,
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

/// Posts in front of a wall, seen by a level HDL-64E (ideal) and a KITTI-like camera.
fn posts_scene() -> unicalib_sim::scene::Scene {
    let mut b = builder();
    add_static(&mut b, "ground", &horizontal_plane(-1.73, 300.0));
    add_static(&mut b, "wall", &wall_x(25.0, 60.0));
    for i in 0..14 {
        // Spread over the view (+-40 deg) and 6-17 m, widths 0.3-1.6 m.
        let f = i as f32;
        let x = 6.0 + (f * 3.7) % 11.0;
        let y = x * (((f * 0.61) % 1.0) * 1.6 - 0.8);
        let w = 0.3 + (f * 0.37) % 1.3;
        let mut post = MeshBuilder::default();
        post.box_(
            Vec3::new(x, y, -1.73),
            Vec3::new(w, w, 3.0),
            0.0,
            1.0,
            false,
        );
        add_static(&mut b, &format!("post{i}"), &post);
    }
    build(b).unwrap()
}

/// The posts scene's camera and its true extrinsic: KITTI's axes (camera x = -LiDAR y, y =
/// -LiDAR z, z = LiDAR x), the camera 0.27 m ahead of and 0.08 m below the LiDAR.
fn posts_rig() -> (PinholeCamera, Se3) {
    let cam = PinholeCamera::new(480, 160, 240.0, 240.0, 239.5, 79.5).unwrap();
    let cam_from_lidar = Se3::from_row_major_3x4(&[
        0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, -0.08, 1.0, 0.0, 0.0, -0.27,
    ])
    .unwrap();
    (cam, cam_from_lidar)
}

/// The posts scene from three rig positions a few centimetres apart (the beams' fixed
/// azimuths land elsewhere on each post, so each view's boundaries err differently): each
/// view's camera image, LiDAR points and their rings.
fn posts_views(
    scene: &unicalib_sim::scene::Scene,
    lidar: &SpinningLidar,
) -> Vec<(
    unicalib_core::measurement::CameraImage,
    Vec<[f32; 4]>,
    Vec<u16>,
)> {
    let (cam, cam_from_lidar) = posts_rig();
    let state = scene.state_at(0.0);
    [0.0, 0.13, 0.29]
        .into_iter()
        .map(|x| {
            let world_from_lidar = Se3::from_translation(DVec3::new(x, 0.0, 0.0));
            let image = render_camera(
                scene,
                &cam,
                &(world_from_lidar * cam_from_lidar.inverse()),
                &state,
                &Lighting::default(),
                &CameraRenderOptions::default(),
                1,
            );
            let scan = scan_lidar(scene, lidar, |_| world_from_lidar, None, 0.0, 3, 0);
            let points = (scan.points.iter())
                .map(|q| [q.x, q.y, q.z, q.intensity])
                .collect();
            let rings = scan.points.iter().map(|q| q.ring).collect();
            (image, points, rings)
        })
        .collect()
}

#[test]
fn depth_edges_pull_a_perturbed_extrinsic_back_to_the_truth() {
    use unicalib_calib::depth::camera_depth::MonoDepthErrorModel;
    use unicalib_calib::edges::{
        lidar_boundaries, refine_with_edges, DepthEdges, EdgeRefineError, EdgeRefineParams,
        FrameEdges,
    };
    let scene = posts_scene();
    let (cam, cam_from_lidar) = posts_rig();
    let init = Se3::exp([
        0.02,
        -0.01,
        0.03,
        0.05f64.to_radians(),
        -0.06f64.to_radians(),
        0.04f64.to_radians(),
    ]) * cam_from_lidar;
    let p = EdgeRefineParams::DEFAULT;
    let build = |lidar: &SpinningLidar, with_rings: bool| -> Vec<_> {
        (posts_views(&scene, lidar).into_iter())
            .map(|(image, points, rings)| {
                let rings = with_rings.then_some(&rings[..]);
                let b = lidar_boundaries(&points, &points, rings, &cam, &init, &p);
                (b, image.depth)
            })
            .collect()
    };
    let frames = build(
        &SpinningLidar::new(SpinningLidarParams::hdl64e_ideal().ideal()).unwrap(),
        false,
    );
    assert!(
        frames.iter().all(|(b, _)| b.len() > 150),
        "boundaries per frame"
    );
    // The error of an estimate as a twist in the camera frame: (x, y, z) cm, (rx, ry, rz) deg.
    let error = |est: &Se3| {
        let e = (*est * cam_from_lidar.inverse()).log();
        [0, 1, 2, 3, 4, 5].map(|k| {
            if k < 3 {
                e[k] * 100.0
            } else {
                e[k].to_degrees()
            }
        })
    };
    // Exact depth, then the emulated monocular estimator's (scale, warp, noise, smeared edges);
    // returns the pan error left on the emulated estimator's depth.
    let check = |frames: &[(Vec<_>, Vec<f32>)], pan_ratio: f64, sensor: &str| {
        let mut pan = 0.0;
        for emulate in [false, true] {
            let edges: Vec<DepthEdges> = (frames.iter().enumerate())
                .map(|(i, (_, depth))| {
                    let d = match emulate {
                        false => depth.clone(),
                        true => MonoDepthErrorModel::default()
                            .apply(depth, cam.width, cam.height, 7, i as u32),
                    };
                    DepthEdges::detect(&d, cam.width, cam.height, &p).unwrap()
                })
                .collect();
            let fe: Vec<FrameEdges> = (frames.iter().zip(&edges))
                .map(|((b, _), e)| FrameEdges {
                    boundaries: b,
                    edges: e,
                    ground: None,
                })
                .collect();
            let r = refine_with_edges(&fe, &cam, &init, &p).unwrap();
            let (before, after) = (error(&init), error(&r.cam_from_lidar));
            // Near-vertical boundaries fix x, z (through parallax) and the pan (about y); y and
            // the tilt keep what the prior says. Exact depth: each of the three to under half;
            // the emulated estimator: the pan to under half, x and z together to under 0.7.
            let context = format!(
                "{sensor}, estimator emulated {emulate}: {before:.4?} -> {after:.4?} ({} matches, rms {:.2} px)",
                r.matches, r.rms_px
            );
            assert!(
                after[4].abs() < pan_ratio * before[4].abs(),
                "pan: {context}"
            );
            pan = after[4].abs();
            if emulate {
                assert!(
                    after[0].hypot(after[2]) < 0.7 * before[0].hypot(before[2]),
                    "x, z: {context}"
                );
            } else {
                for k in [0, 2] {
                    assert!(
                        after[k].abs() < 0.5 * before[k].abs(),
                        "axis {k}: {context}"
                    );
                }
            }
        }
        pan
    };
    check(&frames, 0.5, "lasers at the origin");
    // The real HDL-64E, its lasers off the axis: with each return's ring the edge step keeps
    // its pan under 0.6 of the perturbation; grouped by elevation instead it does worse.
    let real = SpinningLidar::new(SpinningLidarParams::hdl64e().ideal()).unwrap();
    let with_rings = check(&build(&real, true), 0.6, "real HDL-64E with rings");
    let without = check(&build(&real, false), 10.0, "real HDL-64E without rings");
    assert!(
        with_rings < 0.7 * without,
        "rings: pan {with_rings:.4} deg, without {without:.4} deg"
    );
    // Too few boundaries is a typed error, not a guess.
    let edges = DepthEdges::detect(&frames[0].1, cam.width, cam.height, &p).unwrap();
    let few = [FrameEdges {
        boundaries: &frames[0].0[..10],
        edges: &edges,
        ground: None,
    }];
    assert!(matches!(
        refine_with_edges(&few, &cam, &init, &p),
        Err(EdgeRefineError::InsufficientMatches { required: 30, .. })
    ));
}

#[test]
fn compensating_the_ego_motion_puts_a_static_wall_back_at_its_distance_at_the_exposure() {
    // The rig drives towards a wall 30 m ahead at 15 m/s (the LiDAR's x forward, a camera
    // looking along it); the camera exposes 0.05 s into the sweep. Measured, the wall's x
    // spans up to 15 m/s x 0.1 s = 1.5 m (0.6 m of it faces the wall); compensated with the camera's velocity from its poses,
    // every point is at 30 - 15 x 0.05 m, whichever way the extrinsic turns the motion.
    use unicalib_calib::depth::deskew::SweepMotion;
    let (d, v, exposure) = (30.0, 15.0, 0.05);
    let mut b = builder();
    add_static(&mut b, "wall", &wall_x(d as f32, 200.0));
    let scene = build(b).unwrap();
    let lidar = SpinningLidar::new(SpinningLidarParams::vlp16().ideal()).unwrap();
    let world_from_lidar = |t: f64| Se3::from_translation(DVec3::new(v * t, 0.0, 0.0));
    let scan = scan_lidar(&scene, &lidar, world_from_lidar, None, 0.0, 1, 0);
    let points: Vec<[f32; 4]> = (scan.points.iter())
        .map(|p| [p.x, p.y, p.z, p.intensity])
        .collect();
    let (lo, hi) = points
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p[0]), b.max(p[0])));
    assert!(hi - lo > 0.4, "the raw sweep is skewed: x in {lo}..{hi}");
    // KITTI's axes: camera z forward = LiDAR x, camera x right = -LiDAR y.
    let cam_from_lidar = Se3::new(
        glam::DQuat::from_mat3(&glam::DMat3::from_cols(
            DVec3::Z,
            DVec3::NEG_X,
            DVec3::NEG_Y,
        )),
        DVec3::new(0.02, -0.08, -0.27),
    );
    // Camera poses half a second apart around the exposure, as poses.txt gives them.
    let times = [exposure - 0.5, exposure, exposure + 0.5];
    let poses: Vec<Se3> = (times.iter())
        .map(|&t| world_from_lidar(t) * cam_from_lidar.inverse())
        .collect();
    let sweep = SweepMotion {
        dt: (scan.points.iter())
            .map(|p| (p.time as f64 - exposure) as f32)
            .collect(),
        cam_twist: SweepMotion::camera_twist(&poses, &times, 1).unwrap(),
    };
    let want = d - v * exposure;
    for p in sweep.compensate(&points, &cam_from_lidar) {
        assert!(
            (p[0] as f64 - want).abs() < 2e-3,
            "x {} (want {want})",
            p[0]
        );
    }
}

/// A monocular estimator's fattened foreground misplaces every depth edge by the same few
/// pixels, and the edge step follows it; the rendered image's silhouettes put the edges back
/// (`depth::guided`), and the edge step then pulls a decimetre-sized error most of the way back
/// with its `realistic` settings.
#[test]
fn image_guided_boundaries_undo_a_fattened_estimate_for_the_edge_step() {
    use unicalib_calib::depth::camera_depth::MonoDepthErrorModel;
    use unicalib_calib::depth::guided::{sharpen_boundaries, GuidedBoundaries};
    use unicalib_calib::edges::{
        lidar_boundaries, refine_with_edges, DepthEdges, EdgeRefineParams, FrameEdges,
    };
    use unicalib_calib::frame::luminance_of;
    let scene = posts_scene();
    let (cam, cam_from_lidar) = posts_rig();
    let init = Se3::exp([
        0.06,
        -0.01,
        0.08,
        0.1f64.to_radians(),
        -0.25f64.to_radians(),
        0.1f64.to_radians(),
    ]) * cam_from_lidar;
    // The realistic preset's reach held at 12 px for 10 rounds: this scene is at half
    // resolution (f = 240 px) and fattened by 3 px there, 9 px at the full resolution the
    // preset's shrinking reach is set for; shrunk to 3 px here, the reach drops one side's
    // matches, whose residuals stay offset by more than that, and biases the pan (measured
    // without the ground checks: 0.31 deg and 6.7 cm guided, against 0.038 deg and 3.9 cm
    // at 12 px; docs/log/2026-12-25.md).
    let p = EdgeRefineParams {
        final_search_px: None,
        iterations: 10,
        ..EdgeRefineParams::REALISTIC
    };
    let fattened = MonoDepthErrorModel {
        fatten_px: 3,
        ..MonoDepthErrorModel::perfect()
    };
    let lidar = SpinningLidar::new(SpinningLidarParams::hdl64e_ideal().ideal()).unwrap();
    let frames: Vec<_> = (posts_views(&scene, &lidar).into_iter().enumerate())
        .map(|(i, (image, points, _))| {
            let b = lidar_boundaries(&points, &points, None, &cam, &init, &p);
            let depth = fattened.apply(&image.depth, cam.width, cam.height, 7, i as u32);
            (b, depth, luminance_of(&image.rgb))
        })
        .collect();
    // The error left on the pan (about y) and in x and z together, deg and cm.
    let left = |guided: bool| {
        let edges: Vec<DepthEdges> = (frames.iter())
            .map(|(_, d, lum)| {
                let mut d = d.clone();
                if guided {
                    let g = GuidedBoundaries::DEFAULT;
                    let moved = sharpen_boundaries(&mut d, lum, cam.width, cam.height, &g).unwrap();
                    assert!(moved > 100, "{moved} boundaries moved");
                }
                DepthEdges::detect(&d, cam.width, cam.height, &p).unwrap()
            })
            .collect();
        let fe: Vec<FrameEdges> = (frames.iter().zip(&edges))
            .map(|((b, _, _), e)| FrameEdges {
                boundaries: b,
                edges: e,
                ground: None,
            })
            .collect();
        let r = refine_with_edges(&fe, &cam, &init, &p).unwrap();
        let e = (r.cam_from_lidar * cam_from_lidar.inverse()).log();
        (e[4].to_degrees().abs(), 100.0 * e[0].hypot(e[2]))
    };
    let before = {
        let e = (init * cam_from_lidar.inverse()).log();
        (e[4].to_degrees().abs(), 100.0 * e[0].hypot(e[2]))
    };
    let (fat, guided) = (left(false), left(true));
    eprintln!("pan deg, x-z cm: before {before:.4?}, fattened {fat:.4?}, guided {guided:.4?}");
    // Measured: pan 0.111 -> 0.065 deg, x-z 4.74 -> 3.81 cm (from 0.25 deg, 10 cm); with
    // the ground's column pairs and the posts' feet kept as boundaries (no
    // surface_tolerance_m), 0.118 -> 0.038 deg. Guidance that moves nothing leaves the pan
    // where it was.
    assert!(
        guided.0 < 0.7 * fat.0 && guided.1 < fat.1,
        "{fat:?} -> {guided:?}"
    );
    assert!(
        guided.0 < 0.5 * before.0 && guided.1 < 0.5 * before.1,
        "{before:?} -> {guided:?}"
    );
}

/// A search that shrinks over the rounds lets go of the matches that only a wide one reaches:
/// boundaries along a post 10 m ahead, the camera 2 px off; every third row's true edge is
/// missing from the depth map and a same-signed edge lies 8 px to the right. A 12 px search
/// in every round keeps those rows matched to the wrong edge and ends off to the right; one
/// that shrinks to 4 px starts from the same wide reach and ends on the true edges.
#[test]
fn a_search_that_shrinks_over_the_rounds_drops_the_wrong_edges_only_a_wide_reach_finds() {
    use unicalib_calib::edges::{
        refine_with_edges, Along, Boundary, DepthEdges, Edge, EdgeRefineParams, FrameEdges,
    };
    let cam = PinholeCamera::new(200, 100, 100.0, 100.0, 99.5, 49.5).unwrap();
    // LiDAR x forward, y left, z up; camera x right, y down, z forward.
    let truth =
        Se3::from_row_major_3x4(&[0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            .unwrap();
    // Boundaries on column 100 in rows 5..95 under the true extrinsic.
    let boundaries: Vec<Boundary> = (5..95)
        .map(|v| Boundary {
            point: DVec3::new(10.0, -(100.0 - 99.5) / 10.0, -(v as f64 - 49.5) / 10.0),
            sign: 1,
            along: Along::Ring,
        })
        .collect();
    let edge = |at: f32| Edge {
        at,
        sign: 1,
        near_depth: 10.0,
    };
    let rows: Vec<Vec<Edge>> = (0..100)
        .map(|v| match (5..95).contains(&v) {
            true if v % 3 == 0 => vec![edge(108.0)],
            true => vec![edge(100.0)],
            false => vec![],
        })
        .collect();
    let edges = DepthEdges {
        rows,
        cols: vec![vec![]; 200],
    };
    let frames = [FrameEdges {
        boundaries: &boundaries,
        edges: &edges,
        ground: None,
    }];
    // 20 cm along the camera's x at 10 m: 2 px.
    let init = Se3::exp([0.2, 0.0, 0.0, 0.0, 0.0, 0.0]) * truth;
    let params = |final_search_px| EdgeRefineParams {
        search_px: 12.0,
        final_search_px,
        iterations: 20,
        // A weak prior: the matches decide.
        prior_trans_m: [1.0; 3],
        prior_rot_deg: [10.0; 3],
        ..EdgeRefineParams::DEFAULT
    };
    // Mean column of the boundaries whose true edge is there, minus that edge's column.
    let off = |final_search_px| {
        let p = params(final_search_px);
        let r = refine_with_edges(&frames, &cam, &init, &p).unwrap();
        let u: Vec<f64> = (boundaries.iter())
            .filter(|b| (-(b.point.z * 10.0) + 49.5).round() as i64 % 3 != 0)
            .map(|b| {
                cam.project(r.cam_from_lidar.transform_point(b.point), 0.5)
                    .unwrap()
                    .x
            })
            .collect();
        u.iter().sum::<f64>() / u.len() as f64 - 100.0
    };
    let (wide, shrinking) = (off(None), off(Some(4.0)));
    eprintln!("columns off the true edges: 12 px every round {wide:.3}, 12 -> 4 px {shrinking:.3}");
    // Measured: 0.500 px (the wrong rows' Huber pull balances the right rows') and 0.000 px.
    assert!(wide > 0.25, "the wide search alone ends {wide} px off");
    assert!(
        shrinking.abs() < 0.05,
        "the shrinking search ends {shrinking} px off"
    );
}
