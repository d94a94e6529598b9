//! The flag groups the commands share and how flags become the libraries' options, parsed
//! once. Each command's own flags live beside it in `cmd/`; the command list is `main.rs`'s.
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use tch::Device;
use unicalib_calib::depth::camera_depth::CameraDepth;
use unicalib_calib::depth::camera_depth::MonoDepthErrorModel;
use unicalib_calib::depth::guided::GuidedBoundaries;
use unicalib_calib::edges::EdgeRefineParams;
use unicalib_calib::frame::{CalibFrame, CameraDepthSource};
use unicalib_calib::oracle::OracleNoise;
use unicalib_calib::pipeline::PipelineOptions;
use unicalib_calib::pnp::PnpParams;
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_net::cascade::CascadePlan;
use unicalib_net::infer::{InferOptions, TestViews, DEFAULT_MAX_CORRECTION};
use unicalib_net::mono_depth::infer::LearnedDepthFiles;
use unicalib_net::mono_depth::LearnedDepth;

/// Where the flow comes from.
#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
pub enum FlowChoice {
    /// Ground-truth flow (optionally with --noise-px and --outliers): everything but the network.
    Oracle,
    /// The UniCalib network cascade.
    Model,
}

/// Which networks run and how their predictions become an extrinsic (`--flow model`).
#[derive(clap::Args, Clone)]
pub struct CascadeArgs {
    /// A cascade manifest (`cascade.toml`: its stages' weights, passes, views and how it
    /// reads the camera depth) to run in place of the bundled weights/cascade.toml;
    /// weights/ideal/cascade.toml is the cascade trained in the ideal world.
    #[arg(long, conflicts_with = "weights")]
    pub cascade: Option<PathBuf>,
    /// The first network's weights (default: the bundled cascade, weights/cascade.toml).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// The networks of the later passes, which refine the first one's estimate, in order
    /// (repeat the flag; default, with no --weights: the bundled cascade's later stages).
    #[arg(long)]
    pub refine_weights: Vec<PathBuf>,
    /// Run the first network alone.
    #[arg(long)]
    pub no_refine: bool,
    /// Network + PnP passes (each re-projects with the previous estimate; at least one per
    /// network, later passes repeat the last network). Default: the bundled cascade's
    /// manifest, one per network for any other cascade.
    #[arg(long)]
    pub passes: Option<usize>,
    /// Test-time views (centre, flip, sides, sides-flip; see unicalib_net::infer::TestViews)
    /// in the last --view-passes passes. Default: the manifest's, the trained window otherwise.
    #[arg(long)]
    pub views: Option<TestViews>,
    /// How many of the last passes use --views (default: all of them when --views is given).
    #[arg(long)]
    pub view_passes: Option<usize>,
    /// Update iterations per network pass (default: each network's configured count).
    #[arg(long)]
    pub iters: Option<usize>,
    /// Drop matches whose predicted outlier probability (alpha; with the mixture loss, the
    /// wide component's weight) is above this, in every pass (1 keeps all). Only networks
    /// trained with the mixture's learned component alive (the `-mix` lineage) predict a
    /// usable alpha.
    #[arg(long, default_value_t = 1.0)]
    pub max_alpha: f64,
    /// Do not weight matches by the predicted variance in the refinement.
    #[arg(long)]
    pub no_variance_weights: bool,
    /// The estimated correction must lie within this multiple of the range the first network
    /// was trained on (the range the initial error is assumed to lie in), on every axis, or
    /// the sample is a failure instead of a wild estimate (`inf`: no check).
    #[arg(long, default_value_t = DEFAULT_MAX_CORRECTION)]
    pub max_correction: f64,
    /// Drop a later pass's step that lies beyond this multiple of its stage's training range
    /// on any axis (the next pass starts from the estimate before it; `inf`: keep every step).
    #[arg(long, default_value_t = f64::INFINITY)]
    pub max_pass_step: f64,
    /// The first N passes correct the rotation only: their PnP's translation is dropped
    /// (default: the bundled cascade's, weights/cascade.toml; 0 for other weights).
    #[arg(long)]
    pub rotation_only_passes: Option<usize>,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    pub device: String,
}

