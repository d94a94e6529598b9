//! Real-data layouts: KITTI odometry, raw, object and KITTI-360 written and read back into one
//! Frame type; PLY / PCD export; and the consistency check through the files.
use std::path::Path;
use unicalib_core::io::frame::{read_frame, small_rotation, write_frame, Frame, Layout};
use unicalib_sim::render::sequence::{render_sequence, SequenceJob};
use unicalib_sim::rig_file::RigFile;

fn rendered(dir: &Path) -> Frame {
    let scene = unicalib_sim::scene::load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let cfg: RigFile = toml::from_str("[camera]\nwidth = 620\nheight = 188\nkitti_p = [359.428, 0, 303.5964, 0, 0, 359.428, 92.60785, 0, 0, 0, 1, 0]\n[lidar]\nrange_noise_sigma = 0.0\n[trajectory]\nkind = 'static'\nposition = [-80.0, -2.5, 0.0]").unwrap();
    let rig = cfg.build_rig(&scene).unwrap();
    let job = SequenceJob {
        scene: &scene,
        scene_name: "urban".into(),
        rig: &rig,
        lighting: &cfg.lighting,
        options: &cfg.render,
        seed: 1,
        frames: 1,
    };
    render_sequence(
        &job,
        &unicalib_core::io::sequence::SequenceLayout::new(dir),
        |_| {},
    )
    .unwrap();
    read_frame(Layout::Odometry, dir, 0, None).unwrap()
}

#[test]
fn every_layout_round_trips_the_projection() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    let f = rendered(&seq);
    let ext = f.cam_from_lidar.unwrap();
    let rect = small_rotation(0.004, -0.006, 0.003);
    let cases = [
        (Layout::Odometry, dir.path().join("odo/sequences/00"), None),
        (
            Layout::Raw,
            dir.path().join("raw/2011_09_26/2011_09_26_drive_0001_sync"),
            None,
        ),
        (Layout::Object, dir.path().join("object/training"), None),
        (
            Layout::Kitti360,
            dir.path().join("k360"),
            Some("2013_05_28_drive_0000_sync"),
        ),
    ];
    for (layout, root, s) in cases {
        write_frame(layout, &root, 7, s, &f, &rect).unwrap();
        let g = read_frame(layout, &root, 7, s).unwrap();
        let e = g.cam_from_lidar.unwrap();
        assert!(
            (e.inverse() * ext).angle() < 1e-9 && (e.translation - ext.translation).length() < 1e-9,
            "{layout:?}"
        );
        assert_eq!(
            (g.camera.fx, g.camera.cx, g.camera.cy, g.width),
            (f.camera.fx, f.camera.cx, f.camera.cy, f.width),
            "{layout:?}"
        );
        assert_eq!(g.points, f.points, "{layout:?}");
        assert_eq!(g.rgb, f.rgb);
    }
    // KITTI raw's timestamps: read where there, a malformed line an error naming it.
    let drive = dir.path().join("raw/2011_09_26/2011_09_26_drive_0001_sync");
    let ts = drive.join("image_02/timestamps.txt");
    let good = "2011-09-26 13:02:25.964389445\n".repeat(8);
    std::fs::write(&ts, &good).unwrap();
    let g = read_frame(Layout::Raw, &drive, 7, None).unwrap();
    assert!((g.timestamp.unwrap() - (13.0 * 3600.0 + 2.0 * 60.0 + 25.964389445)).abs() < 1e-6);
    std::fs::write(&ts, good.replacen("13:02:25.964389445", "13:02", 8)).unwrap();
    let e = read_frame(Layout::Raw, &drive, 7, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("timestamps.txt") && e.contains("line 8"), "{e}");
    std::fs::write(&ts, "2011-09-26 13:02:25.96\n").unwrap();
    let e = read_frame(Layout::Raw, &drive, 7, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no line for frame 7"), "{e}");
    std::fs::remove_file(&ts).unwrap();
    // Missing keys and mismatched image sizes name the file.
    let obj = dir.path().join("object/training/calib/000007.txt");
    let text = std::fs::read_to_string(&obj)
        .unwrap()
        .replace("R0_rect", "R9_rect");
    std::fs::write(&obj, text).unwrap();
    let e = read_frame(Layout::Object, &dir.path().join("object/training"), 7, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("000007.txt") && e.contains("R0_rect"), "{e}");
    assert!(read_frame(Layout::Kitti360, &dir.path().join("k360"), 7, None).is_err());
    // A token that is not a number is named, not skipped (which would shift the matrix).
    let c2v = dir.path().join("k360/calibration/calib_cam_to_velo.txt");
    let text = std::fs::read_to_string(&c2v).unwrap();
    std::fs::write(&c2v, format!("{text} 1.0x")).unwrap();
    let seq360 = Some("2013_05_28_drive_0000_sync");
    let e = read_frame(Layout::Kitti360, &dir.path().join("k360"), 7, seq360)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("calib_cam_to_velo.txt") && e.contains("\"1.0x\""),
        "{e}"
    );
}

