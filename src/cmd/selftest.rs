//! `selftest`, the main job: render the bundled scene, apply a fixed list of known
//! perturbations, recover them with the cascade (motion compensation, edge step) and print
//! the true-vs-recovered table with PASS/FAIL against stated thresholds.
use crate::args::{scene_or_bundled, CascadeArgs, RefineArgs};
use crate::cmd::eval::write_sample_overlay;
use crate::cmd::networks::{cascade_name, depth_error_label, load_plan, views_label};
use crate::cmd::render::{render, Stale};
use anyhow::{bail, Result};
use std::path::{Path, PathBuf};
use unicalib_calib::edges::EdgeRefineParams;
use unicalib_calib::frame::{CalibFrame, CameraDepthSource};
use unicalib_calib::metrics::{calib_error, summarize, CalibError};
use unicalib_calib::perturb::{PerturbRange, Perturbation};
use unicalib_calib::pipeline::{EdgeOutcome, StageTimes};
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_core::Se3;
use unicalib_net::infer::calibrate_frame;

#[derive(clap::Args)]
pub struct SelftestArgs {
    /// The scene (default: the bundled scenes/urban.gltf; no training sequence uses it:
    /// training uses other seeds).
    #[arg(long)]
    scene: Option<PathBuf>,
    #[arg(long, default_value = "out/selftest")]
    out: PathBuf,
    /// Frames to render (one every 0.5 s of driving).
    #[arg(long, default_value_t = 4)]
    frames: u32,
    /// Known perturbations per frame, from a fixed list (Exp2 range: +-10 deg, +-0.25 m).
    #[arg(long, default_value_t = 3)]
    per_frame: usize,
    /// PASS needs each axis's mean translation error (x, y, z in the camera frame, over the
    /// samples) under these, cm; one number stands for all three axes.
    #[arg(long, value_parser = axes, default_value = SELFTEST_MAX_TRANS_CM)]
    max_trans_cm: [f64; 3],
    /// PASS needs each axis's mean rotation error (roll, pitch, yaw about the camera's x, y, z)
    /// under these, degrees; one number stands for all three.
    #[arg(long, value_parser = axes, default_value = SELFTEST_MAX_ROT_DEG)]
    max_rot_deg: [f64; 3],
    /// PASS also needs the networks' passes alone (their estimate before the edge step) under
    /// these per axis, cm and degrees, so that a broken cascade fails even where the edge step
    /// would make up for it; and no pass may end beyond the bound. Checked when the edge step
    /// runs.
    #[arg(long, value_parser = axes, default_value = SELFTEST_MAX_PASSES_TRANS_CM)]
    max_passes_trans_cm: [f64; 3],
    #[arg(long, value_parser = axes, default_value = SELFTEST_MAX_PASSES_ROT_DEG)]
    max_passes_rot_deg: [f64; 3],
    /// The emulated monocular estimator's error for every stage: `realistic` (the default:
    /// as a real estimator errs, with its foreground fattened), `own` (each network's training
    /// setting), `perfect` (ground-truth depth), `default`, another preset (`da1-kitti`, ...),
    /// or a TOML file of `MonoDepthErrorModel` fields (missing ones take the defaults).
    #[arg(long, default_value = "realistic")]
    camera_depth_error: String,
    /// A fault to inject, to show that the selftest fails when it should: the camera depth
    /// shifted right by this many pixels (an estimator registered to another pixel grid).
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    fault_depth_shift_px: i32,
    /// A fault to inject: calibration takes the camera's fx as this fraction too long (0.02:
    /// 2%); the images are rendered with the true one.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    fault_fx_error: f64,
    #[command(flatten)]
    depth: crate::args::CameraDepthArgs,
    /// Rig file (default: KITTI's rig with the real HDL-64E and the car's body;
    /// `rigs/kitti-ideal.toml` is the sensor the ideal-world cascade was trained on). Its frame
    /// rate defaults to 2 frames per second here.
    #[arg(long)]
    rig: Option<PathBuf>,
    #[command(flatten)]
    cascade: CascadeArgs,
    #[command(flatten)]
    refine: RefineArgs,
}

