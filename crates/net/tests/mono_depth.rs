//! The learned camera depth: analytic checks of its camera model and loss, strict weights
//! files, resumable training, and prediction shapes (tiny networks on made-up frames; the
//! bundled network's accuracy is tests/network.rs's).
use tch::{Device, Kind, Tensor};
use unicalib_core::sensor::PinholeCamera;
use unicalib_net::mono_depth::data::{focal_scale, DepthFrame};
use unicalib_net::mono_depth::loss::depth_loss;
use unicalib_net::mono_depth::model::{DepthPrediction, LOG_DEPTH_OFFSET};
use unicalib_net::mono_depth::train::{train, DepthTrainOptions, CHECKPOINT, WEIGHTS};
use unicalib_net::mono_depth::{LearnedDepth, MonoDepthConfig};

fn kitti_camera() -> PinholeCamera {
    PinholeCamera {
        width: 1241,
        height: 376,
        fx: 718.856,
        fy: 718.856,
        cx: 607.19,
        cy: 185.22,
    }
}

#[test]
fn kittis_camera_is_about_the_canonical_one_and_focal_length_scales_depth() {
    let cfg = MonoDepthConfig::DEFAULT;
    // 718.856 px at 1241 wide is 240.96 at 416; at 376 high, 244.73 at 128: geometric mean
    // 242.84 over 240.
    let s = focal_scale(&kitti_camera(), &cfg);
    assert!((s - 242.84 / 240.0).abs() < 1e-3, "{s}");
    // Twice the focal length: twice the depth for the same image.
    let mut long = kitti_camera();
    (long.fx, long.fy) = (2.0 * long.fx, 2.0 * long.fy);
    assert!((focal_scale(&long, &cfg) / s - 2.0).abs() < 1e-12);
}

/// A prediction whose log depth is the target's plus `offset` (sky where the truth has none).
fn prediction_with_offset(depth: &Tensor, scale: &Tensor, offset: f64) -> DepthPrediction {
    let log = depth.clamp(0.5, 200.0).log() - scale.log().view([-1, 1, 1, 1]) + offset;
    DepthPrediction {
        log_depth: log,
        sky_logit: (depth.eq(0.0).to_kind(Kind::Float) - 0.5) * 40.0,
    }
}

#[test]
fn the_loss_is_zero_at_the_truth_and_keeps_part_of_a_scale_error() {
    let cfg = MonoDepthConfig::DEFAULT;
    // Drawn under the generator's guard: a training run in this process may be seeding it.
    let depth = {
        let _generator = unicalib_net::torch_rng();
        Tensor::rand([2, 1, 32, 64], (Kind::Float, Device::Cpu)) * 60.0 + 2.0
    };
    let _ = depth.narrow(2, 0, 4).fill_(0.0); // a sky band
    let scale = Tensor::from_slice(&[1.0f32, 1.3]);
    let exact = depth_loss(
        &prediction_with_offset(&depth, &scale, 0.0),
        &depth,
        &scale,
        &cfg,
    );
    assert!(
        exact.silog < 1e-3 && exact.gradient < 1e-6 && exact.sky < 1e-6,
        "{exact:?}"
    );
    // A depth off by a constant factor e^c: silog = sqrt(c^2 - lambda c^2), no gradient term.
    let c = 0.2;
    let off = depth_loss(
        &prediction_with_offset(&depth, &scale, c),
        &depth,
        &scale,
        &cfg,
    );
    let want = (c * c * (1.0 - cfg.silog_lambda)).sqrt();
    assert!((off.silog - want).abs() < 1e-4, "{} vs {want}", off.silog);
    assert!(off.gradient < 1e-5, "{}", off.gradient);
}

/// Made-up frames: a ground plane whose depth grows towards the horizon, sky above, an image
/// that darkens with depth.
fn frames(cfg: &MonoDepthConfig, n: usize) -> Vec<DepthFrame> {
    let (w, h) = (cfg.input_width as i64, cfg.input_height as i64);
    (0..n)
        .map(|k| {
            let rows = Tensor::arange(h, (Kind::Float, Device::Cpu)).view([1, h, 1]);
            let horizon = (h / 3 + k as i64 % 4) as f64;
            let depth = (rows.shallow_clone() - horizon + 1.0).clamp_min(0.0);
            let depth = (Tensor::from(40.0f32) / depth.clamp_min(1e-3))
                * rows.gt(horizon).to_kind(Kind::Float);
            let depth = depth.expand([1, h, w], false).contiguous();
            let grey =
                (Tensor::from(1.0f32) - depth.clamp(0.0, 50.0) / 60.0).expand([3, h, w], false);
            DepthFrame {
                name: format!("made-up/{k}"),
                rgb: grey.contiguous(),
                depth,
                focal_scale: 1.0,
            }
        })
        .collect()
}

