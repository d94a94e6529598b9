//! The oracle self-test: with ground-truth flow in place of the network, the pipeline
//! (projection under T_init, flow to correspondences, P3P + RANSAC + LM) recovers known
//! perturbations of frames rendered from the bundled scene.
use unicalib_calib::metrics::summarize;
use unicalib_calib::oracle::{calibrate_with_oracle, OracleNoise};
use unicalib_calib::perturb::PerturbRange;
use unicalib_calib::pnp::PnpParams;
use unicalib_sim::render::scan_rig;
use unicalib_sim::rig_file::RigFile;
use unicalib_sim::scene::load_gltf;

fn frames() -> (unicalib_sim::rig::Rig, Vec<Vec<[f32; 4]>>) {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let cfg = RigFile::default();
    let rig = cfg.build_rig(&scene).unwrap();
    let clouds = [0u32, 40, 80]
        .iter()
        .map(|&f| {
            scan_rig(&scene, &rig, f, 7)
                .points
                .iter()
                .map(|p| [p.x, p.y, p.z, p.intensity])
                .collect()
        })
        .collect();
    (rig, clouds)
}

#[test]
fn exact_flow_recovers_perturbations_exactly() {
    let (rig, clouds) = frames();
    let list = PerturbRange::EXP2.test_list(1, 8);
    let mut errs = vec![];
    for (i, p) in list.iter().enumerate() {
        let cloud = &clouds[i % clouds.len()];
        let r = calibrate_with_oracle(
            cloud,
            &rig.camera,
            &rig.cam_from_lidar,
            p,
            &OracleNoise::default(),
            &PnpParams::default(),
            i as u64,
        )
        .unwrap();
        errs.push(r.error);
    }
    let s = summarize(&errs);
    println!("{}", s.table("oracle exact, Exp2"));
    for e in &errs {
        assert!(
            e.trans_cm.iter().all(|&t| t < 0.01) && e.rot_deg.iter().all(|&r| r < 0.001),
            "{e:?}"
        );
    }
}

#[test]
fn noisy_flow_with_outliers_is_within_the_papers_exp1_figures() {
    let (rig, clouds) = frames();
    let list = PerturbRange::EXP1.test_list(2, 12);
    let noise = OracleNoise {
        noise_px: 1.0,
        outlier_fraction: 0.2,
        outlier_px: 30.0,
        seed: 3,
    };
    let mut errs = vec![];
    for (i, p) in list.iter().enumerate() {
        let cloud = &clouds[i % clouds.len()];
        let r = calibrate_with_oracle(
            cloud,
            &rig.camera,
            &rig.cam_from_lidar,
            p,
            &noise,
            &PnpParams::default(),
            i as u64,
        )
        .unwrap();
        assert!(r.inliers as f64 > 0.7 * r.correspondences as f64);
        errs.push(r.error);
    }
    let s = summarize(&errs);
    println!("{}", s.table("oracle 1 px + 20% outliers, Exp1"));
    assert!(s.trans_mean_cm < 0.55 && s.rot_mean_deg < 0.044, "{s:?}");
}
