//! The depth network's trainer: seeded batches (frame, mirror, photometric change per sample
//! from `Rng::for_index(seed, step, k)`), AdamW + one-cycle with gradient clipping, a CSV log
//! and curve plot, validation every `validate_every` steps whose best AbsRel picks the
//! weights kept (`weights.safetensors`: early stopping on the validation set), and atomic
//! checkpoints that hold everything a resumed run needs to go on as an uninterrupted one.
use super::config::MonoDepthConfig;
use super::data::{batch, DepthFrame};
use super::loss::depth_loss;
use super::model::{metric_depth, MonoDepthNet};
use crate::checkpoint::{self, Meta};
use crate::model::parameter_count;
use crate::optim::{AdamW, OneCycle};
use crate::train::{append, read_csv, reset_csv, smoothed};
use crate::NetError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::{nn, Device, Tensor};
use unicalib_calib::depth::metrics::{depth_metrics, DepthMetrics};

pub const CHECKPOINT: &str = "checkpoint.safetensors";
/// The weights of the validation's best step.
pub const WEIGHTS: &str = "weights.safetensors";
const TRAIN_CSV_HEADER: &str = "step,loss,silog,gradient,sky,lr,grad_norm,seconds";
const VAL_CSV_HEADER: &str = "step,abs_rel,delta1,rmse_m,boundary_f1,valid_share";
const CLIP_GRAD_NORM: f64 = 1.0;

/// A depth network file's `__meta__`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DepthMeta {
    pub unicalib_version: String,
    pub config: MonoDepthConfig,
    pub step: u64,
    /// The validation's best step so far and its AbsRel (what `weights.safetensors` holds).
    pub best: Option<(u64, f64)>,
    pub data: String,
    /// The weights the run started from (`train-depth --init`), for the record.
    #[serde(default)]
    pub init: Option<String>,
    pub digest: Option<String>,
}

impl Meta for DepthMeta {
    fn digest(&self) -> Option<&str> {
        self.digest.as_deref()
    }
    fn with_digest(self, digest: String) -> Self {
        DepthMeta {
            digest: Some(digest),
            ..self
        }
    }
    fn contradiction(&self) -> Option<String> {
        if self.step > self.config.steps {
            return Some(format!(
                "__meta__ says step {}, past its config's {} steps",
                self.step, self.config.steps
            ));
        }
        self.config.validate().err()
    }
}

pub struct DepthTrainOptions {
    pub config: MonoDepthConfig,
    pub train_frames: Vec<DepthFrame>,
    pub val_frames: Vec<DepthFrame>,
    pub out: PathBuf,
    pub resume: bool,
    pub device: Device,
    /// Stop after this many steps in this invocation (the schedule spans all steps).
    pub stop_after: Option<u64>,
    pub data_name: String,
    /// Start a new run from these weights (another run's checkpoint or weights, of the same
    /// network); ignored when resuming (the checkpoint has the weights).
    pub init: Option<PathBuf>,
}

/// One training step's figures.
#[derive(Clone, Copy, Debug)]
pub struct DepthStepLog {
    pub step: u64,
    pub total: u64,
    pub loss: f64,
    pub silog: f64,
    pub lr: f64,
    pub seconds: f64,
}

pub struct DepthTrainOutcome {
    pub step: u64,
    pub parameters: i64,
    pub best: Option<(u64, f64)>,
}

/// The metrics of `net` on `frames` at the input size (ground truth up to `max_depth`).
pub fn validate(
    net: &MonoDepthNet,
    frames: &[DepthFrame],
    device: Device,
) -> Result<DepthMetrics, NetError> {
    let cfg = &net.config;
    let (w, h) = (cfg.input_width, cfg.input_height);
    let mut all = vec![];
    tch::no_grad(|| -> Result<(), NetError> {
        for f in frames {
            let p = net.forward_t(&f.rgb.unsqueeze(0).to_device(device), false);
            let scale = Tensor::from_slice(&[f.focal_scale as f32]).to_device(device);
            let est = Vec::<f32>::try_from(
                metric_depth(&p, &scale, cfg)
                    .flatten(0, -1)
                    .to_device(Device::Cpu),
            )?;
            let gt = Vec::<f32>::try_from(f.depth.flatten(0, -1))?;
            all.push(depth_metrics(&est, &gt, w, h, cfg.max_depth as f32));
        }
        Ok(())
    })?;
    Ok(DepthMetrics::combine(&all))
}

