//! `confidence fit` and `confidence check`: a confidence model (stated per-axis sigma and a
//! verdict, `unicalib_calib::confidence`) fitted on validation sets' `eval` reports, and how
//! its statements hold up on test reports (a reliability diagram, failures flagged).
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};
use unicalib_calib::confidence::{
    reliability, AxisValues, ConfidenceModel, Outcome, ReliabilityReport,
};
use unicalib_calib::eval::SampleResult;
use unicalib_calib::plot::{line_panel, Canvas};
use unicalib_core::io::atomic::write_atomic;

/// The bundled model (`calibrate` states its uncertainty and verdict with it).
pub const BUNDLED_MODEL: &str = "configs/confidence.json";

#[derive(Subcommand)]
pub enum ConfidenceCommand {
    /// Fit a confidence model on validation sets' eval reports (with --flow model), pooled.
    Fit(FitArgs),
    /// Hold a model's stated sigma and verdict against eval reports' true errors: prints
    /// JSON, writes reliability.png and reliability.json to --out.
    Check(CheckArgs),
}

#[derive(Args)]
pub struct FitArgs {
    /// `eval` report.json files of validation sets (pooled).
    #[arg(long, required = true, num_args = 1..)]
    pub report: Vec<PathBuf>,
    /// Where the model goes.
    #[arg(long, default_value = BUNDLED_MODEL)]
    pub out: PathBuf,
    /// A bad calibration (a gross failure, one a user must not use): no estimate, or a
    /// rotation error (norm, degrees) above this, or ...
    #[arg(long, default_value_t = 2.0)]
    pub bad_rot_deg: f64,
    /// ... a translation error (norm, cm) above this (beyond the exp2 protocol's largest
    /// start, 25 cm on each axis).
    #[arg(long, default_value_t = 50.0)]
    pub bad_trans_cm: f64,
}

#[derive(Args)]
pub struct CheckArgs {
    /// `eval` report.json files (pooled).
    #[arg(long, required = true, num_args = 1..)]
    pub report: Vec<PathBuf>,
    /// The model (default: the bundled one).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Folder for reliability.png and reliability.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(cmd: &ConfidenceCommand) -> Result<()> {
    match cmd {
        ConfidenceCommand::Fit(a) => fit(a),
        ConfidenceCommand::Check(a) => check(a),
    }
}

/// The calibrations of an eval report with their evidence and true errors.
fn outcomes(report: &Path) -> Result<Vec<Outcome>> {
    let text =
        std::fs::read_to_string(report).with_context(|| format!("reading {}", report.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", report.display()))?;
    let samples: Vec<SampleResult> = serde_json::from_value(v["samples"].clone())
        .with_context(|| format!("{}: no eval samples", report.display()))?;
    // Two calibrations of one frame from two perturbations are two starts: how far apart
    // their estimates are is each one's disagreement (infinite where the other has none).
    let out: Vec<Outcome> = (samples.iter().enumerate())
        .map(|(i, s)| Outcome {
            evidence: s.evidence,
            disagreement: (samples.iter().enumerate())
                .find(|(j, o)| *j != i && o.frame == s.frame)
                .and_then(|(_, o)| {
                    let a = s.camera_error?;
                    Some(match o.camera_error {
                        Some(b) => disagreement(&a, &b),
                        None => [f64::INFINITY; 2],
                    })
                }),
            error: s.camera_error,
        })
        .collect();
    if out.iter().all(|o| o.evidence.is_none()) && samples.iter().any(|s| s.error.is_some()) {
        bail!(
            "{}: its samples carry no confidence evidence (a report from an older unicalib: run eval again)",
            report.display()
        );
    }
    Ok(out)
}

/// Two estimates' distance as rotation and translation norms of their per-axis difference.
pub fn disagreement(a: &AxisValues, b: &AxisValues) -> [f64; 2] {
    let d = AxisValues::from_all(std::array::from_fn(|k| a.all()[k] - b.all()[k]));
    [d.rot_norm(), d.trans_norm()]
}

/// Loads a model file, or the bundled one.
pub fn load_model(path: Option<&Path>) -> Result<ConfidenceModel> {
    let path = match path {
        Some(p) => p.to_path_buf(),
        None => unicalib_core::bundled::locate(BUNDLED_MODEL)?,
    };
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("parsing confidence model {}", path.display()))
}

fn fit(a: &FitArgs) -> Result<()> {
    if !(a.bad_rot_deg > 0.0 && a.bad_trans_cm > 0.0) {
        bail!("--bad-rot-deg and --bad-trans-cm must be positive");
    }
    let mut o = vec![];
    for r in &a.report {
        o.extend(outcomes(r)?);
    }
    let names: Vec<String> = a.report.iter().map(|r| r.display().to_string()).collect();
    let m = ConfidenceModel::fit(&o, a.bad_rot_deg, a.bad_trans_cm, &names.join(", "))?;
    let json = serde_json::to_string_pretty(&m)? + "\n";
    write_atomic(&a.out, json.as_bytes())?;
    let r = reliability(&o, &m);
    println!("{json}");
    eprintln!(
        "fitted on {} calibrations ({} estimates, {} bad): within 1 sigma {:?}; the verdict flags {}/{} bad, {}/{} good",
        r.calibrations,
        r.estimates,
        r.bad,
        r.within_one_sigma.map(|v| (v * 100.0).round() / 100.0),
        r.bad_flagged,
        r.bad,
        r.good_flagged,
        r.good
    );
    eprintln!("wrote {}", a.out.display());
    Ok(())
}

fn check(a: &CheckArgs) -> Result<()> {
    let m = load_model(a.model.as_deref())?;
    let mut o = vec![];
    for r in &a.report {
        o.extend(outcomes(r)?);
    }
    let r = reliability(&o, &m);
    let json = serde_json::to_string_pretty(&r)? + "\n";
    println!("{json}");
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_atomic(&dir.join("reliability.json"), json.as_bytes())?;
        plot(&r, &dir.join("reliability.png"))?;
        eprintln!("wrote {}", dir.join("reliability.png").display());
    }
    Ok(())
}

/// The reliability diagram: observed share of errors within each nominal interval, rotation
/// and translation axes pooled, beside the diagonal a calibrated sigma follows.
fn plot(r: &ReliabilityReport, path: &Path) -> Result<()> {
    let mut c = Canvas::new(720, 480);
    let pooled = |axes: std::ops::Range<usize>| -> Vec<(f64, f64)> {
        let n = axes.len() as f64;
        (r.nominal.iter().zip(&r.observed))
            .map(|(&p, o)| (p, axes.clone().map(|i| o[i]).sum::<f64>() / n))
            .collect()
    };
    let title = format!(
        "{} ESTIMATES; FLAGGED {}/{} BAD, {}/{} GOOD",
        r.estimates, r.bad_flagged, r.bad, r.good_flagged, r.good
    );
    line_panel(
        &mut c,
        0,
        0,
        720,
        480,
        &title,
        "NOMINAL PROBABILITY",
        "OBSERVED SHARE",
        &[
            ("IDEAL", vec![(0.0, 0.0), (1.0, 1.0)]),
            ("ROTATION AXES", pooled(0..3)),
            ("TRANSLATION AXES", pooled(3..6)),
        ],
        false,
    );
    c.save(path)?;
    Ok(())
}
