//! The network's commands: `train`, and the model side of `eval` and `selftest`.
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use tch::{Device, Tensor};
use unicalib::net::data::{load_frames, FrameData};
use unicalib::net::infer::{EdgeOutcome, InferOptions, TestViews};
use unicalib::net::train::{train, TrainOptions};
use unicalib::net::Config;

#[derive(clap::Args)]
pub struct TrainArgs {
    /// A bundled config by name (configs/*.toml: cpu, cpu-variety, ..., paper, tiny) or a TOML file.
    #[arg(long, default_value = "cpu")]
    pub config: String,
    /// A dataset (from `unicalib dataset make`) or one sequence; repeat the flag to train on
    /// several (e.g. one per LiDAR model).
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Held-out validation data; without it every 8th sequence of each --data is held out.
    #[arg(long)]
    pub val: Option<PathBuf>,
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// cpu or cuda (needs a CUDA build of libtorch).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Stop after this many steps (the schedule still spans the config's steps).
    #[arg(long)]
    pub stop_after: Option<u64>,
    /// Use at most this many frames of each sequence.
    #[arg(long)]
    pub max_frames_per_sequence: Option<u32>,
    /// Start from these weights (the previous stage of a cascade, e.g. `cpu-fine` from
    /// `cpu`); the architectures must match (the update-iteration count may differ).
    #[arg(long)]
    pub init: Option<PathBuf>,
}

pub fn parse_device(s: &str) -> Result<Device> {
    match s {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            if !unicalib::libtorch_has_cuda_library() {
                bail!("--device cuda: this binary is linked against the CPU-only libtorch (build the CUDA one with `make build-cuda`: target-cuda/release/unicalib)");
            }
            if !tch::Cuda::is_available() {
                bail!("--device cuda: libtorch has CUDA but sees no CUDA device (no NVIDIA GPU, or its driver is not loaded)");
            }
            Ok(Device::Cuda(0))
        }
        other => bail!("unknown device {other:?} (cpu or cuda)"),
    }
}

fn bar(len: u64, template: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(template)
            .unwrap()
            .progress_chars("=> "),
    );
    pb
}

pub fn load_with_bar(dirs: &[PathBuf], max: Option<u32>, what: &str) -> Result<Vec<FrameData>> {
    let pb = bar(
        0,
        &format!("loading {what} {{bar:30}} {{pos}}/{{len}} frames"),
    );
    let mut out = vec![];
    for d in dirs {
        out.extend(load_frames(d, max, |i, n| {
            if i == 1 {
                pb.inc_length(n as u64);
            }
            pb.inc(1);
        })?);
    }
    pb.finish_and_clear();
    Ok(out)
}

/// Training and validation sequences: with `val`, every sequence of `data` trains and `val`'s
/// validate; without it, every 8th sequence of each dataset is held out (the last one where a
/// dataset has fewer than 8), so each dataset, and each sensor it stands for, is validated.
pub fn split_training_data(
    data: &[PathBuf],
    val: Option<&std::path::Path>,
) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let mut train = vec![];
    let mut held_out = vec![];
    for d in data {
        let seqs = unicalib::dataset::sequence_folders(d)?;
        if val.is_some() || seqs.len() < 2 {
            train.extend(seqs);
            continue;
        }
        let (v, t): (Vec<_>, Vec<_>) = seqs.into_iter().enumerate().partition(|(i, _)| i % 8 == 7);
        let mut t: Vec<PathBuf> = t.into_iter().map(|x| x.1).collect();
        let mut v: Vec<PathBuf> = v.into_iter().map(|x| x.1).collect();
        if v.is_empty() {
            v.extend(t.pop());
        }
        train.extend(t);
        held_out.extend(v);
    }
    if let Some(v) = val {
        held_out = unicalib::dataset::sequence_folders(v)?;
    }
    Ok((train, held_out))
}

pub fn train_cmd(a: &TrainArgs) -> Result<()> {
    let config = Config::load(&a.config)?;
    let device = parse_device(&a.device)?;
    let (train_dirs, val_dirs) = split_training_data(&a.data, a.val.as_deref())?;
    if train_dirs.is_empty() {
        bail!("no training sequences left after holding out validation sequences");
    }
    let train_frames = load_with_bar(&train_dirs, a.max_frames_per_sequence, "training data")?;
    let val_frames = {
        // Validation uses a few frames spread over each held-out sequence.
        let per = (config.train.validation_samples / val_dirs.len().max(1)).max(1) as u32;
        load_with_bar(&val_dirs, Some(per), "validation data")?
    };
    let params = {
        let vs = tch::nn::VarStore::new(Device::Cpu);
        let _n = unicalib::net::UniCalibNet::new(&vs.root(), &config.model);
        unicalib::net::model::parameter_count(&vs)
    };
    eprintln!(
        "config {}: {:.2}M parameters; {} training frames from {} sequences, {} validation frames from {} sequences; {} steps of batch {}",
        config.name,
        params as f64 / 1e6,
        train_frames.len(),
        train_dirs.len(),
        val_frames.len(),
        val_dirs.len(),
        config.train.steps,
        config.train.batch_size
    );
    let pb = bar(
        config.train.steps,
        "{elapsed_precise} {bar:30} {pos}/{len} steps (eta {eta}) {msg}",
    );
    let out = train(
        TrainOptions {
            config: config.clone(),
            train_frames,
            val_frames,
            out: a.out.clone(),
            resume: a.resume,
            device,
            stop_after: a.stop_after,
            data_name: a
                .data
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            init: a.init.clone(),
        },
        |s| {
            // Without a terminal (a log file) the bar is hidden: print a line now and then.
            if pb.is_hidden() && (s.step % 25 == 0 || s.step == 1) {
                eprintln!(
                    "step {}/{}: loss {:.3} epe {:.2} px lr {:.2e} ({:.0} s)",
                    s.step, s.total, s.loss, s.flow.epe, s.lr, s.seconds
                );
            }
            pb.set_position(s.step);
            pb.set_message(format!(
                "loss {:.3} epe {:.2} px lr {:.1e}",
                s.loss, s.flow.epe, s.lr
            ));
        },
        |step, v| {
            let line = format!(
                "step {step}: validation EPE {:.3} px (1px {:.1}%, 3px {:.1}%), calibration {:.3} cm / {:.4} deg (median {:.3} cm / {:.4} deg), {} failures",
                v.flow.epe,
                100.0 * v.flow.px1,
                100.0 * v.flow.px3,
                v.summary.trans_mean_cm,
                v.summary.rot_mean_deg,
                v.summary.trans_mean_stats.median,
                v.summary.rot_mean_stats.median,
                v.failures
            );
            if pb.is_hidden() {
                eprintln!("{line}");
            } else {
                pb.println(line);
            }
        },
    )?;
    pb.finish_and_clear();
    println!(
        "trained {} steps ({:.2}M parameters) in {:.1} min of training; weights in {}",
        out.step,
        out.parameters as f64 / 1e6,
        out.train_seconds / 60.0,
        a.out.join(unicalib::net::train::WEIGHTS).display()
    );
    Ok(())
}

