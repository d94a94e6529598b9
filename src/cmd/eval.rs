//! `eval`: a protocol's fixed perturbation list over a dataset, with the oracle flow here and
//! the network cascade in [`crate::cmd::eval_model`].
use crate::args::{FlowArgs, FlowSource};
use crate::progress::bar;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use unicalib_calib::eval::{evaluate_oracle, plot_errors, EvalConfig};
use unicalib_calib::perturb::PerturbRange;
use unicalib_core::io::sequence::SequenceLayout;

#[derive(clap::Args)]
pub struct EvalArgs {
    #[arg(long)]
    pub data: PathBuf,
    /// exp1 (5 deg, 0.10 m), exp2 (10 deg, 0.25 m), or custom (--rot-deg, --trans-m).
    #[arg(long, default_value = "exp2")]
    pub protocol: String,
    #[arg(long)]
    pub rot_deg: Option<f64>,
    #[arg(long)]
    pub trans_m: Option<f64>,
    /// Perturbations per frame.
    #[arg(long, default_value_t = 4)]
    pub per_frame: usize,
    #[arg(long)]
    pub max_frames: Option<u32>,
    /// Calibrate this many consecutive frames together (one PnP over all their matches per
    /// pass; --flow model). 1 is the paper's per-frame protocol.
    #[arg(long, default_value_t = 1)]
    pub joint_frames: usize,
    /// With --flow model, the emulated monocular estimator's error for every network:
    /// `perfect` (ground-truth depth), `default`, or a TOML file of its fields (see
    /// unicalib_calib::depth::camera_depth::MonoDepthErrorModel; missing fields take the
    /// defaults). Default: each network's own training setting.
    #[arg(long)]
    pub camera_depth_error: Option<String>,
    /// With --flow model, a diagnostic: leave out the LiDAR points that the ground truth
    /// (velodyne_meta/) puts on moving objects, as a perfect segmenter of moving objects
    /// would. Against a run without it, this tells how much of the error moving objects cause
    /// through their points, and how much through what they hide.
    #[arg(long)]
    pub drop_moving_points: bool,
    #[command(flatten)]
    pub flow: FlowArgs,
    /// Folder for report.json and error_cdf.png.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
}

impl EvalArgs {
    /// The protocol's perturbation range.
    fn range(&self) -> Result<PerturbRange> {
        Ok(match (self.protocol.as_str(), self.rot_deg, self.trans_m) {
            ("custom", Some(r), Some(t)) => {
                if !((0.0..=180.0).contains(&r) && (0.0..=1e3).contains(&t)) {
                    bail!(
                        "--rot-deg must be in [0, 180] and --trans-m in [0, 1000], not {r} and {t}"
                    );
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
        })
    }

    /// The flags that need the network, refused with the oracle.
    fn check_model_only(&self) -> Result<()> {
        if self.flow.source() == FlowSource::Model {
            return Ok(());
        }
        if self.joint_frames > 1 {
            bail!("--joint-frames needs --flow model");
        }
        if self.drop_moving_points {
            bail!("--drop-moving-points needs --flow model");
        }
        if self.camera_depth_error.is_some() {
            bail!("--camera-depth-error needs --flow model (the oracle uses no camera depth)");
        }
        Ok(())
    }
}

pub fn run(a: &EvalArgs) -> Result<()> {
    let range = a.range()?;
    if a.per_frame == 0 {
        bail!("--per-frame must be at least 1");
    }
    if a.joint_frames == 0 {
        bail!("--joint-frames must be at least 1");
    }
    a.check_model_only()?;
    let list_seed = 0x5EED_0000 + a.protocol.len() as u64;
    if a.flow.source() == FlowSource::Model {
        return crate::cmd::eval_model::run(a, range, list_seed);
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
    let pb = bar(0, "eval [{bar:30}] {pos}/{len} samples {elapsed}");
    let report = evaluate_oracle(&layout, &cfg, |i, n| {
        pb.set_length(n as u64);
        pb.set_position(i as u64);
    })?;
    pb.finish_and_clear();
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
    unicalib_core::io::atomic::write_atomic(
        &json,
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let png = a.out.join("error_cdf.png");
    plot_errors(&report, &png)?;
    println!("wrote {} and {}", json.display(), png.display());
    Ok(())
}
