//! A triangle mesh with its own BVH. The BVH (obvhs builds it; [`Bvh8`] is the float-box
//! tree that rays walk) knows nothing of triangles beyond their boxes: intersection is a
//! closure. Triangles and their attributes are reordered once into the BVH's primitive order
//! so the closure indexes them directly.
//! Closest-hit and any-hit (occlusion) queries are kept apart: shadow rays stop at the first hit.
use super::bvh8::{Bvh8, Visit, PACKET};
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

/// A packet's rays component by component, for testing one triangle against all of them.
#[cfg_attr(
    not(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    )),
    allow(dead_code)
)]
struct PacketRays {
    origin: [[f32; PACKET]; 3],
    dir: [[f32; PACKET]; 3],
    tmin: [f32; PACKET],
}

impl PacketRays {
    #[inline(always)]
    fn of(rays: &[Ray; PACKET]) -> Self {
        PacketRays {
            origin: std::array::from_fn(|a| rays.map(|r| r.origin[a])),
            dir: std::array::from_fn(|a| rays.map(|r| r.direction[a])),
            tmin: rays.map(|r| r.tmin),
        }
    }
}

/// `tri.intersect` (obvhs' Möller-Trumbore) of each ray of a packet set in `active`, ray k's
/// range ending at `tmax[k]`: the same operations in the same order as the single-ray test
/// (glam's cross product fuses its second product where the target has FMA), so the same bits.
#[inline(always)]
fn intersect_packet(
    tri: &RtTriangle,
    rays: &[Ray; PACKET],
    soa: &PacketRays,
    active: u32,
    tmax: &[f32; PACKET],
) -> [f32; PACKET] {
    #[cfg(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    ))]
    {
        let _ = (rays, active);
        // SAFETY: the target has AVX2 and FMA (checked at compile time).
        unsafe { intersect_packet_avx2(tri, soa, tmax) }
    }
    #[cfg(not(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    )))]
    {
        let _ = soa;
        std::array::from_fn(|k| {
            if active & (1 << k) == 0 {
                return f32::INFINITY;
            }
            let mut ray = rays[k];
            ray.tmax = tmax[k];
            tri.intersect(&ray)
        })
    }
}

