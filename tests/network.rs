//! The network through the binary and on rendered data: exact sample flow, bit-for-bit
//! resume, the bundled weights recovering perturbations on a scene they never saw, the
//! commands' reports, frames calibrated together, stages of two resolutions, motion
//! compensation. (The network crate alone: `crates/net/tests/model.rs`.)
use std::path::Path;
use std::process::Command;
use tch::{nn, Device, Kind, Tensor};
use unicalib_calib::frame::CalibFrame;
use unicalib_calib::sample::{make_sample, View};
use unicalib_net::checkpoint;
use unicalib_net::config::StageConfig;
use unicalib_net::loss::sequence_loss;
use unicalib_net::model::NetInput;
use unicalib_net::optim::AdamW;
use unicalib_net::train::{train, TrainOptions};
use unicalib_net::UniCalibNet;

fn tiny() -> StageConfig {
    StageConfig::load("tiny").unwrap()
}

/// Tests in this process draw from libtorch's global generator under its guard
/// (`unicalib_net::torch_rng`): a training run beside them seeds it.
fn random_input(b: i64, h: i64, w: i64) -> NetInput {
    let _generator = unicalib_net::torch_rng();
    tch::manual_seed(3);
    let r = || Tensor::rand([b, 1, h, w], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    NetInput {
        lidar_dense: r(),
        lidar_sparse: r(),
        camera: r(),
    }
}

/// A rendered two-frame sequence of the bundled scene (through the binary).
fn rendered_sequence(dir: &Path) -> std::path::PathBuf {
    rendered_sequence_with(dir, &[])
}

/// The same with more `render` arguments (a rig config).
fn rendered_sequence_with(dir: &Path, extra: &[&std::ffi::OsStr]) -> std::path::PathBuf {
    let seq = dir.join("seq");
    succeed(
        Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .args(["render", "--frames", "2", "--out"])
            .arg(&seq)
            .arg("--scene")
            .arg(
                unicalib_core::bundled::scene()
                    .unwrap()
                    .canonicalize()
                    .unwrap(),
            )
            .args(extra),
    );
    seq
}

/// Runs `cmd`; its output, or the test fails with its stderr.
fn succeed(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A config's `[data.guided_boundaries]` reaches the training frames: the loader gives them
/// their image, and their samples' camera depth is the image-guided one.
#[test]
fn training_frames_are_guided_by_their_images_where_the_config_says() {
    use unicalib_calib::depth::guided::GuidedBoundaries;
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let cfg = tiny();
    let load = |g| unicalib_net::data::load_frames(&seq, Some(1), g, |_, _| {}).unwrap();
    let (plain, guided) = (load(None), load(Some(GuidedBoundaries::DEFAULT)));
    assert!(plain[0].luminance.is_none() && plain[0].guided_boundaries.is_none());
    let f = &guided[0];
    let (w, h) = (f.camera.width as usize, f.camera.height as usize);
    assert_eq!(f.luminance.as_ref().map(|l| l.len()), Some(w * h));
    assert_eq!(f.guided_boundaries, Some(GuidedBoundaries::DEFAULT));
    let p = cfg.data.perturbation.test_list(1, 1)[0];
    let view = View::centre_bottom(&f.camera_at(&cfg.data), &cfg.data).unwrap();
    let a = make_sample(&plain[0], &p, view, &cfg.data, 1).unwrap();
    let b = make_sample(f, &p, view, &cfg.data, 1).unwrap();
    let moved = (a.camera_depth.iter().zip(&b.camera_depth))
        .filter(|(x, y)| x != y)
        .count();
    assert!(moved > 0, "the guidance moved no camera depth pixel");
    assert_eq!(a.flow, b.flow, "guidance changes the camera depth only");
}

#[test]
fn samples_have_exact_flow_and_training_resumes_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let cfg = tiny();
    let layout = unicalib_core::io::sequence::SequenceLayout::new(&seq);
    let frames: Vec<CalibFrame> = (0..2)
        .map(|i| CalibFrame::from_sequence(&layout, i).unwrap())
        .collect();
    // A sample's flow at its LiDAR pixels is the reprojection under the true extrinsic, and a
    // flip mirrors it.
    let p = cfg.data.perturbation.test_list(1, 1)[0];
    let f = &frames[0];
    let view = View::centre_bottom(&f.camera_at(&cfg.data), &cfg.data).unwrap();
    let s = make_sample(f, &p, view, &cfg.data, 1).unwrap();
    assert!(
        s.valid.iter().sum::<f32>() > 50.0,
        "LiDAR pixels in the crop"
    );
    let flipped = make_sample(f, &p, View { flip: true, ..view }, &cfg.data, 1).unwrap();
    let w = s.width as usize;
    for k in 0..s.valid.len() {
        if s.valid[k] > 0.0 {
            let (r, c) = (k / w, k % w);
            let m = r * w + (w - 1 - c);
            assert_eq!(flipped.valid[m], 1.0);
            assert_eq!(flipped.flow[m], [-s.flow[k][0], s.flow[k][1]]);
        }
    }
    let run = |out: &Path, stop: Option<u64>, resume: bool| {
        train(
            TrainOptions {
                config: cfg.clone(),
                train_frames: frames.clone(),
                val_frames: frames[..1].to_vec(),
                out: out.to_path_buf(),
                resume,
                device: Device::Cpu,
                stop_after: stop,
                data_name: "test".into(),
                init: None,
            },
            |_| {},
            |_, _| {},
        )
        .unwrap()
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    assert_eq!(run(&a, None, false).step, 4);
    assert_eq!(run(&b, Some(2), false).step, 2);
    // Without --resume an existing run is refused.
    let refused = train(
        TrainOptions {
            config: cfg.clone(),
            train_frames: frames.clone(),
            val_frames: vec![],
            out: b.clone(),
            resume: false,
            device: Device::Cpu,
            stop_after: None,
            data_name: "test".into(),
            init: None,
        },
        |_| {},
        |_, _| {},
    );
    assert!(refused.is_err());
    assert_eq!(run(&b, None, true).step, 4);
    // Straight and resumed runs leave the same files, byte for byte (the wall-clock time is
    // kept apart, in time.json).
    for f in ["checkpoint.safetensors", "weights.safetensors"] {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} differs between straight and resumed runs"
        );
    }
    assert!(a.join(unicalib_net::train::TIME).exists());
    let wa = checkpoint::load_weights(&a.join("weights.safetensors"), Device::Cpu).unwrap();
    let wb = checkpoint::load_weights(&b.join("weights.safetensors"), Device::Cpu).unwrap();
    for (k, t) in wa.vs.variables() {
        assert!(
            t.equal(&wb.vs.variables()[&k]),
            "{k} differs between straight and resumed runs"
        );
    }
    let log = |d: &Path| std::fs::read_to_string(d.join("train.csv")).unwrap();
    let strip = |s: String| {
        s.lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(
        strip(log(&a)),
        strip(log(&b)),
        "same losses, step by step (times aside)"
    );
    assert!(a.join("curves.png").exists() && a.join("val.csv").exists());

    // A next stage starts from a previous stage's weights (recorded in its meta) ...
    let stage = |out: &Path, config: StageConfig| {
        train(
            TrainOptions {
                config,
                train_frames: frames.clone(),
                val_frames: vec![],
                out: out.to_path_buf(),
                resume: false,
                device: Device::Cpu,
                stop_after: Some(1),
                data_name: "test".into(),
                init: Some(a.join("weights.safetensors")),
            },
            |_| {},
            |_, _| {},
        )
    };
    let mut fine = cfg.clone();
    fine.data.perturbation.rot_deg /= 4.0;
    stage(&dir.path().join("c"), fine).unwrap();
    let c = checkpoint::load_weights(&dir.path().join("c/checkpoint.safetensors"), Device::Cpu)
        .unwrap();
    assert!(c.meta.init.unwrap().ends_with("weights.safetensors"));
    // ... with its own iteration count (no parameter depends on it) ...
    let mut more_iters = cfg.clone();
    more_iters.model.iters += 2;
    stage(&dir.path().join("e"), more_iters).unwrap();
    // ... and only if the architectures match.
    let mut other = cfg.clone();
    other.model.hidden_dim += 8;
    let e = stage(&dir.path().join("d"), other)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("architecture differs"), "{e}");
}

