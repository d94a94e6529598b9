//! Parameterised procedural worlds besides the curated `urban` street: `suburban` (low houses,
//! fences, vegetation), `highway` (four lanes, median and edge barriers, gantries, sound
//! walls) and `parking` (dense rows of parked cars, pillars, slow traffic in the aisles).
//! Traffic (cars, vans, cyclists) drives both ways at a density set per 100 m of lane,
//! pedestrians cross, near-sensor occluders can be placed around the ego start, and the
//! `ego` node follows a speed profile (accelerate, cruise, brake to a stop).
use super::builder::MeshBuilder;
use super::urban::{
    car_meshes, cyclist_parts, drive_channel, facade_texture, noise_texture, person_parts, srgb,
    DURATION,
};
use super::writer::{ChannelSpec, GltfWriter};
use crate::hash::Rng;
use glam::{Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// A near-sensor occluder placed relative to the ego start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Occluder {
    /// A truck in the next lane, `ahead` metres in front, passing the ego slowly.
    PassingTruck { ahead: f32 },
    /// A static pole `ahead` metres in front, `lateral` metres to the right.
    Pole { ahead: f32, lateral: f32 },
    /// A cyclist riding `ahead` metres in front in the ego's lane at about the ego's speed.
    Cyclist { ahead: f32 },
    /// A van parked `ahead` metres in front, `lateral` metres to the right (the curated
    /// urban street's occluder).
    ParkedVan { ahead: f32, lateral: f32 },
}

/// What a generated world holds, apart from its kind's layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldParams {
    /// Moving vehicles per 100 m of lane (each direction).
    pub traffic_density: f32,
    /// Pedestrians crossing or walking along the road.
    pub pedestrians: u32,
    pub occluders: Vec<Occluder>,
    /// Ego cruising speed, m/s (0-15 is a driving log's range).
    pub ego_speed: f32,
}

impl WorldParams {
    pub fn for_kind(kind: &str) -> Self {
        match kind {
            "highway" => WorldParams {
                traffic_density: 1.5,
                pedestrians: 0,
                occluders: vec![Occluder::PassingTruck { ahead: 2.0 }],
                ego_speed: 15.0,
            },
            "parking" => WorldParams {
                traffic_density: 1.0,
                pedestrians: 4,
                occluders: vec![Occluder::Pole {
                    ahead: 4.0,
                    lateral: 2.5,
                }],
                ego_speed: 4.0,
            },
            // What the curated street holds; any other value makes the urban street
            // parameterised (its static street, this traffic, these occluders).
            "urban" => WorldParams {
                traffic_density: 0.7,
                pedestrians: 1,
                occluders: vec![Occluder::ParkedVan {
                    ahead: 7.5,
                    lateral: 3.4,
                }],
                ego_speed: 8.0,
            },
            "intersection" => WorldParams {
                traffic_density: 3.0,
                pedestrians: 8,
                occluders: vec![Occluder::Pole {
                    ahead: 4.0,
                    lateral: 3.0,
                }],
                ego_speed: 10.0,
            },
            _ => WorldParams {
                traffic_density: 1.0,
                pedestrians: 2,
                occluders: vec![Occluder::Cyclist { ahead: 5.0 }],
                ego_speed: 9.0,
            },
        }
    }
}

impl Default for WorldParams {
    fn default() -> Self {
        Self::for_kind("suburban")
    }
}

impl WorldParams {
    /// The most pedestrians a world may hold: each is a moving object with its own channels,
    /// and a typo of a few zeros would otherwise take hours to generate.
    pub const MAX_PEDESTRIANS: u32 = 200;
    /// Vehicles per 100 m of lane at bumper-to-bumper traffic.
    pub const MAX_TRAFFIC_DENSITY: f32 = 20.0;
    /// m/s: twice a motorway's limit.
    pub const MAX_EGO_SPEED: f32 = 70.0;

