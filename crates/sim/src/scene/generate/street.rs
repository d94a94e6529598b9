//! The street kinds' shared build: `suburban`, `highway` and `parking` lay out their own
//! static geometry (one file each) into the same parts, then get traffic, pedestrians,
//! occluders and the ego's path here.
use super::actors::{ego, occluders, pedestrians, traffic, EgoPath};
use super::builder::MeshBuilder;
use super::params::WorldParams;
use super::props::{materials, StreetParts, PIECE, X0, X1};
use super::writer::GltfWriter;
use super::{highway, parking, suburban};
use glam::{Quat, Vec3};
use unicalib_core::hash::Rng;

/// Builds a `suburban`, `highway` or `parking` world; `None` for any other kind.
pub fn world(kind: &str, seed: u64, stem: &str, p: &WorldParams) -> Option<GltfWriter> {
    if !matches!(kind, "suburban" | "highway" | "parking") {
        return None;
    }
    let mut rng = Rng::new(unicalib_core::hash::hash4(
        seed,
        0x5C3E_0002,
        kind.len() as u64,
        kind.as_bytes()[0] as u64,
    ));
    let mut w = GltfWriter::new(stem);
    let m = materials(&mut w, &mut rng);
    let mut ch = vec![];
    let start = Vec3::new(-100.0, -2.0, 0.0);
    let mut parts = StreetParts {
        ground: MeshBuilder::default(),
        walls: vec![MeshBuilder::default(); m.walls.len()],
        concrete: MeshBuilder::default(),
        fence: MeshBuilder::default(),
        trunks: MeshBuilder::default(),
        crowns: MeshBuilder::default(),
        poles: MeshBuilder::default(),
        paving: MeshBuilder::default(),
    };
    let pieces = ((X1 - X0) / PIECE) as u32;
    match kind {
        "suburban" => suburban::layout(&mut w, &m, &mut rng, &mut parts, pieces),
        "highway" => highway::layout(&mut w, &m, &mut rng, &mut parts, pieces),
        _ => parking::layout(&mut w, &m, &mut rng, &mut parts, pieces, start),
    }
    let s = &parts;
    let wall_parts: Vec<(&MeshBuilder, usize)> =
        s.walls.iter().zip(m.walls.iter().copied()).collect();
    let mut meshes = vec![
        (&s.ground, m.grass),
        (&s.concrete, m.concrete),
        (&s.fence, m.fence),
        (&s.trunks, m.trunk),
        (&s.crowns, m.leaves),
        (&s.poles, m.pole),
        (&s.paving, m.paving),
    ];
    meshes.extend(wall_parts);
    if let Some(mesh) = w.mesh("static", &meshes) {
        w.node("static", Some(mesh), Vec3::ZERO, Quat::IDENTITY, None);
    }
    // Lanes (y, direction), vehicle speed range m/s, pedestrians' crossing (y from, y to).
    type Traffic = (Vec<(f32, f32)>, (f32, f32), (f32, f32));
    let (lanes, speed, ped_y): Traffic = match kind {
        "highway" => (
            vec![(-5.5, 1.0), (-1.9, 1.0), (1.9, -1.0), (5.5, -1.0)],
            (22.0, 32.0),
            (0.0, 0.0),
        ),
        "parking" => (vec![(-2.0, 1.0), (2.0, -1.0)], (2.0, 5.0), (-6.0, 6.0)),
        _ => (vec![(-2.0, 1.0), (2.0, -1.0)], (7.0, 13.0), (-6.0, 6.0)),
    };
    // The highway's ego drives in the outer lane of its side.
    let ego_start = if kind == "highway" {
        Vec3::new(start.x, -5.5, 0.0)
    } else {
        start
    };
    let ego_path = EgoPath::new(ego_start, p.ego_speed);
    traffic(
        &mut w,
        &m,
        &mut rng,
        &lanes,
        p.traffic_density,
        speed,
        &mut ch,
        &ego_path,
    );
    if p.pedestrians > 0 && ped_y.0 != ped_y.1 {
        pedestrians(
            &mut w,
            &m,
            &mut rng,
            p.pedestrians,
            &ego_path,
            ped_y.0,
            ped_y.1,
            &mut ch,
        );
    }
    occluders(&mut w, &m, ego_start, p.ego_speed, &p.occluders, &mut ch);
    ego(&mut w, &ego_path, &mut ch);
    w.animation("traffic_and_ego", ch);
    Some(w)
}