/// `unicalib selftest --out DIR ARGS`: whether it passed, and its report.json.
fn selftest(dir: &Path, args: &[&str]) -> (bool, serde_json::Value) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_unicalib"))
        .current_dir(root)
        .arg("selftest")
        .arg("--out")
        .arg(dir)
        .args(args)
        .output()
        .unwrap();
    println!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let report =
        std::fs::read_to_string(dir.join("report.json")).expect("selftest wrote no report.json");
    (out.status.success(), serde_json::from_str(&report).unwrap())
}

fn axes(r: &serde_json::Value, key: &str) -> [f64; 3] {
    let v: Vec<f64> = r[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    [v[0], v[1], v[2]]
}

/// The default selftest's errors per axis, as measured (docs/results.md, "The selftest"),
/// on the realistic camera depth, image-guided: translation x, y, z 0.736 / 0.840 / 0.804 cm,
/// rotation 0.0799 / 0.0285 / 0.0428 deg on this project's 2-core machine, and the passes
/// alone 11.53 / 6.689 / 5.898 cm, 0.0757 / 0.3898 / 0.1122 deg. A regression beyond the
/// stated thresholds (1.4 times the first, twice the second) fails.
#[test]
fn bundled_weights_recover_known_perturbations_on_an_unseen_scene() {
    let dir = tempfile::tempdir().unwrap();
    let (pass, r) = selftest(dir.path(), &[]);
    let (t, rot) = (axes(&r, "trans_axes_cm"), axes(&r, "rot_axes_deg"));
    let (max_t, max_r) = (axes(&r, "max_trans_cm"), axes(&r, "max_rot_deg"));
    assert_eq!(r["failures"], 0);
    assert_eq!(r["samples"], 12);
    let passes = &r["passes"];
    let (pt, prot) = (axes(passes, "trans_axes_cm"), axes(passes, "rot_axes_deg"));
    let (max_pt, max_pr) = (axes(passes, "max_trans_cm"), axes(passes, "max_rot_deg"));
    assert_eq!(passes["failures"], 0);
    for k in 0..3 {
        assert!(
            t[k] < max_t[k] && rot[k] < max_r[k],
            "axis {k}: {t:?} cm, {rot:?} deg"
        );
        assert!(
            pt[k] < max_pt[k] && prot[k] < max_pr[k],
            "passes, axis {k}: {pt:?} cm, {prot:?} deg"
        );
    }
    assert!(pass && r["pass"] == true);
    assert!(dir.path().join("overlay_000.png").exists());
}

/// Each fault the selftest exists to catch turns it from PASS into FAIL, by an axis's mean
/// error beyond its threshold or by failed samples (measured, docs/results.md): the first
/// network alone; the camera depth two pixels off; the camera's fx 2% off; the LiDAR's
/// timestamps ignored on the moving rig.
#[test]
fn the_selftest_fails_when_it_should() {
    for fault in [
        &["--no-refine"][..],
        &["--fault-depth-shift-px", "2"],
        &["--fault-fx-error", "0.02"],
        &["--no-deskew"],
    ] {
        let dir = tempfile::tempdir().unwrap();
        let (pass, r) = selftest(dir.path(), fault);
        let (t, rot) = (axes(&r, "trans_axes_cm"), axes(&r, "rot_axes_deg"));
        let (max_t, max_r) = (axes(&r, "max_trans_cm"), axes(&r, "max_rot_deg"));
        let p = &r["passes"];
        let (pt, prot) = (axes(p, "trans_axes_cm"), axes(p, "rot_axes_deg"));
        let (max_pt, max_pr) = (axes(p, "max_trans_cm"), axes(p, "max_rot_deg"));
        let beyond = (0..3).any(|k| {
            t[k] >= max_t[k] || rot[k] >= max_r[k] || pt[k] >= max_pt[k] || prot[k] >= max_pr[k]
        });
        let failed = r["failures"].as_u64().unwrap() + p["failures"].as_u64().unwrap();
        assert!(
            beyond || failed > 0,
            "{fault:?}: {t:?} cm, {rot:?} deg, {} failures, within the thresholds",
            r["failures"]
        );
        assert!(!pass && r["pass"] == false, "{fault:?} passed");
    }
}

/// Runs `unicalib SUB --flow model` with the bundled first stage alone on `seq`, writing to
/// `out`: (success, stdout and stderr).
fn with_cpu_weights(sub: &str, seq: &Path, out: &Path, args: &[&str]) -> (bool, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
        .current_dir(root)
        .args([sub, "--flow", "model", "--weights"])
        .arg(root.join("weights/unicalib-cpu.safetensors"))
        .arg("--data")
        .arg(seq)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    (o.status.success(), text)
}

#[test]
fn calibrate_all_reports_a_frame_it_cannot_calibrate_and_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let out_dir = dir.path().join("out");
    let calibrate = |extra: &[&str]| {
        let args = [&["--gt", "--init", "3,-2,4,0.08,-0.05,0.06"][..], extra].concat();
        with_cpu_weights("calibrate", &seq, &out_dir, &args)
    };
    let (ok, text) = calibrate(&["--all"]);
    assert!(ok && text.contains("failures 0 of 2"), "{text}");
    // What the edge step started from is shown beside its result.
    assert!(
        text.contains("depth-edge matches")
            && text.contains("before the edge refinement the error was"),
        "{text}"
    );
    // At 1% of the first network's range every estimate is out of bounds: each frame is
    // reported as failed, and with none left the command fails.
    let (ok, text) = calibrate(&["--all", "--max-correction", "0.01"]);
    assert!(!ok, "{text}");
    assert!(
        text.contains("frame 1: FAILED") && text.contains("beyond 0.01x"),
        "{text}"
    );
    assert!(
        text.contains("none of the 2 frames could be calibrated"),
        "{text}"
    );
    // One frame's failure is the command's.
    let (ok, text) = calibrate(&["--frame", "0", "--max-correction", "0.01"]);
    assert!(
        !ok && text.contains("calibrating frame 0") && text.contains("beyond"),
        "{text}"
    );
    // A frame that cannot be prepared (an empty scan) is that frame's failure too.
    std::fs::write(seq.join("velodyne/000001.bin"), b"").unwrap();
    let (ok, text) = calibrate(&["--all"]);
    assert!(ok && text.contains("failures 1 of 2"), "{text}");
    assert!(
        text.contains("frame 1: FAILED") && text.contains("empty point cloud"),
        "{text}"
    );
}

