//! Integration tests that run the built binary in temporary folders.
use std::path::Path;
use std::process::{Command, Output};

fn unicalib(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unicalib"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("binary runs")
}

/// Runs the binary, which must succeed, and parses what it printed as JSON.
fn unicalib_json(args: &[&str], cwd: &Path) -> serde_json::Value {
    let out = unicalib(args, cwd);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Renders the bundled scene into `out` (in `cwd`) with `extra` flags; it must succeed.
fn render_bundled(cwd: &Path, out: &str, extra: &[&str]) {
    let scene = unicalib_core::bundled::scene()
        .unwrap()
        .canonicalize()
        .unwrap();
    let mut args = vec!["render", "--scene", scene.to_str().unwrap(), "--out", out];
    args.extend_from_slice(extra);
    let o = unicalib(&args, cwd);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A temporary folder holding `seq`, `frames` frames of the bundled scene seen by
/// [`TINY_RIG`] (in `rig.toml`).
fn render_tiny_sequence(frames: u32) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("rig.toml"), TINY_RIG).unwrap();
    let frames = frames.to_string();
    render_bundled(
        dir.path(),
        "seq",
        &["--frames", &frames, "--rig", "rig.toml"],
    );
    dir
}

const TINY_RIG: &str = r#"
seed = 3
[camera]
width = 160
height = 48
kitti_p = [90.0, 0, 79.5, 0, 0, 90.0, 23.5, 0, 0, 0, 1, 0]
[lidar]
preset = "vlp16"
columns = 360
"#;

