//! A calibration's confidence without ground truth: a per-axis standard deviation and a
//! verdict (trustworthy or not), from what the calibration says about itself.
//!
//! The evidence ([`Evidence`]) of one calibration: the PnP covariance on the final pass's
//! inliers (which treats every match's error as independent, so it is far too small on its
//! own: flow errors are correlated over a frame), how far the final pass still moved the
//! estimate (passes that have converged agree), and RANSAC's consensus (the inlier ratio).
//! A [`ConfidenceModel`], fitted on a validation set's calibrations with known errors, turns
//! it into a stated 1-sigma per axis (`scale * sqrt(pnp^2 + step^2)`, one scale per axis, so
//! that 68.3% of the validation errors lie within it, as a Gaussian's do) and into a
//! verdict (thresholds on the stated sigma's norms and on the inlier ratio, the loosest that
//! flag at least [`FLAG_TARGET`] of the validation set's bad calibrations).
//!
//! Axes are the camera's (x right, y down, z forward): the error is `T_est * T_ref^-1`, a
//! cam-from-cam transform, as roll/pitch/yaw about x/y/z (degrees) and x/y/z (cm).
use crate::metrics::median;
use crate::pnp::{Correspondence, PnpResult};
use serde::{Deserialize, Serialize};
use unicalib_core::geometry::Se3;

/// The share of the validation set's bad calibrations the fitted verdict flags at least.
pub const FLAG_TARGET: f64 = 0.9;

/// The share of a Gaussian within one standard deviation: the fitted scales put this share of
/// the validation set's errors within the stated 1-sigma, axis by axis.
pub const ONE_SIGMA_SHARE: f64 = 0.682_689_492;

/// A per-axis quantity in the camera frame: roll, pitch, yaw (degrees, about the camera's x,
/// y, z) and x, y, z (cm).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AxisValues {
    pub rot_deg: [f64; 3],
    pub trans_cm: [f64; 3],
}

impl AxisValues {
    /// The six values, rotations first.
    pub fn all(&self) -> [f64; 6] {
        let (r, t) = (self.rot_deg, self.trans_cm);
        [r[0], r[1], r[2], t[0], t[1], t[2]]
    }
    pub fn from_all(v: [f64; 6]) -> Self {
        AxisValues {
            rot_deg: [v[0], v[1], v[2]],
            trans_cm: [v[3], v[4], v[5]],
        }
    }
    pub fn rot_norm(&self) -> f64 {
        self.rot_deg.iter().map(|v| v * v).sum::<f64>().sqrt()
    }
    pub fn trans_norm(&self) -> f64 {
        self.trans_cm.iter().map(|v| v * v).sum::<f64>().sqrt()
    }
    /// The per-axis components of a small cam-from-cam transform (signed).
    pub fn of_transform(t: &Se3) -> Self {
        let (r, p, y) = t.euler_xyz();
        let c = t.translation * 100.0;
        AxisValues {
            rot_deg: [r.to_degrees(), p.to_degrees(), y.to_degrees()],
            trans_cm: [c.x, c.y, c.z],
        }
    }
}

/// The signed camera-frame error of an estimate against the reference (`T_est * T_ref^-1`).
pub fn camera_frame_error(estimate: &Se3, reference: &Se3) -> AxisValues {
    AxisValues::of_transform(&(*estimate * reference.inverse()))
}

/// What one calibration says about itself.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evidence {
    /// Per-axis standard deviation of the final pass's PnP, independent-match model.
    pub pnp_sigma: AxisValues,
    /// |the final pass's correction| per axis.
    pub last_step: AxisValues,
    /// RANSAC inliers over correspondences, final pass.
    pub inlier_ratio: f64,
    pub inliers: usize,
    /// The median over the final pass's inliers of the flow's predicted Laplace scale b
    /// (pixels at the network's scale; the inverse of a match's weight): the network's own
    /// word on how well it matched. None where the matches carry no predicted variance.
    #[serde(default)]
    pub predicted_flow_scale: Option<f64>,
}

