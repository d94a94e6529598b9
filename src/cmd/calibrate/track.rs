//! `calibrate --track`: every frame in time order, each calibrated from the tracker's current
//! estimate; the sliding-window estimate, its 1-sigma and the declared changes of the
//! mounting (`unicalib_calib::track`) go to `track.json` and `track.png`, and with `--gt` how
//! the track did against each frame's true extrinsic.
use super::{Calibrated, Run};
use anyhow::{Context, Result};
use serde::Serialize;
use unicalib_calib::confidence::camera_frame_error;
use unicalib_calib::pipeline::{calibrate, FlowSource};
use unicalib_calib::plot::{line_panel, Canvas};
use unicalib_calib::track::{
    offset_extrinsic, score, Observation, TrackParams, TrackScore, TrackState, Tracker,
};
use unicalib_core::io::frame::read_frame;
use unicalib_core::Se3;

#[derive(clap::Args, Clone, Debug)]
pub struct TrackArgs {
    /// Track the extrinsic over the sequence instead (every frame, in time order, each from
    /// the current estimate): writes track.json and track.png, and calibration.json for the
    /// mounting of the last frames.
    #[arg(long)]
    pub track: bool,
    /// Frames in the recent window compared with the older frames of the same mounting.
    #[arg(long, default_value_t = TrackParams::DEFAULT.window)]
    pub track_window: usize,
    /// The standardised difference of the windows' medians that declares a change.
    #[arg(long, default_value_t = TrackParams::DEFAULT.z)]
    pub track_z: f64,
    /// Consecutive frames the test must hold before a change is declared.
    #[arg(long, default_value_t = TrackParams::DEFAULT.confirm)]
    pub track_confirm: usize,
    /// The smallest change declared: rotation, degrees.
    #[arg(long, default_value_t = TrackParams::DEFAULT.min_rotation_deg)]
    pub track_min_rotation_deg: f64,
    /// The smallest change declared: translation, centimetres.
    #[arg(long, default_value_t = TrackParams::DEFAULT.min_translation_cm)]
    pub track_min_translation_cm: f64,
    /// Widen the change test for serially correlated estimates (consecutive frames err
    /// alike; `TrackParams::serial_correlation`): true or false.
    #[arg(long, default_value_t = TrackParams::DEFAULT.serial_correlation, action = clap::ArgAction::Set)]
    pub track_serial_correlation: bool,
    /// Replay the per-frame estimates of an earlier run's track.json instead of calibrating
    /// (to try tracker settings; each frame's estimate is kept as it was, although its
    /// calibration started from that run's track). Writes track.json and track.png only.
    #[arg(long)]
    pub track_from: Option<std::path::PathBuf>,
    /// With --gt: how long after a true change a declaration still counts as its detection
    /// (later, it is a false alarm), seconds.
    #[arg(long, default_value_t = 10.0)]
    pub track_max_delay_s: f64,
}

impl TrackArgs {
    pub fn params(&self) -> TrackParams {
        TrackParams {
            window: self.track_window,
            z: self.track_z,
            confirm: self.track_confirm,
            min_rotation_deg: self.track_min_rotation_deg,
            min_translation_cm: self.track_min_translation_cm,
            serial_correlation: self.track_serial_correlation,
            ..TrackParams::DEFAULT
        }
    }
}

/// How far from a true change (frames) a declaration may place it and still count as its
/// detection.
const PLACEMENT_FRAMES: u32 = 2;

/// An earlier run's start and per-frame observations (`--track-from`).
fn read_replay(
    path: &std::path::Path,
) -> Result<(Se3, std::collections::BTreeMap<u32, Observation>)> {
    #[derive(serde::Deserialize)]
    struct Earlier {
        start: [f64; 12],
        states: Vec<TrackState>,
    }
    let text = unicalib_core::io::read_text_bounded(path, 1 << 28)?;
    let e: Earlier = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a track.json", path.display()))?;
    let start = Se3::from_row_major_3x4(&e.start)
        .with_context(|| format!("{}: start is not a rigid transform", path.display()))?;
    let observed = (e.states.iter())
        .map(|s| {
            let o = Observation {
                frame: s.frame,
                time_s: s.time_s,
                estimate: s.frame_offset.map(|o| offset_extrinsic(&o, &start)),
                trusted: s.frame_offset.is_some(),
            };
            (s.frame, o)
        })
        .collect();
    Ok((start, observed))
}

/// `track.json`.
#[derive(Serialize)]
struct TrackRecord {
    params: TrackParams,
    /// The extrinsic the track starts from, 3x4 row-major.
    start: [f64; 12],
    states: Vec<TrackState>,
    /// With --gt: each frame's true extrinsic relative to the start and the estimate's error
    /// (rotation deg, translation cm).
    #[serde(skip_serializing_if = "Option::is_none")]
    truth: Option<Vec<TruthRow>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    score: Option<TrackScore>,
}