#[test]
fn render_then_overlay() {
    let dir = render_tiny_sequence(2);
    let seq = dir.path().join("seq");
    for f in [
        "calib.txt",
        "times.txt",
        "poses.txt",
        "sequence.json",
        "image_2/000001.png",
        "velodyne/000001.bin",
        "velodyne_meta/000001.bin",
        "depth_2/000001.exr",
        "instance_2/000001.png",
    ] {
        assert!(seq.join(f).exists(), "missing {f}");
    }
    assert_eq!(
        std::fs::read_to_string(seq.join("times.txt"))
            .unwrap()
            .lines()
            .count(),
        2
    );
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(seq.join("sequence.json")).unwrap()).unwrap();
    assert_eq!(info["frames"].as_array().unwrap().len(), 2);
    assert_eq!(info["lidar"]["name"], "VLP-16");
    let out = unicalib(
        &[
            "overlay",
            "--data",
            "seq",
            "--frame",
            "1",
            "--out",
            "ov.png",
            "--perturb",
            "1,-1,2,0.05,0,-0.05",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = unicalib(
        &[
            "export", "--data", "seq", "--frame", "1", "--format", "pcd", "--out", "scan.pcd",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (pts, fields) =
        unicalib_core::io::export::read_points(&dir.path().join("scan.pcd")).unwrap();
    // A render has rings, times and ids: they are exported.
    assert_eq!(fields, unicalib_core::io::export::Fields::WithMeta);
    assert_eq!(
        pts.len() * 16,
        std::fs::metadata(seq.join("velodyne/000001.bin"))
            .unwrap()
            .len() as usize
    );
    let img = image::open(dir.path().join("ov.png")).unwrap();
    assert_eq!((img.width(), img.height()), (160, 48));
    // The bundled network weights are found from a folder outside the repository (here the
    // whole cascade loads, then the 160x48 frame is refused as too small for the network).
    let out = unicalib(
        &[
            "calibrate",
            "--gt",
            "--data",
            "seq",
            "--flow",
            "model",
            "--passes",
            "1",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("unicalib-world-long-5") && err.contains("at least 480x160"),
        "{err}"
    );
}

/// Run in a temporary folder without `--scene`: the bundled scene is found from the binary.
#[test]
fn bench_prints_json() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("rig.toml"), TINY_RIG).unwrap();
    let out = unicalib(
        &["bench", "render", "--rig", "rig.toml", "--frames", "1"],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["lidar_mrays_per_s"].as_f64().unwrap() > 0.0);
    assert!(v["lidar_geometry_mrays_per_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["lidar_rays_per_sweep"], 16 * 360);
}

#[test]
fn scene_generate_and_info() {
    let dir = tempfile::tempdir().unwrap();
    let out = unicalib(
        &[
            "scene",
            "generate",
            "--kind",
            "urban",
            "--seed",
            "9",
            "--out",
            "s/nine.gltf",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = unicalib(&["scene", "info", "--scene", "s/nine.gltf"], dir.path());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("pedestrian"),
        "{text}"
    );
}

fn assert_fails(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, got success");
    assert!(
        err.contains("error:") && err.contains(needle),
        "stderr: {err}"
    );
    assert!(!err.contains("panicked"), "stderr: {err}");
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_fails(
        &unicalib(&["render", "--scene", "nope.gltf", "--out", "o"], d),
        "nope.gltf",
    );
    std::fs::write(d.join("bad.toml"), "[lidar]\ncolums = 5\n").unwrap();
    let scene = unicalib_core::bundled::scene()
        .unwrap()
        .canonicalize()
        .unwrap();
    let s = scene.to_str().unwrap();
    assert_fails(
        &unicalib(
            &["render", "--scene", s, "--out", "o", "--rig", "bad.toml"],
            d,
        ),
        "colums",
    );
    std::fs::write(d.join("bad2.toml"), "[lidar]\npreset = 'ouster'\n").unwrap();
    assert_fails(
        &unicalib(
            &["render", "--scene", s, "--out", "o", "--rig", "bad2.toml"],
            d,
        ),
        "ouster",
    );
    std::fs::write(d.join("bad3.toml"), "[camera]\nwidth = 0\n").unwrap();
    assert_fails(
        &unicalib(
            &["render", "--scene", s, "--out", "o", "--rig", "bad3.toml"],
            d,
        ),
        "empty",
    );
    assert_fails(
        &unicalib(&["render", "--scene", s, "--out", "o", "--frames", "0"], d),
        "frames",
    );
    assert_fails(
        &unicalib(&["overlay", "--data", "nowhere", "--out", "x.png"], d),
        "nowhere",
    );
    // A sequence whose scan was truncated.
    std::fs::write(d.join("rig.toml"), TINY_RIG).unwrap();
    assert!(unicalib(
        &["render", "--scene", s, "--out", "seq", "--rig", "rig.toml"],
        d
    )
    .status
    .success());
    // Into the same folder under another rig: refused, naming what differs (its frames are
    // not resumed under a new calib.txt).
    std::fs::write(
        d.join("rig2.toml"),
        TINY_RIG.replace("seed = 3", "seed = 4"),
    )
    .unwrap();
    assert_fails(
        &unicalib(
            &["render", "--scene", s, "--out", "seq", "--rig", "rig2.toml"],
            d,
        ),
        "other settings (seed differ)",
    );
    let bin = d.join("seq/velodyne/000000.bin");
    let bytes = std::fs::read(&bin).unwrap();
    std::fs::write(&bin, &bytes[..bytes.len() - 5]).unwrap();
    assert_fails(
        &unicalib(&["overlay", "--data", "seq", "--out", "x.png"], d),
        "000000.bin",
    );
    std::fs::write(&bin, []).unwrap();
    assert_fails(
        &unicalib(
            &[
                "export", "--data", "seq", "--format", "ply", "--out", "x.ply",
            ],
            d,
        ),
        "records for 0 points",
    );
    assert_fails(
        &unicalib(
            &[
                "overlay", "--data", "seq", "--layout", "kitti360", "--out", "x.png",
            ],
            d,
        ),
        "sequence",
    );
    assert_fails(
        &unicalib(&["overlay", "--data", "seq", "--out", "x.png"], d),
        "empty",
    );
    assert_fails(
        &unicalib(
            &[
                "overlay",
                "--data",
                "seq",
                "--out",
                "x.png",
                "--perturb",
                "1,2",
            ],
            d,
        ),
        "perturbation",
    );
    // A re-run keeps only whole frames: an empty scan, then a truncated image, is rendered
    // again, named, and whole afterwards.
    let rerender = || {
        let out = unicalib(
            &["render", "--scene", s, "--out", "seq", "--rig", "rig.toml"],
            d,
        );
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success(), "{err}");
        err
    };
    let err = rerender();
    assert!(
        err.contains("frame 0: rendered again") && err.contains("000000.bin"),
        "{err}"
    );
    assert_eq!(std::fs::read(&bin).unwrap(), bytes);
    let png = d.join("seq/image_2/000000.png");
    let whole = std::fs::read(&png).unwrap();
    std::fs::write(&png, &whole[..100]).unwrap();
    let err = rerender();
    assert!(
        err.contains("frame 0: rendered again") && err.contains("000000.png"),
        "{err}"
    );
    assert_eq!(std::fs::read(&png).unwrap(), whole);
    assert!(
        !rerender().contains("rendered again"),
        "whole frames are kept"
    );
    // Out-of-range numbers are refused before any work, naming the flag.
    for (args, needle) in [
        (
            &["overlay", "--out", "x.png", "--max-depth=0"][..],
            "--max-depth",
        ),
        (&["eval", "--threshold-px=-1"][..], "--threshold-px"),
        (
            &[
                "eval",
                "--protocol",
                "custom",
                "--rot-deg",
                "nan",
                "--trans-m",
                "0.1",
            ][..],
            "--rot-deg",
        ),
    ] {
        let mut all = vec![args[0], "--data", "seq"];
        all.extend_from_slice(&args[1..]);
        assert_fails(&unicalib(&all, d), needle);
    }
    assert_fails(
        &unicalib(
            &[
                "scene",
                "generate",
                "--kind",
                "urban",
                "--seed",
                "1",
                "--out",
                "g.gltf",
                "--pedestrians",
                "100000",
            ],
            d,
        ),
        "at most",
    );
    for (flag, needle) in [
        ("--iters", "--iters"),
        ("--passes", "--passes"),
        ("--view-passes", "--view-passes"),
    ] {
        assert_fails(
            &unicalib(&["eval", "--flow", "model", "--data", "seq", flag, "0"], d),
            needle,
        );
    }
    assert_fails(
        &unicalib(
            &[
                "eval", "--flow", "model", "--data", "seq", "--views", "side",
            ],
            d,
        ),
        "expected one of centre, flip, sides, sides-flip",
    );
    let depth_error = |flow: &str, spec: &str| {
        unicalib(
            &[
                "eval",
                "--flow",
                flow,
                "--data",
                "seq",
                "--camera-depth-error",
                spec,
            ],
            d,
        )
    };
    assert_fails(&depth_error("oracle", "perfect"), "needs --flow model");
    assert_fails(
        &depth_error("model", "nope.toml"),
        "or a readable TOML file",
    );
    std::fs::write(d.join("mono.toml"), "scale_sigm = 0.1\n").unwrap();
    assert_fails(&depth_error("model", "mono.toml"), "scale_sigm");
}

#[test]
fn calibrate_and_eval_with_oracle_flow() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("rig.toml"),
        TINY_RIG
            .replace("vlp16", "hdl64e")
            .replace("columns = 360", "columns = 1024"),
    )
    .unwrap();
    let scene = unicalib_core::bundled::scene()
        .unwrap()
        .canonicalize()
        .unwrap();
    assert!(unicalib(
        &[
            "render",
            "--scene",
            scene.to_str().unwrap(),
            "--frames",
            "2",
            "--out",
            "seq",
            "--rig",
            "rig.toml"
        ],
        d
    )
    .status
    .success());
    let out = unicalib(
        &[
            "calibrate",
            "--gt",
            "--data",
            "seq",
            "--frame",
            "1",
            "--init",
            "3,-2,1,0.05,0.05,-0.05",
            "--out",
            "cal",
        ],
        d,
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("quaternion") && d.join("cal/000001_after.png").exists(),
        "{text}"
    );
    let out = unicalib(
        &[
            "eval",
            "--data",
            "seq",
            "--protocol",
            "exp1",
            "--per-frame",
            "3",
            "--no-edge-refine",
            "--out",
            "ev",
        ],
        d,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("ev/report.json")).unwrap()).unwrap();
    assert_eq!(report["samples"].as_array().unwrap().len(), 6);
    // Exact flow without the edge step recovers every perturbation exactly.
    let overall = &report["overall"]["summary"];
    assert!(
        overall["trans_mean_cm"].as_f64().unwrap() < 0.01,
        "{overall}"
    );
    // The oracle runs the same pipeline as the network: by default the edge step follows
    // its pass, and each sample says what it did.
    let out = unicalib(
        &[
            "eval",
            "--data",
            "seq",
            "--protocol",
            "exp1",
            "--per-frame",
            "3",
            "--out",
            "ev3",
        ],
        d,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("ev3/report.json")).unwrap()).unwrap();
    let samples = report["samples"].as_array().unwrap();
    assert!(
        samples
            .iter()
            .all(|s| !s["edge"].is_null() && !s["network_error"].is_null()),
        "{}",
        report["samples"]
    );
    assert!(d.join("ev/error_cdf.png").exists() && d.join("seq/perturbations_exp1.json").exists());
    // The stored list is reused: a second run gives the same perturbations.
    let first = std::fs::read_to_string(d.join("seq/perturbations_exp1.json")).unwrap();
    assert!(unicalib(
        &[
            "eval",
            "--data",
            "seq",
            "--protocol",
            "exp1",
            "--per-frame",
            "3",
            "--out",
            "ev2"
        ],
        d
    )
    .status
    .success());
    assert_eq!(
        first,
        std::fs::read_to_string(d.join("seq/perturbations_exp1.json")).unwrap()
    );
    assert_fails(
        &unicalib(&["eval", "--data", "seq", "--protocol", "exp9"], d),
        "exp9",
    );
    assert_fails(
        &unicalib(&["eval", "--data", "seq", "--protocol", "custom"], d),
        "custom",
    );
    assert_fails(
        &unicalib(
            &["calibrate", "--gt", "--data", "seq", "--outliers", "2"],
            d,
        ),
        "outliers",
    );
    // A frame of --all that cannot be calibrated (here an empty scan) is reported and the
    // others go on; as the only frame it is the command's failure.
    std::fs::write(d.join("seq/velodyne/000001.bin"), b"").unwrap();
    let all = |extra: &[&str]| {
        let mut args = vec!["calibrate", "--gt", "--data", "seq", "--out", "cal-all"];
        args.extend_from_slice(extra);
        unicalib(&args, d)
    };
    let out = all(&["--all"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("frame 1: FAILED") && text.contains("empty point cloud"),
        "{text}"
    );
    assert!(text.contains("failures 1 of 2"), "{text}");
    assert_fails(&all(&["--frame", "1"]), "empty point cloud");
}

/// `doctor` says whether this build has CUDA; where no CUDA device can be used, `--device cuda`
/// is an error that says which is missing (the library or the device), and an unknown device
/// names the ones there are.
#[test]
fn doctor_and_device_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = unicalib(&["doctor"], d);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("libtorch OK"), "{stdout}");
    assert!(stdout.contains("CUDA: "), "{stdout}");
    let cuda_built = stdout.contains("CUDA: in this build");
    let train = |device: &str| {
        unicalib(
            &[
                "train", "--config", "tiny", "--data", "nope", "--out", "run", "--device", device,
            ],
            d,
        )
    };
    if !cuda_built {
        assert_fails(&train("cuda"), "make build-cuda");
    } else if stdout.contains(" 0 device(s)") {
        assert_fails(&train("cuda"), "sees no CUDA device");
    }
    assert_fails(&train("mps"), "cpu or cuda");
}

