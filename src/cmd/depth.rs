//! `depth stats`: a camera-depth estimator (an emulated one, or the learned network) against
//! the ground truth, in the metrics real estimators publish, beside the figures its preset is
//! anchored on. On real KITTI data the ground truth is the LiDAR projected into the image
//! (sparse, as KITTI's own depth benchmarks score).
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use unicalib_calib::depth::camera_depth::ESTIMATOR_TARGETS;
use unicalib_calib::depth::guided::{sharpen_boundaries, GuidedBoundaries};
use unicalib_calib::depth::metrics::{depth_metrics, DepthMetrics};
use unicalib_calib::depth::projection::project_to_sparse_depth;
use unicalib_calib::frame::luminance_of;
use unicalib_calib::overlay::turbo;
use unicalib_calib::plot::Canvas;
use unicalib_core::io::frame::{read_frame, Frame, Layout};
use unicalib_core::io::images::read_depth_exr;
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_net::mono_depth::LearnedDepth;

#[derive(Subcommand)]
pub enum DepthCommand {
    /// AbsRel, delta1, RMSE and boundary precision / recall / F1 of a camera-depth estimator:
    /// an emulated one (`--preset`, as `--camera-depth-error` takes) or the learned network
    /// (`--preset learned`), on rendered sequences' ground-truth depth (or, for real KITTI
    /// data, its LiDAR), beside the published figures the preset is anchored on.
    Stats(StatsArgs),
}

#[derive(Args)]
pub struct StatsArgs {
    /// A preset, a TOML file of `MonoDepthErrorModel` fields, or `learned` (the depth
    /// network, `--weights`).
    #[arg(long, default_value = "realistic")]
    pub preset: String,
    /// The learned network's weights (default: the bundled weights/mono-depth.safetensors).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// A rendered sequence or dataset (with `depth_2/`), or real data in `--layout`.
    #[arg(long)]
    pub data: PathBuf,
    /// The data's layout; other than `odometry` (unicalib's renders) the ground truth is the
    /// LiDAR projected with the data's calibration (only `--preset learned` runs there).
    #[arg(long, value_enum, default_value = "odometry")]
    pub layout: Layout,
    /// At most this many frames per sequence.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
    /// Draws of an emulated estimator's errors per frame (seeds 0, 1, ...).
    #[arg(long, default_value_t = 4)]
    pub seeds: u64,
    /// Ground truth beyond this is not scored, metres (KITTI's evaluations: 80).
    #[arg(long, default_value_t = 80.0)]
    pub max_depth: f32,
    /// Scale each estimate by the median ratio of ground truth to estimate first (as
    /// published figures of relative estimators are): what is left is the map's shape error.
    #[arg(long)]
    pub median_align: bool,
    /// Move the estimate's boundaries onto the image's intensity edges first, as
    /// `--guided-boundaries` does before calibration (unicalib_calib::depth::guided).
    #[arg(long)]
    pub guided_boundaries: bool,
    /// Write a picture of the first frame: image, ground truth, estimate (turbo, 0-80 m).
    #[arg(long)]
    pub picture: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// Points nearer the image plane than this are not ground truth (as the overlay's projection).
const MIN_POINT_DEPTH_M: f64 = 0.1;

/// What estimates a frame's depth.
enum Estimator {
    Emulated(unicalib_calib::depth::camera_depth::MonoDepthErrorModel),
    Learned(Box<LearnedDepth>),
}

pub fn run(c: &DepthCommand) -> Result<()> {
    let DepthCommand::Stats(a) = c;
    let est = match a.preset.as_str() {
        "learned" => Estimator::Learned(Box::new(match &a.weights {
            Some(w) => LearnedDepth::load(w, tch::Device::Cpu)?,
            None => LearnedDepth::bundled(tch::Device::Cpu)?,
        })),
        _ if a.weights.is_some() => bail!("--weights is for --preset learned"),
        p => Estimator::Emulated(crate::args::camera_depth_error(p)?),
    };
    let real = a.layout != Layout::Odometry;
    if real && !matches!(est, Estimator::Learned(_)) {
        bail!("an emulated estimator needs rendered ground truth (--layout odometry)");
    }
    let sequences = match real {
        true => vec![a.data.clone()],
        false => unicalib_sim::dataset::sequence_folders(&a.data)?,
    };
    let draws = match est {
        Estimator::Learned(_) => 1,
        Estimator::Emulated(_) => a.seeds,
    };
    if a.frames == 0 || draws == 0 {
        bail!("nothing to measure: {} frames, {draws} draws", a.frames);
    }
    let mut all = vec![];
    let mut frames = 0;
    for s in &sequences {
        // A real dataset's frames are those from 0 on that read; a rendered one says its count.
        let n = match real {
            true => a.frames,
            false => SequenceLayout::new(s).frame_count()?.min(a.frames),
        };
        for f in 0..n {
            let frame = match read_frame(a.layout, s, f, None) {
                Ok(frame) => frame,
                Err(_) if real => break,
                Err(e) => return Err(e).with_context(|| format!("frame {f} of {}", s.display())),
            };
            let gt = match real {
                true => lidar_depth(&frame)?,
                false => {
                    let (w, h, gt) = read_depth_exr(&SequenceLayout::new(s).depth(f))?;
                    if (w, h) != (frame.width, frame.height) {
                        bail!(
                            "{}: depth map {w}x{h}, image {}x{}",
                            s.display(),
                            frame.width,
                            frame.height
                        );
                    }
                    gt
                }
            };
            let luminance = a.guided_boundaries.then(|| luminance_of(&frame.rgb));
            for seed in 0..draws {
                let mut d = match &est {
                    Estimator::Emulated(m) => m.apply(&gt, frame.width, frame.height, seed, f),
                    Estimator::Learned(net) => {
                        net.predict(&frame.rgb, frame.width, frame.height, &frame.camera)?
                    }
                };
                if let Some(l) = &luminance {
                    let p = GuidedBoundaries::DEFAULT;
                    sharpen_boundaries(&mut d, l, frame.width, frame.height, &p)?;
                }
                if frames == 0 && seed == 0 {
                    if let Some(p) = &a.picture {
                        picture(&frame, &gt, &d, a.max_depth).save(p)?;
                    }
                }
                let d = match a.median_align {
                    true => median_aligned(d, &gt, a.max_depth),
                    false => d,
                };
                all.push(depth_metrics(
                    &d,
                    &gt,
                    frame.width,
                    frame.height,
                    a.max_depth,
                ));
            }
            frames += 1;
        }
    }
    let m = DepthMetrics::combine(&all);
    let target = ESTIMATOR_TARGETS.iter().find(|t| t.preset == a.preset);
    if a.json {
        let t = target.map(
            |t| serde_json::json!({"abs_rel": t.abs_rel, "delta1": t.delta1, "source": t.source}),
        );
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "preset": a.preset, "median_align": a.median_align, "guided_boundaries": a.guided_boundaries, "frames": frames, "maps": all.len(), "metrics": m,
                "target": t, "ground_truth": if real { "lidar" } else { "rendered" }
            }))?
        );
        return Ok(());
    }
    println!(
        "{}{}{} on {} ({frames} frames x {draws} draws, ground truth {} up to {} m):",
        a.preset,
        if a.median_align {
            " (median-aligned)"
        } else {
            ""
        },
        if a.guided_boundaries {
            " (image-guided boundaries)"
        } else {
            ""
        },
        a.data.display(),
        if real {
            "the projected LiDAR"
        } else {
            "rendered"
        },
        a.max_depth
    );
    println!("| AbsRel | delta1 | RMSE m | valid | boundary precision | recall | F1 |\n|---|---|---|---|---|---|---|");
    let boundary = |v: f64| match real {
        true => "n/a".to_string(),
        false => format!("{v:.3}"),
    };
    println!(
        "| {:.4} | {:.4} | {:.3} | {:.3} | {} | {} | {} |",
        m.abs_rel,
        m.delta1,
        m.rmse_m,
        m.valid_share,
        boundary(m.boundary_precision),
        boundary(m.boundary_recall),
        boundary(m.boundary_f1)
    );
    if let Some(t) = target {
        println!(
            "anchored on {}: AbsRel {:.3}, delta1 {:.3}",
            t.source, t.abs_rel, t.delta1
        );
    }
    Ok(())
}

