//! The network crate alone: shapes, module behaviour on tiny inputs, losses against hand
//! values, overfitting one tiny batch, exact checkpoint round trips, strict loading, growing
//! a network, strict configs. (The tests through the binary are the repository's
//! `tests/network.rs`.)
use tch::{nn, Device, Kind, Tensor};
use unicalib_net::checkpoint::{self, CheckpointMeta};
use unicalib_net::config::StageConfig;
use unicalib_net::corr::CorrPyramid;
use unicalib_net::loss::{pixel_loss, sequence_loss, LossKind};
use unicalib_net::model::{
    convex_upsample, coords_grid, parameter_count, CameraFeatureCache, NetInput, Prediction,
};
use unicalib_net::optim::{AdamW, OneCycle};
use unicalib_net::UniCalibNet;

fn tiny() -> StageConfig {
    StageConfig::load("tiny").unwrap()
}

fn random_input(b: i64, h: i64, w: i64) -> NetInput {
    tch::manual_seed(3);
    let r = || Tensor::rand([b, 1, h, w], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    NetInput {
        lidar_dense: r(),
        lidar_sparse: r(),
        camera: r(),
    }
}

fn meta(cfg: &StageConfig, step: u64) -> CheckpointMeta {
    CheckpointMeta {
        unicalib_version: "test".into(),
        config: cfg.clone(),
        step,
        train_seconds: None,
        digest: None,
        data: "none".into(),
        init: None,
    }
}

#[test]
fn forward_returns_every_iteration_at_full_resolution() {
    let cfg = tiny();
    let vs = nn::VarStore::new(Device::Cpu);
    let net = UniCalibNet::new(&vs.root(), &cfg.model);
    let x = random_input(2, 32, 64);
    UniCalibNet::check_input(&x).unwrap();
    let preds = net.forward_t(&x, 3, false);
    assert_eq!(preds.len(), 4, "initial prediction + 3 iterations");
    for p in &preds {
        assert_eq!(p.flow.size(), [2, 2, 32, 64]);
        assert_eq!(p.info.size(), [2, 2, 32, 64]);
        assert!(bool::try_from(p.flow.isfinite().all()).unwrap());
    }
    // The zero-initialised head starts from zero flow.
    assert_eq!(preds[0].flow.abs().max().double_value(&[]), 0.0);
    // Inference's pass, which skips the intermediate upsampling, gives the last one exactly
    // (with every weight moved off its initialisation, so the flow is not zero).
    tch::manual_seed(3);
    tch::no_grad(|| {
        for mut v in vs.trainable_variables() {
            let moved = &v + v.randn_like() * 0.05;
            v.copy_(&moved);
        }
    });
    let preds = net.forward_t(&x, 3, false);
    let last = net.forward_last(&x, 3);
    assert!(preds[3].flow.abs().max().double_value(&[]) > 0.0);
    assert!(last.flow.equal(&preds[3].flow) && last.info.equal(&preds[3].info));
    assert!(net.forward_last(&x, 0).flow.equal(&preds[0].flow));
    // The cascade's repeated passes reuse the camera's features: the same digits, one
    // encoding per camera map and network.
    let mut cache = CameraFeatureCache::default();
    let other_lidar = NetInput {
        lidar_dense: x.lidar_dense.flip([3]),
        lidar_sparse: x.lidar_sparse.flip([3]),
        camera: x.camera.shallow_clone(),
    };
    let cached = net.forward_last_cached(&x, 3, &mut cache);
    assert!(cached.flow.equal(&last.flow) && cached.info.equal(&last.info));
    let again = net.forward_last_cached(&other_lidar, 3, &mut cache);
    assert!(again.flow.equal(&net.forward_last(&other_lidar, 3).flow));
    assert_eq!(cache.len(), 1, "one camera map, one encoding");
    let other_camera = NetInput {
        camera: x.camera.flip([2]),
        ..random_input(2, 32, 64)
    };
    let fresh = net.forward_last_cached(&other_camera, 3, &mut cache);
    assert!(fresh.flow.equal(&net.forward_last(&other_camera, 3).flow));
    assert_eq!(cache.len(), 2);
    let net2 = UniCalibNet::new(&nn::VarStore::new(Device::Cpu).root(), &cfg.model);
    net2.forward_last_cached(&x, 3, &mut cache);
    assert_eq!(cache.len(), 1, "another network starts afresh");
    // A batch is its samples side by side (eval mode: inference batches a pass's views).
    let one = |i: i64| NetInput {
        lidar_dense: x.lidar_dense.narrow(0, i, 1),
        lidar_sparse: x.lidar_sparse.narrow(0, i, 1),
        camera: x.camera.narrow(0, i, 1),
    };
    let alone_max = |t: &Tensor| t.abs().max().double_value(&[]);
    for i in 0..2 {
        let alone = net.forward_last(&one(i), 3);
        let diff = (alone.flow - last.flow.narrow(0, i, 1)).abs().max();
        let scale = alone_max(&last.flow);
        // Rounding only: libtorch may pick other kernels (and reduction orders) for another
        // batch size or thread count, a few 1e-6 of the flow's scale (1.1e-5 seen with the
        // suite's tests running side by side); a sample mixed with another is off by O(1).
        assert!(
            diff.double_value(&[]) < 1e-4 * scale,
            "sample {i}: {diff:?} of {scale}"
        );
    }
    // Wrong sizes are an error, not a libtorch abort.
    assert!(UniCalibNet::check_input(&random_input(1, 30, 64)).is_err());
}

#[test]
fn paper_config_has_about_the_papers_parameter_count() {
    let cfg = StageConfig::load("paper").unwrap();
    let vs = nn::VarStore::new(Device::Cpu);
    let _net = UniCalibNet::new(&vs.root(), &cfg.model);
    let n = parameter_count(&vs);
    println!("paper config: {n} parameters");
    assert!((12_000_000..26_000_000).contains(&n), "{n}");
    let vs = nn::VarStore::new(Device::Cpu);
    let _net = UniCalibNet::new(&vs.root(), &StageConfig::load("cpu").unwrap().model);
    println!("cpu config: {} parameters", parameter_count(&vs));
}

#[test]
fn ablation_switches_change_the_architecture() {
    let mut cfg = tiny();
    let count = |c: &StageConfig| {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = UniCalibNet::new(&vs.root(), &c.model);
        let p = net.forward_t(&random_input(1, 32, 64), 1, false);
        assert_eq!(p.len(), 2);
        parameter_count(&vs)
    };
    let base = count(&cfg);
    cfg.model.unified_encoder = false;
    assert!(
        count(&cfg) > base,
        "separate encoders add a second feature encoder"
    );
    cfg.model.unified_encoder = true;
    cfg.model.reliability_map = false;
    assert!(count(&cfg) < base, "no reliability map removes its conv");
}

#[test]
fn correlation_lookup_at_zero_flow_is_the_scaled_dot_product() {
    tch::manual_seed(5);
    let (b, c, h, w) = (1, 8, 4, 6);
    let f1 = Tensor::randn([b, c, h, w], (Kind::Float, Device::Cpu));
    let f2 = Tensor::randn([b, c, h, w], (Kind::Float, Device::Cpu));
    let corr = CorrPyramid::new(&f1, &f2, 2, 1);
    let out = corr.lookup(&coords_grid(b, h, w, Device::Cpu));
    assert_eq!(out.size(), [b, CorrPyramid::channels(2, 1), h, w]);
    // Channel 4 of level 0 is the window's centre (dx = dy = 0).
    let dot = (&f1 * &f2).sum_dim_intlist(1, false, Kind::Float) / (c as f64).sqrt();
    let centre = out.select(1, 4);
    let diff = (centre - dot).abs().max().double_value(&[]);
    assert!(diff < 1e-5, "{diff}");
    // Channel 5 is dx = +1: the camera feature one pixel to the right.
    let right =
        (&f1.narrow(3, 0, w - 1) * &f2.narrow(3, 1, w - 1)).sum_dim_intlist(1, false, Kind::Float)
            / (c as f64).sqrt();
    let d = (out.select(1, 5).narrow(2, 0, w - 1) - right)
        .abs()
        .max()
        .double_value(&[]);
    assert!(d < 1e-5, "{d}");
}

#[test]
fn convex_upsampling_of_constant_flow_is_eight_times_it_inside() {
    let (h, w) = (4, 5);
    let flow8 = Tensor::ones([1, 2, h, w], (Kind::Float, Device::Cpu)) * 1.5;
    let info8 = Tensor::ones([1, 2, h, w], (Kind::Float, Device::Cpu)) * -2.0;
    tch::manual_seed(1);
    let mask = Tensor::randn([1, 64 * 9, h, w], (Kind::Float, Device::Cpu));
    let p = convex_upsample(&flow8, &info8, &mask);
    assert_eq!(p.flow.size(), [1, 2, 8 * h, 8 * w]);
    // Away from the zero-padded border every output is a convex combination of equal values.
    let inner = p.flow.narrow(2, 8, 8 * (h - 2)).narrow(3, 8, 8 * (w - 2));
    assert!((inner - 12.0).abs().max().double_value(&[]) < 1e-4);
    let inner = p.info.narrow(2, 8, 8 * (h - 2)).narrow(3, 8, 8 * (w - 2));
    assert!((inner + 2.0).abs().max().double_value(&[]) < 1e-4);
}

#[test]
fn losses_match_hand_computed_values() {
    let ln2 = std::f64::consts::LN_2;
    let gt = Tensor::from_slice(&[1.0f32, -2.0]).view([1, 2, 1, 1]);
    let pred = |log_var: f32, alpha_logit: f32| Prediction {
        flow: Tensor::from_slice(&[0.0f32, 0.0]).view([1, 2, 1, 1]),
        info: Tensor::from_slice(&[log_var, alpha_logit]).view([1, 2, 1, 1]),
    };
    let v = |k, p: &Prediction| pixel_loss(k, p, &gt, (-4.0, 10.0)).double_value(&[0, 0, 0, 0]);
    // |err|_1 = 3.
    assert!((v(LossKind::L1, &pred(0.0, 0.0)) - 3.0).abs() < 1e-6);
    // NLL at sigma^2 = 2 is L1 + log 4; at sigma^2 = 8: log 16 + 3 / 2.
    assert!((v(LossKind::Nll, &pred(2f32.ln(), 0.0)) - (3.0 + 2.0 * ln2)).abs() < 1e-5);
    assert!((v(LossKind::Nll, &pred(8f32.ln(), 0.0)) - (16f64.ln() + 1.5)).abs() < 1e-5);
    // PWSF at alpha = 0.5 is the average of the two.
    let pw = v(LossKind::Pwsf, &pred(8f32.ln(), 0.0));
    assert!((pw - 0.5 * ((3.0 + 2.0 * ln2) + (16f64.ln() + 1.5))).abs() < 1e-5);
    // Mixture: -log(0.5 e^-L(2) + 0.5 e^-L(8)); the wide component's log-variance is
    // ln 2 + softplus(raw), so raw = ln 3 gives ln 8.
    let mix = v(LossKind::Mixture, &pred(3f32.ln(), 0.0));
    let want = -(0.5 * (-(3.0 + 2.0 * ln2)).exp() + 0.5 * (-(16f64.ln() + 1.5)).exp()).ln();
    assert!((mix - want).abs() < 1e-5, "{mix} {want}");
    // Iteration weights gamma^(N - i) and the valid mask.
    let valid = Tensor::ones([1, 1, 1, 1], (Kind::Float, Device::Cpu));
    let ps = [pred(0.0, 0.0), pred(0.0, 0.0)];
    let l = sequence_loss(LossKind::L1, &ps, &gt, &valid, 0.8, (-4.0, 10.0)).double_value(&[]);
    assert!((l - 3.0 * 1.8).abs() < 1e-5);
    let none = Tensor::zeros([1, 1, 1, 1], (Kind::Float, Device::Cpu));
    assert_eq!(
        sequence_loss(LossKind::L1, &ps, &gt, &none, 0.8, (-4.0, 10.0)).double_value(&[]),
        0.0
    );
}

#[test]
fn every_loss_trains_its_variance_and_alpha_wherever_the_head_starts() {
    // A head whose distribution channels get no gradient learns nothing (the mixture's wide
    // component once sat under a clamp at ln 2 and stayed at the fixed width for good).
    let gt = Tensor::from_slice(&[1.0f32, -2.0]).view([1, 2, 1, 1]);
    for kind in [LossKind::Nll, LossKind::Pwsf, LossKind::Mixture] {
        for raw in [-3.0f32, 0.0, 3.0] {
            let info = Tensor::from_slice(&[raw, 0.0f32])
                .view([1, 2, 1, 1])
                .set_requires_grad(true);
            let pred = Prediction {
                flow: Tensor::zeros([1, 2, 1, 1], (Kind::Float, Device::Cpu)),
                info: info.shallow_clone(),
            };
            pixel_loss(kind, &pred, &gt, (-4.0, 10.0))
                .sum(Kind::Float)
                .backward();
            let g = Vec::<f32>::try_from(info.grad().flatten(0, -1)).unwrap();
            assert!(
                g[0].abs() > 1e-3,
                "{kind:?} at raw {raw}: no gradient to the variance"
            );
            if kind != LossKind::Nll {
                assert!(
                    g[1].abs() > 1e-3,
                    "{kind:?} at raw {raw}: no gradient to alpha"
                );
            }
        }
    }
}

#[test]
fn one_cycle_rises_then_anneals() {
    let s = OneCycle::new(1e-3, 100, 0.1);
    assert!((s.lr(0) - 1e-3 / 25.0).abs() < 1e-12);
    assert!((s.lr(10) - 1e-3).abs() < 1e-12);
    assert!(s.lr(50) < 1e-3 && s.lr(50) > s.lr(90));
    assert!(s.lr(100) < 1e-7);
}

#[test]
fn overfitting_one_tiny_batch_lowers_the_loss() {
    let cfg = tiny();
    tch::manual_seed(0);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = UniCalibNet::new(&vs.root(), &cfg.model);
    let x = random_input(2, 32, 64);
    // A smooth target flow at a random 20% of pixels.
    let gt = Tensor::cat(
        &[
            Tensor::ones([2, 1, 32, 64], (Kind::Float, Device::Cpu)) * 2.0,
            Tensor::ones([2, 1, 32, 64], (Kind::Float, Device::Cpu)) * -1.0,
        ],
        1,
    );
    let valid = Tensor::rand([2, 1, 32, 64], (Kind::Float, Device::Cpu))
        .lt(0.2)
        .to_kind(Kind::Float);
    let mut opt = AdamW::new(&vs, 0.0);
    let mut losses = vec![];
    for _ in 0..40 {
        let preds = net.forward_t(&x, 2, true);
        let loss = sequence_loss(LossKind::Pwsf, &preds, &gt, &valid, 0.8, (-4.0, 10.0));
        losses.push(loss.double_value(&[]));
        opt.zero_grad();
        loss.backward();
        opt.clip_grad_norm(1.0);
        opt.step(3e-3);
    }
    println!("losses {:?}", losses);
    assert!(
        losses[39] < 0.5 * losses[0],
        "{} -> {}",
        losses[0],
        losses[39]
    );
}

#[test]
fn checkpoints_round_trip_exactly_and_load_strictly() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny();
    tch::manual_seed(11);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = UniCalibNet::new(&vs.root(), &cfg.model);
    // Take one optimizer step so the moments are not zero.
    let mut opt = AdamW::new(&vs, 1e-5);
    let preds = net.forward_t(&random_input(1, 32, 64), 1, true);
    let loss =
        preds[1].flow.square().mean(Kind::Float) + preds[1].info.square().mean(Kind::Float) + 1.0;
    loss.backward();
    opt.step(1e-3);
    let path = dir.path().join("ck.safetensors");
    checkpoint::save(&path, &vs, Some(&opt), &meta(&cfg, 3)).unwrap();
    assert!(
        !dir.path().join("ck.tmp.safetensors").exists(),
        "no temp file left"
    );

    let loaded = checkpoint::load_weights(&path, Device::Cpu).unwrap();
    assert_eq!(loaded.meta.step, 3);
    assert_eq!(loaded.meta.config, cfg);
    let (a, b) = (vs.variables(), loaded.vs.variables());
    assert_eq!(a.len(), b.len());
    for (k, t) in &a {
        assert!(t.equal(&b[k]), "{k} differs after the round trip");
    }
    let (_, tensors) = checkpoint::read::<checkpoint::CheckpointMeta>(&path).unwrap();
    let mut opt2 = AdamW::new(&loaded.vs, 1e-5);
    opt2.load_state(&tensors, 7).unwrap();
    for ((ka, ta), (kb, tb)) in opt.state().iter().zip(opt2.state().iter()) {
        assert_eq!(ka, kb);
        assert!(ta.equal(tb), "{ka}");
    }

    // A different architecture is refused, naming what is wrong.
    let mut other = cfg.clone();
    other.model.hidden_dim = 24;
    let mut vs2 = nn::VarStore::new(Device::Cpu);
    let _n = UniCalibNet::new(&vs2.root(), &other.model);
    let e = checkpoint::load_model(&path, &mut vs2, &tensors)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("in the file") || e.contains("missing") || e.contains("unexpected"),
        "{e}"
    );
    // Corrupt and truncated files are clear errors.
    let bad = dir.path().join("bad.safetensors");
    std::fs::write(&bad, b"this is not a checkpoint").unwrap();
    let e = checkpoint::load_weights(&bad, Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("not a readable safetensors"), "{e}");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    assert!(checkpoint::load_weights(&bad, Device::Cpu).is_err());
    let e = checkpoint::load_weights(&dir.path().join("none.safetensors"), Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("no such file"), "{e}");
    // A weight that is not finite (a flipped bit, a diverged run) is refused by name.
    let (name, t) = vs
        .variables()
        .into_iter()
        .filter(|(k, _)| k.ends_with(".weight"))
        .min_by(|a, b| a.0.cmp(&b.0))
        .unwrap();
    let kept = t.view(-1).double_value(&[0]);
    tch::no_grad(|| {
        let _ = t.view(-1).get(0).fill_(f64::NAN);
    });
    let nan = dir.path().join("nan.safetensors");
    checkpoint::save(&nan, &vs, None, &meta(&cfg, 3)).unwrap();
    tch::no_grad(|| {
        let _ = t.view(-1).get(0).fill_(kept);
    });
    let e = checkpoint::load_weights(&nan, Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains(&name) && e.contains("1 of") && e.contains("not finite"),
        "{e}"
    );
    // A flipped exponent bit in one weight's data (0.24 -> 1e-20 or so) breaks the recorded
    // digest, and a step past the schedule is refused, each naming the file.
    let mut bytes = std::fs::read(&path).unwrap();
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + header_len]).unwrap();
    let offset = header[&name]["data_offsets"][0].as_u64().unwrap() as usize;
    bytes[8 + header_len + offset + 3] ^= 0x20;
    let flipped = dir.path().join("flipped.safetensors");
    std::fs::write(&flipped, &bytes).unwrap();
    let e = checkpoint::load_weights(&flipped, Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("digest") && e.contains("flipped.safetensors"),
        "{e}"
    );
    let late = dir.path().join("late.safetensors");
    checkpoint::save(&late, &vs, None, &meta(&cfg, cfg.train.steps + 1)).unwrap();
    let e = checkpoint::load_weights(&late, Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("past its config's schedule"), "{e}");
    // The same state saved twice is the same file (nothing of the wall clock in it).
    let (once, twice) = (
        dir.path().join("1.safetensors"),
        dir.path().join("2.safetensors"),
    );
    for p in [&once, &twice] {
        checkpoint::save(p, &vs, Some(&opt), &meta(&cfg, 3)).unwrap();
    }
    assert!(std::fs::read(&once).unwrap() == std::fs::read(&twice).unwrap());
    // A cascade's networks all look at the first one's window, each at its own resolution: a
    // finer stage can, one whose resolution cuts the window off the 8x8 grid is an error.
    let two = checkpoint::load_cascade(&[path.clone(), path.clone()], Device::Cpu).unwrap();
    assert_eq!(two.len(), 2);
    // The window (at its own resolution) a second stage of this config looks through.
    let second_window = |second: &StageConfig, name: &str| {
        let second_path = dir.path().join(name);
        checkpoint::save(&second_path, &vs, None, &meta(second, 3)).unwrap();
        let two = checkpoint::load_cascade(&[path.clone(), second_path], Device::Cpu).unwrap();
        let views = unicalib_net::infer::stage_views(&[two[0].stage(), two[1].stage()]).unwrap();
        (views[1].crop_width, views[1].crop_height)
    };
    let mut finer = cfg.clone();
    finer.data.downscale /= 2;
    assert_eq!(
        second_window(&finer, "finer.safetensors"),
        (2 * cfg.data.crop_width, 2 * cfg.data.crop_height)
    );
    // A stage trained on a larger window than the first's looks at its own.
    let mut wider = cfg.clone();
    wider.data.crop_width += 16;
    wider.data.crop_height += 8;
    assert_eq!(
        second_window(&wider, "wider.safetensors"),
        (cfg.data.crop_width + 16, cfg.data.crop_height + 8)
    );
    // A coarser one with a smaller window of its own must look at the first's: off the grid.
    let mut coarser = cfg.clone();
    coarser.data.downscale += 1;
    coarser.data.crop_width -= 16;
    coarser.data.crop_height -= 8;
    let other_path = dir.path().join("other.safetensors");
    checkpoint::save(&other_path, &vs, None, &meta(&coarser, 3)).unwrap();
    let e = checkpoint::load_cascade(&[path.clone(), other_path], Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("8x8 cells") && e.contains("other.safetensors"),
        "{e}"
    );
    assert!(checkpoint::load_cascade(&[], Device::Cpu).is_err());
}