/// The selftest's stated thresholds per axis: 1.4 times the mean error per axis the default
/// cascade reaches on the default rig with the realistic camera depth, image-guided (measured
/// x, y, z 0.736 / 0.840 / 0.804 cm and roll, pitch, yaw 0.0799 / 0.0285 / 0.0428 deg;
/// docs/results.md, "The selftest"), so that a real regression or an injected fault fails it
/// (tests/network.rs): the LiDAR's ignored timestamps cost 1.53x in x, the camera depth 2 px
/// off 3.11x in pitch.
pub const SELFTEST_MAX_TRANS_CM: &str = "1.03,1.18,1.13";
pub const SELFTEST_MAX_ROT_DEG: &str = "0.112,0.040,0.060";
/// The same for the passes alone, before the edge step, at twice their measured mean (x, y,
/// z 11.528 / 6.689 / 5.898 cm, roll, pitch, yaw 0.0757 / 0.3898 / 0.1122 deg).
pub const SELFTEST_MAX_PASSES_TRANS_CM: &str = "23.1,13.4,11.8";
pub const SELFTEST_MAX_PASSES_ROT_DEG: &str = "0.15,0.78,0.22";

/// Per-axis thresholds: three comma-separated numbers, or one for all three axes.
fn axes(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    let v = match v.as_slice() {
        [a] => [*a; 3],
        [a, b, c] => [*a, *b, *c],
        _ => return Err(format!("{s:?}: one number or three (x,y,z)")),
    };
    match v.iter().all(|x| x.is_finite() && *x > 0.0) {
        true => Ok(v),
        false => Err(format!("{s:?}: thresholds must be positive")),
    }
}

/// The selftest's injected faults on a frame as calibration holds it.
fn with_faults(mut frame: CalibFrame, a: &SelftestArgs) -> CalibFrame {
    frame.camera.fx *= 1.0 + a.fault_fx_error;
    let dx = a.fault_depth_shift_px;
    if dx != 0 {
        let w = frame.camera.width as usize;
        let shift = |d: &[f32]| -> Vec<f32> {
            let mut out = vec![0.0; d.len()];
            for (row_in, row_out) in d.chunks(w).zip(out.chunks_mut(w)) {
                for (x, v) in row_out.iter_mut().enumerate() {
                    let src = x as i64 - dx as i64;
                    if (0..w as i64).contains(&src) {
                        *v = row_in[src as usize];
                    }
                }
            }
            out
        };
        if let CameraDepthSource::Emulate(d) | CameraDepthSource::Given(d) = &mut frame.depth {
            *d = shift(d);
        }
        frame.depth_area = frame.depth_area.as_deref().map(|d| shift(d).into());
    }
    frame
}

/// The fixed list of known perturbations of the selftest.
pub fn selftest_perturbations(n: usize) -> Vec<Perturbation> {
    PerturbRange::EXP2.test_list(0x5E1F_7E57, n)
}

pub fn run(a: &SelftestArgs) -> Result<()> {
    if a.per_frame == 0 {
        bail!("--per-frame must be at least 1");
    }
    if a.fault_fx_error.is_nan() || a.fault_fx_error.abs() >= 0.5 {
        bail!("--fault-fx-error {}: within (-0.5, 0.5)", a.fault_fx_error);
    }
    let seq = a.out.join("sequence");
    let mut rig = crate::args::rig_file(a.rig.as_deref())?;
    rig.timing.frame_rate = rig.timing.frame_rate.or(Some(2.0));
    let scene = scene_or_bundled(a.scene.clone())?;
    println!("{}", render(&scene, a.frames, &seq, &rig, Stale::Replace)?);
    if !selftest(a, &seq)? {
        std::process::exit(1);
    }
    Ok(())
}

