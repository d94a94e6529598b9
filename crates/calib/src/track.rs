//! Tracking a rig's extrinsic over a sequence: each frame's calibration enters a sliding
//! window; the tracker keeps one estimate for the current mounting, states its uncertainty,
//! and declares a change (a bumped camera, a mounting working loose) when the recent frames'
//! estimates disagree with the older ones' beyond their scatter, then re-estimates from the
//! frames after the change.
//!
//! Every quantity is per axis in the camera frame, relative to the starting extrinsic
//! (`T * T_start^-1`, [`AxisValues::of_transform`]): roll, pitch, yaw in degrees and x, y, z
//! in centimetres. The test is two-sample and robust: the difference of the recent window's
//! per-axis median from the reference's (the frames since the last change, before the
//! window), over the medians' standard error from the pooled median absolute deviation. A
//! bias the estimator has in every frame cancels; frames the confidence verdict does not
//! trust are left out.
use crate::confidence::{camera_frame_error, AxisValues};
use crate::metrics::median;
use serde::{Deserialize, Serialize};
use thiserror::Error;
use unicalib_core::Se3;

/// The tracker's settings (chosen on the validation set's drift sequences:
/// `tools/drift-figures.sh`, `docs/results.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackParams {
    /// Frames in the recent window compared with the reference.
    pub window: usize,
    /// Fewest trusted frames the reference needs before a change can be declared.
    pub min_reference: usize,
    /// Most frames the estimate and the reference use (the oldest drop out).
    pub max_reference: usize,
    /// The standardised difference of the medians that counts as a change, on any axis.
    pub z: f64,
    /// The smallest change declared (either norm): smaller differences are the scene's, not
    /// the mounting's.
    pub min_rotation_deg: f64,
    pub min_translation_cm: f64,
    /// Consecutive frames the test must hold before a change is declared.
    pub confirm: usize,
    /// The least per-frame scatter assumed per axis (deg, cm), so that a few near-identical
    /// estimates do not make every small difference significant.
    pub min_scatter: AxisValues,
    /// Allow for serially correlated estimates: consecutive frames of one drive see nearly
    /// the same scene and err alike, so the medians' standard error is widened by the AR(1)
    /// factor sqrt((1 + rho) / (1 - rho)) of each axis' lag-1 autocorrelation rho within the
    /// compared frames (clamped to 0..0.9). False: frames taken as independent.
    #[serde(default)]
    pub serial_correlation: bool,
}

impl TrackParams {
    /// Chosen on validation (`tools/drift_grid.py` over the changes of val-drift and the
    /// still drives of val-still-drift, 96 settings): no change missed and the fewest false
    /// alarms, then the shortest delay, among the settings that pass the wandering-estimator
    /// test below (the grid's most eager settings do not).
    pub const DEFAULT: TrackParams = TrackParams {
        window: 10,
        min_reference: 5,
        max_reference: 30,
        z: 4.0,
        min_rotation_deg: 0.2,
        min_translation_cm: 2.5,
        confirm: 3,
        min_scatter: AxisValues {
            rot_deg: [0.02; 3],
            trans_cm: [0.3; 3],
        },
        serial_correlation: true,
    };

    pub fn validate(&self) -> Result<(), TrackError> {
        let bad = |m: String| Err(TrackError::Params(m));
        if self.window < 2 || self.min_reference < 2 || self.confirm < 1 {
            return bad(format!(
                "window {} and min_reference {} must be at least 2, confirm {} at least 1",
                self.window, self.min_reference, self.confirm
            ));
        }
        if self.max_reference < self.min_reference {
            return bad(format!(
                "max_reference {} is below min_reference {}",
                self.max_reference, self.min_reference
            ));
        }
        let positive = [self.z, self.min_rotation_deg, self.min_translation_cm]
            .into_iter()
            .chain(self.min_scatter.all());
        if positive.into_iter().any(|v| !(v.is_finite() && v > 0.0)) {
            return bad(format!(
                "z, the smallest change and the least scatter must be positive and finite: {self:?}"
            ));
        }
        Ok(())
    }
}

impl Default for TrackParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[derive(Debug, Error)]
pub enum TrackError {
    #[error("tracking settings: {0}")]
    Params(String),
    #[error("frame {frame} at {time_s} s comes before frame {previous}'s {previous_time_s} s: frames must come in time order")]
    OutOfOrder {
        frame: u32,
        time_s: f64,
        previous: u32,
        previous_time_s: f64,
    },
}

