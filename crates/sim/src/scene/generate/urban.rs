//! The `urban` street scene: a straight street canyon with textured facades, sidewalks with
//! poles and trees, parked cars, traffic in both directions, a pedestrian crossing, a parked
//! van right beside the ego start (a near-sensor occluder with camera/LiDAR parallax), and an
//! animated `ego` node that drives the rig along the right lane.
use super::actors::{drive_channel, ego, occluders, pedestrians, traffic, EgoPath, DURATION};
use super::builder::MeshBuilder;
use super::params::WorldParams;
use super::props::{
    car_meshes, facade_texture, noise_texture, person_parts, reflectivity::*, solid, srgb, Mats,
};
use super::writer::{ChannelSpec, GltfWriter};
use glam::{Quat, Vec2, Vec3};
use unicalib_core::hash::Rng;

/// Ego start position (x) and lane (y).
pub const EGO_START: Vec3 = Vec3::new(-80.0, -2.5, 0.0);

/// Builds the urban scene for a seed.
///
/// `params: None` is the curated street (fixed traffic, one pedestrian, the parked van);
/// `Some` keeps the static street and puts that traffic density, pedestrians, occluders and
/// ego speed on it instead.
pub fn urban(seed: u64, stem: &str, params: Option<&WorldParams>) -> GltfWriter {
    let mut rng = Rng::new(unicalib_core::hash::hash4(seed, 0x5C3E_0001, 0, 0));
    let mut w = GltfWriter::new(stem);

    // Materials.
    let asphalt_tex = w.texture_png("asphalt", noise_texture(&mut rng, [70, 70, 72], 30.0, None));
    let pave_tex = w.texture_png(
        "paving",
        noise_texture(&mut rng, [170, 168, 160], 20.0, Some(16)),
    );
    let facade_colors = [
        [176, 120, 96],
        [210, 200, 180],
        [140, 140, 150],
        [190, 160, 120],
    ];
    let facade_tex: Vec<usize> = facade_colors
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let png = facade_texture(&mut rng, c);
            w.texture_png(&format!("facade{i}"), png)
        })
        .collect();
    let m_asphalt = w.material("asphalt", [1.0; 3], Some(asphalt_tex), ASPHALT);
    let m_paving = w.material("paving", [1.0; 3], Some(pave_tex), PAVING);
    let m_facades: Vec<usize> = facade_tex
        .iter()
        .enumerate()
        .map(|(i, &t)| w.material(&format!("facade{i}"), [1.0; 3], Some(t), WALL))
        .collect();
    let m_marking = solid::MARKING.add(&mut w);
    let m_grass = solid::GRASS.add(&mut w);
    let m_pole = solid::POLE.add(&mut w);
    let m_trunk = solid::TRUNK.add(&mut w);
    let m_leaves = solid::LEAVES.add(&mut w);
    let m_glass = solid::GLASS.add(&mut w);
    let m_tyre = solid::TYRE.add(&mut w);
    let m_skin = solid::SKIN.add(&mut w);
    let m_cloth = solid::CLOTH.add(&mut w);
    let paints = [
        [180, 30, 30],
        [230, 230, 235],
        [30, 40, 90],
        [20, 20, 22],
        [150, 150, 155],
        [200, 170, 40],
    ];
    let m_paints: Vec<usize> = paints
        .iter()
        .enumerate()
        .map(|(i, &c)| w.material(&format!("paint{i}"), srgb(c), None, PAINT))
        .collect();

    // Static ground: road, markings, sidewalks, grass behind the buildings.
    let (x0, x1) = (-130.0f32, 130.0f32);
    let mut road = MeshBuilder::default();
    road.ground(Vec2::new(x0, -7.0), Vec2::new(x1, 7.0), 0.0, 4.0, 26, 4);
    let mut marks = MeshBuilder::default();
    let mut x = x0;
    while x < x1 {
        let (a, b) = (Vec3::new(x, -0.08, 0.01), Vec3::new(x + 3.0, 0.08, 0.01));
        marks.quad(
            [a, Vec3::new(b.x, a.y, a.z), b, Vec3::new(a.x, b.y, a.z)],
            [Vec2::ZERO; 4],
        );
        x += 9.0;
    }
    // Long features are cut into 10 m pieces: street-long slivers would have bounding boxes
    // spanning the whole scene and slow every ray down.
    const PIECE: f32 = 10.0;
    let pieces = ((x1 - x0) / PIECE) as usize;
    for y in [-5.0f32, 5.0] {
        for i in 0..pieces {
            let xa = x0 + i as f32 * PIECE;
            let (a, b) = (
                Vec3::new(xa, y - 0.06, 0.01),
                Vec3::new(xa + PIECE, y + 0.06, 0.01),
            );
            marks.quad(
                [a, Vec3::new(b.x, a.y, a.z), b, Vec3::new(a.x, b.y, a.z)],
                [Vec2::ZERO; 4],
            );
        }
    }
    let mut walks = MeshBuilder::default();
    for s in [-1.0f32, 1.0] {
        walks.boxes_along_x(x0, PIECE, pieces as u32, s * 8.75, 3.5, 0.15, 2.0);
    }
    let mut grass = MeshBuilder::default();
    for s in [-1.0f32, 1.0] {
        let (lo, hi) = if s > 0.0 {
            (10.5, 60.0)
        } else {
            (-60.0, -10.5)
        };
        grass.ground(
            Vec2::new(x0, lo),
            Vec2::new(x1, hi),
            0.0,
            4.0,
            pieces as u32,
            5,
        );
    }
    let ground = w
        .mesh(
            "street",
            &[
                (&road, m_asphalt),
                (&marks, m_marking),
                (&walks, m_paving),
                (&grass, m_grass),
            ],
        )
        .unwrap();
    w.node("street", Some(ground), Vec3::ZERO, Quat::IDENTITY, None);

    // Buildings along both sides, with gaps.
    let mut per_facade: Vec<MeshBuilder> = vec![MeshBuilder::default(); m_facades.len()];
    for s in [-1.0f32, 1.0] {
        let mut x = x0 + rng.range(0.0, 4.0) as f32;
        while x < x1 - 8.0 {
            let len = rng.range(10.0, 26.0) as f32;
            let depth = rng.range(8.0, 14.0) as f32;
            let height = rng.range(6.0, 24.0) as f32;
            let k = rng.below(per_facade.len() as u64) as usize;
            let len = len.min(x1 - x);
            per_facade[k].box_(
                Vec3::new(x + len * 0.5, s * (10.6 + depth * 0.5), 0.0),
                Vec3::new(len, depth, height),
                0.0,
                3.0,
                false,
            );
            x += len + rng.range(0.0, 3.5) as f32;
        }
    }
    let parts: Vec<(&MeshBuilder, usize)> =
        per_facade.iter().zip(m_facades.iter().copied()).collect();
    let buildings = w.mesh("buildings", &parts).unwrap();
    w.node(
        "buildings",
        Some(buildings),
        Vec3::ZERO,
        Quat::IDENTITY,
        None,
    );

    // Street furniture: poles with lamp arms, trees.
    let mut poles = MeshBuilder::default();
    let mut trunks = MeshBuilder::default();
    let mut crowns = MeshBuilder::default();
    for s in [-1.0f32, 1.0] {
        let mut x = x0 + 5.0 + rng.range(0.0, 5.0) as f32;
        while x < x1 - 5.0 {
            poles.cylinder(Vec3::new(x, s * 7.4, 0.15), 0.12, 6.5, 8);
            poles.box_(
                Vec3::new(x, s * 6.6, 6.4),
                Vec3::new(0.25, 1.6, 0.15),
                0.0,
                1.0,
                true,
            );
            x += 22.0;
        }
        let mut x = x0 + 9.0 + rng.range(0.0, 6.0) as f32;
        while x < x1 - 5.0 {
            let r = rng.range(1.3, 2.2) as f32;
            let hgt = rng.range(2.2, 3.2) as f32;
            trunks.cylinder(Vec3::new(x, s * 9.3, 0.15), 0.18, hgt + 0.5, 8);
            crowns.sphere(
                Vec3::new(x, s * 9.3, 0.15 + hgt + r * 0.8),
                Vec3::new(r, r, r * 0.9),
                6,
                10,
            );
            x += rng.range(9.0, 16.0) as f32;
        }
    }
    let furniture = w
        .mesh(
            "furniture",
            &[(&poles, m_pole), (&trunks, m_trunk), (&crowns, m_leaves)],
        )
        .unwrap();
    w.node(
        "furniture",
        Some(furniture),
        Vec3::ZERO,
        Quat::IDENTITY,
        None,
    );

    // Parked cars in the parking strips (static), and the van beside the ego start.
    let (body, glass, wheels) = car_meshes(4.3, 1.8, 1.5);
    let mut car_mesh_for_paint = vec![];
    for (i, &m) in m_paints.iter().enumerate() {
        car_mesh_for_paint.push(
            w.mesh(
                &format!("car{i}"),
                &[(&body, m), (&glass, m_glass), (&wheels, m_tyre)],
            )
            .unwrap(),
        );
    }
    let mut parked = 0;
    for s in [-1.0f32, 1.0] {
        let mut x = x0 + 10.0;
        while x < x1 - 10.0 {
            if rng.uniform() < 0.55 && (s > 0.0 || (x - EGO_START.x).abs() > 12.0) {
                let m = car_mesh_for_paint[rng.below(car_mesh_for_paint.len() as u64) as usize];
                let yaw = if s > 0.0 { std::f32::consts::PI } else { 0.0 }
                    + rng.range(-0.05, 0.05) as f32;
                w.node(
                    &format!("parked_car_{parked}"),
                    Some(m),
                    Vec3::new(x, s * 6.0, 0.0),
                    Quat::from_rotation_z(yaw),
                    None,
                );
                parked += 1;
            }
            x += rng.range(5.5, 8.0) as f32;
        }
    }
    if let Some(p) = params {
        // The kinds' traffic, pedestrians, occluders and ego, with this street's materials.
        let m = Mats {
            asphalt: m_asphalt,
            paving: m_paving,
            marking: m_marking,
            grass: m_grass,
            concrete: m_pole,
            pole: m_pole,
            trunk: m_trunk,
            leaves: m_leaves,
            glass: m_glass,
            tyre: m_tyre,
            skin: m_skin,
            cloth: m_cloth,
            fence: m_trunk,
            walls: m_facades.clone(),
            paints: m_paints.clone(),
        };
        let mut ch = vec![];
        let lanes = [(EGO_START.y, 1.0), (-EGO_START.y, -1.0)];
        let density = p.traffic_density;
        let ego_path = EgoPath::new(EGO_START, p.ego_speed);
        traffic(
            &mut w,
            &m,
            &mut rng,
            &lanes,
            density,
            (7.0, 12.0),
            &mut ch,
            &ego_path,
        );
        if p.pedestrians > 0 {
            pedestrians(
                &mut w,
                &m,
                &mut rng,
                p.pedestrians,
                &ego_path,
                -9.0,
                9.0,
                &mut ch,
            );
        }
        occluders(&mut w, &m, EGO_START, p.ego_speed, &p.occluders, &mut ch);
        ego(&mut w, &ego_path, &mut ch);
        w.animation("traffic_and_ego", ch);
        return w;
    }
    let (van_body, van_glass, van_wheels) = car_meshes(5.2, 2.1, 2.7);
    let van = w
        .mesh(
            "van",
            &[
                (&van_body, m_paints[1]),
                (&van_glass, m_glass),
                (&van_wheels, m_tyre),
            ],
        )
        .unwrap();
    w.node(
        "near_occluder_van",
        Some(van),
        EGO_START + Vec3::new(7.5, -3.4, 0.0),
        Quat::IDENTITY,
        None,
    );

    // Traffic: cars driving in both lanes (dynamic, one instance each).
    let mut channels = vec![];
    let traffic = [
        (Vec3::new(-62.0, -2.5, 0.0), 9.0f32, Some((6.0f32, 8.5f32))),
        (Vec3::new(-10.0, 2.5, 0.0), -10.0, None),
        (Vec3::new(40.0, 2.5, 0.0), -8.0, None),
        (Vec3::new(-100.0, -2.5, 0.0), 7.0, None),
    ];
    for (i, (start, speed, stop)) in traffic.into_iter().enumerate() {
        let m = car_mesh_for_paint[(i + 2) % car_mesh_for_paint.len()];
        let yaw = if speed < 0.0 {
            std::f32::consts::PI
        } else {
            0.0
        };
        let node = w.node(
            &format!("moving_car_{i}"),
            Some(m),
            start,
            Quat::from_rotation_z(yaw),
            None,
        );
        channels.push(drive_channel(node, start, speed, stop));
    }

    // A pedestrian crossing the road ahead of the ego and walking back (CUBICSPLINE
    // translation, STEP heading).
    let (torso, legs, head) = person_parts();
    let person = w
        .mesh(
            "pedestrian",
            &[(&torso, m_cloth), (&legs, m_cloth), (&head, m_skin)],
        )
        .unwrap();
    let px = EGO_START.x + 28.0;
    let ped = w.node(
        "pedestrian",
        Some(person),
        Vec3::new(px, -9.0, 0.15),
        Quat::IDENTITY,
        None,
    );
    let cross_t = 18.0 / 1.3;
    let keys = [
        (0.0f32, -9.0f32),
        (cross_t, 9.0),
        (DURATION, 9.0 - 1.3 * (DURATION - cross_t)),
    ];
    let mut values = vec![];
    for (k, &(_, y)) in keys.iter().enumerate() {
        // in-tangent, value, out-tangent (glTF order); walking speed as the tangent.
        let v = if k == 0 || k == 1 { 1.3 } else { -1.3 };
        let vin = if k == 1 { 1.3 } else { v };
        let vout = if k == 1 { -1.3 } else { v };
        values.extend([0.0, vin, 0.0, px, y, 0.15, 0.0, vout, 0.0]);
    }
    channels.push(ChannelSpec {
        node: ped,
        path: "translation",
        interpolation: "CUBICSPLINE",
        times: keys.iter().map(|k| k.0).collect(),
        values,
    });
    let face = |yaw: f32| Quat::from_rotation_z(yaw).to_array();
    channels.push(ChannelSpec {
        node: ped,
        path: "rotation",
        interpolation: "STEP",
        times: vec![0.0, cross_t],
        values: [
            face(std::f32::consts::FRAC_PI_2),
            face(-std::f32::consts::FRAC_PI_2),
        ]
        .concat(),
    });

    // The ego vehicle's path: accelerate 0 -> 8 m/s in 4 s, then cruise (keys every 0.25 s).
    let ego = w.node("ego", None, EGO_START, Quat::IDENTITY, None);
    let mut times = vec![];
    let mut values = vec![];
    let mut t = 0.0f32;
    while t <= DURATION + 1e-3 {
        let s = if t < 4.0 {
            1.0 * t * t
        } else {
            16.0 + 8.0 * (t - 4.0)
        };
        times.push(t);
        values.extend([EGO_START.x + s, EGO_START.y, EGO_START.z]);
        t += 0.25;
    }
    channels.push(ChannelSpec {
        node: ego,
        path: "translation",
        interpolation: "LINEAR",
        times,
        values,
    });
    w.animation("traffic_and_ego", channels);
    w
}
