//! The props every kind builds from: materials and textures, road pieces, cars, trees,
//! people and cyclists, and the extent of the street kinds.
use super::builder::MeshBuilder;
use super::writer::{png_bytes, GltfWriter};
use glam::{Quat, Vec2, Vec3};
use unicalib_core::hash::Rng;

pub(super) const X0: f32 = -150.0;
pub(super) const X1: f32 = 150.0;
pub(super) const PIECE: f32 = 10.0;

/// LiDAR reflectivities of the generated materials (`extras.lidar_reflectivity`): effective
/// values, fitted so that the `hdl64e` preset reports on the bundled urban and suburban
/// scenes what KITTI's HDL-64E reports (`unicalib lidar compare`, docs/simulator.md), not
/// spectra. Asphalt is high because the sensor's weak incidence law (cos^0.3) already keeps
/// grazing returns bright; foliage and grass are low because a beam through them returns a
/// part of itself; car paint returns little of its mirror-like reflection.
pub(super) mod reflectivity {
    pub const ASPHALT: f32 = 0.42;
    pub const PAVING: f32 = 0.4;
    pub const WALL: f32 = 0.3;
    pub const PAINT: f32 = 0.3;
}

/// An untextured material: its name, sRGB colour and LiDAR reflectivity (see
/// [`reflectivity`] for what the values are fitted to).
pub(super) struct Solid {
    name: &'static str,
    srgb: [u8; 3],
    reflectivity: f32,
}

impl Solid {
    pub(super) fn add(&self, w: &mut GltfWriter) -> usize {
        w.material(self.name, srgb(self.srgb), None, self.reflectivity)
    }
}

/// The untextured materials every kind uses; poles, trunks and fences share one reflectivity.
pub(super) mod solid {
    use super::Solid;
    const fn s(name: &'static str, srgb: [u8; 3], reflectivity: f32) -> Solid {
        Solid {
            name,
            srgb,
            reflectivity,
        }
    }
    pub const MARKING: Solid = s("lane_marking", [235, 235, 225], 0.45);
    pub const GRASS: Solid = s("grass", [80, 120, 60], 0.12);
    pub const CONCRETE: Solid = s("concrete", [160, 160, 155], 0.3);
    pub const POLE: Solid = s("pole", [90, 95, 100], 0.4);
    pub const TRUNK: Solid = s("trunk", [90, 65, 45], 0.4);
    pub const LEAVES: Solid = s("leaves", [60, 110, 50], 0.12);
    pub const GLASS: Solid = s("glass", [40, 50, 60], 0.05);
    pub const TYRE: Solid = s("tyre", [25, 25, 25], 0.05);
    pub const SKIN: Solid = s("person", [200, 150, 120], 0.4);
    pub const CLOTH: Solid = s("clothes", [50, 60, 140], 0.3);
    pub const FENCE: Solid = s("fence", [120, 90, 60], 0.4);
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
    use reflectivity::*;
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
            w.material(&format!("wall{i}"), [1.0; 3], Some(t), WALL)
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
    .map(|(i, &c)| w.material(&format!("paint{i}"), srgb(c), None, PAINT))
    .collect();
    Mats {
        asphalt: w.material("asphalt", [1.0; 3], Some(asphalt_tex), ASPHALT),
        paving: w.material("paving", [1.0; 3], Some(pave_tex), PAVING),
        marking: solid::MARKING.add(w),
        grass: solid::GRASS.add(w),
        concrete: solid::CONCRETE.add(w),
        pole: solid::POLE.add(w),
        trunk: solid::TRUNK.add(w),
        leaves: solid::LEAVES.add(w),
        glass: solid::GLASS.add(w),
        tyre: solid::TYRE.add(w),
        skin: solid::SKIN.add(w),
        cloth: solid::CLOTH.add(w),
        fence: solid::FENCE.add(w),
        walls,
        paints,
    }
}

