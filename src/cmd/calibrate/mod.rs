//! `calibrate`: one frame or all of a sequence in any KITTI layout, from the data's
//! calibration, a given initial extrinsic or (with `--gt`) a perturbation of the ground truth,
//! with the oracle flow (needs `--gt`) or the network cascade; prints each estimate, writes
//! `calibration.json`, the calibration file in the input's layout and before/after overlays.
mod track;

use crate::args::FlowArgs;
use crate::cmd;
use crate::cmd::networks::{flow_source, guided_for, networks_for};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use unicalib_calib::confidence::{AxisValues, ConfidenceModel, StatedConfidence};
use unicalib_calib::depth::alignment::{align, DepthKind};
use unicalib_calib::depth::camera_depth::{CameraDepth, DepthFiles};
use unicalib_calib::depth::guided::GuidedBoundaries;
use unicalib_calib::depth::projection::project_to_sparse_depth;
use unicalib_calib::extrinsic::{combine, parse_extrinsic, CalibrationRecord, FrameEstimate};
use unicalib_calib::frame::{luminance_of, CalibFrame, CameraDepthSource};
use unicalib_calib::metrics::CalibError;
use unicalib_calib::overlay::{draw_overlay, parse_perturbation, project_points};
use unicalib_calib::perturb::Perturbation;
use unicalib_calib::pipeline::{
    calibrate, Calibration, EdgeOutcome, FlowReport, FlowSource, FrameCalibration, PipelineOptions,
};
use unicalib_calib::pnp::PnpParams;
use unicalib_core::io::calib_out::write_calibration;
use unicalib_core::io::frame::{read_frame, Frame, Layout};
use unicalib_core::io::images::write_rgb_png;
use unicalib_core::io::sequence::{frame_extrinsic, SequenceLayout};
use unicalib_core::Se3;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// The data: a sequence folder (odometry: image_2/, velodyne/, calib.txt), a raw drive
    /// folder, an object split folder or the KITTI-360 root (see --layout).
    #[arg(long)]
    data: PathBuf,
    /// The data's layout (default: told from its files, unicalib_core::io::frame::Layout::detect).
    #[arg(long, value_enum)]
    layout: Option<Layout>,
    /// KITTI-360's sequence folder name (e.g. 2013_05_28_drive_0000_sync).
    #[arg(long)]
    sequence: Option<String>,
    /// The data's calibration is the ground truth (rendered data, or a recording whose
    /// calibration you trust): errors are printed against it, --init perturbs it and the
    /// oracle flow is built from it. Without it nothing is compared with anything and the
    /// flow is the network's.
    #[arg(long)]
    gt: bool,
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
    /// With --gt: the initial extrinsic as a perturbation of the ground truth,
    /// "roll,pitch,yaw,x,y,z" in degrees and metres, the angles about the camera's x (right),
    /// y (down) and z (optical axis): T_init = dT^-1 T_gt [default with --gt and no
    /// --init-extrinsic: 3,-2,4,0.08,-0.05,0.06].
    #[arg(long, allow_hyphen_values = true)]
    init: Option<String>,
    /// The initial extrinsic itself (default: the data's calibration): a calibration.json that
    /// calibrate wrote, 12 numbers (cam_from_lidar, 3x4 row-major), 7 numbers
    /// (x,y,z,qx,qy,qz,qw of cam_from_lidar) or mount:x,y,z,roll,pitch,yaw (the camera's
    /// position on the vehicle in the LiDAR frame, x forward, y left, z up, metres, and its turn
    /// from looking forward, degrees: roll about x, pitch about y, positive down, yaw about z,
    /// positive left; unicalib_calib::extrinsic).
    #[arg(long, allow_hyphen_values = true)]
    init_extrinsic: Option<String>,
    #[command(flatten)]
    flow: FlowArgs,
    /// Camera depth for --flow model: a folder of maps (NNNNNN.exr/.png/.npy, metres), or
    /// `learned` (the learned camera depth predicts each frame's from its image; a folder of
    /// that name is `./learned`); default: a rendered sequence's ground truth (depth_2/) through
    /// the emulated monocular estimator, and for data without it the learned camera depth.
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
    /// Folder for calibration.json, the calibration file in the data's layout and the
    /// before/after overlay pictures.
    #[arg(long, default_value = "out/calibrate")]
    out: PathBuf,
    /// The confidence model that states each estimate's 1-sigma and verdict (default: the
    /// bundled configs/confidence.json, fitted for the bundled cascade; `unicalib confidence
    /// fit` makes one for another).
    #[arg(long)]
    confidence_model: Option<PathBuf>,
    /// Calibrate each frame from 1 or 2 starts: with 2, a second calibration from the first
    /// start moved by 4, -3, 5 deg and 12, -10, 10 cm, whose distance from the first estimate
    /// enters the verdict (a calibration that ends where it began disagrees). Twice the time.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    starts: u8,
    #[command(flatten)]
    track: track::TrackArgs,
}

