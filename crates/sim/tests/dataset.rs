//! Datasets from recipes: shards, resume, determinism through resume, stats, and every scene
//! kind generating a loadable world with traffic and an ego path.
use std::path::Path;
use unicalib_sim::dataset::{make_dataset, sequence_folders, sequence_stats, Recipe, Shard};
use unicalib_sim::scene::generate::{generate_scene, generate_scene_with, WorldParams, KINDS};

const RECIPE: &str = r#"
name = "tiny"
frames = 2
depth_png = true
[rig]
seed = 5
[rig.camera]
width = 160
height = 48
kitti_p = [90.0, 0, 79.5, 0, 0, 90.0, 23.5, 0, 0, 0, 1, 0]
[rig.lidar]
preset = "vlp16"
columns = 300
[[sequence]]
kind = "urban"
seed = 0
[[sequence]]
kind = "highway"
seed = 3
lidar = "hdl32e"
frames = 3
"#;

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![];
    for e in walk(dir) {
        out.push((
            e.strip_prefix(dir).unwrap().display().to_string(),
            std::fs::read(&e).unwrap(),
        ));
    }
    out.sort();
    out
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v = vec![];
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else {
            v.push(p);
        }
    }
    v
}

#[test]
fn shards_cover_the_recipe_and_resume_is_exact() {
    let recipe: Recipe = toml::from_str(RECIPE).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    make_dataset(&recipe, &out, Shard { index: 0, count: 2 }, |_| {}).unwrap();
    assert!(out.join("sequences/00/velodyne/000001.bin").exists());
    assert!(
        !out.join("sequences/01").exists(),
        "shard 0/2 renders only sequence 0"
    );
    make_dataset(&recipe, &out, Shard { index: 1, count: 2 }, |_| {}).unwrap();
    for f in [
        "sequences/01/velodyne/000002.bin",
        "sequences/01/depth_2_png16/000002.png",
        "poses/01.txt",
        "manifest.json",
        "scenes/highway_3.gltf",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let info: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("sequences/01/sequence.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(info["lidar"]["name"], "HDL-32E");
    let before = files(&out.join("sequences"));
    // Interrupted run: one frame's image lost. Resuming renders it again, bit for bit.
    std::fs::remove_file(out.join("sequences/00/image_2/000001.png")).unwrap();
    let mut rendered = 0;
    make_dataset(&recipe, &out, "0/1".parse().unwrap(), |_| rendered += 1).unwrap();
    let after = files(&out.join("sequences"));
    assert_eq!(after.len(), before.len());
    for ((name, a), (_, b)) in before.iter().zip(&after) {
        assert!(a == b, "{name} differs after resuming");
    }
    // A kept frame that is broken is rendered again, and the progress says which and why.
    let png = out.join("sequences/01/image_2/000001.png");
    let bytes = std::fs::read(&png).unwrap();
    std::fs::write(&png, &bytes[..100]).unwrap();
    let mut repairs = vec![];
    make_dataset(&recipe, &out, "0/1".parse().unwrap(), |f| {
        if let Some(why) = f.repaired {
            repairs.push(format!("{} {} {why}", f.sequence, f.frame));
        }
    })
    .unwrap();
    assert_eq!(repairs.len(), 1, "{repairs:?}");
    assert!(
        repairs[0].starts_with("sequences/01 1 ") && repairs[0].contains("000001.png"),
        "{repairs:?}"
    );
    assert_eq!(std::fs::read(&png).unwrap(), bytes);
    // Other settings never resume the old frames: a changed rig is refused, naming what
    // changed; the same recipe with fewer frames keeps the first ones and removes the rest.
    let mut other = recipe.clone();
    other.sequences[1].lidar = Some("vlp16".into());
    let e = make_dataset(&other, &out, "1/2".parse().unwrap(), |_| {}).unwrap_err();
    assert!(
        format!("{e:#}").contains("other settings (lidar differ)"),
        "{e:#}"
    );
    let mut shorter = recipe.clone();
    shorter.sequences[1].frames = Some(2);
    make_dataset(&shorter, &out, "1/2".parse().unwrap(), |_| {}).unwrap();
    let s01 = out.join("sequences/01");
    assert!(s01.join("velodyne/000001.bin").exists());
    for f in [
        "velodyne/000002.bin",
        "image_2/000002.png",
        "depth_2_png16/000002.png",
    ] {
        assert!(!s01.join(f).exists(), "{f} left behind");
    }
    assert_eq!(sequence_stats(&s01).unwrap().frames, 2);
    make_dataset(&recipe, &out, "1/2".parse().unwrap(), |_| {}).unwrap();
    // Another world is another scene file, so its frames are not the old world's either.
    let mut world = recipe.clone();
    world.sequences[1].world = Some(WorldParams {
        pedestrians: 3,
        ..WorldParams::for_kind("highway")
    });
    let e = make_dataset(&world, &out, "1/2".parse().unwrap(), |_| {}).unwrap_err();
    assert!(format!("{e:#}").contains("scene_digest"), "{e:#}");
    let stats = sequence_stats(&out.join("sequences/01")).unwrap();
    // KITTI's car, the default ego body, hides the HDL-32E's 8 lowest rings (-21.3 to -30.7
    // deg) under its roof: 24 of 32 rings return.
    assert_eq!((stats.frames, stats.rings), (3, Some(24)));
    assert!(stats.points_per_sweep_mean > 1000.0);
    // Parallax both ways, by ray casting in the dataset's scene: a few percent, not none
    // (the urban street, with its parked cars and poles).
    let urban = sequence_stats(&out.join("sequences/00")).unwrap();
    let (a, b) = (
        urban.hidden_from_camera_fraction.expect("scene found"),
        urban.hidden_from_lidar_fraction.expect("scene found"),
    );
    assert!(a > 0.0 && a < 0.2 && b > 0.0 && b < 0.2, "{a} {b}");
    assert_eq!(urban.hidden_not_measured, None);
    // Without what the ray casting needs, the statistics say why there is no figure.
    let s00 = out.join("sequences/00");
    let info = std::fs::read(s00.join("sequence.json")).unwrap();
    std::fs::write(s00.join("sequence.json"), b"{").unwrap();
    let why = sequence_stats(&s00).unwrap().hidden_not_measured.unwrap();
    assert!(why.contains("sequence.json"), "{why}");
    std::fs::remove_file(s00.join("sequence.json")).unwrap();
    let s = sequence_stats(&s00).unwrap();
    assert_eq!(s.hidden_from_camera_fraction, None);
    assert!(s
        .hidden_not_measured
        .unwrap()
        .contains("not rendered by unicalib"));
    std::fs::write(s00.join("sequence.json"), info).unwrap();
    std::fs::remove_file(s00.join("velodyne_meta/000001.bin")).unwrap();
    let why = sequence_stats(&s00).unwrap().hidden_not_measured.unwrap();
    assert!(
        why.contains("frame 1 has no") && why.contains("velodyne_meta"),
        "{why}"
    );
    // Files of one frame that do not fit each other are errors naming the file, not panics:
    // a depth map of another size, an instance mask of another size, point metadata for
    // another number of points.
    let depth = s01.join("depth_2/000000.exr");
    let kept = std::fs::read(&depth).unwrap();
    unicalib_core::io::images::write_depth_exr(&depth, 100, 30, &vec![5.0; 3000]).unwrap();
    let e = format!("{:#}", sequence_stats(&s01).unwrap_err());
    assert!(
        e.contains("depth_2/000000.exr") && e.contains("100x30"),
        "{e}"
    );
    std::fs::write(&depth, kept).unwrap();
    let mask = s01.join("instance_2/000001.png");
    let kept = std::fs::read(&mask).unwrap();
    unicalib_core::io::images::write_u16_png(&mask, 10, 4, &[0; 40]).unwrap();
    let e = format!("{:#}", sequence_stats(&s01).unwrap_err());
    assert!(
        e.contains("instance_2/000001.png") && e.contains("10x4"),
        "{e}"
    );
    std::fs::write(&mask, kept).unwrap();
    let meta = s01.join("velodyne_meta/000000.bin");
    let kept = std::fs::read(&meta).unwrap();
    let records = unicalib_core::io::point_meta::read_point_meta(&meta).unwrap();
    unicalib_core::io::point_meta::write_point_meta(&meta, &records[1..]).unwrap();
    let e = format!("{:#}", sequence_stats(&s01).unwrap_err());
    assert!(
        e.contains("velodyne_meta/000000.bin") && e.contains("describes"),
        "{e}"
    );
    std::fs::write(&meta, kept).unwrap();
    assert!(sequence_stats(&s01).is_ok());
    assert_eq!(sequence_folders(&out).unwrap().len(), 2);
    assert!("2/2".parse::<Shard>().is_err() && "1".parse::<Shard>().is_err());
}

#[test]
fn bad_recipes_are_errors() {
    assert!(toml::from_str::<Recipe>("name = 'x'\nframes = 1\nsequence = []\nbogus = 1").is_err());
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("r.toml");
    std::fs::write(&p, "name = 'x'\nframes = 1\nsequence = []\n").unwrap();
    assert!(Recipe::load(&p)
        .unwrap_err()
        .to_string()
        .contains("no sequences"));
    std::fs::write(
        &p,
        "name = 'x'\nframes = 2\n[[sequence]]\nkind = 'urban'\nseed = 1\nframes = 0\n",
    )
    .unwrap();
    let e = Recipe::load(&p).unwrap_err().to_string();
    assert!(e.contains("sequence 0 has 0 frames"), "{e}");
    let r: Recipe =
        toml::from_str("name = 'x'\nframes = 1\n[[sequence]]\nkind = 'moon'\nseed = 1\n").unwrap();
    let e = make_dataset(&r, &dir.path().join("o"), "0/1".parse().unwrap(), |_| {}).unwrap_err();
    assert!(format!("{e:#}").contains("moon"), "{e:#}");
}

#[test]
fn every_kind_generates_a_world_with_traffic_and_an_ego() {
    let dir = tempfile::tempdir().unwrap();
    for kind in KINDS {
        let p = generate_scene(kind, 7, &dir.path().join(format!("{kind}.gltf"))).unwrap();
        let s = unicalib_sim::scene::load_gltf(&p).unwrap();
        assert!(s.warnings.is_empty(), "{kind}: {:?}", s.warnings);
        assert!(
            s.instances.len() >= 3,
            "{kind}: {} moving objects",
            s.instances.len()
        );
        assert!(s.find_node("ego").is_some(), "{kind}");
        assert!(s.static_triangle_count() > 1000, "{kind}");
    }
    let dense = WorldParams {
        traffic_density: 3.0,
        ..WorldParams::for_kind("highway")
    };
    let sparse = WorldParams {
        traffic_density: 0.2,
        ..WorldParams::for_kind("highway")
    };
    let a = unicalib_sim::scene::load_gltf(
        &generate_scene_with("highway", 1, &dir.path().join("d.gltf"), &dense).unwrap(),
    )
    .unwrap();
    let b = unicalib_sim::scene::load_gltf(
        &generate_scene_with("highway", 1, &dir.path().join("s.gltf"), &sparse).unwrap(),
    )
    .unwrap();
    assert!(
        a.instances.len() > 2 * b.instances.len(),
        "{} vs {}",
        a.instances.len(),
        b.instances.len()
    );
}

/// Traffic and pedestrians keep clear of the ego: a vehicle of its lane that would drive into
/// it (or that it would drive into) and a walker it would run over are left out, so no frame
/// has its sensors inside another body. Checked on busy worlds of every kind: no moving
/// body's centre comes within the ego's footprint (KITTI's car) at any 50 ms step.
#[test]
fn nothing_moves_through_the_ego() {
    let dir = tempfile::tempdir().unwrap();
    for kind in KINDS {
        for seed in 0..4u64 {
            let busy = WorldParams {
                traffic_density: 4.0,
                pedestrians: 12,
                ..WorldParams::for_kind(kind)
            };
            let path = dir.path().join(format!("{kind}_{seed}.gltf"));
            let s = unicalib_sim::scene::load_gltf(
                &generate_scene_with(kind, seed, &path, &busy).unwrap(),
            )
            .unwrap();
            let ego = s.find_node("ego").unwrap();
            let others: Vec<usize> = (0..s.nodes.len())
                .filter(|&i| {
                    let name = s.nodes[i].name.as_deref().unwrap_or("");
                    s.is_dynamic(i)
                        && (name.starts_with("moving_") || name.starts_with("pedestrian_"))
                })
                .collect();
            assert!(others.len() >= 10, "{kind} {seed}: {} movers", others.len());
            for k in 0..=400 {
                let t = k as f64 * 0.05;
                let ego_from_world = s.node_world(ego, t).inverse();
                for &i in &others {
                    let p = ego_from_world.transform_point3a(s.node_world(i, t).translation);
                    assert!(
                        !((-2.75..2.02).contains(&p.x) && p.y.abs() < 0.91),
                        "{kind} seed {seed}: {:?} inside the ego at t = {t:.2} s ({p:?})",
                        s.nodes[i].name
                    );
                }
            }
        }
    }
}

#[test]
fn the_urban_street_takes_world_parameters_and_stays_curated_without_them() {
    let dir = tempfile::tempdir().unwrap();
    let load = |name: &str, p: &WorldParams| {
        unicalib_sim::scene::load_gltf(
            &generate_scene_with("urban", 0, &dir.path().join(name), p).unwrap(),
        )
        .unwrap()
    };
    let curated = load("a.gltf", &WorldParams::for_kind("urban"));
    let bundled =
        unicalib_sim::scene::load_gltf(&unicalib_core::bundled::scene().unwrap()).unwrap();
    assert_eq!(curated.instances.len(), bundled.instances.len());
    let busy = load(
        "b.gltf",
        &WorldParams {
            traffic_density: 3.0,
            pedestrians: 5,
            ..WorldParams::for_kind("urban")
        },
    );
    assert!(
        busy.instances.len() >= curated.instances.len() + 10,
        "{} vs {}",
        busy.instances.len(),
        curated.instances.len()
    );
    // The same static street (the van is still parked beside the ego start).
    assert_eq!(
        busy.static_triangle_count(),
        curated.static_triangle_count()
    );
}

#[test]
fn intersection_traffic_turns_and_the_ego_waits_at_the_red_light() {
    let dir = tempfile::tempdir().unwrap();
    let p = generate_scene("intersection", 1, &dir.path().join("x.gltf")).unwrap();
    let s = unicalib_sim::scene::load_gltf(&p).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let ego = s.find_node("ego").unwrap();
    let x = |t: f64| s.node_world(ego, t).translation.x;
    // Main street red from 7 to 16 s: the ego stands at its stop line, then drives on.
    assert!((x(11.0) - x(14.0)).abs() < 0.5, "{} {}", x(11.0), x(14.0));
    assert!(
        x(11.0) < -9.0 && x(11.0) > -14.0,
        "stops before the line: {}",
        x(11.0)
    );
    assert!(x(19.5) > x(16.0) + 3.0, "drives on at green");
    // Some vehicles turn: their heading changes by a quarter turn.
    let heading = |n: usize, t: f64| {
        let a = s.node_world(n, t).matrix3.x_axis;
        a.y.atan2(a.x)
    };
    let turned = (0..s.nodes.len())
        .filter(|&n| s.is_dynamic(n))
        .filter(|&n| {
            let d = (heading(n, 20.0) - heading(n, 0.0)).rem_euclid(std::f32::consts::TAU);
            (d - std::f32::consts::FRAC_PI_2).abs() < 0.05
                || (d - 3.0 * std::f32::consts::FRAC_PI_2).abs() < 0.05
        })
        .count();
    assert!(turned >= 2, "{turned} vehicles turned");
}

/// Every bundled recipe parses, and its worlds are within the generator's bounds.
#[test]
fn bundled_recipes_load() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recipes");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        let r = Recipe::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        for s in r.sequences.iter().filter_map(|s| s.world.as_ref()) {
            s.validate()
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
        n += 1;
    }
    assert!(n >= 10, "{n} recipes");
}