/// `lidar compare` holds the real HDL-64E preset against the simulator's earlier one on the
/// same world: the real one's top ring rises near the sensor (its laser sits 0.2 m above the
/// axis), its intensity reads 0 for weak returns, and nothing returns beyond 80 m.
#[test]
fn lidar_compare_tells_the_real_hdl64e_from_the_ideal_one() {
    let dir = tempfile::tempdir().unwrap();
    for (name, preset) in [("ideal", "hdl64e-ideal"), ("real", "hdl64e")] {
        let rig = format!(
            "[camera]\nwidth = 160\nheight = 48\nkitti_p = [90.0, 0, 79.5, 0, 0, 90.0, 23.5, 0, 0, 0, 1, 0]\n[lidar]\npreset = '{preset}'\ncolumns = 700\n"
        );
        std::fs::write(dir.path().join(format!("{name}.toml")), rig).unwrap();
        render_bundled(dir.path(), name, &["--rig", &format!("{name}.toml")]);
    }
    let v = unicalib_json(&["lidar", "compare", "ideal", "real", "--json"], dir.path());
    let f = |side: &str, key: &str| v[side][key].as_f64().unwrap_or(f64::NAN);
    for side in ["ideal", "real"] {
        let s = if side == "ideal" { "a" } else { "b" };
        assert_eq!(v[s]["rings_from_metadata"], true);
        assert!(f(s, "points_per_sweep") > 10_000.0, "{side}: {v}");
    }
    // Lasers at the origin: the top ring at one elevation at every range.
    let near_far =
        |s: &str| f(s, "top_ring_elevation_near_deg") - f(s, "top_ring_elevation_far_deg");
    if f("a", "top_ring_elevation_near_deg").is_finite() {
        assert!(near_far("a").abs() < 0.05, "{v}");
    }
    assert!(near_far("b") > 0.5, "{v}");
    assert_eq!(f("a", "intensity_zero_share"), 0.0);
    assert!(f("b", "intensity_zero_share") > 0.02, "{v}");
    assert_eq!(f("b", "intensity_hundredths_share"), 1.0);
    assert!(
        f("a", "range_max_m") > 80.0 && f("b", "range_max_m") <= 80.0,
        "{v}"
    );
    // The table prints every row with its ratio.
    let out = unicalib(&["lidar", "compare", "ideal", "real"], dir.path());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("| top ring elevation at 4-8 m, deg |"),
        "{text}"
    );
    assert_eq!(text.matches("\n| ").count(), 31, "{text}");
}

