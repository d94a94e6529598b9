//! The network cascade as a flow source of the pipeline ([`CascadeFlow`], `unicalib_calib::pipeline`).
//!
//! Each LiDAR pixel p (point X in the T_init camera frame) gives the match (X, pi(X) + mu(p)).
//! Matches are filtered by the predicted outlier probability and weighted by the inverse of
//! the predicted Laplace scale in the refinement (the authors' code uses neither; the paper's
//! distribution makes both natural). PnP + RANSAC then gives the correction dT.
use super::config::DataConfig;
use super::data::collate;
use super::loss::{learned_log_var, LossKind};
use super::metrics::{flow_metrics, FlowMetrics};
use super::model::{CameraFeatureCache, Prediction, UniCalibNet};
use crate::error::NetError;
use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::time::Instant;
use tch::{Device, Tensor};
use unicalib_calib::depth::camera_depth::MonoDepthErrorModel;
use unicalib_calib::depth::projection::NO_POINT;
use unicalib_calib::edges::EdgeRefineParams;
use unicalib_calib::eval::{evaluate, Protocol, SampleResult};
use unicalib_calib::flow::{flip_flow, flip_map};
use unicalib_calib::frame::CalibFrame;
use unicalib_calib::perturb::{PerturbRange, Perturbation};
use unicalib_calib::pipeline::{
    self, frame_seed, Calibration, FlowReport, FlowSource, PassMatches, PassQuery, PipelineError,
    PipelineOptions, SourceError, StageTimes,
};
use unicalib_calib::pnp::{Correspondence, PnpParams};
use unicalib_calib::sample::{camera_depth_at, make_sample_with_depth, Sample, View};

/// PnP + RANSAC settings for the network's matches: a 3 px inlier threshold at the network's
/// resolution (the authors' 8 px, OpenCV's default, measured worse here: docs/log/2026-12-15.md) and
/// a lower minimum inlier ratio, since a learned flow has far more gross errors than the oracle.
pub fn model_pnp_params() -> PnpParams {
    PnpParams {
        threshold_px: 3.0,
        min_inlier_ratio: 0.05,
        ..PnpParams::default()
    }
}

/// How predictions become an extrinsic: which matches, weighted how, in how many passes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InferOptions {
    /// Drop matches whose predicted outlier probability is above this (1 keeps all).
    pub max_alpha: f64,
    /// Weight matches by 1 / b (b = sqrt(sigma^2 / 2), the Laplace scale; for the mixture,
    /// its mean absolute error: [`PixelPrediction::log_var`]) in the refinement.
    pub variance_weights: bool,
    /// Network + PnP passes: each pass re-projects the LiDAR with the previous estimate and
    /// corrects what is left (the residual is smaller, so the network sees easier flow). Pass
    /// i runs the cascade's network i (the last one again when there are more passes than
    /// networks); a cascade of n networks runs at least n passes.
    pub passes: usize,
    /// Update iterations per network pass (None: each network's configured count). Like
    /// RAFT's, the recurrent update can run longer at test time than it was trained for.
    pub iters: Option<usize>,
    /// What the network looks at in the last `view_passes` passes (the others look at the
    /// trained centre-bottom window once).
    pub views: TestViews,
    /// How many of the last passes use `views`.
    pub view_passes: usize,
    /// The estimated correction must lie within this multiple of the range the first network
    /// was trained on, per axis (None: no check); beyond it the sample is a failure
    /// ([`CalibFailure::BeyondTrainedRange`]). That range is what the initial error is assumed
    /// to lie in, so a correction far beyond it is wrong whatever the flow says: a network
    /// asked about a view it cannot read (a truck filling the frame, an unseen sensor) can
    /// still find a consistent, wildly wrong flow, and RANSAC agrees with it.
    pub max_correction: Option<f64>,
    /// Each later pass's step must lie within this multiple of its stage's training range
    /// ([`PipelineOptions::max_pass_step`]; None: every step kept).
    #[serde(default)]
    pub max_pass_step: Option<f64>,
    /// The first this many passes correct the rotation only
    /// ([`PipelineOptions::rotation_only_passes`]).
    #[serde(default)]
    pub rotation_only_passes: usize,
    /// After the passes, refine the estimate on depth edges at full resolution
    /// ([`unicalib_calib::edges`]) with these settings (None: the network's estimate is final).
    #[serde(default)]
    pub edge_refine: Option<EdgeRefineParams>,
    /// Compensate each frame's sweep for the rig's motion, where the frame has it
    /// ([`CalibFrame::sweep`]), under each pass's estimate ([`unicalib_calib::depth::deskew`]).
    #[serde(default)]
    pub deskew: bool,
}

