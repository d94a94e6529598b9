//! The `unicalib` command line. See `unicalib --help`.
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use unicalib::config::RigConfig;
use unicalib::io::frame::{read_frame, Layout};
use unicalib::io::images::write_rgb_png;
use unicalib::io::sequence::SequenceLayout;
use unicalib::overlay::{draw_overlay, parse_perturbation, project_points};
use unicalib::render::sequence::{render_sequence, SequenceJob};

mod cmd_net;

// mimalloc keeps freed pages for reuse: image-sized scratch buffers (completion, rendering)
// then cost no fresh page faults on every call, as they do with glibc's mmap threshold.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "unicalib",
    version,
    about = "Targetless LiDAR-camera calibration with its own ray-cast world"
)]
struct Cli {
    /// Worker threads (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render camera images, GT depth, instance masks and LiDAR sweeps of a scene to a folder.
    Render {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long, default_value_t = 1)]
        frames: u32,
        #[arg(long)]
        out: PathBuf,
        /// Rig config (TOML); default: KITTI-like rig.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Draw LiDAR points, coloured by depth, on a rendered or KITTI frame's image.
    Overlay {
        /// Dataset folder: a sequence (odometry), a drive (raw), a split (object) or the
        /// KITTI-360 root.
        #[arg(long)]
        data: PathBuf,
        #[arg(long, value_enum, default_value = "odometry")]
        layout: Layout,
        /// KITTI-360 sequence name (2013_05_28_drive_NNNN_sync).
        #[arg(long)]
        sequence: Option<String>,
        #[arg(long, default_value_t = 0)]
        frame: u32,
        /// Perturb the extrinsic: "roll,pitch,yaw,x,y,z" in degrees and metres, applied in the
        /// camera frame (cam_from_lidar' = delta * cam_from_lidar).
        #[arg(long, allow_hyphen_values = true)]
        perturb: Option<String>,
        #[arg(long)]
        out: PathBuf,
        /// Depth mapped to the end of the colour scale, metres.
        #[arg(long, default_value_t = 60.0)]
        max_depth: f64,
    },
    /// Export a rendered scan as PLY or PCD (x, y, z, intensity, ring, time, instance).
    Export {
        /// Sequence folder written by `unicalib render`.
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value_t = 0)]
        frame: u32,
        #[arg(long, value_enum)]
        format: ExportFormat,
        #[arg(long)]
        out: PathBuf,
    },
    /// Benchmarks (JSON on stdout).
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Datasets: render many sequences from a recipe; statistics.
    Dataset {
        #[command(subcommand)]
        what: DatasetCommand,
    },
    /// Scene tools.
    Scene {
        #[command(subcommand)]
        what: SceneCommand,
    },
    /// The quick-start job: render the bundled scene and write an overlay picture.
    Demo {
        /// glTF scene (default: the bundled scenes/urban.gltf, found wherever the binary runs).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        #[arg(long, default_value_t = 3)]
        frames: u32,
    },
    /// Calibrate frames of a sequence from a perturbed initial extrinsic; prints the estimate
    /// and writes before/after overlays.
    Calibrate(CalibrateArgs),
    /// Run an evaluation protocol (fixed perturbation list) and print the paper's table.
    Eval(EvalArgs),
    /// The main job: render the bundled scene, apply known perturbations, recover them with
    /// the bundled network weights (depth generation, network, PnP) and print PASS/FAIL.
    Selftest(cmd_net::SelftestArgs),
    /// Train the UniCalib network on rendered datasets (checkpoints, resumable).
    Train(cmd_net::TrainArgs),
    /// Check that the native libraries (libtorch) load and run.
    Doctor,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum ExportFormat {
    Ply,
    Pcd,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Network forward milliseconds per 960x320 frame for each config (random weights).
    Network {
        #[arg(long, value_delimiter = ',', default_value = "cpu,paper")]
        configs: Vec<String>,
        /// Also time these trained weights.
        #[arg(long)]
        weights: Option<PathBuf>,
        #[arg(long, default_value_t = 5)]
        reps: usize,
        /// cpu or cuda.
        #[arg(long, default_value = "cpu")]
        device: String,
    },
    /// Per-stage pipeline milliseconds (projection, completion, PnP) at 960x320 and 1241x376,
    /// one thread, with completion accuracy against GT depth.
    Pipeline {
        /// glTF scene (default: the bundled scenes/urban.gltf, found wherever the binary runs).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 20)]
        reps: usize,
    },
    /// Camera depth on the GPU path (wgpu) against the CPU renderer: ms, Mrays/s, agreement
    /// (needs a build with `--features gpu`).
    Gpu(RenderBenchArgs),
    /// Ray-casting throughput: camera and LiDAR Mrays/s, frames/s.
    Render(RenderBenchArgs),
}

