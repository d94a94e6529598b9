//! The network's commands: `train`, and the model side of `eval` and `selftest`.
use anyhow::{bail, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use tch::Device;
use unicalib::net::data::{load_frames, FrameData};
use unicalib::net::train::{train, TrainOptions};
use unicalib::net::Config;

#[derive(clap::Args)]
pub struct TrainArgs {
    /// A bundled config (cpu, paper, tiny) or a TOML file.
    #[arg(long, default_value = "cpu")]
    pub config: String,
    /// A dataset (from `unicalib dataset make`) or one sequence.
    #[arg(long)]
    pub data: PathBuf,
    /// Held-out validation data; without it every 8th sequence of --data is held out.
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
}

pub fn parse_device(s: &str) -> Result<Device> {
    match s {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            if !tch::Cuda::is_available() {
                bail!("--device cuda: libtorch sees no CUDA device (this build of libtorch is CPU-only, or no GPU is present)");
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

pub fn load_with_bar(
    dirs: &[PathBuf],
    downscale: u32,
    max: Option<u32>,
    what: &str,
) -> Result<Vec<FrameData>> {
    let pb = bar(
        0,
        &format!("loading {what} {{bar:30}} {{pos}}/{{len}} frames"),
    );
    let mut out = vec![];
    for d in dirs {
        out.extend(load_frames(d, downscale, max, |i, n| {
            if i == 1 {
                pb.inc_length(n as u64);
            }
            pb.inc(1);
        })?);
    }
    pb.finish_and_clear();
    Ok(out)
}

pub fn train_cmd(a: &TrainArgs) -> Result<()> {
    let config = Config::load(&a.config)?;
    let device = parse_device(&a.device)?;
    let seqs = unicalib::dataset::sequence_folders(&a.data)?;
    let (train_dirs, val_dirs): (Vec<PathBuf>, Vec<PathBuf>) = match &a.val {
        Some(v) => (seqs, unicalib::dataset::sequence_folders(v)?),
        None if seqs.len() >= 2 => {
            let (v, t): (Vec<_>, Vec<_>) =
                seqs.into_iter().enumerate().partition(|(i, _)| i % 8 == 7);
            let t: Vec<PathBuf> = t.into_iter().map(|x| x.1).collect();
            let mut v: Vec<PathBuf> = v.into_iter().map(|x| x.1).collect();
            if v.is_empty() {
                v.push(t.last().cloned().unwrap());
            }
            (t.into_iter().filter(|p| !v.contains(p)).collect(), v)
        }
        None => (seqs, vec![]),
    };
    if train_dirs.is_empty() {
        bail!("no training sequences left after holding out validation sequences");
    }
    let d = config.data.downscale;
    let train_frames = load_with_bar(&train_dirs, d, a.max_frames_per_sequence, "training data")?;
    let val_frames = {
        // Validation uses a few frames spread over each held-out sequence.
        let per = (config.train.validation_samples / val_dirs.len().max(1)).max(1) as u32;
        load_with_bar(&val_dirs, d, Some(per), "validation data")?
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
            data_name: a.data.display().to_string(),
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