/// Growing a network deeper (`block_scale`, `checkpoint::load_grown`) keeps its function: the
/// new blocks start as the identity, and they train (their scale leaves 0 in one step).
#[test]
fn a_grown_network_starts_as_the_network_it_grew_from_and_its_new_blocks_train() {
    let dir = tempfile::tempdir().unwrap();
    let small = tiny();
    let mut deep = tiny();
    deep.model.encoder_blocks = [2, 3, 2];
    deep.model.block_scale = true;
    assert!(small.model.grows_into(&deep.model));
    assert!(!deep.model.grows_into(&small.model), "no shrinking");
    let unscaled = unicalib_net::config::NetConfig {
        block_scale: false,
        ..deep.model.clone()
    };
    assert!(
        !small.model.grows_into(&unscaled),
        "new blocks need a scale"
    );
    let wider = unicalib_net::config::NetConfig {
        feature_dim: 24,
        ..deep.model.clone()
    };
    assert!(!small.model.grows_into(&wider));

    tch::manual_seed(21);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = UniCalibNet::new(&vs.root(), &small.model);
    // A trained head: the untrained one's zero flow would hide any difference.
    tch::no_grad(|| {
        let mut w = vs.variables()["flow_head.conv2.weight"].shallow_clone();
        w.copy_(&(w.randn_like() * 0.1));
    });
    let path = dir.path().join("small.safetensors");
    checkpoint::save(&path, &vs, None, &meta(&small, 0)).unwrap();
    let (_, tensors) = checkpoint::read::<checkpoint::CheckpointMeta>(&path).unwrap();

    tch::manual_seed(22);
    let mut vs2 = nn::VarStore::new(Device::Cpu);
    let grown = UniCalibNet::new(&vs2.root(), &deep.model);
    checkpoint::load_grown(&path, &mut vs2, &tensors).unwrap();
    let input = random_input(1, 32, 64);
    let (a, b) = (net.forward_last(&input, 2), grown.forward_last(&input, 2));
    assert!(
        a.flow.abs().max().double_value(&[]) > 1e-3,
        "a flow to compare"
    );
    let diff = (&a.flow - &b.flow).abs().max().double_value(&[]);
    assert!(diff < 1e-5, "the grown network's flow differs by {diff}");
    let diff = (&a.info - &b.info).abs().max().double_value(&[]);
    assert!(diff < 1e-5, "the grown network's info differs by {diff}");
    let vars = vs2.variables();
    assert_eq!(vars["fnet.layer1.0.scale"].double_value(&[0, 0, 0, 0]), 1.0);
    assert_eq!(vars["fnet.layer2.2.scale"].double_value(&[0, 0, 0, 0]), 0.0);

    let mut opt = AdamW::new(&vs2, 1e-5);
    let preds = grown.forward_t(&input, 2, true);
    // Away from the untrained head's zero flow, where the square has no gradient.
    let loss = (&preds.last().unwrap().flow - 1.0)
        .square()
        .mean(Kind::Float);
    loss.backward();
    opt.step(1e-3);
    let moved = vars["fnet.layer2.2.scale"].abs().max().double_value(&[]);
    assert!(moved > 0.0, "a new block's scale did not train");

    // A shape that differs is an error, not a partial load.
    tch::manual_seed(23);
    let mut vs3 = nn::VarStore::new(Device::Cpu);
    let _ = UniCalibNet::new(&vs3.root(), &wider);
    let e = checkpoint::load_grown(&path, &mut vs3, &tensors).unwrap_err();
    assert!(e.to_string().contains("in the file"), "{e}");
}

#[test]
fn configs_reject_unknown_keys_and_bad_values() {
    let text = include_str!("../../../configs/tiny.toml");
    assert!(StageConfig::parse(text, "tiny").is_ok());
    let e = StageConfig::parse(&text.replace("iters = 2", "iters = 2\nitres = 3"), "x")
        .unwrap_err()
        .to_string();
    assert!(e.contains("itres"), "{e}");
    let e = StageConfig::parse(&text.replace("crop_width = 64", "crop_width = 60"), "x")
        .unwrap_err()
        .to_string();
    assert!(e.contains("multiple of 8"), "{e}");
    assert!(StageConfig::load("no-such-config").is_err());
}