/// The frames both rendering benchmarks time.
#[derive(clap::Args)]
struct RenderBenchArgs {
    /// glTF scene (default: the bundled scenes/urban.gltf, found wherever the binary runs).
    #[arg(long)]
    scene: Option<PathBuf>,
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value_t = 5)]
    frames: u32,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum FlowSource {
    /// Ground-truth flow (optionally with --noise-px and --outliers): everything but the network.
    Oracle,
    /// The UniCalib network (--weights).
    Model,
}

#[derive(clap::Args)]
struct FlowArgs {
    /// Where the flow comes from (default: model if --weights is given, else oracle).
    #[arg(long, value_enum)]
    flow: Option<FlowSource>,
    /// Gaussian noise added to oracle flow, pixels (1 sigma per component).
    #[arg(long, default_value_t = 0.0)]
    noise_px: f64,
    /// Fraction of oracle correspondences replaced by outliers (+-30 px).
    #[arg(long, default_value_t = 0.0)]
    outliers: f64,
    /// RANSAC inlier threshold, pixels (default: 3 with oracle flow; with the network, its
    /// own default at the network's resolution, see net::infer::model_pnp_params).
    #[arg(long)]
    threshold_px: Option<f64>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Network weights for --flow model (default: the bundled weights/unicalib-cpu-variety.safetensors).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// The networks of the later passes, which refine the first one's estimate, in order
    /// (repeat the flag; default, with the bundled first network: the bundled refining
    /// stages in weights/).
    #[arg(long)]
    refine_weights: Vec<PathBuf>,
    /// Run the first network alone, without the refining second network.
    #[arg(long)]
    no_refine: bool,
    /// Drop matches whose predicted alpha is above this, in every pass (1 keeps all). Alpha
    /// is the paper's outlier probability (with the mixture loss, the weight of the wide
    /// component). Only the `-mix` stages learnt it: the bundled first four stages predate
    /// the fix that made it trainable and give 0.55-0.95 everywhere, so lower values there
    /// drop nearly every match.
    #[arg(long, default_value_t = 1.0)]
    max_alpha: f64,
    /// Do not weight matches by the predicted variance in the refinement.
    #[arg(long)]
    no_variance_weights: bool,
    /// Network + PnP passes (each re-projects with the previous estimate; at least one per
    /// network of the cascade, later passes repeat the last network). Default: 7 for the
    /// bundled cascade (its fifth network three times), one per network for any other.
    #[arg(long)]
    passes: Option<usize>,
    /// Test-time views (centre, flip, sides, sides-flip; see net::infer::TestViews) in the
    /// last --view-passes passes. Default: the trained windows (centre) in every pass.
    #[arg(long)]
    views: Option<unicalib::net::infer::TestViews>,
    /// How many of the last passes use --views (default: all of them when --views is given).
    #[arg(long)]
    view_passes: Option<usize>,
    /// Update iterations per network pass (default: each network's configured count).
    #[arg(long)]
    iters: Option<usize>,
    /// The estimated correction must lie within this multiple of the range the first network
    /// was trained on (the range the initial error is assumed to lie in), on every axis, or
    /// the sample is a failure instead of a wild estimate (`inf`: no check).
    #[arg(long, default_value_t = unicalib::net::infer::DEFAULT_MAX_CORRECTION)]
    max_correction: f64,
    /// Keep the network's estimate: no depth-edge refinement after the passes (by default the
    /// estimate is refined by matching LiDAR range boundaries to the camera depth's edges at
    /// full resolution, see calib::edges).
    #[arg(long)]
    no_edge_refine: bool,
    /// A TOML file of calib::edges::EdgeRefineParams fields for the depth-edge refinement
    /// (missing ones take the defaults).
    #[arg(long)]
    edge_params: Option<PathBuf>,
    /// Use the sweeps as measured: no compensation of the rig's motion during each sweep (by
    /// default, where a sequence has per-point times and poses, each pass moves the points to
    /// the camera's exposure under its estimate, see depth::deskew).
    #[arg(long)]
    no_deskew: bool,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    device: String,
}

