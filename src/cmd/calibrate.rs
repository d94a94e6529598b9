//! `calibrate`: one frame or all of a sequence, from a perturbed initial extrinsic, with the
//! oracle flow or the network cascade; prints each estimate and writes before/after overlays.
use crate::args::{FlowArgs, FlowSource};
use crate::cmd::networks::load_plan;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use unicalib_calib::depth::camera_depth::{CameraDepth, DepthFiles};
use unicalib_calib::depth::deskew::SweepMotion;
use unicalib_calib::oracle::{calibrate_with_oracle, FrameCalibration};
use unicalib_calib::overlay::{draw_overlay, parse_perturbation, project_points};
use unicalib_calib::perturb::Perturbation;
use unicalib_core::io::frame::{read_frame, Frame, Layout};
use unicalib_core::io::images::write_rgb_png;
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_net::data::{CameraDepthSource, FrameData};
use unicalib_net::infer::{calibrate_frame, calibrate_frames, EdgeOutcome, ModelCalibration};

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// Sequence folder (image_2/, velodyne/, calib.txt with the ground truth).
    #[arg(long)]
    data: PathBuf,
    /// Frame to calibrate.
    #[arg(long, default_value_t = 0)]
    frame: u32,
    /// Calibrate every frame of the sequence instead.
    #[arg(long)]
    all: bool,
    /// With --all and --flow model: one estimate from all frames together (one PnP over
    /// every frame's matches per pass) instead of one per frame.
    #[arg(long)]
    joint: bool,
    /// Initial extrinsic as a perturbation of the ground truth, "roll,pitch,yaw,x,y,z" in
    /// degrees and metres: T_init = dT^-1 T_gt.
    #[arg(
        long,
        allow_hyphen_values = true,
        default_value = "3,-2,4,0.08,-0.05,0.06"
    )]
    init: String,
    #[command(flatten)]
    flow: FlowArgs,
    /// Camera depth maps (NNNNNN.exr/.png/.npy) for --flow model; default: the sequence's
    /// ground truth (depth_2/) through the emulated monocular estimator.
    #[arg(long)]
    camera_depth: Option<PathBuf>,
    /// Folder for the before/after overlay pictures.
    #[arg(long, default_value = "out/calibrate")]
    out: PathBuf,
}

pub fn run(a: &CalibrateArgs) -> Result<()> {
    let delta = parse_perturbation(&a.init).map_err(anyhow::Error::msg)?;
    let p = Perturbation::from_se3(&delta);
    let layout = SequenceLayout::new(&a.data);
    let frames: Vec<u32> = match a.all {
        true => (0..layout.frame_count()?).collect(),
        false => vec![a.frame],
    };
    let model = a.flow.source() == FlowSource::Model;
    if a.joint && !(a.all && model) {
        bail!("--joint needs --all and --flow model");
    }
    let (noise, pnp) = (a.flow.noise()?, a.flow.pnp()?);
    let mut from_model = match model {
        true => Some(calibrate_model(a, &frames, &p, &pnp)?.into_iter()),
        false => None,
    };
    let mut errors = vec![];
    for &i in &frames {
        let f = read_frame(Layout::Odometry, &a.data, i, None)
            .with_context(|| format!("reading frame {i} of {}", a.data.display()))?;
        let outcome = if let Some(v) = from_model.as_mut() {
            v.next().context("one outcome per frame")?
        } else if f.points.is_empty() {
            Err(anyhow::anyhow!("frame {i} has an empty point cloud"))
        } else {
            // No ground truth is the sequence's problem, not one frame's: the command fails.
            let gt = f
                .cam_from_lidar
                .context("the sequence's calib.txt gives no ground truth")?;
            calibrate_with_oracle(&f.points, &f.camera, &gt, &p, &noise, &pnp, i as u64)
                .with_context(|| format!("calibrating frame {i}"))
        };
        // One frame of --all that cannot be calibrated (a view filled by a truck, an empty
        // scan) is reported and skipped, whichever flow; a single frame's failure is the
        // command's.
        let r = match outcome {
            Ok(r) => r,
            Err(e) if frames.len() > 1 => {
                println!("frame {i}: FAILED: {e:#}");
                continue;
            }
            Err(e) => return Err(e),
        };
        print_estimate(i, &r, &f, &a.out)?;
        errors.push(r.error);
    }
    if frames.len() > 1 {
        if errors.is_empty() {
            bail!("none of the {} frames could be calibrated", frames.len());
        }
        print!(
            "{}",
            unicalib_calib::metrics::summarize(&errors).table("calibrate")
        );
        println!(
            "failures {} of {}",
            frames.len() - errors.len(),
            frames.len()
        );
    }
    Ok(())
}