#[derive(Serialize)]
struct TruthRow {
    frame: u32,
    offset: unicalib_calib::confidence::AxisValues,
    error: [f64; 2],
}

impl Run<'_> {
    /// Tracks the extrinsic over `frames`; returns the frames of the last mounting (those the
    /// verdict trusts, or all with an estimate where it trusts none) for calibration.json.
    pub(super) fn track(
        &self,
        frames: &[u32],
        source: &mut dyn FlowSource,
    ) -> Result<Vec<Calibrated>> {
        let a = self.a;
        let params = a.track.params();
        let replay = match &a.track.track_from {
            Some(p) => Some(read_replay(p)?),
            None => None,
        };
        // A replay starts where its run did; a run, from its first frame's initial guess.
        let mut tracker = match &replay {
            Some((start, _)) => Some(Tracker::new(params, *start)?),
            None => None,
        };
        let (mut states, mut truth, mut done) = (vec![], vec![], vec![]);
        let pb = crate::progress::bar(
            frames.len() as u64,
            "track {bar:30} {pos}/{len} frames {elapsed} (eta {eta})",
        );
        for &i in frames {
            if let Some((_, observed)) = &replay {
                let o = *observed.get(&i).with_context(|| {
                    format!(
                        "{} has no frame {i}",
                        a.track.track_from.as_ref().unwrap().display()
                    )
                })?;
                let s = tracker.as_mut().expect("a replay's tracker").push(o)?;
                print_state(&s, o.trusted, None);
                if a.gt {
                    // A rendered sequence's per-frame truth needs no frame read.
                    let t = match self.recorded_truth(i)? {
                        Some(t) => t,
                        None => {
                            let f = read_frame(self.layout, &a.data, i, a.sequence.as_deref())?;
                            self.truth(i, &f)?.context("no ground truth")?
                        }
                    };
                    truth.push(t);
                }
                states.push(s);
                continue;
            }
            let (f, p, t_init, cf) = self.read(i, tracker.as_ref().map(Tracker::current))?;
            let tracker = match &mut tracker {
                Some(t) => t,
                None => tracker.insert(Tracker::new(params, t_init)?),
            };
            let outcome = cf.and_then(|cf| {
                let c = calibrate(source, &[&cf], &p, &self.pnp, &self.opts, i as u64)?;
                let r = c.result.with_context(|| format!("calibrating frame {i}"))?;
                let d = self.second_start(source, &[&cf], &r, i as u64)?;
                Ok((r, d))
            });
            let time_s = f.timestamp.unwrap_or(i as f64);
            let (estimate, trusted) = match &outcome {
                Ok((r, d)) => {
                    let trusted = self.stated(r, *d).is_none_or(|s| s.trustworthy);
                    (Some(r.cam_from_lidar), trusted)
                }
                Err(_) => (None, false),
            };
            let s = tracker.push(Observation {
                frame: i,
                time_s,
                estimate,
                trusted,
            })?;
            pb.suspend(|| print_state(&s, trusted, outcome.as_ref().err()));
            if a.gt {
                truth.push(self.truth(i, &f)?.context("no ground truth")?);
            }
            if s.event.is_some() {
                done.clear();
            }
            if let Ok((r, d)) = outcome {
                done.push((i, r, f, d, trusted));
            }
            states.push(s);
            pb.inc(1);
        }
        pb.finish_and_clear();
        let start = tracker.context("no frames to track")?.start();
        let truth = a.gt.then_some(truth);
        let score = truth
            .as_ref()
            .map(|t| score(&states, t, a.track.track_max_delay_s, PLACEMENT_FRAMES));
        if let Some(s) = &score {
            print_score(s);
        }
        let rows = truth.as_ref().map(|t| {
            (states.iter().zip(t))
                .map(|(s, t)| {
                    let est = Se3::from_row_major_3x4(&s.cam_from_lidar).unwrap_or_default();
                    let e = camera_frame_error(&est, t);
                    TruthRow {
                        frame: s.frame,
                        offset: camera_frame_error(t, &start),
                        error: [e.rot_norm(), e.trans_norm()],
                    }
                })
                .collect::<Vec<_>>()
        });
        plot(&states, rows.as_deref(), &a.out.join("track.png"))?;
        let record = TrackRecord {
            params,
            start: start.to_row_major_3x4(),
            states,
            truth: rows,
            score,
        };
        let path = a.out.join("track.json");
        let text = serde_json::to_string_pretty(&record)?;
        unicalib_core::io::atomic::write_atomic(&path, text.as_bytes())?;
        println!(
            "track: {} and {}",
            path.display(),
            a.out.join("track.png").display()
        );
        // The last mounting's frames, trusted ones where there are any.
        let any_trusted = done.iter().any(|d| d.4);
        Ok(done
            .into_iter()
            .filter(|d| d.4 || !any_trusted)
            .map(|(i, r, f, d, _)| (i, r, f, d))
            .collect())
    }
}