    /// Values the generator cannot build a sensible world from, named.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..=Self::MAX_TRAFFIC_DENSITY).contains(&self.traffic_density) {
            return Err(format!(
                "traffic_density {} must be in [0, {}] vehicles per 100 m of lane",
                self.traffic_density,
                Self::MAX_TRAFFIC_DENSITY
            ));
        }
        if self.pedestrians > Self::MAX_PEDESTRIANS {
            return Err(format!(
                "{} pedestrians, at most {}",
                self.pedestrians,
                Self::MAX_PEDESTRIANS
            ));
        }
        if !(0.0..=Self::MAX_EGO_SPEED).contains(&self.ego_speed) {
            return Err(format!(
                "ego_speed {} must be in [0, {}] m/s",
                self.ego_speed,
                Self::MAX_EGO_SPEED
            ));
        }
        for o in &self.occluders {
            let v: &[f32] = match o {
                Occluder::PassingTruck { ahead } | Occluder::Cyclist { ahead } => &[*ahead],
                Occluder::Pole { ahead, lateral } | Occluder::ParkedVan { ahead, lateral } => {
                    &[*ahead, *lateral]
                }
            };
            if v.iter().any(|x| !x.is_finite() || x.abs() > 1e3) {
                return Err(format!(
                    "occluder {o:?} must lie within 1 km of the ego start"
                ));
            }
        }
        Ok(())
    }
}

pub(super) struct Mats {
    pub(super) asphalt: usize,
    pub(super) paving: usize,
    pub(super) marking: usize,
    pub(super) grass: usize,
    pub(super) concrete: usize,
    pub(super) pole: usize,
    pub(super) trunk: usize,
    pub(super) leaves: usize,
    pub(super) glass: usize,
    pub(super) tyre: usize,
    pub(super) skin: usize,
    pub(super) cloth: usize,
    pub(super) fence: usize,
    pub(super) walls: Vec<usize>,
    pub(super) paints: Vec<usize>,
}

pub(super) fn materials(w: &mut GltfWriter, rng: &mut Rng) -> Mats {
    let asphalt_tex = w.texture_png("asphalt", noise_texture(rng, [72, 72, 74], 30.0, None));
    let pave_tex = w.texture_png(
        "paving",
        noise_texture(rng, [165, 163, 155], 20.0, Some(16)),
    );
    let walls: Vec<usize> = [[200, 185, 160], [170, 120, 100], [220, 220, 210]]
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let png = facade_texture(rng, c);
            let t = w.texture_png(&format!("wall{i}"), png);
            w.material(&format!("wall{i}"), [1.0; 3], Some(t), 0.3)
        })
        .collect();
    let paints = [
        [180, 30, 30],
        [230, 230, 235],
        [30, 40, 90],
        [20, 20, 22],
        [150, 150, 155],
        [200, 170, 40],
        [40, 110, 60],
    ]
    .iter()
    .enumerate()
    .map(|(i, &c)| w.material(&format!("paint{i}"), srgb(c), None, 0.5))
    .collect();
    Mats {
        asphalt: w.material("asphalt", [1.0; 3], Some(asphalt_tex), 0.12),
        paving: w.material("paving", [1.0; 3], Some(pave_tex), 0.35),
        marking: w.material("lane_marking", srgb([235, 235, 225]), None, 0.8),
        grass: w.material("grass", srgb([80, 120, 60]), None, 0.45),
        concrete: w.material("concrete", srgb([160, 160, 155]), None, 0.4),
        pole: w.material("pole", srgb([90, 95, 100]), None, 0.25),
        trunk: w.material("trunk", srgb([90, 65, 45]), None, 0.3),
        leaves: w.material("leaves", srgb([60, 110, 50]), None, 0.5),
        glass: w.material("glass", srgb([40, 50, 60]), None, 0.05),
        tyre: w.material("tyre", srgb([25, 25, 25]), None, 0.05),
        skin: w.material("person", srgb([200, 150, 120]), None, 0.4),
        cloth: w.material("clothes", srgb([50, 60, 140]), None, 0.3),
        fence: w.material("fence", srgb([120, 90, 60]), None, 0.35),
        walls,
        paints,
    }
}

