//! `calibrate`: one frame or all of a sequence, from a perturbed initial extrinsic, with the
//! oracle flow or the network cascade; prints each estimate and writes before/after overlays.
use crate::args::FlowArgs;
use crate::cmd::networks::{flow_source, networks_for};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use unicalib_calib::depth::alignment::{align, DepthKind};
use unicalib_calib::depth::camera_depth::{CameraDepth, DepthFiles};
use unicalib_calib::depth::projection::project_to_sparse_depth;
use unicalib_calib::frame::{CalibFrame, CameraDepthSource};
use unicalib_calib::metrics::CalibError;
use unicalib_calib::overlay::{draw_overlay, parse_perturbation, project_points};
use unicalib_calib::perturb::Perturbation;
use unicalib_calib::pipeline::{
    calibrate, Calibration, EdgeOutcome, FlowReport, FlowSource, FrameCalibration, PipelineOptions,
};
use unicalib_calib::pnp::PnpParams;
use unicalib_core::io::frame::{read_frame, Frame, Layout};
use unicalib_core::io::images::write_rgb_png;
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_core::Se3;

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
    /// Camera depth for --flow model: a folder of maps (NNNNNN.exr/.png/.npy, metres), or
    /// `learned` (the learned camera depth predicts each frame's from its image; a folder of
    /// that name is `./learned`); default: the sequence's ground truth (depth_2/) through the
    /// emulated monocular estimator.
    #[arg(long)]
    camera_depth: Option<PathBuf>,
    /// The learned camera depth's weights (default: the bundled weights/mono-depth.safetensors).
    #[arg(long)]
    camera_depth_weights: Option<PathBuf>,
    /// What `--camera-depth DIR`'s maps hold: `metric` (metres), `relative` (depth up to a
    /// scale) or `disparity` (inverse depth up to scale and shift); the LiDAR projected under
    /// the initial extrinsic fixes the unknowns (unicalib_calib::depth::alignment).
    #[arg(long, value_enum, default_value = "metric")]
    camera_depth_kind: DepthKind,
    /// Folder for the before/after overlay pictures.
    #[arg(long, default_value = "out/calibrate")]
    out: PathBuf,
}

pub fn run(a: &CalibrateArgs) -> Result<()> {
    let delta = parse_perturbation(&a.init).map_err(anyhow::Error::msg)?;
    crate::args::writable_out_dir(&a.out)?;
    let p = Perturbation::from_se3(&delta);
    let layout = SequenceLayout::new(&a.data);
    let frames: Vec<u32> = match a.all {
        true => (0..layout.frame_count()?).collect(),
        false => vec![a.frame],
    };
    if a.joint && !a.all {
        bail!("--joint needs --all");
    }
    let pnp = a.flow.pnp()?;
    let nets = networks_for(&a.flow, None)?;
    let stages = nets.as_ref().map_or(vec![], |n| n.stages());
    let (mut source, opts) = flow_source(&a.flow, nets.as_ref(), &stages)?;
    let model = nets.is_some();
    let learned = match a.camera_depth.as_deref() == Some(Path::new("learned")) {
        true => Some(crate::args::learned_depth(
            a.camera_depth_weights.as_deref(),
        )?),
        false if a.camera_depth_weights.is_some() => {
            bail!("--camera-depth-weights is for --camera-depth learned")
        }
        false => None,
    };
    let maps = a.camera_depth.is_some() && learned.is_none();
    if a.camera_depth_kind != DepthKind::Metric && !maps {
        bail!("--camera-depth-kind is for --camera-depth DIR (an estimator's maps)");
    }
    let run = Run {
        learned,
        a,
        p,
        pnp,
        opts,
        model,
        layout,
    };
    let errors = match a.joint {
        true => run.joint(&frames, &mut *source)?,
        false => run.each(&frames, &mut *source)?,
    };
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

/// Makes a given map metric from the LiDAR projected under the initial extrinsic, saying how.
fn metric_depth(
    mut depth: CameraDepthSource,
    f: &Frame,
    t_init: &Se3,
    kind: DepthKind,
    i: u32,
) -> Result<CameraDepthSource> {
    let CameraDepthSource::Given(map) = &mut depth else {
        return Ok(depth);
    };
    if kind == DepthKind::Metric {
        return Ok(depth);
    }
    // The nearest point per pixel: one hidden behind it is not a sample of the map.
    let sparse = project_to_sparse_depth(&f.points, &f.camera, t_init, 0.1);
    let samples: Vec<(usize, f32)> = (sparse.depth.iter().enumerate())
        .filter(|(_, &d)| d > 0.0)
        .map(|(k, &d)| (k, d))
        .collect();
    let a = align(map, kind, &samples)
        .with_context(|| format!("frame {i}: the camera depth's {kind:?} map"))?;
    println!(
        "frame {i}: {kind:?} camera depth made metric from {} LiDAR points (scale {:.4}, shift {:.4})",
        a.samples, a.scale, a.shift
    );
    Ok(depth)
}

/// One `calibrate` command's settings, resolved from its flags.
struct Run<'a> {
    a: &'a CalibrateArgs,
    p: Perturbation,
    pnp: PnpParams,
    opts: PipelineOptions,
    /// The network calibrates (it needs camera depth; the oracle's edge step can do without).
    model: bool,
    layout: SequenceLayout,
    /// The learned camera depth (`--camera-depth learned`).
    learned: Option<unicalib_net::mono_depth::LearnedDepth>,
}