impl FlowArgs {
    fn source(&self) -> FlowSource {
        self.flow.unwrap_or(
            if self.weights.is_some() || !self.refine_weights.is_empty() {
                FlowSource::Model
            } else {
                FlowSource::Oracle
            },
        )
    }
    /// The cascade of networks, coarse first.
    fn weights(&self) -> Result<Vec<PathBuf>> {
        cmd_net::cascade_paths(
            self.weights.as_deref(),
            &self.refine_weights,
            self.no_refine,
        )
    }
    fn filter(&self) -> Result<unicalib::net::infer::InferOptions> {
        if !(0.0..=1.0).contains(&self.max_alpha) {
            bail!("--max-alpha must be in [0, 1]");
        }
        if self.iters == Some(0) {
            bail!("--iters must be at least 1");
        }
        let passes = cmd_net::pass_options(
            self.weights.as_deref(),
            &self.refine_weights,
            self.no_refine,
            self.passes,
            self.views,
            self.view_passes,
        )?;
        Ok(unicalib::net::infer::InferOptions {
            max_alpha: self.max_alpha,
            variance_weights: !self.no_variance_weights,
            iters: self.iters,
            max_correction: cmd_net::max_correction(self.max_correction)?,
            edge_refine: cmd_net::edge_params(self.no_edge_refine, self.edge_params.as_deref())?,
            deskew: !self.no_deskew,
            ..passes
        })
    }
    fn noise(&self) -> Result<unicalib::calib::oracle::OracleNoise> {
        if !(0.0..=1.0).contains(&self.outliers) || self.noise_px.is_nan() || self.noise_px < 0.0 {
            bail!("--outliers must be in [0, 1] and --noise-px non-negative");
        }
        Ok(unicalib::calib::oracle::OracleNoise {
            noise_px: self.noise_px,
            outlier_fraction: self.outliers,
            outlier_px: 30.0,
            seed: self.seed,
        })
    }
    fn pnp(&self) -> Result<unicalib::calib::pnp::PnpParams> {
        let base = match self.source() {
            FlowSource::Model => unicalib::net::infer::model_pnp_params(),
            FlowSource::Oracle => unicalib::calib::pnp::PnpParams::default(),
        };
        let p = unicalib::calib::pnp::PnpParams {
            threshold_px: self.threshold_px.unwrap_or(base.threshold_px),
            seed: self.seed,
            ..base
        };
        // Checked here too, so that an evaluation fails at once instead of in every sample.
        p.validate().context("--threshold-px")?;
        Ok(p)
    }
}