pub(super) const X0: f32 = -150.0;
pub(super) const X1: f32 = 150.0;
pub(super) const PIECE: f32 = 10.0;

/// Road surface from y0 to y1 in 10 m pieces, with dashed lines at `dashes` and solid edge
/// lines at `edges`.
fn road(w: &mut GltfWriter, m: &Mats, y0: f32, y1: f32, dashes: &[f32], edges: &[f32]) {
    let mut r = MeshBuilder::default();
    r.ground(
        Vec2::new(X0, y0),
        Vec2::new(X1, y1),
        0.0,
        4.0,
        ((X1 - X0) / PIECE) as u32,
        2,
    );
    let mut marks = MeshBuilder::default();
    let strip = |b: &mut MeshBuilder, xa: f32, xb: f32, y: f32| {
        let (a, c) = (Vec3::new(xa, y - 0.07, 0.01), Vec3::new(xb, y + 0.07, 0.01));
        b.quad(
            [a, Vec3::new(c.x, a.y, a.z), c, Vec3::new(a.x, c.y, a.z)],
            [Vec2::ZERO; 4],
        );
    };
    for &y in dashes {
        let mut x = X0;
        while x < X1 {
            strip(&mut marks, x, x + 3.0, y);
            x += 9.0;
        }
    }
    for &y in edges {
        let mut x = X0;
        while x < X1 {
            strip(&mut marks, x, x + PIECE, y);
            x += PIECE;
        }
    }
    let mesh = w
        .mesh("road", &[(&r, m.asphalt), (&marks, m.marking)])
        .unwrap();
    w.node("road", Some(mesh), Vec3::ZERO, Quat::IDENTITY, None);
}

/// One mesh of a car (body, glass, wheels) per paint, named `name`.
pub(super) fn car_per_paint(
    w: &mut GltfWriter,
    m: &Mats,
    name: &str,
    (body, glass, wheels): (&MeshBuilder, &MeshBuilder, &MeshBuilder),
) -> Vec<usize> {
    m.paints
        .iter()
        .map(|&paint| {
            w.mesh(name, &[(body, paint), (glass, m.glass), (wheels, m.tyre)])
                .unwrap()
        })
        .collect()
}

pub(super) fn tree(trunks: &mut MeshBuilder, crowns: &mut MeshBuilder, rng: &mut Rng, at: Vec3) {
    let r = rng.range(1.0, 2.4) as f32;
    let h = rng.range(1.8, 3.5) as f32;
    trunks.cylinder(at, 0.16, h + 0.4, 8);
    crowns.sphere(
        at + Vec3::Z * (h + r * 0.8),
        Vec3::new(r, r, r * 0.9),
        6,
        10,
    );
}

/// Moving vehicles in lanes at `lanes` (y, direction), density per 100 m.
#[allow(clippy::too_many_arguments)] // the scene's knobs, each documented at the call
pub(super) fn traffic(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    lanes: &[(f32, f32)],
    density: f32,
    speed: (f32, f32),
    channels: &mut Vec<ChannelSpec>,
    avoid_x: f32,
) {
    let (car_b, car_g, car_w) = car_meshes(4.3, 1.8, 1.5);
    let (van_b, van_g, van_w) = car_meshes(5.5, 2.1, 2.6);
    let (bike, rider) = cyclist_parts();
    let mut n = 0;
    for &(y, dir) in lanes {
        let count = ((X1 - X0) / 100.0 * density).round() as usize;
        for _ in 0..count {
            let start = Vec3::new(rng.range(X0 as f64 + 10.0, X1 as f64 - 10.0) as f32, y, 0.0);
            if (start.x - avoid_x).abs() < 8.0 && (y - (-2.0)).abs() < 2.5 {
                continue; // keep the ego's start free
            }
            let kind = rng.below(10);
            let paint = m.paints[rng.below(m.paints.len() as u64) as usize];
            let (mesh, v) = match kind {
                0 => (
                    w.mesh("cyclist", &[(&bike, m.pole), (&rider, m.cloth)])
                        .unwrap(),
                    rng.range(4.0, 7.0) as f32,
                ),
                1 | 2 => (
                    w.mesh(
                        "van",
                        &[(&van_b, paint), (&van_g, m.glass), (&van_w, m.tyre)],
                    )
                    .unwrap(),
                    rng.range(speed.0 as f64, speed.1 as f64) as f32,
                ),
                _ => (
                    w.mesh(
                        "car",
                        &[(&car_b, paint), (&car_g, m.glass), (&car_w, m.tyre)],
                    )
                    .unwrap(),
                    rng.range(speed.0 as f64, speed.1 as f64) as f32,
                ),
            };
            let yaw = if dir < 0.0 { std::f32::consts::PI } else { 0.0 };
            let node = w.node(
                &format!("moving_{n}"),
                Some(mesh),
                start,
                Quat::from_rotation_z(yaw),
                None,
            );
            let stop = (rng.uniform() < 0.25).then(|| {
                let t0 = rng.range(2.0, 12.0) as f32;
                (t0, t0 + rng.range(1.0, 4.0) as f32)
            });
            channels.push(drive_channel(node, start, dir * v, stop));
            n += 1;
        }
    }
}