/// `eval --flow model` reports, per sample, the shares of moving objects in view and of points
/// hidden from the camera, from the data's ground truth (the same numbers the library
/// computes from the frame's files and scene), plots the errors against them, and leaves them
/// out where the data has no per-point ground truth.
#[test]
fn eval_reports_the_moving_share_of_each_sample() {
    use unicalib_core::io::sequence::{read_calib, SequenceLayout};
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let out_dir = dir.path().join("eval");
    let run = |extra: &[&str]| {
        let args = [&["--protocol", "exp2", "--per-frame", "1"][..], extra].concat();
        with_cpu_weights("eval", &seq, &out_dir, &args)
    };
    let eval = |extra: &[&str]| {
        let (ok, text) = run(extra);
        assert!(ok, "{text}");
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out_dir.join("report.json")).unwrap()).unwrap();
        (text, report)
    };
    // The diagnostic without the points on moving objects runs and says so; the share in
    // view is the scene's, the same with or without.
    let (text, dropped) = eval(&["--drop-moving-points"]);
    assert!(
        text.contains("without the points on moving objects")
            && dropped["drop_moving_points"] == true,
        "{text}"
    );
    let (text, report) = eval(&[]);
    assert_eq!(report["drop_moving_points"], false);
    for (a, b) in report["samples"]
        .as_array()
        .unwrap()
        .iter()
        .zip(dropped["samples"].as_array().unwrap())
    {
        assert_eq!(a["moving_points_in_view"], b["moving_points_in_view"]);
    }
    assert!(text.contains("moving objects:"), "{text}");
    assert!(out_dir.join("error_vs_moving.png").exists());
    assert!(out_dir.join("error_vs_hidden.png").exists());
    let layout = SequenceLayout::new(&seq);
    let (w, h, _) = unicalib_core::io::images::read_rgb_png(&layout.image(0)).unwrap();
    let (camera, cam_from_lidar) = read_calib(&layout.calib(), w, h).unwrap();
    let samples = report["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 2);
    let mut any_moving = false;
    for (f, s) in samples.iter().enumerate() {
        let points =
            unicalib_core::io::kitti::read_velodyne_bin(&layout.velodyne(f as u32)).unwrap();
        let meta = unicalib_core::io::point_meta::read_point_meta(&layout.velodyne_meta(f as u32));
        let ids: Vec<u16> = meta.unwrap().iter().map(|m| m.instance).collect();
        let want =
            unicalib_core::check::moving_points_in_view(&points, &ids, &camera, &cam_from_lidar);
        let got = s["moving_points_in_view"].as_f64();
        assert_eq!(got, want, "sample {f}");
        // And the share hidden from the camera, ray cast in the sequence's scene.
        let probe = unicalib_sim::dataset::Parallax::new(&layout).unwrap();
        let meta = unicalib_core::io::point_meta::read_point_meta(&layout.velodyne_meta(f as u32));
        let counts = probe
            .frame(f as u32, &points, &meta.unwrap(), None)
            .unwrap();
        let hidden = s["hidden_from_camera"].as_f64();
        assert_eq!(hidden, counts.fractions().0, "sample {f}");
        assert!(hidden.unwrap() < 0.2, "{hidden:?}");
        let px = s["moving_pixels"].as_f64().unwrap();
        assert!((0.0..1.0).contains(&px), "{px}");
        any_moving |= got.unwrap() > 0.0;
    }
    // The bundled street's traffic is in view.
    assert!(any_moving, "{samples:?}");
    // Without ground-truth ids (a user's KITTI data) there is nothing to report or plot.
    for sub in ["velodyne_meta", "instance_2"] {
        std::fs::remove_dir_all(seq.join(sub)).unwrap();
    }
    for png in ["error_vs_moving.png", "error_vs_hidden.png"] {
        std::fs::remove_file(out_dir.join(png)).unwrap();
    }
    let (ok, text) = run(&["--drop-moving-points"]);
    assert!(
        !ok && text.contains("needs the ground truth's per-point object ids"),
        "{text}"
    );
    let (text, report) = eval(&[]);
    assert!(!text.contains("moving objects:"), "{text}");
    assert!(!out_dir.join("error_vs_moving.png").exists());
    assert!(!out_dir.join("error_vs_hidden.png").exists());
    for s in report["samples"].as_array().unwrap() {
        assert!(s["moving_points_in_view"].is_null() && s["moving_pixels"].is_null());
        assert!(s["hidden_from_camera"].is_null());
    }
}

