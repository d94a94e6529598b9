//! The `suburban` kind: low houses behind fences, gardens and trees, a two-lane road.
use super::props::*;
use super::writer::GltfWriter;
use glam::{Vec2, Vec3};
use unicalib_core::hash::Rng;

/// Lays out the `suburban` kind's static geometry.
pub(super) fn layout(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    parts: &mut StreetParts,
    pieces: u32,
) {
    road(w, m, -4.0, 4.0, &[0.0], &[-3.8, 3.8]);
    for s in [-1.0f32, 1.0] {
        let (lo, hi) = if s > 0.0 { (4.0, 60.0) } else { (-60.0, -4.0) };
        parts
            .ground
            .ground(Vec2::new(X0, lo), Vec2::new(X1, hi), 0.0, 4.0, pieces, 6);
        parts
            .paving
            .boxes_along_x(X0, PIECE, pieces, s * 5.0, 2.0, 0.12, 2.0);
        let mut x = X0 + rng.range(0.0, 8.0) as f32;
        while x < X1 - 12.0 {
            let (len, depth, h) = (
                rng.range(8.0, 14.0) as f32,
                rng.range(8.0, 11.0) as f32,
                rng.range(3.0, 7.0) as f32,
            );
            let k = rng.below(parts.walls.len() as u64) as usize;
            let setback = rng.range(12.0, 18.0) as f32;
            parts.walls[k].box_(
                Vec3::new(x + len / 2.0, s * (setback + depth / 2.0), 0.0),
                Vec3::new(len, depth, h),
                0.0,
                3.0,
                false,
            );
            // Fence along the front of the plot, with a gate gap.
            let plot = len + rng.range(6.0, 14.0) as f32;
            parts.fence.box_(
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
                tree(&mut parts.trunks, &mut parts.crowns, rng, at);
            }
            x += plot;
        }
    }
}