/// `est` scaled by the median of truth / estimate over the pixels both have (truth up to
/// `max_depth`).
fn median_aligned(mut est: Vec<f32>, gt: &[f32], max_depth: f32) -> Vec<f32> {
    let mut r: Vec<f32> = est
        .iter()
        .zip(gt)
        .filter(|(e, g)| **e > 0.0 && **g > 0.0 && **g <= max_depth)
        .map(|(e, g)| g / e)
        .collect();
    if r.is_empty() {
        return est;
    }
    let k = r.len() / 2;
    let s = *r.select_nth_unstable_by(k, f32::total_cmp).1;
    est.iter_mut().for_each(|e| *e *= s);
    est
}

/// Sparse ground truth from the LiDAR: each point's camera depth at its pixel (the nearest
/// where two fall on one pixel).
fn lidar_depth(f: &Frame) -> Result<Vec<f32>> {
    let ext = f
        .cam_from_lidar
        .context("the data has no calibration to project its LiDAR with")?;
    Ok(project_to_sparse_depth(&f.points, &f.camera, &ext, MIN_POINT_DEPTH_M).depth)
}

/// The frame's image, its ground truth and an estimate, top to bottom (turbo, near red).
fn picture(f: &Frame, gt: &[f32], est: &[f32], max_depth: f32) -> Canvas {
    let (w, h) = (f.width, f.height);
    let mut c = Canvas::new(w, 3 * h);
    let n = (w * h) as usize;
    c.rgb[..n].copy_from_slice(&f.rgb);
    for (k, map) in [gt, est].iter().enumerate() {
        for (i, &v) in map.iter().enumerate() {
            let colour = match v > 0.0 {
                true => turbo(1.0 - (v / max_depth) as f64),
                false => [0, 0, 0],
            };
            c.rgb[(k + 1) * n + i] = colour;
        }
    }
    for (k, label) in ["IMAGE", "GROUND TRUTH", "ESTIMATE"].iter().enumerate() {
        c.text(4, (k as u32 * h) as i64 + 3, label, 2, [255, 255, 255]);
    }
    c
}