/// Road surface from y0 to y1 in 10 m pieces, with dashed lines at `dashes` and solid edge
/// lines at `edges`.
pub(super) fn road(w: &mut GltfWriter, m: &Mats, y0: f32, y1: f32, dashes: &[f32], edges: &[f32]) {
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

pub(super) fn person_mesh(w: &mut GltfWriter, m: &Mats) -> usize {
    let (torso, legs, head) = person_parts();
    w.mesh(
        "pedestrian",
        &[(&torso, m.cloth), (&legs, m.cloth), (&head, m.skin)],
    )
    .unwrap()
}

pub(crate) fn facade_texture(rng: &mut Rng, wall: [u8; 3]) -> Vec<u8> {
    let (w, h) = (64u32, 64u32);
    let mut px = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let n = (rng.uniform() * 16.0) as i32 - 8;
            let window = (12..52).contains(&x) && (12..46).contains(&y);
            let frame = (10..54).contains(&x) && (10..48).contains(&y) && !window;
            let c = if window {
                let shine = (30 + (x + 63 - y) as i32 / 3) as u8;
                [shine / 2 + 20, shine / 2 + 28, shine + 40]
            } else if frame {
                [200, 200, 195]
            } else {
                wall
            };
            px.extend(c.iter().map(|&v| (v as i32 + n).clamp(0, 255) as u8));
        }
    }
    png_bytes(w, h, px)
}

pub(crate) fn noise_texture(rng: &mut Rng, base: [u8; 3], amp: f64, grid: Option<u32>) -> Vec<u8> {
    let (w, h) = (64u32, 64u32);
    let mut px = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let mut n = ((rng.uniform() - 0.5) * amp) as i32;
            if let Some(g) = grid {
                if x % g == 0 || y % g == 0 {
                    n -= 35;
                }
            }
            px.extend(base.iter().map(|&v| (v as i32 + n).clamp(0, 255) as u8));
        }
    }
    png_bytes(w, h, px)
}

pub(crate) fn srgb(c: [u8; 3]) -> [f32; 3] {
    c.map(|v| crate::scene::material::srgb_to_linear(v as f32 / 255.0))
}

/// A car body (with wheels) in its own frame: x forward, bottom at z = 0.
pub(crate) fn car_meshes(
    length: f32,
    width: f32,
    height: f32,
) -> (MeshBuilder, MeshBuilder, MeshBuilder) {
    let mut body = MeshBuilder::default();
    body.box_(
        Vec3::new(0.0, 0.0, 0.3),
        Vec3::new(length, width, height * 0.45),
        0.0,
        1.0,
        true,
    );
    let mut glass = MeshBuilder::default();
    glass.box_(
        Vec3::new(-0.1 * length, 0.0, 0.3 + height * 0.45),
        Vec3::new(length * 0.5, width * 0.9, height * 0.4),
        0.0,
        1.0,
        false,
    );
    let mut wheels = MeshBuilder::default();
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        wheels.box_(
            Vec3::new(sx * length * 0.32, sy * (width * 0.5 - 0.1), 0.0),
            Vec3::new(0.62, 0.24, 0.62),
            0.0,
            1.0,
            true,
        );
    }
    (body, glass, wheels)
}

/// A standing person (torso, legs, head) in its own frame, feet at z = 0.
pub(crate) fn person_parts() -> (MeshBuilder, MeshBuilder, MeshBuilder) {
    let mut torso = MeshBuilder::default();
    torso.box_(
        Vec3::new(0.0, 0.0, 0.85),
        Vec3::new(0.3, 0.45, 0.65),
        0.0,
        1.0,
        true,
    );
    let mut legs = MeshBuilder::default();
    for sy in [-0.11f32, 0.11] {
        legs.box_(
            Vec3::new(0.0, sy, 0.0),
            Vec3::new(0.18, 0.16, 0.85),
            0.0,
            1.0,
            true,
        );
    }
    let mut head = MeshBuilder::default();
    head.sphere(Vec3::new(0.0, 0.0, 1.62), Vec3::splat(0.12), 5, 8);
    (torso, legs, head)
}

/// A bicycle and its rider in their own frame, x forward.
pub(crate) fn cyclist_parts() -> (MeshBuilder, MeshBuilder) {
    let mut bike = MeshBuilder::default();
    bike.box_(Vec3::ZERO, Vec3::new(1.7, 0.12, 0.9), 0.0, 1.0, true);
    let mut rider = MeshBuilder::default();
    rider.box_(
        Vec3::new(-0.1, 0.0, 0.9),
        Vec3::new(0.4, 0.4, 0.8),
        0.0,
        1.0,
        true,
    );
    rider.sphere(Vec3::new(-0.05, 0.0, 1.85), Vec3::splat(0.13), 5, 8);
    (bike, rider)
}

/// The static meshes of a street kind, one per material.
pub(super) struct StreetParts {
    pub(super) ground: MeshBuilder,
    pub(super) walls: Vec<MeshBuilder>,
    pub(super) concrete: MeshBuilder,
    pub(super) fence: MeshBuilder,
    pub(super) trunks: MeshBuilder,
    pub(super) crowns: MeshBuilder,
    pub(super) poles: MeshBuilder,
    pub(super) paving: MeshBuilder,
}