#[test]
fn consistency_holds_through_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let f = rendered(dir.path());
    let (_, _, depth) =
        unicalib_core::io::images::read_depth_exr(&dir.path().join("depth_2/000000.exr")).unwrap();
    let (_, _, mask) =
        unicalib_core::io::images::read_u16_png(&dir.path().join("instance_2/000000.png")).unwrap();
    let meta = unicalib_core::io::point_meta::read_point_meta(
        &dir.path().join("velodyne_meta/000000.bin"),
    )
    .unwrap();
    let ids: Vec<u16> = meta.iter().map(|m| m.instance).collect();
    let r = unicalib_core::check::depth_consistency(
        &f.points,
        &ids,
        &f.camera,
        &f.cam_from_lidar.unwrap(),
        &depth,
        &mask,
        0.01,
        1,
    )
    .unwrap();
    // A map of another size is an error naming it, not an index out of bounds.
    let small = vec![1.0f32; depth.len() / 2];
    let e = unicalib_core::check::depth_consistency(
        &f.points,
        &ids,
        &f.camera,
        &f.cam_from_lidar.unwrap(),
        &small,
        &mask,
        0.01,
        1,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("depth map"), "{e}");
    // Without the parallax visibility filter of crates/sim/tests/consistency.rs, so slightly lower.
    assert!(r.agree_fraction() > 0.97, "{r:?}");
}

#[test]
fn ply_and_pcd_round_trip() {
    let scene = unicalib_sim::scene::load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let cfg: RigFile = toml::from_str("[lidar]\npreset = 'vlp16'\ncolumns = 200").unwrap();
    let rig = cfg.build_rig(&scene).unwrap();
    let scan = unicalib_sim::render::scan_rig(&scene, &rig, 2, 0);
    let dir = tempfile::tempdir().unwrap();
    use unicalib_core::io::export::{read_points, write_pcd, write_ply, Fields};
    for fields in [Fields::WithMeta, Fields::Measured] {
        for name in ["a.ply", "a.pcd"] {
            let p = dir.path().join(name);
            if name.ends_with("ply") {
                write_ply(&p, &scan.points, fields).unwrap();
            } else {
                write_pcd(&p, &scan.points, fields).unwrap();
            }
            let (back, got) = read_points(&p).unwrap();
            assert_eq!(got, fields, "{name}");
            let expected: Vec<_> = (scan.points.iter())
                .map(|q| match fields {
                    Fields::WithMeta => *q,
                    // Without the fields the file says nothing of them.
                    Fields::Measured => unicalib_core::measurement::LidarPoint {
                        ring: 0,
                        time: 0.0,
                        instance: 0,
                        ..*q
                    },
                })
                .collect();
            assert_eq!(back, expected, "{name} {fields:?}");
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() - 7]).unwrap();
            assert!(read_points(&p)
                .unwrap_err()
                .to_string()
                .contains("truncated"));
        }
    }
}

/// A real KITTI object frame (run with --ignored; UNICALIB_KITTI_OBJECT = a split folder with
/// calib/, image_2/, velodyne/, UNICALIB_KITTI_FRAME = its index, UNICALIB_KITTI_LIDAR2IMG = a
/// 4x4 text matrix from another implementation, e.g. mmdetection3d's `lidar2img`): every
/// point projects to the same pixel through our reader's K and cam_from_lidar (R0_rect and
/// P2's baseline folded in) as through that matrix. docs/datasets.md has the figures.
#[test]
#[ignore]
fn a_real_kitti_object_frame_projects_as_another_implementation_does() {
    let root = std::path::PathBuf::from(std::env::var("UNICALIB_KITTI_OBJECT").unwrap());
    let index: u32 = std::env::var("UNICALIB_KITTI_FRAME")
        .unwrap()
        .parse()
        .unwrap();
    let m: Vec<f64> = std::fs::read_to_string(std::env::var("UNICALIB_KITTI_LIDAR2IMG").unwrap())
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let f = read_frame(Layout::Object, &root, index, None).unwrap();
    let ext = f.cam_from_lidar.unwrap();
    let (mut n, mut worst) = (0usize, 0f64);
    for p in &f.points {
        let x = glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let Some(ours) = f.camera.project(ext.transform_point(x), 0.5) else {
            continue;
        };
        let r = |i: usize| m[4 * i] * x.x + m[4 * i + 1] * x.y + m[4 * i + 2] * x.z + m[4 * i + 3];
        let theirs = glam::DVec2::new(r(0) / r(2), r(1) / r(2));
        worst = worst.max((ours - theirs).length());
        n += 1;
    }
    println!("{n} points in front of the camera; largest pixel difference {worst:.2e} px");
    assert!(n > 1000 && worst < 0.01, "{n} points, worst {worst} px");
}