impl Default for InferOptions {
    fn default() -> Self {
        InferOptions {
            max_alpha: 1.0,
            variance_weights: true,
            passes: 1,
            iters: None,
            views: TestViews::Centre,
            view_passes: 0,
            max_correction: Some(DEFAULT_MAX_CORRECTION),
            max_pass_step: None,
            rotation_only_passes: 0,
            edge_refine: None,
            deskew: false,
        }
    }
}

/// [`InferOptions::max_correction`]'s default: twice the trained range. No estimate of the
/// ideal-world cascade on `datasets/val` or in the selftest came near it; a truck filling the
/// view gave 78 m (docs/log/2026-12-15.md, "Frames that cannot be calibrated").
pub const DEFAULT_MAX_CORRECTION: f64 = 2.0;

/// Test-time views: more looks at one frame in one pass, whose matches all go into the pass's
/// one PnP. Every look is at the size the networks were trained at (a larger window is worse:
/// docs/log/2026-12-15.md); a pass's looks run as one batch ([`predict_batch`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TestViews {
    /// The centre-bottom window, as trained (one look).
    #[default]
    Centre,
    /// The centre window and its mirror image: the mirrored prediction is flipped back and
    /// averaged pixel by pixel with the direct one, which cancels the network's left-right
    /// biases (two looks).
    Flip,
    /// Two windows at the image's left and right edges instead of the centre one: the whole
    /// width, so points farther from the principal point, whose flow carries the translation
    /// along the optical axis (two looks).
    Sides,
    /// Both side windows, each averaged with its mirror image (four looks).
    SidesFlip,
}

impl TestViews {
    pub const NAMES: &'static [&'static str] = &["centre", "flip", "sides", "sides-flip"];

    /// The windows to look through (each flip-averaged when [`TestViews::flips`]), given the
    /// trained `centre` window of a `width`-pixel image and `crop_width`-pixel windows.
    /// A window within one feature cell (8 pixels) of the whole width has no sides to add.
    pub fn windows(self, centre: View, width: u32, crop_width: u32) -> Vec<View> {
        let whole_width = width.saturating_sub(crop_width) < 8;
        match self {
            TestViews::Centre | TestViews::Flip => vec![centre],
            TestViews::Sides | TestViews::SidesFlip if whole_width => vec![centre],
            TestViews::Sides | TestViews::SidesFlip => vec![
                View { x0: 0, ..centre },
                View {
                    x0: width.saturating_sub(crop_width),
                    ..centre
                },
            ],
        }
    }

    /// Whether each window is also seen mirrored.
    pub fn flips(self) -> bool {
        matches!(self, TestViews::Flip | TestViews::SidesFlip)
    }
}

impl std::str::FromStr for TestViews {
    type Err = NetError;
    fn from_str(s: &str) -> Result<Self, NetError> {
        match s {
            "centre" | "center" => Ok(TestViews::Centre),
            "flip" => Ok(TestViews::Flip),
            "sides" => Ok(TestViews::Sides),
            "sides-flip" => Ok(TestViews::SidesFlip),
            other => Err(NetError::Config {
                origin: "test-time views".into(),
                reason: format!(
                    "unknown {other:?} (expected one of {})",
                    TestViews::NAMES.join(", ")
                ),
            }),
        }
    }
}

impl std::fmt::Display for TestViews {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TestViews::Centre => "centre",
            TestViews::Flip => "flip",
            TestViews::Sides => "sides",
            TestViews::SidesFlip => "sides-flip",
        })
    }
}

/// One prediction as plain per-pixel vectors (batch element 0).
#[derive(Clone, Debug)]
pub struct PixelPrediction {
    pub flow: Vec<[f32; 2]>,
    /// log sigma^2 of the predicted error distribution, as one Laplace per component; for a
    /// network trained with the mixture, of the Laplace with the mixture's mean absolute
    /// error `(1 - alpha) * 1 + alpha * b` (b of the learned component).
    pub log_var: Vec<f32>,
    /// The outlier probability (the mixture's weight of its wide component).
    pub alpha: Vec<f32>,
}

