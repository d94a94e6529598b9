//! The `unicalib` command line. See `unicalib --help`.
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use unicalib::config::RigConfig;
use unicalib::io::images::write_rgb_png;
use unicalib::io::sequence::{read_frame, SequenceLayout};
use unicalib::overlay::{draw_overlay, parse_perturbation, project_points};
use unicalib::render::sequence::{render_sequence, SequenceJob};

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
        /// Sequence folder (image_2/, velodyne/, calib.txt).
        #[arg(long)]
        data: PathBuf,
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
    /// Benchmarks (JSON on stdout).
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Scene tools.
    Scene {
        #[command(subcommand)]
        what: SceneCommand,
    },
    /// The quick-start job: render the bundled scene and write an overlay picture.
    Demo {
        #[arg(long, default_value = "scenes/urban.gltf")]
        scene: PathBuf,
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        #[arg(long, default_value_t = 3)]
        frames: u32,
    },
    /// Check that the native libraries (libtorch) load and run.
    Doctor,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Ray-casting throughput: camera and LiDAR Mrays/s, frames/s.
    Render {
        #[arg(long, default_value = "scenes/urban.gltf")]
        scene: PathBuf,
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 5)]
        frames: u32,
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
            render(&scene, frames, &out, &config)?;
        }
        Command::Overlay {
            data,
            frame,
            perturb,
            out,
            max_depth,
        } => {
            overlay(&data, frame, perturb.as_deref(), &out, max_depth)?;
        }
        Command::Bench {
            what:
                BenchCommand::Render {
                    scene,
                    config,
                    frames,
                },
        } => {
            let config = load_config(config.as_deref())?;
            let r = unicalib::bench::bench_render(&scene, &config, frames)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Command::Scene {
            what: SceneCommand::Generate { kind, seed, out },
        } => {
            let path = unicalib::scene::generate::generate_scene(&kind, seed, &out)?;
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
            render(&scene, frames, &out, &config)?;
            let png = out.join("overlay_000000.png");
            overlay(&out, 0, None, &png, 60.0)?;
            let bad = out.join("overlay_000000_perturbed.png");
            overlay(&out, 0, Some("2,-2,3,0.1,-0.1,0.1"), &bad, 60.0)?;
            println!("overlay with the ground-truth extrinsic: {}", png.display());
            println!(
                "overlay with a perturbed extrinsic (2 deg, 10 cm): {}",
                bad.display()
            );
        }
        Command::Doctor => {
            let v = unicalib::libtorch_check().context("running a tensor op through libtorch")?;
            println!(
                "libtorch OK (matmul check = {v}), {} threads",
                rayon::current_num_threads()
            );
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

fn load_scene(path: &Path) -> Result<unicalib::scene::Scene> {
    let scene = unicalib::scene::load_gltf(path)
        .with_context(|| format!("loading scene {}", path.display()))?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    Ok(scene)
}

fn render(scene_path: &Path, frames: u32, out: &Path, config: &RigConfig) -> Result<()> {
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
    let info = render_sequence(&job, &SequenceLayout::new(out), |_| bar.inc(1))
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
    frame: u32,
    perturb: Option<&str>,
    out: &Path,
    max_depth: f64,
) -> Result<()> {
    let delta = perturb
        .map(parse_perturbation)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let layout = SequenceLayout::new(data);
    let f = read_frame(&layout, frame)
        .with_context(|| format!("reading frame {frame} of {}", data.display()))?;
    if f.points.is_empty() {
        bail!("frame {frame} has an empty point cloud: nothing to overlay");
    }
    let ext = match delta {
        Some(d) => d * f.cam_from_lidar,
        None => f.cam_from_lidar,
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