fn options(
    cfg: &MonoDepthConfig,
    out: &std::path::Path,
    stop_after: Option<u64>,
) -> DepthTrainOptions {
    DepthTrainOptions {
        config: cfg.clone(),
        train_frames: frames(cfg, 6),
        val_frames: frames(cfg, 2),
        out: out.into(),
        resume: true,
        device: Device::Cpu,
        stop_after,
        data_name: "made-up".into(),
        init: None,
    }
}

#[test]
fn a_resumed_run_ends_bit_for_bit_where_an_uninterrupted_one_does() {
    let cfg = MonoDepthConfig::TINY;
    let (one, two) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    // A neighbour in the same process keeps drawing from libtorch's one generator, under its
    // guard as every draw in this crate is, while the runs seed it and build their networks.
    let done = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|s| {
        s.spawn(|| {
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                let _generator = unicalib_net::torch_rng();
                let _ = Tensor::rand([4096], (Kind::Float, Device::Cpu));
            }
        });
        train(options(&cfg, one.path(), None), |_| {}, |_, _| {}).unwrap();
        train(options(&cfg, two.path(), Some(13)), |_| {}, |_, _| {}).unwrap();
        done.store(true, std::sync::atomic::Ordering::Relaxed);
    });
    assert!(two.path().join(CHECKPOINT).exists());
    let out = train(options(&cfg, two.path(), None), |_| {}, |_, _| {}).unwrap();
    assert_eq!(out.step, cfg.steps);
    for f in [CHECKPOINT, WEIGHTS, "val.csv"] {
        let (a, b) = (one.path().join(f), two.path().join(f));
        let digest = |p: &std::path::Path| unicalib_core::hash::fnv1a64(&std::fs::read(p).unwrap());
        assert_eq!(digest(&a), digest(&b), "{f} differs");
    }
    // A run with a checkpoint and no --resume is refused.
    let mut again = options(&cfg, one.path(), None);
    again.resume = false;
    let e = train(again, |_| {}, |_, _| {}).err().unwrap().to_string();
    assert!(e.contains("--resume"), "{e}");
}

#[test]
fn weights_load_strictly_and_predict_at_the_images_resolution() {
    let cfg = MonoDepthConfig::TINY;
    let dir = tempfile::tempdir().unwrap();
    train(options(&cfg, dir.path(), None), |_| {}, |_, _| {}).unwrap();
    let net = LearnedDepth::load(&dir.path().join(WEIGHTS), Device::Cpu).unwrap();
    assert_eq!(net.net.config, cfg);
    let (w, h) = (300u32, 100u32);
    let rgb = vec![[120u8, 130, 140]; (w * h) as usize];
    let d = net.predict(&rgb, w, h, &kitti_camera()).unwrap();
    assert_eq!(d.len(), (w * h) as usize);
    assert!(d
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0 && *v <= cfg.max_depth as f32));
    // A wrong pixel count is an error, not a panic.
    assert!(net.predict(&rgb[1..], w, h, &kitti_camera()).is_err());
    // A stage network's file is not a depth network's, and a file of another size is refused.
    let stage = unicalib_core::bundled::locate("weights/unicalib-cpu.safetensors").unwrap();
    let e = LearnedDepth::load(&stage, Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("__meta__"), "{e}");
    let bytes = std::fs::read(dir.path().join(WEIGHTS)).unwrap();
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(LearnedDepth::load(&cut, Device::Cpu).is_err());
    // The head's zero output is the offset's depth.
    assert!((LOG_DEPTH_OFFSET.exp() - 20.09).abs() < 0.01);
}

#[test]
fn configs_are_checked() {
    for bad in [
        "input_width = 100",
        "channels = [0, 8, 8, 8, 8]",
        "steps = 0",
        "max_lr = -1.0",
        "nonsense = 1",
    ] {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.toml");
        std::fs::write(&f, bad).unwrap();
        assert!(
            MonoDepthConfig::load(f.to_str().unwrap()).is_err(),
            "{bad} accepted"
        );
    }
    assert_eq!(
        MonoDepthConfig::load("default").unwrap(),
        MonoDepthConfig::DEFAULT
    );
}