/// `camera compare` tells the KITTI-like sensor from the ideal one on the same frames: only
/// the noisy one has sensor noise and blown-out sky; a folder without images is refused by
/// name.
#[test]
fn camera_compare_tells_the_kitti_like_sensor_from_the_ideal_one() {
    let dir = tempfile::tempdir().unwrap();
    for (name, imaging) in [
        (
            "ideal",
            "exposure = 1.0\nvignetting = 0.0\nshot_noise = 0.0\nread_noise = 0.0",
        ),
        ("kitti", ""),
    ] {
        let rig = format!(
            "[camera]\nwidth = 320\nheight = 96\nkitti_p = [180.0, 0, 159.5, 0, 0, 180.0, 47.5, 0, 0, 0, 1, 0]\n[lidar]\ncolumns = 200\n[render.imaging]\n{imaging}\n"
        );
        std::fs::write(dir.path().join(format!("{name}.toml")), rig).unwrap();
        render_bundled(
            dir.path(),
            name,
            &["--rig", &format!("{name}.toml"), "--frames", "2"],
        );
    }
    let v = unicalib_json(
        &["camera", "compare", "ideal", "kitti", "--json"],
        dir.path(),
    );
    assert_eq!(
        (v["a"]["frames"].as_u64(), v["b"]["frames"].as_u64()),
        (Some(2), Some(2))
    );
    let f = |side: &str, key: &str| v[side]["per_frame"][0][key].as_f64().unwrap();
    // Measured 0.91 (texture at this size) and 3.13 grey levels.
    assert!(f("b", "noise_sigma") > 2.0 * f("a", "noise_sigma"), "{v}");
    assert!(
        f("a", "saturated_share") < 0.01 && f("b", "saturated_share") > 0.02,
        "{v}"
    );
    let out = unicalib(&["camera", "compare", "ideal", "kitti"], dir.path());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("| pixels with a channel at 255 | 0.0"),
        "{text}"
    );
    assert_eq!(text.matches("\n| ").count(), 14, "{text}");
    std::fs::create_dir(dir.path().join("empty")).unwrap();
    let out = unicalib(&["camera", "compare", "empty", "kitti"], dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no image"), "{err}");
}

