//! The `highway` kind: four lanes, median and edge barriers, gantries and sound walls.
use super::props::*;
use super::writer::GltfWriter;
use glam::{Vec2, Vec3};
use unicalib_core::hash::Rng;

/// Lays out the `highway` kind's static geometry.
pub(super) fn layout(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    parts: &mut StreetParts,
    pieces: u32,
) {
    road(w, m, -8.0, 8.0, &[-3.7, 3.7], &[-7.6, -0.5, 0.5, 7.6]);
    for s in [-1.0f32, 1.0] {
        let (lo, hi) = if s > 0.0 { (8.0, 80.0) } else { (-80.0, -8.0) };
        parts
            .ground
            .ground(Vec2::new(X0, lo), Vec2::new(X1, hi), 0.0, 4.0, pieces, 6);
        for i in 0..pieces {
            let xc = X0 + (i as f32 + 0.5) * PIECE;
            parts.concrete.box_(
                Vec3::new(xc, s * 8.6, 0.0),
                Vec3::new(PIECE, 0.5, 0.9),
                0.0,
                1.0,
                false,
            );
            // Sound walls on stretches.
            if rng.uniform() < 0.6 {
                parts.concrete.box_(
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
            tree(&mut parts.trunks, &mut parts.crowns, rng, at);
        }
    }
    parts
        .concrete
        .boxes_along_x(X0, PIECE, pieces, 0.0, 0.6, 0.85, 1.0);
    let mut x = X0 + 40.0 + rng.range(0.0, 30.0) as f32;
    while x < X1 - 20.0 {
        for s in [-1.0f32, 1.0] {
            parts.poles.box_(
                Vec3::new(x, s * 9.5, 0.0),
                Vec3::new(0.5, 0.5, 7.0),
                0.0,
                1.0,
                false,
            );
        }
        parts.poles.box_(
            Vec3::new(x, 0.0, 6.2),
            Vec3::new(0.8, 19.5, 0.8),
            0.0,
            1.0,
            true,
        );
        parts.concrete.box_(
            Vec3::new(x + 0.5, -4.0, 5.2),
            Vec3::new(0.2, 6.0, 1.0),
            0.0,
            1.0,
            true,
        );
        x += rng.range(120.0, 180.0) as f32;
    }
}
