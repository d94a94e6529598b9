//! The one pipeline with the oracle and a bounded source: frames of one rig together, the
//! bound and the fewest passes a source asks for, the edge step without camera depth.
use unicalib_calib::depth::camera_depth::MonoDepthErrorModel;
use unicalib_calib::edges::EdgeRefineParams;
use unicalib_calib::frame::{CalibFrame, CameraDepthSource};
use unicalib_calib::oracle::{OracleFlow, OracleNoise};
use unicalib_calib::perturb::{PerturbRange, Perturbation};
use unicalib_calib::pipeline::*;
use unicalib_calib::pnp::PnpParams;
use unicalib_core::geometry::Se3;
use unicalib_core::hash::Rng;
use unicalib_core::sensor::kitti_00::kitti_00_camera;

/// Points scattered in front of KITTI 00's camera (LiDAR frame: x forward), no depth map.
fn frame(name: &str, seed: u64) -> CalibFrame {
    let (camera, cam_from_lidar) = kitti_00_camera();
    let mut r = Rng::new(seed);
    let points = (0..4000)
        .map(|_| {
            let x = r.range(4.0, 40.0);
            [
                x as f32,
                r.range(-x / 2.0, x / 2.0) as f32,
                r.range(-1.7, 2.0) as f32,
                0.5,
            ]
        })
        .collect();
    CalibFrame::new(
        name.into(),
        0,
        points,
        &camera,
        cam_from_lidar,
        CameraDepthSource::Absent,
    )
    .unwrap()
}

fn options(passes: usize, edge: bool) -> PipelineOptions {
    PipelineOptions {
        passes,
        max_correction: Some(2.0),
        max_pass_step: None,
        rotation_only_passes: 0,
        edge_refine: edge.then(EdgeRefineParams::default),
        deskew: true,
    }
}

const P: Perturbation = Perturbation {
    roll_deg: 3.0,
    pitch_deg: -2.0,
    yaw_deg: 4.0,
    x_m: 0.08,
    y_m: -0.05,
    z_m: 0.06,
};

#[test]
fn frames_of_one_rig_calibrate_together_and_frames_of_two_rigs_are_refused() {
    let (a, b) = (frame("a", 1), frame("b", 2));
    let mut oracle = OracleFlow::new(OracleNoise::default());
    let pnp = PnpParams::default();
    let c = calibrate(&mut oracle, &[&a, &b], &P, &pnp, &options(1, false), 0).unwrap();
    let r = c.result.unwrap();
    assert!(
        r.error.trans_mean_cm < 1e-3 && r.error.rot_mean_deg < 1e-4,
        "{:?}",
        r.error
    );
    assert_eq!(c.passes, 1);
    assert_eq!(c.passes_error, Some(r.error));
    // One PnP over both frames' matches.
    let mut one = |f: &CalibFrame| {
        let c = calibrate(&mut oracle, &[f], &P, &pnp, &options(1, false), 0).unwrap();
        c.result.unwrap().correspondences
    };
    assert_eq!(r.correspondences, one(&a) + one(&b));
    let mut moved = frame("c", 3);
    moved.cam_from_lidar = Se3::from_translation(glam::DVec3::X * 0.01) * moved.cam_from_lidar;
    let e = calibrate(&mut oracle, &[&a, &moved], &P, &pnp, &options(1, false), 0);
    assert!(matches!(e, Err(PipelineError::NotOneRig { .. })), "{e:?}");
    let e = calibrate(&mut oracle, &[], &P, &pnp, &options(1, false), 0);
    assert!(matches!(e, Err(PipelineError::NoFrame)), "{e:?}");
}

/// A source that assumes a range: the oracle's matches, the cascade's bound.
struct Bounded(OracleFlow, PerturbRange);

impl FlowSource for Bounded {
    fn min_passes(&self) -> usize {
        2
    }
    fn assumed_range(&self) -> Option<PerturbRange> {
        Some(self.1)
    }
    fn begin(&mut self, f: &[&CalibFrame]) -> Result<(), SourceError> {
        self.0.begin(f)
    }
    fn matches(&mut self, q: &PassQuery, t: &mut StageTimes) -> Result<PassMatches, SourceError> {
        self.0.matches(q, t)
    }
    fn edge_depth_model(&self) -> &MonoDepthErrorModel {
        self.0.edge_depth_model()
    }
}

#[test]
fn a_correction_beyond_the_assumed_range_fails_and_the_source_sets_the_fewest_passes() {
    let f = frame("a", 4);
    let pnp = PnpParams::default();
    let noise = OracleNoise {
        noise_px: 0.5,
        ..OracleNoise::default()
    };
    let wide = PerturbRange {
        rot_deg: 10.0,
        trans_m: 0.25,
    };
    let mut ok = Bounded(OracleFlow::new(noise), wide);
    let c = calibrate(&mut ok, &[&f], &P, &pnp, &options(1, false), 7).unwrap();
    assert_eq!(c.passes, 2, "min_passes wins over options.passes");
    assert!(c.result.unwrap().error.rot_mean_deg < 0.01);
    let narrow = PerturbRange {
        rot_deg: 1.0,
        trans_m: 0.25,
    };
    let mut tight = Bounded(OracleFlow::new(noise), narrow);
    let c = calibrate(&mut tight, &[&f], &P, &pnp, &options(1, false), 7).unwrap();
    assert!(
        matches!(c.result, Err(CalibFailure::BeyondTrainedRange { factor, .. }) if factor == 2.0),
        "{:?}",
        c.result
    );
    assert_eq!(c.passes_error, None);
}