/// A real correction: the estimate's mean rotation error is under half the perturbation's.
fn assert_halves_the_rotation_error(
    p: &unicalib_calib::perturb::Perturbation,
    error: &unicalib_calib::metrics::CalibError,
) {
    let initial =
        unicalib_calib::metrics::calib_error(&p.to_se3(), &unicalib_core::geometry::Se3::default());
    assert!(
        error.rot_mean_deg < 0.5 * initial.rot_mean_deg,
        "{error:?} from {initial:?}"
    );
}

#[test]
fn frames_calibrated_together_give_one_estimate_and_a_wild_one_is_a_failure() {
    use unicalib_calib::pipeline::CalibFailure;
    use unicalib_net::infer::{calibrate_frame, calibrate_frames, model_pnp_params, InferOptions};
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let l = checkpoint::load_weights(&root.join("weights/unicalib-cpu.safetensors"), Device::Cpu)
        .unwrap();
    let layout = unicalib_core::io::sequence::SequenceLayout::new(&seq);
    let frames: Vec<CalibFrame> = (0..2)
        .map(|i| CalibFrame::from_sequence(&layout, i).unwrap())
        .collect();
    let p = unicalib_calib::perturb::PerturbRange::EXP1.test_list(5, 1)[0];
    let (pnp, opts, stages) = (model_pnp_params(), InferOptions::default(), [l.stage()]);
    let run = |fs: &[&CalibFrame]| calibrate_frames(&stages, fs, &p, &pnp, &opts, 3, Device::Cpu);
    // One frame "together" is the per-frame calibration, digit for digit.
    let single = calibrate_frame(&stages, &frames[0], &p, &pnp, &opts, 3, Device::Cpu)
        .unwrap()
        .calibration
        .result
        .unwrap();
    let alone = run(&[&frames[0]]).unwrap().calibration.result.unwrap();
    assert_eq!(single.cam_from_lidar, alone.cam_from_lidar);
    // An estimate beyond the allowed multiple of the first network's range (Exp2's +-10 deg,
    // +-0.25 m) is a failure, not an estimate: at 1% of it, this Exp1 correction is beyond.
    let with = |max_correction| InferOptions {
        max_correction,
        ..opts
    };
    let strict = calibrate_frame(
        &stages,
        &frames[0],
        &p,
        &pnp,
        &with(Some(0.01)),
        3,
        Device::Cpu,
    );
    let strict = strict.unwrap();
    // The passes' own estimate is out of bounds too: no error to report for it.
    assert_eq!(strict.passes_error, None);
    match &strict.result {
        Err(CalibFailure::BeyondTrainedRange {
            factor, rot_deg, ..
        }) => assert_eq!((*factor, *rot_deg), (0.01, 10.0)),
        r => panic!("expected a failure beyond the trained range, got {r:?}"),
    }
    let unchecked = calibrate_frame(&stages, &frames[0], &p, &pnp, &with(None), 3, Device::Cpu);
    let unchecked = unchecked.unwrap();
    assert_eq!((unchecked.passes, &unchecked.stop), (1, &None));
    // Without the edge refinement the passes' error is the result's.
    assert_eq!(unchecked.passes_error, Some(single.error));
    assert_eq!(
        unchecked.calibration.result.unwrap().cam_from_lidar,
        single.cam_from_lidar
    );
    // With it, the result moves from the passes' estimate, whose error is still reported.
    let edged = InferOptions {
        edge_refine: Some(unicalib_calib::edges::EdgeRefineParams::DEFAULT),
        ..opts
    };
    let refined = calibrate_frame(&stages, &frames[0], &p, &pnp, &edged, 3, Device::Cpu).unwrap();
    assert_eq!(refined.passes_error, Some(single.error));
    match (&refined.edge, &refined.result) {
        (Some(unicalib_calib::pipeline::EdgeOutcome::Refined { matches, .. }), Ok(r)) => {
            assert!(*matches >= 30, "{matches}");
            assert_ne!(r.cam_from_lidar, single.cam_from_lidar);
        }
        r => panic!("expected a refined estimate, got {r:?}"),
    }
    // Two frames: one PnP over both frames' matches, and a real correction.
    let both = run(&[&frames[0], &frames[1]])
        .unwrap()
        .calibration
        .result
        .unwrap();
    assert!(
        both.correspondences > single.correspondences + 1000,
        "{} vs {}",
        both.correspondences,
        single.correspondences
    );
    assert_halves_the_rotation_error(&p, &both.error);
    // Frames of different rigs cannot share an estimate.
    let mut other = frames[1].clone();
    other.cam_from_lidar = p.initial_extrinsic(&other.cam_from_lidar);
    let e = run(&[&frames[0], &other]).err().unwrap().to_string();
    assert!(e.contains("not frames of one rig"), "{e}");
    assert!(run(&[]).err().unwrap().to_string().contains("no frame"));
}