/// One frame's calibration as the tracker takes it.
#[derive(Clone, Copy, Debug)]
pub struct Observation {
    pub frame: u32,
    pub time_s: f64,
    /// The frame's estimate; `None`: it failed.
    pub estimate: Option<Se3>,
    /// Whether the confidence verdict trusts it.
    pub trusted: bool,
}

/// A declared change of the mounting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChangeEvent {
    /// The frame at which it was declared, and its time.
    pub detected_frame: u32,
    pub detected_time_s: f64,
    /// The first frame of the new mounting, as the tracker places it.
    pub change_frame: u32,
    /// New estimate less the old, camera frame.
    pub change: AxisValues,
    /// The test's largest standardised difference.
    pub z: f64,
}

/// The tracker after one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackState {
    pub frame: u32,
    pub time_s: f64,
    /// This frame's own estimate relative to the start (None: failed or not trusted).
    pub frame_offset: Option<AxisValues>,
    /// The current mounting's estimate, 3x4 row-major `cam_from_lidar`, and relative to the
    /// start.
    pub cam_from_lidar: [f64; 12],
    pub offset: AxisValues,
    /// Its 1-sigma per axis (the median's standard error over the frames it uses).
    pub sigma: AxisValues,
    /// Trusted frames the estimate is the median of.
    pub frames_used: usize,
    /// The change test's largest standardised difference this frame (None: not tested yet).
    pub z: Option<f64>,
    /// A change declared at this frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub event: Option<ChangeEvent>,
}

/// Sliding-window estimate and change detection, one frame at a time.
pub struct Tracker {
    params: TrackParams,
    start: Se3,
    /// Per frame: number, time, offset from the start where trusted.
    frames: Vec<(u32, f64, Option<[f64; 6]>)>,
    /// Index into `frames` where the current mounting's frames begin.
    segment: usize,
    /// The earlier mountings' frames, `frames[from..to]`: with the current one's, they
    /// measure how the estimates' errors correlate from frame to frame.
    past_segments: Vec<(usize, usize)>,
    /// Consecutive frames the test has held.
    pending: usize,
    current: [f64; 6],
}

/// 1.4826 MAD is the standard deviation of a Gaussian; a median's standard error is
/// sqrt(pi / 2) times the mean's.
const MAD_TO_SIGMA: f64 = 1.4826;
const MEDIAN_EFFICIENCY: f64 = 1.2533;

fn axis_median(rows: &[[f64; 6]]) -> [f64; 6] {
    std::array::from_fn(|k| median(&mut rows.iter().map(|r| r[k]).collect::<Vec<_>>()))
}

/// The per-axis scatter of groups about their own medians (pooled MAD), floored.
fn scatter(groups: &[&[[f64; 6]]], floor: &[f64; 6]) -> [f64; 6] {
    let centres: Vec<[f64; 6]> = groups.iter().map(|g| axis_median(g)).collect();
    std::array::from_fn(|k| {
        let mut d: Vec<f64> = (groups.iter().zip(&centres))
            .flat_map(|(g, c)| g.iter().map(move |r| (r[k] - c[k]).abs()))
            .collect();
        (MAD_TO_SIGMA * median(&mut d)).max(floor[k])
    })
}

/// The largest AR(1) autocorrelation [`TrackParams::serial_correlation`] allows for: beyond
/// it a few frames would widen the error without bound.
const MAX_SERIAL_CORRELATION: f64 = 0.9;

/// Per axis, the lag-1 autocorrelation of time-ordered groups about their own medians
/// (pooled over the groups' consecutive pairs), clamped to 0..[`MAX_SERIAL_CORRELATION`].
fn serial_correlation(groups: &[&[[f64; 6]]]) -> [f64; 6] {
    let centres: Vec<[f64; 6]> = groups.iter().map(|g| axis_median(g)).collect();
    std::array::from_fn(|k| {
        let (mut lagged, mut square) = (0.0, 0.0);
        for (g, c) in groups.iter().zip(&centres) {
            let r: Vec<f64> = g.iter().map(|row| row[k] - c[k]).collect();
            lagged += r.windows(2).map(|w| w[0] * w[1]).sum::<f64>();
            square += r.iter().map(|v| v * v).sum::<f64>();
        }
        match square > 0.0 {
            true => (lagged / square).clamp(0.0, MAX_SERIAL_CORRELATION),
            false => 0.0,
        }
    })
}