impl PixelPrediction {
    /// Batch element 0 of `p`, read as `loss` trained it (see [`learned_log_var`]).
    pub fn from_prediction(p: &Prediction, loss: LossKind, log_var_range: (f64, f64)) -> Self {
        let to_vec = |t: &Tensor| {
            Vec::<f32>::try_from(t.flatten(0, -1).to_device(Device::Cpu)).unwrap_or_default()
        };
        let f = p.flow.get(0);
        let (u, v) = (to_vec(&f.get(0)), to_vec(&f.get(1)));
        let alpha = p.alpha_logit().sigmoid();
        let mut log_var = learned_log_var(loss, p, log_var_range);
        if loss == LossKind::Mixture {
            // b = sqrt(sigma^2 / 2); the fixed component's b is 1.
            let b = (&log_var * 0.5).exp() * std::f64::consts::FRAC_1_SQRT_2;
            let mean_abs: Tensor = (1.0 - &alpha) + &alpha * b;
            log_var = (mean_abs.square() * 2.0).log();
        }
        PixelPrediction {
            flow: u.into_iter().zip(v).map(|(a, b)| [a, b]).collect(),
            log_var: to_vec(&log_var.get(0)),
            alpha: to_vec(&alpha.get(0)),
        }
    }

    /// The prediction for a mirrored input mapped back onto the unmirrored pixels: the maps
    /// flip left to right and the horizontal flow changes sign.
    pub fn unflip(self, width: u32) -> Self {
        PixelPrediction {
            flow: flip_flow(&self.flow, width),
            log_var: flip_map(&self.log_var, width),
            alpha: flip_map(&self.alpha, width),
        }
    }

    /// The pixel-by-pixel mean of two predictions of the same pixels (flow, log-variance and
    /// alpha).
    pub fn average(&self, other: &Self) -> Self {
        let mean = |a: f32, b: f32| 0.5 * (a + b);
        PixelPrediction {
            flow: (self.flow.iter().zip(&other.flow))
                .map(|(a, b)| [mean(a[0], b[0]), mean(a[1], b[1])])
                .collect(),
            log_var: (self.log_var.iter().zip(&other.log_var))
                .map(|(&a, &b)| mean(a, b))
                .collect(),
            alpha: (self.alpha.iter().zip(&other.alpha))
                .map(|(&a, &b)| mean(a, b))
                .collect(),
        }
    }
}

/// Matches from a predicted flow at every LiDAR pixel of an (unflipped) sample.
pub fn model_correspondences(
    s: &Sample,
    pred: &PixelPrediction,
    filter: &InferOptions,
) -> Vec<Correspondence> {
    let fs = &s.flow_sample;
    let mut out = vec![];
    for (k, &i) in fs.sparse.index.iter().enumerate() {
        if i == NO_POINT || f64::from(pred.alpha[k]) > filter.max_alpha {
            continue;
        }
        let x = fs.points_init[i as usize];
        let Some(a) = s.camera.project(x, 0.1) else {
            continue;
        };
        let f = pred.flow[k];
        let weight = if filter.variance_weights {
            // b = sqrt(sigma^2 / 2); weight 1 / b, relative to the fixed component's b = 1.
            (-0.5 * (f64::from(pred.log_var[k]) - std::f64::consts::LN_2)).exp()
        } else {
            1.0
        };
        out.push(Correspondence {
            point: x,
            pixel: a + DVec2::new(f[0] as f64, f[1] as f64),
            weight: weight.clamp(1e-3, 1e3),
        });
    }
    out
}

/// The matches of one frame in one pass, through every test-time view.
pub struct ViewMatches {
    /// In the first window's pixels.
    pub matches: Vec<Correspondence>,
    /// The first window's camera: the PnP's.
    pub camera: unicalib_core::sensor::PinholeCamera,
    /// The flow metrics of each window's direct (unmirrored) look.
    pub flow: Vec<FlowMetrics>,
    /// The first window's sample and prediction (mirror-averaged when the views flip).
    pub first: Option<(Sample, PixelPrediction)>,
    pub match_ms: f64,
}

/// One look at a frame: its sample, the network's prediction and the flow metrics.
pub type Look = (Sample, PixelPrediction, FlowMetrics);