pub(super) fn person_mesh(w: &mut GltfWriter, m: &Mats) -> usize {
    let (torso, legs, head) = person_parts();
    w.mesh(
        "pedestrian",
        &[(&torso, m.cloth), (&legs, m.cloth), (&head, m.skin)],
    )
    .unwrap()
}

/// Pedestrians walking across from y_from to y_to at random x, turning back at the far side.
#[allow(clippy::too_many_arguments)] // the scene's knobs, each documented at the call
pub(super) fn pedestrians(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    n: u32,
    near_x: f32,
    y_from: f32,
    y_to: f32,
    channels: &mut Vec<ChannelSpec>,
) {
    let mesh = person_mesh(w, m);
    for i in 0..n {
        let x = near_x + rng.range(10.0, 60.0) as f32;
        let v = rng.range(1.0, 1.6) as f32;
        let (ya, yb) = if rng.uniform() < 0.5 {
            (y_from, y_to)
        } else {
            (y_to, y_from)
        };
        let t_cross = (yb - ya).abs() / v;
        let t0 = rng.range(0.0, 5.0) as f32;
        let node = w.node(
            &format!("pedestrian_{i}"),
            Some(mesh),
            Vec3::new(x, ya, 0.0),
            Quat::IDENTITY,
            None,
        );
        let times = vec![
            0.0,
            t0,
            t0 + t_cross,
            (t0 + 2.0 * t_cross).min(DURATION).max(t0 + t_cross + 0.1),
        ];
        let back = ya + (yb - ya) * ((times[3] - times[2]) / t_cross).min(1.0);
        let values = [[x, ya, 0.0], [x, ya, 0.0], [x, yb, 0.0], [x, back, 0.0]].concat();
        channels.push(ChannelSpec {
            node,
            path: "translation",
            interpolation: "LINEAR",
            times: times.clone(),
            values,
        });
        let face = |yaw: f32| Quat::from_rotation_z(yaw).to_array();
        let s = (yb - ya).signum();
        channels.push(ChannelSpec {
            node,
            path: "rotation",
            interpolation: "STEP",
            times: vec![0.0, times[2]],
            values: [
                face(s * std::f32::consts::FRAC_PI_2),
                face(-s * std::f32::consts::FRAC_PI_2),
            ]
            .concat(),
        });
    }
}