pub fn train(
    opts: DepthTrainOptions,
    mut on_step: impl FnMut(&DepthStepLog),
    mut on_validation: impl FnMut(u64, &DepthMetrics),
) -> Result<DepthTrainOutcome, NetError> {
    let cfg = opts.config.clone();
    cfg.validate().map_err(|reason| NetError::Config {
        origin: "train-depth".into(),
        reason,
    })?;
    if opts.train_frames.is_empty() {
        return Err(NetError::Data("no training frames".into()));
    }
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| unicalib_core::error::IoError::io(&opts.out, e))?;
    let ckpt = opts.out.join(CHECKPOINT);
    let (mut vs, net) = {
        let _generator = crate::torch_rng();
        tch::manual_seed(cfg.seed as i64);
        let vs = nn::VarStore::new(opts.device);
        let net = MonoDepthNet::new(&vs.root(), &cfg);
        (vs, net)
    };
    let mut optim = AdamW::new(&vs, cfg.weight_decay);
    let (mut step, mut best) = (0u64, None);
    if ckpt.exists() {
        if !opts.resume {
            return Err(NetError::Data(format!(
                "{} already holds a checkpoint: pass --resume to continue it, or choose another --out",
                opts.out.display()
            )));
        }
        let (meta, tensors) = checkpoint::read::<DepthMeta>(&ckpt)?;
        if meta.config != cfg {
            return Err(NetError::Config {
                origin: ckpt.display().to_string(),
                reason: "trained with another config than the one given now".into(),
            });
        }
        checkpoint::load_model(&ckpt, &mut vs, &tensors)?;
        optim
            .load_state(&tensors, meta.step)
            .map_err(|reason| NetError::Checkpoint {
                path: ckpt.clone(),
                reason,
            })?;
        (step, best) = (meta.step, meta.best);
    } else if let Some(init) = &opts.init {
        let (meta, tensors) = checkpoint::read::<DepthMeta>(init)?;
        let (a, b) = (&meta.config, &cfg);
        if (a.input_width, a.input_height, a.channels)
            != (b.input_width, b.input_height, b.channels)
        {
            return Err(NetError::Config {
                origin: init.display().to_string(),
                reason: format!(
                    "a {}x{} network of channels {:?}; this config's is {}x{} of {:?}",
                    a.input_width,
                    a.input_height,
                    a.channels,
                    b.input_width,
                    b.input_height,
                    b.channels
                ),
            });
        }
        checkpoint::load_model(init, &mut vs, &tensors)?;
    }
    let train_csv = opts.out.join("train.csv");
    let val_csv = opts.out.join("val.csv");
    reset_csv(&train_csv, TRAIN_CSV_HEADER, step)?;
    reset_csv(&val_csv, VAL_CSV_HEADER, step)?;
    let meta = |step: u64, best: Option<(u64, f64)>| DepthMeta {
        unicalib_version: env!("CARGO_PKG_VERSION").into(),
        config: cfg.clone(),
        step,
        best,
        data: opts.data_name.clone(),
        init: opts.init.as_ref().map(|p| p.display().to_string()),
        digest: None,
    };
    let schedule = OneCycle::new(cfg.max_lr, cfg.steps, 0.1);
    let end = opts
        .stop_after
        .map_or(cfg.steps, |n| (step + n).min(cfg.steps));
    let seconds0 = read_csv(&train_csv).last().map_or(0.0, |r| r[7]);
    let t0 = Instant::now();
    while step < end {
        let b = batch(&opts.train_frames, &cfg, step);
        let p = net.forward_t(&b.rgb.to_device(opts.device), true);
        let l = depth_loss(
            &p,
            &b.depth.to_device(opts.device),
            &b.focal_scale.to_device(opts.device),
            &cfg,
        );
        let loss = l.total.double_value(&[]);
        if !loss.is_finite() {
            return Err(NetError::Data(format!(
                "the loss became {loss} at step {step}; the last checkpoint is kept"
            )));
        }
        optim.zero_grad();
        l.total.backward();
        let grad_norm = optim.clip_grad_norm(CLIP_GRAD_NORM);
        let lr = schedule.lr(step);
        optim.step(lr);
        step += 1;
        let seconds = seconds0 + t0.elapsed().as_secs_f64();
        append(
            &train_csv,
            &format!(
                "{step},{loss:.6},{:.6},{:.6},{:.6},{lr:.3e},{grad_norm:.4},{seconds:.1}",
                l.silog, l.gradient, l.sky
            ),
        )?;
        on_step(&DepthStepLog {
            step,
            total: cfg.steps,
            loss,
            silog: l.silog,
            lr,
            seconds,
        });
        if (step % cfg.validate_every == 0 || step == cfg.steps) && !opts.val_frames.is_empty() {
            let m = validate(&net, &opts.val_frames, opts.device)?;
            append(
                &val_csv,
                &format!(
                    "{step},{:.5},{:.5},{:.4},{:.4},{:.4}",
                    m.abs_rel, m.delta1, m.rmse_m, m.boundary_f1, m.valid_share
                ),
            )?;
            on_validation(step, &m);
            if best.is_none_or(|(_, a)| m.abs_rel < a) {
                best = Some((step, m.abs_rel));
                checkpoint::save(&opts.out.join(WEIGHTS), &vs, None, &meta(step, best))?;
            }
            plot_curves(&opts.out).ok();
        }
        if step % cfg.checkpoint_every == 0 || step == end {
            checkpoint::save(&ckpt, &vs, Some(&optim), &meta(step, best))?;
        }
    }
    // Without validation data the last step's weights are kept.
    if opts.val_frames.is_empty() && step == cfg.steps {
        checkpoint::save(&opts.out.join(WEIGHTS), &vs, None, &meta(step, None))?;
    }
    plot_curves(&opts.out).ok();
    Ok(DepthTrainOutcome {
        step,
        parameters: parameter_count(&vs),
        best,
    })
}

/// `curves.png`: the training loss and the validation AbsRel and delta1 against the step.
pub fn plot_curves(run: &Path) -> Result<(), unicalib_core::error::IoError> {
    use unicalib_calib::plot::{line_panel, Canvas};
    let tr = read_csv(&run.join("train.csv"));
    let va = read_csv(&run.join("val.csv"));
    let loss = smoothed(&tr, 1);
    let col = |c: usize| -> Vec<(f64, f64)> { va.iter().map(|r| (r[0], r[c])).collect() };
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
        &[("LOSS", loss)],
        true,
    );
    line_panel(
        &mut c,
        400,
        0,
        400,
        420,
        "VALIDATION ABSREL",
        "STEP",
        "ABSREL",
        &[("ABSREL", col(1))],
        true,
    );
    line_panel(
        &mut c,
        800,
        0,
        400,
        420,
        "VALIDATION DELTA1",
        "STEP",
        "DELTA1",
        &[("DELTA1", col(2))],
        false,
    );
    c.save(&run.join("curves.png"))
}
