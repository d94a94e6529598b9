//! `train`: one stage of the network on rendered datasets (configs/*.toml; the whole stage
//! chain is tools/train-cascade.sh).
use crate::args::parse_device;
use crate::progress::bar;
use anyhow::{bail, Result};
use std::path::PathBuf;
use tch::Device;
use unicalib_calib::depth::guided::GuidedBoundaries;
use unicalib_calib::frame::CalibFrame;
use unicalib_net::data::load_frames;
use unicalib_net::train::{train, TrainOptions};
use unicalib_net::StageConfig;

#[derive(clap::Args)]
pub struct TrainArgs {
    /// A stage config: a bundled name (configs/*.toml: cpu, cpu-variety, ..., paper, tiny) or a
    /// TOML file.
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

pub fn run(a: &TrainArgs) -> Result<()> {
    let config = StageConfig::load(&a.config)?;
    let device = parse_device(&a.device)?;
    let (train_frames, val_frames) = load_data(a, &config)?;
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
            let flow = v.flow.unwrap_or_default();
            let line = format!(
                "step {step}: validation EPE {:.3} px (1px {:.1}%, 3px {:.1}%), calibration {:.3} cm / {:.4} deg (median {:.3} cm / {:.4} deg), {} failures",
                flow.epe,
                100.0 * flow.px1,
                100.0 * flow.px3,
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
        a.out.join(unicalib_net::train::WEIGHTS).display()
    );
    Ok(())
}

/// The training and validation frames of `a`'s data (every 8th sequence held out unless
/// `--val` names validation data), with a line saying what was loaded.
fn load_data(a: &TrainArgs, config: &StageConfig) -> Result<(Vec<CalibFrame>, Vec<CalibFrame>)> {
    let (train_dirs, val_dirs) = split_training_data(&a.data, a.val.as_deref())?;
    if train_dirs.is_empty() {
        bail!("no training sequences left after holding out validation sequences");
    }
    let guided = config.data.guided_boundaries;
    let train_frames = load_with_bar(
        &train_dirs,
        a.max_frames_per_sequence,
        guided,
        "training data",
    )?;
    let val_frames = {
        // Validation uses a few frames spread over each held-out sequence.
        let per = (config.train.validation_samples / val_dirs.len().max(1)).max(1) as u32;
        load_with_bar(&val_dirs, Some(per), guided, "validation data")?
    };
    let params = {
        let vs = tch::nn::VarStore::new(Device::Cpu);
        let _n = unicalib_net::UniCalibNet::new(&vs.root(), &config.model);
        unicalib_net::model::parameter_count(&vs)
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
    Ok((train_frames, val_frames))
}

/// The frames of `dirs` (at most `max` per sequence), guided by their images with `guided`.
pub fn load_with_bar(
    dirs: &[PathBuf],
    max: Option<u32>,
    guided: Option<GuidedBoundaries>,
    what: &str,
) -> Result<Vec<CalibFrame>> {
    let pb = bar(
        0,
        &format!("loading {what} {{bar:30}} {{pos}}/{{len}} frames"),
    );
    let mut out = vec![];
    for d in dirs {
        out.extend(load_frames(d, max, guided, |i, n| {
            if i == 1 {
                pb.inc_length(n as u64);
            }
            pb.inc(1);
        })?);
    }
    pb.finish_and_clear();
    let masked: usize = out.iter().map(|f| f.masked_depth).sum();
    if masked > 0 {
        eprintln!(
            "{what}: {masked} camera depth values are not finite or negative: taken as no depth"
        );
    }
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
        let seqs = unicalib_sim::dataset::sequence_folders(d)?;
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
        held_out = unicalib_sim::dataset::sequence_folders(v)?;
    }
    Ok((train, held_out))
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
