//! The trainer: fresh seeded samples every step (perturbation, crop, flip), prepared on a
//! second thread while the network trains; AdamW + one-cycle with gradient clipping; a CSV
//! log and a curve plot; periodic validation on held-out sequences (EPE, 1px / 3px, and
//! calibration errors through PnP); atomic checkpoints that resume bit for bit.
//!
//! Every draw of step s, sample k comes from `Rng::for_index(seed, s, k)`, and all other
//! state (weights, batch-norm statistics, optimizer moments, step) is in the checkpoint, so a
//! resumed run computes exactly what an uninterrupted one would.
use super::checkpoint::{self, CheckpointMeta};
use super::config::StageConfig;
use super::data::collate;
use super::infer::{evaluate_frames, InferOptions};
use super::loss::sequence_loss;
use super::metrics::{flow_metrics, FlowMetrics};
use super::model::{parameter_count, UniCalibNet};
use super::optim::{AdamW, OneCycle};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc};
use std::time::Instant;
use tch::{nn, Device};
use unicalib_calib::eval::{summarize_samples, Summary};
use unicalib_calib::frame::CalibFrame;
use unicalib_calib::perturb::Perturbation;
use unicalib_calib::sample::{make_sample, Sample, View};
use unicalib_core::error::IoError;
use unicalib_core::hash::Rng;
use unicalib_core::io::atomic::write_atomic;

pub struct TrainOptions {
    pub config: StageConfig,
    pub train_frames: Vec<CalibFrame>,
    pub val_frames: Vec<CalibFrame>,
    pub out: PathBuf,
    pub resume: bool,
    pub device: Device,
    /// Stop after this many steps in this invocation (the schedule still spans all steps).
    pub stop_after: Option<u64>,
    pub data_name: String,
    /// Start a new run from these weights (a stage of a cascade); their model config must
    /// equal this config's. Ignored when resuming (the checkpoint has the weights).
    pub init: Option<PathBuf>,
}

/// One logged training step.
#[derive(Clone, Copy, Debug)]
pub struct StepLog {
    pub step: u64,
    pub total: u64,
    pub loss: f64,
    pub flow: FlowMetrics,
    pub lr: f64,
    pub grad_norm: f64,
    pub seconds: f64,
}

pub struct TrainOutcome {
    pub step: u64,
    pub parameters: i64,
    pub train_seconds: f64,
    pub last_validation: Option<Summary>,
}

pub const CHECKPOINT: &str = "checkpoint.safetensors";
pub const WEIGHTS: &str = "weights.safetensors";
const TRAIN_CSV_HEADER: &str = "step,loss,epe,px1,px3,lr,grad_norm,seconds";
const VAL_CSV_HEADER: &str =
    "step,epe,px1,px3,trans_mean_cm,rot_mean_deg,trans_median_cm,rot_median_deg,failures,samples";

/// The samples of one step.
pub fn step_samples(frames: &[CalibFrame], cfg: &StageConfig, step: u64) -> Result<Vec<Sample>> {
    (0..cfg.train.batch_size)
        .map(|k| {
            let mut rng = Rng::for_index(cfg.train.seed, step, k as u64);
            let f = &frames[rng.below(frames.len() as u64) as usize];
            let p = cfg.data.perturbation.sample(&mut rng);
            let view = View::random(&f.camera_at(&cfg.data), &cfg.data, &mut rng)?;
            let mono_seed = rng.next_u64();
            Ok(make_sample(f, &p, view, &cfg.data, mono_seed)?)
        })
        .collect()
}

/// Keeps the rows of a CSV log up to `step` (after a resume), or starts it.
pub(crate) fn reset_csv(path: &Path, header: &str, step: u64) -> Result<(), IoError> {
    let mut text = format!("{header}\n");
    if let Ok(old) = std::fs::read_to_string(path) {
        for line in old.lines().skip(1) {
            let s: u64 = line
                .split(',')
                .next()
                .and_then(|v| v.parse().ok())
                .unwrap_or(u64::MAX);
            if s <= step {
                text.push_str(line);
                text.push('\n');
            }
        }
    }
    write_atomic(path, text.as_bytes())
}

/// Appends a row to a CSV log [`reset_csv`] started.
pub(crate) fn append(path: &Path, line: &str) -> Result<(), IoError> {
    use std::io::Write;
    std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .and_then(|mut f| writeln!(f, "{line}"))
        .map_err(|e| IoError::io(path, e))
}

/// The fixed validation perturbations (one per validation frame).
pub fn validation_list(cfg: &StageConfig, n: usize) -> Vec<Perturbation> {
    cfg.data.perturbation.test_list(cfg.train.seed ^ 0x7A11D, n)
}

pub fn validate(
    net: &UniCalibNet,
    cfg: &StageConfig,
    frames: &[CalibFrame],
    device: Device,
) -> Result<Summary> {
    let n = frames.len().min(cfg.train.validation_samples);
    let list = validation_list(cfg, n);
    let stage = super::infer::Stage {
        net,
        data: &cfg.data,
        loss: cfg.train.loss,
    };
    let r = evaluate_frames(
        &[stage],
        &frames[..n],
        &list,
        1,
        1,
        &super::infer::model_pnp_params(),
        // Every estimate counts, however wild: the curve measures the network, and a
        // half-trained one's wild estimates are part of that (and of the recorded curves).
        &InferOptions {
            max_correction: None,
            max_pass_step: None,
            ..Default::default()
        },
        device,
        |_, _| {},
    )?;
    Ok(summarize_samples("validation", &r))
}

