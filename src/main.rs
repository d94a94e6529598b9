//! The `unicalib` command line: the commands (below), the flag groups they share parsed once
//! into the libraries' options ([`args`]), and each command in its own module ([`cmd`]). See
//! `unicalib --help`.
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

mod args;
mod cmd;
mod progress;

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
pub struct Cli {
    /// Worker threads (default: all cores).
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Render camera images, GT depth, instance masks and LiDAR sweeps of a scene to a folder.
    Render(cmd::render::RenderArgs),
    /// Draw LiDAR points, coloured by depth, on a rendered or KITTI frame's image.
    Overlay(cmd::render::OverlayArgs),
    /// Export a rendered scan as PLY or PCD (x, y, z, intensity, ring, time, instance).
    Export(cmd::render::ExportArgs),
    /// Benchmarks (JSON on stdout).
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
    /// Datasets: render many sequences from a recipe; statistics.
    #[command(subcommand)]
    Dataset(cmd::dataset::DatasetCommand),
    /// Scene tools.
    #[command(subcommand)]
    Scene(cmd::scene::SceneCommand),
    /// Camera depth tools: an emulated estimator's metrics against the ground truth.
    #[command(subcommand)]
    Depth(cmd::depth::DepthCommand),
    /// Camera tools: compare two datasets' images.
    #[command(subcommand)]
    Camera(cmd::camera::CameraCommand),
    /// LiDAR tools: compare two datasets' sweeps.
    #[command(subcommand)]
    Lidar(cmd::lidar::LidarCommand),
    /// The quick-start job: render the bundled scene and write an overlay picture.
    Demo(cmd::render::DemoArgs),
    /// Calibrate frames of a sequence from a perturbed initial extrinsic; prints the estimate
    /// and writes before/after overlays.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Run an evaluation protocol (fixed perturbation list) and print the paper's table.
    Eval(cmd::eval::EvalArgs),
    /// Confidence without ground truth: fit the model on a validation report, check it on
    /// test reports (reliability diagram, failures flagged).
    #[command(subcommand)]
    Confidence(cmd::confidence::ConfidenceCommand),
    /// The main job: render the bundled scene, apply known perturbations, recover them with
    /// the bundled network cascade (depth generation, network, PnP) and print PASS/FAIL.
    Selftest(cmd::selftest::SelftestArgs),
    /// Train one stage of the UniCalib network on rendered datasets (checkpoints, resumable).
    Train(cmd::train::TrainArgs),
    /// Train the learned camera depth (a monocular depth network) on rendered RGB and depth.
    TrainDepth(cmd::train_depth::TrainDepthArgs),
    /// Check that the native libraries (libtorch) load and run.
    Doctor,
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
    use Command as C;
    match &cli.command {
        C::Render(a) => cmd::render::run_render(a),
        C::Overlay(a) => cmd::render::run_overlay(a),
        C::Export(a) => cmd::render::run_export(a),
        C::Demo(a) => cmd::render::run_demo(a),
        C::Bench(c) => cmd::bench::run(c),
        C::Dataset(c) => cmd::dataset::run(c),
        C::Scene(c) => cmd::scene::run(c),
        C::Camera(c) => cmd::camera::run(c),
        C::Lidar(c) => cmd::lidar::run(c),
        C::Depth(c) => cmd::depth::run(c),
        C::Calibrate(a) => cmd::calibrate::run(a),
        C::Eval(a) => cmd::eval::run(a),
        C::Confidence(c) => cmd::confidence::run(c),
        C::Selftest(a) => cmd::selftest::run(a),
        C::Train(a) => cmd::train::run(a),
        C::TrainDepth(a) => cmd::train_depth::run(a),
        C::Doctor => cmd::doctor::run(),
    }
}