#[cfg(all(
    target_arch = "x86_64",
    target_feature = "avx2",
    target_feature = "fma"
))]
#[inline(always)]
unsafe fn intersect_packet_avx2(
    tri: &RtTriangle,
    rays: &PacketRays,
    tmax: &[f32; PACKET],
) -> [f32; PACKET] {
    use std::arch::x86_64::*;
    const { assert!(PACKET == 8) };
    let splat = |v: Vec3A| {
        [
            _mm256_set1_ps(v.x),
            _mm256_set1_ps(v.y),
            _mm256_set1_ps(v.z),
        ]
    };
    let load = |a: &[f32; PACKET]| _mm256_loadu_ps(a.as_ptr());
    let (v0, e1, e2, ng) = (splat(tri.v0), splat(tri.e1), splat(tri.e2), splat(tri.ng));
    let o = [
        load(&rays.origin[0]),
        load(&rays.origin[1]),
        load(&rays.origin[2]),
    ];
    let d = [load(&rays.dir[0]), load(&rays.dir[1]), load(&rays.dir[2])];
    // glam's dot: (x x' + y y') + z z', each product and sum rounded.
    let dot = |a: &[__m256; 3], b: &[__m256; 3]| {
        _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(a[0], b[0]), _mm256_mul_ps(a[1], b[1])),
            _mm256_mul_ps(a[2], b[2]),
        )
    };
    let c = [
        _mm256_sub_ps(v0[0], o[0]),
        _mm256_sub_ps(v0[1], o[1]),
        _mm256_sub_ps(v0[2], o[2]),
    ];
    // glam's d x c: (d.y c.z - c.y d.z, d.z c.x - c.z d.x, d.x c.y - c.x d.y), the first
    // product rounded, the second fused into the subtraction.
    let r = [
        _mm256_fnmadd_ps(c[1], d[2], _mm256_mul_ps(d[1], c[2])),
        _mm256_fnmadd_ps(c[2], d[0], _mm256_mul_ps(d[2], c[0])),
        _mm256_fnmadd_ps(c[0], d[1], _mm256_mul_ps(d[0], c[1])),
    ];
    let inv_det = _mm256_div_ps(_mm256_set1_ps(1.0), dot(&ng, &d));
    let u = _mm256_mul_ps(dot(&r, &e2), inv_det);
    let v = _mm256_mul_ps(dot(&r, &e1), inv_det);
    let w = _mm256_sub_ps(_mm256_sub_ps(_mm256_set1_ps(1.0), u), v);
    // A hit when u, v and w have their sign bits clear (-0.0 misses) and 1 / det is not 0.
    let signs = _mm256_or_ps(_mm256_or_ps(u, v), w);
    let inside = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
        _mm256_and_si256(_mm256_castps_si256(signs), _mm256_set1_epi32(i32::MIN)),
        _mm256_setzero_si256(),
    ));
    let nonzero = _mm256_cmp_ps::<_CMP_NEQ_UQ>(inv_det, _mm256_setzero_ps());
    let t = _mm256_mul_ps(dot(&ng, &c), inv_det);
    let in_range = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_GE_OQ>(t, load(&rays.tmin)),
        _mm256_cmp_ps::<_CMP_LE_OQ>(t, load(tmax)),
    );
    let hit = _mm256_and_ps(_mm256_and_ps(inside, nonzero), in_range);
    let out = _mm256_blendv_ps(_mm256_set1_ps(f32::INFINITY), t, hit);
    let mut ts = [0f32; PACKET];
    _mm256_storeu_ps(ts.as_mut_ptr(), out);
    ts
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
    /// traversal only looks no farther than that hit, which culls most of the tree. The
    /// answer is the one without a hint: of triangles at exactly the same distance the one
    /// with the lowest index wins, whichever is found first.
    #[inline]
    pub fn closest_hit_hinted(&self, ray: &Ray, hint: Option<u32>) -> Option<MeshHit> {
        self.bvh
            .closest_hit_from(ray, self.hinted_start(ray, hint), |r, id| {
                self.rt[id as usize].intersect(r)
            })
            .map(|(t, prim)| MeshHit { t, prim })
    }

    /// The hint's hit, when the ray meets it within its range.
    #[inline(always)]
    fn hinted_start(&self, ray: &Ray, hint: Option<u32>) -> Option<(f32, u32)> {
        let h = hint.filter(|&h| (h as usize) < self.rt.len())?;
        let t = self.rt[h as usize].intersect(ray);
        (t < ray.tmax).then_some((t, h))
    }

    /// [`TriangleMesh::closest_hit_hinted`] of the rays of a packet whose bits are set in
    /// `lanes`, ray k with hint k (see [`Bvh8::closest_hit_packet`]); the same answers.
    #[inline]
    pub fn closest_hit_packet(
        &self,
        rays: &[Ray; PACKET],
        lanes: u32,
        hints: &[Option<u32>; PACKET],
    ) -> [Option<MeshHit>; PACKET] {
        let start = std::array::from_fn(|k| {
            if lanes & (1 << k) != 0 {
                self.hinted_start(&rays[k], hints[k])
            } else {
                None
            }
        });
        let soa = PacketRays::of(rays);
        self.bvh
            .closest_hit_packet(rays, lanes, &start, |prim, active, tmax| {
                intersect_packet(&self.rt[prim as usize], rays, &soa, active, tmax)
            })
            .map(|f| f.map(|(t, prim)| MeshHit { t, prim }))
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
    fn a_packets_triangle_test_is_the_single_rays_bit_for_bit() {
        // Rays aimed at random points, at points on the edges and at the vertices of random
        // triangles (where rounding decides inside or out) from random origins, with ranges
        // that end before, at and after the hit.
        let mut rng = unicalib_core::hash::Rng::for_index(8, 0, 0);
        let mut r = |lo: f64, hi: f64| rng.range(lo, hi) as f32;
        let (mut hits, mut edge_hits) = (0, 0);
        for case in 0..4000 {
            let v0 = vec3a(r(-50.0, 50.0), r(-50.0, 50.0), r(-3.0, 3.0));
            let tri = RtTriangle::new(
                v0,
                v0 + vec3a(r(-2.0, 2.0), r(-2.0, 2.0), r(-1.0, 1.0)),
                v0 + vec3a(r(-2.0, 2.0), r(-2.0, 2.0), r(-1.0, 1.0)),
            );
            let (a, b, c) = (tri.v0, tri.v0 - tri.e1, tri.v0 + tri.e2);
            let rays: [Ray; PACKET] = std::array::from_fn(|k| {
                let w = r(0.0, 1.0);
                let target = match k % 4 {
                    0 => a + (b - a) * w,
                    1 => b + (c - b) * w,
                    2 => [a, b, c][case % 3],
                    _ => a + (b - a) * w * 0.5 + (c - a) * r(0.0, 0.5),
                };
                let o = vec3a(r(-60.0, 60.0), r(-60.0, 60.0), r(-10.0, 10.0));
                Ray::new(o, (target - o).normalize(), 0.0, 1e3)
            });
            let tmax: [f32; PACKET] = std::array::from_fn(|k| {
                let t = tri.intersect(&rays[k]);
                match k % 3 {
                    0 => 1e3,
                    1 if t.is_finite() => t,
                    _ if t.is_finite() => t * 0.999_999,
                    _ => 1e3,
                }
            });
            let got = intersect_packet(&tri, &rays, &PacketRays::of(&rays), 0xff, &tmax);
            for k in 0..PACKET {
                let mut ray = rays[k];
                ray.tmax = tmax[k];
                let want = tri.intersect(&ray);
                assert_eq!(got[k].to_bits(), want.to_bits(), "case {case}, lane {k}");
                hits += want.is_finite() as u32;
                edge_hits += (want.is_finite() && k % 4 != 3) as u32;
            }
        }
        assert!(
            hits > 10_000 && edge_hits > 4000,
            "{hits} hits, {edge_hits} on edges"
        );
    }

    #[test]
    fn hints_give_the_answers_without_hints() {
        // A soup of random triangles, rays swept like an image row: every hinted query (the
        // previous ray's answer as hint, also a stale or out-of-range one) and every packet
        // equals the plain query.
        let mut rng = unicalib_core::hash::Rng::for_index(7, 0, 0);
        let mut p = || {
            vec3a(
                rng.range(-5.0, 5.0) as f32,
                rng.range(-5.0, 5.0) as f32,
                rng.range(2.0, 12.0) as f32,
            )
        };
        let mut tris: Vec<Triangle> = (0..300)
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
        // Coplanar copies: hits at exactly the same distance, which the lowest index wins.
        let copies: Vec<Triangle> = tris.iter().step_by(4).copied().collect();
        tris.extend(copies);
        let n = tris.len();
        let mesh = TriangleMesh::build(
            tris,
            vec![TriAttr::default(); n],
            BvhBuildParams::medium_build(),
        )
        .unwrap();
        let (mut hint, mut occ_hint, mut hits) = (Some(u32::MAX), None, 0);
        let key = |h: Option<MeshHit>| h.map(|h| (h.t, h.prim));
        let ray_at = |row: usize, col: usize| {
            let d = vec3a(col as f32 / 40.0 - 1.0, row as f32 / 20.0 - 1.0, 1.0);
            Ray::new(vec3a(0.0, 0.0, -1.0), d, 0.0, 9.0 + (col % 5) as f32)
        };
        for row in 0..40 {
            // The row in packets (the last one partial), each lane hinted by its lane of the
            // packet before: the answers of the single-ray query, bit for bit.
            let mut hints = [None; PACKET];
            for first in (0..83).step_by(PACKET) {
                let lanes = PACKET.min(83 - first);
                let rays = std::array::from_fn(|k| ray_at(row, first + k.min(lanes - 1)));
                let got = mesh.closest_hit_packet(&rays, (1 << lanes) - 1, &hints);
                for k in 0..PACKET {
                    let expected = if k < lanes {
                        key(mesh.closest_hit(&rays[k]))
                    } else {
                        None
                    };
                    assert_eq!(
                        key(got[k]),
                        expected,
                        "packet at ({row}, {}), lane {k}",
                        first
                    );
                    hints[k] = got[k].map(|h| h.prim);
                }
            }
            for col in 0..80 {
                let ray = ray_at(row, col);
                let plain = key(mesh.closest_hit(&ray));
                let hinted = mesh.closest_hit_hinted(&ray, hint);
                assert_eq!(plain, key(hinted), "closest hit at ({row}, {col})");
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