/// Looks at one frame through `views` (`look` makes the views' samples and predicts their
/// flow, all in one call so that it can batch them) and turns every window's prediction into
/// matches in the first window's pixels, so that one PnP with the first window's camera takes
/// them all.
pub fn view_matches(
    views: TestViews,
    centre: View,
    full_width: u32,
    crop_width: u32,
    opts: &InferOptions,
    look: &mut impl FnMut(&[View]) -> Result<Vec<Look>, NetError>,
) -> Result<ViewMatches, NetError> {
    let windows = views.windows(centre, full_width, crop_width);
    let x_ref = windows[0].x0;
    // Each window, then its mirror image when the views flip.
    let per_window = if views.flips() { 2 } else { 1 };
    let all: Vec<View> = windows
        .iter()
        .flat_map(|&w| [w, View { flip: true, ..w }].into_iter().take(per_window))
        .collect();
    let mut looks = look(&all)?.into_iter();
    let mut out: Option<ViewMatches> = None;
    for w in windows {
        let Some((s, mut pp, flow)) = looks.next() else {
            return Err(NetError::Data("a test-time view was not looked at".into()));
        };
        if views.flips() {
            let Some((_, mirrored, _)) = looks.next() else {
                return Err(NetError::Data("a mirrored view was not looked at".into()));
            };
            pp = pp.average(&mirrored.unflip(s.width));
        }
        let t = Instant::now();
        let dx = f64::from(w.x0) - f64::from(x_ref);
        let matches = model_correspondences(&s, &pp, opts)
            .into_iter()
            .map(|mut c| {
                c.pixel.x += dx;
                c
            });
        let o = out.get_or_insert_with(|| ViewMatches {
            matches: vec![],
            camera: s.camera,
            flow: vec![],
            first: None,
            match_ms: 0.0,
        });
        o.matches.extend(matches);
        o.match_ms += t.elapsed().as_secs_f64() * 1e3;
        o.flow.push(flow);
        if o.first.is_none() {
            o.first = Some((s, pp));
        }
    }
    out.ok_or_else(|| NetError::Data("no test-time view".into()))
}

/// The outcome of calibrating one sample with the network: the pipeline's
/// [`Calibration`], the flow metrics of the first pass, and its first sample and prediction
/// (for overlays).
#[derive(Clone, Debug)]
pub struct ModelCalibration {
    pub calibration: Calibration,
    pub flow: FlowMetrics,
    pub sample: Sample,
    pub prediction: PixelPrediction,
}

impl std::ops::Deref for ModelCalibration {
    type Target = Calibration;
    fn deref(&self) -> &Calibration {
        &self.calibration
    }
}

/// Runs the network on samples of one size in one batch (eval mode, no gradients, `iters`
/// update iterations or the configured count): each sample's last-iteration prediction and
/// flow metrics. One batch of several looks is faster on a CPU than one call per look; one
/// sample is a batch of one.
pub fn predict_batch(
    net: &UniCalibNet,
    samples: &[Sample],
    iters: Option<usize>,
    device: Device,
    cache: &mut CameraFeatureCache,
) -> Result<Vec<(Prediction, FlowMetrics)>, NetError> {
    if samples.is_empty() {
        return Ok(vec![]);
    }
    let batch = collate(samples, device);
    UniCalibNet::check_input(&batch.input)?;
    let iters = iters.unwrap_or(net.config.iters).max(1);
    let last = tch::no_grad(|| net.forward_last_cached(&batch.input, iters, cache));
    Ok((0..samples.len() as i64)
        .map(|i| {
            let one = |t: &Tensor| t.narrow(0, i, 1);
            let m = flow_metrics(&one(&last.flow), &one(&batch.flow), &one(&batch.valid));
            let p = Prediction {
                flow: one(&last.flow),
                info: one(&last.info),
            };
            (p, m)
        })
        .collect())
}

/// One network of a cascade with the data config it was trained with (its resolution,
/// completion and camera-depth model).
#[derive(Clone, Copy)]
pub struct Stage<'a> {
    pub net: &'a UniCalibNet,
    pub data: &'a DataConfig,
    /// The loss it was trained with: how its distribution channels read.
    pub loss: LossKind,
}

/// The data config each stage calibrates with: its own, looking at the first stage's window.
///
/// Every stage looks at the same part of the image (the first network's crop, in full-resolution
/// pixels: 960x320 for the bundled cascade), each at its own resolution, so a later stage at full
/// resolution sees the window of a half-resolution first stage with twice the pixels. A stage
/// trained on a larger window than that (in both directions, in full-resolution pixels) looks
/// at its own, as much of it as the image holds ([`fit_window`]).
pub fn stage_views(stages: &[Stage]) -> Result<Vec<DataConfig>, NetError> {
    let Some(first) = stages.first() else {
        return Err(NetError::Cascade("no network given".into()));
    };
    let d0 = first.data;
    let (w, h) = (d0.crop_width * d0.downscale, d0.crop_height * d0.downscale);
    stages
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let k = s.data.downscale;
            let (own_w, own_h) = (s.data.crop_width, s.data.crop_height);
            let wider = own_w * k >= w && own_h * k >= h;
            let (cw, ch) = if wider { (own_w, own_h) } else { (w / k, h / k) };
            let whole_cells = wider || w % k == 0 && h % k == 0;
            if !whole_cells || cw % 8 != 0 || ch % 8 != 0 || cw == 0 || ch == 0 {
                return Err(NetError::Cascade(format!(
                    "network {} sees the image at 1/{k} of its size, where the first network's {w}x{h} window (full-resolution pixels) is not a whole number of 8x8 cells",
                    i + 1
                )));
            }
            Ok(DataConfig {
                crop_width: cw,
                crop_height: ch,
                ..s.data.clone()
            })
        })
        .collect()
}