/// Prints one frame's estimate and its error, and writes its before/after overlays.
fn print_estimate(i: u32, r: &FrameCalibration, f: &Frame, out: &Path) -> Result<()> {
    let e = &r.error;
    let q = r.cam_from_lidar.rotation;
    let t = r.cam_from_lidar.translation;
    println!(
        "frame {i}: {} correspondences, {} inliers",
        r.correspondences, r.inliers
    );
    println!("  estimated cam_from_lidar (3x4, row-major):");
    for row in r.cam_from_lidar.to_row_major_3x4().chunks(4) {
        println!(
            "    {:>12.8} {:>12.8} {:>12.8} {:>12.8}",
            row[0], row[1], row[2], row[3]
        );
    }
    println!(
        "  xyz [m] = ({:.5}, {:.5}, {:.5}), quaternion xyzw = ({:.6}, {:.6}, {:.6}, {:.6})",
        t.x, t.y, t.z, q.x, q.y, q.z, q.w
    );
    println!(
        "  error: translation {:.4} cm (x {:.4}, y {:.4}, z {:.4}), rotation {:.5} deg (roll {:.5}, pitch {:.5}, yaw {:.5})",
        e.trans_mean_cm, e.trans_cm[0], e.trans_cm[1], e.trans_cm[2], e.rot_mean_deg, e.rot_deg[0], e.rot_deg[1], e.rot_deg[2]
    );
    for (name, ext) in [("before", r.t_init), ("after", r.cam_from_lidar)] {
        let proj = project_points(&f.points, &f.camera, &ext);
        let mut rgb = f.rgb.clone();
        draw_overlay(&mut rgb, f.width, f.height, &proj, 60.0, 1);
        let path = out.join(format!("{i:06}_{name}.png"));
        write_rgb_png(&path, f.width, f.height, &rgb)?;
        println!("  overlay {name}: {}", path.display());
    }
    Ok(())
}

