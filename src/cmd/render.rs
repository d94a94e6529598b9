//! `render`, `demo`, `overlay` and `export`: the simulator's sequences, and looking at them.
use crate::args::{rig_file, scene_or_bundled};
use crate::progress::{bar, note};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use unicalib_calib::overlay::{draw_overlay, parse_perturbation, project_points};
use unicalib_core::io::frame::{read_frame, Layout};
use unicalib_core::io::images::write_rgb_png;
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_sim::render::sequence::{render_sequence, SequenceJob};
use unicalib_sim::rig_file::RigFile;

#[derive(clap::Args)]
pub struct RenderArgs {
    #[arg(long)]
    scene: PathBuf,
    #[arg(long, default_value_t = 1)]
    frames: u32,
    #[arg(long)]
    out: PathBuf,
    /// Rig file (TOML: camera, LiDAR, extrinsic, trajectory, timing); default: a KITTI-like rig.
    #[arg(long)]
    rig: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct OverlayArgs {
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
    /// Draw with this extrinsic instead of the data's calibration (a calibration.json from
    /// calibrate, or any form --init-extrinsic takes).
    #[arg(long, allow_hyphen_values = true)]
    extrinsic: Option<String>,
    #[arg(long)]
    out: PathBuf,
    /// Depth mapped to the end of the colour scale, metres.
    #[arg(long, default_value_t = 60.0)]
    max_depth: f64,
}

#[derive(clap::Args)]
pub struct ExportArgs {
    /// The data: a sequence folder (`unicalib render`'s or KITTI odometry), a raw drive, an
    /// object split or the KITTI-360 root.
    #[arg(long)]
    data: PathBuf,
    /// The data's layout (default: told from its files, else odometry).
    #[arg(long, value_enum)]
    layout: Option<Layout>,
    /// KITTI-360's sequence folder name.
    #[arg(long)]
    sequence: Option<String>,
    #[arg(long, default_value_t = 0)]
    frame: u32,
    #[arg(long, value_enum)]
    format: ExportFormat,
    #[arg(long)]
    out: PathBuf,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum ExportFormat {
    Ply,
    Pcd,
}

#[derive(clap::Args)]
pub struct DemoArgs {
    /// glTF scene (default: the bundled scenes/urban.gltf, found wherever the binary runs).
    #[arg(long)]
    scene: Option<PathBuf>,
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    #[arg(long, default_value_t = 3)]
    frames: u32,
}

pub fn run_render(a: &RenderArgs) -> Result<()> {
    let rig = rig_file(a.rig.as_deref())?;
    println!(
        "{}",
        render(&a.scene, a.frames, &a.out, &rig, Stale::Refuse)?
    );
    Ok(())
}

pub fn run_overlay(a: &OverlayArgs) -> Result<()> {
    overlay(
        &a.data,
        a.layout,
        a.sequence.as_deref(),
        a.frame,
        Draw {
            perturb: a.perturb.as_deref(),
            extrinsic: a.extrinsic.as_deref(),
        },
        &a.out,
        a.max_depth,
    )
}

pub fn run_export(a: &ExportArgs) -> Result<()> {
    let layout = (a.layout.or_else(|| Layout::detect(&a.data))).unwrap_or(Layout::Odometry);
    export(
        &a.data,
        layout,
        a.sequence.as_deref(),
        a.frame,
        a.format,
        &a.out,
    )
}

pub fn run_demo(a: &DemoArgs) -> Result<()> {
    let (scene, out) = (scene_or_bundled(a.scene.clone())?, &a.out);
    println!(
        "{}",
        render(&scene, a.frames, out, &RigFile::default(), Stale::Replace)?
    );
    let png = out.join("overlay_000000.png");
    overlay(out, Layout::Odometry, None, 0, Draw::default(), &png, 60.0)?;
    let bad = out.join("overlay_000000_perturbed.png");
    let perturbed = Some("2,-2,3,0.1,-0.1,0.1");
    let draw = Draw {
        perturb: perturbed,
        extrinsic: None,
    };
    overlay(out, Layout::Odometry, None, 0, draw, &bad, 60.0)?;
    println!("overlay with the ground-truth extrinsic: {}", png.display());
    println!(
        "overlay with a perturbed extrinsic (2 deg, 10 cm): {}",
        bad.display()
    );
    Ok(())
}

pub fn load_scene(path: &Path) -> Result<unicalib_sim::scene::Scene> {
    let scene = unicalib_sim::scene::load_gltf(path)
        .with_context(|| format!("loading scene {}", path.display()))?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    Ok(scene)
}

/// What `render` does with a folder holding frames of other settings.
#[derive(Clone, Copy, PartialEq)]
pub enum Stale {
    /// An error (the user named the folder: its frames may be theirs).
    Refuse,
    /// Remove those frames and render afresh (the selftest's and demo's own folders).
    Replace,
}

/// Renders `frames` frames of a scene into `out`; what was rendered, as a line to print.
pub fn render(
    scene_path: &Path,
    frames: u32,
    out: &Path,
    rig_file: &RigFile,
    stale: Stale,
) -> Result<String> {
    if frames == 0 {
        bail!("--frames must be at least 1");
    }
    let scene = load_scene(scene_path)?;
    let rig = rig_file
        .build_rig(&scene)
        .context("building the sensor rig")?;
    let bar = bar(
        frames as u64,
        "render [{bar:30}] {pos}/{len} frames {elapsed} (eta {eta})",
    );
    let job = SequenceJob {
        scene: &scene,
        scene_name: scene_path.display().to_string(),
        rig: &rig,
        lighting: &rig_file.lighting,
        options: &rig_file.render,
        seed: rig_file.seed,
        frames,
    };
    let layout = SequenceLayout::new(out);
    if stale == Stale::Replace {
        let differ = unicalib_sim::render::sequence::stale_settings(&layout, &job)?;
        if !differ.is_empty() {
            eprintln!(
                "{}: rendering afresh ({} changed)",
                out.display(),
                differ.join(", ")
            );
            unicalib_sim::render::sequence::clear_frames(&layout)?;
        }
    }
    let info = render_sequence(&job, &layout, |f| {
        if let Some(why) = &f.repaired {
            note(&bar, format!("frame {}: rendered again ({why})", f.index));
        }
        bar.inc(1)
    })
    .with_context(|| format!("writing the sequence to {}", out.display()))?;
    bar.finish();
    let pts: usize = info.frames.iter().map(|f| f.points).sum();
    Ok(format!(
        "rendered {} frames of {} to {} ({}x{} camera, {} with {} points per sweep on average)",
        frames,
        scene_path.display(),
        out.display(),
        rig.camera.width,
        rig.camera.height,
        rig.lidar.params.name,
        pts / frames as usize
    ))
}

/// The extrinsic an overlay draws with: `extrinsic` (default: the data's calibration),
/// perturbed by `perturb`.
#[derive(Default)]
struct Draw<'a> {
    perturb: Option<&'a str>,
    extrinsic: Option<&'a str>,
}

fn overlay(
    data: &Path,
    layout: Layout,
    sequence: Option<&str>,
    frame: u32,
    Draw { perturb, extrinsic }: Draw,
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
    let base = match extrinsic {
        Some(e) => unicalib_calib::extrinsic::parse_extrinsic(e)?,
        None => f
            .cam_from_lidar
            .context("the frame has no extrinsic to draw with: pass --extrinsic")?,
    };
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

/// A frame's scan as PLY or PCD: ring, time and instance id only where the data has them
/// (unicalib's `velodyne_meta/`), else x, y, z, intensity alone.
fn export(
    data: &Path,
    layout: Layout,
    sequence: Option<&str>,
    frame: u32,
    format: ExportFormat,
    out: &Path,
) -> Result<()> {
    // The scan alone: the image and calibration are not needed to export it.
    let pts =
        unicalib_core::io::kitti::read_velodyne_bin(&layout.velodyne_path(data, frame, sequence))
            .with_context(|| format!("reading frame {frame} of {}", data.display()))?;
    let meta_path = SequenceLayout::new(data).velodyne_meta(frame);
    let meta = if layout == Layout::Odometry && meta_path.exists() {
        let m = unicalib_core::io::point_meta::read_point_meta(&meta_path)?;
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
    let points: Vec<unicalib_core::measurement::LidarPoint> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let m = meta.as_ref().map(|m| m[i]);
            unicalib_core::measurement::LidarPoint {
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
    use unicalib_core::io::export::{write_pcd, write_ply, Fields};
    let fields = match meta {
        Some(_) => Fields::WithMeta,
        None => Fields::Measured,
    };
    match format {
        ExportFormat::Ply => write_ply(out, &points, fields)?,
        ExportFormat::Pcd => write_pcd(out, &points, fields)?,
    }
    let what = match fields {
        Fields::WithMeta => "x, y, z, intensity, ring, time, instance",
        Fields::Measured => "x, y, z, intensity; the data has no ring, time or instance",
    };
    println!("wrote {} ({} points: {what})", out.display(), points.len());
    Ok(())
}