/// Where the initial extrinsic comes from.
enum Initial {
    /// A perturbation of the ground truth (`--gt`, `--init`).
    Perturbed(Perturbation),
    /// `--init-extrinsic`.
    Given(Se3),
    /// The data's own calibration file.
    DataCalibration,
}

pub fn run(a: &CalibrateArgs) -> Result<()> {
    let layout = match a.layout {
        Some(l) => l,
        None => Layout::detect(&a.data).with_context(|| {
            format!(
                "cannot tell the layout of {} from its files: pass --layout",
                a.data.display()
            )
        })?,
    };
    if layout == Layout::Kitti360 && a.sequence.is_none() {
        bail!("--layout kitti360 needs --sequence (e.g. 2013_05_28_drive_0000_sync)");
    }
    let initial = match (&a.init, &a.init_extrinsic, a.gt) {
        (Some(_), Some(_), _) => bail!("give either --init (a perturbation of the ground truth) or --init-extrinsic"),
        (Some(_), None, false) => bail!(
            "--init perturbs the ground truth, which needs --gt; an uncalibrated rig's guess goes in --init-extrinsic"
        ),
        (_, Some(e), _) => Initial::Given(parse_extrinsic(e)?),
        (init, None, true) => {
            let text = init.as_deref().unwrap_or(DEFAULT_PERTURBATION);
            let delta = parse_perturbation(text).map_err(anyhow::Error::msg)?;
            Initial::Perturbed(Perturbation::from_se3(&delta))
        }
        (None, None, false) => Initial::DataCalibration,
    };
    crate::args::writable_out_dir(&a.out)?;
    let sequence = SequenceLayout::new(&a.data);
    if a.track.track_from.is_some() && !a.track.track {
        bail!("--track-from replays a track: it needs --track");
    }
    if a.track.track && a.joint {
        bail!("--track calibrates frame by frame: it does not take --joint");
    }
    let frames: Vec<u32> = match a.all || a.track.track {
        true if layout == Layout::Odometry => (0..sequence.frame_count()?).collect(),
        true => {
            let n = layout.frame_count(&a.data, a.sequence.as_deref(), 1 << 20);
            if n == 0 {
                bail!(
                    "{} has no frames in the {layout:?} layout",
                    a.data.display()
                );
            }
            (0..n).collect()
        }
        false => vec![a.frame],
    };
    if a.joint && !a.all {
        bail!("--joint needs --all");
    }
    // Without ground truth only the network can calibrate: it is the default there.
    let mut flow = a.flow.clone();
    if !a.gt && flow.flow.is_none() {
        flow.flow = Some(crate::args::FlowChoice::Model);
    }
    let pnp = flow.pnp()?;
    let nets = networks_for(&flow, None)?;
    let stages = nets.as_ref().map_or(vec![], |n| n.stages());
    let (mut source, opts) = flow_source(&flow, nets.as_ref(), &stages)?;
    let model = nets.is_some();
    if !model && !a.gt {
        bail!(
            "the oracle flow is built from the ground truth: it needs --gt (an uncalibrated rig calibrates with the network, --flow model)"
        );
    }
    // The network needs camera depth: without maps of the user's or rendered ground truth it
    // falls back to the bundled learned camera depth.
    let data_has_depth = || {
        layout == Layout::Odometry && frames.first().is_some_and(|&i| sequence.depth(i).exists())
    };
    let learned = match a.camera_depth.as_deref() == Some(Path::new("learned")) {
        true => Some(crate::args::learned_depth(
            a.camera_depth_weights.as_deref(),
        )?),
        false if a.camera_depth_weights.is_some() => {
            bail!("--camera-depth-weights is for --camera-depth learned")
        }
        false if model && a.camera_depth.is_none() && !data_has_depth() => {
            println!(
                "camera depth: none given and none in the data; the bundled learned camera depth predicts each frame's from its image (--camera-depth DIR takes a monocular estimator's maps)"
            );
            Some(crate::args::learned_depth(None)?)
        }
        false => None,
    };
    let maps = a.camera_depth.is_some() && learned.is_none();
    if a.camera_depth_kind != DepthKind::Metric && !maps {
        bail!("--camera-depth-kind is for --camera-depth DIR (an estimator's maps)");
    }
    // The statement of confidence is the network's (the oracle's flow has none to make).
    let confidence = match (model, &a.confidence_model) {
        (false, Some(_)) => bail!("--confidence-model is for the network's flow"),
        (false, None) => None,
        (true, Some(p)) => Some((
            cmd::confidence::load_model(Some(p))?,
            p.display().to_string(),
        )),
        (true, None) => match cmd::confidence::load_model(None) {
            Ok(m) => Some((m, cmd::confidence::BUNDLED_MODEL.to_string())),
            Err(e) => {
                println!("no confidence statement: {e:#}");
                None
            }
        },
    };
    let run = Run {
        guided: guided_for(&flow.refine, nets.as_ref())?,
        confidence,
        learned,
        a,
        layout,
        initial,
        pnp,
        opts,
        model,
        sequence,
    };
    let results = match (a.track.track, a.joint) {
        (true, _) => run.track(&frames, &mut *source)?,
        (false, true) => run.joint(&frames, &mut *source)?,
        (false, false) => run.each(&frames, &mut *source)?,
    };
    if a.track.track_from.is_some() {
        // A replay calibrates nothing: there is no new estimate to write.
        return Ok(());
    }
    if results.is_empty() {
        bail!("none of the {} frames could be calibrated", frames.len());
    }
    run.write_outputs(&results)?;
    if frames.len() > 1 && !a.track.track {
        if a.gt {
            let errors: Vec<CalibError> = results.iter().map(|r| r.1.error).collect();
            print!(
                "{}",
                unicalib_calib::metrics::summarize(&errors).table("calibrate")
            );
        }
        println!(
            "failures {} of {}",
            frames.len() - results.len(),
            frames.len()
        );
    }
    Ok(())
}