#[derive(clap::Args)]
struct CalibrateArgs {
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

#[derive(clap::Args)]
struct EvalArgs {
    #[arg(long)]
    data: PathBuf,
    /// exp1 (5 deg, 0.10 m), exp2 (10 deg, 0.25 m), or custom (--rot-deg, --trans-m).
    #[arg(long, default_value = "exp2")]
    protocol: String,
    #[arg(long)]
    rot_deg: Option<f64>,
    #[arg(long)]
    trans_m: Option<f64>,
    /// Perturbations per frame.
    #[arg(long, default_value_t = 4)]
    per_frame: usize,
    #[arg(long)]
    max_frames: Option<u32>,
    /// Calibrate this many consecutive frames together (one PnP over all their matches per
    /// pass; --flow model). 1 is the paper's per-frame protocol.
    #[arg(long, default_value_t = 1)]
    joint_frames: usize,
    /// With --flow model, the emulated monocular estimator's error for every network:
    /// `perfect` (ground-truth depth), `default`, or a TOML file of its fields (see
    /// depth::camera_depth::MonoDepthErrorModel; missing fields take the defaults). Default:
    /// each network's own training setting. Stress-tests how the calibration depends on the
    /// camera depth's quality.
    #[arg(long)]
    camera_depth_error: Option<String>,
    /// With --flow model, a diagnostic: leave out the LiDAR points that the ground truth
    /// (velodyne_meta/) puts on moving objects, as a perfect segmenter of moving objects
    /// would. Against a run without it, this tells how much of the error moving objects cause
    /// through their points, and how much through what they hide.
    #[arg(long)]
    drop_moving_points: bool,
    #[command(flatten)]
    flow: FlowArgs,
    /// Folder for report.json and error_cdf.png.
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Render the recipe's sequences (KITTI odometry layout + ground truth). Resumable: finished
    /// frames are skipped. With --shard i/n, renders only sequences i, i+n, i+2n, ...
    Make {
        #[arg(long)]
        recipe: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value = "0/1")]
        shard: unicalib::dataset::Shard,
    },
    /// Points per sweep, rings, range histogram, dynamic fractions and camera/LiDAR
    /// consistency of a dataset or sequence folder.
    Stats {
        dir: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum SceneCommand {
    /// Write a procedural scene as glTF 2.0 (.gltf + .bin + textures).
    Generate {
        #[arg(long, default_value = "urban")]
        kind: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// Moving vehicles per 100 m of lane (any value replaces the curated urban traffic).
        #[arg(long)]
        traffic_density: Option<f32>,
        /// Crossing pedestrians (not on the highway).
        #[arg(long)]
        pedestrians: Option<u32>,
        /// Ego cruising speed, m/s.
        #[arg(long)]
        ego_speed: Option<f32>,
    },
    /// Print what a glTF scene holds (triangles, dynamic objects, warnings).
    Info {
        #[arg(long)]
        scene: PathBuf,
    },
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        for cause in e.chain().skip(1) {
            eprintln!("  caused by: {cause}");
        }
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting up the thread pool")?;
    }
    match cli.command {
        Command::Render {
            scene,
            frames,
            out,
            config,
        } => {
            let config = load_config(config.as_deref())?;
            render(&scene, frames, &out, &config, Stale::Refuse)?;
        }
        Command::Overlay {
            data,
            layout,
            sequence,
            frame,
            perturb,
            out,
            max_depth,
        } => {
            overlay(
                &data,
                layout,
                sequence.as_deref(),
                frame,
                perturb.as_deref(),
                &out,
                max_depth,
            )?;
        }
        Command::Bench {
            what:
                BenchCommand::Network {
                    configs,
                    weights,
                    reps,
                    device,
                },
        } => cmd_net::bench_network(
            &configs,
            weights.as_deref(),
            reps.max(1),
            cmd_net::parse_device(&device)?,
        )?,
        #[cfg(feature = "gpu")]
        Command::Bench {
            what: BenchCommand::Gpu(a),
        } => {
            let config = load_config(a.config.as_deref())?;
            let r = unicalib::bench::bench_gpu(&scene_or_bundled(a.scene)?, &config, a.frames)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        #[cfg(not(feature = "gpu"))]
        Command::Bench {
            what: BenchCommand::Gpu(_),
        } => bail!(
            "this binary was built without the GPU path: `cargo run --release --features gpu -- bench gpu`"
        ),
        Command::Bench {
            what: BenchCommand::Pipeline { scene, reps },
        } => {
            let r = unicalib::bench::bench_pipeline(&scene_or_bundled(scene)?, reps)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Command::Bench {
            what: BenchCommand::Render(a),
        } => {
            let config = load_config(a.config.as_deref())?;
            let r = unicalib::bench::bench_render(&scene_or_bundled(a.scene)?, &config, a.frames)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Command::Scene {
            what:
                SceneCommand::Generate {
                    kind,
                    seed,
                    out,
                    traffic_density,
                    pedestrians,
                    ego_speed,
                },
        } => {
            let mut params = unicalib::scene::generate::kinds::WorldParams::for_kind(&kind);
            if let Some(d) = traffic_density {
                params.traffic_density = d;
            }
            if let Some(p) = pedestrians {
                params.pedestrians = p;
            }
            if let Some(v) = ego_speed {
                params.ego_speed = v;
            }
            let path = unicalib::scene::generate::generate_scene_with(&kind, seed, &out, &params)?;
            let scene =
                unicalib::scene::load_gltf(&path).context("re-loading the generated scene")?;
            println!(
                "wrote {} ({} static + {} dynamic triangles, {} moving objects)",
                path.display(),
                scene.static_triangle_count(),
                scene.dynamic_triangle_count(),
                scene.instances.len()
            );
        }
        Command::Scene {
            what: SceneCommand::Info { scene },
        } => {
            let s = load_scene(&scene)?;
            println!("scene: {}", scene.display());
            println!("static triangles: {}", s.static_triangle_count());
            println!("dynamic triangles: {}", s.dynamic_triangle_count());
            println!("animation length: {:.2} s", s.duration);
            println!("moving objects:");
            for i in &s.instances {
                println!("  {:>3} {}", i.id, i.name);
            }
        }
        Command::Demo { scene, out, frames } => {
            let config = RigConfig::default();
            render(&scene_or_bundled(scene)?, frames, &out, &config, Stale::Replace)?;
            let png = out.join("overlay_000000.png");
            overlay(&out, Layout::Odometry, None, 0, None, &png, 60.0)?;
            let bad = out.join("overlay_000000_perturbed.png");
            overlay(
                &out,
                Layout::Odometry,
                None,
                0,
                Some("2,-2,3,0.1,-0.1,0.1"),
                &bad,
                60.0,
            )?;
            println!("overlay with the ground-truth extrinsic: {}", png.display());
            println!(
                "overlay with a perturbed extrinsic (2 deg, 10 cm): {}",
                bad.display()
            );
        }
        Command::Export {
            data,
            frame,
            format,
            out,
        } => export(&data, frame, format, &out)?,
        Command::Dataset {
            what: DatasetCommand::Make { recipe, out, shard },
        } => {
            let r = unicalib::dataset::Recipe::load(&recipe)?;
            let bar = ProgressBar::new(0);
            bar.set_style(
                ProgressStyle::with_template(
                    "dataset [{bar:30}] {pos}/{len} frames {elapsed} (eta {eta})",
                )
                .unwrap()
                .progress_chars("=> "),
            );
            let t = std::time::Instant::now();
            let m = unicalib::dataset::make_dataset(&r, &out, shard, |d, n| {
                bar.set_length(n);
                bar.set_position(d);
            })?;
            bar.finish();
            let mine = m
                .sequences
                .iter()
                .filter(|e| e.index % shard.count == shard.index);
            let frames: u32 = mine.map(|e| e.frames).sum();
            println!(
                "dataset {}: {} sequences ({} in shard {}/{}), {frames} frames in {:.1} s, in {}",
                r.name,
                m.sequences.len(),
                m.sequences
                    .iter()
                    .filter(|e| e.index % shard.count == shard.index)
                    .count(),
                shard.index,
                shard.count,
                t.elapsed().as_secs_f64(),
                out.display()
            );
        }
        Command::Dataset {
            what: DatasetCommand::Stats { dir, json },
        } => {
            let mut all = vec![];
            for f in unicalib::dataset::sequence_folders(&dir)? {
                all.push(unicalib::dataset::sequence_stats(&f)?);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&all)?);
            } else {
                println!("| sequence | frames | points/sweep (mean, min-max) | rings | dynamic points | dynamic pixels | in-view points hidden from camera | pixels hidden from LiDAR | agree | edge | disagree |");
                println!("|---|---|---|---|---|---|---|---|---|---|---|");
                for s in &all {
                    println!(
                        "| {} | {} | {:.0} ({}-{}) | {} | {:.2}% | {:.2}% | {} | {} | {:.2}% | {:.2}% | {:.2}% |",
                        s.folder, s.frames, s.points_per_sweep_mean, s.points_per_sweep_min, s.points_per_sweep_max, s.rings,
                        100.0 * s.dynamic_point_fraction, 100.0 * s.dynamic_pixel_fraction,
                        s.hidden_from_camera_fraction.map_or("n/a".to_string(), |h| format!("{:.2}%", 100.0 * h)),
                        s.hidden_from_lidar_fraction.map_or("n/a".to_string(), |h| format!("{:.2}%", 100.0 * h)),
                        100.0 * s.consistency_agree, 100.0 * s.consistency_edge, 100.0 * s.consistency_disagree
                    );
                }
                for s in &all {
                    if let Some(why) = &s.hidden_not_measured {
                        println!("{}: hidden fractions not measured: {why}", s.folder);
                    }
                }
                println!("range histogram (returns per 10 m bin, last bin > 100 m):");
                for s in &all {
                    println!("  {}: {:?}", s.folder, s.range_histogram);
                }
            }
        }
        Command::Calibrate(a) => calibrate(&a)?,
        Command::Eval(a) => eval(&a)?,
        Command::Train(a) => cmd_net::train_cmd(&a)?,
        Command::Selftest(a) => {
            if a.per_frame == 0 {
                bail!("--per-frame must be at least 1");
            }
            let seq = a.out.join("sequence");
            let config = RigConfig {
                timing: unicalib::config::TimingConfig {
                    frame_rate: Some(2.0),
                    ..Default::default()
                },
                ..Default::default()
            };
            render(
                &scene_or_bundled(a.scene.clone())?,
                a.frames,
                &seq,
                &config,
                Stale::Replace,
            )?;
            if !cmd_net::selftest(&a, &seq)? {
                std::process::exit(1);
            }
        }
        Command::Doctor => {
            let v = unicalib::libtorch_check().context("running a tensor op through libtorch")?;
            println!(
                "libtorch OK (matmul check = {v}), {} threads",
                rayon::current_num_threads()
            );
            match unicalib::libtorch_has_cuda_library() {
                false => println!("CUDA: not in this build (CPU-only libtorch; `make build-cuda` builds one with it)"),
                true => println!(
                    "CUDA: in this build; {} device(s) visible, cuDNN {}",
                    tch::Cuda::device_count(),
                    if tch::Cuda::cudnn_is_available() { "available" } else { "not available" }
                ),
            }
        }
    }
    Ok(())
}

fn load_config(path: Option<&Path>) -> Result<RigConfig> {
    match path {
        Some(p) => RigConfig::load(p),
        None => Ok(RigConfig::default()),
    }
}

/// `--scene`, or the bundled scene where none is given.
fn scene_or_bundled(scene: Option<PathBuf>) -> Result<PathBuf> {
    match scene {
        Some(s) => Ok(s),
        None => Ok(unicalib::bundled::scene()?),
    }
}

fn load_scene(path: &Path) -> Result<unicalib::scene::Scene> {
    let scene = unicalib::scene::load_gltf(path)
        .with_context(|| format!("loading scene {}", path.display()))?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    Ok(scene)
}

/// What `render` does with a folder holding frames of other settings.
#[derive(Clone, Copy, PartialEq)]
enum Stale {
    /// An error (the user named the folder: its frames may be theirs).
    Refuse,
    /// Remove those frames and render afresh (the selftest's and demo's own folders).
    Replace,
}

fn render(
    scene_path: &Path,
    frames: u32,
    out: &Path,
    config: &RigConfig,
    stale: Stale,
) -> Result<()> {
    if frames == 0 {
        bail!("--frames must be at least 1");
    }
    let scene = load_scene(scene_path)?;
    let rig = config
        .build_rig(&scene)
        .context("building the sensor rig")?;
    let bar = ProgressBar::new(frames as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} frames {elapsed} (eta {eta})",
        )
        .unwrap()
        .progress_chars("=> "),
    );
    bar.set_prefix("render");
    let job = SequenceJob {
        scene: &scene,
        scene_name: scene_path.display().to_string(),
        rig: &rig,
        lighting: &config.lighting,
        options: &config.render,
        seed: config.seed,
        frames,
    };
    let layout = SequenceLayout::new(out);
    if stale == Stale::Replace {
        let differ = unicalib::render::sequence::stale_settings(&layout, &job)?;
        if !differ.is_empty() {
            eprintln!(
                "{}: rendering afresh ({} changed)",
                out.display(),
                differ.join(", ")
            );
            unicalib::render::sequence::clear_frames(&layout)?;
        }
    }
    let info = render_sequence(&job, &layout, |_| bar.inc(1))
        .with_context(|| format!("writing the sequence to {}", out.display()))?;
    bar.finish();
    let pts: usize = info.frames.iter().map(|f| f.points).sum();
    println!(
        "rendered {} frames of {} to {} ({}x{} camera, {} with {} points per sweep on average)",
        frames,
        scene_path.display(),
        out.display(),
        rig.camera.width,
        rig.camera.height,
        rig.lidar.params.name,
        pts / frames as usize
    );
    Ok(())
}