#[test]
fn a_full_resolution_stage_refines_a_half_resolution_one_over_the_same_window() {
    use unicalib_net::infer::{calibrate_frame, model_pnp_params, stage_views, InferOptions};
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let load = |w: &str| checkpoint::load_weights(&root.join("weights").join(w), Device::Cpu);
    let half = load("unicalib-cpu.safetensors").unwrap();
    let full = load("unicalib-cpu-full.safetensors").unwrap();
    assert_eq!(
        (
            half.meta.config.data.downscale,
            full.meta.config.data.downscale
        ),
        (2, 1)
    );
    let stages = [half.stage(), full.stage()];
    // Both look at the paper's 960x320 window: 480x160 at half resolution, 960x320 at full.
    let views = stage_views(&stages).unwrap();
    let sizes: Vec<_> = views
        .iter()
        .map(|d| (d.crop_width, d.crop_height))
        .collect();
    assert_eq!(sizes, [(480, 160), (960, 320)]);
    let layout = unicalib_core::io::sequence::SequenceLayout::new(&seq);
    let frame = CalibFrame::from_sequence(&layout, 0).unwrap();
    let p = unicalib_calib::perturb::PerturbRange::EXP1.test_list(5, 1)[0];
    let (pnp, opts) = (model_pnp_params(), InferOptions::default());
    let first = calibrate_frame(&stages[..1], &frame, &p, &pnp, &opts, 3, Device::Cpu)
        .unwrap()
        .calibration
        .result
        .unwrap();
    let both = calibrate_frame(&stages, &frame, &p, &pnp, &opts, 3, Device::Cpu)
        .unwrap()
        .calibration
        .result
        .unwrap();
    // The second pass ran (its matches are full-resolution pixels of the bigger window) and
    // corrected the first estimate, not undone it.
    assert_ne!(both.cam_from_lidar, first.cam_from_lidar);
    assert_halves_the_rotation_error(&p, &both.error);
}

/// Diagnostic (run with --ignored --nocapture; NET_CONFIG picks the config): overfit four
/// fixed real samples, printing the EPE of every iteration.
#[test]
#[ignore]
fn overfit_fixed_real_samples() {
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let mut cfg = StageConfig::load(&std::env::var("NET_CONFIG").unwrap_or("tiny".into())).unwrap();
    cfg.train.batch_size = 4;
    let layout = unicalib_core::io::sequence::SequenceLayout::new(&seq);
    let frames: Vec<CalibFrame> = (0..2)
        .map(|i| CalibFrame::from_sequence(&layout, i).unwrap())
        .collect();
    let samples = unicalib_net::train::step_samples(&frames, &cfg, 0).unwrap();
    let batch = unicalib_net::data::collate(&samples, Device::Cpu);
    let generator = unicalib_net::torch_rng();
    tch::manual_seed(0);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = UniCalibNet::new(&vs.root(), &cfg.model);
    drop(generator);
    let mut opt = AdamW::new(&vs, 0.0);
    for i in 0..300 {
        let preds = net.forward_t(&batch.input, cfg.model.iters, true);
        let loss = sequence_loss(
            cfg.train.loss,
            &preds,
            &batch.flow,
            &batch.valid,
            0.8,
            (-4.0, 10.0),
        );
        opt.zero_grad();
        loss.backward();
        opt.clip_grad_norm(1.0);
        opt.step(cfg.train.lr);
        if i % 25 == 0 {
            let e: Vec<f64> = preds
                .iter()
                .map(|p| {
                    unicalib_net::metrics::flow_metrics(&p.flow, &batch.flow, &batch.valid).epe
                })
                .collect();
            println!(
                "step {i}: loss {:.3} epe per iteration {:?}",
                loss.double_value(&[]),
                e
            );
        }
    }
}

#[test]
fn a_rendered_sequence_brings_its_sweep_motion_and_compensating_it_matches_the_camera_depth() {
    use unicalib_core::io::sequence::SequenceLayout;
    let dir = tempfile::tempdir().unwrap();
    // Five seconds into the bundled scene its ego drives at 7.5 m/s: the sweep is skewed by
    // up to 8 cm across the camera's view.
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, "[timing]\nstart_time = 5.0\n").unwrap();
    let seq = rendered_sequence_with(dir.path(), &["--rig".as_ref(), rig.as_os_str()]);
    let layout = SequenceLayout::new(&seq);
    let f = CalibFrame::from_sequence(&layout, 1).unwrap();
    let sweep = (f.sweep.as_ref()).expect("velodyne_meta, sequence.json and poses are there");
    assert_eq!(sweep.dt.len(), f.points.len());
    assert!(sweep.dt.iter().all(|t| t.abs() <= 0.1), "within one sweep");
    // Static points projected under the true extrinsic, against the camera's ground-truth
    // depth: the skew makes the left third of the view read deeper than the right (by 1 cm
    // in the median: points on the road and on walls along it slide along their surface and
    // keep their depth, only surfaces facing the rig show it); compensated, the sides agree.
    let (_, _, depth) = unicalib_core::io::images::read_depth_exr(&layout.depth(1)).unwrap();
    let meta = unicalib_core::io::point_meta::read_point_meta(&layout.velodyne_meta(1)).unwrap();
    let w = f.camera.width;
    let asymmetry = |points: &[[f32; 4]]| -> f64 {
        let (mut left, mut right) = (vec![], vec![]);
        for (p, m) in points.iter().zip(&meta) {
            let q = f.cam_from_lidar.transform_point(glam::DVec3::new(
                p[0] as f64,
                p[1] as f64,
                p[2] as f64,
            ));
            let Some((u, v)) = f
                .camera
                .project(q, 1.0)
                .and_then(|uv| f.camera.pixel_of(uv))
            else {
                continue;
            };
            let g = depth[(v * w + u) as usize] as f64;
            if m.instance == 0 && g > 0.0 && g < 30.0 {
                match u {
                    u if u < w / 3 => left.push(q.z - g),
                    u if u > 2 * w / 3 => right.push(q.z - g),
                    _ => {}
                }
            }
        }
        let median = |mut v: Vec<f64>| {
            assert!(v.len() > 300, "{} points", v.len());
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        median(left) - median(right)
    };
    let (raw, moved) = (
        asymmetry(&f.points),
        asymmetry(&f.compensated(&f.cam_from_lidar).points),
    );
    assert!(
        raw.abs() > 0.005 && moved.abs() < 0.3 * raw.abs(),
        "left - right depth misfit {raw} m -> {moved} m"
    );
    // A side file that does not fit the cloud is an error, and without poses there is none.
    let m = layout.velodyne_meta(1);
    let bytes = std::fs::read(&m).unwrap();
    std::fs::write(&m, &bytes[..bytes.len() - 8]).unwrap();
    let e = CalibFrame::from_sequence(&layout, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("velodyne_meta"), "{e}");
    std::fs::write(&m, &bytes).unwrap();
    // Times that stand still give no velocity: an error, not a silent skip.
    let times = std::fs::read_to_string(layout.times()).unwrap();
    std::fs::write(layout.times(), "5.0\n5.0\n").unwrap();
    let e = CalibFrame::from_sequence(&layout, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("times.txt") && e.contains("increase"), "{e}");
    std::fs::write(layout.times(), times).unwrap();
    std::fs::remove_file(layout.poses()).unwrap();
    assert!(CalibFrame::from_sequence(&layout, 1)
        .unwrap()
        .sweep
        .is_none());
}