/// The ego path: accelerate at 1.5 m/s^2 to `v`, cruise, brake at 2 m/s^2 to a stop at the end.
pub(super) fn ego(w: &mut GltfWriter, start: Vec3, v: f32, channels: &mut Vec<ChannelSpec>) {
    let node = w.node("ego", None, start, Quat::IDENTITY, None);
    let (a, b) = (1.5f32, 2.0f32);
    let (ta, tb) = (v / a, v / b);
    let t_brake = (DURATION - tb).max(ta);
    let pos = |t: f32| -> f32 {
        if t < ta {
            0.5 * a * t * t
        } else if t < t_brake {
            0.5 * a * ta * ta + v * (t - ta)
        } else {
            let s0 = 0.5 * a * ta * ta + v * (t_brake - ta);
            let dt = (t - t_brake).min(tb);
            s0 + v * dt - 0.5 * b * dt * dt
        }
    };
    let mut times = vec![];
    let mut values = vec![];
    let mut t = 0.0f32;
    while t <= DURATION + 1e-3 {
        times.push(t);
        values.extend([start.x + pos(t), start.y, start.z]);
        t += 0.25;
    }
    channels.push(ChannelSpec {
        node,
        path: "translation",
        interpolation: "LINEAR",
        times,
        values,
    });
}

pub(super) fn occluders(
    w: &mut GltfWriter,
    m: &Mats,
    start: Vec3,
    ego_v: f32,
    list: &[Occluder],
    channels: &mut Vec<ChannelSpec>,
) {
    for (i, o) in list.iter().enumerate() {
        match *o {
            Occluder::Pole { ahead, lateral } => {
                let mut p = MeshBuilder::default();
                p.cylinder(Vec3::ZERO, 0.2, 4.0, 12);
                let mesh = w.mesh("occluder_pole", &[(&p, m.pole)]).unwrap();
                w.node(
                    &format!("occluder_{i}_pole"),
                    Some(mesh),
                    start + Vec3::new(ahead, -lateral, 0.0),
                    Quat::IDENTITY,
                    None,
                );
            }
            Occluder::PassingTruck { ahead } => {
                let (b, g, wh) = car_meshes(9.0, 2.5, 3.6);
                let mesh = w
                    .mesh(
                        "occluder_truck",
                        &[(&b, m.paints[1]), (&g, m.glass), (&wh, m.tyre)],
                    )
                    .unwrap();
                let s = start + Vec3::new(ahead, 3.7, 0.0);
                let node = w.node(
                    &format!("occluder_{i}_truck"),
                    Some(mesh),
                    s,
                    Quat::IDENTITY,
                    None,
                );
                channels.push(drive_channel(node, s, ego_v * 0.9, None));
            }
            Occluder::ParkedVan { ahead, lateral } => {
                let (b, g, wh) = car_meshes(5.2, 2.1, 2.7);
                let mesh = w
                    .mesh(
                        "occluder_van",
                        &[(&b, m.paints[1]), (&g, m.glass), (&wh, m.tyre)],
                    )
                    .unwrap();
                w.node(
                    &format!("occluder_{i}_van"),
                    Some(mesh),
                    start + Vec3::new(ahead, -lateral, 0.0),
                    Quat::IDENTITY,
                    None,
                );
            }
            Occluder::Cyclist { ahead } => {
                let (bike, rider) = cyclist_parts();
                let mesh = w
                    .mesh("occluder_cyclist", &[(&bike, m.pole), (&rider, m.cloth)])
                    .unwrap();
                let s = start + Vec3::new(ahead, 0.6, 0.0);
                let node = w.node(
                    &format!("occluder_{i}_cyclist"),
                    Some(mesh),
                    s,
                    Quat::IDENTITY,
                    None,
                );
                channels.push(drive_channel(node, s, ego_v.min(7.0), None));
            }
        }
    }
}