#[test]
fn the_edge_step_keeps_the_estimate_of_a_frame_without_camera_depth_and_says_why() {
    let f = frame("a", 5);
    let mut oracle = OracleFlow::new(OracleNoise::default());
    let c = calibrate(
        &mut oracle,
        &[&f],
        &P,
        &PnpParams::default(),
        &options(1, true),
        0,
    )
    .unwrap();
    match &c.edge {
        Some(EdgeOutcome::Kept(why)) => assert!(why.contains("no camera depth"), "{why}"),
        e => panic!("expected the estimate kept, got {e:?}"),
    }
    assert_eq!(c.passes_error, Some(c.result.unwrap().error));
}

/// A source whose second pass answers as if the residual were 30 cm further off along z (a
/// stage that misreads its input), with a 5 cm / 1 deg range for that pass.
struct WildSecondPass(OracleFlow);

impl FlowSource for WildSecondPass {
    fn min_passes(&self) -> usize {
        3
    }
    fn assumed_range(&self) -> Option<PerturbRange> {
        Some(PerturbRange {
            rot_deg: 10.0,
            trans_m: 0.25,
        })
    }
    fn pass_range(&self, pass: usize) -> Option<PerturbRange> {
        (pass > 0).then_some(PerturbRange {
            rot_deg: 1.0,
            trans_m: 0.05,
        })
    }
    fn begin(&mut self, f: &[&CalibFrame]) -> Result<(), SourceError> {
        self.0.begin(f)
    }
    fn matches(&mut self, q: &PassQuery, t: &mut StageTimes) -> Result<PassMatches, SourceError> {
        if q.pass != 1 {
            return self.0.matches(q, t);
        }
        let off = Perturbation {
            z_m: q.residual.z_m + 0.3,
            ..*q.residual
        };
        let wild = PassQuery {
            residual: &off,
            frame: q.frame,
            ..*q
        };
        self.0.matches(&wild, t)
    }
    fn edge_depth_model(&self) -> &MonoDepthErrorModel {
        self.0.edge_depth_model()
    }
}

#[test]
fn each_pass_step_is_recorded_and_one_beyond_its_range_is_dropped_when_bounded() {
    let f = frame("a", 6);
    let pnp = PnpParams::default();
    let run = |max_pass_step| {
        let mut wild = WildSecondPass(OracleFlow::new(OracleNoise::default()));
        let opts = PipelineOptions {
            max_pass_step,
            ..options(3, false)
        };
        calibrate(&mut wild, &[&f], &P, &pnp, &opts, 0).unwrap()
    };
    // Unbounded, the wild step is taken (the third pass, right again, undoes it): every step
    // is kept and recorded.
    let c = run(None);
    assert_eq!(c.steps.len(), 3);
    assert!(c.steps.iter().all(|s| s.kept));
    assert!(
        (c.steps[1].step.z_m.abs() - 0.3).abs() < 0.01,
        "{:?}",
        c.steps[1]
    );
    // Bounded at 2x the pass's range (10 cm), the 30 cm step is dropped and the estimate
    // stays the first pass's, which the third pass confirms.
    let c = run(Some(2.0));
    assert_eq!(c.steps.len(), 3);
    assert!(
        c.steps[0].kept && !c.steps[1].kept && c.steps[2].kept,
        "{:?}",
        c.steps
    );
    assert!(c.steps[2].step.z_m.abs() < 0.01, "{:?}", c.steps[2]);
    let e = c.result.unwrap().error;
    assert!(e.trans_mean_cm < 0.1 && e.rot_mean_deg < 0.01, "{e:?}");
    assert_eq!(c.passes, 3);
}

#[test]
fn a_rotation_only_pass_keeps_the_cameras_position_and_the_next_pass_corrects_it() {
    let f = frame("a", 7);
    let pnp = PnpParams::default();
    let run = |passes, rotation_only_passes| {
        let mut oracle = OracleFlow::new(OracleNoise::default());
        let opts = PipelineOptions {
            rotation_only_passes,
            ..options(passes, false)
        };
        calibrate(&mut oracle, &[&f], &P, &pnp, &opts, 0).unwrap()
    };
    // One rotation-only pass: the rotation is found, the step moves the camera nowhere.
    let c = run(1, 1);
    let s = c.steps[0].step;
    assert_eq!((s.x_m, s.y_m, s.z_m), (0.0, 0.0, 0.0));
    let e = c.result.unwrap().error;
    assert!(e.rot_mean_deg < 1e-3, "{e:?}");
    assert!(
        e.trans_mean_cm > 3.0,
        "the translation error is left: {e:?}"
    );
    // A second, full pass then corrects the translation too.
    let e = run(2, 1).result.unwrap().error;
    assert!(e.trans_mean_cm < 1e-3 && e.rot_mean_deg < 1e-4, "{e:?}");
}