/// `depth stats` scores an emulated estimator on a rendered sequence: the ground truth
/// itself is exact, an anchored preset is not and names its anchor, a typo is an error.
#[test]
fn depth_stats_scores_presets_against_the_ground_truth() {
    let dir = render_tiny_sequence(1);
    let stats = |preset: &str| {
        let args = [
            "depth", "stats", "--preset", preset, "--data", "seq", "--json",
        ];
        unicalib_json(&args, dir.path())
    };
    let exact = stats("perfect");
    assert_eq!(exact["metrics"]["abs_rel"], 0.0);
    assert_eq!(exact["metrics"]["delta1"], 1.0);
    let da = stats("da1-zero-shot");
    assert!(da["metrics"]["abs_rel"].as_f64().unwrap() > 0.02, "{da}");
    assert_eq!(da["target"]["abs_rel"], 0.085);
    let out = unicalib(
        &["depth", "stats", "--preset", "da9", "--data", "seq"],
        dir.path(),
    );
    assert_fails(&out, "not a preset");
}

/// The camera image puts a fattened estimate's boundaries back where the objects end
/// (`--guided-boundaries`, unicalib_calib::depth::guided): on the realistic preset, whose
/// foreground spreads 3 px over the background, boundary recall and AbsRel both improve.
#[test]
fn guided_boundaries_take_a_fattened_estimate_back_to_the_silhouettes() {
    let dir = render_tiny_sequence(1);
    let stats = |guided: bool| {
        let mut args = vec![
            "depth",
            "stats",
            "--preset",
            "realistic",
            "--data",
            "seq",
            "--json",
            "--seeds",
            "2",
        ];
        if guided {
            args.push("--guided-boundaries");
        }
        let v = unicalib_json(&args, dir.path());
        assert_eq!(v["guided_boundaries"], guided);
        let m = |k: &str| v["metrics"][k].as_f64().unwrap();
        (m("boundary_recall"), m("abs_rel"))
    };
    let (recall_off, abs_rel_off) = stats(false);
    let (recall_on, abs_rel_on) = stats(true);
    eprintln!(
        "recall {recall_off:.3} -> {recall_on:.3}, AbsRel {abs_rel_off:.4} -> {abs_rel_on:.4}"
    );
    // Measured on this render: 0.741 -> 0.924; half the gain is required.
    assert!(recall_on > recall_off + 0.09, "{recall_off} -> {recall_on}");
    assert!(abs_rel_on < abs_rel_off, "{abs_rel_off} -> {abs_rel_on}");
}