/// Where libtorch sees a CUDA device (the `make build-cuda` libtorch on a machine with an
/// NVIDIA driver: `make test-cuda`), the network gives on it what it gives on the CPU, trains
/// there (checkpoints read back on the CPU), and `selftest --device cuda` passes. Elsewhere
/// there is no device to check: the test says so and returns.
#[test]
fn on_a_cuda_device_the_network_matches_the_cpu_trains_and_calibrates() {
    if !tch::Cuda::is_available() {
        eprintln!("no CUDA device visible to libtorch: nothing to check here");
        return;
    }
    let cuda = Device::Cuda(0);
    let cfg = tiny();
    let generator = unicalib_net::torch_rng();
    tch::manual_seed(0);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = UniCalibNet::new(&vs.root(), &cfg.model);
    let mut vs_cuda = nn::VarStore::new(cuda);
    let net_cuda = UniCalibNet::new(&vs_cuda.root(), &cfg.model);
    drop(generator);
    vs_cuda.copy(&vs).unwrap();
    let x = random_input(2, 32, 64);
    let x_cuda = NetInput {
        lidar_dense: x.lidar_dense.to_device(cuda),
        lidar_sparse: x.lidar_sparse.to_device(cuda),
        camera: x.camera.to_device(cuda),
    };
    let on_cpu = tch::no_grad(|| net.forward_t(&x, 3, false));
    let on_cuda = tch::no_grad(|| net_cuda.forward_t(&x_cuda, 3, false));
    assert_eq!(on_cpu.len(), on_cuda.len());
    for (a, b) in on_cpu.iter().zip(&on_cuda) {
        assert_eq!(b.flow.device(), cuda);
        let b = b.flow.to_device(Device::Cpu);
        let scale = 1.0 + a.flow.abs().max().double_value(&[]);
        // cuDNN may compute convolutions in TF32: agreement to about 1e-3, not bit for bit.
        let diff = (&a.flow - &b).abs().max().double_value(&[]);
        assert!(diff < 1e-2 * scale, "CPU and CUDA flows differ by {diff}");
    }

    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let layout = unicalib_core::io::sequence::SequenceLayout::new(&seq);
    let frames: Vec<CalibFrame> = (0..2)
        .map(|i| CalibFrame::from_sequence(&layout, i).unwrap())
        .collect();
    let run = dir.path().join("run");
    let r = train(
        TrainOptions {
            config: cfg.clone(),
            train_frames: frames.clone(),
            val_frames: frames[..1].to_vec(),
            out: run.clone(),
            resume: false,
            device: cuda,
            stop_after: Some(2),
            data_name: "test".into(),
            init: None,
        },
        |_| {},
        |_, _| {},
    )
    .unwrap();
    assert_eq!(r.step, 2);
    checkpoint::load_weights(&run.join("checkpoint.safetensors"), Device::Cpu).unwrap();

    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_unicalib"))
        .current_dir(root)
        .args([
            "selftest",
            "--frames",
            "2",
            "--per-frame",
            "2",
            "--device",
            "cuda",
            "--out",
        ])
        .arg(dir.path().join("selftest"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("PASS"),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Writes a 2-D little-endian float32 `.npy`.
fn write_npy(path: &Path, w: u32, h: u32, v: &[f32]) {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    bytes.extend(v.iter().flat_map(|x| x.to_le_bytes()));
    std::fs::write(path, bytes).unwrap();
}

/// Calibration from pixels: a learned camera depth trained by `train-depth` (a tiny one)
/// scores on `depth stats` and feeds `calibrate --camera-depth learned`; an estimator's
/// disparity maps up to scale and shift are made metric by the LiDAR.
#[test]
fn calibration_runs_on_a_learned_camera_depth_and_on_an_estimators_disparity() {
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .current_dir(root)
            .args(args)
            .output()
            .unwrap();
        let text =
            String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{args:?}: {text}");
        text
    };
    let (seq_s, run_depth) = (seq.to_str().unwrap(), dir.path().join("depth-run"));
    let run_s = run_depth.to_str().unwrap();
    // Its validation: the same scene's first frames rendered again (a test; the recipes keep
    // real validation data apart).
    let val_dir = tempfile::tempdir().unwrap();
    let val = rendered_sequence(val_dir.path());
    let val_s = val.to_str().unwrap();
    run(&[
        "train-depth",
        "--config",
        "tiny",
        "--data",
        seq_s,
        "--val",
        val_s,
        "--out",
        run_s,
    ]);
    let weights = run_depth.join("weights.safetensors");
    let weights_s = weights.to_str().unwrap();
    let text = run(&[
        "depth",
        "stats",
        "--preset",
        "learned",
        "--weights",
        weights_s,
        "--data",
        seq_s,
        "--json",
    ]);
    let j: serde_json::Value = serde_json::from_str(&text[text.find('{').unwrap()..]).unwrap();
    let abs_rel = j["metrics"]["abs_rel"].as_f64().unwrap();
    assert!(
        abs_rel.is_finite() && abs_rel > 0.0 && j["frames"] == 2,
        "{j}"
    );
    let out = dir.path().join("out");
    let (ok, text) = with_cpu_weights(
        "calibrate",
        &seq,
        &out,
        &[
            "--gt",
            "--camera-depth",
            "learned",
            "--camera-depth-weights",
            weights_s,
            "--max-correction",
            "1000",
        ],
    );
    // A 30-step network's depth is poor: the estimate is whatever it is, but it is made.
    assert!(ok && text.contains("error against"), "{text}");
    // Disparity maps 3 / d + 0.25 (an affine-invariant estimator's output).
    let maps = dir.path().join("disparity");
    std::fs::create_dir_all(&maps).unwrap();
    let (w, h, gt) =
        unicalib_core::io::images::read_depth_exr(&seq.join("depth_2/000000.exr")).unwrap();
    let disparity: Vec<f32> = gt
        .iter()
        .map(|&d| if d > 0.0 { 3.0 / d + 0.25 } else { 0.0 })
        .collect();
    write_npy(&maps.join("000000.npy"), w, h, &disparity);
    let (ok, text) = with_cpu_weights(
        "calibrate",
        &seq,
        &out,
        &[
            "--camera-depth",
            maps.to_str().unwrap(),
            "--camera-depth-kind",
            "disparity",
        ],
    );
    assert!(
        ok && text.contains("Disparity camera depth made metric from"),
        "{text}"
    );
    let (ok, text) = with_cpu_weights(
        "calibrate",
        &seq,
        &out,
        &["--camera-depth-kind", "disparity"],
    );
    assert!(
        !ok && text.contains("--camera-depth-kind is for --camera-depth DIR"),
        "{text}"
    );
}

/// The bundled learned camera depth on the bundled scene (no training world), at half KITTI
/// size: AbsRel 0.0888, delta1 0.931 measured (docs/simulator.md); a regression past these
/// bounds fails (random weights give an AbsRel of about 0.5).
#[test]
fn the_bundled_learned_camera_depth_holds_its_measured_accuracy() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("half.toml");
    std::fs::write(
        &rig,
        "[camera]\nwidth = 620\nheight = 188\nkitti_p = [359.428, 0, 303.347, 0, 0, 359.428, 92.361, 0, 0, 0, 1, 0]\n",
    )
    .unwrap();
    let seq = rendered_sequence_with(
        dir.path(),
        &[std::ffi::OsStr::new("--rig"), rig.as_os_str()],
    );
    let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
        .args([
            "depth", "stats", "--preset", "learned", "--frames", "1", "--json", "--data",
        ])
        .arg(&seq)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    let (abs_rel, delta1) = (
        j["metrics"]["abs_rel"].as_f64().unwrap(),
        j["metrics"]["delta1"].as_f64().unwrap(),
    );
    assert!(
        abs_rel < 0.11 && delta1 > 0.9,
        "AbsRel {abs_rel}, delta1 {delta1}"
    );
}

/// An uncalibrated rig in every KITTI layout (a rendered frame written in each): no ground
/// truth goes in, the network calibrates from the data's own calibration, and out come
/// calibration.json and the layout's own calibration file, which read back (in the input's
/// place) as the estimate and which the overlay draws with. The oracle flow and a
/// perturbation of the ground truth are refused without --gt.
#[test]
fn an_uncalibrated_rig_in_every_layout_gets_a_calibration_file_that_reloads() {
    use unicalib_core::io::calib_out::calibration_file;
    use unicalib_core::io::frame::{read_frame, small_rotation, write_frame, Layout};
    let dir = tempfile::tempdir().unwrap();
    let seq = rendered_sequence(dir.path());
    let frame = read_frame(Layout::Odometry, &seq, 0, None).unwrap();
    for (layout, name) in [
        (Layout::Odometry, "odometry"),
        (Layout::Raw, "raw"),
        (Layout::Object, "object"),
        (Layout::Kitti360, "kitti360"),
        (Layout::Folder, "folder"),
    ] {
        let root = dir.path().join(format!("{name}/date/drive"));
        let r_rect = small_rotation(0.004, -0.006, 0.003);
        write_frame(layout, &root, 0, Some("s"), &frame, &r_rect).unwrap();
        let out = dir.path().join(format!("{name}-out"));
        let mut args = vec!["--layout", name, "--sequence", "s", "--passes", "1"];
        // Data without camera depth of its own falls back to the learned camera depth; the
        // object layout is left to find that out.
        if layout != Layout::Object {
            args.extend(["--camera-depth", "learned"]);
        }
        // Two starts once: their disagreement enters the verdict.
        if layout == Layout::Odometry {
            args.extend(["--starts", "2"]);
        }
        let (ok, text) = with_cpu_weights("calibrate", &root, &out, &args);
        assert!(ok, "{name}: {text}");
        assert_eq!(
            text.contains("the bundled learned camera depth predicts"),
            layout == Layout::Object,
            "{name}: {text}"
        );
        assert_eq!(
            text.contains("a second start"),
            layout == Layout::Odometry,
            "{name}: {text}"
        );
        assert!(!text.contains("error against"), "{name}: {text}");
        // Without ground truth the estimate comes with the bundled model's confidence.
        assert!(text.contains("confidence: 1-sigma"), "{name}: {text}");
        let json = out.join("calibration.json");
        let record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let c = &record["confidence"];
        assert!(
            c["sigma"]["rot_deg"][2].as_f64().unwrap() > 0.0 && c["trustworthy"].is_boolean(),
            "{name}: {record}"
        );
        let estimate = unicalib_calib::extrinsic::parse_extrinsic(json.to_str().unwrap()).unwrap();
        let place = match layout {
            Layout::Raw => root
                .parent()
                .unwrap()
                .join(calibration_file(layout, &root, 0).unwrap()),
            _ => root.join(calibration_file(layout, &root, 0).unwrap()),
        };
        std::fs::copy(
            out.join(calibration_file(layout, &root, 0).unwrap()),
            &place,
        )
        .unwrap();
        let back = read_frame(layout, &root, 0, Some("s")).unwrap();
        let d = back.cam_from_lidar.unwrap().inverse() * estimate;
        assert!(
            d.angle() < 1e-9 && d.translation.length() < 1e-9,
            "{name}: {d:?}"
        );
        let png = dir.path().join(format!("{name}.png"));
        let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .args(["overlay", "--layout", name, "--sequence", "s", "--data"])
            .arg(&root)
            .arg("--extrinsic")
            .arg(&json)
            .arg("--out")
            .arg(&png)
            .output()
            .unwrap();
        assert!(o.status.success() && png.exists(), "{name}: {o:?}");
        // eval reads the layout too, scoring against the data's own calibration; its
        // perturbation list goes to --out, not into the user's data.
        let ev = dir.path().join(format!("{name}-eval"));
        let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .args([
                "eval",
                "--flow",
                "oracle",
                "--per-frame",
                "2",
                "--layout",
                name,
                "--sequence",
                "s",
                "--data",
            ])
            .arg(&root)
            .arg("--out")
            .arg(&ev)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}: {o:?}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(ev.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report["samples"].as_array().unwrap().len(), 2, "{name}");
        assert!(ev.join("perturbations_exp2.json").exists());
        assert!(!root.join("perturbations_exp2.json").exists());
        // dataset stats reads the layout too; what such data cannot tell prints as n/a.
        let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .args(["dataset", "stats", "--layout", name, "--sequence", "s"])
            .arg(&root)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{name}: {o:?}");
        if layout != Layout::Odometry {
            assert!(text.contains("| n/a | n/a |"), "{name}: {text}");
        }
        // export too; the scans have no rings, times or ids, so the file has no such fields.
        let ply = dir.path().join(format!("{name}.ply"));
        let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .args([
                "export",
                "--layout",
                name,
                "--sequence",
                "s",
                "--format",
                "ply",
            ])
            .arg("--data")
            .arg(&root)
            .arg("--out")
            .arg(&ply)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}: {o:?}");
        let (points, fields) = unicalib_core::io::export::read_points(&ply).unwrap();
        assert_eq!(points.len(), frame.points.len(), "{name}");
        assert_eq!(
            fields,
            unicalib_core::io::export::Fields::Measured,
            "{name}"
        );
    }
    for refused in [&["--flow", "oracle"][..], &["--init", "1,0,0,0,0,0"]] {
        let o = Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .args(["calibrate", "--data"])
            .arg(&seq)
            .args(refused)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("needs --gt"), "{err}");
    }
}

