//! `bench`: the renderer, the classical pipeline, the GPU path and the network, as JSON.
use crate::args::{parse_device, rig_file, scene_or_bundled, CascadeArgs, RefineArgs};
use crate::cmd::networks::{cascade_name, guided_for, load_nets, Networks};
use crate::cmd::render::{render, Stale};
use crate::cmd::selftest::selftest_perturbations;
use anyhow::{bail, Result};
use clap::Subcommand;
use std::path::PathBuf;
use tch::{Device, Tensor};
use unicalib_calib::frame::CalibFrame;
use unicalib_calib::pipeline::StageTimes;
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_net::infer::calibrate_frame;
use unicalib_net::StageConfig;

#[derive(Subcommand)]
pub enum BenchCommand {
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
    /// The whole calibration per frame, stage by stage (projection, completion, camera depth,
    /// network, PnP, edge step, motion compensation), with the default cascade (or the
    /// cascade flags') on the bundled scene's frames as the selftest renders them (the
    /// default rig, each network's own camera-depth model, the cascade's guidance), from the
    /// selftest's perturbations; one untimed calibration first.
    Cascade(Box<CascadeBenchArgs>),
    /// Camera depth on the GPU path (wgpu) against the CPU renderer: ms, Mrays/s, agreement
    /// (needs a build with `--features gpu`).
    Gpu(RenderBenchArgs),
    /// Ray-casting throughput: camera and LiDAR Mrays/s, frames/s.
    Render(RenderBenchArgs),
}

/// The frames both rendering benchmarks time.
#[derive(clap::Args)]
pub struct RenderBenchArgs {
    /// glTF scene (default: the bundled scenes/urban.gltf, found wherever the binary runs).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Rig file (default: the KITTI-like rig).
    #[arg(long)]
    rig: Option<PathBuf>,
    #[arg(long, default_value_t = 5)]
    frames: u32,
}

/// What `bench cascade` calibrates and with which networks.
#[derive(clap::Args)]
pub struct CascadeBenchArgs {
    /// Frames rendered (one every 0.5 s of driving).
    #[arg(long, default_value_t = 4)]
    frames: u32,
    /// Calibrations per frame.
    #[arg(long, default_value_t = 3)]
    per_frame: usize,
    /// Where the frames are rendered (replaced on each run).
    #[arg(long, default_value = "out/bench-cascade")]
    out: PathBuf,
    #[command(flatten)]
    cascade: CascadeArgs,
    #[command(flatten)]
    refine: RefineArgs,
}

pub fn run(c: &BenchCommand) -> Result<()> {
    let json = match c {
        BenchCommand::Network {
            configs,
            weights,
            reps,
            device,
        } => {
            return bench_network(
                configs,
                weights.as_deref(),
                (*reps).max(1),
                parse_device(device)?,
            )
        }
        BenchCommand::Pipeline { scene, reps } => {
            let f = unicalib_sim::bench::pipeline_frame(&scene_or_bundled(scene.clone())?)?;
            let r = unicalib_calib::bench::bench_pipeline(
                &f.points,
                &f.camera,
                &f.cam_from_lidar,
                &f.gt_depth,
                *reps,
            )?;
            serde_json::to_string_pretty(&r)?
        }
        BenchCommand::Cascade(a) => bench_cascade(a)?,
        BenchCommand::Gpu(a) => bench_gpu(a)?,
        BenchCommand::Render(a) => {
            let rig = rig_file(a.rig.as_deref())?;
            let scene = scene_or_bundled(a.scene.clone())?;
            let r = unicalib_sim::bench::bench_render(&scene, &rig, a.frames)?;
            serde_json::to_string_pretty(&r)?
        }
    };
    println!("{json}");
    Ok(())
}

/// Mean milliseconds per calibration of each stage, and what ran.
fn bench_cascade(a: &CascadeBenchArgs) -> Result<String> {
    if a.per_frame == 0 {
        bail!("--per-frame must be at least 1");
    }
    let mut rig = rig_file(None)?;
    rig.timing.frame_rate = rig.timing.frame_rate.or(Some(2.0));
    let seq = a.out.join("sequence");
    // stdout is the JSON's.
    let scene = scene_or_bundled(None)?;
    eprintln!("{}", render(&scene, a.frames, &seq, &rig, Stale::Replace)?);
    let nets = Networks::load(&a.cascade, &a.refine, None)?;
    let guided = guided_for(&a.refine, Some(&nets))?;
    let stages = nets.stages();
    let layout = SequenceLayout::new(&seq);
    let list = selftest_perturbations(a.frames as usize * a.per_frame);
    let pnp = unicalib_net::infer::model_pnp_params();
    let frames = (0..a.frames)
        .map(|i| CalibFrame::from_sequence(&layout, i)?.with_sequence_guidance(&layout, i, guided))
        .collect::<Result<Vec<_>, _>>()?;
    let calibrate = |frame: &CalibFrame, idx: usize| {
        let (p, opts) = (&list[idx], &nets.filter);
        calibrate_frame(&stages, frame, p, &pnp, opts, idx as u64, nets.device)
    };
    // One calibration first, untimed: oneDNN builds its kernels on the first forward of each
    // shape.
    calibrate(&frames[0], 0)?;
    let (mut times, mut failures) = (vec![], 0);
    for (i, frame) in frames.iter().enumerate() {
        for k in 0..a.per_frame {
            let c = calibrate(frame, i * a.per_frame + k)?;
            failures += c.result.is_err() as usize;
            times.push(c.times);
        }
    }
    let camera = frames[0].camera;
    Ok(serde_json::to_string_pretty(&serde_json::json!({
        "cascade": cascade_name(&nets.loaded),
        "passes": nets.filter.passes,
        "guided_boundaries": guided.is_some(),
        "edge_refine": nets.filter.edge_refine.is_some(),
        "image": [camera.width, camera.height],
        "threads": rayon::current_num_threads(),
        "calibrations": times.len(),
        "failures": failures,
        "mean_ms": StageTimes::mean(&times),
    }))?)
}

#[cfg(feature = "gpu")]
fn bench_gpu(a: &RenderBenchArgs) -> Result<String> {
    let rig = rig_file(a.rig.as_deref())?;
    let scene = scene_or_bundled(a.scene.clone())?;
    let r = unicalib_sim::bench::bench_gpu(&scene, &rig, a.frames)?;
    Ok(serde_json::to_string_pretty(&r)?)
}

#[cfg(not(feature = "gpu"))]
fn bench_gpu(_: &RenderBenchArgs) -> Result<String> {
    anyhow::bail!(
        "this binary was built without the GPU path: `cargo run --release --features gpu -- bench gpu`"
    )
}

/// `bench network`: forward milliseconds of each config on one 960x320 frame (the network
/// sees it at its config's downscale), eval mode, no gradients.
fn bench_network(
    configs: &[String],
    weights: Option<&std::path::Path>,
    reps: usize,
    device: Device,
) -> Result<()> {
    let mut rows = vec![];
    let mut items: Vec<(StageConfig, tch::nn::VarStore, unicalib_net::UniCalibNet)> = vec![];
    for name in configs {
        let cfg = StageConfig::load(name)?;
        let vs = tch::nn::VarStore::new(device);
        let net = unicalib_net::UniCalibNet::new(&vs.root(), &cfg.model);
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
        let input = unicalib_net::NetInput {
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
            "parameters": unicalib_net::model::parameter_count(vs),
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