/// The largest standardised per-axis difference of two groups' medians, and the difference;
/// the standard error widened for the frames' lag-1 autocorrelation `rho`
/// ([`TrackParams::serial_correlation`]).
fn two_sample(a: &[[f64; 6]], b: &[[f64; 6]], floor: &[f64; 6], rho: &[f64; 6]) -> (f64, [f64; 6]) {
    let s = scatter(&[a, b], floor);
    let (ma, mb) = (axis_median(a), axis_median(b));
    let se = MEDIAN_EFFICIENCY * (1.0 / a.len() as f64 + 1.0 / b.len() as f64).sqrt();
    let d: [f64; 6] = std::array::from_fn(|k| mb[k] - ma[k]);
    let widen = |k: usize| ((1.0 + rho[k]) / (1.0 - rho[k])).sqrt();
    let z = (0..6)
        .map(|k| d[k].abs() / (se * s[k] * widen(k)))
        .fold(0.0, f64::max);
    (z, d)
}

/// The extrinsic `offset` (per axis, camera frame) away from `start`: the inverse of
/// `camera_frame_error(T, start)` for the small offsets a tracker sees.
pub fn offset_extrinsic(offset: &AxisValues, start: &Se3) -> Se3 {
    to_se3(&offset.all(), start)
}

fn to_se3(offset: &[f64; 6], start: &Se3) -> Se3 {
    let r = [offset[0], offset[1], offset[2]].map(f64::to_radians);
    let t = glam::DVec3::new(offset[3], offset[4], offset[5]) / 100.0;
    Se3::from_euler_xyz(r[0], r[1], r[2], t) * *start
}

impl Tracker {
    pub fn new(params: TrackParams, start: Se3) -> Result<Self, TrackError> {
        params.validate()?;
        Ok(Tracker {
            params,
            start,
            frames: vec![],
            segment: 0,
            past_segments: vec![],
            pending: 0,
            current: [0.0; 6],
        })
    }

    /// The extrinsic the track started from, which every offset is relative to.
    pub fn start(&self) -> Se3 {
        self.start
    }

    /// The current mounting's estimate: where the next frame's calibration starts from.
    pub fn current(&self) -> Se3 {
        to_se3(&self.current, &self.start)
    }

    /// Trusted offsets of `frames[range]`, the newest `max_reference` of them.
    fn trusted(&self, from: usize, to: usize) -> Vec<[f64; 6]> {
        let mut v = self.trusted_all(from, to);
        v.drain(..v.len().saturating_sub(self.params.max_reference));
        v
    }

    /// Where in `frames[segment..]` the new mounting begins: the split whose two sides, each
    /// at its own per-axis median, leave the least absolute deviation (in units of each
    /// axis' scatter), each side holding at least two trusted frames.
    fn change_point(&self, floor: &[f64; 6]) -> usize {
        let n = self.frames.len();
        let s = scatter(&[&self.trusted(self.segment, n)], floor);
        let cost = |rows: &[[f64; 6]]| -> f64 {
            let m = axis_median(rows);
            (rows.iter())
                .map(|r| (0..6).map(|k| (r[k] - m[k]).abs() / s[k]).sum::<f64>())
                .sum()
        };
        let mut best = (f64::INFINITY, n - self.params.window);
        for c in self.segment + 1..n {
            let (a, b) = (self.trusted_all(self.segment, c), self.trusted_all(c, n));
            if a.len() < 2 || b.len() < 2 {
                continue;
            }
            let total = cost(&a) + cost(&b);
            if total < best.0 {
                best = (total, c);
            }
        }
        best.1
    }

    /// The lag-1 autocorrelation of the estimates' errors per axis: over every earlier
    /// mounting's frames and the two groups under test, each about its own median (short
    /// groups alone would underestimate it).
    fn serial_correlation(&self, reference: &[[f64; 6]], recent: &[[f64; 6]]) -> [f64; 6] {
        let past: Vec<Vec<[f64; 6]>> = (self.past_segments.iter())
            .map(|&(from, to)| self.trusted_all(from, to))
            .filter(|g| !g.is_empty())
            .collect();
        let groups: Vec<&[[f64; 6]]> = (past.iter().map(|g| g.as_slice()))
            .chain([reference, recent])
            .collect();
        serial_correlation(&groups)
    }