impl Evidence {
    /// From the final pass's PnP result on `correspondences` matches; None without a
    /// covariance (a singular system).
    pub fn from_pass(pass: &PnpResult, correspondences: &[Correspondence]) -> Option<Evidence> {
        let cov = pass.covariance?;
        // The twist is (rho, phi): translation in metres first, rotation in radians after.
        let sd = |i: usize| cov[i][i].max(0.0).sqrt();
        let pnp_sigma = AxisValues {
            rot_deg: [sd(3), sd(4), sd(5)].map(f64::to_degrees),
            trans_cm: [sd(0), sd(1), sd(2)].map(|m| m * 100.0),
        };
        let step = AxisValues::of_transform(&pass.pose);
        let mut scales: Vec<f64> = (pass.inliers.iter())
            .filter_map(|&i| correspondences.get(i))
            .map(|c| 1.0 / c.weight)
            .collect();
        // Unit weights are no prediction (the oracle, or variance weighting off).
        let predicted = scales.iter().any(|&b| b != 1.0);
        Some(Evidence {
            pnp_sigma,
            last_step: AxisValues::from_all(step.all().map(f64::abs)),
            inlier_ratio: pass.inliers.len() as f64 / correspondences.len().max(1) as f64,
            inliers: pass.inliers.len(),
            predicted_flow_scale: predicted.then(|| median(&mut scales)),
        })
    }

    /// The unscaled per-axis sigma: the PnP's and the last step's, in quadrature.
    pub fn raw_sigma(&self) -> AxisValues {
        let (a, b) = (self.pnp_sigma.all(), self.last_step.all());
        AxisValues::from_all(std::array::from_fn(|i| a[i].hypot(b[i])))
    }
}

/// Whether a calibration is to be trusted, and why not.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub trustworthy: bool,
    pub reasons: Vec<String>,
}

/// Evidence to stated sigma and verdict; fitted by [`ConfidenceModel::fit`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfidenceModel {
    /// Multiplies the raw sigma, per axis.
    pub scale: AxisValues,
    /// Trustworthy: the stated rotation sigma's norm at most this (degrees; None: no
    /// limit) ...
    pub max_rot_sigma_deg: Option<f64>,
    /// ... the stated translation sigma's norm at most this (cm; None: no limit) ...
    pub max_trans_sigma_cm: Option<f64>,
    /// ... at least this share of the matches RANSAC inliers ...
    pub min_inlier_ratio: f64,
    /// ... and, where the calibration ran from two starts, their estimates at most this far
    /// apart (rotation degrees, translation cm, norms; None: no limit) ...
    #[serde(default)]
    pub max_disagreement: [Option<f64>; 2],
    /// ... and the network's predicted flow scale ([`Evidence::predicted_flow_scale`]) at
    /// most this (pixels; None: no limit).
    #[serde(default)]
    pub max_predicted_flow_scale: Option<f64>,
    /// A bad calibration, as the fit took it: no estimate, or an error beyond these norms.
    pub bad_rot_deg: f64,
    pub bad_trans_cm: f64,
    /// Where the fit came from (a report path), for the record.
    pub fitted_on: String,
}

/// One calibration with its known outcome, for fitting and checking a model.
#[derive(Clone, Copy, Debug)]
pub struct Outcome {
    /// None: the calibration gave no estimate (or no covariance).
    pub evidence: Option<Evidence>,
    /// How far apart the estimates from two starts are (rotation degrees, translation cm);
    /// None for one start, or a second start without an estimate.
    pub disagreement: Option<[f64; 2]>,
    /// The signed camera-frame error; None without an estimate.
    pub error: Option<AxisValues>,
}