fn print_state(s: &TrackState, trusted: bool, failed: Option<&anyhow::Error>) {
    let frame = match (&s.frame_offset, failed) {
        (_, Some(e)) => format!("FAILED ({e:#})"),
        (None, None) if !trusted => "not trusted".to_string(),
        (Some(o), _) => format!(
            "{:.3} deg, {:.2} cm from the start",
            o.rot_norm(),
            o.trans_norm()
        ),
        (None, None) => "no estimate".to_string(),
    };
    let z = s.z.map_or("-".into(), |z| format!("{z:.1}"));
    println!(
        "frame {} ({:.2} s): {frame}; tracked {:.3} deg, {:.2} cm from the start (1-sigma {:.3} deg, {:.2} cm; {} frames; z {z})",
        s.frame,
        s.time_s,
        s.offset.rot_norm(),
        s.offset.trans_norm(),
        s.sigma.rot_norm(),
        s.sigma.trans_norm(),
        s.frames_used
    );
    if let Some(e) = &s.event {
        println!(
            "  CHANGE declared at frame {} ({:.2} s), placed at frame {}: {:.3} deg, {:.2} cm (z {:.1})",
            e.detected_frame,
            e.detected_time_s,
            e.change_frame,
            e.change.rot_norm(),
            e.change.trans_norm(),
            e.z
        );
    }
}

fn print_score(s: &TrackScore) {
    for c in &s.changes {
        match c.delay_s {
            Some(d) => println!(
                "true change at frame {} ({:.2} s; {:.3} deg, {:.2} cm): detected at frame {}, {d:.2} s later",
                c.first_frame,
                c.time_s,
                c.rotation_deg,
                c.translation_cm,
                c.detected_frame.unwrap_or_default()
            ),
            None => println!(
                "true change at frame {} ({:.2} s; {:.3} deg, {:.2} cm): MISSED",
                c.first_frame, c.time_s, c.rotation_deg, c.translation_cm
            ),
        }
    }
    println!(
        "false alarms {} in {:.1} s ({} repeat declarations of a change); error at the last frame {:.3} deg, {:.2} cm; mean while settled {:.3} deg, {:.2} cm",
        s.false_alarms,
        s.duration_s,
        s.repeat_detections,
        s.final_error[0],
        s.final_error[1],
        s.settled_error[0],
        s.settled_error[1]
    );
}

/// Rotation and translation from the start over time: each frame's estimate (dashes), the
/// track, the truth, and the declared changes (vertical lines).
fn plot(states: &[TrackState], truth: Option<&[TruthRow]>, path: &std::path::Path) -> Result<()> {
    let mut c = Canvas::new(1200, 760);
    let dt = match states {
        [a, b, ..] => 0.3 * (b.time_s - a.time_s),
        _ => 0.1,
    };
    for (k, (title, ylabel)) in [
        ("rotation from the start", "deg"),
        ("translation from the start", "cm"),
    ]
    .into_iter()
    .enumerate()
    {
        let norm = |v: &unicalib_calib::confidence::AxisValues| match k {
            0 => v.rot_norm(),
            _ => v.trans_norm(),
        };
        let mut frames = vec![];
        for s in states {
            if let Some(o) = &s.frame_offset {
                let y = norm(o);
                frames.extend([(s.time_s - dt, y), (s.time_s + dt, y), (f64::NAN, f64::NAN)]);
            }
        }
        let tracked: Vec<(f64, f64)> = states.iter().map(|s| (s.time_s, norm(&s.offset))).collect();
        let top = (frames.iter().chain(&tracked))
            .map(|p| p.1)
            .filter(|y| y.is_finite())
            .fold(0.0, f64::max);
        let mut declared = vec![];
        for s in states.iter().filter(|s| s.event.is_some()) {
            declared.extend([(s.time_s, 0.0), (s.time_s, top), (f64::NAN, f64::NAN)]);
        }
        let mut series = vec![("frames", frames), ("tracked", tracked)];
        if let Some(t) = truth {
            let t = (states.iter().zip(t)).map(|(s, r)| (s.time_s, norm(&r.offset)));
            series.push(("truth", t.collect()));
        }
        series.push(("declared change", declared));
        line_panel(
            &mut c,
            0,
            380 * k as i64,
            1200,
            380,
            title,
            "time, s",
            ylabel,
            &series,
            false,
        );
    }
    c.save(path)?;
    Ok(())
}