    /// Every trusted offset of `frames[from..to]`.
    fn trusted_all(&self, from: usize, to: usize) -> Vec<[f64; 6]> {
        self.frames[from..to].iter().filter_map(|f| f.2).collect()
    }

    pub fn push(&mut self, o: Observation) -> Result<TrackState, TrackError> {
        if let Some(&(previous, previous_time_s, _)) = self.frames.last() {
            if o.time_s.partial_cmp(&previous_time_s) != Some(std::cmp::Ordering::Greater) {
                return Err(TrackError::OutOfOrder {
                    frame: o.frame,
                    time_s: o.time_s,
                    previous,
                    previous_time_s,
                });
            }
        }
        let p = self.params;
        let offset =
            (o.estimate.filter(|_| o.trusted)).map(|e| camera_frame_error(&e, &self.start).all());
        self.frames.push((o.frame, o.time_s, offset));
        let n = self.frames.len();
        let floor = p.min_scatter.all();
        let split = n.saturating_sub(p.window).max(self.segment);
        let (reference, recent) = (self.trusted(self.segment, split), self.trusted(split, n));
        let mut tested = None;
        let mut event = None;
        if reference.len() >= p.min_reference && 2 * recent.len() >= p.window {
            let rho = match p.serial_correlation {
                true => self.serial_correlation(&reference, &recent),
                false => [0.0; 6],
            };
            let (z, d) = two_sample(&reference, &recent, &floor, &rho);
            tested = Some(z);
            let d = AxisValues::from_all(d);
            let big = d.rot_norm() >= p.min_rotation_deg || d.trans_norm() >= p.min_translation_cm;
            self.pending = match z > p.z && big {
                true => self.pending + 1,
                false => 0,
            };
            if self.pending >= p.confirm {
                let before = self.current;
                let old = self.segment;
                self.segment = self.change_point(&floor);
                self.past_segments.push((old, self.segment));
                self.pending = 0;
                let after = axis_median(&self.trusted(self.segment, n));
                event = Some(ChangeEvent {
                    detected_frame: o.frame,
                    detected_time_s: o.time_s,
                    change_frame: self.frames[self.segment].0,
                    change: AxisValues::from_all(std::array::from_fn(|k| after[k] - before[k])),
                    z,
                });
            }
        }
        let used = self.trusted(self.segment, n);
        let sigma = match used.is_empty() {
            true => AxisValues::default(),
            false => {
                self.current = axis_median(&used);
                let s = scatter(&[&used], &floor);
                let k = MEDIAN_EFFICIENCY / (used.len() as f64).sqrt();
                AxisValues::from_all(s.map(|v| k * v))
            }
        };
        Ok(TrackState {
            frame: o.frame,
            time_s: o.time_s,
            frame_offset: offset.map(AxisValues::from_all),
            cam_from_lidar: self.current().to_row_major_3x4(),
            offset: AxisValues::from_all(self.current),
            sigma,
            frames_used: used.len(),
            z: tested,
            event,
        })
    }
}

/// A true change of the mounting in a sequence: the frames over which it happens.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrueChange {
    /// The first frame that sees it and the last frame of it (equal for a jump).
    pub first_frame: u32,
    pub last_frame: u32,
    pub time_s: f64,
    /// Its size, rotation deg and translation cm (norms).
    pub rotation_deg: f64,
    pub translation_cm: f64,
    /// The first declared change at or after it (within the allowed delay after its end).
    pub detected_frame: Option<u32>,
    /// Seconds from the first frame that sees it to the declaration.
    pub delay_s: Option<f64>,
}

/// How a track did against the true extrinsic of each frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackScore {
    /// The sequence's time span, seconds.
    pub duration_s: f64,
    pub changes: Vec<TrueChange>,
    /// Declared changes that match no true one.
    pub false_alarms: usize,
    /// Declared changes after a true one's first detection that belong to the same change
    /// (a drift re-estimated as it goes).
    pub repeat_detections: usize,
    /// The estimate's error at the last frame (rotation deg, translation cm, norms).
    pub final_error: [f64; 2],
    /// The estimate's mean error over the frames where no change is under way or waiting to
    /// be declared (from the first declaration after a change, and before any change).
    pub settled_error: [f64; 2],
}

