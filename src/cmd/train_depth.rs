//! `train-depth`: the learned camera depth (a small monocular depth network) on rendered
//! datasets' RGB and ground-truth depth; validation on its own data picks the weights kept.
use crate::args::parse_device;
use crate::progress::bar;
use anyhow::{bail, Result};
use std::path::PathBuf;
use unicalib_net::mono_depth::data::{load, DepthFrame};
use unicalib_net::mono_depth::train::{train, DepthTrainOptions, WEIGHTS};
use unicalib_net::mono_depth::MonoDepthConfig;

#[derive(clap::Args)]
pub struct TrainDepthArgs {
    /// `default` (the bundled network's settings), `tiny`, or a TOML file of
    /// `MonoDepthConfig` fields.
    #[arg(long, default_value = "default")]
    pub config: String,
    /// Rendered datasets or sequences (repeat the flag for several), e.g. from
    /// `recipes/depth-train.toml`.
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Validation data (e.g. from `recipes/depth-val.toml`): its AbsRel picks the weights kept.
    #[arg(long)]
    pub val: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Stop after this many steps (the schedule still spans the config's steps).
    #[arg(long)]
    pub stop_after: Option<u64>,
    /// Start from these weights (a checkpoint or weights of the same network, e.g. to train
    /// on with a new schedule); the network's size must match the config's.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Use at most this many frames of each training sequence.
    #[arg(long)]
    pub max_frames_per_sequence: Option<u32>,
}

pub fn run(a: &TrainDepthArgs) -> Result<()> {
    let config = MonoDepthConfig::load(&a.config)?;
    let device = parse_device(&a.device)?;
    crate::args::writable_out_dir(&a.out)?;
    let mut train_frames: Vec<DepthFrame> = vec![];
    for d in &a.data {
        train_frames.extend(load_with_bar(d, a.max_frames_per_sequence, &config)?);
    }
    let val_frames = load_with_bar(&a.val, None, &config)?;
    if a.data.iter().any(|d| d == &a.val) {
        bail!("--val {} is also training data", a.val.display());
    }
    eprintln!(
        "{} training frames, {} validation frames at {}x{}; {} steps of batch {}",
        train_frames.len(),
        val_frames.len(),
        config.input_width,
        config.input_height,
        config.steps,
        config.batch_size
    );
    let pb = bar(
        config.steps,
        "{elapsed_precise} {bar:30} {pos}/{len} steps (eta {eta}) {msg}",
    );
    let data_name = a
        .data
        .iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let out = train(
        DepthTrainOptions {
            config: config.clone(),
            train_frames,
            val_frames,
            out: a.out.clone(),
            resume: a.resume,
            device,
            stop_after: a.stop_after,
            data_name,
            init: a.init.clone(),
        },
        |s| {
            if pb.is_hidden() && (s.step % 25 == 0 || s.step == 1) {
                eprintln!(
                    "step {}/{}: loss {:.4} silog {:.4} lr {:.2e} ({:.0} s)",
                    s.step, s.total, s.loss, s.silog, s.lr, s.seconds
                );
            }
            pb.set_position(s.step);
            pb.set_message(format!("loss {:.4} silog {:.4}", s.loss, s.silog));
        },
        |step, m| {
            let line = format!(
                "step {step}: validation AbsRel {:.4}, delta1 {:.4}, RMSE {:.2} m, boundary F1 {:.3}",
                m.abs_rel, m.delta1, m.rmse_m, m.boundary_f1
            );
            crate::progress::note(&pb, line);
        },
    )?;
    pb.finish_and_clear();
    let best = out
        .best
        .map_or("none (no validation yet)".into(), |(s, a)| {
            format!("step {s}, validation AbsRel {a:.4}")
        });
    let weights = a.out.join(WEIGHTS);
    let kept = match weights.exists() {
        true => format!("weights in {}", weights.display()),
        false => format!(
            "no weights yet (resume with --resume; checkpoint in {})",
            a.out.display()
        ),
    };
    println!(
        "trained {} steps ({:.2}M parameters); best {best}; {kept}",
        out.step,
        out.parameters as f64 / 1e6,
    );
    Ok(())
}

fn load_with_bar(
    dir: &std::path::Path,
    per_sequence: Option<u32>,
    config: &MonoDepthConfig,
) -> Result<Vec<DepthFrame>> {
    let pb = bar(0, "{bar:30} {pos}/{len} frames of {msg}");
    pb.set_message(dir.display().to_string());
    let frames = load(dir, per_sequence, config, |k, n| {
        pb.set_length(n as u64);
        pb.set_position(k as u64);
    })?;
    pb.finish_and_clear();
    Ok(frames)
}