/// Calibrates the rendered sequence `seq` under the fixed perturbations and prints the
/// recovered-vs-true table with PASS/FAIL. Returns whether it passed.
fn selftest(a: &SelftestArgs, seq: &Path) -> Result<bool> {
    let c = &a.cascade;
    let (plan, device) = (c.plan()?, c.device()?);
    let mut opts = c.infer_options(&plan, &a.refine)?;
    // The selftest reads the realistic depth image-guided whatever the cascade, unless
    // --no-guided-boundaries, and then the edge step's settings for that depth, unless
    // --edge-params names others.
    let guided = a.refine.guided(true)?;
    if let (Some(e), None, Some(_)) = (&mut opts.edge_refine, &a.refine.edge_params, guided) {
        *e = EdgeRefineParams::REALISTIC;
    }
    let learned = a.depth.learned()?;
    let depth_error = (a.camera_depth_error != "own" && learned.is_none())
        .then_some(a.camera_depth_error.as_str());
    let loaded = load_plan(&plan, device, depth_error)?;
    let stages: Vec<_> = loaded.iter().map(|l| l.stage()).collect();
    let layout = SequenceLayout::new(seq);
    let n = layout.frame_count()?;
    let list = selftest_perturbations(n as usize * a.per_frame);
    let pnp = unicalib_net::infer::model_pnp_params();
    println!(
        "{:>3} {:>5} | {:>38} | {:>38} | {:>8} {:>8} | {:>8} {:>8}",
        "#",
        "frame",
        "true dT: roll pitch yaw deg, x y z cm",
        "recovered dT",
        "err cm",
        "err deg",
        "init cm",
        "init deg"
    );
    let (mut errors, mut failures, mut times) = (vec![], 0, vec![]);
    // The passes' own estimates before the edge step, and how many ended beyond the bound.
    let (mut passes_errors, mut passes_failures) = (vec![], 0);
    std::fs::create_dir_all(&a.out)?;
    for i in 0..n {
        let frame =
            CalibFrame::from_sequence(&layout, i)?.with_sequence_guidance(&layout, i, guided)?;
        let frame = match &learned {
            Some(net) => crate::args::with_learned_depth(frame, &layout, i, net)?,
            None => frame,
        };
        let frame = with_faults(frame, a);
        for k in 0..a.per_frame {
            let idx = i as usize * a.per_frame + k;
            let p = list[idx];
            let c = calibrate_frame(&stages, &frame, &p, &pnp, &opts, idx as u64, device)?;
            times.push(c.times);
            match c.passes_error {
                Some(e) => passes_errors.push(e),
                None => passes_failures += 1,
            }
            let delta = p.to_se3();
            let r = match &c.result {
                Ok(r) => r,
                Err(e) => {
                    println!("{idx:>3} {i:>5} | {} | FAILED: {e}", fmt(&delta));
                    failures += 1;
                    continue;
                }
            };
            print_row(idx, i, &delta, r.error, &r.correction);
            let overlay = a.out.join(format!("overlay_{idx:03}.png"));
            write_sample_overlay(seq, i, r, &frame.cam_from_lidar, &overlay)?;
            errors.push(r.error);
            if let Some(why) = &c.stop {
                println!("{:>9} the cascade stopped early, {why}", "");
            }
            if let Some(EdgeOutcome::Kept(why)) = &c.edge {
                println!("{:>9} kept the network's estimate: {why}", "");
            }
        }
    }
    let label = format!(
        "selftest (network {}, unseen scene, Exp2 range{}{}{}{})",
        cascade_name(&loaded),
        views_label(&opts),
        depth_error_label(depth_error, learned.is_some()),
        if guided.is_some() {
            ", image-guided boundaries"
        } else {
            ""
        },
        fault_label(a)
    );
    let passes = opts.edge_refine.is_some().then_some(PassesCheck {
        errors: &passes_errors,
        failures: passes_failures,
    });
    Ok(verdict(a, &label, &errors, failures, passes, &times))
}

/// The passes' own estimates (before the edge step) that the verdict also checks.
struct PassesCheck<'a> {
    errors: &'a [CalibError],
    /// Samples whose passes gave no estimate within the bound.
    failures: usize,
}

/// What the table's label adds for injected faults.
fn fault_label(a: &SelftestArgs) -> String {
    let mut s = String::new();
    if a.fault_depth_shift_px != 0 {
        s += &format!(
            ", FAULT: camera depth shifted {} px",
            a.fault_depth_shift_px
        );
    }
    if a.fault_fx_error != 0.0 {
        s += &format!(", FAULT: fx {:+.1}%", 100.0 * a.fault_fx_error);
    }
    s
}

/// A correction as the table prints it: roll, pitch, yaw in degrees, x, y, z in cm.
fn fmt(s: &Se3) -> String {
    let (r, p, y) = s.euler_xyz();
    let t = s.translation * 100.0;
    format!(
        "{:>6.2} {:>6.2} {:>6.2} {:>6.1} {:>6.1} {:>6.1}",
        r.to_degrees(),
        p.to_degrees(),
        y.to_degrees(),
        t.x,
        t.y,
        t.z
    )
}