/// An output folder that cannot be made is an error before any work (issue 32): nothing is
/// calibrated or evaluated first.
#[test]
fn an_unwritable_output_folder_fails_before_the_work() {
    let dir = render_tiny_sequence(1);
    std::fs::write(dir.path().join("a-file"), "").unwrap();
    for cmd in [
        &[
            "calibrate",
            "--gt",
            "--data",
            "seq",
            "--flow",
            "oracle",
            "--out",
            "a-file/out",
        ][..],
        &[
            "eval",
            "--data",
            "seq",
            "--protocol",
            "exp2",
            "--per-frame",
            "1",
            "--out",
            "a-file/out",
        ][..],
    ] {
        let out = unicalib(cmd, dir.path());
        assert_fails(&out, "cannot create the folder");
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(
            !said.contains("translation") && !said.contains("| "),
            "{cmd:?} worked first: {said}"
        );
    }
}

/// The default rig's HDL-64E against real KITTI sweeps (`docs/simulator.md`): one full sweep
/// of the bundled scene lands within 20% of the real figures the preset was fitted to (the
/// zeros within 25%), so a change to the sensor model or the materials that loses the fit
/// fails here (the materials before the fit read a median of 0.20; measured now: mean 0.312,
/// median 0.33, p95 0.53, zeros 7.7%, 76% beyond 40 m).
#[test]
fn the_default_hdl64e_sweep_matches_real_kitti_statistics() {
    let dir = tempfile::tempdir().unwrap();
    render_bundled(dir.path(), "seq", &[]);
    let v = unicalib_json(&["lidar", "compare", "seq", "seq", "--json"], dir.path());
    let f = |key: &str| v["b"][key].as_f64().unwrap_or(f64::NAN);
    // (statistic, the real figure, allowed relative deviation)
    for (key, real, tolerance) in [
        ("points_per_sweep", 121_000.0, 0.08),
        ("top_ring_elevation_near_deg", 4.3, 0.2),
        ("top_ring_elevation_far_deg", 2.2, 0.2),
        ("intensity_mean", 0.265, 0.2),
        ("intensity_median", 0.28, 0.2),
        ("intensity_p95", 0.47, 0.2),
        ("intensity_zero_share", 0.095, 0.25),
        ("intensity_zero_share_beyond_40m", 0.66, 0.2),
        ("azimuth_step_median_deg", 0.179, 0.05),
        ("range_second_difference_cm", 2.45, 0.2),
        ("close_returns_per_sweep", 40.0, 0.5),
    ] {
        let x = f(key);
        assert!(
            (x / real - 1.0).abs() <= tolerance,
            "{key}: {x} against the real {real} (+-{tolerance})"
        );
    }
    assert!(f("range_max_m") <= 80.0 && f("intensity_hundredths_share") == 1.0);
    // KITTI's car's shadow, sector by sector (`lowest_seen_elevation_deg`, 10 deg each from
    // -180): the real full sweeps see nothing below -20.0 deg ahead and -17.7 deg behind,
    // -21.9 deg 20-40 deg off the rear, and the ground to the sides down to the lowest laser.
    // The car before the fit (its roof 2.35 m behind the LiDAR) hid everything below -9 deg
    // behind.
    let seen: Vec<f64> = v["b"]["lowest_seen_elevation_deg"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect();
    let sectors = |mids: &[f64]| {
        mids.iter()
            .map(|m| seen[((m + 180.0) / 10.0) as usize])
            .sum::<f64>()
            / mids.len() as f64
    };
    for (name, mids, real) in [
        ("ahead", &[-5.0, 5.0][..], -20.04),
        ("behind", &[-175.0, 175.0][..], -17.68),
        ("off the rear", &[-155.0, -145.0, 145.0, 155.0][..], -21.92),
    ] {
        let x = sectors(mids);
        assert!(
            (x - real).abs() <= 1.2,
            "{name}: {x} against the real {real}"
        );
    }
    assert!(sectors(&[-85.0, -95.0, 85.0, 95.0]) < -22.0, "{seen:?}");
}

/// Every command reads a frame through one loader that checks what unicalib wrote beside it
/// (issue 32, case 6): a scan with a point more than its side file, or an image of another
/// size than `sequence.json`'s camera, is refused by overlay, oracle calibrate and eval, and
/// dataset stats alike, naming the file.
#[test]
fn every_command_refuses_a_frame_whose_files_disagree() {
    let dir = render_tiny_sequence(1);
    let d = dir.path();
    let commands: [&[&str]; 4] = [
        &["overlay", "--data", "seq", "--frame", "0", "--out", "o.png"],
        &[
            "calibrate",
            "--gt",
            "--data",
            "seq",
            "--flow",
            "oracle",
            "--out",
            "c",
        ],
        &[
            "eval",
            "--data",
            "seq",
            "--flow",
            "oracle",
            "--protocol",
            "exp2",
            "--per-frame",
            "1",
            "--out",
            "e",
        ],
        &["dataset", "stats", "seq"],
    ];
    for cmd in commands {
        let out = unicalib(cmd, d);
        assert!(
            out.status.success(),
            "{cmd:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // One point more in the scan than its side file describes.
    let bin = d.join("seq/velodyne/000000.bin");
    let original = std::fs::read(&bin).unwrap();
    let mut longer = original.clone();
    longer.extend_from_slice(&original[..16]);
    std::fs::write(&bin, &longer).unwrap();
    for cmd in commands {
        assert_fails(&unicalib(cmd, d), "velodyne_meta/000000.bin");
    }
    std::fs::write(&bin, &original).unwrap();
    // An image of another size than the sequence's camera.
    let png = d.join("seq/image_2/000000.png");
    image::RgbImage::new(100, 30).save(&png).unwrap();
    for cmd in commands {
        let out = unicalib(cmd, d);
        assert_fails(&out, "100x30");
    }
}

/// `confidence fit` on a validation report (the world cascade on val-world, committed as
/// tests/data/confidence_report.json), then `confidence check` with what it fitted: on the
/// data it was fitted on, 68% of the errors lie within the stated 1-sigma on every axis (the
/// scales are fitted at that share; a median / 0.674 fit held 0.61-0.68 on this report) and
/// the verdict flags at least 90% of the bad calibrations. Several reports pool. A report without evidence is a clear error.
#[test]
fn a_confidence_model_fitted_on_a_report_states_calibrated_sigmas() {
    let dir = tempfile::tempdir().unwrap();
    let report = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/confidence_report.json");
    let model = dir.path().join("model.json");
    let m = unicalib_json(
        &[
            "confidence",
            "fit",
            "--report",
            report.to_str().unwrap(),
            "--out",
            model.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(m["scale"]["rot_deg"][0].as_f64().unwrap() > 1.0, "{m}");
    // Reports pool: the same report twice is twice the calibrations, the same quantiles.
    let r1 = report.to_str().unwrap();
    let out = unicalib(
        &[
            "confidence",
            "fit",
            "--report",
            r1,
            r1,
            "--out",
            "twice.json",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    let samples: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let n = samples["samples"].as_array().unwrap().len();
    assert!(
        out.status.success() && err.contains(&format!("fitted on {} calibrations", 2 * n)),
        "{err}"
    );
    let twice: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(twice["scale"], m["scale"]);
    assert_eq!(twice["fitted_on"].as_str().unwrap(), format!("{r1}, {r1}"));
    let r = unicalib_json(
        &[
            "confidence",
            "check",
            "--report",
            report.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "--out",
            "rel",
        ],
        dir.path(),
    );
    for v in r["within_one_sigma"].as_array().unwrap() {
        let v = v.as_f64().unwrap();
        assert!((0.67..0.72).contains(&v), "{r}");
    }
    assert!(r["bad_flagged_rate"].as_f64().unwrap() >= 0.9, "{r}");
    assert!(dir.path().join("rel/reliability.png").exists());
    let plain = dir.path().join("plain.json");
    std::fs::write(&plain, r#"{"samples": []}"#).unwrap();
    let out = unicalib(
        &["confidence", "fit", "--report", plain.to_str().unwrap()],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("needs at least 8"),
        "{err}"
    );
}

/// A camera bumped 6 s into a 12 s drive (1 deg and 5 cm): `calibrate --track` declares the
/// change within a few frames, places it, re-estimates, raises no false alarm; a replay of
/// its estimates with the same settings gives the same track, and with a test that cannot
/// pass, none.
#[test]
fn the_tracker_finds_a_bumped_camera_and_re_estimates() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let rig = "seed = 5\n[camera]\nwidth = 620\nheight = 188\nkitti_p = [359.428, 0, 303.5964, 0, 0, 359.428, 92.60785, 0, 0, 0, 1, 0]\n[lidar]\npreset = \"vlp16\"\ncolumns = 900\n[timing]\nframe_rate = 2.0\n[extrinsic.change]\nat_s = 6.0\nrotation_deg = [0.4, -0.7, 0.6]\ntranslation_m = [0.03, -0.024, 0.032]\n";
    std::fs::write(d.join("rig.toml"), rig).unwrap();
    render_bundled(d, "seq", &["--frames", "24", "--rig", "rig.toml"]);
    let track = |extra: &[&str], out: &str| -> serde_json::Value {
        let mut args = vec![
            "calibrate",
            "--data",
            "seq",
            "--gt",
            "--init",
            "0,0,0,0,0,0",
            "--track",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        let o = unicalib(&args, d);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(d.join(out).join("track.json")).unwrap();
        serde_json::from_str(&text).unwrap()
    };
    let t = track(&[], "t");
    let s = &t["score"];
    assert_eq!(s["false_alarms"], 0, "{s}");
    let c = &s["changes"][0];
    assert_eq!(c["first_frame"], 12, "{s}");
    assert!(
        (c["rotation_deg"].as_f64().unwrap() - 1.005).abs() < 0.01,
        "{c}"
    );
    // Declared once half the window holds the new mounting and the test has held on three
    // frames (measured: frame 19, 3.5 s after the change).
    let detected = c["detected_frame"].as_u64().expect("detected");
    assert!((12..=20).contains(&detected), "{c}");
    let event = (t["states"].as_array().unwrap().iter())
        .find_map(|s| s.get("event"))
        .unwrap();
    assert!(
        event["change_frame"].as_u64().unwrap().abs_diff(12) <= 1,
        "{event}"
    );
    // The oracle's floor on this rig is 0.10 deg / 2.1 cm at the end (measured); without the
    // re-estimate it would be the whole change, 1 deg / 5 cm.
    let e = s["final_error"].as_array().unwrap();
    assert!(
        e[0].as_f64().unwrap() < 0.25 && e[1].as_f64().unwrap() < 4.0,
        "{s}"
    );
    // calibration.json holds the new mounting.
    assert!(d.join("t/calibration.json").exists() && d.join("t/track.png").exists());
    // The replay's estimates round-trip through their offsets (to 1e-15): the same track.
    let again = track(&["--track-from", "t/track.json"], "r");
    let digest = |t: &serde_json::Value| -> Vec<(u64, Option<u64>, f64)> {
        (t["states"].as_array().unwrap().iter())
            .map(|s| {
                let change = s.get("event").map(|e| e["change_frame"].as_u64().unwrap());
                let z = s["z"].as_f64().unwrap_or(-1.0);
                (
                    s["frames_used"].as_u64().unwrap(),
                    change,
                    (z * 1e6).round(),
                )
            })
            .collect()
    };
    assert_eq!(digest(&again), digest(&t));
    let never = track(&["--track-from", "t/track.json", "--track-z", "1e9"], "n");
    assert!(never["score"]["changes"][0]["detected_frame"].is_null());
    for (flags, needle) in [
        (["--joint", "--starts=1"], "does not take --joint"),
        (["--track-window", "1"], "window"),
    ] {
        let mut args = vec![
            "calibrate",
            "--data",
            "seq",
            "--gt",
            "--track",
            "--out",
            "x",
        ];
        args.extend(flags);
        assert_fails(&unicalib(&args, d), needle);
    }
}