impl Run<'_> {
    /// Frame `i` as read, and as the pipeline holds it (`Err`: this frame cannot be prepared,
    /// such as an empty scan; a sequence without ground truth fails the command).
    fn read(&self, i: u32) -> Result<(Frame, Result<CalibFrame>)> {
        let a = self.a;
        let f = read_frame(Layout::Odometry, &a.data, i, None)
            .with_context(|| format!("reading frame {i} of {}", a.data.display()))?;
        let gt = f
            .cam_from_lidar
            .context("the sequence's calib.txt gives no ground truth")?;
        let depth = match &self.learned {
            Some(net) => {
                CameraDepthSource::Given(net.predict(&f.rgb, f.width, f.height, &f.camera)?)
            }
            None => camera_depth(&self.layout, &f, i, a.camera_depth.as_deref(), self.model)?,
        };
        let depth = metric_depth(
            depth,
            &f,
            &self.p.initial_extrinsic(&gt),
            a.camera_depth_kind,
            i,
        )?;
        let name = format!("{}/{i:06}", a.data.display());
        let cf = CalibFrame::new(name, i, f.points.clone(), &f.camera, gt, depth).and_then(|cf| {
            // unicalib's own sequences carry the sweep's timing, the rig's motion and rings.
            cf.with_sequence_meta(&self.layout, i)
        });
        if let Ok(cf) = &cf {
            if cf.masked_depth > 0 {
                println!(
                    "frame {i}: {} camera depth values are not finite or negative: taken as no depth",
                    cf.masked_depth
                );
            }
        }
        let cf = cf.with_context(|| format!("calibrating frame {i}"));
        Ok((f, cf))
    }

    /// Each frame on its own: one frame of several that cannot be calibrated (a view filled
    /// by a truck, an empty scan) is reported and skipped; a single frame's failure is the
    /// command's.
    fn each(&self, frames: &[u32], source: &mut dyn FlowSource) -> Result<Vec<CalibError>> {
        let mut errors = vec![];
        for &i in frames {
            let (f, cf) = self.read(i)?;
            let outcome = cf.and_then(|cf| {
                let c = calibrate(source, &[&cf], &self.p, &self.pnp, &self.opts, i as u64)?;
                report(&format!("frame {i}"), &c, source.flow_report());
                c.result.with_context(|| format!("calibrating frame {i}"))
            });
            match outcome {
                Ok(r) => {
                    print_estimate(i, &r, &f, &self.a.out)?;
                    errors.push(r.error);
                }
                Err(e) if frames.len() > 1 => println!("frame {i}: FAILED: {e:#}"),
                Err(e) => return Err(e),
            }
        }
        Ok(errors)
    }

    /// One estimate for the rig from every frame's matches: it applies to each frame.
    fn joint(&self, frames: &[u32], source: &mut dyn FlowSource) -> Result<Vec<CalibError>> {
        let (mut read, mut held) = (vec![], vec![]);
        for &i in frames {
            let (f, cf) = self.read(i)?;
            read.push((i, f));
            held.push(cf?);
        }
        let all: Vec<&CalibFrame> = held.iter().collect();
        let seed = frames.first().copied().unwrap_or(0) as u64;
        let c = calibrate(source, &all, &self.p, &self.pnp, &self.opts, seed)?;
        let what = format!("{} frames together", held.len());
        report(&what, &c, source.flow_report());
        let r = c.result.with_context(|| format!("calibrating {what}"))?;
        for (i, f) in &read {
            print_estimate(*i, &r, f, &self.a.out)?;
        }
        Ok(vec![r.error; read.len()])
    }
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
        "  error against calib.txt's Tr: translation {:.4} cm as the mean of |x|, |y|, |z| {:.4}, {:.4}, {:.4} (norm {:.4}); rotation {:.5} deg as the mean of |roll|, |pitch|, |yaw| {:.5}, {:.5}, {:.5} about the camera's x (right), y (down), z (optical axis) (geodesic {:.5})",
        e.trans_mean_cm, e.trans_cm[0], e.trans_cm[1], e.trans_cm[2], e.trans_norm_cm, e.rot_mean_deg, e.rot_deg[0], e.rot_deg[1], e.rot_deg[2], e.geodesic_deg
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

/// Frame `i`'s camera depth: `--camera-depth` maps, or the sequence's ground truth through
/// the emulated estimator; without either, the network fails and the oracle goes without.
fn camera_depth(
    layout: &SequenceLayout,
    f: &Frame,
    i: u32,
    given: Option<&Path>,
    needed: bool,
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
    if !path.exists() && !needed {
        return Ok(CameraDepthSource::Absent);
    }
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

/// What the pipeline did for one calibration: flow error (where the source measures it),
/// stage times, early stop, edge step.
fn report(what: &str, c: &Calibration, flow: Option<FlowReport>) {
    let t = c.times;
    let epe = flow.map_or(String::new(), |f| format!("EPE {:.3} px; ", f.flow.epe));
    println!(
        "{what}: {epe}projection {:.2} ms, completion {:.2} ms, camera depth {:.2} ms, network {:.1} ms, PnP {:.2} ms, motion compensation {:.1} ms",
        t.projection_ms, t.completion_ms, t.camera_depth_ms, t.network_ms, t.pnp_ms, t.deskew_ms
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
            if let Some(e) = &c.passes_error {
                println!(
                    "{what}: before the edge refinement the error was {:.3} cm / {:.4} deg",
                    e.trans_mean_cm, e.rot_mean_deg
                );
            }
        }
        Some(EdgeOutcome::Kept(why)) => println!("{what}: kept the passes' estimate: {why}"),
        None => {}
    }
}
