//! The `parking` kind: dense rows of parked cars, pillars, slow traffic in the aisles.
use super::props::*;
use super::writer::GltfWriter;
use glam::{Quat, Vec2, Vec3};
use unicalib_core::hash::Rng;

/// Lays out the `parking` kind's static geometry.
pub(super) fn layout(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    parts: &mut StreetParts,
    pieces: u32,
    start: Vec3,
) {
    parts.paving.ground(
        Vec2::new(X0, -40.0),
        Vec2::new(X1, 40.0),
        0.0,
        4.0,
        pieces,
        8,
    );
    road(w, m, -4.0, 4.0, &[], &[]);
    // Parking rows on both sides of the aisle, and pillars between them.
    let (cb, cg, cw) = car_meshes(4.3, 1.8, 1.5);
    let car_meshes = car_per_paint(w, m, "parked_car", (&cb, &cg, &cw));
    let mut k = 0;
    for row_y in [-7.0f32, -14.0, -21.0, 7.0, 14.0, 21.0] {
        let mut x = X0 + 5.0;
        while x < X1 - 5.0 {
            if rng.uniform() < 0.8 && !((x - start.x).abs() < 4.0 && row_y.abs() < 8.0) {
                let mesh = car_meshes[rng.below(car_meshes.len() as u64) as usize];
                let yaw = std::f32::consts::FRAC_PI_2 * if row_y > 0.0 { 1.0 } else { -1.0 }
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
            parts.concrete.box_(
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
        parts.walls[1].box_(
            Vec3::new(0.0, s * 27.0, 0.0),
            Vec3::new(X1 - X0, 0.5, 5.0),
            0.0,
            3.0,
            false,
        );
    }
}