/// A stage's window clipped to the image at its resolution (whole 8x8 cells): a stage trained
/// on a window wider than the first stage's ([`stage_views`]) on a narrower image. Only the
/// later stages' windows are clipped ([`calibrate_frames`]): every one of them contains the
/// first stage's, and an image too small for that is an error when the first pass's sample is
/// made.
pub fn fit_window(data: &DataConfig, camera: &unicalib_core::sensor::PinholeCamera) -> DataConfig {
    let clip = |crop: u32, size: u32| {
        if crop > size {
            (size / 8 * 8).max(8)
        } else {
            crop
        }
    };
    DataConfig {
        crop_width: clip(data.crop_width, camera.width),
        crop_height: clip(data.crop_height, camera.height),
        ..data.clone()
    }
}

/// Calibrates one frame under a perturbation: depth generation, network, PnP, in passes
/// (`stages` is the cascade: coarse first; see [`InferOptions::passes`]).
pub fn calibrate_frame(
    stages: &[Stage],
    frame: &CalibFrame,
    p: &Perturbation,
    pnp: &PnpParams,
    opts: &InferOptions,
    seed: u64,
    device: Device,
) -> Result<ModelCalibration, NetError> {
    calibrate_frames(stages, &[frame], p, pnp, opts, seed, device)
}

/// Calibrates several frames of one rig together under one perturbation through the
/// pipeline ([`unicalib_calib::pipeline::calibrate`]) with the cascade as its flow source
/// ([`CascadeFlow`]): every pass runs the network on each frame and solves one PnP over all
/// their matches. That averages out the part of the flow errors that differs from frame to
/// frame, not a bias that every frame shares. The returned sample and prediction are the
/// first frame's (for overlays); flow metrics cover all frames' first pass.
pub fn calibrate_frames(
    stages: &[Stage],
    frames: &[&CalibFrame],
    p: &Perturbation,
    pnp: &PnpParams,
    opts: &InferOptions,
    seed: u64,
    device: Device,
) -> Result<ModelCalibration, NetError> {
    let mut source = CascadeFlow::new(stages, opts, device)?;
    let calibration = pipeline::calibrate(&mut source, frames, p, pnp, &opts.pipeline(), seed)
        .map_err(pipeline_error)?;
    let flow = source.flow_report().expect("at least one pass").flow;
    let (sample, prediction) = source.first.expect("at least one pass");
    Ok(ModelCalibration {
        calibration,
        flow,
        sample,
        prediction,
    })
}

/// A pipeline error as the network crate's: a source error is the cascade's own.
fn pipeline_error(e: PipelineError) -> NetError {
    match e {
        PipelineError::Source(e) => match e.downcast::<NetError>() {
            Ok(e) => *e,
            Err(e) => NetError::Data(e.to_string()),
        },
        e => NetError::Data(e.to_string()),
    }
}

impl InferOptions {
    /// What the pipeline around the network runs with.
    pub fn pipeline(&self) -> PipelineOptions {
        PipelineOptions {
            passes: self.passes,
            max_correction: self.max_correction,
            max_pass_step: self.max_pass_step,
            rotation_only_passes: self.rotation_only_passes,
            edge_refine: self.edge_refine,
            deskew: self.deskew,
        }
    }
}

