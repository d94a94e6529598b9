//! The evaluation protocol, one for every flow source: a fixed, stored list of perturbations
//! per sequence ([`sequence_perturbations`]), every sample calibrated through the pipeline
//! ([`evaluate`]), one result per sample ([`SampleResult`]) and the paper's table over them
//! ([`summarize_samples`]), error plots.
use super::frame::CalibFrame;
use super::metrics::{combine, summarize, CalibError, ErrorSummary, FlowMetrics};
use super::perturb::{load_or_create_list, PerturbRange, Perturbation};
use super::pipeline::{
    calibrate, Calibration, EdgeOutcome, FlowSource, PassStep, PipelineError, PipelineOptions,
    StageTimes,
};
use super::pnp::PnpParams;
use crate::confidence::{camera_frame_error, AxisValues, Evidence};
use crate::plot::{cdf, line_panel, Canvas};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;
use unicalib_core::io::sequence::SequenceLayout;

/// The sequence's stored perturbation list for a protocol (`perturbations_<protocol>.json`
/// in the sequence folder), created or extended to `total` entries.
pub fn sequence_perturbations(
    layout: &SequenceLayout,
    protocol: &str,
    range: &PerturbRange,
    seed: u64,
    total: usize,
) -> Result<Vec<Perturbation>> {
    let path = layout.root.join(format!("perturbations_{protocol}.json"));
    let list = load_or_create_list(&path, range, seed, total)?;
    if list.len() < total {
        bail!(
            "{} holds {} perturbations (edited by hand?), {total} needed: delete it to regenerate",
            path.display(),
            list.len()
        );
    }
    Ok(list)
}

/// One evaluated sample.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SampleResult {
    pub frame: String,
    pub perturbation: Perturbation,
    pub error: Option<CalibError>,
    pub failure: Option<String>,
    /// What the calibration says of its own accuracy (`crate::confidence`), and its signed
    /// error in the camera frame (`T_est * T_ref^-1`) to hold that against.
    #[serde(default)]
    pub evidence: Option<Evidence>,
    #[serde(default)]
    pub camera_error: Option<AxisValues>,
    /// The passes that gave an estimate ([`Calibration::passes`]).
    #[serde(default)]
    pub passes: usize,
    /// Why the cascade stopped early, if it did ([`Calibration::stop`]).
    #[serde(default)]
    pub stop: Option<String>,
    /// What the depth-edge refinement did ([`Calibration::edge`]).
    #[serde(default)]
    pub edge: Option<EdgeOutcome>,
    /// The passes' estimate's error before that refinement ([`Calibration::passes_error`]).
    #[serde(default)]
    pub network_error: Option<CalibError>,
    /// Each pass's step ([`Calibration::steps`]).
    #[serde(default)]
    pub steps: Vec<PassStep>,
    pub correspondences: usize,
    pub inliers: usize,
    /// The first pass's flow accuracy, where the source measures it (the network).
    pub flow: Option<FlowMetrics>,
    /// The mean flow at the LiDAR pixels before the first pass, where the source has it.
    pub initial_epe: Option<f64>,
    pub times: StageTimes,
    /// What moves in view, from the data's ground truth where it has it (left `None` here;
    /// the evaluator fills it in from `velodyne_meta/` and `instance_2/`): the fraction of
    /// the in-image LiDAR points on moving objects ([`unicalib_core::check::moving_points_in_view`]),
    /// the mean over the frames calibrated together.
    #[serde(default)]
    pub moving_points_in_view: Option<f64>,
    /// The same for the camera's pixels ([`unicalib_core::check::moving_pixel_fraction`]).
    #[serde(default)]
    pub moving_pixels: Option<f64>,
    /// Of the in-image LiDAR points, those the camera cannot see (parallax, or something in
    /// between), ray cast in the sequence's scene (`unicalib_sim::dataset::Parallax`).
    #[serde(default)]
    pub hidden_from_camera: Option<f64>,
}

/// Summary of a set of evaluated samples.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub label: String,
    pub summary: ErrorSummary,
    pub failures: usize,
    /// Samples whose cascade stopped before its last pass (their estimate is counted).
    #[serde(default)]
    pub stopped_early: usize,
    /// Samples where the depth-edge refinement kept the network's estimate.
    #[serde(default)]
    pub edge_kept: usize,
    /// The networks' passes alone, before the depth-edge refinement, over the samples they
    /// gave an estimate within the bound for (None: the refinement was off).
    #[serde(default)]
    pub before_edge: Option<ErrorSummary>,
    /// The samples' flow accuracy, where the source measures it.
    pub flow: Option<FlowMetrics>,
    pub mean_times: StageTimes,
    /// The samples' mean [`SampleResult::moving_points_in_view`], over those that have it.
    #[serde(default)]
    pub moving_points_in_view: Option<f64>,
    /// The same for [`SampleResult::hidden_from_camera`].
    #[serde(default)]
    pub hidden_from_camera: Option<f64>,
}

/// The mean of the values present; `None` if none is.
pub fn mean_present(v: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (sum, n) = v.flatten().fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| sum / n as f64)
}