impl Outcome {
    /// No estimate, or an error beyond either norm.
    pub fn is_bad(&self, bad_rot_deg: f64, bad_trans_cm: f64) -> bool {
        match (self.evidence, self.error) {
            (Some(_), Some(e)) => e.rot_norm() > bad_rot_deg || e.trans_norm() > bad_trans_cm,
            _ => true,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfidenceError {
    #[error("fitting a confidence model needs at least {required} calibrations with an estimate, got {actual}")]
    TooFewEstimates { required: usize, actual: usize },
}

/// The z of a Gaussian's central interval holding `p` (0 < p < 1), by bisection on erf.
pub fn gaussian_z(p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 10.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if erf(mid / std::f64::consts::SQRT_2) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The error function (Abramowitz and Stegun 7.1.26 is too coarse here: a series, then a
/// continued fraction for the tail).
fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    if x < 3.0 {
        // Maclaurin series: 2/sqrt(pi) sum (-1)^n x^(2n+1) / (n! (2n+1)).
        let (mut term, mut sum) = (x, x);
        for n in 1..200 {
            term *= -x * x / n as f64;
            let add = term / (2 * n + 1) as f64;
            sum += add;
            if add.abs() < 1e-17 {
                break;
            }
        }
        return 2.0 / std::f64::consts::PI.sqrt() * sum;
    }
    // erfc by Lentz's continued fraction.
    let mut f = x;
    let (mut c, mut d) = (x, 0.0);
    for n in 1..200 {
        let a = n as f64 / 2.0;
        d = 1.0 / (x + a * d);
        c = x + a / c;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    1.0 - (-x * x).exp() / (f * std::f64::consts::PI.sqrt())
}

impl ConfidenceModel {
    /// The stated 1-sigma per axis.
    pub fn stated(&self, e: &Evidence) -> AxisValues {
        let (raw, k) = (e.raw_sigma().all(), self.scale.all());
        AxisValues::from_all(std::array::from_fn(|i| raw[i] * k[i]))
    }

    pub fn verdict(&self, e: Option<&Evidence>, disagreement: Option<[f64; 2]>) -> Verdict {
        let Some(e) = e else {
            return Verdict {
                trustworthy: false,
                reasons: vec!["no estimate".into()],
            };
        };
        let s = self.stated(e);
        let mut reasons = vec![];
        if let Some(max) = self.max_rot_sigma_deg.filter(|&m| s.rot_norm() > m) {
            reasons.push(format!(
                "rotation sigma {:.3} deg above {max:.3}",
                s.rot_norm()
            ));
        }
        if let Some(max) = self.max_trans_sigma_cm.filter(|&m| s.trans_norm() > m) {
            reasons.push(format!(
                "translation sigma {:.2} cm above {max:.2}",
                s.trans_norm()
            ));
        }
        if let Some(d) = disagreement {
            let what = ["deg", "cm"];
            for k in 0..2 {
                if let Some(max) = self.max_disagreement[k].filter(|&m| d[k] > m) {
                    reasons.push(format!(
                        "two starts {:.3} {} apart, above {max:.3}",
                        d[k], what[k]
                    ));
                }
            }
        }
        if let (Some(b), Some(max)) = (e.predicted_flow_scale, self.max_predicted_flow_scale) {
            if b > max {
                reasons.push(format!(
                    "the network's predicted flow scale {b:.2} px above {max:.2}"
                ));
            }
        }
        if e.inlier_ratio < self.min_inlier_ratio {
            reasons.push(format!(
                "{:.0}% RANSAC inliers, below {:.0}%",
                100.0 * e.inlier_ratio,
                100.0 * self.min_inlier_ratio
            ));
        }
        Verdict {
            trustworthy: reasons.is_empty(),
            reasons,
        }
    }

    /// Fits the scales (per axis, the [`ONE_SIGMA_SHARE`] quantile of |error| / raw sigma over
    /// the estimates: heavy tails put fewer errors within 1 sigma than a median / 0.674 fit
    /// states) and then the verdict's thresholds: among candidates at the good calibrations'
    /// quantiles, the set that flags at least [`FLAG_TARGET`] of the bad ones and keeps the
    /// most good ones (ties: the loosest).
    pub fn fit(
        outcomes: &[Outcome],
        bad_rot_deg: f64,
        bad_trans_cm: f64,
        fitted_on: &str,
    ) -> Result<ConfidenceModel, ConfidenceError> {
        let with: Vec<(&Evidence, &AxisValues)> = (outcomes.iter())
            .filter_map(|o| Some((o.evidence.as_ref()?, o.error.as_ref()?)))
            .collect();
        const REQUIRED: usize = 8;
        if with.len() < REQUIRED {
            return Err(ConfidenceError::TooFewEstimates {
                required: REQUIRED,
                actual: with.len(),
            });
        }
        let scale = AxisValues::from_all(std::array::from_fn(|i| {
            let mut ratios: Vec<f64> = (with.iter())
                .map(|(e, err)| err.all()[i].abs() / e.raw_sigma().all()[i].max(1e-12))
                .collect();
            ratios.sort_by(f64::total_cmp);
            // The smallest ratio with a 1-sigma share of the estimates at or under it.
            let k = (ONE_SIGMA_SHARE * ratios.len() as f64).ceil() as usize;
            ratios[k.clamp(1, ratios.len()) - 1]
        }));
        let mut model = ConfidenceModel {
            scale,
            max_rot_sigma_deg: None,
            max_trans_sigma_cm: None,
            min_inlier_ratio: 0.0,
            max_disagreement: [None, None],
            max_predicted_flow_scale: None,
            bad_rot_deg,
            bad_trans_cm,
            fitted_on: fitted_on.to_string(),
        };
        let bad: Vec<bool> = (outcomes.iter())
            .map(|o| o.is_bad(bad_rot_deg, bad_trans_cm))
            .collect();
        // What the verdict looks at, once per calibration (None: no estimate): stated sigma
        // norms, inlier ratio, the two starts' disagreement (0 where there is none), the
        // predicted flow scale (0 where there is none).
        let seen: Vec<Option<[f64; 6]>> = (outcomes.iter())
            .map(|o| {
                let e = o.evidence.as_ref()?;
                let s = model.stated(e);
                let d = o.disagreement.unwrap_or([0.0; 2]);
                let b = e.predicted_flow_scale.unwrap_or(0.0);
                Some([s.rot_norm(), s.trans_norm(), e.inlier_ratio, d[0], d[1], b])
            })
            .collect();
        let good_seen: Vec<[f64; 6]> = (seen.iter().zip(&bad))
            .filter(|(_, b)| !**b)
            .filter_map(|(v, _)| *v)
            .collect();
        // Candidates per feature: the good calibrations' deciles, and no limit.
        let candidates = |k: usize, low_is_bad: bool| -> Vec<f64> {
            let mut v: Vec<f64> = good_seen.iter().map(|s| s[k]).collect();
            v.sort_by(f64::total_cmp);
            let mut c: Vec<f64> = (0..=10)
                .filter_map(|q| v.get((q * v.len().saturating_sub(1)) / 10).copied())
                .collect();
            c.push(if low_is_bad { 0.0 } else { f64::INFINITY });
            c.dedup();
            c
        };
        let cand: Vec<Vec<f64>> = (0..6).map(|k| candidates(k, k == 2)).collect();
        let n_bad = bad.iter().filter(|b| **b).count();
        let mut best: Option<(usize, f64, [f64; 6])> = None;
        let mut consider = |limit: [f64; 6]| {
            let (mut flagged, mut kept) = (0, 0);
            for (v, &b) in seen.iter().zip(&bad) {
                // As `verdict` decides.
                let trust = v.is_some_and(|v| {
                    v[0] <= limit[0]
                        && v[1] <= limit[1]
                        && v[2] >= limit[2]
                        && v[3] <= limit[3]
                        && v[4] <= limit[4]
                        && v[5] <= limit[5]
                });
                flagged += (b && !trust) as usize;
                kept += (!b && trust) as usize;
            }
            if (flagged as f64) < FLAG_TARGET * n_bad as f64 {
                return;
            }
            // Ties go to the loosest limits: the largest sum of their logs.
            let loose: f64 = (limit.iter().enumerate())
                .map(|(k, &l)| match k {
                    2 => (1.0 - l).max(1e-12).ln(),
                    _ => l.clamp(1e-12, 1e9).ln(),
                })
                .sum();
            if best.is_none_or(|(k, l, _)| kept > k || (kept == k && loose > l)) {
                best = Some((kept, loose, limit));
            }
        };
        for &a in &cand[0] {
            for &b in &cand[1] {
                for &c in &cand[2] {
                    for &d in &cand[3] {
                        for &e in &cand[4] {
                            for &f in &cand[5] {
                                consider([a, b, c, d, e, f]);
                            }
                        }
                    }
                }
            }
        }
        // Flagging everything always meets the target, so a choice exists.
        let (_, _, l) = best.expect("limits of 0 flag every calibration");
        let finite = |v: f64| v.is_finite().then_some(v);
        model.max_rot_sigma_deg = finite(l[0]);
        model.max_trans_sigma_cm = finite(l[1]);
        model.min_inlier_ratio = l[2];
        model.max_disagreement = [finite(l[3]), finite(l[4])];
        model.max_predicted_flow_scale = finite(l[5]);
        Ok(model)
    }
}

/// A calibration's stated confidence, as `calibrate` records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StatedConfidence {
    /// 1-sigma per axis, camera frame.
    pub sigma: AxisValues,
    pub trustworthy: bool,
    pub reasons: Vec<String>,
    /// Of several frames calibrated one by one: how many the verdict trusts, of how many.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames_trusted: Option<[usize; 2]>,
    /// The model file that stated it.
    pub model: String,
}

impl StatedConfidence {
    /// One calibration's statement (None evidence: no estimate to state anything of).
    pub fn of(
        model: &ConfidenceModel,
        e: Option<&Evidence>,
        disagreement: Option<[f64; 2]>,
        model_path: &str,
    ) -> Self {
        let v = model.verdict(e, disagreement);
        StatedConfidence {
            sigma: e.map(|e| model.stated(e)).unwrap_or_default(),
            trustworthy: v.trustworthy,
            reasons: v.reasons,
            frames_trusted: None,
            model: model_path.to_string(),
        }
    }

    /// Frames calibrated one by one, as one statement for their per-axis median: the median
    /// of their sigmas (not shrunk by the frame count, since frames of one rig and place err
    /// alike), trustworthy when at least half the frames are.
    pub fn combine(frames: &[StatedConfidence]) -> Option<Self> {
        let first = frames.first()?;
        let sigma = AxisValues::from_all(std::array::from_fn(|i| {
            let mut v: Vec<f64> = frames.iter().map(|f| f.sigma.all()[i]).collect();
            median(&mut v)
        }));
        let trusted = frames.iter().filter(|f| f.trustworthy).count();
        let trustworthy = 2 * trusted >= frames.len();
        let reasons = match trustworthy {
            true => vec![],
            false => vec![format!(
                "the verdict trusts {trusted} of {} frames",
                frames.len()
            )],
        };
        Some(StatedConfidence {
            sigma,
            trustworthy,
            reasons,
            frames_trusted: Some([trusted, frames.len()]),
            model: first.model.clone(),
        })
    }
}

/// How a model's statements hold up on calibrations with known errors.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReliabilityReport {
    pub calibrations: usize,
    pub estimates: usize,
    /// Nominal central probability of each level of the diagram.
    pub nominal: Vec<f64>,
    /// Share of errors within the level's interval, per axis (rotations first) ...
    pub observed: Vec<[f64; 6]>,
    /// ... and pooled over the six axes.
    pub observed_pooled: Vec<f64>,
    /// Share of errors within 1 stated sigma, per axis (a Gaussian: 0.683).
    pub within_one_sigma: [f64; 6],
    pub bad: usize,
    /// Bad calibrations the verdict flags, and the share.
    pub bad_flagged: usize,
    pub bad_flagged_rate: f64,
    /// Good calibrations the verdict flags (false alarms), and the share.
    pub good: usize,
    pub good_flagged: usize,
    pub false_alarm_rate: f64,
}

/// The diagram's levels.
pub const LEVELS: [f64; 11] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.683, 0.8, 0.9, 0.95, 0.99];

pub fn reliability(outcomes: &[Outcome], model: &ConfidenceModel) -> ReliabilityReport {
    let with: Vec<(&Evidence, &AxisValues)> = (outcomes.iter())
        .filter_map(|o| Some((o.evidence.as_ref()?, o.error.as_ref()?)))
        .collect();
    let ratios: Vec<[f64; 6]> = (with.iter())
        .map(|(e, err)| {
            let (s, v) = (model.stated(e).all(), err.all());
            std::array::from_fn(|i| v[i].abs() / s[i].max(1e-12))
        })
        .collect();
    let n = ratios.len().max(1) as f64;
    let share = |z: f64, i: usize| ratios.iter().filter(|r| r[i] <= z).count() as f64 / n;
    let observed: Vec<[f64; 6]> = (LEVELS.iter())
        .map(|&p| {
            let z = gaussian_z(p);
            std::array::from_fn(|i| share(z, i))
        })
        .collect();
    let pooled = observed
        .iter()
        .map(|o| o.iter().sum::<f64>() / 6.0)
        .collect();
    let bad: Vec<bool> = (outcomes.iter())
        .map(|o| o.is_bad(model.bad_rot_deg, model.bad_trans_cm))
        .collect();
    let flagged: Vec<bool> = (outcomes.iter())
        .map(|o| {
            !model
                .verdict(o.evidence.as_ref(), o.disagreement)
                .trustworthy
        })
        .collect();
    let count = |want_bad: bool, want_flag: bool| {
        (bad.iter().zip(&flagged))
            .filter(|(b, f)| **b == want_bad && **f == want_flag)
            .count()
    };
    let n_bad = bad.iter().filter(|b| **b).count();
    let n_good = outcomes.len() - n_bad;
    let (bf, gf) = (count(true, true), count(false, true));
    ReliabilityReport {
        calibrations: outcomes.len(),
        estimates: with.len(),
        nominal: LEVELS.to_vec(),
        observed,
        observed_pooled: pooled,
        within_one_sigma: std::array::from_fn(|i| share(1.0, i)),
        bad: n_bad,
        bad_flagged: bf,
        bad_flagged_rate: bf as f64 / n_bad.max(1) as f64,
        good: n_good,
        good_flagged: gf,
        false_alarm_rate: gf as f64 / n_good.max(1) as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unicalib_core::hash::Rng;

    #[test]
    fn gaussian_quantiles() {
        assert!((gaussian_z(0.5) - 0.674_489_750).abs() < 1e-8);
        assert!((gaussian_z(0.682_689_492) - 1.0).abs() < 1e-8);
        assert!((gaussian_z(0.95) - 1.959_963_985).abs() < 1e-8);
        assert!((gaussian_z(0.999_936_657_516_333_8) - 4.0).abs() < 1e-6);
    }

    /// 4000 calibrations with the raw sigma `0.01 + 0.02 * (i % 7)` on every axis and errors
    /// drawn by `err(raw, axis, rng)`.
    fn synthetic_outcomes(seed: u64, err: impl Fn(f64, usize, &mut Rng) -> f64) -> Vec<Outcome> {
        let mut rng = Rng::new(seed);
        (0..4000)
            .map(|i| {
                let raw = 0.01 + 0.02 * (i % 7) as f64;
                Outcome {
                    evidence: Some(Evidence {
                        pnp_sigma: AxisValues::from_all([raw; 6]),
                        last_step: AxisValues::default(),
                        inlier_ratio: 0.8,
                        inliers: 500,
                        predicted_flow_scale: None,
                    }),
                    disagreement: None,
                    error: Some(AxisValues::from_all(std::array::from_fn(|k| {
                        err(raw, k, &mut rng)
                    }))),
                }
            })
            .collect()
    }

    /// Errors drawn as Gaussians of a known sigma per sample: the fitted model states that
    /// sigma (up to the evidence's scale) and its diagram follows the diagonal.
    #[test]
    fn a_model_fitted_on_gaussian_errors_is_calibrated() {
        // The true sigma is 3x the raw one on rotations, 10x on translations.
        let factor = |k: usize| if k < 3 { 3.0 } else { 10.0 };
        let outcomes = synthetic_outcomes(5, |raw, k, rng| factor(k) * raw * rng.normal());
        let m = ConfidenceModel::fit(&outcomes, 1e9, 1e9, "test").unwrap();
        for (k, s) in m.scale.all().iter().enumerate() {
            assert!((s / factor(k) - 1.0).abs() < 0.06, "axis {k}: scale {s}");
        }
        let r = reliability(&outcomes, &m);
        for (p, o) in r.nominal.iter().zip(&r.observed_pooled) {
            assert!((p - o).abs() < 0.03, "level {p}: observed {o}");
        }
        // No calibration is bad here: the verdict flags none.
        assert_eq!((r.bad, r.good_flagged), (0, 0));
    }

    /// Heavy tails (Student's t with 2 degrees of freedom, whose median / 0.674 would state a
    /// 1-sigma holding 65% of them): the stated 1-sigma holds 68.3%.
    #[test]
    fn a_model_fitted_on_heavy_tailed_errors_holds_one_sigma() {
        // A normal over sqrt(chi2_2 / 2), chi2_2 drawn as an exponential of mean 2.
        let outcomes = synthetic_outcomes(9, |raw, _, rng| {
            let chi2 = -2.0 * (1.0 - rng.uniform()).ln();
            5.0 * raw * rng.normal() / (chi2 / 2.0).sqrt()
        });
        let m = ConfidenceModel::fit(&outcomes, 1e9, 1e9, "test").unwrap();
        let r = reliability(&outcomes, &m);
        for (k, w) in r.within_one_sigma.iter().enumerate() {
            let off = (w - ONE_SIGMA_SHARE).abs();
            assert!(off < 0.005, "axis {k}: {w} within 1 sigma");
        }
    }

    /// Bad calibrations with larger evidence are flagged, good ones mostly kept.
    #[test]
    fn the_verdict_flags_the_bad_calibrations() {
        let mut outcomes = vec![];
        for i in 0..100 {
            let bad = i % 10 == 0;
            let raw = if bad { 0.5 } else { 0.05 + 0.001 * i as f64 };
            outcomes.push(Outcome {
                evidence: Some(Evidence {
                    pnp_sigma: AxisValues::from_all([raw; 6]),
                    last_step: AxisValues::default(),
                    inlier_ratio: if bad { 0.3 } else { 0.7 },
                    inliers: 300,
                    predicted_flow_scale: None,
                }),
                disagreement: None,
                error: Some(AxisValues::from_all([if bad { 5.0 } else { 0.1 }; 6])),
            });
        }
        outcomes.push(Outcome {
            evidence: None,
            disagreement: None,
            error: None,
        });
        let m = ConfidenceModel::fit(&outcomes, 1.0, 10.0, "test").unwrap();
        let r = reliability(&outcomes, &m);
        assert_eq!((r.bad, r.bad_flagged), (11, 11));
        assert_eq!(r.good_flagged, 0, "{m:?}");
    }

    /// Bad calibrations that look like good ones in every other piece of evidence but the
    /// network's predicted flow scale are flagged by it; without it, they cannot be told
    /// apart (the fit then flags good ones to reach its target).
    #[test]
    fn the_predicted_flow_scale_flags_what_nothing_else_sees() {
        let outcomes = |with_scale: bool| -> Vec<Outcome> {
            (0..100)
                .map(|i| {
                    let bad = i % 10 == 0;
                    let raw = 0.05 + 0.001 * ((i * 37) % 100) as f64;
                    let b = if bad { 3.0 } else { 0.8 + 0.004 * i as f64 };
                    Outcome {
                        evidence: Some(Evidence {
                            pnp_sigma: AxisValues::from_all([raw; 6]),
                            last_step: AxisValues::default(),
                            inlier_ratio: 0.7,
                            inliers: 300,
                            predicted_flow_scale: with_scale.then_some(b),
                        }),
                        disagreement: None,
                        error: Some(AxisValues::from_all([if bad { 5.0 } else { 0.1 }; 6])),
                    }
                })
                .collect()
        };
        let o = outcomes(true);
        let m = ConfidenceModel::fit(&o, 1.0, 10.0, "test").unwrap();
        let r = reliability(&o, &m);
        assert_eq!((r.bad, r.bad_flagged, r.good_flagged), (10, 10, 0), "{m:?}");
        assert!(m.max_predicted_flow_scale.is_some_and(|b| b < 3.0), "{m:?}");
        let o = outcomes(false);
        let m = ConfidenceModel::fit(&o, 1.0, 10.0, "test").unwrap();
        let r = reliability(&o, &m);
        assert!(r.bad_flagged >= 9 && r.good_flagged > 40, "{r:?}");
    }
}