/// The network cascade as a flow source: pass i runs stage i (the last again past the end),
/// each at its own resolution over the first stage's window ([`stage_views`]), through the
/// test-time views of the last passes.
pub struct CascadeFlow<'a> {
    stages: &'a [Stage<'a>],
    opts: &'a InferOptions,
    device: Device,
    /// Each stage's data config over the first stage's window ([`stage_views`]).
    views: Vec<DataConfig>,
    /// The same, each later stage's window fitted to the frames' camera.
    stage_data: Vec<DataConfig>,
    /// Each frame's camera depth at the resolution (and estimator model) of the current stage:
    /// it does not depend on the estimate, so the passes at one resolution make it once.
    depths: Vec<Option<(u32, MonoDepthErrorModel, Vec<f32>)>>,
    /// The passes that repeat a stage encode each frame's camera depth once.
    camera_features: CameraFeatureCache,
    /// The first pass's flow metrics, one per frame and window.
    pub first_flow: Vec<FlowMetrics>,
    /// The first frame's first sample and prediction.
    pub first: Option<(Sample, PixelPrediction)>,
}

impl<'a> CascadeFlow<'a> {
    pub fn new(
        stages: &'a [Stage<'a>],
        opts: &'a InferOptions,
        device: Device,
    ) -> Result<Self, NetError> {
        let views = stage_views(stages)?;
        Ok(CascadeFlow {
            stage_data: views.clone(),
            views,
            stages,
            opts,
            device,
            depths: vec![],
            camera_features: CameraFeatureCache::default(),
            first_flow: vec![],
            first: None,
        })
    }

    fn pass_matches(
        &mut self,
        q: &PassQuery,
        times: &mut StageTimes,
    ) -> Result<PassMatches, NetError> {
        let (f, j, opts) = (q.frame, q.index, self.opts);
        let i = q.pass.min(self.stages.len() - 1);
        let (net, data) = (self.stages[i].net, &self.stage_data[i]);
        let stage_camera = f.camera_at(data);
        let view = View::centre_bottom(&stage_camera, data)?;
        let views = match q.pass >= q.passes.saturating_sub(opts.view_passes) {
            true => opts.views,
            false => TestViews::Centre,
        };
        let cached = self.depths[j]
            .as_ref()
            .is_some_and(|(k, model, _)| (*k, model) == (data.downscale, &data.mono_depth));
        if !cached {
            let t = Instant::now();
            let d = camera_depth_at(f, data, frame_seed(q.seed, j))?;
            times.camera_depth_ms += t.elapsed().as_secs_f64() * 1e3;
            self.depths[j] = Some((data.downscale, data.mono_depth.clone(), d));
        }
        let depth = &self.depths[j].as_ref().expect("made above").2;
        let (m, loss, device) = (&net.config, self.stages[i].loss, self.device);
        let features = &mut self.camera_features;
        let mut look = |vs: &[View]| -> Result<Vec<Look>, NetError> {
            let mut samples = vec![];
            for &v in vs {
                let s = make_sample_with_depth(f, q.residual, v, data, depth)?;
                times.projection_ms += s.times.projection_ms;
                times.completion_ms += s.times.completion_ms;
                times.camera_depth_ms += s.times.camera_depth_ms;
                samples.push(s);
            }
            let t = Instant::now();
            let preds = predict_batch(net, &samples, opts.iters, device, features)?;
            let range = (m.log_var_min, m.log_var_max);
            let looks = (samples.into_iter().zip(preds))
                .map(|(s, (p, flow))| (s, PixelPrediction::from_prediction(&p, loss, range), flow))
                .collect();
            times.network_ms += t.elapsed().as_secs_f64() * 1e3;
            Ok(looks)
        };
        let width = stage_camera.width;
        let looks = view_matches(views, view, width, data.crop_width, opts, &mut look)?;
        times.pnp_ms += looks.match_ms;
        if q.pass == 0 {
            self.first_flow.extend(looks.flow);
            if self.first.is_none() {
                self.first = looks.first;
            }
        }
        Ok(PassMatches {
            matches: looks.matches,
            camera: looks.camera,
        })
    }
}