/// How far `--starts 2` moves the second start from the first (roll, pitch, yaw deg; x, y,
/// z m): about half the exp2 protocol's range, as far as two of its draws lie apart.
const SECOND_START: &str = "4,-3,5,0.12,-0.1,0.1";

/// The perturbation `--gt` alone starts from.
const DEFAULT_PERTURBATION: &str = "3,-2,4,0.08,-0.05,0.06";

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
    layout: Layout,
    initial: Initial,
    pnp: PnpParams,
    opts: PipelineOptions,
    /// The network calibrates (it needs camera depth; the oracle's edge step can do without).
    model: bool,
    /// The data as a unicalib sequence (its side files: depth, sweep timing), odometry only.
    sequence: SequenceLayout,
    /// The learned camera depth (`--camera-depth learned`).
    learned: Option<unicalib_net::mono_depth::LearnedDepth>,
    /// The confidence model and where it came from.
    confidence: Option<(ConfidenceModel, String)>,
    /// Image-guided boundaries (the cascade's, or the flags').
    guided: Option<GuidedBoundaries>,
}

/// A calibrated frame: its index, the estimate, the frame as read.
/// With `--starts 2`, how far the second start's estimate is from the first's (rotation deg,
/// translation cm; infinite where the second found none).
type Calibrated = (u32, FrameCalibration, Frame, Option<[f64; 2]>);