/// What runs around the network's passes.
#[derive(clap::Args, Clone)]
pub struct RefineArgs {
    /// Keep the network's estimate: no depth-edge refinement after the passes (by default the
    /// estimate is refined by matching LiDAR range boundaries to the camera depth's edges at
    /// full resolution, see unicalib_calib::edges).
    #[arg(long)]
    pub no_edge_refine: bool,
    /// The depth-edge refinement's settings: a preset (`default`: chosen for networks whose
    /// passes end within a few centimetres, on the camera depth they were trained on;
    /// `realistic`: chosen on validation with a realistic estimator's depth, where the passes
    /// end decimetres off: a wider search and prior) or a TOML file of
    /// unicalib_calib::edges::EdgeRefineParams fields (missing ones take the defaults).
    /// Default: the bundled cascade's (weights/cascade.toml), `default` for other weights.
    #[arg(long)]
    pub edge_params: Option<PathBuf>,
    /// Use the sweeps as measured: no compensation of the rig's motion during each sweep (by
    /// default, where a sequence has per-point times and poses, each pass moves the points to
    /// the camera's exposure under its estimate, see unicalib_calib::depth::deskew).
    #[arg(long)]
    pub no_deskew: bool,
    /// Move the camera depth's boundaries onto the camera image's intensity edges before the
    /// networks and the edge step read them, where a frame has its image (a monocular
    /// estimator spreads the nearer surface a few pixels over the farther one; see
    /// unicalib_calib::depth::guided). The bundled cascade does by default
    /// (weights/cascade.toml); other weights do not unless asked.
    #[arg(long)]
    pub guided_boundaries: bool,
    /// Read the camera depth as the estimator gives it, without the image's guidance.
    #[arg(long, conflicts_with_all = ["guided_boundaries", "guided_params"])]
    pub no_guided_boundaries: bool,
    /// A TOML file of unicalib_calib::depth::guided::GuidedBoundaries fields (missing ones
    /// take the defaults); implies --guided-boundaries.
    #[arg(long)]
    pub guided_params: Option<PathBuf>,
}

impl RefineArgs {
    /// The image-guided boundaries' settings, if the flags ask for them or, where they say
    /// nothing, `by_default` (the cascade's [`CascadePlan::guided_boundaries`], or a command's
    /// own default).
    pub fn guided(&self, by_default: bool) -> Result<Option<GuidedBoundaries>> {
        if self.no_guided_boundaries {
            return Ok(None);
        }
        match &self.guided_params {
            None => Ok((self.guided_boundaries || by_default).then_some(GuidedBoundaries::DEFAULT)),
            Some(f) => {
                let what = || format!("--guided-params {}", f.display());
                let text = std::fs::read_to_string(f)
                    .with_context(|| format!("cannot read {}", what()))?;
                let p: GuidedBoundaries = toml::from_str(&text).with_context(what)?;
                p.validate().with_context(what)?;
                Ok(Some(p))
            }
        }
    }
}

/// Where rendered frames' camera depth comes from, for `eval` and `selftest`.
#[derive(clap::Args)]
pub struct CameraDepthArgs {
    /// `emulated`: the ground truth through each network's emulated estimator (or
    /// `--camera-depth-error`); `learned`: the learned camera depth predicts it from the
    /// rendered image (no ground truth enters; `unicalib train-depth`).
    #[arg(long, value_enum, default_value = "emulated")]
    pub camera_depth: CameraDepthKind,
    /// The learned camera depth's weights (default: the bundled
    /// weights/mono-depth.safetensors).
    #[arg(long)]
    pub camera_depth_weights: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraDepthKind {
    Emulated,
    Learned,
}

impl CameraDepthArgs {
    /// The learned network, when `--camera-depth learned` asks for it.
    pub fn learned(&self) -> Result<Option<LearnedDepth>> {
        match (self.camera_depth, &self.camera_depth_weights) {
            (CameraDepthKind::Emulated, Some(_)) => {
                bail!("--camera-depth-weights is for --camera-depth learned")
            }
            (CameraDepthKind::Emulated, None) => Ok(None),
            (CameraDepthKind::Learned, w) => Ok(Some(learned_depth(w.as_deref())?)),
        }
    }
}

/// The learned camera depth from `weights`, or the bundled one.
pub fn learned_depth(weights: Option<&Path>) -> Result<LearnedDepth> {
    Ok(match weights {
        Some(w) => LearnedDepth::load(w, Device::Cpu)?,
        None => LearnedDepth::bundled(Device::Cpu)?,
    })
}

/// Frame `i` of a rendered sequence with the learned camera depth in place of the ground
/// truth (also for the edge step: the area-averaged ground truth goes).
pub fn with_learned_depth(
    mut frame: CalibFrame,
    layout: &SequenceLayout,
    i: u32,
    net: &LearnedDepth,
) -> Result<CalibFrame> {
    let camera = frame.camera;
    let files = LearnedDepthFiles {
        model: net,
        layout,
        camera,
    };
    frame.depth = CameraDepthSource::Given(files.depth(i, camera.width, camera.height)?);
    frame.depth_area = None;
    Ok(frame)
}

/// The flow, the networks and the solver, for `calibrate` and `eval`.
#[derive(clap::Args, Clone)]
pub struct FlowArgs {
    /// Where the flow comes from (default: model if --weights or --refine-weights is given,
    /// else oracle).
    #[arg(long, value_enum)]
    pub flow: Option<FlowChoice>,
    /// Gaussian noise added to oracle flow, pixels (1 sigma per component).
    #[arg(long, default_value_t = 0.0)]
    pub noise_px: f64,
    /// Fraction of oracle correspondences replaced by outliers (+-30 px).
    #[arg(long, default_value_t = 0.0)]
    pub outliers: f64,
    /// RANSAC inlier threshold, pixels (default: 3 with oracle flow; with the network, its
    /// own default at the network's resolution, unicalib_net::infer::model_pnp_params).
    #[arg(long)]
    pub threshold_px: Option<f64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub cascade: CascadeArgs,
    #[command(flatten)]
    pub refine: RefineArgs,
}

impl CascadeArgs {
    /// The networks, coarse first, with their default passes and views.
    pub fn plan(&self) -> Result<CascadePlan> {
        Ok(CascadePlan::choose(
            self.cascade.as_deref(),
            self.weights.as_deref(),
            &self.refine_weights,
            self.no_refine,
        )?)
    }