impl FlowSource for CascadeFlow<'_> {
    fn min_passes(&self) -> usize {
        self.stages.len()
    }

    fn assumed_range(&self) -> Option<PerturbRange> {
        Some(self.stages[0].data.perturbation)
    }

    fn pass_range(&self, pass: usize) -> Option<PerturbRange> {
        Some(
            self.stages[pass.min(self.stages.len() - 1)]
                .data
                .perturbation,
        )
    }

    fn begin(&mut self, frames: &[&CalibFrame]) -> Result<(), SourceError> {
        // The frames share one camera: each later stage's window fits it once, for every pass.
        let camera = |d: &DataConfig| frames[0].camera_at(d);
        self.stage_data = (self.views.iter().enumerate())
            .map(|(i, d)| match i {
                0 => d.clone(),
                _ => fit_window(d, &camera(d)),
            })
            .collect();
        self.depths = vec![None; frames.len()];
        self.camera_features = CameraFeatureCache::default();
        (self.first_flow, self.first) = (vec![], None);
        Ok(())
    }

    fn flow_report(&mut self) -> Option<FlowReport> {
        let flow = match self.first_flow.as_slice() {
            [one] => *one,
            all => super::metrics::combine(all),
        };
        let (s, _) = self.first.as_ref()?;
        let fs = &s.flow_sample;
        let (mut e0, mut n0) = (0.0, 0usize);
        for (k, f) in fs.flow.iter().enumerate() {
            if fs.valid[k] {
                e0 += (f[0] as f64).hypot(f[1] as f64);
                n0 += 1;
            }
        }
        Some(FlowReport {
            flow,
            initial_epe: e0 / n0.max(1) as f64,
        })
    }

    fn matches(
        &mut self,
        q: &PassQuery,
        times: &mut StageTimes,
    ) -> Result<PassMatches, SourceError> {
        Ok(self.pass_matches(q, times)?)
    }

    fn edge_depth_model(&self) -> &MonoDepthErrorModel {
        // The last stage's estimator.
        &self
            .stage_data
            .last()
            .expect("at least one stage")
            .mono_depth
    }
}