/// The bundled cascade on the regression subset (`recipes/test-world-regression.toml`: the
/// first 2 frames of each of test-world's four sequences, 16 exp2 samples, the realistic camera
/// depth, image-guided) as documented in docs/results.md ("The regression subset"): no
/// failure, 2.629 cm / 0.0589 deg, before the edge step 8.890 cm / 0.2331 deg. At most one
/// failure (the highway's first frame has been one: the edge step past the bound), and each
/// mean within 30% of its figure (other CPUs' oneDNN kernels round differently); the first
/// network alone (`--no-refine`) fails it.
#[test]
fn the_bundled_cascade_holds_its_figures_on_the_regression_subset() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_unicalib"))
            .current_dir(root)
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let data = dir.path().join("data");
    let eval = dir.path().join("eval");
    let (data_s, eval_s) = (data.to_str().unwrap(), eval.to_str().unwrap());
    run(&[
        "dataset",
        "make",
        "--recipe",
        "recipes/test-world-regression.toml",
        "--out",
        data_s,
    ]);
    run(&[
        "eval",
        "--flow",
        "model",
        "--data",
        data_s,
        "--protocol",
        "exp2",
        "--per-frame",
        "2",
        "--out",
        eval_s,
    ]);
    let text = std::fs::read_to_string(eval.join("report.json")).unwrap();
    let r: serde_json::Value = serde_json::from_str(&text).unwrap();
    let o = &r["overall"];
    let failures = o["failures"].as_u64().unwrap();
    assert!(failures <= 1, "{failures} failures of 16: {o}");
    assert_eq!(o["summary"]["count"].as_u64(), Some(16 - failures), "{o}");
    for (what, value, documented) in [
        ("translation", &o["summary"]["trans_mean_cm"], 2.629),
        ("rotation", &o["summary"]["rot_mean_deg"], 0.0589),
        (
            "translation before the edge step",
            &o["before_edge"]["trans_mean_cm"],
            8.890,
        ),
        (
            "rotation before the edge step",
            &o["before_edge"]["rot_mean_deg"],
            0.2331,
        ),
    ] {
        let v = value.as_f64().unwrap();
        assert!(
            (v / documented - 1.0).abs() <= 0.3,
            "{what}: {v} against the documented {documented}"
        );
    }
}