pub fn summarize_samples(label: &str, samples: &[SampleResult]) -> Summary {
    let errors: Vec<CalibError> = samples.iter().filter_map(|s| s.error).collect();
    Summary {
        label: label.into(),
        summary: summarize(&errors),
        failures: samples.len() - errors.len(),
        stopped_early: samples.iter().filter(|s| s.stop.is_some()).count(),
        edge_kept: (samples.iter())
            .filter(|s| matches!(s.edge, Some(EdgeOutcome::Kept(_))))
            .count(),
        before_edge: samples.iter().any(|s| s.edge.is_some()).then(|| {
            let e: Vec<CalibError> = samples.iter().filter_map(|s| s.network_error).collect();
            summarize(&e)
        }),
        flow: {
            let f: Vec<FlowMetrics> = samples.iter().filter_map(|s| s.flow).collect();
            (!f.is_empty()).then(|| combine(&f))
        },
        mean_times: StageTimes::mean(samples.iter().map(|s| &s.times)),
        moving_points_in_view: mean_present(samples.iter().map(|s| s.moving_points_in_view)),
        hidden_from_camera: mean_present(samples.iter().map(|s| s.hidden_from_camera)),
    }
}

/// How the samples of an evaluation are calibrated: `list[i]` for sample i, `per_frame`
/// samples per calibration unit of one frame or `joint` consecutive frames calibrated
/// together (`joint` = 1 is the paper's per-frame protocol).
pub struct Protocol<'a> {
    pub list: &'a [Perturbation],
    pub per_frame: usize,
    pub joint: usize,
    pub pnp: &'a PnpParams,
    pub pipeline: &'a PipelineOptions,
}

/// Evaluates frames through the pipeline with any flow source, each calibration seeded by
/// its sample's index; `on_sample` sees each calibration as it ends.
pub fn evaluate<S: FlowSource + ?Sized>(
    source: &mut S,
    frames: &[CalibFrame],
    protocol: &Protocol,
    mut on_sample: impl FnMut(usize, &Calibration),
) -> Result<Vec<SampleResult>, PipelineError> {
    let Protocol {
        list,
        per_frame,
        joint,
        pnp,
        pipeline: opts,
    } = *protocol;
    let mut out = vec![];
    for (gi, group) in frames.chunks(joint.max(1)).enumerate() {
        let group: Vec<&CalibFrame> = group.iter().collect();
        for k in 0..per_frame {
            let i = gi * per_frame + k;
            let p = list[i % list.len()];
            let c = calibrate(source, &group, &p, pnp, opts, i as u64)?;
            let report = source.flow_report();
            out.push(SampleResult {
                frame: match group.len() {
                    1 => group[0].name.clone(),
                    n => format!("{} (+{} frames)", group[0].name, n - 1),
                },
                perturbation: p,
                error: c.result.as_ref().ok().map(|r| r.error),
                failure: c.result.as_ref().err().map(|e| e.to_string()),
                evidence: c.result.as_ref().ok().and_then(|r| r.evidence),
                camera_error: (c.result.as_ref().ok())
                    .map(|r| camera_frame_error(&r.cam_from_lidar, &group[0].cam_from_lidar)),
                passes: c.passes,
                stop: c.stop.clone(),
                edge: c.edge.clone(),
                network_error: c.passes_error,
                steps: c.steps.clone(),
                correspondences: c.result.as_ref().map_or(0, |r| r.correspondences),
                inliers: c.result.as_ref().map_or(0, |r| r.inliers),
                flow: report.map(|r| r.flow),
                initial_epe: report.map(|r| r.initial_epe),
                times: c.times,
                moving_points_in_view: None,
                moving_pixels: None,
                hidden_from_camera: None,
            });
            on_sample(i, &c);
        }
    }
    Ok(out)
}

/// Cumulative distributions of any set of calibration errors (oracle or network).
pub fn plot_error_cdf(errs: &[CalibError], path: &Path) -> Result<()> {
    let mut c = Canvas::new(1000, 420);
    let t: Vec<f64> = errs.iter().map(|e| e.trans_mean_cm).collect();
    let tn: Vec<f64> = errs.iter().map(|e| e.trans_norm_cm).collect();
    let r: Vec<f64> = errs.iter().map(|e| e.rot_mean_deg).collect();
    let g: Vec<f64> = errs.iter().map(|e| e.geodesic_deg).collect();
    line_panel(
        &mut c,
        0,
        0,
        500,
        420,
        "TRANSLATION ERROR",
        "CM",
        "% OF SAMPLES",
        &[("MEAN OF AXES", cdf(&t)), ("NORM", cdf(&tn))],
        false,
    );
    line_panel(
        &mut c,
        500,
        0,
        500,
        420,
        "ROTATION ERROR",
        "DEG",
        "% OF SAMPLES",
        &[("MEAN OF AXES", cdf(&r)), ("GEODESIC", cdf(&g))],
        false,
    );
    c.save(path)?;
    Ok(())
}