/// Everything `eval --flow model` needs.
pub struct ModelEvalArgs<'a> {
    pub data: &'a std::path::Path,
    pub protocol: &'a str,
    pub range: unicalib::calib::perturb::PerturbRange,
    pub per_frame: usize,
    /// Consecutive frames calibrated together (1: per frame).
    pub joint: usize,
    pub max_frames: Option<u32>,
    /// The cascade, coarse first ([`cascade_paths`]).
    pub weights: &'a [PathBuf],
    pub pnp: unicalib::calib::pnp::PnpParams,
    pub filter: unicalib::net::infer::InferOptions,
    pub device: Device,
    pub out: &'a std::path::Path,
    pub list_seed: u64,
    /// Overlay pictures for the first this many samples of each sequence.
    pub overlays: usize,
    /// `--camera-depth-error` ([`camera_depth_error`]); None: each network's own.
    pub camera_depth_error: Option<&'a str>,
    /// `--drop-moving-points`: calibrate without the points on moving objects (ground truth).
    pub drop_moving_points: bool,
}

/// The emulated estimator's error model named by `--camera-depth-error`: `perfect`,
/// `default`, or a TOML file of [`MonoDepthErrorModel`] fields.
///
/// [`MonoDepthErrorModel`]: unicalib::depth::camera_depth::MonoDepthErrorModel
pub fn camera_depth_error(s: &str) -> Result<unicalib::depth::camera_depth::MonoDepthErrorModel> {
    use unicalib::depth::camera_depth::MonoDepthErrorModel;
    match s {
        "perfect" => Ok(MonoDepthErrorModel::perfect()),
        "default" => Ok(MonoDepthErrorModel::default()),
        file => {
            let text = std::fs::read_to_string(file).with_context(|| {
                format!(
                    "--camera-depth-error {file:?}: not perfect, default or a readable TOML file"
                )
            })?;
            toml::from_str(&text).with_context(|| {
                format!("--camera-depth-error {file}: not a camera depth error model")
            })
        }
    }
}

/// Loads the cascade with every stage emulating the camera depth by `--camera-depth-error`
/// `spec` (None: each network's own model, the one it was trained with). The spec is checked
/// before the (slower) loading, so a bad one fails at once.
fn load_nets_with_depth_error(
    weights: &[PathBuf],
    device: Device,
    spec: Option<&str>,
) -> Result<Vec<unicalib::net::checkpoint::LoadedNet>> {
    let model = spec.map(camera_depth_error).transpose()?;
    let mut nets = load_nets(weights, device)?;
    if let Some(m) = model {
        for l in &mut nets {
            l.meta.config.data.mono_depth = m.clone();
        }
    }
    Ok(nets)
}

/// What a table's label adds for `--camera-depth-error` (nothing without it).
fn depth_error_label(spec: Option<&str>) -> String {
    spec.map_or(String::new(), |m| format!(", camera depth error {m}"))
}

/// The bundled weights: the `cpu-variety` stage (the `cpu` network fine-tuned on two LiDAR
/// models), and the stages that refine its estimate in later passes (`cpu-fine-variety`,
/// `cpu-finer-variety` and `cpu-finest-variety`, the second to fourth stages fine-tuned on the
/// same two LiDAR models, then `cpu-polish-wide-phased`, the whole-width fifth stage trained
/// on the HDL-64E's per-laser azimuths), in cascade order. Also bundled, not in the
/// default cascade: `weights/unicalib-cpu.safetensors` (the first stage before `cpu-variety`,
/// its init), `weights/unicalib-cpu-fine.safetensors`, `-finer` and `-finest` (the second to
/// fourth stages before their variety, their inits), `weights/unicalib-cpu-polish.safetensors` and
/// `weights/unicalib-cpu-polish-mix.safetensors` (the fifth stage before its mixture's
/// learned component was alive, and after: the inits of `cpu-polish-mix` and
/// `cpu-polish-wide`), `weights/unicalib-cpu-polish-wide.safetensors` (the init of
/// `cpu-polish-wide-phased`) and `weights/unicalib-cpu-full.safetensors`, a full-resolution stage
/// (over 1 s per frame; docs/results.md).
pub const BUNDLED_WEIGHTS: &str = "weights/unicalib-cpu-variety.safetensors";
pub const BUNDLED_REFINE_WEIGHTS: &[&str] = &[
    "weights/unicalib-cpu-fine-variety.safetensors",
    "weights/unicalib-cpu-finer-variety.safetensors",
    "weights/unicalib-cpu-finest-variety.safetensors",
    // `cpu-polish-wide` trained on for 300 steps on the HDL-64E with per-laser azimuths
    // (docs/results.md, "The fifth stage on the phased head").
    "weights/unicalib-cpu-polish-wide-phased.safetensors",
];

/// Passes of the bundled cascade: its five networks, then the last one twice more. Each
/// repeat corrects part of what the previous pass left (held-out validation, Exp2: 5 passes
/// 4.28 cm / 0.107 deg, 6: 3.92 / 0.105, 7: 3.48 / 0.105, 8: 3.35 / 0.097, 10: 3.28 / 0.100,
/// with the fifth stage of then). The fifth network, `cpu-polish-wide`, looks at the whole
/// width of the frame (1232x368 full-resolution pixels, where the others see 960x320): on
/// `datasets/val` 2.72 cm / 0.066 deg against 2.93 / 0.078 for the narrow fifth stage with its
/// last pass through the two side windows, at about 0.8-0.9 s per frame on 2 cores (2.66 /
/// 0.062 with the `-variety` second to fourth stages, the default now).
/// Repeating the first network alone does not pay, so any other cascade runs one pass per
/// network unless `--passes` says otherwise.
pub const BUNDLED_PASSES: usize = 7;

/// Test-time views of the bundled cascade: none beyond the trained windows (the fifth
/// network's already spans the width, so the side windows would be the same look). More views
/// are better still and slower: `--views flip --view-passes 1` (the last pass also mirrored),
/// 2.58 cm / 0.063 deg on `datasets/val` at 0.9 s per frame (docs/results.md).
pub const BUNDLED_VIEWS: TestViews = TestViews::Centre;
pub const BUNDLED_VIEW_PASSES: usize = 0;