fn overlay(
    data: &Path,
    layout: Layout,
    sequence: Option<&str>,
    frame: u32,
    perturb: Option<&str>,
    out: &Path,
    max_depth: f64,
) -> Result<()> {
    if !(max_depth > 0.0 && max_depth.is_finite()) {
        bail!("--max-depth must be a positive number of metres, not {max_depth}");
    }
    let delta = perturb
        .map(parse_perturbation)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let f = read_frame(layout, data, frame, sequence)
        .with_context(|| format!("reading frame {frame} of {}", data.display()))?;
    if f.points.is_empty() {
        bail!("frame {frame} has an empty point cloud: nothing to overlay");
    }
    let base = f
        .cam_from_lidar
        .context("the frame has no extrinsic to draw with")?;
    let ext = match delta {
        Some(d) => d * base,
        None => base,
    };
    let proj = project_points(&f.points, &f.camera, &ext);
    let mut rgb = f.rgb.clone();
    draw_overlay(&mut rgb, f.width, f.height, &proj, max_depth, 1);
    write_rgb_png(out, f.width, f.height, &rgb)?;
    println!(
        "{}: {} of {} points in view",
        out.display(),
        proj.len(),
        f.points.len()
    );
    Ok(())
}

fn calibrate(a: &CalibrateArgs) -> Result<()> {
    use unicalib::calib::oracle::calibrate_with_oracle;
    let delta = parse_perturbation(&a.init).map_err(anyhow::Error::msg)?;
    let (roll, pitch, yaw) = delta.euler_xyz();
    let p = unicalib::calib::perturb::Perturbation {
        roll_deg: roll.to_degrees(),
        pitch_deg: pitch.to_degrees(),
        yaw_deg: yaw.to_degrees(),
        x_m: delta.translation.x,
        y_m: delta.translation.y,
        z_m: delta.translation.z,
    };
    let layout = SequenceLayout::new(&a.data);
    let frames: Vec<u32> = if a.all {
        (0..unicalib::calib::eval::frame_count(&layout)?).collect()
    } else {
        vec![a.frame]
    };
    if a.joint && !(a.all && matches!(a.flow.source(), FlowSource::Model)) {
        bail!("--joint needs --all and --flow model");
    }
    let (noise, pnp) = (a.flow.noise()?, a.flow.pnp()?);
    let mut from_model = match a.flow.source() {
        FlowSource::Model => Some(
            cmd_net::calibrate_model(
                &a.data,
                &frames,
                &p,
                &a.flow.weights()?,
                &pnp,
                &a.flow.filter()?,
                a.camera_depth.as_deref(),
                a.joint,
                cmd_net::parse_device(&a.flow.device)?,
            )?
            .into_iter(),
        ),
        FlowSource::Oracle => None,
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
        let e = &r.error;
        let m = r.cam_from_lidar.to_row_major_3x4();
        let q = r.cam_from_lidar.rotation;
        let t = r.cam_from_lidar.translation;
        println!(
            "frame {i}: {} correspondences, {} inliers",
            r.correspondences, r.inliers
        );
        println!("  estimated cam_from_lidar (3x4, row-major):");
        for row in m.chunks(4) {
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
            let path = a.out.join(format!("{i:06}_{name}.png"));
            write_rgb_png(&path, f.width, f.height, &rgb)?;
            println!("  overlay {name}: {}", path.display());
        }
        errors.push(r.error);
    }
    if frames.len() > 1 {
        if errors.is_empty() {
            bail!("none of the {} frames could be calibrated", frames.len());
        }
        print!(
            "{}",
            unicalib::calib::metrics::summarize(&errors).table("calibrate")
        );
        println!(
            "failures {} of {}",
            frames.len() - errors.len(),
            frames.len()
        );
    }
    Ok(())
}

