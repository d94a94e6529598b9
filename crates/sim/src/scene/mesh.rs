//! A triangle mesh with its own BVH. The BVH (obvhs builds it; [`Bvh8`] is the float-box
//! tree that rays walk) knows nothing of triangles beyond their boxes: intersection is a
//! closure. Triangles and their attributes are reordered once into the BVH's primitive order
//! so the closure indexes them directly.
//! Closest-hit and any-hit (occlusion) queries are kept apart: shadow rays stop at the first hit.
use super::bvh8::{Bvh8, Visit};
use glam::{Vec2, Vec3A};
use obvhs::{
    cwbvh::builder::build_cwbvh_from_tris, ray::Ray, rt_triangle::RtTriangle, triangle::Triangle,
    BvhBuildParams,
};

/// Per-triangle shading attributes.
#[derive(Clone, Copy, Debug, Default)]
pub struct TriAttr {
    /// Texture coordinates of the three vertices (zero when the mesh has none).
    pub uv: [Vec2; 3],
    /// Index into the scene's materials.
    pub material: u32,
}

/// The largest coordinate a usable triangle may have, metres (10,000 km). Beyond it the BVH
/// builder's box arithmetic overflows f32; a file's own vertices are held to it on loading,
/// this bound also catches what transforms and skinning make of them.
pub const MAX_COORDINATE: f32 = 1e7;

/// Whether a triangle can be hit: vertices within [`MAX_COORDINATE`] and a nonzero area.
pub fn is_usable(t: &Triangle) -> bool {
    // (max_element skips NaN: finiteness first.)
    let inside = |v: Vec3A| v.is_finite() && v.abs().max_element() <= MAX_COORDINATE;
    inside(t.v0)
        && inside(t.v1)
        && inside(t.v2)
        && (t.v1 - t.v0).cross(t.v2 - t.v0).length_squared() > 0.0
}

/// A mesh ready for ray queries.
pub struct TriangleMesh {
    tris: Vec<Triangle>,
    /// The same triangles in obvhs' precomputed (v0, edges, normal) form for fast tests.
    rt: Vec<RtTriangle>,
    attrs: Vec<TriAttr>,
    /// What a hit's shading needs of each triangle, computed once (hits are per pixel).
    frames: Vec<TriFrame>,
    bvh: Bvh8,
    bounds_min: Vec3A,
    bounds_max: Vec3A,
}

/// A triangle's unit normal and the dot products of its edges that barycentric weights
/// divide by: the per-hit arithmetic of [`TriangleMesh::normal`] and
/// [`TriangleMesh::barycentric`] without the parts that depend on the triangle alone (the
/// same operations in the same order, so the same bits).
#[derive(Clone, Copy, Debug)]
struct TriFrame {
    /// `(v1 - v0) x (v2 - v0)`, normalised (zero for a degenerate triangle).
    normal: Vec3A,
    /// `e0 . e0`, `e0 . e1`, `e1 . e1` and `d00 d11 - d01^2`, with e0 = v1 - v0, e1 = v2 - v0.
    d00: f32,
    d01: f32,
    d11: f32,
    den: f32,
}

impl TriFrame {
    fn of(t: &Triangle) -> Self {
        let (e0, e1) = (t.v1 - t.v0, t.v2 - t.v0);
        let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
        TriFrame {
            normal: t.compute_normal(),
            d00,
            d01,
            d11,
            den: d00 * d11 - d01 * d01,
        }
    }
}

/// Where a ray hit a mesh, in the mesh's own space.
#[derive(Clone, Copy, Debug)]
pub struct MeshHit {
    /// Ray parameter: hit point = origin + t * direction (direction need not be unit).
    pub t: f32,
    /// Index into the mesh's (reordered) triangles.
    pub prim: u32,
}