/// Whether these flags choose the bundled cascade (which has its own default passes and views).
fn is_bundled_cascade(
    weights: Option<&std::path::Path>,
    refine: &[PathBuf],
    no_refine: bool,
) -> bool {
    weights.is_none() && refine.is_empty() && !no_refine
}

/// The passes a cascade chosen by these flags runs when `--passes` is not given.
fn default_passes(weights: Option<&std::path::Path>, refine: &[PathBuf], no_refine: bool) -> usize {
    if is_bundled_cascade(weights, refine, no_refine) {
        BUNDLED_PASSES
    } else {
        1
    }
}

/// `--views` and `--view-passes`: views the user names apply to every pass (`all_passes`) unless
/// `--view-passes` says how many of the last; without `--views`, the bundled cascade uses
/// [`BUNDLED_VIEWS`] and any other cascade the trained centre window.
fn test_views(
    views: Option<TestViews>,
    view_passes: Option<usize>,
    all_passes: usize,
    weights: Option<&std::path::Path>,
    refine: &[PathBuf],
    no_refine: bool,
) -> Result<(TestViews, usize)> {
    if view_passes == Some(0) {
        bail!("--view-passes must be at least 1 (--views centre looks at the trained window only)");
    }
    Ok(match views {
        Some(v) => (v, view_passes.unwrap_or(all_passes)),
        None if is_bundled_cascade(weights, refine, no_refine) => {
            (BUNDLED_VIEWS, view_passes.unwrap_or(BUNDLED_VIEW_PASSES))
        }
        None => (TestViews::Centre, 0),
    })
}

/// The passes and test-time views a cascade chosen by these flags runs (`--passes`,
/// `--views`, `--view-passes`, checked), as inference options with the other fields at their
/// defaults. One place for `eval`, `calibrate` and `selftest`.
pub fn pass_options(
    weights: Option<&std::path::Path>,
    refine: &[PathBuf],
    no_refine: bool,
    passes: Option<usize>,
    views: Option<TestViews>,
    view_passes: Option<usize>,
) -> Result<InferOptions> {
    let passes = passes.unwrap_or_else(|| default_passes(weights, refine, no_refine));
    if passes == 0 {
        bail!("--passes must be at least 1");
    }
    let networks = cascade_len(weights, refine, no_refine);
    let (views, view_passes) = test_views(
        views,
        view_passes,
        passes.max(networks),
        weights,
        refine,
        no_refine,
    )?;
    Ok(InferOptions {
        passes,
        views,
        view_passes,
        ..Default::default()
    })
}

/// `--max-correction`: a positive multiple of the first network's trained range, `inf` for no
/// check.
pub fn max_correction(k: f64) -> Result<Option<f64>> {
    match k {
        k if k == f64::INFINITY => Ok(None),
        k if k > 0.0 && k.is_finite() => Ok(Some(k)),
        _ => bail!(
            "--max-correction must be a positive multiple of the trained range (or inf), not {k}"
        ),
    }
}

/// `--no-edge-refine` / `--edge-params FILE`: the depth-edge refinement's settings, if any
/// (on by default).
pub fn edge_params(
    off: bool,
    file: Option<&std::path::Path>,
) -> Result<Option<unicalib::calib::edges::EdgeRefineParams>> {
    match file {
        Some(_) if off => bail!("--edge-params and --no-edge-refine contradict each other"),
        None if off => Ok(None),
        None => Ok(Some(Default::default())),
        Some(f) => {
            let text = std::fs::read_to_string(f)
                .with_context(|| format!("cannot read --edge-params {}", f.display()))?;
            let p: unicalib::calib::edges::EdgeRefineParams =
                toml::from_str(&text).with_context(|| format!("--edge-params {}", f.display()))?;
            p.validate()
                .with_context(|| format!("--edge-params {}", f.display()))?;
            Ok(Some(p))
        }
    }
}

/// What a table's label adds for test-time views other than the trained window.
fn views_label(o: &InferOptions) -> String {
    match (o.views, o.view_passes) {
        (TestViews::Centre, _) | (_, 0) => String::new(),
        (v, n) if n >= o.passes => format!(", views {v}"),
        (v, 1) => format!(", views {v} in the last pass"),
        (v, n) => format!(", views {v} in the last {n} passes"),
    }
}

/// Which networks run, coarse first: `--weights` (default: the bundled coarse weights) then
/// each `--refine-weights` (default, with the bundled coarse weights only: the bundled
/// refining stages; `--no-refine` runs the coarse network alone). Bundled weights are found
/// wherever the binary runs ([`unicalib::bundled`]); a bundled stage that is missing is an
/// error, not a shorter cascade.
pub fn cascade_paths(
    weights: Option<&std::path::Path>,
    refine: &[PathBuf],
    no_refine: bool,
) -> Result<Vec<PathBuf>> {
    let first = match weights {
        Some(w) => w.to_path_buf(),
        None => unicalib::bundled::locate(BUNDLED_WEIGHTS)?,
    };
    let mut out = vec![first];
    if no_refine {
        return Ok(out);
    }
    if !refine.is_empty() {
        out.extend(refine.iter().cloned());
    } else if weights.is_none() {
        for w in BUNDLED_REFINE_WEIGHTS {
            out.push(unicalib::bundled::locate(w)?);
        }
    }
    Ok(out)
}

/// How many networks [`cascade_paths`] names for these flags, without looking for files.
fn cascade_len(weights: Option<&std::path::Path>, refine: &[PathBuf], no_refine: bool) -> usize {
    1 + match (no_refine, refine.len(), weights) {
        (true, _, _) => 0,
        (false, 0, None) => BUNDLED_REFINE_WEIGHTS.len(),
        (false, n, _) => n,
    }
}

