//! `eval`: a protocol's fixed perturbation list over a dataset, with the oracle flow or the
//! network cascade, through one evaluation ([`crate::cmd::evaluation`]).
use crate::args::{FlowArgs, FlowSource};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use unicalib_calib::perturb::PerturbRange;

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
    /// pass). 1 is the paper's per-frame protocol.
    #[arg(long, default_value_t = 1)]
    pub joint_frames: usize,
    /// With --flow model, the emulated monocular estimator's error for every network:
    /// `perfect` (ground-truth depth), `default`, or a TOML file of its fields (see
    /// unicalib_calib::depth::camera_depth::MonoDepthErrorModel; missing fields take the
    /// defaults). Default: each network's own training setting.
    #[arg(long)]
    pub camera_depth_error: Option<String>,
    /// A diagnostic: leave out the LiDAR points that the ground truth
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
        if self.flow.source() == FlowSource::Oracle && self.camera_depth_error.is_some() {
            bail!("--camera-depth-error needs --flow model (it replaces the networks' estimator models)");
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
    crate::cmd::evaluation::run(a, range, list_seed)
}