fn eval(a: &EvalArgs) -> Result<()> {
    use unicalib::calib::eval::{evaluate_oracle, plot_errors, EvalConfig};
    use unicalib::calib::perturb::PerturbRange;
    let range = match (a.protocol.as_str(), a.rot_deg, a.trans_m) {
        ("custom", Some(r), Some(t)) => {
            if !((0.0..=180.0).contains(&r) && (0.0..=1e3).contains(&t)) {
                bail!("--rot-deg must be in [0, 180] and --trans-m in [0, 1000], not {r} and {t}");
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
    };
    if a.per_frame == 0 {
        bail!("--per-frame must be at least 1");
    }
    if a.joint_frames == 0 {
        bail!("--joint-frames must be at least 1");
    }
    let list_seed = 0x5EED_0000 + a.protocol.len() as u64;
    if a.joint_frames > 1 && !matches!(a.flow.source(), FlowSource::Model) {
        bail!("--joint-frames needs --flow model");
    }
    if a.drop_moving_points && !matches!(a.flow.source(), FlowSource::Model) {
        bail!("--drop-moving-points needs --flow model");
    }
    if a.camera_depth_error.is_some() && !matches!(a.flow.source(), FlowSource::Model) {
        bail!("--camera-depth-error needs --flow model (the oracle uses no camera depth)");
    }
    if let FlowSource::Model = a.flow.source() {
        return cmd_net::eval_model(&cmd_net::ModelEvalArgs {
            data: &a.data,
            protocol: &a.protocol,
            range,
            per_frame: a.per_frame,
            joint: a.joint_frames,
            max_frames: a.max_frames,
            weights: &a.flow.weights()?,
            pnp: a.flow.pnp()?,
            filter: a.flow.filter()?,
            device: cmd_net::parse_device(&a.flow.device)?,
            out: &a.out,
            list_seed,
            overlays: 2,
            camera_depth_error: a.camera_depth_error.as_deref(),
            drop_moving_points: a.drop_moving_points,
        });
    }
    let cfg = EvalConfig {
        protocol: a.protocol.clone(),
        range,
        per_frame: a.per_frame,
        max_frames: a.max_frames,
        noise: a.flow.noise()?,
        pnp: a.flow.pnp()?,
        list_seed,
    };
    let layout = SequenceLayout::new(&a.data);
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("eval [{bar:30}] {pos}/{len} samples {elapsed}")
            .unwrap()
            .progress_chars("=> "),
    );
    let report = evaluate_oracle(&layout, &cfg, |i, n| {
        bar.set_length(n as u64);
        bar.set_position(i as u64);
    })?;
    bar.finish_and_clear();
    let label = format!("{} ({:?} flow)", a.protocol, a.flow.source());
    println!("{}", report.flow);
    print!("{}", report.summary.table(&label));
    println!(
        "failures: {} of {}; {:.2} ms per sample",
        report.failures,
        report.samples.len(),
        report.mean_ms_per_sample
    );
    let json = a.out.join("report.json");
    unicalib::io::atomic::write_atomic(&json, serde_json::to_string_pretty(&report)?.as_bytes())?;
    let png = a.out.join("error_cdf.png");
    plot_errors(&report, &png)?;
    println!("wrote {} and {}", json.display(), png.display());
    Ok(())
}

fn export(data: &Path, frame: u32, format: ExportFormat, out: &Path) -> Result<()> {
    let layout = SequenceLayout::new(data);
    let pts = unicalib::io::kitti::read_velodyne_bin(&layout.velodyne(frame))?;
    let meta_path = layout.velodyne_meta(frame);
    let meta = if meta_path.exists() {
        let m = unicalib::io::point_meta::read_point_meta(&meta_path)?;
        if m.len() != pts.len() {
            bail!(
                "{}: {} records for {} points",
                meta_path.display(),
                m.len(),
                pts.len()
            );
        }
        Some(m)
    } else {
        None
    };
    let points: Vec<unicalib::render::LidarPoint> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let m = meta.as_ref().map(|m| m[i]);
            unicalib::render::LidarPoint {
                x: p[0],
                y: p[1],
                z: p[2],
                intensity: p[3],
                ring: m.map_or(0, |m| m.ring),
                time: m.map_or(0.0, |m| m.time),
                instance: m.map_or(0, |m| m.instance),
            }
        })
        .collect();
    match format {
        ExportFormat::Ply => unicalib::io::export::write_ply(out, &points)?,
        ExportFormat::Pcd => unicalib::io::export::write_pcd(out, &points)?,
    }
    println!("wrote {} ({} points)", out.display(), points.len());
    Ok(())
}