impl Run<'_> {
    /// Frame `i` as read, the perturbation that takes the pipeline's reference extrinsic to
    /// the initial guess, the initial guess, and the frame as the pipeline holds it (`Err`:
    /// this frame cannot be prepared, such as an empty scan). Without ground truth the reference is the initial
    /// guess itself, so the pipeline's "error" measures nothing and is not printed.
    /// `start` replaces the initial guess (the tracker's current estimate).
    fn read(
        &self,
        i: u32,
        start: Option<Se3>,
    ) -> Result<(Frame, Perturbation, Se3, Result<CalibFrame>)> {
        let a = self.a;
        let f = read_frame(self.layout, &a.data, i, a.sequence.as_deref())
            .with_context(|| format!("reading frame {i} of {}", a.data.display()))?;
        let given = match (start, &self.initial) {
            (Some(t), _) | (None, &Initial::Given(t)) => Some(t),
            (None, _) => None,
        };
        let (reference, p) = match (given, &self.initial, a.gt) {
            (_, _, true) => {
                let gt = self
                    .truth(i, &f)?
                    .context("the data's calibration gives no ground truth")?;
                let p = match (given, &self.initial) {
                    // T_init = dT^-1 T_gt, so dT = T_gt T_init^-1.
                    (Some(t), _) => Perturbation::from_se3(&(gt * t.inverse())),
                    (None, Initial::Perturbed(p)) => *p,
                    (None, _) => unreachable!("--gt always has an initial guess"),
                };
                (gt, p)
            }
            (Some(t), _, false) => (t, Perturbation::from_se3(&Se3::IDENTITY)),
            (None, Initial::DataCalibration, false) => (
                f.cam_from_lidar.with_context(|| {
                    format!("frame {i} has no calibration to start from: pass --init-extrinsic")
                })?,
                Perturbation::from_se3(&Se3::IDENTITY),
            ),
            (None, _, false) => unreachable!("--init needs --gt; --init-extrinsic is given"),
        };
        let t_init = p.initial_extrinsic(&reference);
        let odometry = self.layout == Layout::Odometry;
        let depth = match &self.learned {
            Some(net) => {
                CameraDepthSource::Given(net.predict(&f.rgb, f.width, f.height, &f.camera)?)
            }
            None => camera_depth(
                odometry.then_some(&self.sequence),
                &f,
                i,
                a.camera_depth.as_deref(),
                self.model,
            )?,
        };
        let depth = metric_depth(depth, &f, &t_init, a.camera_depth_kind, i)?;
        let name = format!("{}/{i:06}", a.data.display());
        let cf = CalibFrame::new(name, i, f.points.clone(), &f.camera, reference, depth).and_then(
            |cf| {
                match odometry {
                    // unicalib's own sequences carry the sweep's timing, the rig's motion and rings.
                    true => cf.with_sequence_meta(&self.sequence, i),
                    false => Ok(cf),
                }
                .and_then(|cf| match self.guided {
                    Some(p) => cf.with_guidance(luminance_of(&f.rgb), p),
                    None => Ok(cf),
                })
            },
        );
        if let Ok(cf) = &cf {
            if cf.masked_depth > 0 {
                println!(
                    "frame {i}: {} camera depth values are not finite or negative: taken as no depth",
                    cf.masked_depth
                );
            }
        }
        let cf = cf.with_context(|| format!("calibrating frame {i}"));
        Ok((f, p, t_init, cf))
    }

    /// Frame `i`'s ground truth: unicalib's per-frame extrinsic where its camera mounting
    /// changes during the sequence, the calibration file's otherwise.
    fn truth(&self, i: u32, f: &Frame) -> Result<Option<Se3>> {
        Ok(self.recorded_truth(i)?.or(f.cam_from_lidar))
    }

    /// Frame `i`'s own truth where unicalib's sequence records one per frame (no frame read).
    fn recorded_truth(&self, i: u32) -> Result<Option<Se3>> {
        Ok(match self.layout {
            Layout::Odometry => frame_extrinsic(&self.sequence, i)?,
            _ => None,
        })
    }

    /// Each frame on its own: one frame of several that cannot be calibrated (a view filled
    /// by a truck, an empty scan) is reported and skipped; a single frame's failure is the
    /// command's.
    fn each(&self, frames: &[u32], source: &mut dyn FlowSource) -> Result<Vec<Calibrated>> {
        let mut done = vec![];
        for &i in frames {
            let (f, p, _, cf) = self.read(i, None)?;
            let outcome = cf.and_then(|cf| {
                let c = calibrate(source, &[&cf], &p, &self.pnp, &self.opts, i as u64)?;
                report(&format!("frame {i}"), &c, source.flow_report(), self.a.gt);
                let r = c.result.with_context(|| format!("calibrating frame {i}"))?;
                let d = self.second_start(source, &[&cf], &r, i as u64)?;
                Ok((r, d))
            });
            match outcome {
                Ok((r, d)) => {
                    let stated = self.stated(&r, d);
                    print_estimate(i, &r, &f, &self.a.out, self.a.gt, stated.as_ref())?;
                    done.push((i, r, f, d));
                }
                Err(e) if frames.len() > 1 => println!("frame {i}: FAILED: {e:#}"),
                Err(e) => return Err(e),
            }
        }
        Ok(done)
    }

    /// One estimate for the rig from every frame's matches: it applies to each frame.
    fn joint(&self, frames: &[u32], source: &mut dyn FlowSource) -> Result<Vec<Calibrated>> {
        let (mut read, mut held, mut p) = (vec![], vec![], None);
        for &i in frames {
            let (f, pi, _, cf) = self.read(i, None)?;
            // Frames of one rig share the reference and so the perturbation; the pipeline
            // refuses frames that do not (PipelineError::NotOneRig).
            p.get_or_insert(pi);
            read.push((i, f));
            held.push(cf?);
        }
        let p = p.context("no frames")?;
        let all: Vec<&CalibFrame> = held.iter().collect();
        let seed = frames.first().copied().unwrap_or(0) as u64;
        let c = calibrate(source, &all, &p, &self.pnp, &self.opts, seed)?;
        let what = format!("{} frames together", held.len());
        report(&what, &c, source.flow_report(), self.a.gt);
        let r = c.result.with_context(|| format!("calibrating {what}"))?;
        let d = self.second_start(source, &all, &r, seed)?;
        let stated = self.stated(&r, d);
        for (i, f) in &read {
            print_estimate(*i, &r, f, &self.a.out, self.a.gt, stated.as_ref())?;
        }
        Ok(read
            .into_iter()
            .map(|(i, f)| (i, r.clone(), f, d))
            .collect())
    }

    /// What the confidence model says of one estimate.
    fn stated(&self, r: &FrameCalibration, d: Option<[f64; 2]>) -> Option<StatedConfidence> {
        let (m, path) = self.confidence.as_ref()?;
        Some(StatedConfidence::of(m, r.evidence.as_ref(), d, path))
    }

    /// With `--starts 2`, calibrates again from the first start moved by
    /// [`SECOND_START`] and says how far apart the two estimates end (the first is kept):
    /// calibrations that land where they started from are suspect.
    fn second_start(
        &self,
        source: &mut dyn FlowSource,
        frames: &[&CalibFrame],
        first: &FrameCalibration,
        seed: u64,
    ) -> Result<Option<[f64; 2]>> {
        if self.a.starts < 2 {
            return Ok(None);
        }
        let offset = parse_perturbation(SECOND_START).map_err(anyhow::Error::msg)?;
        let reference = frames[0].cam_from_lidar;
        // t_init = dT^-1 T_ref: the second start's dT moves the first's initial guess.
        let start = offset * first.t_init;
        let p2 = Perturbation::from_se3(&(reference * start.inverse()));
        let c = calibrate(
            source,
            frames,
            &p2,
            &self.pnp,
            &self.opts,
            seed ^ 0x005E_C00D,
        )?;
        let d = match &c.result {
            Ok(r) => {
                let apart =
                    AxisValues::of_transform(&(r.cam_from_lidar * first.cam_from_lidar.inverse()));
                [apart.rot_norm(), apart.trans_norm()]
            }
            Err(_) => [f64::INFINITY; 2],
        };
        println!(
            "  a second start {SECOND_START} (deg, m) away ends {:.3} deg and {:.2} cm from the first",
            d[0], d[1]
        );
        Ok(Some(d))
    }

    /// `calibration.json` (the estimate; with several frames calibrated one by one, their
    /// median and spread) and the calibration file in the data's own layout.
    fn write_outputs(&self, results: &[Calibrated]) -> Result<()> {
        let a = self.a;
        let estimates: Vec<Se3> = results.iter().map(|r| r.1.cam_from_lidar).collect();
        let (estimate, spread) = match a.joint || results.len() == 1 {
            true => (estimates[0], None),
            false => {
                let (e, s) = combine(&estimates).context("no estimates")?;
                (e, Some(s))
            }
        };
        let frames: Vec<u32> = results.iter().map(|r| r.0).collect();
        let mut record = CalibrationRecord::new(&estimate, &results[0].1.t_init, frames);
        if !a.joint && results.len() > 1 {
            record.per_frame = (results.iter())
                .map(|(i, r, _, _)| FrameEstimate {
                    frame: *i,
                    cam_from_lidar: r.cam_from_lidar.to_row_major_3x4(),
                })
                .collect();
        }
        record.uncertainty = spread.clone();
        let stated: Vec<StatedConfidence> = results
            .iter()
            .filter_map(|r| self.stated(&r.1, r.3))
            .collect();
        record.confidence = match a.joint || results.len() == 1 {
            true => stated.into_iter().next(),
            false => StatedConfidence::combine(&stated),
        };
        if let (Some(c), true) = (&record.confidence, results.len() > 1 && !a.joint) {
            println!(
                "rig estimate's confidence: 1-sigma (median of the frames') {}; {}",
                sigma_text(&c.sigma),
                verdict_text(c)
            );
        }
        // The object layout has a calibration file per frame (its frames may come from other
        // drives): each gets its own estimate. The others have one for the whole sequence.
        let written = match self.layout {
            Layout::Object => {
                let mut last = None;
                for (i, r, _, _) in results {
                    last = Some(write_calibration(
                        self.layout,
                        &a.data,
                        *i,
                        &r.cam_from_lidar,
                        &a.out,
                    )?);
                }
                last
            }
            _ => Some(write_calibration(
                self.layout,
                &a.data,
                results[0].0,
                &estimate,
                &a.out,
            )?),
        };
        record.layout_file = written.map(|p| p.display().to_string());
        let json = a.out.join("calibration.json");
        record.write(&json)?;
        if let Some(s) = &spread {
            println!(
                "rig estimate: the per-axis median of {} frames; their spread (1 sigma) {:.3}, {:.3}, {:.3} cm and {:.4}, {:.4}, {:.4} deg along and about the camera's x, y, z",
                results.len(), s.trans_cm[0], s.trans_cm[1], s.trans_cm[2], s.rot_deg[0], s.rot_deg[1], s.rot_deg[2]
            );
        }
        println!("calibration: {}", json.display());
        if let Some(p) = &record.layout_file {
            println!("calibration in the {:?} layout: {p}", self.layout);
        }
        Ok(())
    }
}

