//! A rig whose camera is bumped during a sequence: the camera's frames follow the new
//! mounting from the change on, the LiDAR and calib.txt do not, and sequence.json records each
//! frame's true extrinsic.
use std::path::Path;
use unicalib_core::geometry::Se3;
use unicalib_core::io::sequence::{frame_extrinsic, read_calib, SequenceLayout};
use unicalib_sim::render::sequence::{render_sequence, SequenceJob};
use unicalib_sim::rig::ExtrinsicChange;
use unicalib_sim::rig_file::RigFile;

const RIG: &str = "[camera]\nwidth = 310\nheight = 94\nkitti_p = [179.714, 0, 151.798, 0, 0, 179.714, 46.304, 0, 0, 0, 1, 0]\n[lidar]\npreset = 'vlp16'\ncolumns = 360\n[timing]\nframe_rate = 2.0\n";

fn close(a: &Se3, b: &Se3, tol: f64) -> bool {
    let (a, b) = (a.to_row_major_3x4(), b.to_row_major_3x4());
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

fn render(dir: &Path, change: Option<ExtrinsicChange>) -> SequenceLayout {
    let scene = unicalib_sim::scene::load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let mut cfg: RigFile = toml::from_str(RIG).unwrap();
    cfg.extrinsic.change = change;
    let rig = cfg.build_rig(&scene).unwrap();
    let job = SequenceJob {
        scene: &scene,
        scene_name: "urban".into(),
        rig: &rig,
        lighting: &cfg.lighting,
        options: &cfg.render,
        seed: 1,
        frames: 4,
    };
    let layout = SequenceLayout::new(dir);
    render_sequence(&job, &layout, |_| {}).unwrap();
    layout
}

#[test]
fn a_bumped_camera_moves_its_images_not_the_lidar_and_each_frame_records_its_truth() {
    let jump = ExtrinsicChange {
        at_s: 1.0,
        ramp_s: 0.0,
        rotation_deg: [0.0, 2.0, -1.0],
        translation_m: [0.05, 0.0, 0.0],
    };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (steady, bumped) = (render(a.path(), None), render(b.path(), Some(jump)));
    let read = |p: std::path::PathBuf| std::fs::read(p).unwrap();
    let (_, c0) = read_calib(&steady.calib(), 310, 94).unwrap();
    let (_, c) = read_calib(&bumped.calib(), 310, 94).unwrap();
    assert!(
        close(&c, &c0, 1e-12),
        "calib.txt holds the mounting before the change"
    );
    for i in 0..4 {
        assert_eq!(
            read(steady.velodyne(i)),
            read(bumped.velodyne(i)),
            "frame {i}'s scan"
        );
        // Frames 0 and 1 (sweeps from 0 and 0.5 s) come before the change at 1 s.
        let same = read(steady.image(i)) == read(bumped.image(i));
        assert_eq!(same, i < 2, "frame {i}'s image");
        assert_eq!(frame_extrinsic(&steady, i).unwrap(), None);
        let truth = frame_extrinsic(&bumped, i).unwrap().unwrap();
        let expected: Se3 = match i < 2 {
            true => c0,
            false => jump.delta() * c0,
        };
        assert!(close(&truth, &expected, 1e-12), "frame {i}: {truth:?}");
    }
    // The change as set: 2.24 deg and 5 cm.
    let d = frame_extrinsic(&bumped, 3).unwrap().unwrap() * c0.inverse();
    assert!((d.angle().to_degrees() - 5f64.sqrt()).abs() < 1e-3);
    assert!((d.translation.length() - 0.05).abs() < 1e-3);
}

#[test]
fn a_ramp_moves_the_mounting_in_proportion_and_bad_changes_are_refused() {
    let ramp = ExtrinsicChange {
        at_s: 1.0,
        ramp_s: 2.0,
        rotation_deg: [0.0, 0.0, 3.0],
        translation_m: [0.0, 0.1, 0.0],
    };
    assert_eq!(ramp.progress(0.5), 0.0);
    assert_eq!(ramp.progress(2.0), 0.5);
    assert_eq!(ramp.progress(7.0), 1.0);
    let half = ramp.delta_at(0.5);
    assert!((half.angle().to_degrees() - 1.5).abs() < 1e-9);
    assert!((half.translation.y - 0.05).abs() < 1e-12);
    let scene = unicalib_sim::scene::load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    for (field, bad) in [
        (
            "rotation",
            ExtrinsicChange {
                rotation_deg: [45.0, 0.0, 0.0],
                ..ramp
            },
        ),
        (
            "translation",
            ExtrinsicChange {
                translation_m: [0.0, 3.0, 0.0],
                ..ramp
            },
        ),
        ("time", ExtrinsicChange { at_s: -1.0, ..ramp }),
        (
            "finite",
            ExtrinsicChange {
                ramp_s: f64::NAN,
                ..ramp
            },
        ),
    ] {
        let mut cfg: RigFile = toml::from_str(RIG).unwrap();
        cfg.extrinsic.change = Some(bad);
        let e = cfg.build_rig(&scene).unwrap_err().to_string();
        assert!(e.contains("extrinsic change"), "{field}: {e}");
    }
    // As a rig file and a recipe write it.
    let cfg: RigFile = toml::from_str(&format!(
        "{RIG}[extrinsic.change]\nat_s = 1.0\nramp_s = 2.0\nrotation_deg = [0.0, 0.0, 3.0]\ntranslation_m = [0.0, 0.1, 0.0]\n"
    ))
    .unwrap();
    assert_eq!(cfg.extrinsic.change, Some(ramp));
    assert!(toml::from_str::<RigFile>(&format!("{RIG}[extrinsic.change]\nat = 1.0\n")).is_err());
}