fn load_nets(
    weights: &[PathBuf],
    device: Device,
) -> Result<Vec<unicalib::net::checkpoint::LoadedNet>> {
    let nets = unicalib::net::checkpoint::load_cascade(weights, device).with_context(|| {
        format!(
            "loading the network weights {}",
            weights
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    for (w, l) in weights.iter().zip(&nets) {
        eprintln!(
            "weights {}: config {:?}, trained {} steps ({:.1} min) on {}",
            w.display(),
            l.meta.config.name,
            l.meta.step,
            l.meta.train_seconds / 60.0,
            l.meta.data
        );
    }
    Ok(nets)
}

fn cascade_name(nets: &[unicalib::net::checkpoint::LoadedNet]) -> String {
    nets.iter()
        .map(|l| l.meta.config.name.as_str())
        .collect::<Vec<_>>()
        .join(" + ")
}

/// Writes the initial / estimated / ground-truth overlay figure of one sample.
pub fn write_sample_overlay(
    seq: &std::path::Path,
    frame: u32,
    c: &unicalib::calib::oracle::FrameCalibration,
    gt: &unicalib::Se3,
    path: &std::path::Path,
) -> Result<()> {
    let f =
        unicalib::io::frame::read_frame(unicalib::io::frame::Layout::Odometry, seq, frame, None)?;
    let canvas = unicalib::overlay::overlay_panels(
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

pub fn eval_model(a: &ModelEvalArgs) -> Result<()> {
    use unicalib::net::infer::{evaluate_frames, mean_present, summarize_samples};
    let loaded = load_nets_with_depth_error(a.weights, a.device, a.camera_depth_error)?;
    let stages: Vec<_> = loaded.iter().map(|l| l.stage()).collect();
    let seqs = unicalib::dataset::sequence_folders(a.data)?;
    let mut all = vec![];
    let mut per_seq = vec![];
    let pb = bar(0, "eval {bar:30} {pos}/{len} samples {elapsed} (eta {eta})");
    for seq in &seqs {
        let layout = unicalib::io::sequence::SequenceLayout::new(seq);
        let n = unicalib::calib::eval::frame_count(&layout)?.min(a.max_frames.unwrap_or(u32::MAX));
        let frames: Vec<FrameData> = (0..n)
            .map(|i| FrameData::from_sequence(&layout, i))
            .collect::<Result<_, _>>()?;
        let metas = point_metas(&layout, &frames)?;
        let (shares, hidden_not_measured) = view_shares(&layout, &frames, &metas)?;
        if let Some(why) = hidden_not_measured {
            pb.println(format!(
                "{}: the share hidden from the camera is not measured: {why}",
                seq.display()
            ));
        }
        let frames = match a.drop_moving_points {
            true => without_moving_points(&layout, frames, &metas)?,
            false => frames,
        };
        let total = (n as usize).div_ceil(a.joint) * a.per_frame;
        pb.inc_length(total as u64);
        let list = unicalib::calib::eval::sequence_perturbations(
            &layout,
            a.protocol,
            &a.range,
            a.list_seed,
            total,
        )?;
        std::fs::create_dir_all(a.out)?;
        let name = seq
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let mut overlay_err = None;
        let mut r = evaluate_frames(
            &stages,
            &frames,
            &list,
            a.per_frame,
            a.joint,
            &a.pnp,
            &a.filter,
            a.device,
            |i, c| {
                pb.inc(1);
                if i < a.overlays {
                    if let Ok(r) = &c.result {
                        let f = (i / a.per_frame * a.joint) as u32;
                        let path = a.out.join(format!("overlay_{name}_{i:03}.png"));
                        if let Err(e) = write_sample_overlay(
                            seq,
                            f,
                            r,
                            &frames[f as usize].cam_from_lidar,
                            &path,
                        ) {
                            overlay_err = Some(e);
                        }
                    }
                }
            },
        )?;
        if let Some(e) = overlay_err {
            return Err(e.context("writing an overlay"));
        }
        for (i, s) in r.iter_mut().enumerate() {
            // A sample's frames: one, or the `joint` calibrated together.
            let first = (i / a.per_frame * a.joint).min(shares.len());
            let group = &shares[first..(first + a.joint).min(shares.len())];
            s.moving_points_in_view = mean_present(group.iter().map(|v| v.moving_points));
            s.moving_pixels = mean_present(group.iter().map(|v| v.moving_pixels));
            s.hidden_from_camera = mean_present(group.iter().map(|v| v.hidden_from_camera));
        }
        per_seq.push(summarize_samples(&name, &r));
        all.extend(r);
    }
    pb.finish_and_clear();
    let overall = summarize_samples("all", &all);
    let label = format!(
        "{} (network {}{}{}{})",
        a.protocol,
        cascade_name(&loaded),
        views_label(&a.filter),
        depth_error_label(a.camera_depth_error),
        match a.drop_moving_points {
            true => ", without the points on moving objects",
            false => "",
        }
    );
    for s in per_seq.iter().chain(std::iter::once(&overall)) {
        print!("{}", s.summary.table(&format!("{label}, {}", s.label)));
        println!(
            "  EPE {:.3} px (1px {:.1}%, 3px {:.1}%), failures {} of {}{}{}",
            s.flow.epe,
            100.0 * s.flow.px1,
            100.0 * s.flow.px3,
            s.failures,
            s.summary.count + s.failures,
            match s.stopped_early {
                0 => String::new(),
                n => format!(", {n} stopped before the last pass (the earlier estimate counts)"),
            },
            match s.edge_kept {
                0 => String::new(),
                n => format!(", {n} kept the network's estimate (too few depth edges)"),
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
    let t = &overall.mean_times;
    if a.joint > 1 {
        print!(
            "per calibration of {} frames (times add up over its frames): ",
            a.joint
        );
    } else {
        print!("per frame: ");
    }
    println!(
        "projection {:.2} ms, completion {:.2} ms, camera depth {:.2} ms, network {:.1} ms, PnP {:.2} ms, edge refinement {:.1} ms, motion compensation {:.1} ms, total {:.1} ms ({:.2} frames/s)",
        t.projection_ms, t.completion_ms, t.camera_depth_ms, t.network_ms, t.pnp_ms, t.edge_ms, t.deskew_ms, t.total_ms, a.joint as f64 * 1e3 / t.total_ms
    );
    let report = serde_json::json!({
        "data": a.data.display().to_string(),
        "weights": a.weights.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "protocol": a.protocol,
        "joint_frames": a.joint,
        "range": a.range,
        "pnp": a.pnp,
        "filter": a.filter,
        // The emulated estimator's error model of each stage (its own, or --camera-depth-error).
        "camera_depth_error": loaded.iter().map(|l| &l.meta.config.data.mono_depth).collect::<Vec<_>>(),
        "drop_moving_points": a.drop_moving_points,
        "sequences": per_seq,
        "overall": overall,
        "samples": all,
    });
    let json = a.out.join("report.json");
    unicalib::io::atomic::write_atomic(&json, serde_json::to_string_pretty(&report)?.as_bytes())?;
    let png = a.out.join("error_cdf.png");
    let errors: Vec<unicalib::calib::metrics::CalibError> =
        all.iter().filter_map(|s| s.error).collect();
    unicalib::calib::eval::plot_error_cdf(&errors, &png)?;
    type Share = fn(&unicalib::net::infer::ModelSampleResult) -> Option<f64>;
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
        if plot_errors_against(
            &all,
            share,
            &format!("{what}, % OF LIDAR POINTS IN VIEW"),
            &path,
        )? {
            wrote.push(path.display().to_string());
        }
    }
    println!(
        "wrote {} and overlays in {}",
        wrote.join(", "),
        a.out.display()
    );
    Ok(())
}

/// What a frame's view holds, from the sequence's ground truth (`None` where the data lacks
/// it, as a user's KITTI data does).
#[derive(Clone, Copy, Debug, Default)]
struct ViewShares {
    /// Of the LiDAR points in the image, those on moving objects (`velodyne_meta/`'s ids).
    moving_points: Option<f64>,
    /// Of the camera's pixels, those showing a moving object (`instance_2/`).
    moving_pixels: Option<f64>,
    /// Of the LiDAR points in the image, those the camera cannot see (ray cast in the
    /// sequence's scene: parallax, or something in between; [`unicalib::dataset::Parallax`]).
    hidden_from_camera: Option<f64>,
}

/// Each frame's per-point ground truth (`velodyne_meta/`), where the data has it: read once,
/// for the shares in view and for `--drop-moving-points`.
fn point_metas(
    layout: &unicalib::io::sequence::SequenceLayout,
    frames: &[FrameData],
) -> Result<Vec<Option<Vec<unicalib::io::point_meta::PointMeta>>>> {
    let mut out = vec![];
    for (f, frame) in frames.iter().enumerate() {
        let path = layout.velodyne_meta(f as u32);
        if !path.exists() {
            out.push(None);
            continue;
        }
        let meta = unicalib::io::point_meta::read_point_meta(&path)?;
        if meta.len() != frame.points.len() {
            bail!(
                "{} describes {} points, the scan holds {}",
                path.display(),
                meta.len(),
                frame.points.len()
            );
        }
        out.push(Some(meta));
    }
    Ok(out)
}

/// Each frame's [`ViewShares`], and why the hidden share is not measured where it is not
/// although the data has per-point ground truth (`metas`, from [`point_metas`]).
fn view_shares(
    layout: &unicalib::io::sequence::SequenceLayout,
    frames: &[FrameData],
    metas: &[Option<Vec<unicalib::io::point_meta::PointMeta>>],
) -> Result<(Vec<ViewShares>, Option<String>)> {
    use unicalib::check::{moving_pixel_fraction, moving_points_in_view};
    let mut parallax = None;
    let mut why_not = None;
    let mut out = vec![];
    for (f, (frame, meta)) in frames.iter().zip(metas).enumerate() {
        let f = f as u32;
        let mut v = ViewShares::default();
        if let Some(meta) = meta {
            let ids: Vec<u16> = meta.iter().map(|m| m.instance).collect();
            let (camera, cam_from_lidar) = (&frame.camera, &frame.cam_from_lidar);
            v.moving_points = moving_points_in_view(&frame.points, &ids, camera, cam_from_lidar);
            // The scene is loaded once per sequence, on the first frame that needs it.
            let probe = parallax.get_or_insert_with(|| unicalib::dataset::Parallax::new(layout));
            match probe {
                Ok(p) => match p.frame(f, &frame.points, meta, None) {
                    Ok(c) => v.hidden_from_camera = c.fractions().0,
                    Err(e) => why_not = Some(format!("frame {f}: {e:#}")),
                },
                Err(why) => why_not = Some(why.clone()),
            }
        }
        let mask_path = layout.instance(f);
        if mask_path.exists() {
            let (w, h, mask) = unicalib::io::images::read_u16_png(&mask_path)?;
            let (cw, ch) = (frame.camera.width, frame.camera.height);
            if (w, h) != (cw, ch) {
                bail!("{} is {w}x{h}, the image {cw}x{ch}", mask_path.display());
            }
            v.moving_pixels = Some(moving_pixel_fraction(&mask));
        }
        out.push(v);
    }
    Ok((out, why_not))
}

/// The frames without the points the ground truth puts on moving objects (`--drop-moving-points`;
/// `metas` from [`point_metas`]).
fn without_moving_points(
    layout: &unicalib::io::sequence::SequenceLayout,
    frames: Vec<FrameData>,
    metas: &[Option<Vec<unicalib::io::point_meta::PointMeta>>],
) -> Result<Vec<FrameData>> {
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
    samples: &[unicalib::net::infer::ModelSampleResult],
    share: impl Fn(&unicalib::net::infer::ModelSampleResult) -> Option<f64>,
    xlabel: &str,
    path: &Path,
) -> Result<bool> {
    use unicalib::plot::{panel, Canvas, Mark};
    let pts: Vec<(f64, &unicalib::calib::metrics::CalibError)> = (samples.iter())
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

/// `calibrate --flow model`: one frame or all, printing the estimate and writing overlays. Each
/// frame's outcome is its own (a frame the cascade cannot calibrate does not stop the others);
/// a joint calibration's one estimate is every frame's.
#[allow(clippy::too_many_arguments)]
pub fn calibrate_model(
    data: &std::path::Path,
    frames: &[u32],
    p: &unicalib::calib::perturb::Perturbation,
    weights: &[PathBuf],
    pnp: &unicalib::calib::pnp::PnpParams,
    filter: &unicalib::net::infer::InferOptions,
    camera_depth: Option<&std::path::Path>,
    joint: bool,
    device: Device,
) -> Result<Vec<Result<unicalib::calib::oracle::FrameCalibration>>> {
    use unicalib::net::data::CameraDepthSource;
    let loaded = load_nets(weights, device)?;
    let stages: Vec<_> = loaded.iter().map(|l| l.stage()).collect();
    let layout = unicalib::io::sequence::SequenceLayout::new(data);
    let report = |what: &str, c: &unicalib::net::infer::ModelCalibration| {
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
    };
    // Per frame, each frame is calibrated as it is read; only a joint calibration holds them all.
    let (mut out, mut held) = (vec![], vec![]);
    for &i in frames {
        let f =
            unicalib::io::frame::read_frame(unicalib::io::frame::Layout::Odometry, data, i, None)
                .with_context(|| format!("reading frame {i} of {}", data.display()))?;
        let gt = f
            .cam_from_lidar
            .context("the sequence's calib.txt gives no ground truth")?;
        let depth = match camera_depth {
            Some(dir) => {
                let files = unicalib::depth::camera_depth::DepthFiles {
                    dir: dir.into(),
                    extension: ["exr", "png", "npy"]
                        .into_iter()
                        .find(|e| dir.join(format!("{i:06}.{e}")).exists())
                        .with_context(|| format!("{} has no {i:06}.exr/.png/.npy", dir.display()))?
                        .into(),
                };
                use unicalib::depth::camera_depth::CameraDepth;
                CameraDepthSource::Given(files.depth(i, f.width, f.height)?)
            }
            None => {
                let path = layout.depth(i);
                if !path.exists() {
                    bail!(
                        "{} does not exist: the network needs camera depth; pass --camera-depth DIR with a monocular estimator's maps",
                        path.display()
                    );
                }
                let (w, h, d) = unicalib::io::images::read_depth_exr(&path)?;
                if (w, h) != (f.width, f.height) {
                    bail!(
                        "{}: {w}x{h}, the image is {}x{}",
                        path.display(),
                        f.width,
                        f.height
                    );
                }
                CameraDepthSource::Emulate(d)
            }
        };
        let fd = match FrameData::new(
            format!("{}/{i:06}", data.display()),
            i,
            f.points.clone(),
            &f.camera,
            gt,
            depth,
        )
        .and_then(|fd| {
            // unicalib's own sequences carry the sweep's timing and the rig's motion.
            let sweep =
                unicalib::depth::deskew::SweepMotion::from_sequence(&layout, i, fd.points.len())?;
            fd.with_sweep(sweep)
        }) {
            Ok(fd) => fd,
            // A frame that cannot be prepared (an empty scan) is that frame's failure; a joint
            // calibration needs every frame it was given.
            Err(e) if !joint => {
                out.push(Err(
                    anyhow::Error::from(e).context(format!("calibrating frame {i}"))
                ));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        if joint {
            held.push(fd);
            continue;
        }
        let c =
            unicalib::net::infer::calibrate_frame(&stages, &fd, p, pnp, filter, i as u64, device)?;
        report(&format!("frame {i}"), &c);
        out.push(c.result.with_context(|| format!("calibrating frame {i}")));
    }
    if joint {
        // One estimate for the rig, from every frame's matches: it applies to each frame.
        let all: Vec<&FrameData> = held.iter().collect();
        let seed = frames.first().copied().unwrap_or(0) as u64;
        let c =
            unicalib::net::infer::calibrate_frames(&stages, &all, p, pnp, filter, seed, device)?;
        report(&format!("{} frames together", held.len()), &c);
        let r = c
            .result
            .with_context(|| format!("calibrating {} frames together", held.len()))?;
        out = held.iter().map(|_| Ok(r.clone())).collect();
    }
    Ok(out)
}

#[derive(clap::Args)]
pub struct SelftestArgs {
    /// The scene (default: the bundled scenes/urban.gltf; no training sequence uses it:
    /// training uses other seeds).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// The first network (default: the bundled weights/unicalib-cpu-variety.safetensors).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// The networks of the later passes, in order (repeat the flag; default, with the
    /// bundled first network: the bundled refining stages in weights/).
    #[arg(long)]
    pub refine_weights: Vec<PathBuf>,
    /// Run the first network alone.
    #[arg(long)]
    pub no_refine: bool,
    #[arg(long, default_value = "out/selftest")]
    pub out: PathBuf,
    /// Frames to render (one every 0.5 s of driving).
    #[arg(long, default_value_t = 4)]
    pub frames: u32,
    /// Known perturbations per frame, from a fixed list (Exp2 range: +-10 deg, +-0.25 m).
    #[arg(long, default_value_t = 3)]
    pub per_frame: usize,
    /// PASS needs the mean translation error (mean of axes, over samples) under this, cm.
    #[arg(long, default_value_t = SELFTEST_MAX_TRANS_CM)]
    pub max_trans_cm: f64,
    /// PASS needs the mean rotation error under this, degrees.
    #[arg(long, default_value_t = SELFTEST_MAX_ROT_DEG)]
    pub max_rot_deg: f64,
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Network + PnP passes (default: 7 for the bundled cascade, its last network repeated;
    /// one per network for any other).
    #[arg(long)]
    pub passes: Option<usize>,
    /// Test-time views (centre, flip, sides, sides-flip; see `net::infer::TestViews`) in the
    /// last `--view-passes` passes. Default: the trained windows (centre) in every pass.
    #[arg(long)]
    pub views: Option<TestViews>,
    /// How many of the last passes use `--views` (default: all of them when `--views` is
    /// given).
    #[arg(long)]
    pub view_passes: Option<usize>,
    /// The estimated correction must lie within this multiple of the first network's trained
    /// range on every axis (`inf`: no check); see `net::infer::InferOptions::max_correction`.
    #[arg(long, default_value_t = unicalib::net::infer::DEFAULT_MAX_CORRECTION)]
    pub max_correction: f64,
    /// The emulated monocular estimator's error for every stage: `perfect` (ground-truth
    /// depth), `default`, or a TOML file of `MonoDepthErrorModel` fields (missing ones take the
    /// defaults). Default: each network's own training setting.
    #[arg(long)]
    pub camera_depth_error: Option<String>,
    /// Keep the network's estimate: no depth-edge refinement after the passes.
    #[arg(long)]
    pub no_edge_refine: bool,
    /// A TOML file of `calib::edges::EdgeRefineParams` fields (missing ones take the defaults).
    #[arg(long)]
    pub edge_params: Option<PathBuf>,
    /// Use the sweeps as measured: no compensation of the rig's motion during each sweep.
    #[arg(long)]
    pub no_deskew: bool,
}

/// The selftest's stated thresholds (see docs/results.md for what the bundled weights reach:
/// 0.018 deg / 0.35 cm from 5.8 deg / 13.9 cm with motion compensation and the depth-edge
/// refinement, 0.050 deg / 1.9 cm with the networks alone): rotation must be recovered to 6%
/// of Exp2's initial mean error (5 deg) and translation to 80% of it (12.5 cm), 17-29x what
/// the bundled pipeline reaches, so that a regression fails.
pub const SELFTEST_MAX_TRANS_CM: f64 = 10.0;
pub const SELFTEST_MAX_ROT_DEG: f64 = 0.3;

/// The fixed list of known perturbations of the selftest.
pub fn selftest_perturbations(n: usize) -> Vec<unicalib::calib::perturb::Perturbation> {
    unicalib::calib::perturb::PerturbRange::EXP2.test_list(0x5E1F_7E57, n)
}

/// Calibrates the rendered sequence `seq` under the fixed perturbations and prints the
/// recovered-vs-true table with PASS/FAIL. Returns whether it passed.
pub fn selftest(a: &SelftestArgs, seq: &std::path::Path) -> Result<bool> {
    use unicalib::net::infer::calibrate_frame;
    let device = parse_device(&a.device)?;
    let paths = cascade_paths(a.weights.as_deref(), &a.refine_weights, a.no_refine)?;
    let opts = pass_options(
        a.weights.as_deref(),
        &a.refine_weights,
        a.no_refine,
        a.passes,
        a.views,
        a.view_passes,
    )?;
    let opts = InferOptions {
        max_correction: max_correction(a.max_correction)?,
        edge_refine: edge_params(a.no_edge_refine, a.edge_params.as_deref())?,
        deskew: !a.no_deskew,
        ..opts
    };
    let loaded = load_nets_with_depth_error(&paths, device, a.camera_depth_error.as_deref())?;
    let stages: Vec<_> = loaded.iter().map(|l| l.stage()).collect();
    let layout = unicalib::io::sequence::SequenceLayout::new(seq);
    let n = unicalib::calib::eval::frame_count(&layout)?;
    let list = selftest_perturbations(n as usize * a.per_frame);
    let pnp = unicalib::net::infer::model_pnp_params();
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
    let fmt = |s: &unicalib::Se3| {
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
    };
    let (mut errors, mut failures, mut times) = (vec![], 0, vec![]);
    std::fs::create_dir_all(&a.out)?;
    for i in 0..n {
        let frame = FrameData::from_sequence(&layout, i)?;
        for k in 0..a.per_frame {
            let idx = i as usize * a.per_frame + k;
            let p = list[idx];
            let delta = p.to_se3();
            let init = unicalib::calib::metrics::calib_error(&delta, &unicalib::Se3::IDENTITY);
            let c = calibrate_frame(&stages, &frame, &p, &pnp, &opts, idx as u64, device)?;
            times.push(c.times);
            match &c.result {
                Ok(r) => {
                    println!(
                        "{idx:>3} {i:>5} | {} | {} | {:>8.3} {:>8.4} | {:>8.2} {:>8.3}",
                        fmt(&delta),
                        fmt(&r.correction),
                        r.error.trans_mean_cm,
                        r.error.rot_mean_deg,
                        init.trans_mean_cm,
                        init.rot_mean_deg
                    );
                    write_sample_overlay(
                        seq,
                        i,
                        r,
                        &frame.cam_from_lidar,
                        &a.out.join(format!("overlay_{idx:03}.png")),
                    )?;
                    errors.push(r.error);
                    if let Some(why) = &c.stop {
                        println!("{:>9} the cascade stopped early, {why}", "");
                    }
                    if let Some(EdgeOutcome::Kept(why)) = &c.edge {
                        println!("{:>9} kept the network's estimate: {why}", "");
                    }
                }
                Err(e) => {
                    println!("{idx:>3} {i:>5} | {} | FAILED: {e}", fmt(&delta));
                    failures += 1;
                }
            }
        }
    }
    let s = unicalib::calib::metrics::summarize(&errors);
    print!(
        "{}",
        s.table(&format!(
            "selftest (network {}, unseen scene, Exp2 range{}{})",
            cascade_name(&loaded),
            views_label(&opts),
            depth_error_label(a.camera_depth_error.as_deref())
        ))
    );
    let mean = |f: fn(&unicalib::net::infer::StageTimes) -> f64| {
        times.iter().map(f).sum::<f64>() / times.len().max(1) as f64
    };
    println!(
        "per sample: depth generation {:.1} ms, network {:.1} ms, PnP {:.1} ms, total {:.1} ms",
        mean(|t| t.projection_ms + t.completion_ms + t.camera_depth_ms),
        mean(|t| t.network_ms),
        mean(|t| t.pnp_ms),
        mean(|t| t.total_ms)
    );
    let pass = failures == 0
        && s.count > 0
        && s.trans_mean_cm < a.max_trans_cm
        && s.rot_mean_deg < a.max_rot_deg;
    println!(
        "{}: mean error {:.3} cm / {:.4} deg over {} samples, {} failures (thresholds {} cm / {} deg); overlays (initial / estimated / ground truth) in {}",
        if pass { "PASS" } else { "FAIL" },
        s.trans_mean_cm,
        s.rot_mean_deg,
        s.count,
        failures,
        a.max_trans_cm,
        a.max_rot_deg,
        a.out.display()
    );
    Ok(pass)
}

/// `bench network`: forward milliseconds of each config on one 960x320 frame (the network
/// sees it at its config's downscale), eval mode, no gradients.
pub fn bench_network(
    configs: &[String],
    weights: Option<&std::path::Path>,
    reps: usize,
    device: Device,
) -> Result<()> {
    let mut rows = vec![];
    let mut items: Vec<(Config, tch::nn::VarStore, unicalib::net::UniCalibNet)> = vec![];
    for name in configs {
        let cfg = Config::load(name)?;
        let vs = tch::nn::VarStore::new(device);
        let net = unicalib::net::UniCalibNet::new(&vs.root(), &cfg.model);
        items.push((cfg, vs, net));
    }
    if let Some(w) = weights {
        let l = load_nets(&[w.into()], device)?.remove(0);
        items.push((l.meta.config.clone(), l.vs, l.net));
    }
    for (cfg, vs, net) in &items {
        let (w, h) = (
            960 / cfg.data.downscale as i64,
            320 / cfg.data.downscale as i64,
        );
        let (w, h) = (w / 8 * 8, h / 8 * 8);
        let x = || Tensor::rand([1, 1, h, w], (tch::Kind::Float, device)) * 2.0 - 1.0;
        let input = unicalib::net::NetInput {
            lidar_dense: x(),
            lidar_sparse: x(),
            camera: x(),
        };
        let mut ms = vec![];
        for i in 0..reps + 1 {
            let t = std::time::Instant::now();
            // What inference runs: the last iteration's prediction only.
            let p = tch::no_grad(|| net.forward_last(&input, cfg.model.iters));
            // Reading a value back waits for the device to finish.
            let _ = p.flow.double_value(&[0, 0, 0, 0]);
            if i > 0 {
                ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        ms.sort_by(f64::total_cmp);
        rows.push(serde_json::json!({
            "config": cfg.name,
            "weights": if weights.is_some() && std::ptr::eq(cfg, &items.last().unwrap().0) { "loaded" } else { "random" },
            "parameters": unicalib::net::model::parameter_count(vs),
            "input": [w, h],
            "iters": cfg.model.iters,
            "device": format!("{device:?}"),
            "threads": tch::get_num_threads(),
            "forward_ms_median": ms[ms.len() / 2],
            "forward_ms_min": ms[0],
        }));
    }
    println!("{}", serde_json::to_string_pretty(&rows)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_refinement_is_on_by_default_and_its_settings_file_is_checked() {
        let dir = tempfile::tempdir().unwrap();
        let (good, bad) = (dir.path().join("good.toml"), dir.path().join("bad.toml"));
        std::fs::write(&good, "search_px = 2.5\n").unwrap();
        std::fs::write(&bad, "serch_px = 2.5\n").unwrap();
        assert_eq!(edge_params(false, None).unwrap(), Some(Default::default()));
        assert_eq!(edge_params(true, None).unwrap(), None);
        let p = edge_params(false, Some(&good)).unwrap().unwrap();
        assert_eq!((p.search_px, p.min_matches), (2.5, 30));
        let e = format!("{:#}", edge_params(false, Some(&bad)).unwrap_err());
        assert!(e.contains("serch_px"), "{e}");
        assert!(
            edge_params(true, Some(&good)).is_err(),
            "contradicting flags"
        );
        assert!(edge_params(false, Some(&dir.path().join("none.toml"))).is_err());
    }

    #[test]
    fn max_correction_is_a_positive_multiple_or_inf_for_no_check() {
        assert_eq!(max_correction(2.0).unwrap(), Some(2.0));
        assert_eq!(max_correction(f64::INFINITY).unwrap(), None);
        for bad in [0.0, -1.0, f64::NAN, f64::NEG_INFINITY] {
            let e = max_correction(bad).unwrap_err().to_string();
            assert!(e.contains("--max-correction"), "{e}");
        }
    }

    #[test]
    fn camera_depth_error_is_a_preset_or_a_strict_toml_file() {
        use unicalib::depth::camera_depth::MonoDepthErrorModel;
        assert_eq!(
            camera_depth_error("perfect").unwrap(),
            MonoDepthErrorModel::perfect()
        );
        assert_eq!(
            camera_depth_error("default").unwrap(),
            MonoDepthErrorModel::default()
        );
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("e.toml");
        std::fs::write(&f, "scale_sigma = 0.1\n").unwrap();
        let m = camera_depth_error(f.to_str().unwrap()).unwrap();
        assert_eq!(m.scale_sigma, 0.1);
        assert_eq!(
            m.noise_rel_sigma,
            MonoDepthErrorModel::default().noise_rel_sigma
        );
        std::fs::write(&f, "scale_sigmaa = 0.1\n").unwrap();
        let e = format!("{:#}", camera_depth_error(f.to_str().unwrap()).unwrap_err());
        assert!(e.contains("scale_sigmaa"), "a typo is named: {e}");
        let e = format!("{:#}", camera_depth_error("no-such-file.toml").unwrap_err());
        assert!(
            e.contains("not perfect, default or a readable TOML file"),
            "{e}"
        );
    }

    #[test]
    fn every_eighth_sequence_of_each_dataset_is_held_out() {
        let root = tempfile::tempdir().unwrap();
        let make = |name: &str, n: usize| {
            let d = root.path().join(name);
            for i in 0..n {
                std::fs::create_dir_all(d.join(format!("sequences/{i:02}/velodyne"))).unwrap();
            }
            d
        };
        let (a, b) = (make("a", 10), make("b", 3));
        let (train, val) = split_training_data(&[a.clone(), b.clone()], None).unwrap();
        let seq = |d: &PathBuf, i: usize| d.join(format!("sequences/{i:02}"));
        assert_eq!(
            val,
            vec![seq(&a, 7), seq(&b, 2)],
            "a's 8th, and b's last (under 8)"
        );
        assert_eq!(train.len(), 10 + 3 - 2);
        assert!(!train.contains(&seq(&a, 7)) && train.contains(&seq(&a, 8)));
        let (train, val) = split_training_data(&[a.clone(), b.clone()], Some(&b)).unwrap();
        assert_eq!(
            (train.len(), val.len()),
            (13, 3),
            "--val: everything trains"
        );
        assert!(split_training_data(&[root.path().join("none")], None).is_err());
    }

    #[test]
    fn the_cascade_is_the_given_weights_or_the_bundled_stages() {
        let p = |s: &str| PathBuf::from(s);
        assert_eq!(
            cascade_paths(Some(&p("a")), &[], false).unwrap(),
            vec![p("a")],
            "given weights alone: no bundled refinement behind them"
        );
        assert_eq!(
            cascade_paths(Some(&p("a")), &[p("b"), p("c")], false).unwrap(),
            vec![p("a"), p("b"), p("c")]
        );
        assert_eq!(
            cascade_paths(None, &[p("b")], false).unwrap(),
            vec![p(BUNDLED_WEIGHTS), p("b")]
        );
        assert_eq!(
            cascade_paths(None, &[p("b")], true).unwrap(),
            vec![p(BUNDLED_WEIGHTS)]
        );
        // The bundled cascade repeats its last network; any other runs one pass per network.
        assert_eq!(default_passes(None, &[], false), BUNDLED_PASSES);
        assert_eq!(default_passes(Some(&p("a")), &[], false), 1);
        assert_eq!(default_passes(None, &[p("b")], false), 1);
        assert_eq!(default_passes(None, &[], true), 1);
        // Test-time views: the bundled cascade's own in its last pass; the named ones in every
        // pass unless --view-passes says otherwise; none for any other cascade.
        assert_eq!(
            test_views(None, None, 7, None, &[], false).unwrap(),
            (BUNDLED_VIEWS, BUNDLED_VIEW_PASSES)
        );
        assert_eq!(
            test_views(Some(TestViews::Flip), None, 7, None, &[], false).unwrap(),
            (TestViews::Flip, 7)
        );
        assert_eq!(
            test_views(Some(TestViews::Flip), Some(2), 3, Some(&p("a")), &[], false).unwrap(),
            (TestViews::Flip, 2)
        );
        assert_eq!(
            test_views(None, None, 1, Some(&p("a")), &[], false).unwrap(),
            (TestViews::Centre, 0)
        );
        assert!(test_views(Some(TestViews::Sides), Some(0), 7, None, &[], false).is_err());
        let o = |views, view_passes| InferOptions {
            passes: 7,
            views,
            view_passes,
            ..Default::default()
        };
        assert_eq!(
            views_label(&o(TestViews::Sides, 1)),
            ", views sides in the last pass"
        );
        assert_eq!(
            views_label(&o(TestViews::Flip, 3)),
            ", views flip in the last 3 passes"
        );
        assert_eq!(
            views_label(&o(TestViews::SidesFlip, 7)),
            ", views sides-flip"
        );
        assert_eq!(views_label(&o(TestViews::Centre, 7)), "");
        // Without flags, every bundled stage (unit tests run in the repository root).
        let all = cascade_paths(None, &[], false).unwrap();
        assert_eq!(all[0], p(BUNDLED_WEIGHTS));
        assert_eq!(all.len(), 1 + BUNDLED_REFINE_WEIGHTS.len());
        assert!(all.iter().all(|x| x.is_file()));
        for (w, r, n) in [
            (None, vec![], false),
            (None, vec![], true),
            (None, vec![p("b")], false),
            (Some(p("a")), vec![], false),
            (Some(p("a")), vec![p("b"), p("c")], false),
        ] {
            assert_eq!(
                cascade_len(w.as_deref(), &r, n),
                cascade_paths(w.as_deref(), &r, n).unwrap().len()
            );
        }
    }
}
