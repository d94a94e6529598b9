//! `eval`: a protocol's fixed perturbation list over every sequence of a dataset, with the
//! oracle flow or the network cascade, through the one evaluation
//! (`unicalib_calib::eval::evaluate`): the paper's table per sequence and overall with
//! failures, flow EPE (the network's), stage times, what each view holds (moving objects, what
//! the camera cannot see), report.json and plots.
use crate::args::with_learned_depth;
use crate::args::{FlowArgs, FlowChoice};
use crate::cmd::networks::{
    cascade_name, depth_error_label, flow_source, guided_for, networks_for, views_label, Networks,
};
use crate::progress::{bar, note};
use anyhow::{bail, Context, Result};
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use unicalib_calib::depth::guided::GuidedBoundaries;
use unicalib_calib::eval::{
    evaluate, mean_present, summarize_samples, Protocol, SampleResult, Summary,
};
use unicalib_calib::frame::{luminance_of, CalibFrame, CameraDepthSource};
use unicalib_calib::perturb::load_or_create_list;
use unicalib_calib::perturb::PerturbRange;
use unicalib_calib::pipeline::{FlowSource, PipelineOptions};
use unicalib_core::io::frame::{read_frame, Layout};
use unicalib_core::io::point_meta::PointMeta;
use unicalib_core::io::sequence::{frame_extrinsic, SequenceLayout};
use unicalib_net::mono_depth::LearnedDepth;
use unicalib_sim::view::{point_metas, view_shares, ViewShares, ViewedFrame};

#[derive(clap::Args)]
pub struct EvalArgs {
    /// A unicalib dataset (its sequences) or, with --layout, one folder of data in a KITTI
    /// layout or a rig folder, whose own calibration is the ground truth.
    #[arg(long)]
    pub data: PathBuf,
    /// Evaluate data in this layout (unicalib_core::io::frame::Layout) rather than a unicalib
    /// dataset: frames through the one frame reader, the data's calibration as the truth,
    /// camera depth from --camera-depth learned (such data has no depth to emulate an
    /// estimator from), the perturbation list in --out.
    #[arg(long, value_enum)]
    pub layout: Option<Layout>,
    /// KITTI-360's sequence (with --layout kitti360).
    #[arg(long)]
    pub sequence: Option<String>,
    /// exp1 (5 deg, 0.10 m), exp2 (10 deg, 0.25 m), or custom (--rot-deg, --trans-m).
    #[arg(long, default_value = "exp2")]
    pub protocol: String,
    #[arg(long)]
    pub rot_deg: Option<f64>,
    #[arg(long)]
    pub trans_m: Option<f64>,
    /// Perturbations per frame.
    #[arg(long, default_value_t = 4)]
    pub per_frame: usize,
    #[arg(long)]
    pub max_frames: Option<u32>,
    /// Calibrate this many consecutive frames together (one PnP over all their matches per
    /// pass). 1 is the paper's per-frame protocol.
    #[arg(long, default_value_t = 1)]
    pub joint_frames: usize,
    /// With --flow model, the emulated monocular estimator's error for every network:
    /// `perfect` (ground-truth depth), `default`, `realistic` (MonoDepthErrorModel::realistic), or a TOML file of its fields (see
    /// unicalib_calib::depth::camera_depth::MonoDepthErrorModel; missing fields take the
    /// defaults). Default: each network's own training setting.
    #[arg(long)]
    pub camera_depth_error: Option<String>,
    #[command(flatten)]
    pub depth: crate::args::CameraDepthArgs,
    /// A diagnostic: leave out the LiDAR points that the ground truth
    /// (velodyne_meta/) puts on moving objects, as a perfect segmenter of moving objects
    /// would. Against a run without it, this tells how much of the error moving objects cause
    /// through their points, and how much through what they hide.
    #[arg(long)]
    pub drop_moving_points: bool,
    #[command(flatten)]
    pub flow: FlowArgs,
    /// Folder for report.json and error_cdf.png.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
}