pub fn train(
    opts: TrainOptions,
    mut on_step: impl FnMut(&StepLog),
    mut on_validation: impl FnMut(u64, &Summary),
) -> Result<TrainOutcome> {
    let cfg = opts.config.clone();
    let t = &cfg.train;
    if opts.train_frames.is_empty() {
        bail!("no training frames");
    }
    if t.threads > 0 {
        tch::set_num_threads(t.threads as i32);
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    let ckpt = opts.out.join(CHECKPOINT);
    let (mut vs, net) = {
        let _generator = crate::torch_rng();
        tch::manual_seed(t.seed as i64);
        let vs = nn::VarStore::new(opts.device);
        let net = UniCalibNet::new(&vs.root(), &cfg.model);
        (vs, net)
    };
    let mut optim = AdamW::new(&vs, t.weight_decay);
    let (mut step, mut seconds) = (0u64, 0f64);
    if opts.resume && !ckpt.exists() {
        // A resume loop's first run: say so rather than silently start at step 0.
        eprintln!(
            "{}: no checkpoint to resume yet, starting a new run",
            opts.out.display()
        );
    }
    if ckpt.exists() {
        if !opts.resume {
            bail!(
                "{} already holds a checkpoint: pass --resume to continue it, or choose another --out",
                opts.out.display()
            );
        }
        let (meta, tensors) = checkpoint::read::<CheckpointMeta>(&ckpt)?;
        if meta.config != cfg {
            bail!(
                "{} was trained with config {:?}, which differs from the config given now",
                ckpt.display(),
                meta.config.name
            );
        }
        checkpoint::load_model(&ckpt, &mut vs, &tensors)?;
        optim
            .load_state(&tensors, meta.step)
            .map_err(|e| anyhow::anyhow!("{}: optimizer state: {e}", ckpt.display()))?;
        step = meta.step;
        seconds = read_time(&opts.out, step)
            .or(meta.train_seconds)
            .unwrap_or(0.0);
    } else if let Some(init) = &opts.init {
        let (meta, tensors) = checkpoint::read::<CheckpointMeta>(init)?;
        let from = &meta.config.model;
        if from.same_architecture(&cfg.model) {
            checkpoint::load_model(init, &mut vs, &tensors)?;
        } else if from.grows_into(&cfg.model) {
            // A deeper network from a trained one: its new blocks start as the identity.
            checkpoint::load_grown(init, &mut vs, &tensors)?;
        } else {
            bail!(
                "{} holds a {:?} network whose architecture differs from {:?}'s (and {:?} cannot grow from it: see NetConfig::grows_into)",
                init.display(),
                meta.config.name,
                cfg.name,
                cfg.name
            );
        }
    }
    let text = toml::to_string(&cfg)?;
    write_atomic(&opts.out.join("config.toml"), text.as_bytes())?;
    let train_csv = opts.out.join("train.csv");
    let val_csv = opts.out.join("val.csv");
    reset_csv(&train_csv, TRAIN_CSV_HEADER, step)?;
    reset_csv(&val_csv, VAL_CSV_HEADER, step)?;

    let schedule = OneCycle::new(t.lr, t.steps, t.pct_start);
    let end = opts.stop_after.map_or(t.steps, |n| (step + n).min(t.steps));
    let meta = |step: u64| CheckpointMeta {
        unicalib_version: env!("CARGO_PKG_VERSION").into(),
        config: cfg.clone(),
        step,
        train_seconds: None,
        data: opts.data_name.clone(),
        init: opts.init.as_ref().map(|p| p.display().to_string()),
        digest: None,
    };

    // Samples for the coming steps are prepared on another thread.
    let (tx, rx) = mpsc::sync_channel::<(u64, Result<Vec<Sample>>)>(2);
    let frames = Arc::new(opts.train_frames);
    let producer = {
        let (frames, cfg) = (frames.clone(), cfg.clone());
        std::thread::spawn(move || {
            for s in step..end {
                if tx.send((s, step_samples(&frames, &cfg, s))).is_err() {
                    break;
                }
            }
        })
    };

    let range = (cfg.model.log_var_min, cfg.model.log_var_max);
    let mut last_validation = None;
    while step < end {
        let (s, samples) = rx.recv().context("the sample thread stopped")?;
        debug_assert_eq!(s, step);
        let samples = samples.with_context(|| format!("preparing the samples of step {s}"))?;
        let t0 = Instant::now();
        let batch = collate(&samples, opts.device);
        let preds = net.forward_t(&batch.input, cfg.model.iters, true);
        let loss = sequence_loss(t.loss, &preds, &batch.flow, &batch.valid, t.gamma, range);
        let loss_v = loss.double_value(&[]);
        if !loss_v.is_finite() {
            bail!("the loss became {loss_v} at step {step}; the last checkpoint is kept");
        }
        optim.zero_grad();
        loss.backward();
        let grad_norm = optim.clip_grad_norm(t.clip_grad_norm);
        let lr = schedule.lr(step);
        optim.step(lr);
        let flow = flow_metrics(&preds.last().unwrap().flow, &batch.flow, &batch.valid);
        seconds += t0.elapsed().as_secs_f64();
        step += 1;
        let log = StepLog {
            step,
            total: t.steps,
            loss: loss_v,
            flow,
            lr,
            grad_norm,
            seconds,
        };
        append(
            &train_csv,
            &format!(
                "{step},{loss_v:.6},{:.5},{:.5},{:.5},{lr:.3e},{grad_norm:.4},{seconds:.2}",
                flow.epe, flow.px1, flow.px3
            ),
        )?;
        on_step(&log);
        let last = step == end;
        if step % t.validate_every == 0 || (last && step == t.steps) {
            if !opts.val_frames.is_empty() {
                let v = validate(&net, &cfg, &opts.val_frames, opts.device)?;
                let (s, flow) = (&v.summary, v.flow.unwrap_or_default());
                append(
                    &val_csv,
                    &format!(
                        "{step},{:.5},{:.5},{:.5},{:.4},{:.5},{:.4},{:.5},{},{}",
                        flow.epe,
                        flow.px1,
                        flow.px3,
                        s.trans_mean_cm,
                        s.rot_mean_deg,
                        s.trans_mean_stats.median,
                        s.rot_mean_stats.median,
                        v.failures,
                        s.count + v.failures
                    ),
                )?;
                on_validation(step, &v);
                last_validation = Some(v);
            }
            plot_curves(&opts.out).ok();
        }
        if step % t.checkpoint_every == 0 || last {
            checkpoint::save(&ckpt, &vs, Some(&optim), &meta(step))?;
            write_time(&opts.out, step, seconds)?;
        }
    }
    drop(rx);
    producer.join().ok();
    checkpoint::save(&opts.out.join(WEIGHTS), &vs, None, &meta(step))?;
    write_time(&opts.out, step, seconds)?;
    plot_curves(&opts.out).ok();
    Ok(TrainOutcome {
        step,
        parameters: parameter_count(&vs),
        train_seconds: seconds,
        last_validation,
    })
}

/// The run's training time, kept out of its checkpoint files: `RUN/time.json`.
pub const TIME: &str = "time.json";

fn write_time(out: &Path, step: u64, seconds: f64) -> Result<()> {
    let json = serde_json::json!({ "step": step, "train_seconds": seconds });
    write_atomic(&out.join(TIME), json.to_string().as_bytes())?;
    Ok(())
}

/// The training seconds `RUN/time.json` records at `step` (None: no such record).
pub fn read_time(out: &Path, step: u64) -> Option<f64> {
    let text = std::fs::read_to_string(out.join(TIME)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    (v["step"].as_u64() == Some(step)).then(|| v["train_seconds"].as_f64())?
}

/// Column `col` of a CSV log's rows against its step (column 0), averaged over about 50
/// windows: a curve that shows the trend through the per-step noise.
pub(crate) fn smoothed(rows: &[Vec<f64>], col: usize) -> Vec<(f64, f64)> {
    let w = (rows.len() / 50).max(1);
    rows.chunks(w)
        .map(|c| {
            let n = c.len() as f64;
            (
                c.iter().map(|r| r[0]).sum::<f64>() / n,
                c.iter().map(|r| r[col]).sum::<f64>() / n,
            )
        })
        .collect()
}

pub(crate) fn read_csv(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// `curves.png`: training loss and EPE (smoothed), validation EPE and calibration errors.
pub fn plot_curves(run: &Path) -> Result<()> {
    use unicalib_calib::plot::{line_panel, Canvas};
    let tr = read_csv(&run.join("train.csv"));
    let va = read_csv(&run.join("val.csv"));
    let smooth = |col: usize| smoothed(&tr, col);
    let col = |rows: &[Vec<f64>], c: usize| -> Vec<(f64, f64)> {
        rows.iter().map(|r| (r[0], r[c])).collect()
    };
    let mut c = Canvas::new(1200, 420);
    line_panel(
        &mut c,
        0,
        0,
        400,
        420,
        "TRAINING LOSS",
        "STEP",
        "LOSS",
        &[("LOSS", smooth(1))],
        true,
    );
    line_panel(
        &mut c,
        400,
        0,
        400,
        420,
        "END-POINT ERROR",
        "STEP",
        "PX",
        &[("TRAIN", smooth(2)), ("VALIDATION", col(&va, 1))],
        true,
    );
    line_panel(
        &mut c,
        800,
        0,
        400,
        420,
        "VALIDATION CALIBRATION",
        "STEP",
        "CM / DEG X10",
        &[
            ("TRANS CM", col(&va, 4)),
            (
                "ROT DEG X10",
                va.iter().map(|r| (r[0], 10.0 * r[5])).collect(),
            ),
        ],
        true,
    );
    c.save(&run.join("curves.png"))?;
    Ok(())
}