/// Builds a `suburban`, `highway` or `parking` world; `None` for any other kind.
pub fn world(kind: &str, seed: u64, stem: &str, p: &WorldParams) -> Option<GltfWriter> {
    if !matches!(kind, "suburban" | "highway" | "parking") {
        return None;
    }
    let mut rng = Rng::new(crate::hash::hash4(
        seed,
        0x5C3E_0002,
        kind.len() as u64,
        kind.as_bytes()[0] as u64,
    ));
    let mut w = GltfWriter::new(stem);
    let m = materials(&mut w, &mut rng);
    let mut ch = vec![];
    let start = Vec3::new(-100.0, -2.0, 0.0);
    let mut ground = MeshBuilder::default();
    let mut walls = vec![MeshBuilder::default(); m.walls.len()];
    let mut concrete = MeshBuilder::default();
    let mut fence = MeshBuilder::default();
    let (mut trunks, mut crowns, mut poles) = (
        MeshBuilder::default(),
        MeshBuilder::default(),
        MeshBuilder::default(),
    );
    let mut paving = MeshBuilder::default();
    let pieces = ((X1 - X0) / PIECE) as u32;
    match kind {
        "suburban" => {
            road(&mut w, &m, -4.0, 4.0, &[0.0], &[-3.8, 3.8]);
            for s in [-1.0f32, 1.0] {
                let (lo, hi) = if s > 0.0 { (4.0, 60.0) } else { (-60.0, -4.0) };
                ground.ground(Vec2::new(X0, lo), Vec2::new(X1, hi), 0.0, 4.0, pieces, 6);
                paving.boxes_along_x(X0, PIECE, pieces, s * 5.0, 2.0, 0.12, 2.0);
                let mut x = X0 + rng.range(0.0, 8.0) as f32;
                while x < X1 - 12.0 {
                    let (len, depth, h) = (
                        rng.range(8.0, 14.0) as f32,
                        rng.range(8.0, 11.0) as f32,
                        rng.range(3.0, 7.0) as f32,
                    );
                    let k = rng.below(walls.len() as u64) as usize;
                    let setback = rng.range(12.0, 18.0) as f32;
                    walls[k].box_(
                        Vec3::new(x + len / 2.0, s * (setback + depth / 2.0), 0.0),
                        Vec3::new(len, depth, h),
                        0.0,
                        3.0,
                        false,
                    );
                    // Fence along the front of the plot, with a gate gap.
                    let plot = len + rng.range(6.0, 14.0) as f32;
                    fence.box_(
                        Vec3::new(x + plot * 0.3, s * 7.5, 0.0),
                        Vec3::new(plot * 0.6, 0.06, 1.1),
                        0.0,
                        1.0,
                        false,
                    );
                    for _ in 0..rng.below(4) + 1 {
                        let at = Vec3::new(
                            x + rng.range(0.0, plot as f64) as f32,
                            s * rng.range(8.5, 11.5) as f32,
                            0.0,
                        );
                        tree(&mut trunks, &mut crowns, &mut rng, at);
                    }
                    x += plot;
                }
            }
        }
        "highway" => {
            road(&mut w, &m, -8.0, 8.0, &[-3.7, 3.7], &[-7.6, -0.5, 0.5, 7.6]);
            for s in [-1.0f32, 1.0] {
                let (lo, hi) = if s > 0.0 { (8.0, 80.0) } else { (-80.0, -8.0) };
                ground.ground(Vec2::new(X0, lo), Vec2::new(X1, hi), 0.0, 4.0, pieces, 6);
                for i in 0..pieces {
                    let xc = X0 + (i as f32 + 0.5) * PIECE;
                    concrete.box_(
                        Vec3::new(xc, s * 8.6, 0.0),
                        Vec3::new(PIECE, 0.5, 0.9),
                        0.0,
                        1.0,
                        false,
                    );
                    // Sound walls on stretches.
                    if rng.uniform() < 0.6 {
                        concrete.box_(
                            Vec3::new(xc, s * 16.0, 0.0),
                            Vec3::new(PIECE, 0.3, 4.0),
                            0.0,
                            3.0,
                            false,
                        );
                    }
                }
                for _ in 0..12 {
                    let at = Vec3::new(
                        rng.range(X0 as f64, X1 as f64) as f32,
                        s * rng.range(20.0, 45.0) as f32,
                        0.0,
                    );
                    tree(&mut trunks, &mut crowns, &mut rng, at);
                }
            }
            concrete.boxes_along_x(X0, PIECE, pieces, 0.0, 0.6, 0.85, 1.0);
            let mut x = X0 + 40.0 + rng.range(0.0, 30.0) as f32;
            while x < X1 - 20.0 {
                for s in [-1.0f32, 1.0] {
                    poles.box_(
                        Vec3::new(x, s * 9.5, 0.0),
                        Vec3::new(0.5, 0.5, 7.0),
                        0.0,
                        1.0,
                        false,
                    );
                }
                poles.box_(
                    Vec3::new(x, 0.0, 6.2),
                    Vec3::new(0.8, 19.5, 0.8),
                    0.0,
                    1.0,
                    true,
                );
                concrete.box_(
                    Vec3::new(x + 0.5, -4.0, 5.2),
                    Vec3::new(0.2, 6.0, 1.0),
                    0.0,
                    1.0,
                    true,
                );
                x += rng.range(120.0, 180.0) as f32;
            }
        }
        "parking" => {
            paving.ground(
                Vec2::new(X0, -40.0),
                Vec2::new(X1, 40.0),
                0.0,
                4.0,
                pieces,
                8,
            );
            road(&mut w, &m, -4.0, 4.0, &[], &[]);
            // Parking rows on both sides of the aisle, and pillars between them.
            let (cb, cg, cw) = car_meshes(4.3, 1.8, 1.5);
            let car_meshes = car_per_paint(&mut w, &m, "parked_car", (&cb, &cg, &cw));
            let mut k = 0;
            for row_y in [-7.0f32, -14.0, -21.0, 7.0, 14.0, 21.0] {
                let mut x = X0 + 5.0;
                while x < X1 - 5.0 {
                    if rng.uniform() < 0.8 && !((x - start.x).abs() < 4.0 && row_y.abs() < 8.0) {
                        let mesh = car_meshes[rng.below(car_meshes.len() as u64) as usize];
                        let yaw = std::f32::consts::FRAC_PI_2
                            * if row_y > 0.0 { 1.0 } else { -1.0 }
                            + rng.range(-0.08, 0.08) as f32;
                        w.node(
                            &format!("parked_{k}"),
                            Some(mesh),
                            Vec3::new(x, row_y, 0.0),
                            Quat::from_rotation_z(yaw),
                            None,
                        );
                        k += 1;
                    }
                    x += 2.6;
                }
            }
            let mut x = X0 + 6.0;
            while x < X1 {
                for y in [-10.5f32, -17.5, 10.5, 17.5] {
                    concrete.box_(
                        Vec3::new(x, y, 0.0),
                        Vec3::new(0.8, 0.8, 4.5),
                        0.0,
                        1.0,
                        false,
                    );
                }
                x += 13.0;
            }
            for s in [-1.0f32, 1.0] {
                walls[1].box_(
                    Vec3::new(0.0, s * 27.0, 0.0),
                    Vec3::new(X1 - X0, 0.5, 5.0),
                    0.0,
                    3.0,
                    false,
                );
            }
        }
        _ => unreachable!("kind checked on entry"),
    }
    let wall_parts: Vec<(&MeshBuilder, usize)> =
        walls.iter().zip(m.walls.iter().copied()).collect();
    let mut parts = vec![
        (&ground, m.grass),
        (&concrete, m.concrete),
        (&fence, m.fence),
        (&trunks, m.trunk),
        (&crowns, m.leaves),
        (&poles, m.pole),
        (&paving, m.paving),
    ];
    parts.extend(wall_parts);
    if let Some(mesh) = w.mesh("static", &parts) {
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
    traffic(
        &mut w,
        &m,
        &mut rng,
        &lanes,
        p.traffic_density,
        speed,
        &mut ch,
        start.x,
    );
    if p.pedestrians > 0 && ped_y.0 != ped_y.1 {
        pedestrians(
            &mut w,
            &m,
            &mut rng,
            p.pedestrians,
            start.x,
            ped_y.0,
            ped_y.1,
            &mut ch,
        );
    }
    let start = if kind == "highway" {
        Vec3::new(start.x, -5.5, 0.0)
    } else {
        start
    };
    occluders(&mut w, &m, start, p.ego_speed, &p.occluders, &mut ch);
    ego(&mut w, start, p.ego_speed.clamp(0.0, 40.0), &mut ch);
    w.animation("traffic_and_ego", ch);
    Some(w)
}