impl TriangleMesh {
    /// Builds the BVH. Returns `None` for an empty triangle list. Degenerate (zero-area or
    /// non-finite) triangles are dropped first.
    pub fn build(tris: Vec<Triangle>, attrs: Vec<TriAttr>, params: BvhBuildParams) -> Option<Self> {
        assert_eq!(tris.len(), attrs.len(), "one attribute per triangle");
        let (tris, attrs): (Vec<_>, Vec<_>) = tris
            .into_iter()
            .zip(attrs)
            .filter(|(t, _)| is_usable(t))
            .unzip();
        if tris.is_empty() {
            return None;
        }
        let mut build_time = std::time::Duration::ZERO;
        let cwbvh = build_cwbvh_from_tris(&tris, params, &mut build_time);
        // Spatial splits may list a triangle in several leaves: primitive_indices can be
        // longer than `tris`, so the reordered arrays follow primitive_indices exactly.
        let ordered_tris: Vec<Triangle> = cwbvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let rt = ordered_tris.iter().map(RtTriangle::from).collect();
        let frames = ordered_tris.iter().map(TriFrame::of).collect();
        let bvh = Bvh8::from_cwbvh(&cwbvh, |i| ordered_tris[i as usize].aabb())?;
        let ordered_attrs = cwbvh
            .primitive_indices
            .iter()
            .map(|&i| attrs[i as usize])
            .collect();
        let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
        for t in &tris {
            for v in [t.v0, t.v1, t.v2] {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        Some(TriangleMesh {
            tris: ordered_tris,
            rt,
            attrs: ordered_attrs,
            frames,
            bvh,
            bounds_min: lo,
            bounds_max: hi,
        })
    }

    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        (self.bounds_min, self.bounds_max)
    }
    pub fn triangle(&self, prim: u32) -> &Triangle {
        &self.tris[prim as usize]
    }
    pub fn attr(&self, prim: u32) -> &TriAttr {
        &self.attrs[prim as usize]
    }
    /// The unit geometric normal of triangle `prim` (`Triangle::compute_normal`).
    #[inline]
    pub fn normal(&self, prim: u32) -> Vec3A {
        self.frames[prim as usize].normal
    }

    /// Barycentric weights (for v0, v1, v2) of a point `p` in triangle `prim`'s plane;
    /// `[1, 0, 0]` for a degenerate triangle.
    #[inline]
    pub fn barycentric(&self, prim: u32, p: Vec3A) -> [f32; 3] {
        let (t, f) = (&self.tris[prim as usize], &self.frames[prim as usize]);
        let ep = p - t.v0;
        let (d20, d21) = (ep.dot(t.v1 - t.v0), ep.dot(t.v2 - t.v0));
        if f.den.abs() < f32::MIN_POSITIVE {
            return [1.0, 0.0, 0.0];
        }
        let v = (f.d11 * d20 - f.d01 * d21) / f.den;
        let w = (f.d00 * d21 - f.d01 * d20) / f.den;
        [1.0 - v - w, v, w]
    }

    /// Closest hit within the ray's [tmin, tmax].
    #[inline]
    pub fn closest_hit(&self, ray: &Ray) -> Option<MeshHit> {
        self.closest_hit_hinted(ray, None)
    }

    /// Closest hit, testing `hint` first: a triangle that a coherent neighbour ray hit (the
    /// pixel to the left, the same beam one column earlier). When this ray hits it too, the
    /// traversal only looks nearer than that hit, which culls most of the tree. The answer is
    /// the one without a hint, up to which of two triangles at exactly the same t wins.
    #[inline]
    pub fn closest_hit_hinted(&self, ray: &Ray, hint: Option<u32>) -> Option<MeshHit> {
        let mut bounded = *ray;
        let mut best = None;
        if let Some(h) = hint.filter(|&h| (h as usize) < self.rt.len()) {
            let t = self.rt[h as usize].intersect(ray);
            if t <= ray.tmax {
                bounded.tmax = t;
                best = Some(MeshHit { t, prim: h });
            }
        }
        if let Some((t, prim)) = self
            .bvh
            .closest_hit(&bounded, |r, id| self.rt[id as usize].intersect(r))
        {
            best = Some(MeshHit { t, prim });
        }
        best
    }

    /// Any hit within the ray's [tmin, tmax]: stops at the first one found.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluder(ray, None).is_some()
    }