/// `calibrate --flow model`: each frame's outcome is its own (a frame the cascade cannot
/// calibrate does not stop the others); a joint calibration's one estimate is every frame's.
fn calibrate_model(
    a: &CalibrateArgs,
    frames: &[u32],
    p: &Perturbation,
    pnp: &unicalib_calib::pnp::PnpParams,
) -> Result<Vec<Result<FrameCalibration>>> {
    let c = &a.flow.cascade;
    let (plan, device) = (c.plan()?, c.device()?);
    let filter = c.infer_options(&plan, &a.flow.refine)?;
    let loaded = load_plan(&plan, device, None)?;
    let stages: Vec<_> = loaded.iter().map(|l| l.stage()).collect();
    // Per frame, each frame is calibrated as it is read; only a joint calibration holds them all.
    let (mut out, mut held) = (vec![], vec![]);
    let layout = SequenceLayout::new(&a.data);
    for &i in frames {
        let f = read_frame(Layout::Odometry, &a.data, i, None)
            .with_context(|| format!("reading frame {i} of {}", a.data.display()))?;
        let gt = f
            .cam_from_lidar
            .context("the sequence's calib.txt gives no ground truth")?;
        let depth = camera_depth(&layout, &f, i, a.camera_depth.as_deref())?;
        let name = format!("{}/{i:06}", a.data.display());
        let fd = FrameData::new(name, i, f.points, &f.camera, gt, depth).and_then(|fd| {
            // unicalib's own sequences carry the sweep's timing and the rig's motion.
            let sweep = SweepMotion::from_sequence(&layout, i, fd.points.len())?;
            fd.with_sweep(sweep)
        });
        let fd = match fd {
            Ok(fd) => fd,
            // A frame that cannot be prepared (an empty scan) is that frame's failure; a joint
            // calibration needs every frame it was given.
            Err(e) if !a.joint => {
                out.push(Err(
                    anyhow::Error::from(e).context(format!("calibrating frame {i}"))
                ));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        if a.joint {
            held.push(fd);
            continue;
        }
        let c = calibrate_frame(&stages, &fd, p, pnp, &filter, i as u64, device)?;
        report(&format!("frame {i}"), &c);
        out.push(c.result.with_context(|| format!("calibrating frame {i}")));
    }
    if a.joint {
        // One estimate for the rig, from every frame's matches: it applies to each frame.
        let all: Vec<&FrameData> = held.iter().collect();
        let seed = frames.first().copied().unwrap_or(0) as u64;
        let c = calibrate_frames(&stages, &all, p, pnp, &filter, seed, device)?;
        report(&format!("{} frames together", held.len()), &c);
        let r = c
            .result
            .with_context(|| format!("calibrating {} frames together", held.len()))?;
        out = held.iter().map(|_| Ok(r.clone())).collect();
    }
    Ok(out)
}

/// Frame `i`'s camera depth for the network: `--camera-depth` maps, or the sequence's ground
/// truth through the emulated estimator.
fn camera_depth(
    layout: &SequenceLayout,
    f: &Frame,
    i: u32,
    given: Option<&Path>,
) -> Result<CameraDepthSource> {
    if let Some(dir) = given {
        let files = DepthFiles {
            dir: dir.into(),
            extension: ["exr", "png", "npy"]
                .into_iter()
                .find(|e| dir.join(format!("{i:06}.{e}")).exists())
                .with_context(|| format!("{} has no {i:06}.exr/.png/.npy", dir.display()))?
                .into(),
        };
        return Ok(CameraDepthSource::Given(files.depth(i, f.width, f.height)?));
    }
    let path = layout.depth(i);
    if !path.exists() {
        bail!(
            "{} does not exist: the network needs camera depth; pass --camera-depth DIR with a monocular estimator's maps",
            path.display()
        );
    }
    let (w, h, d) = unicalib_core::io::images::read_depth_exr(&path)?;
    if (w, h) != (f.width, f.height) {
        bail!(
            "{}: {w}x{h}, the image is {}x{}",
            path.display(),
            f.width,
            f.height
        );
    }
    Ok(CameraDepthSource::Emulate(d))
}

/// What the cascade did for one calibration: flow error, stage times, early stop, edge step.
fn report(what: &str, c: &ModelCalibration) {
    let t = c.times;
    println!(
        "{what}: EPE {:.3} px; projection {:.2} ms, completion {:.2} ms, camera depth {:.2} ms, network {:.1} ms, PnP {:.2} ms, motion compensation {:.1} ms",
        c.flow.epe, t.projection_ms, t.completion_ms, t.camera_depth_ms, t.network_ms, t.pnp_ms, t.deskew_ms
    );
    if let Some(why) = &c.stop {
        println!("{what}: the cascade stopped early, {why}");
    }
    match &c.edge {
        Some(EdgeOutcome::Refined { matches, rms_px }) => {
            println!(
                "{what}: refined on {matches} depth-edge matches (rms {rms_px:.2} px) in {:.1} ms",
                t.edge_ms
            );
            // Against the sequence's ground truth, as the final error is.
            if let Some(e) = &c.network_error {
                println!(
                    "{what}: before the edge refinement the error was {:.3} cm / {:.4} deg",
                    e.trans_mean_cm, e.rot_mean_deg
                );
            }
        }
        Some(EdgeOutcome::Kept(why)) => println!("{what}: kept the network's estimate: {why}"),
        None => {}
    }
}