impl EvalArgs {
    /// The protocol's perturbation range.
    fn range(&self) -> Result<PerturbRange> {
        Ok(match (self.protocol.as_str(), self.rot_deg, self.trans_m) {
            ("custom", Some(r), Some(t)) => {
                if !((0.0..=180.0).contains(&r) && (0.0..=1e3).contains(&t)) {
                    bail!(
                        "--rot-deg must be in [0, 180] and --trans-m in [0, 1000], not {r} and {t}"
                    );
                }
                PerturbRange {
                    rot_deg: r,
                    trans_m: t,
                }
            }
            ("custom", _, _) => bail!("--protocol custom needs --rot-deg and --trans-m"),
            (p, None, None) => PerturbRange::protocol(p)
                .with_context(|| format!("unknown protocol {p:?} (exp1, exp2, custom)"))?,
            _ => bail!("--rot-deg / --trans-m only go with --protocol custom"),
        })
    }

    /// The flags that need the network, refused with the oracle.
    fn check_model_only(&self) -> Result<()> {
        if self.flow.source() == FlowChoice::Oracle && self.camera_depth_error.is_some() {
            bail!("--camera-depth-error needs --flow model (it replaces the networks' estimator models)");
        }
        if self.depth.camera_depth == crate::args::CameraDepthKind::Learned {
            if self.flow.source() == FlowChoice::Oracle {
                bail!("--camera-depth learned needs --flow model (the oracle's flow uses no camera depth)");
            }
            if self.camera_depth_error.is_some() {
                bail!("--camera-depth-error emulates an estimator; --camera-depth learned is one: choose one");
            }
        }
        Ok(())
    }
}

pub fn run(a: &EvalArgs) -> Result<()> {
    let range = a.range()?;
    crate::args::writable_out_dir(&a.out)?;
    if a.per_frame == 0 {
        bail!("--per-frame must be at least 1");
    }
    if a.joint_frames == 0 {
        bail!("--joint-frames must be at least 1");
    }
    a.check_model_only()?;
    let list_seed = 0x5EED_0000 + a.protocol.len() as u64;
    evaluate_dataset(a, range, list_seed)
}

/// Overlay pictures for the first this many samples of each sequence.
const OVERLAYS: usize = 2;

/// What one evaluation runs with, resolved from the flags once.
struct Setup<'a> {
    a: &'a EvalArgs,
    range: PerturbRange,
    list_seed: u64,
    pnp: unicalib_calib::pnp::PnpParams,
    opts: PipelineOptions,
    /// The cascade (None: the oracle flow).
    nets: Option<&'a Networks>,
    /// The learned camera depth, with `--camera-depth learned`.
    learned: Option<LearnedDepth>,
    /// Image-guided boundaries (the cascade's, or the flags').
    guided: Option<GuidedBoundaries>,
}

fn evaluate_dataset(a: &EvalArgs, range: PerturbRange, list_seed: u64) -> Result<()> {
    let nets = networks_for(&a.flow, a.camera_depth_error.as_deref())?;
    let stages = nets.as_ref().map_or(vec![], |n| n.stages());
    let (mut source, opts) = flow_source(&a.flow, nets.as_ref(), &stages)?;
    let s = Setup {
        a,
        range,
        list_seed,
        pnp: a.flow.pnp()?,
        opts,
        nets: nets.as_ref(),
        learned: a.depth.learned()?,
        guided: guided_for(&a.flow.refine, nets.as_ref())?,
    };
    let pb = bar(0, "eval {bar:30} {pos}/{len} samples {elapsed} (eta {eta})");
    let (mut all, mut per_seq) = (vec![], vec![]);
    if let Some(layout) = a.layout {
        let (name, r) = evaluate_layout(&s, &mut *source, layout, &pb)?;
        per_seq.push(summarize_samples(&name, &r));
        all.extend(r);
    }
    for seq in match a.layout {
        Some(_) => vec![],
        None => unicalib_sim::dataset::sequence_folders(&a.data)?,
    } {
        let (name, r) = evaluate_sequence(&s, &mut *source, &seq, &pb)?;
        per_seq.push(summarize_samples(&name, &r));
        all.extend(r);
    }
    pb.finish_and_clear();
    let overall = summarize_samples("all", &all);
    print_summaries(&s, &per_seq, &overall);
    write_report(&s, &per_seq, &overall, &all)
}