/// `bench cascade` times the default pipeline stage by stage as JSON: what ran (the cascade's
/// passes and guidance, or the flags'), and per-stage means whose parts add up to the total.
#[test]
fn bench_cascade_reports_each_stage_of_the_default_pipeline() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let bench = |extra: &[&str]| -> serde_json::Value {
        let out = succeed(
            Command::new(env!("CARGO_BIN_EXE_unicalib"))
                .current_dir(root)
                .args([
                    "bench",
                    "cascade",
                    "--frames",
                    "1",
                    "--per-frame",
                    "1",
                    "--out",
                ])
                .arg(dir.path())
                .args(extra),
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let v = bench(&["--passes", "2"]);
    assert_eq!(
        (&v["passes"], &v["calibrations"], &v["guided_boundaries"]),
        (
            &serde_json::json!(2),
            &serde_json::json!(1),
            &serde_json::json!(true)
        ),
        "{v}"
    );
    let t = &v["mean_ms"];
    let ms = |k: &str| t[k].as_f64().unwrap();
    let parts: f64 = [
        "projection_ms",
        "completion_ms",
        "camera_depth_ms",
        "network_ms",
        "pnp_ms",
    ]
    .iter()
    .map(|k| ms(k))
    .sum();
    assert!(ms("network_ms") > 0.0 && ms("edge_ms") > 0.0, "{t}");
    assert!(parts <= ms("total_ms") * 1.001, "{t}");
    let plain = bench(&[
        "--passes",
        "1",
        "--no-guided-boundaries",
        "--no-edge-refine",
    ]);
    assert_eq!(
        (&plain["guided_boundaries"], &plain["edge_refine"]),
        (&serde_json::json!(false), &serde_json::json!(false)),
        "{plain}"
    );
}
