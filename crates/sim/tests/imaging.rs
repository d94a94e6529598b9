//! The camera's image sensor on the bundled scene: the KITTI-like default saturates as much of
//! the frame as KITTI's camera does and is as noisy, the ideal sensor neither.
use unicalib_sim::render::{render_rig_camera, Imaging};
use unicalib_sim::rig_file::RigFile;
use unicalib_sim::scene::load_gltf;

/// (share of pixels with a channel at 255, distinct colours, median |Laplacian| of the grey
/// image) of frames 0, 30 and 60 of the bundled scene, KITTI-sized.
fn image_stats(imaging: Imaging) -> (f64, f64, f64) {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let mut cfg = RigFile::default();
    cfg.render.imaging = imaging;
    cfg.render.area_depth_grid = 0;
    let rig = cfg.build_rig(&scene).unwrap();
    let (mut shares, mut colours, mut laplacians) = (vec![], vec![], vec![]);
    for frame in [0, 30, 60] {
        let img = render_rig_camera(&scene, &rig, frame, &cfg.lighting, &cfg.render, 1);
        let n = img.rgb.iter().filter(|p| p.contains(&255)).count();
        shares.push(n as f64 / img.rgb.len() as f64);
        let distinct: std::collections::HashSet<[u8; 3]> = img.rgb.iter().copied().collect();
        colours.push(distinct.len() as f64);
        let (w, h) = (img.width as usize, img.height as usize);
        let grey = |x: usize, y: usize| {
            let p = img.rgb[y * w + x];
            (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0
        };
        let mut lap: Vec<f64> = (1..h - 1)
            .flat_map(|y| (1..w - 1).map(move |x| (x, y)))
            .map(|(x, y)| {
                (4.0 * grey(x, y)
                    - grey(x - 1, y)
                    - grey(x + 1, y)
                    - grey(x, y - 1)
                    - grey(x, y + 1))
                .abs()
            })
            .collect();
        lap.sort_by(f64::total_cmp);
        laplacians.push(lap[lap.len() / 2]);
    }
    println!("saturated shares {shares:?}, distinct colours {colours:?}, median |Laplacian| {laplacians:?}");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    (mean(&shares), mean(&colours), mean(&laplacians))
}

/// KITTI's camera (measured on real frames, `docs/simulator.md`): 5-11% of pixels at 255,
/// 150k-237k distinct colours, median |Laplacian| 3-8 (sensor noise and texture).
#[test]
fn the_kitti_like_sensor_saturates_and_is_as_noisy_as_kittis_camera() {
    let (saturated, colours, laplacian) = image_stats(Imaging::KITTI);
    assert!((0.05..=0.11).contains(&saturated), "{saturated}");
    assert!(colours > 80_000.0, "{colours}");
    assert!((3.0..=8.0).contains(&laplacian), "{laplacian}");
    let (saturated, colours, laplacian) = image_stats(Imaging::IDEAL);
    assert!(
        saturated < 0.01 && colours < 20_000.0 && laplacian < 3.0,
        "{saturated} {colours} {laplacian}"
    );
}

/// Mean |horizontal difference| of the grey image in its outer fifths, where driving forward
/// moves the image the most: how sharp it is there.
fn sharpness(img: &unicalib_core::measurement::CameraImage) -> f64 {
    let w = img.width as usize;
    let grey = |p: [u8; 3]| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0;
    let (mut sum, mut n) = (0.0, 0);
    for row in img.rgb.chunks(w) {
        for (x, p) in row.windows(2).enumerate() {
            if x < w / 5 || x > w - w / 5 {
                sum += (grey(p[1]) - grey(p[0])).abs();
                n += 1;
            }
        }
    }
    sum / n as f64
}

/// The ego motion during the exposure blurs the image along the motion; depth and mask stay
/// the camera time's; a rig at rest renders the same image with or without an exposure time.
#[test]
fn the_ego_motion_during_the_exposure_blurs_the_image_and_nothing_else() {
    let scene = load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    let render = |kind: &str, exposure: f64| {
        let mut cfg = RigFile::default();
        cfg.render.imaging = Imaging::IDEAL;
        cfg.render.area_depth_grid = 0;
        cfg.render.samples_per_pixel = 4;
        cfg.render.exposure_time_s = exposure;
        cfg.trajectory.kind = kind.into();
        // The static rig stands where the moving one is at frame 10's camera time.
        let moving = RigFile::default().build_rig(&scene).unwrap();
        let t = moving.camera_time(10);
        let pose = moving.world_from_lidar(&scene, t);
        cfg.trajectory.position = pose.translation.to_array();
        cfg.trajectory.yaw_deg = pose.rotation.to_euler(glam::EulerRot::ZYX).0.to_degrees();
        let rig = cfg.build_rig(&scene).unwrap();
        render_rig_camera(&scene, &rig, 10, &cfg.lighting, &cfg.render, 1)
    };
    let (sharp, blurred) = (render("auto", 0.0), render("auto", 0.1));
    assert_eq!(sharp.depth, blurred.depth);
    assert_eq!(sharp.instance, blurred.instance);
    let (a, b) = (sharpness(&sharp), sharpness(&blurred));
    println!("sharpness at the sides: instant {a:.3}, 100 ms exposure {b:.3}");
    assert!(b < 0.9 * a, "{b} vs {a}");
    assert_ne!(sharp.rgb, blurred.rgb);
    let (still, still_exposed) = (render("static", 0.0), render("static", 0.1));
    assert_eq!(still.rgb, still_exposed.rgb);
    // An exposure time needs colour samples to spread over it.
    let mut cfg = RigFile::default();
    cfg.render.exposure_time_s = 0.01;
    let e = cfg.build_rig(&scene).err().unwrap().to_string();
    assert!(e.contains("samples_per_pixel"), "{e}");
    cfg.render.exposure_time_s = f64::NAN;
    assert!(cfg.build_rig(&scene).is_err());
}