    /// The inference options these flags and `refine` ask for, for the cascade `plan`.
    pub fn infer_options(&self, plan: &CascadePlan, refine: &RefineArgs) -> Result<InferOptions> {
        if !(0.0..=1.0).contains(&self.max_alpha) {
            bail!("--max-alpha must be in [0, 1]");
        }
        if self.iters == Some(0) {
            bail!("--iters must be at least 1");
        }
        let passes = self.passes.unwrap_or(plan.passes);
        if passes == 0 {
            bail!("--passes must be at least 1");
        }
        let all = passes.max(plan.weights.len());
        let (views, view_passes) = test_views(self.views, self.view_passes, all, plan)?;
        let rotation_only_passes = self
            .rotation_only_passes
            .unwrap_or(plan.rotation_only_passes);
        if rotation_only_passes >= all {
            bail!("--rotation-only-passes {rotation_only_passes} leaves none of the {all} passes to correct the translation");
        }
        Ok(InferOptions {
            max_alpha: self.max_alpha,
            variance_weights: !self.no_variance_weights,
            passes,
            iters: self.iters,
            views,
            view_passes,
            max_correction: max_correction(self.max_correction)?,
            max_pass_step: max_correction(self.max_pass_step)?,
            rotation_only_passes,
            edge_refine: edge_params(
                refine.no_edge_refine,
                refine.edge_params.as_deref(),
                plan.edge_refine,
            )?,
            deskew: !refine.no_deskew,
        })
    }

    pub fn device(&self) -> Result<Device> {
        parse_device(&self.device)
    }
}

impl FlowArgs {
    pub fn source(&self) -> FlowChoice {
        let c = &self.cascade;
        self.flow.unwrap_or(
            if c.cascade.is_some() || c.weights.is_some() || !c.refine_weights.is_empty() {
                FlowChoice::Model
            } else {
                FlowChoice::Oracle
            },
        )
    }

    /// The pipeline around the oracle flow: `--passes` (default 1), the edge step and motion
    /// compensation as for the network; it has no trained range to bound.
    pub fn oracle_options(&self) -> Result<PipelineOptions> {
        let passes = self.cascade.passes.unwrap_or(1);
        if passes == 0 {
            bail!("--passes must be at least 1");
        }
        let r = &self.refine;
        Ok(PipelineOptions {
            passes,
            max_correction: max_correction(self.cascade.max_correction)?,
            max_pass_step: None,
            rotation_only_passes: 0,
            edge_refine: edge_params(
                r.no_edge_refine,
                r.edge_params.as_deref(),
                Default::default(),
            )?,
            deskew: !r.no_deskew,
        })
    }

    pub fn noise(&self) -> Result<OracleNoise> {
        if !(0.0..=1.0).contains(&self.outliers) || self.noise_px.is_nan() || self.noise_px < 0.0 {
            bail!("--outliers must be in [0, 1] and --noise-px non-negative");
        }
        Ok(OracleNoise {
            noise_px: self.noise_px,
            outlier_fraction: self.outliers,
            outlier_px: 30.0,
            seed: self.seed,
        })
    }

