//! The evaluation protocol over a sequence folder: a fixed, stored list of perturbations per
//! sequence, each frame calibrated, the paper's table, per-sample JSON and error plots.
use super::metrics::{summarize, CalibError, ErrorSummary};
use super::oracle::{calibrate_with_oracle, OracleNoise};
use super::perturb::{load_or_create_list, PerturbRange, Perturbation};
use super::pnp::PnpParams;
use crate::plot::{cdf, line_panel, Canvas};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;
use unicalib_core::io::kitti::read_velodyne_bin;
use unicalib_core::io::sequence::{read_calib, SequenceLayout};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalConfig {
    pub protocol: String,
    pub range: PerturbRange,
    /// Perturbations per frame.
    pub per_frame: usize,
    /// Evaluate at most this many frames (all if None).
    pub max_frames: Option<u32>,
    pub noise: OracleNoise,
    pub pnp: PnpParams,
    /// Seed of the stored perturbation list.
    pub list_seed: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SampleResult {
    pub frame: u32,
    pub perturbation: Perturbation,
    pub error: Option<CalibError>,
    pub failure: Option<String>,
    pub correspondences: usize,
    pub inliers: usize,
    pub ms: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalReport {
    pub data: String,
    pub flow: String,
    pub config: EvalConfig,
    pub summary: ErrorSummary,
    pub failures: usize,
    pub mean_ms_per_sample: f64,
    pub samples: Vec<SampleResult>,
}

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

/// Runs the protocol with oracle flow.
pub fn evaluate_oracle(
    layout: &SequenceLayout,
    cfg: &EvalConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<EvalReport> {
    let n_frames = layout
        .frame_count()?
        .min(cfg.max_frames.unwrap_or(u32::MAX));
    let total = n_frames as usize * cfg.per_frame;
    let list = sequence_perturbations(layout, &cfg.protocol, &cfg.range, cfg.list_seed, total)?;
    let (w, h) =
        unicalib_core::io::images::read_rgb_png(&layout.image(0)).map(|(w, h, _)| (w, h))?;
    let (camera, gt) = read_calib(&layout.calib(), w, h)?;
    let mut samples = vec![];
    for f in 0..n_frames {
        let points = read_velodyne_bin(&layout.velodyne(f))?;
        for k in 0..cfg.per_frame {
            let i = f as usize * cfg.per_frame + k;
            let p = list[i];
            let t = std::time::Instant::now();
            let r =
                calibrate_with_oracle(&points, &camera, &gt, &p, &cfg.noise, &cfg.pnp, i as u64);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            samples.push(match r {
                Ok(c) => SampleResult {
                    frame: f,
                    perturbation: p,
                    error: Some(c.error),
                    failure: None,
                    correspondences: c.correspondences,
                    inliers: c.inliers,
                    ms,
                },
                Err(e) => SampleResult {
                    frame: f,
                    perturbation: p,
                    error: None,
                    failure: Some(e.to_string()),
                    correspondences: 0,
                    inliers: 0,
                    ms,
                },
            });
            progress(i + 1, total);
        }
    }
    let errors: Vec<CalibError> = samples.iter().filter_map(|s| s.error).collect();
    Ok(EvalReport {
        data: layout.root.display().to_string(),
        flow: format!(
            "oracle (noise {} px, {}% outliers)",
            cfg.noise.noise_px,
            100.0 * cfg.noise.outlier_fraction
        ),
        config: cfg.clone(),
        summary: summarize(&errors),
        failures: samples.len() - errors.len(),
        mean_ms_per_sample: samples.iter().map(|s| s.ms).sum::<f64>() / samples.len().max(1) as f64,
        samples,
    })
}

/// Cumulative distributions of the translation and rotation errors, side by side.
pub fn plot_errors(report: &EvalReport, path: &Path) -> Result<()> {
    let errs: Vec<CalibError> = report.samples.iter().filter_map(|s| s.error).collect();
    plot_error_cdf(&errs, path)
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