/// Calibrates every sample of one sequence; its name and results, each with what its view holds.
fn evaluate_sequence(
    s: &Setup,
    source: &mut dyn FlowSource,
    seq: &Path,
    pb: &ProgressBar,
) -> Result<(String, Vec<SampleResult>)> {
    let a = s.a;
    let layout = SequenceLayout::new(seq);
    let n = layout.frame_count()?.min(a.max_frames.unwrap_or(u32::MAX));
    let (frames, shares) = load_sequence(s, &layout, n, pb)?;
    let joint = a.joint_frames;
    let total = (n as usize).div_ceil(joint) * a.per_frame;
    pb.inc_length(total as u64);
    let list = unicalib_calib::eval::sequence_perturbations(
        &layout,
        &a.protocol,
        &s.range,
        s.list_seed,
        total,
    )?;
    std::fs::create_dir_all(&a.out)?;
    let name = (seq.file_name().unwrap_or_default().to_string_lossy()).to_string();
    let mut overlay_err = None;
    let protocol = Protocol {
        list: &list,
        per_frame: a.per_frame,
        joint,
        pnp: &s.pnp,
        pipeline: &s.opts,
    };
    let mut r = evaluate(source, &frames, &protocol, |i, c| {
        pb.inc(1);
        if let (true, Ok(r)) = (i < OVERLAYS, &c.result) {
            let f = (i / a.per_frame * joint) as u32;
            let path = a.out.join(format!("overlay_{name}_{i:03}.png"));
            let gt = &frames[f as usize].cam_from_lidar;
            if let Err(e) = write_sample_overlay(seq, f, r, gt, &path) {
                overlay_err = Some(e);
            }
        }
    })?;
    if let Some(e) = overlay_err {
        return Err(e.context("writing an overlay"));
    }
    for (i, s) in r.iter_mut().enumerate() {
        // A sample's frames: one, or the `joint` calibrated together.
        let first = (i / a.per_frame * joint).min(shares.len());
        let group = &shares[first..(first + joint).min(shares.len())];
        s.moving_points_in_view = mean_present(group.iter().map(|v| v.moving_points));
        s.moving_pixels = mean_present(group.iter().map(|v| v.moving_pixels));
        s.hidden_from_camera = mean_present(group.iter().map(|v| v.hidden_from_camera));
    }
    Ok((name, r))
}

/// Calibrates every sample of data in a KITTI layout or a rig folder against its own
/// calibration: what `evaluate_sequence` does for a unicalib sequence, without what only
/// unicalib's ground truth can tell (the views' moving shares, the emulated camera depth).
fn evaluate_layout(
    s: &Setup,
    source: &mut dyn FlowSource,
    layout: Layout,
    pb: &ProgressBar,
) -> Result<(String, Vec<SampleResult>)> {
    let a = s.a;
    if a.drop_moving_points {
        bail!("--drop-moving-points needs unicalib's point labels, which --layout data has not");
    }
    if s.nets.is_some() && s.learned.is_none() {
        bail!(
            "eval --layout with the network needs --camera-depth learned: such data has no ground-truth depth to emulate an estimator from"
        );
    }
    let seq = a.sequence.as_deref();
    let n = layout.frame_count(&a.data, seq, a.max_frames.unwrap_or(1 << 20));
    if n == 0 {
        bail!(
            "{} has no frames in the {layout:?} layout",
            a.data.display()
        );
    }
    let mut frames = vec![];
    for i in 0..n {
        let f = read_frame(layout, &a.data, i, seq)
            .with_context(|| format!("reading frame {i} of {}", a.data.display()))?;
        let per_frame = match layout {
            Layout::Odometry => frame_extrinsic(&SequenceLayout::new(&a.data), i)?,
            _ => None,
        };
        let truth = per_frame.or(f.cam_from_lidar).with_context(|| {
            format!(
                "{} frame {i} has no calibration to evaluate against",
                a.data.display()
            )
        })?;
        let depth = match &s.learned {
            Some(net) => {
                CameraDepthSource::Given(net.predict(&f.rgb, f.width, f.height, &f.camera)?)
            }
            None => CameraDepthSource::Absent,
        };
        let name = format!("{}/{i:06}", a.data.display());
        let frame = CalibFrame::new(name, i, f.points, &f.camera, truth, depth)?;
        frames.push(match s.guided {
            Some(p) => frame.with_guidance(luminance_of(&f.rgb), p)?,
            None => frame,
        });
    }
    let total = (n as usize).div_ceil(a.joint_frames) * a.per_frame;
    // The list lives with the results: the user's data folder is not written to.
    std::fs::create_dir_all(&a.out)?;
    let path = a.out.join(format!("perturbations_{}.json", a.protocol));
    let list = load_or_create_list(&path, &s.range, s.list_seed, total)?;
    let protocol = Protocol {
        list: &list,
        per_frame: a.per_frame,
        joint: a.joint_frames,
        pnp: &s.pnp,
        pipeline: &s.opts,
    };
    pb.inc_length(total as u64);
    let r = evaluate(source, &frames, &protocol, |_, _| pb.inc(1))?;
    let name = (a.data.file_name().unwrap_or_default().to_string_lossy()).to_string();
    Ok((name, r))
}