/// Evaluates frames with the cascade ([`unicalib_calib::eval::evaluate`] with
/// [`CascadeFlow`]): `list[i]` for sample i, `per_frame` samples per calibration unit of one
/// frame or `joint` consecutive frames.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_frames(
    stages: &[Stage],
    frames: &[CalibFrame],
    list: &[Perturbation],
    per_frame: usize,
    joint: usize,
    pnp: &PnpParams,
    filter: &InferOptions,
    device: Device,
    on_sample: impl FnMut(usize, &Calibration),
) -> Result<Vec<SampleResult>, NetError> {
    let mut source = CascadeFlow::new(stages, filter, device)?;
    let protocol = Protocol {
        list,
        per_frame,
        joint,
        pnp,
        pipeline: &filter.pipeline(),
    };
    evaluate(&mut source, frames, &protocol, on_sample).map_err(pipeline_error)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StageConfig;
    use unicalib_calib::frame::CameraDepthSource;
    use unicalib_calib::metrics::calib_error;
    use unicalib_calib::pnp::solve_pnp_ransac;
    use unicalib_core::hash::Rng;

    /// A KITTI-camera frame of points all around (in front of the camera: x forward in the
    /// LiDAR frame) with flat camera depth.
    fn frame() -> CalibFrame {
        let (cam, gt) = unicalib_core::sensor::kitti_00::kitti_00_camera();
        let mut rng = Rng::new(5);
        let points = (0..20_000)
            .map(|_| {
                let x = rng.range(4.0, 40.0);
                [
                    x as f32,
                    rng.range(-1.5 * x, 1.5 * x) as f32,
                    rng.range(-1.7, 2.5) as f32,
                    0.5,
                ]
            })
            .collect();
        let depth = vec![10.0; (cam.width * cam.height) as usize];
        CalibFrame::new(
            "synthetic".into(),
            0,
            points,
            &cam,
            gt,
            CameraDepthSource::Emulate(depth),
        )
        .unwrap()
    }

    #[test]
    fn a_mixture_prediction_reads_as_its_mean_absolute_error() {
        // Raw ln 3: the wide component's log-variance is ln 2 + softplus(ln 3) = ln 8, b = 2;
        // alpha = 0.5: mean absolute error 0.5 * 1 + 0.5 * 2 = 1.5 per component, read as one
        // Laplace of b = 1.5 (sigma^2 = 4.5). The other losses read the clamped channel.
        let p = Prediction {
            flow: Tensor::from_slice(&[1.0f32, -2.0]).view([1, 2, 1, 1]),
            info: Tensor::from_slice(&[3f32.ln(), 0.0]).view([1, 2, 1, 1]),
        };
        let m = PixelPrediction::from_prediction(&p, LossKind::Mixture, (-4.0, 10.0));
        assert!((m.log_var[0] - 4.5f32.ln()).abs() < 1e-5, "{:?}", m.log_var);
        assert!((m.alpha[0] - 0.5).abs() < 1e-6);
        assert_eq!(m.flow, vec![[1.0, -2.0]]);
        let n = PixelPrediction::from_prediction(&p, LossKind::Nll, (-4.0, 10.0));
        assert!((n.log_var[0] - 3f32.ln()).abs() < 1e-6);
        let n = PixelPrediction::from_prediction(&p, LossKind::Nll, (-4.0, 0.5));
        assert!((n.log_var[0] - 0.5).abs() < 1e-6, "clamped above");
    }

    #[test]
    fn test_views_parse_and_print_their_names() {
        for name in TestViews::NAMES {
            let v: TestViews = name.parse().unwrap();
            assert_eq!(v.to_string(), *name);
        }
        let e = "side".parse::<TestViews>().unwrap_err().to_string();
        assert!(e.contains("\"side\"") && e.contains("sides-flip"), "{e}");
    }

    #[test]
    fn side_windows_cover_the_whole_width() {
        let c = View {
            x0: 70,
            y0: 28,
            flip: false,
        };
        assert_eq!(TestViews::Flip.windows(c, 620, 480), vec![c]);
        let w = TestViews::SidesFlip.windows(c, 620, 480);
        assert_eq!((w[0].x0, w[1].x0, w[1].y0), (0, 140, 28));
        // A window as wide as the image (to within a feature cell) has no sides to look at.
        let wide = View { x0: 2, ..c };
        assert_eq!(TestViews::Sides.windows(wide, 620, 616), vec![wide]);
        assert_eq!(TestViews::Sides.windows(c, 620, 612).len(), 2);
    }

    #[test]
    fn a_window_wider_than_the_image_is_clipped_to_whole_cells() {
        let cfg = StageConfig::load("cpu").unwrap().data;
        let cam = |width, height| unicalib_core::sensor::PinholeCamera {
            width,
            height,
            fx: 300.0,
            fy: 300.0,
            cx: 300.0,
            cy: 90.0,
        };
        let wide = DataConfig {
            crop_width: 616,
            crop_height: 184,
            ..cfg.clone()
        };
        let fit = fit_window(&wide, &cam(620, 188));
        assert_eq!((fit.crop_width, fit.crop_height), (616, 184));
        let fit = fit_window(&wide, &cam(600, 170));
        assert_eq!((fit.crop_width, fit.crop_height), (600, 168));
    }

    /// The views' bookkeeping (window offsets, mirrored predictions flipped back) is exact:
    /// with the ground-truth flow as the "prediction", every view's matches give back the
    /// perturbation.
    #[test]
    fn every_view_with_ground_truth_flow_recovers_the_perturbation() {
        let cfg = StageConfig::load("cpu").unwrap().data;
        let f = frame();
        let depth = camera_depth_at(&f, &cfg, 0).unwrap();
        let p = PerturbRange::EXP2.sample(&mut Rng::new(11));
        let cam = f.camera_at(&cfg);
        let centre = View::centre_bottom(&cam, &cfg).unwrap();
        let mut counts = vec![];
        for (views, runs) in [
            (TestViews::Centre, 1),
            (TestViews::Flip, 2),
            (TestViews::Sides, 2),
            (TestViews::SidesFlip, 4),
        ] {
            let mut n = 0;
            let mut look = |vs: &[View]| {
                n += vs.len();
                vs.iter()
                    .map(|&v| {
                        let s = make_sample_with_depth(&f, &p, v, &cfg, &depth)?;
                        // The "network": the sample's own target, mirrored when the view is.
                        let k = s.flow.len();
                        let pred = PixelPrediction {
                            flow: s.flow.clone(),
                            log_var: vec![0.0; k],
                            alpha: vec![0.5; k],
                        };
                        Ok((s, pred, FlowMetrics::default()))
                    })
                    .collect()
            };
            let vm = view_matches(
                views,
                centre,
                cam.width,
                cfg.crop_width,
                &InferOptions::default(),
                &mut look,
            )
            .unwrap();
            assert_eq!(n, runs, "{views}");
            let r = solve_pnp_ransac(&vm.matches, &vm.camera, &model_pnp_params()).unwrap();
            let e = calib_error(&p.to_se3(), &r.pose);
            assert!(
                e.trans_mean_cm < 0.05 && e.rot_mean_deg < 0.005,
                "{views}: {e:?}"
            );
            // The first window's pixels: a match of the right window lands right of it.
            let max_u = vm.matches.iter().map(|c| c.pixel.x).fold(0.0, f64::max);
            assert_eq!(
                max_u > f64::from(cfg.crop_width) + 50.0,
                runs >= 2 && views != TestViews::Flip,
                "{views}"
            );
            counts.push(vm.matches.len());
        }
        // Mirror-averaging keeps one match per pixel; the side windows see more pixels.
        assert_eq!(counts[0], counts[1]);
        assert!(counts[2] > counts[0] * 5 / 4, "{counts:?}");
    }
}