    pub fn pnp(&self) -> Result<PnpParams> {
        let base = match self.source() {
            FlowChoice::Model => unicalib_net::infer::model_pnp_params(),
            FlowChoice::Oracle => PnpParams::default(),
        };
        let p = PnpParams {
            threshold_px: self.threshold_px.unwrap_or(base.threshold_px),
            seed: self.seed,
            ..base
        };
        // Checked here too, so that an evaluation fails at once instead of in every sample.
        p.validate().context("--threshold-px")?;
        Ok(p)
    }
}

/// `--views` and `--view-passes`: views the user names apply to every pass (`all_passes`)
/// unless `--view-passes` says how many of the last; without `--views`, the plan's.
fn test_views(
    views: Option<TestViews>,
    view_passes: Option<usize>,
    all_passes: usize,
    plan: &CascadePlan,
) -> Result<(TestViews, usize)> {
    if view_passes == Some(0) {
        bail!("--view-passes must be at least 1 (--views centre looks at the trained window only)");
    }
    Ok(match views {
        Some(v) => (v, view_passes.unwrap_or(all_passes)),
        None => (plan.views, view_passes.unwrap_or(plan.view_passes)),
    })
}

pub fn parse_device(s: &str) -> Result<Device> {
    match s {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            if !unicalib_net::libtorch_has_cuda_library() {
                bail!("--device cuda: this binary is linked against the CPU-only libtorch (build the CUDA one with `make build-cuda`: target-cuda/release/unicalib)");
            }
            if !tch::Cuda::is_available() {
                bail!("--device cuda: libtorch has CUDA but sees no CUDA device (no NVIDIA GPU, or its driver is not loaded)");
            }
            Ok(Device::Cuda(0))
        }
        other => bail!("unknown device {other:?} (cpu or cuda)"),
    }
}

/// `--max-correction`: a positive multiple of the first network's trained range, `inf` for no
/// check.
pub fn max_correction(k: f64) -> Result<Option<f64>> {
    match k {
        k if k == f64::INFINITY => Ok(None),
        k if k > 0.0 && k.is_finite() => Ok(Some(k)),
        _ => bail!(
            "--max-correction must be a positive multiple of the trained range (or inf), not {k}"
        ),
    }
}

/// `--no-edge-refine` / `--edge-params FILE`: the depth-edge refinement's settings, if any
/// (on by default, with `default_params` where no file or preset is named).
pub fn edge_params(
    off: bool,
    file: Option<&Path>,
    default_params: EdgeRefineParams,
) -> Result<Option<EdgeRefineParams>> {
    match file {
        Some(_) if off => bail!("--edge-params and --no-edge-refine contradict each other"),
        None if off => Ok(None),
        None => Ok(Some(default_params)),
        Some(f) => {
            if let Some(p) = EdgeRefineParams::preset(&f.to_string_lossy()) {
                return Ok(Some(p));
            }
            let text = std::fs::read_to_string(f)
                .with_context(|| format!("cannot read --edge-params {}", f.display()))?;
            let p: EdgeRefineParams =
                toml::from_str(&text).with_context(|| format!("--edge-params {}", f.display()))?;
            p.validate()
                .with_context(|| format!("--edge-params {}", f.display()))?;
            Ok(Some(p))
        }
    }
}

/// The emulated estimator's error model named by `--camera-depth-error`: a preset
/// (`MonoDepthErrorModel::PRESETS`) or a TOML file of [`MonoDepthErrorModel`] fields.
pub fn camera_depth_error(s: &str) -> Result<MonoDepthErrorModel> {
    if let Some(m) = MonoDepthErrorModel::preset(s) {
        return Ok(m);
    }
    let text = std::fs::read_to_string(s).with_context(|| {
        format!(
            "--camera-depth-error {s:?}: not a preset ({}) or a readable TOML file",
            MonoDepthErrorModel::PRESETS.join(", ")
        )
    })?;
    toml::from_str(&text)
        .with_context(|| format!("--camera-depth-error {s}: not a camera depth error model"))
}