/// Scores a track against each frame's true extrinsic. A declaration counts for a true
/// change when it comes at or after the change's first frame, at most `max_delay_s` after its
/// last, places the change within `placement_frames` frames of it, and, for a jump, declares
/// at least half its size (in rotation where it turns the camera by 0.1 deg or more, else in
/// translation): a declaration that happens to come just after a jump but places it
/// elsewhere, or sees a fraction of it, saw something else (a ramp is declared in parts).
/// Later ones that also fit are repeats; the rest are false alarms.
pub fn score(
    states: &[TrackState],
    truth: &[Se3],
    max_delay_s: f64,
    placement_frames: u32,
) -> TrackScore {
    assert_eq!(states.len(), truth.len(), "one truth per tracked frame");
    let moved = |a: &Se3, b: &Se3| {
        let d = camera_frame_error(a, b);
        d.rot_norm() > 1e-6 || d.trans_norm() > 1e-6
    };
    let mut changes: Vec<TrueChange> = vec![];
    for k in 1..truth.len() {
        if !moved(&truth[k], &truth[k - 1]) {
            continue;
        }
        match changes.last_mut() {
            Some(c) if c.last_frame + 1 == states[k].frame => c.last_frame = states[k].frame,
            _ => changes.push(TrueChange {
                first_frame: states[k].frame,
                last_frame: states[k].frame,
                time_s: states[k].time_s,
                rotation_deg: 0.0,
                translation_cm: 0.0,
                detected_frame: None,
                delay_s: None,
            }),
        }
    }
    let index_of = |frame: u32| states.iter().position(|s| s.frame == frame).unwrap_or(0);
    for c in &mut changes {
        let (a, b) = (index_of(c.first_frame), index_of(c.last_frame));
        let d = camera_frame_error(&truth[b], &truth[a.saturating_sub(1)]);
        (c.rotation_deg, c.translation_cm) = (d.rot_norm(), d.trans_norm());
    }
    let (mut false_alarms, mut repeat_detections) = (0, 0);
    for (s, e) in states.iter().filter_map(|s| Some((s, s.event.as_ref()?))) {
        let owner = changes.iter_mut().rev().find(|c| {
            let end = states[index_of(c.last_frame)].time_s;
            let placed = e.change_frame + placement_frames >= c.first_frame
                && e.change_frame <= c.last_frame + placement_frames;
            let ramp = c.first_frame != c.last_frame;
            let sized = ramp
                || match c.rotation_deg >= 0.1 {
                    true => e.change.rot_norm() >= 0.5 * c.rotation_deg,
                    false => e.change.trans_norm() >= 0.5 * c.translation_cm,
                };
            placed && sized && s.time_s >= c.time_s && s.time_s <= end + max_delay_s
        });
        match owner {
            Some(c) if c.detected_frame.is_none() => {
                c.detected_frame = Some(s.frame);
                c.delay_s = Some(s.time_s - c.time_s);
            }
            Some(_) => repeat_detections += 1,
            None => false_alarms += 1,
        }
    }
    let error = |k: usize| {
        let estimate = Se3::from_row_major_3x4(&states[k].cam_from_lidar).unwrap_or_default();
        let e = camera_frame_error(&estimate, &truth[k]);
        [e.rot_norm(), e.trans_norm()]
    };
    // Settled: before the first change, and from each change's first declaration on (or
    // never, for an undetected one) until the next change.
    let mut settled = vec![];
    for (k, state) in states.iter().enumerate() {
        let t = state.time_s;
        let last = changes.iter().rev().find(|c| c.time_s <= t);
        let ok = match last {
            None => true,
            Some(c) => c.delay_s.is_some_and(|d| t >= c.time_s + d),
        };
        if ok {
            settled.push(error(k));
        }
    }
    let mean = |i: usize| match settled.is_empty() {
        true => f64::NAN,
        false => settled.iter().map(|e| e[i]).sum::<f64>() / settled.len() as f64,
    };
    let (t0, t1) = (
        states.first().map_or(0.0, |s| s.time_s),
        states.last().map_or(0.0, |s| s.time_s),
    );
    // Each frame stands for one frame interval.
    let interval = (t1 - t0) / (states.len().max(2) - 1) as f64;
    TrackScore {
        duration_s: t1 - t0 + interval,
        changes,
        false_alarms,
        repeat_detections,
        final_error: states.len().checked_sub(1).map_or([f64::NAN; 2], error),
        settled_error: [mean(0), mean(1)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use unicalib_core::hash::Rng;

    /// A stream of per-frame estimates: the truth (start changed by `jump` from frame `at`)
    /// with Gaussian errors of 0.05 deg and 0.5 cm per axis, 2 frames a second.
    fn stream(n: u32, at: u32, jump: [f64; 6], seed: u64) -> (Se3, Vec<Observation>, Vec<Se3>) {
        wandering_stream(n, at, jump, seed, 0.0, [0.05, 0.5])
    }

    /// As [`stream`], the errors an AR(1) process of lag-1 correlation `rho` with the marginal
    /// standard deviations `sd` (deg, cm): an estimator that wanders over seconds.
    fn wandering_stream(
        n: u32,
        at: u32,
        jump: [f64; 6],
        seed: u64,
        rho: f64,
        sd: [f64; 2],
    ) -> (Se3, Vec<Observation>, Vec<Se3>) {
        let start = Se3::new(
            glam::DQuat::from_rotation_y(0.1),
            DVec3::new(0.1, -0.2, 0.3),
        );
        let mut rng = Rng::new(seed);
        let (mut obs, mut truth) = (vec![], vec![]);
        let innovation = (1.0 - rho * rho).sqrt();
        let mut noise = [0.0; 6];
        for f in 0..n {
            let t = match f >= at {
                true => to_se3(&jump, &start),
                false => start,
            };
            noise = std::array::from_fn(|k| {
                let fresh = sd[(k >= 3) as usize] * rng.normal();
                match f {
                    0 => fresh,
                    _ => rho * noise[k] + innovation * fresh,
                }
            });
            obs.push(Observation {
                frame: f,
                time_s: f as f64 * 0.5,
                estimate: Some(to_se3(&noise, &t)),
                trusted: true,
            });
            truth.push(t);
        }
        (start, obs, truth)
    }

    fn run(start: Se3, obs: &[Observation]) -> Vec<TrackState> {
        run_with(TrackParams::DEFAULT, start, obs)
    }

    fn run_with(p: TrackParams, start: Se3, obs: &[Observation]) -> Vec<TrackState> {
        let mut t = Tracker::new(p, start).unwrap();
        obs.iter().map(|o| t.push(*o).unwrap()).collect()
    }

    /// An estimator whose errors wander (lag-1 correlation 0.8 at 2 frames a second, 2 cm
    /// and 0.1 deg per axis) raises false alarms when frames are taken as independent;
    /// allowing for the correlation removes most (measured: 182 against 41 in the 20
    /// streams), and a 10 cm jump is still declared in most streams.
    #[test]
    fn serial_correlation_keeps_a_wandering_estimator_from_raising_alarms() {
        let serial = TrackParams::DEFAULT;
        let independent_params = TrackParams {
            serial_correlation: false,
            ..TrackParams::DEFAULT
        };
        let (mut independent, mut widened) = (0, 0);
        for seed in 0..20 {
            let (start, obs, truth) =
                wandering_stream(120, u32::MAX, [0.0; 6], seed, 0.8, [0.1, 2.0]);
            independent +=
                score(&run_with(independent_params, start, &obs), &truth, 10.0, 2).false_alarms;
            widened += score(&run_with(serial, start, &obs), &truth, 10.0, 2).false_alarms;
        }
        assert!(
            independent >= 100 && widened * 3 <= independent,
            "false alarms in 20 streams of 60 s: independent {independent}, serial {widened}"
        );
        let detected = |p: TrackParams| {
            (0..20)
                .filter(|&seed| {
                    let jump = [0.0, 0.0, 0.0, 6.0, -8.0, 0.0];
                    let (start, obs, truth) = wandering_stream(80, 40, jump, seed, 0.8, [0.1, 2.0]);
                    let s = score(&run_with(p, start, &obs), &truth, 10.0, 2);
                    s.changes[0].delay_s.is_some_and(|d| d <= 5.0)
                })
                .count()
        };
        // Measured: 17 of 20 taken as independent, 16 with the correlation allowed for.
        let (a, b) = (detected(independent_params), detected(serial));
        assert!(
            b >= 14,
            "10 cm jumps declared within 5 s, of 20: independent {a}, serial {b}"
        );
    }

    #[test]
    fn a_steady_mounting_raises_no_alarm_and_its_estimate_tightens() {
        for seed in 0..20 {
            let (start, obs, truth) = stream(120, u32::MAX, [0.0; 6], seed);
            let states = run(start, &obs);
            let s = score(&states, &truth, 10.0, 2);
            assert_eq!(s.false_alarms, 0, "seed {seed}");
            // 30 frames' median: 1.25 x 0.5 cm / sqrt(30) = 0.11 cm per axis.
            let last = states.last().unwrap();
            assert!(s.final_error[1] < 0.6, "seed {seed}: {:?}", s.final_error);
            assert!(
                (last.sigma.trans_cm[0] - 0.11).abs() < 0.06,
                "{:?}",
                last.sigma
            );
            assert_eq!(last.frames_used, 30);
        }
    }

    #[test]
    fn jumps_are_declared_within_a_few_frames_and_re_estimated() {
        for (jump, what) in [
            ([0.0, 0.7, -0.7, 0.0, 0.0, 0.0], "1 deg"),
            ([0.0, 0.0, 0.0, 3.0, -4.0, 0.0], "5 cm"),
        ] {
            for seed in 0..10 {
                let (start, obs, truth) = stream(80, 40, jump, seed);
                let states = run(start, &obs);
                let s = score(&states, &truth, 10.0, 2);
                assert_eq!(s.false_alarms, 0, "{what} seed {seed}");
                let c = &s.changes[0];
                assert_eq!(c.first_frame, 40);
                // Declared once the window holds enough of the new mounting, plus the
                // confirmation: within window + confirm frames.
                let delay = c
                    .delay_s
                    .unwrap_or_else(|| panic!("{what} seed {seed}: missed"));
                assert!(delay <= 3.5, "{what} seed {seed}: {delay} s");
                let e = states.iter().find_map(|s| s.event.clone()).unwrap();
                assert!(
                    e.change_frame.abs_diff(40) <= 1,
                    "{what}: placed at {}",
                    e.change_frame
                );
                assert!(
                    s.final_error[0] < 0.05 && s.final_error[1] < 0.6,
                    "{what}: {:?}",
                    s.final_error
                );
            }
        }
    }

    /// Frames from 40 on wildly wrong but not trusted change nothing; trusted, they are a
    /// change.
    #[test]
    fn untrusted_frames_are_left_out() {
        let (start, mut obs, truth) = stream(80, u32::MAX, [0.0; 6], 3);
        for o in obs.iter_mut().filter(|o| o.frame >= 40) {
            o.estimate = Some(to_se3(&[5.0, 0.0, 0.0, 30.0, 0.0, 0.0], &start));
            o.trusted = false;
        }
        let s = score(&run(start, &obs), &truth, 10.0, 2);
        assert_eq!(s.false_alarms, 0);
        assert!(s.final_error[0] < 0.05, "{:?}", s.final_error);
        for o in obs.iter_mut() {
            o.trusted = true;
        }
        let bad = score(&run(start, &obs), &truth, 10.0, 2);
        assert_eq!(bad.false_alarms, 1, "{bad:?}");
    }

    #[test]
    fn a_jump_below_the_smallest_change_is_not_declared() {
        let (start, obs, truth) = stream(80, 40, [0.0, 0.0, 0.0, 0.5, 0.5, 0.0], 1);
        let s = score(&run(start, &obs), &truth, 10.0, 2);
        assert_eq!(s.changes.len(), 1);
        assert_eq!(s.changes[0].detected_frame, None);
        assert_eq!(s.false_alarms, 0);
    }

    #[test]
    fn frames_out_of_time_order_and_bad_settings_are_refused() {
        let mut t = Tracker::new(TrackParams::DEFAULT, Se3::IDENTITY).unwrap();
        let o = |frame, time_s| Observation {
            frame,
            time_s,
            estimate: None,
            trusted: false,
        };
        t.push(o(0, 1.0)).unwrap();
        assert!(matches!(
            t.push(o(1, 1.0)),
            Err(TrackError::OutOfOrder { frame: 1, .. })
        ));
        let p = TrackParams {
            window: 1,
            ..TrackParams::DEFAULT
        };
        assert!(Tracker::new(p, Se3::IDENTITY).is_err());
        let p = TrackParams {
            z: f64::NAN,
            ..TrackParams::DEFAULT
        };
        assert!(Tracker::new(p, Se3::IDENTITY).is_err());
    }
}