/// A recipe's `[rig_sampling]` gives each sequence its own rig, reported by `dataset stats`;
/// a sequence's own LiDAR wins over the sampled one.
#[test]
fn a_recipe_samples_each_sequences_rig() {
    let recipe: Recipe = toml::from_str(
        r#"
        name = "rigs"
        frames = 1
        [rig]
        seed = 11
        [rig.lidar]
        columns = 300
        [rig_sampling]
        image_sizes = [[160, 48], [128, 40]]
        focal_px = [70.0, 110.0]
        principal_point_offset_px = 3.0
        facings_deg = [0.0, 90.0]
        position_range_m = [0.3, 0.3, 0.1]
        rotation_range_deg = [2.0, 2.0, 2.0]
        lidar_heights_m = [1.5, 2.1]
        lidars = ["vlp16", "hdl32e"]
        [[sequence]]
        kind = "urban"
        seed = 0
        [[sequence]]
        kind = "urban"
        seed = 1
        [[sequence]]
        kind = "urban"
        seed = 2
        [[sequence]]
        kind = "suburban"
        seed = 0
        lidar = "vlp16"
        "#,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    make_dataset(&recipe, dir.path(), Shard { index: 0, count: 1 }, |_| {}).unwrap();
    let rigs: Vec<_> = sequence_folders(dir.path())
        .unwrap()
        .iter()
        .map(|f| sequence_stats(f).unwrap().rig.unwrap())
        .collect();
    assert_eq!(rigs.len(), 4);
    for r in &rigs {
        assert!((70.0..=110.0).contains(&r.fx), "{r:?}");
        assert!(
            [(160, 48), (128, 40)].contains(&(r.width, r.height)),
            "{r:?}"
        );
        assert!((1.5..=2.1).contains(&r.lidar_height_m), "{r:?}");
        let facing = [0.0, 90.0]
            .iter()
            .map(|f| (r.camera_azimuth_deg - f).abs())
            .fold(f64::MAX, f64::min);
        assert!(facing < 3.0, "{r:?}");
    }
    // Drawn, not copied: the sequences' rigs differ.
    assert!(rigs.windows(2).all(|w| w[0].fx != w[1].fx));
    assert_eq!(rigs[3].lidar, "VLP-16");
    // The same recipe draws the same rigs.
    let again = tempfile::tempdir().unwrap();
    make_dataset(&recipe, again.path(), Shard { index: 0, count: 1 }, |_| {}).unwrap();
    let first = sequence_folders(again.path()).unwrap()[0].clone();
    assert_eq!(sequence_stats(&first).unwrap().rig.unwrap().fx, rigs[0].fx);
}