    /// The first triangle found on the ray within [tmin, tmax], testing `hint` (the occluder
    /// of a coherent neighbour ray) before any traversal: neighbouring shadow rays mostly share
    /// their occluder.
    #[inline]
    pub fn occluder(&self, ray: &Ray, hint: Option<u32>) -> Option<u32> {
        if let Some(h) = hint.filter(|&h| (h as usize) < self.rt.len()) {
            if self.rt[h as usize].intersect(ray) <= ray.tmax {
                return Some(h);
            }
        }
        let mut found = None;
        self.bvh.any_hit(ray, |r, id| {
            if self.rt[id as usize].intersect(r) < r.tmax {
                found = Some(id);
                Visit::Stop
            } else {
                Visit::Continue
            }
        });
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    fn quad(z: f32) -> Vec<Triangle> {
        let (a, b, c, d) = (
            vec3a(-1.0, -1.0, z),
            vec3a(1.0, -1.0, z),
            vec3a(1.0, 1.0, z),
            vec3a(-1.0, 1.0, z),
        );
        vec![
            Triangle {
                v0: a,
                v1: b,
                v2: c,
            },
            Triangle {
                v0: a,
                v1: c,
                v2: d,
            },
        ]
    }

    #[test]
    fn closest_of_two_quads_and_any_hit() {
        let mut tris = quad(5.0);
        tris.extend(quad(3.0));
        let attrs = (0..4)
            .map(|i| TriAttr {
                material: i / 2,
                ..Default::default()
            })
            .collect();
        let mesh = TriangleMesh::build(tris, attrs, BvhBuildParams::medium_build()).unwrap();
        let ray = Ray::new(
            vec3a(0.1, 0.2, 0.0),
            vec3a(0.0, 0.0, 1.0),
            0.0,
            f32::INFINITY,
        );
        let hit = mesh.closest_hit(&ray).unwrap();
        assert!((hit.t - 3.0).abs() < 1e-6);
        assert_eq!(mesh.attr(hit.prim).material, 1);
        assert!(mesh.occluded(&ray));
        let short = Ray::new(vec3a(0.1, 0.2, 0.0), vec3a(0.0, 0.0, 1.0), 0.0, 2.5);
        assert!(!mesh.occluded(&short));
        assert!(mesh.closest_hit(&short).is_none());
        let miss = Ray::new(
            vec3a(5.0, 0.0, 0.0),
            vec3a(0.0, 0.0, 1.0),
            0.0,
            f32::INFINITY,
        );
        assert!(mesh.closest_hit(&miss).is_none());
    }

    #[test]
    fn empty_and_degenerate_give_none() {
        assert!(TriangleMesh::build(vec![], vec![], BvhBuildParams::medium_build()).is_none());
        let z = vec3a(0.0, 0.0, 0.0);
        let degenerate = vec![Triangle {
            v0: z,
            v1: z,
            v2: z,
        }];
        assert!(TriangleMesh::build(
            degenerate,
            vec![TriAttr::default()],
            BvhBuildParams::medium_build()
        )
        .is_none());
    }

    #[test]
    fn hints_give_the_answers_without_hints() {
        // A soup of random triangles, rays swept like an image row: every hinted query (the
        // previous ray's answer as hint, also a stale or out-of-range one) equals the plain one.
        let mut rng = unicalib_core::hash::Rng::for_index(7, 0, 0);
        let mut p = || {
            vec3a(
                rng.range(-5.0, 5.0) as f32,
                rng.range(-5.0, 5.0) as f32,
                rng.range(2.0, 12.0) as f32,
            )
        };
        let tris: Vec<Triangle> = (0..300)
            .map(|_| {
                let c = p();
                let (a, b) = (p() * 0.15, p() * 0.15);
                Triangle {
                    v0: c,
                    v1: c + a,
                    v2: c + b,
                }
            })
            .collect();
        let n = tris.len();
        let mesh = TriangleMesh::build(
            tris,
            vec![TriAttr::default(); n],
            BvhBuildParams::medium_build(),
        )
        .unwrap();
        let (mut hint, mut occ_hint, mut hits) = (Some(u32::MAX), None, 0);
        for row in 0..40 {
            for col in 0..80 {
                let d = vec3a(col as f32 / 40.0 - 1.0, row as f32 / 20.0 - 1.0, 1.0);
                let ray = Ray::new(vec3a(0.0, 0.0, -1.0), d, 0.0, 9.0 + (col % 5) as f32);
                let plain = mesh.closest_hit(&ray).map(|h| h.t);
                let hinted = mesh.closest_hit_hinted(&ray, hint);
                assert_eq!(plain, hinted.map(|h| h.t), "closest hit at ({row}, {col})");
                hits += plain.is_some() as u32;
                if let Some(h) = hinted {
                    hint = Some(h.prim);
                }
                let occluder = mesh.occluder(&ray, occ_hint);
                assert_eq!(mesh.occluded(&ray), occluder.is_some());
                if let Some(o) = occluder {
                    assert!(mesh.rt[o as usize].intersect(&ray) <= ray.tmax);
                    occ_hint = Some(o);
                }
            }
        }
        assert!(hits > 300, "the rays must hit the soup often ({hits})");
    }
}