/// Makes `dir` (the command's `--out`) and proves it writable with a probe file, so that a
/// command finds an output folder it cannot write before its work, not after.
pub fn writable_out_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("--out {}: cannot create the folder", dir.display()))?;
    let probe = dir.join(format!(".unicalib-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .with_context(|| format!("--out {}: the folder is not writable", dir.display()))?;
    std::fs::remove_file(&probe)
        .with_context(|| format!("--out {}: cannot remove {}", dir.display(), probe.display()))?;
    Ok(())
}

/// `--scene`, or the bundled scene where none is given.
pub fn scene_or_bundled(scene: Option<PathBuf>) -> Result<PathBuf> {
    match scene {
        Some(s) => Ok(s),
        None => Ok(unicalib_core::bundled::scene()?),
    }
}

/// `--rig FILE`, or the default KITTI-like rig.
pub fn rig_file(path: Option<&Path>) -> Result<unicalib_sim::rig_file::RigFile> {
    match path {
        Some(p) => unicalib_sim::rig_file::RigFile::load(p),
        None => Ok(Default::default()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_refinement_is_on_by_default_and_its_settings_file_is_checked() {
        let dir = tempfile::tempdir().unwrap();
        let (good, bad) = (dir.path().join("good.toml"), dir.path().join("bad.toml"));
        std::fs::write(&good, "search_px = 2.5\n").unwrap();
        std::fs::write(&bad, "serch_px = 2.5\n").unwrap();
        let d = EdgeRefineParams::DEFAULT;
        assert_eq!(edge_params(false, None, d).unwrap(), Some(d));
        let r = EdgeRefineParams::REALISTIC;
        assert_eq!(
            edge_params(false, None, r).unwrap(),
            Some(r),
            "the cascade's default"
        );
        assert_eq!(edge_params(true, None, d).unwrap(), None);
        let p = edge_params(false, Some(&good), r).unwrap().unwrap();
        assert_eq!((p.search_px, p.min_matches), (2.5, 30));
        let e = format!("{:#}", edge_params(false, Some(&bad), d).unwrap_err());
        assert!(e.contains("serch_px"), "{e}");
        assert!(
            edge_params(true, Some(&good), d).is_err(),
            "contradicting flags"
        );
        assert!(edge_params(false, Some(&dir.path().join("none.toml")), d).is_err());
        let realistic = edge_params(false, Some(Path::new("realistic")), d).unwrap();
        assert_eq!(realistic, Some(EdgeRefineParams::REALISTIC));
        let default = edge_params(false, Some(Path::new("default")), r).unwrap();
        assert_eq!(default, Some(EdgeRefineParams::DEFAULT));
    }

    #[test]
    fn max_correction_is_a_positive_multiple_or_inf_for_no_check() {
        assert_eq!(max_correction(2.0).unwrap(), Some(2.0));
        assert_eq!(max_correction(f64::INFINITY).unwrap(), None);
        for bad in [0.0, -1.0, f64::NAN, f64::NEG_INFINITY] {
            let e = max_correction(bad).unwrap_err().to_string();
            assert!(e.contains("--max-correction"), "{e}");
        }
    }

    #[test]
    fn camera_depth_error_is_a_preset_or_a_strict_toml_file() {
        assert_eq!(
            camera_depth_error("perfect").unwrap(),
            MonoDepthErrorModel::perfect()
        );
        assert_eq!(
            camera_depth_error("default").unwrap(),
            MonoDepthErrorModel::default()
        );
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("e.toml");
        std::fs::write(&f, "scale_sigma = 0.1\n").unwrap();
        let m = camera_depth_error(f.to_str().unwrap()).unwrap();
        assert_eq!(m.scale_sigma, 0.1);
        assert_eq!(
            m.noise_rel_sigma,
            MonoDepthErrorModel::default().noise_rel_sigma
        );
        std::fs::write(&f, "scale_sigmaa = 0.1\n").unwrap();
        let e = format!("{:#}", camera_depth_error(f.to_str().unwrap()).unwrap_err());
        assert!(e.contains("scale_sigmaa"), "a typo is named: {e}");
        let e = format!("{:#}", camera_depth_error("no-such-file.toml").unwrap_err());
        assert!(e.contains("or a readable TOML file"), "{e}");
    }

    #[test]
    fn views_come_from_the_flags_or_else_from_the_cascade_plan() {
        let bundled = CascadePlan::choose(None, None, &[], false).unwrap();
        let other = CascadePlan::choose(None, Some(Path::new("a")), &[], false).unwrap();
        assert_eq!(
            test_views(None, None, 7, &bundled).unwrap(),
            (bundled.views, bundled.view_passes)
        );
        assert_eq!(
            test_views(Some(TestViews::Flip), None, 7, &bundled).unwrap(),
            (TestViews::Flip, 7)
        );
        assert_eq!(
            test_views(Some(TestViews::Flip), Some(2), 3, &other).unwrap(),
            (TestViews::Flip, 2)
        );
        assert_eq!(
            test_views(None, None, 1, &other).unwrap(),
            (TestViews::Centre, 0)
        );
        assert!(test_views(Some(TestViews::Sides), Some(0), 7, &bundled).is_err());
    }
}