/// The sequence's first `n` frames (without the points on moving objects where asked) and what
/// each one's view holds; what the data lacks or holds broken is said above the bar.
fn load_sequence(
    s: &Setup,
    layout: &SequenceLayout,
    n: u32,
    pb: &ProgressBar,
) -> Result<(Vec<CalibFrame>, Vec<ViewShares>)> {
    let a = s.a;
    let seq = layout.root.display();
    let frames: Vec<CalibFrame> = (0..n)
        .map(|i| {
            let f = CalibFrame::from_sequence(layout, i)?
                .with_sequence_guidance(layout, i, s.guided)?;
            match &s.learned {
                Some(net) => with_learned_depth(f, layout, i, net),
                None => Ok(f),
            }
        })
        .collect::<Result<_>>()?;
    let masked: usize = frames.iter().map(|f| f.masked_depth).sum();
    if masked > 0 {
        let what = "camera depth values are not finite or negative: taken as no depth";
        note(pb, format!("{seq}: {masked} {what}"));
    }
    let viewed: Vec<ViewedFrame> = (frames.iter())
        .map(|f| ViewedFrame {
            points: &f.points,
            camera: &f.camera,
            cam_from_lidar: &f.cam_from_lidar,
        })
        .collect();
    let metas = point_metas(layout, &viewed)?;
    let (shares, hidden_not_measured) = view_shares(layout, &viewed, &metas)?;
    if let Some(why) = hidden_not_measured {
        let what = "the share hidden from the camera is not measured";
        note(pb, format!("{seq}: {what}: {why}"));
    }
    let frames = match a.drop_moving_points {
        true => without_moving_points(layout, frames, &metas)?,
        false => frames,
    };
    Ok((frames, shares))
}

/// The paper's table for each sequence and overall, with failures, EPE, what the views hold,
/// the edge step's share, and the stage times.
fn print_summaries(s: &Setup, per_seq: &[Summary], overall: &Summary) {
    let a = s.a;
    let flow = match s.nets {
        Some(n) => format!(
            "network {}{}{}",
            cascade_name(&n.loaded),
            views_label(&n.filter),
            depth_error_label(a.camera_depth_error.as_deref(), s.learned.is_some())
        ),
        None => format!(
            "oracle flow, noise {} px, {}% outliers",
            a.flow.noise_px,
            100.0 * a.flow.outliers
        ),
    };
    let label = format!(
        "{} ({flow}{}{})",
        a.protocol,
        match s.opts.edge_refine {
            Some(_) if s.nets.is_none() => ", edge step",
            _ => "",
        },
        match a.drop_moving_points {
            true => ", without the points on moving objects",
            false => "",
        }
    );
    for m in per_seq.iter().chain(std::iter::once(overall)) {
        print_summary(&format!("{label}, {}", m.label), m);
    }
    let t = &overall.mean_times;
    if a.joint_frames > 1 {
        print!(
            "per calibration of {} frames (times add up over its frames): ",
            a.joint_frames
        );
    } else {
        print!("per frame: ");
    }
    println!(
        "projection {:.2} ms, completion {:.2} ms, camera depth {:.2} ms, network {:.1} ms, PnP {:.2} ms, edge refinement {:.1} ms, motion compensation {:.1} ms, total {:.1} ms ({:.2} frames/s)",
        t.projection_ms, t.completion_ms, t.camera_depth_ms, t.network_ms, t.pnp_ms, t.edge_ms, t.deskew_ms, t.total_ms, a.joint_frames as f64 * 1e3 / t.total_ms
    );
}