fn sigma_text(s: &AxisValues) -> String {
    format!(
        "{:.3}, {:.3}, {:.3} deg about and {:.2}, {:.2}, {:.2} cm along the camera's x, y, z",
        s.rot_deg[0], s.rot_deg[1], s.rot_deg[2], s.trans_cm[0], s.trans_cm[1], s.trans_cm[2]
    )
}

fn verdict_text(c: &StatedConfidence) -> String {
    match c.trustworthy {
        true => "verdict: trustworthy".into(),
        false => format!("verdict: NOT trustworthy ({})", c.reasons.join("; ")),
    }
}

/// Prints one frame's estimate, its stated confidence and (with ground truth) its error, and
/// writes its before/after overlays.
fn print_estimate(
    i: u32,
    r: &FrameCalibration,
    f: &Frame,
    out: &Path,
    gt: bool,
    stated: Option<&StatedConfidence>,
) -> Result<()> {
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
    if let Some(c) = stated {
        println!(
            "  confidence: 1-sigma {}; {}",
            sigma_text(&c.sigma),
            verdict_text(c)
        );
    }
    if gt {
        println!(
        "  error against the data's calibration: translation {:.4} cm as the mean of |x|, |y|, |z| {:.4}, {:.4}, {:.4} (norm {:.4}); rotation {:.5} deg as the mean of |roll|, |pitch|, |yaw| {:.5}, {:.5}, {:.5} about the camera's x (right), y (down), z (optical axis) (geodesic {:.5})",
        e.trans_mean_cm, e.trans_cm[0], e.trans_cm[1], e.trans_cm[2], e.trans_norm_cm, e.rot_mean_deg, e.rot_deg[0], e.rot_deg[1], e.rot_deg[2], e.geodesic_deg
    );
    }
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
    sequence: Option<&SequenceLayout>,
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
    let path = match sequence {
        Some(s) => s.depth(i),
        None if !needed => return Ok(CameraDepthSource::Absent),
        None => bail!(
            "the network needs camera depth: pass --camera-depth learned (the bundled estimator) or --camera-depth DIR with a monocular estimator's maps"
        ),
    };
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
fn report(what: &str, c: &Calibration, flow: Option<FlowReport>, gt: bool) {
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
            if let Some(e) = c.passes_error.as_ref().filter(|_| gt) {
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