fn print_row(idx: usize, frame: u32, delta: &Se3, error: CalibError, recovered: &Se3) {
    let init = calib_error(delta, &Se3::IDENTITY);
    println!(
        "{idx:>3} {frame:>5} | {} | {} | {:>8.3} {:>8.4} | {:>8.2} {:>8.3}",
        fmt(delta),
        fmt(recovered),
        error.trans_mean_cm,
        error.rot_mean_deg,
        init.trans_mean_cm,
        init.rot_mean_deg
    );
}

/// Prints the summary table, the stage times and PASS/FAIL; whether it passed.
fn verdict(
    a: &SelftestArgs,
    label: &str,
    errors: &[CalibError],
    failures: usize,
    passes: Option<PassesCheck>,
    times: &[StageTimes],
) -> bool {
    let s = summarize(errors);
    print!("{}", s.table(label));
    let t = StageTimes::mean(times);
    println!(
        "per sample: depth generation {:.1} ms, network {:.1} ms, PnP {:.1} ms, total {:.1} ms",
        t.projection_ms + t.completion_ms + t.camera_depth_ms,
        t.network_ms,
        t.pnp_ms,
        t.total_ms
    );
    let under = |v: [f64; 3], max: [f64; 3]| v.iter().zip(max).all(|(v, m)| *v < m);
    let f = |v: [f64; 3], p: usize| format!("{:.p$} / {:.p$} / {:.p$}", v[0], v[1], v[2]);
    let passes = passes.map(|p| (summarize(p.errors), p.failures));
    let passes_pass = passes.as_ref().is_none_or(|(ps, pf)| {
        *pf == 0
            && under(ps.trans_axes_cm, a.max_passes_trans_cm)
            && under(ps.rot_axes_deg, a.max_passes_rot_deg)
    });
    if let Some((ps, pf)) = &passes {
        println!(
            "passes alone (before the edge step): mean error per axis x/y/z {} cm (thresholds {}), roll/pitch/yaw {} deg (thresholds {}); {} beyond the bound or without an estimate",
            f(ps.trans_axes_cm, 3),
            f(a.max_passes_trans_cm, 2),
            f(ps.rot_axes_deg, 4),
            f(a.max_passes_rot_deg, 3),
            pf
        );
    }
    let pass = failures == 0
        && s.count > 0
        && under(s.trans_axes_cm, a.max_trans_cm)
        && under(s.rot_axes_deg, a.max_rot_deg)
        && passes_pass;
    println!(
        "{}: mean error per axis x/y/z {} cm (thresholds {}), roll/pitch/yaw {} deg (thresholds {}); {} samples, {} failures; overlays (initial / estimated / ground truth) in {}",
        if pass { "PASS" } else { "FAIL" },
        f(s.trans_axes_cm, 3),
        f(a.max_trans_cm, 2),
        f(s.rot_axes_deg, 4),
        f(a.max_rot_deg, 3),
        s.count,
        failures,
        a.out.display()
    );
    let report = serde_json::json!({
        "label": label,
        "pass": pass,
        "samples": s.count,
        "failures": failures,
        "trans_axes_cm": s.trans_axes_cm,
        "rot_axes_deg": s.rot_axes_deg,
        "trans_mean_cm": s.trans_mean_cm,
        "rot_mean_deg": s.rot_mean_deg,
        "max_trans_cm": a.max_trans_cm,
        "max_rot_deg": a.max_rot_deg,
        "passes": passes.as_ref().map(|(ps, pf)| serde_json::json!({
            "samples": ps.count,
            "failures": pf,
            "trans_axes_cm": ps.trans_axes_cm,
            "rot_axes_deg": ps.rot_axes_deg,
            "max_trans_cm": a.max_passes_trans_cm,
            "max_rot_deg": a.max_passes_rot_deg,
        })),
    });
    let path = a.out.join("report.json");
    let text = serde_json::to_string_pretty(&report).unwrap_or_default();
    if let Err(e) = unicalib_core::io::atomic::write_atomic(&path, text.as_bytes()) {
        eprintln!("warning: {}: {e}", path.display());
    }
    pass
}