fn print_summary(label: &str, s: &Summary) {
    print!("{}", s.summary.table(label));
    let flow = s.flow.map_or(String::new(), |f| {
        format!(
            "EPE {:.3} px (1px {:.1}%, 3px {:.1}%), ",
            f.epe,
            100.0 * f.px1,
            100.0 * f.px3
        )
    });
    println!(
        "  {flow}failures {} of {}{}{}",
        s.failures,
        s.summary.count + s.failures,
        match s.stopped_early {
            0 => String::new(),
            n => format!(", {n} stopped before the last pass (the earlier estimate counts)"),
        },
        match s.edge_kept {
            0 => String::new(),
            n => format!(", {n} kept the passes' estimate (too few depth edges)"),
        }
    );
    if let Some(m) = s.moving_points_in_view {
        println!(
            "  moving objects: {:.1}% of the LiDAR points in view (ground truth){}",
            100.0 * m,
            match s.hidden_from_camera {
                Some(h) => format!("; hidden from the camera: {:.1}%", 100.0 * h),
                None => String::new(),
            }
        );
    }
    if let Some(b) = &s.before_edge {
        // What the edge step added, from the same run.
        println!(
            "  before the edge refinement (the passes alone): {:.3} cm (X/Y/Z {:.3}/{:.3}/{:.3}) / {:.4} deg, {} samples",
            b.trans_mean_cm,
            b.trans_axes_cm[0],
            b.trans_axes_cm[1],
            b.trans_axes_cm[2],
            b.rot_mean_deg,
            b.count
        );
    }
}

/// report.json, the error CDF and the errors against what each view holds.
fn write_report(
    s: &Setup,
    per_seq: &[Summary],
    overall: &Summary,
    all: &[SampleResult],
) -> Result<()> {
    let a = s.a;
    let (weights, filter, depth_models) = match s.nets {
        Some(n) => (
            n.plan
                .weights
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
            serde_json::to_value(n.filter)?,
            // The emulated estimator's error model of each stage (its own, or --camera-depth-error).
            (n.loaded.iter().map(|l| &l.meta.config.data.mono_depth))
                .map(serde_json::to_value)
                .collect::<Result<Vec<_>, _>>()?,
        ),
        None => (vec![], serde_json::to_value(s.opts)?, vec![]),
    };
    let report = serde_json::json!({
        "data": a.data.display().to_string(),
        "flow": match s.nets { Some(_) => "model", None => "oracle" },
        "weights": weights,
        "noise": match s.nets { Some(_) => None, None => Some(a.flow.noise()?) },
        "protocol": a.protocol,
        "joint_frames": a.joint_frames,
        "range": s.range,
        "pnp": s.pnp,
        "filter": filter,
        "camera_depth_error": depth_models,
        "camera_depth": s.learned.as_ref().map_or("emulated".to_string(), |l| format!("learned ({})", l.path.display())),
        "drop_moving_points": a.drop_moving_points,
        "sequences": per_seq,
        "overall": overall,
        "samples": all,
    });
    let json = a.out.join("report.json");
    unicalib_core::io::atomic::write_atomic(
        &json,
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let png = a.out.join("error_cdf.png");
    let errors: Vec<_> = all.iter().filter_map(|s| s.error).collect();
    unicalib_calib::eval::plot_error_cdf(&errors, &png)?;
    type Share = fn(&SampleResult) -> Option<f64>;
    let scatters: [(&str, &str, Share); 2] = [
        ("error_vs_moving.png", "MOVING OBJECTS", |s| {
            s.moving_points_in_view
        }),
        ("error_vs_hidden.png", "HIDDEN FROM THE CAMERA", |s| {
            s.hidden_from_camera
        }),
    ];
    let mut wrote = vec![json.display().to_string(), png.display().to_string()];
    for (file, what, share) in scatters {
        let path = a.out.join(file);
        let xlabel = format!("{what}, % OF LIDAR POINTS IN VIEW");
        if plot_errors_against(all, share, &xlabel, &path)? {
            wrote.push(path.display().to_string());
        }
    }
    match a.layout {
        // Overlays are drawn from unicalib's sequences only.
        Some(_) => println!("wrote {}", wrote.join(", ")),
        None => println!(
            "wrote {} and overlays in {}",
            wrote.join(", "),
            a.out.display()
        ),
    }
    Ok(())
}

/// Writes the initial / estimated / ground-truth overlay figure of one sample.
pub fn write_sample_overlay(
    seq: &Path,
    frame: u32,
    c: &unicalib_calib::pipeline::FrameCalibration,
    gt: &unicalib_core::Se3,
    path: &Path,
) -> Result<()> {
    let f = unicalib_core::io::frame::read_frame(
        unicalib_core::io::frame::Layout::Odometry,
        seq,
        frame,
        None,
    )?;
    let canvas = unicalib_calib::overlay::overlay_panels(
        &f.rgb,
        &f.camera,
        &f.points,
        &[
            ("initial", c.t_init),
            ("estimated", c.cam_from_lidar),
            ("ground truth", *gt),
        ],
    );
    canvas.save(path)?;
    Ok(())
}

/// The frames without the points the ground truth puts on moving objects (`--drop-moving-points`;
/// `metas` from [`point_metas`]).
fn without_moving_points(
    layout: &SequenceLayout,
    frames: Vec<CalibFrame>,
    metas: &[Option<Vec<PointMeta>>],
) -> Result<Vec<CalibFrame>> {
    let mut out = vec![];
    for (f, (frame, meta)) in frames.into_iter().zip(metas).enumerate() {
        let Some(meta) = meta else {
            bail!(
                "--drop-moving-points needs the ground truth's per-point object ids: no {}",
                layout.velodyne_meta(f as u32).display()
            );
        };
        let keep: Vec<bool> = meta.iter().map(|m| m.instance == 0).collect();
        out.push(frame.retain_points(&keep)?);
    }
    Ok(out)
}

/// Each sample's translation and rotation error against a share of its view (`share`, a
/// fraction; log scale; failures are left out). Written only when some sample has that
/// share; returns whether it was.
fn plot_errors_against(
    samples: &[SampleResult],
    share: impl Fn(&SampleResult) -> Option<f64>,
    xlabel: &str,
    path: &Path,
) -> Result<bool> {
    use unicalib_calib::plot::{panel, Canvas, Mark};
    let pts: Vec<(f64, &unicalib_calib::metrics::CalibError)> = (samples.iter())
        .filter_map(|s| Some((100.0 * share(s)?, s.error.as_ref()?)))
        .collect();
    if pts.is_empty() {
        return Ok(false);
    }
    let mut c = Canvas::new(1000, 420);
    let t: Vec<(f64, f64)> = pts.iter().map(|(m, e)| (*m, e.trans_mean_cm)).collect();
    let r: Vec<(f64, f64)> = pts.iter().map(|(m, e)| (*m, e.rot_mean_deg)).collect();
    let labels = [
        ("TRANSLATION ERROR", "CM, MEAN OF AXES", t),
        ("ROTATION ERROR", "DEG, MEAN OF AXES", r),
    ];
    for (k, (title, ylabel, series)) in labels.into_iter().enumerate() {
        let ox = 500 * k as i64;
        panel(
            &mut c,
            ox,
            0,
            500,
            420,
            title,
            xlabel,
            ylabel,
            &[("", series)],
            true,
            Mark::Dot,
        );
    }
    c.save(path)?;
    Ok(true)
}
