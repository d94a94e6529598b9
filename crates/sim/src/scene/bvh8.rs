//! An 8-wide BVH with exact `f32` child boxes, walked nearest child first: the tree a mesh's
//! rays traverse.
//!
//! obvhs builds the tree (PLOC, spatial splits, reinsertion, and its SAH-optimal collapse of
//! the binary tree into 8-wide nodes) and we keep its topology and primitive order. Its
//! compressed wide BVH is made for GPUs: child boxes quantised to 8 bits (looser than the
//! triangles inside, so more nodes and triangles are tested) and children visited in an order
//! fixed by the ray's octant. On a CPU it pays to store the boxes as floats, laid out so one
//! node's eight slab tests are a few 8-lane AVX instructions (a lane-by-lane version serves
//! targets without AVX and checks the vector one), and to visit hit children by their entry
//! distance, so a closest-hit query finds its hit early and culls the rest (as Embree does).
//!
//! Coherent rays (an image row's pixels, a LiDAR ring's neighbouring columns) are walked
//! as packets of [`PACKET`]: the walk down a tree of a million triangles is a chain of
//! dependent node fetches and branches, and a packet shares one chain among rays that mostly
//! take the same path, testing each node for each of its rays (1.2-1.3x the rays per second
//! on the terrain of `tools/make_terrain.py`, `docs/benchmarks.md`).
//!
//! Like obvhs' trees this one knows nothing of primitives: queries take the intersection as a
//! closure of (ray with the current `tmax`, primitive index), or for a packet (primitive,
//! lanes, their `tmax`). The slab test is pbrt's robust one and boxes are padded by 0.1 mm,
//! so rounding never culls a triangle that the ray hits: a query finds what a loop over all
//! the triangles finds, and of hits at exactly the same distance (coplanar decals) the lowest
//! primitive index, whatever the order of the walk, the hint or the packet.
use obvhs::{aabb::Aabb, cwbvh::CwBvh, ray::Ray};

/// The most rays [`Bvh8::closest_hit_packet`] walks together.
pub const PACKET: usize = 8;

/// An unused child slot. Its box is empty (min +inf, max -inf), so the slab test never passes.
const EMPTY: u32 = u32::MAX;
/// Set on a child that is a leaf: bits 0..29 its first primitive, bits 29..31 the count.
const LEAF: u32 = 1 << 31;
const LEAF_COUNT_SHIFT: u32 = 29;
const LEAF_FIRST_MASK: u32 = (1 << LEAF_COUNT_SHIFT) - 1;

/// Entries kept on the stack before it spills to the heap: 7 per level of a tree 18 deep.
const INLINE_STACK: usize = 128;

/// One node: the boxes of up to eight children, one array per plane so that a slab test runs
/// on all eight at once.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct Node8 {
    /// `planes[2 * axis]` the children's low planes along that axis, `planes[2 * axis + 1]`
    /// their high planes.
    planes: [[f32; 8]; 6],
    /// Internal node index, `LEAF | count << 29 | first`, or `EMPTY`.
    child: [u32; 8],
}

impl Node8 {
    const EMPTY: Node8 = Node8 {
        planes: [
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
        ],
        child: [EMPTY; 8],
    };
}

/// 1 + 2 gamma(3) (pbrt's robust slab test): each computed slab distance `(b - o) * inv` is
/// within a relative gamma(3) of the exact one, even when `b - o` cancels, because a float
/// subtraction is correctly rounded. Widening the far side by this factor makes the test
/// conservative.
const ROBUST: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// The per-ray constants of the slab test: the near plane of each axis is the box's low plane
/// when the ray goes up that axis and its high plane otherwise.
struct RaySlabs {
    org: [f32; 3],
    inv: [f32; 3],
    /// Plane indices (into `Node8::planes`) of the near and far side of each axis.
    near: [usize; 3],
    far: [usize; 3],
    tmin: f32,
}

impl RaySlabs {
    #[inline(always)]
    fn new(ray: &Ray) -> Self {
        let inv = ray.inv_direction.to_array();
        let neg = |a: usize| (inv[a] < 0.0) as usize;
        RaySlabs {
            org: ray.origin.to_array(),
            inv,
            near: [neg(0), 2 + neg(1), 4 + neg(2)],
            far: [1 - neg(0), 3 - neg(1), 5 - neg(2)],
            tmin: ray.tmin,
        }
    }

    /// Entry distances of the eight children and the mask of those the ray meets within
    /// [tmin, tmax]. Empty slots (planes +inf / -inf) enter at +inf and leave at -inf.
    #[inline(always)]
    fn test(&self, node: &Node8, tmax: f32) -> ([f32; 8], u32) {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
        {
            // SAFETY: the target has AVX (checked at compile time).
            unsafe { self.test_avx(node, tmax) }
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
        {
            self.test_portable(node, tmax)
        }
    }

    /// [`RaySlabs::test`] that lowers `near[c]` to this ray's entry distance of each child
    /// it meets, and returns the mask of those.
    #[inline(always)]
    fn test_merge(&self, node: &Node8, tmax: f32, near: &mut [f32; 8]) -> u32 {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
        {
            // SAFETY: the target has AVX (checked at compile time).
            unsafe {
                use std::arch::x86_64::*;
                let (tnear, hit) = self.test_avx_vec(node, tmax);
                let inf = _mm256_set1_ps(f32::INFINITY);
                let n = _mm256_loadu_ps(near.as_ptr());
                let n = _mm256_min_ps(n, _mm256_blendv_ps(inf, tnear, hit));
                _mm256_storeu_ps(near.as_mut_ptr(), n);
                _mm256_movemask_ps(hit) as u32
            }
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
        {
            let (tnear, hit) = self.test_portable(node, tmax);
            for c in 0..8 {
                if hit & (1 << c) != 0 {
                    near[c] = near[c].min(tnear[c]);
                }
            }
            hit
        }
    }

    /// The same test one lane at a time; the reference for the vector one.
    #[allow(dead_code)]
    #[inline(always)]
    fn test_portable(&self, node: &Node8, tmax: f32) -> ([f32; 8], u32) {
        let mut tnear = [self.tmin; 8];
        let mut tfar = [tmax; 8];
        for axis in 0..3 {
            let (near, far) = (&node.planes[self.near[axis]], &node.planes[self.far[axis]]);
            let (inv, o) = (self.inv[axis], self.org[axis]);
            for c in 0..8 {
                tnear[c] = tnear[c].max((near[c] - o) * inv);
                tfar[c] = tfar[c].min((far[c] - o) * inv);
            }
        }
        let mut mask = 0u32;
        for c in 0..8 {
            mask |= ((tnear[c] <= tfar[c] * ROBUST) as u32) << c;
        }
        (tnear, mask)
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    #[inline(always)]
    unsafe fn test_avx(&self, node: &Node8, tmax: f32) -> ([f32; 8], u32) {
        use std::arch::x86_64::*;
        let (tnear, hit) = self.test_avx_vec(node, tmax);
        let mut out = [0f32; 8];
        _mm256_storeu_ps(out.as_mut_ptr(), tnear);
        (out, _mm256_movemask_ps(hit) as u32)
    }

    /// Entry distances and the hit lanes (all bits set) as vectors.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    #[inline(always)]
    unsafe fn test_avx_vec(
        &self,
        node: &Node8,
        tmax: f32,
    ) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
        use std::arch::x86_64::*;
        let mut tnear = _mm256_set1_ps(self.tmin);
        let mut tfar = _mm256_set1_ps(tmax);
        for axis in 0..3 {
            let o = _mm256_set1_ps(self.org[axis]);
            let inv = _mm256_set1_ps(self.inv[axis]);
            // Node8 is 32-byte aligned and each plane array is 32 bytes.
            let near = _mm256_load_ps(node.planes[self.near[axis]].as_ptr());
            let far = _mm256_load_ps(node.planes[self.far[axis]].as_ptr());
            tnear = _mm256_max_ps(tnear, _mm256_mul_ps(_mm256_sub_ps(near, o), inv));
            tfar = _mm256_min_ps(tfar, _mm256_mul_ps(_mm256_sub_ps(far, o), inv));
        }
        let hit = _mm256_cmp_ps::<_CMP_LE_OQ>(tnear, _mm256_mul_ps(tfar, _mm256_set1_ps(ROBUST)));
        (tnear, hit)
    }
}

/// A stack of (child, entry distance) that lives on the call's stack until it is deep.
/// Uninitialised until pushed: zeroing 1 KiB per ray would cost more than a short query
/// (with `len` beside the array, LLVM merges the two into one memset).
#[repr(C)]
struct TraversalStack<E = (u32, f32)> {
    len: usize,
    spill: Vec<E>,
    inline: std::mem::MaybeUninit<[E; INLINE_STACK]>,
}

impl<E: Copy> TraversalStack<E> {
    #[inline(always)]
    fn new() -> Self {
        TraversalStack {
            len: 0,
            spill: Vec::new(),
            inline: std::mem::MaybeUninit::uninit(),
        }
    }
    #[inline(always)]
    fn push(&mut self, e: E) {
        if self.len < INLINE_STACK {
            // SAFETY: len < INLINE_STACK, inside the array.
            unsafe { (self.inline.as_mut_ptr() as *mut E).add(self.len).write(e) };
            self.len += 1;
        } else {
            self.spill.push(e);
        }
    }
    #[inline(always)]
    fn pop(&mut self) -> Option<E> {
        if let Some(e) = self.spill.pop() {
            return Some(e);
        }
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: entries below `len` were written by `push`.
        Some(unsafe { (self.inline.as_ptr() as *const E).add(self.len).read() })
    }
}

/// The wide tree of one mesh.
#[derive(Clone, Debug)]
pub struct Bvh8 {
    nodes: Vec<Node8>,
}

/// What a closure said of one primitive during any-hit traversal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visit {
    Continue,
    Stop,
}

impl Bvh8 {
    /// The tree of obvhs' compressed wide BVH, with float boxes fitted to the primitives.
    /// `prim_bounds(i)` gives the box of primitive `i` in the CwBvh's primitive order (the
    /// index a query hands its closure). Returns `None` for an empty tree.
    pub fn from_cwbvh(cw: &CwBvh, prim_bounds: impl Fn(u32) -> Aabb) -> Option<Self> {
        if cw.nodes.is_empty() {
            return None;
        }
        // Padding that covers the triangle test's rounding (a hit a few ulps outside its
        // triangle) for rays from anywhere near the scene: 0.1 mm plus 1 ppm of its extent.
        let mut extent = 0.0f32;
        for i in 0..cw.primitive_indices.len() as u32 {
            let b = prim_bounds(i);
            let (lo, hi) = (b.min.to_array(), b.max.to_array());
            for a in 0..3 {
                extent = extent.max(lo[a].abs()).max(hi[a].abs());
            }
        }
        let pad = 1e-4 + extent * 1e-6;
        let mut nodes = vec![Node8::EMPTY];
        convert(cw, 0, 0, &prim_bounds, pad, &mut nodes);
        Some(Bvh8 { nodes })
    }

    /// Tests inner node `index`'s children and returns the nearest one the ray meets,
    /// pushing the others.
    #[inline(always)]
    fn descend(
        &self,
        slabs: &RaySlabs,
        index: u32,
        tmax: f32,
        stack: &mut TraversalStack,
    ) -> Option<u32> {
        let node = &self.nodes[index as usize];
        let (tnear, mask) = slabs.test(node, tmax);
        push_nearest_last(node, &tnear, mask, stack)
    }

    /// Closest hit: `intersect(ray, prim)` returns the hit distance within the ray's
    /// [tmin, tmax] or infinity. Returns the nearest (t, prim) with t < `ray.tmax`.
    #[inline]
    pub fn closest_hit(
        &self,
        ray: &Ray,
        intersect: impl FnMut(&Ray, u32) -> f32,
    ) -> Option<(f32, u32)> {
        self.closest_hit_from(ray, None, intersect)
    }

    /// [`Bvh8::closest_hit`] given a hit already known (`start`, within the ray's range):
    /// only what lies no farther is searched. Of hits at exactly the same distance the lowest
    /// primitive index wins, so the answer does not depend on the order of the walk, the
    /// start, or the packet a ray is cast in.
    #[inline]
    pub fn closest_hit_from(
        &self,
        ray: &Ray,
        start: Option<(f32, u32)>,
        mut intersect: impl FnMut(&Ray, u32) -> f32,
    ) -> Option<(f32, u32)> {
        let slabs = RaySlabs::new(ray);
        let mut bounded = *ray;
        let mut best = start;
        if let Some((t, _)) = start {
            bounded.tmax = t;
        }
        let mut stack = TraversalStack::new();
        let mut current = 0u32;
        loop {
            if current & LEAF != 0 {
                let (first, count) = leaf_range(current);
                for prim in first..first + count {
                    let t = intersect(&bounded, prim);
                    if nearer(t, prim, bounded.tmax, best) {
                        bounded.tmax = t;
                        best = Some((t, prim));
                    }
                }
            } else if let Some(next) = self.descend(&slabs, current, bounded.tmax, &mut stack) {
                current = next;
                continue;
            }
            // Pop the nearest child still in front of the closest hit so far.
            loop {
                match stack.pop() {
                    None => return best,
                    Some((c, t)) if t <= bounded.tmax * ROBUST => {
                        current = c;
                        break;
                    }
                    Some(_) => {}
                }
            }
        }
    }

    /// Closest hits of a packet of coherent rays (neighbours in an image row or a LiDAR
    /// ring), those of `rays` whose bits are set in `lanes`, walked together, each from its
    /// `start` as in [`Bvh8::closest_hit_from`]: each node is fetched once for
    /// the rays that reach it and tested for each of them, and a child is entered with the
    /// rays whose own test it passed (so a node's fetch and the branches on its result are
    /// shared where rays agree, which they mostly do near the root). Each ray's answer (slot
    /// k for `rays[k]`) is the one it gets alone (ties go to the lowest index, as
    /// there); the other slots are `None`. `intersect(prim, active, tmax)` gives the hit
    /// distance of primitive `prim` for each lane set in `active` (ray k's range ending at
    /// `tmax[k]`), infinity for a miss; the other lanes are not read.
    #[inline(always)]
    pub fn closest_hit_packet(
        &self,
        rays: &[Ray; PACKET],
        lanes: u32,
        start: &[Option<(f32, u32)>; PACKET],
        mut intersect: impl FnMut(u32, u32, &[f32; PACKET]) -> [f32; PACKET],
    ) -> [Option<(f32, u32)>; PACKET] {
        debug_assert!(lanes < 1 << PACKET, "a lane mask of {PACKET} bits");
        let slabs: [RaySlabs; PACKET] = std::array::from_fn(|r| RaySlabs::new(&rays[r]));
        let mut tmax: [f32; PACKET] = std::array::from_fn(|r| rays[r].tmax);
        let mut best = [None; PACKET];
        for k in 0..PACKET {
            if let Some((t, _)) = start[k].filter(|_| lanes & (1 << k) != 0) {
                tmax[k] = t;
                best[k] = start[k];
            }
        }
        if lanes == 0 {
            return best;
        }
        let mut stack: TraversalStack<(u32, u32, f32)> = TraversalStack::new();
        let (mut current, mut active) = (0u32, lanes);
        loop {
            if current & LEAF != 0 {
                let (first, count) = leaf_range(current);
                for prim in first..first + count {
                    let t = intersect(prim, active, &tmax);
                    let mut m = active;
                    while m != 0 {
                        let r = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if nearer(t[r], prim, tmax[r], best[r]) {
                            tmax[r] = t[r];
                            best[r] = Some((t[r], prim));
                        }
                    }
                }
            } else {
                let node = &self.nodes[current as usize];
                // Byte r of `by_ray`: the children ray r meets; `any`: those some ray meets;
                // `near`: each child's nearest entry among its rays.
                let (mut by_ray, mut any) = (0u64, 0u32);
                let mut near = [f32::INFINITY; 8];
                let mut m = active;
                while m != 0 {
                    let r = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let hit = slabs[r].test_merge(node, tmax[r], &mut near);
                    by_ray |= (hit as u64) << (8 * r);
                    any |= hit;
                }
                // Byte c: the rays that meet child c.
                let by_child = transpose_bits8x8(by_ray);
                if any != 0 {
                    // Nearest child next, the others pushed farthest first.
                    let mut hits = [(0u32, 0u32, 0f32); 8];
                    let mut n = 0;
                    while any != 0 {
                        let c = any.trailing_zeros() as usize;
                        any &= any - 1;
                        let e = (
                            node.child[c],
                            ((by_child >> (8 * c)) & 0xff) as u32,
                            near[c],
                        );
                        insert_farthest_first(&mut hits, n, e, |e| e.2);
                        n += 1;
                    }
                    for &e in &hits[..n - 1] {
                        stack.push(e);
                    }
                    (current, active) = (hits[n - 1].0, hits[n - 1].1);
                    continue;
                }
            }
            // Pop the next child that is still in front of the closest hit of one of its rays.
            loop {
                let Some((c, rays_in, t)) = stack.pop() else {
                    return best;
                };
                let mut keep = 0u32;
                let mut m = rays_in;
                while m != 0 {
                    let r = m.trailing_zeros() as usize;
                    m &= m - 1;
                    keep |= ((t <= tmax[r] * ROBUST) as u32) << r;
                }
                if keep != 0 {
                    (current, active) = (c, keep);
                    break;
                }
            }
        }
    }

    /// Any-hit: visits primitives whose boxes the ray meets, nearest child first, until the
    /// closure says `Stop`.
    #[inline]
    pub fn any_hit(&self, ray: &Ray, mut visit: impl FnMut(&Ray, u32) -> Visit) {
        let slabs = RaySlabs::new(ray);
        let mut stack = TraversalStack::new();
        let mut current = 0u32;
        loop {
            if current & LEAF != 0 {
                let (first, count) = leaf_range(current);
                for prim in first..first + count {
                    if visit(ray, prim) == Visit::Stop {
                        return;
                    }
                }
            } else if let Some(next) = self.descend(&slabs, current, ray.tmax, &mut stack) {
                current = next;
                continue;
            }
            match stack.pop() {
                None => return,
                Some((c, _)) => current = c,
            }
        }
    }
}

/// Whether a hit of `prim` at `t` (within the ray's range up to `tmax`) replaces `best`
/// (whose distance is `tmax`, when there is one): nearer, or as near with a lower index.
#[inline(always)]
fn nearer(t: f32, prim: u32, tmax: f32, best: Option<(f32, u32)>) -> bool {
    t < tmax || (t == tmax && best.is_some_and(|(_, b)| prim < b))
}

/// Transposes an 8 x 8 bit matrix stored row by row (bit 8 i + j is row i, column j).
#[inline(always)]
fn transpose_bits8x8(mut x: u64) -> u64 {
    let t = (x ^ (x >> 7)) & 0x00AA_00AA_00AA_00AA;
    x ^= t ^ (t << 7);
    let t = (x ^ (x >> 14)) & 0x0000_CCCC_0000_CCCC;
    x ^= t ^ (t << 14);
    let t = (x ^ (x >> 28)) & 0x0000_0000_F0F0_F0F0;
    x ^ t ^ (t << 28)
}

#[inline(always)]
fn leaf_range(child: u32) -> (u32, u32) {
    (child & LEAF_FIRST_MASK, (child & !LEAF) >> LEAF_COUNT_SHIFT)
}

/// Inserts `e` into `hits[..n]`, which is in descending order of `dist` (insertion sort: at
/// most eight entries).
#[inline(always)]
fn insert_farthest_first<E: Copy>(hits: &mut [E; 8], n: usize, e: E, dist: impl Fn(&E) -> f32) {
    let mut j = n;
    while j > 0 && dist(&hits[j - 1]) < dist(&e) {
        hits[j] = hits[j - 1];
        j -= 1;
    }
    hits[j] = e;
}

/// Pushes the hit children but the nearest, farthest first, and returns the nearest.
#[inline(always)]
fn push_nearest_last(
    node: &Node8,
    tnear: &[f32; 8],
    mut mask: u32,
    stack: &mut TraversalStack,
) -> Option<u32> {
    match mask.count_ones() {
        0 => None,
        1 => Some(node.child[mask.trailing_zeros() as usize]),
        _ => {
            // Insertion sort by distance, descending: at most eight entries.
            let mut hits = [(0u32, 0f32); 8];
            let mut n = 0;
            while mask != 0 {
                let c = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let e = (node.child[c], tnear[c]);
                insert_farthest_first(&mut hits, n, e, |e| e.1);
                n += 1;
            }
            for &e in &hits[..n - 1] {
                stack.push(e);
            }
            Some(hits[n - 1].0)
        }
    }
}

/// A child's box as obvhs stores it: planes at `p + 2^(e - 127) * q` for 8-bit q.
fn quantised_child_box(node: &obvhs::cwbvh::node::CwBvhNode, slot: usize) -> ([f32; 3], [f32; 3]) {
    let p = node.p.to_array();
    let scale = |a: usize| f32::from_bits((node.e[a] as u32) << 23);
    let q = [
        (node.child_min_x[slot], node.child_max_x[slot]),
        (node.child_min_y[slot], node.child_max_y[slot]),
        (node.child_min_z[slot], node.child_max_z[slot]),
    ];
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for a in 0..3 {
        lo[a] = p[a] + scale(a) * q[a].0 as f32;
        hi[a] = p[a] + scale(a) * q[a].1 as f32;
    }
    (lo, hi)
}

/// Converts CwBvh node `cw_index` into `nodes[out]` (already allocated) and its subtree.
/// Returns the node's box.
fn convert(
    cw: &CwBvh,
    cw_index: usize,
    out: usize,
    prim_bounds: &impl Fn(u32) -> Aabb,
    pad: f32,
    nodes: &mut Vec<Node8>,
) -> ([f32; 3], [f32; 3]) {
    let src = cw.nodes[cw_index];
    let mut node = Node8::EMPTY;
    let mut internal_rank = 0;
    let mut node_box = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for slot in 0..8 {
        let meta = src.child_meta[slot];
        if meta == 0 {
            continue;
        }
        let (child, (lo, hi)) = if src.imask & (1 << slot) != 0 {
            // Internal children are stored in slot order from child_base_idx.
            let cw_child = (src.child_base_idx + internal_rank) as usize;
            internal_rank += 1;
            let idx = nodes.len();
            nodes.push(Node8::EMPTY);
            (
                idx as u32,
                convert(cw, cw_child, idx, prim_bounds, pad, nodes),
            )
        } else {
            // Leaf: low 5 bits the offset from primitive_base_idx, high 3 bits the count in
            // unary.
            let first = src.primitive_base_idx + (meta & 0b1_1111) as u32;
            let count = (meta >> 5).count_ones();
            let mut b = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for p in first..first + count {
                let pb = prim_bounds(p);
                let (lo, hi) = (pb.min.to_array(), pb.max.to_array());
                for a in 0..3 {
                    b.0[a] = b.0[a].min(lo[a]);
                    b.1[a] = b.1[a].max(hi[a]);
                }
            }
            // With spatial splits a leaf holds only a piece of its triangles: clip to obvhs'
            // box of the leaf (quantised outwards, so it still contains that piece).
            let (qlo, qhi) = quantised_child_box(&src, slot);
            for a in 0..3 {
                b.0[a] = b.0[a].max(qlo[a]);
                b.1[a] = b.1[a].min(qhi[a]);
            }
            debug_assert!(first <= LEAF_FIRST_MASK && count <= 3);
            (LEAF | count << LEAF_COUNT_SHIFT | first, b)
        };
        node.child[slot] = child;
        for a in 0..3 {
            node.planes[2 * a][slot] = lo[a] - pad;
            node.planes[2 * a + 1][slot] = hi[a] + pad;
            node_box.0[a] = node_box.0[a].min(lo[a]);
            node_box.1[a] = node_box.1[a].max(hi[a]);
        }
    }
    nodes[out] = node;
    node_box
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{vec3a, Vec3A};
    use obvhs::{
        cwbvh::builder::build_cwbvh_from_tris, rt_triangle::RtTriangle, triangle::Triangle,
        BvhBuildParams,
    };
    use unicalib_core::hash::Rng;

    /// The tree and the triangles in its primitive order.
    fn build(tris: &[Triangle], params: BvhBuildParams) -> (Bvh8, Vec<RtTriangle>) {
        let cw = build_cwbvh_from_tris(tris, params, &mut Default::default());
        let ordered: Vec<Triangle> = cw
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let bvh = Bvh8::from_cwbvh(&cw, |i| ordered[i as usize].aabb()).unwrap();
        (bvh, ordered.iter().map(RtTriangle::from).collect())
    }

    /// A packet's triangle test one lane at a time.
    fn lane_by_lane(
        rt: &[RtTriangle],
        rays: &[Ray; PACKET],
        prim: u32,
        active: u32,
        tmax: &[f32; PACKET],
    ) -> [f32; PACKET] {
        std::array::from_fn(|k| {
            if active & (1 << k) == 0 {
                return f32::NAN; // never read
            }
            let mut ray = rays[k];
            ray.tmax = tmax[k];
            rt[prim as usize].intersect(&ray)
        })
    }

    /// The nearest hit with t < tmax, the lowest index among equally near ones.
    fn brute_force(rt: &[RtTriangle], ray: &Ray) -> Option<(f32, u32)> {
        let mut best: Option<(f32, u32)> = None;
        for (i, tri) in rt.iter().enumerate() {
            let t = tri.intersect(ray);
            if t < ray.tmax && best.is_none_or(|(b, _)| t < b) {
                best = Some((t, i as u32));
            }
        }
        best
    }

    /// A street-like world: a tessellated ground at z = 0, boxes on it, and a soup of small
    /// random triangles above, in coordinates up to 300 m (ulps of a few tens of micrometres).
    fn world(rng: &mut Rng) -> Vec<Triangle> {
        use crate::scene::generate::builder::MeshBuilder;
        use glam::{Vec2, Vec3};
        let mut b = MeshBuilder::default();
        b.ground(
            Vec2::new(-150.0, -30.0),
            Vec2::new(150.0, 30.0),
            0.0,
            1.0,
            30,
            6,
        );
        for k in 0..40 {
            let y = if k % 2 == 0 { 13.5 } else { -16.5 };
            let bottom = Vec3::new(k as f32 * 7.0 - 138.0, y, 0.0);
            b.box_(bottom, Vec3::new(4.0, 3.0, 3.0), 0.1 * k as f32, 1.0, false);
        }
        let mut tris = b.to_mesh_data(0).tris;
        // Coplanar copies (road markings, decals): a ray meets both at exactly the same t.
        let copies: Vec<Triangle> = tris.iter().step_by(3).copied().collect();
        tris.extend(copies);
        for _ in 0..400 {
            let c = vec3a(
                rng.range(-150.0, 150.0) as f32,
                rng.range(-30.0, 30.0) as f32,
                rng.range(0.0, 8.0) as f32,
            );
            let e = |rng: &mut Rng| {
                vec3a(
                    rng.range(-1.0, 1.0) as f32,
                    rng.range(-1.0, 1.0) as f32,
                    rng.range(-1.0, 1.0) as f32,
                )
            };
            let (a, b) = (e(rng), e(rng));
            tris.push(Triangle {
                v0: c,
                v1: c + a,
                v2: c + b,
            });
        }
        tris
    }

    /// Closest hits alone, from a start, and in packets, and any hits, against a loop over
    /// all the triangles.
    #[test]
    fn closest_and_any_hit_equal_brute_force() {
        let mut rng = Rng::for_index(11, 0, 0);
        let tris = world(&mut rng);
        for params in [BvhBuildParams::medium_build(), BvhBuildParams::slow_build()] {
            let (bvh, rt) = build(&tris, params);
            let (mut hits, mut ties) = (0, 0);
            let mut rays = Vec::new();
            for k in 0..6000 {
                // Sensor-like origins, far origins, and directions with zero components
                // (axis-parallel rays skim the ground and the facades).
                let o = match k % 3 {
                    0 => vec3a(rng.range(-100.0, 100.0) as f32, 0.0, 1.7),
                    1 => vec3a(
                        rng.range(-400.0, 400.0) as f32,
                        rng.range(-300.0, 300.0) as f32,
                        rng.range(0.0, 50.0) as f32,
                    ),
                    _ => vec3a(
                        rng.range(-140.0, 140.0) as f32,
                        3.0 * rng.uniform() as f32,
                        0.0,
                    ),
                };
                let mut d = vec3a(
                    rng.range(-1.0, 1.0) as f32,
                    rng.range(-1.0, 1.0) as f32,
                    rng.range(-0.6, 0.2) as f32,
                );
                if k % 7 == 0 {
                    d.z = 0.0;
                }
                if k % 11 == 0 {
                    d.y = 0.0;
                }
                let tmax = if k % 5 == 0 { 30.0 } else { 1000.0 };
                let ray = Ray::new(o, d.normalize(), 0.0, tmax);
                let expected = brute_force(&rt, &ray);
                let got = bvh.closest_hit(&ray, |r, i| rt[i as usize].intersect(r));
                assert_eq!(got, expected, "ray {k}: {ray:?}");
                if let Some((t, _)) = got {
                    hits += 1;
                    // Started from any hit no nearer than the answer: the same answer.
                    let other = (0..rt.len() as u32)
                        .find(|&i| rt[i as usize].intersect(&ray) < ray.tmax)
                        .unwrap();
                    let start = Some((rt[other as usize].intersect(&ray), other));
                    let from =
                        bvh.closest_hit_from(&ray, start, |r, i| rt[i as usize].intersect(r));
                    assert_eq!(from, expected, "ray {k} started from {start:?}");
                    ties += (rt[got.unwrap().1 as usize].intersect(&ray) == t
                        && rt.iter().filter(|tri| tri.intersect(&ray) == t).count() > 1)
                        as usize;
                }
                let mut any = false;
                bvh.any_hit(&ray, |r, i| {
                    any = rt[i as usize].intersect(r) < r.tmax;
                    if any {
                        Visit::Stop
                    } else {
                        Visit::Continue
                    }
                });
                assert_eq!(any, expected.is_some(), "any hit, ray {k}");
                rays.push((ray, expected));
            }
            // The same rays in packets of every size, neighbours in the sequence (incoherent)
            // and a fan of close directions (coherent, as a LiDAR ring's).
            for lanes in 1..=PACKET {
                for (p, chunk) in rays.chunks(lanes).enumerate() {
                    let packet: [Ray; PACKET] =
                        std::array::from_fn(|k| chunk[k.min(chunk.len() - 1)].0);
                    // All the lanes, then every other one (a sparse mask).
                    for mask in [
                        (1u32 << chunk.len()) - 1,
                        0b0101_0101 & ((1 << chunk.len()) - 1),
                    ] {
                        let got =
                            bvh.closest_hit_packet(&packet, mask, &[None; PACKET], |i, a, t| {
                                lane_by_lane(&rt, &packet, i, a, t)
                            });
                        for k in 0..PACKET {
                            let expected = if mask & (1 << k) != 0 {
                                chunk[k].1
                            } else {
                                None
                            };
                            assert_eq!(got[k], expected, "packet {p} of {lanes}, lane {k}");
                        }
                    }
                }
            }
            for fan in 0..200 {
                let o = vec3a(
                    rng.range(-100.0, 100.0) as f32,
                    rng.range(-5.0, 5.0) as f32,
                    1.7,
                );
                let (az, el) = (rng.range(-3.2, 3.2), rng.range(-0.4, 0.05));
                let packet: [Ray; PACKET] = std::array::from_fn(|k| {
                    let a = (az + 0.003 * k as f64) as f32;
                    let d = vec3a(
                        a.cos() * (el as f32).cos(),
                        a.sin() * (el as f32).cos(),
                        el as f32,
                    );
                    Ray::new(o, d, 0.0, 200.0)
                });
                let got = bvh.closest_hit_packet(&packet, 0xff, &[None; PACKET], |i, a, t| {
                    lane_by_lane(&rt, &packet, i, a, t)
                });
                for (k, ray) in packet.iter().enumerate() {
                    assert_eq!(got[k], brute_force(&rt, ray), "fan {fan}, lane {k}");
                }
            }
            assert!(ties > 100, "the coplanar copies must tie ({ties})");
            assert!(hits > 3000, "most rays must hit ({hits})");
        }
    }

    #[test]
    fn a_plane_at_a_known_distance_and_a_single_triangle() {
        let t = Triangle {
            v0: vec3a(-1.0, -1.0, 5.0),
            v1: vec3a(1.0, -1.0, 5.0),
            v2: vec3a(0.0, 1.0, 5.0),
        };
        let (bvh, rt) = build(&[t], BvhBuildParams::medium_build());
        let up = Ray::new(Vec3A::ZERO, Vec3A::Z, 0.0, f32::INFINITY);
        let hit = bvh.closest_hit(&up, |r, i| rt[i as usize].intersect(r));
        assert_eq!(hit, Some((5.0, 0)));
        let short = Ray::new(Vec3A::ZERO, Vec3A::Z, 0.0, 4.0);
        assert_eq!(
            bvh.closest_hit(&short, |r, i| rt[i as usize].intersect(r)),
            None
        );
        let down = Ray::new(Vec3A::ZERO, -Vec3A::Z, 0.0, f32::INFINITY);
        assert_eq!(
            bvh.closest_hit(&down, |r, i| rt[i as usize].intersect(r)),
            None
        );
    }

    #[test]
    fn vector_and_lane_by_lane_slab_tests_agree() {
        let mut rng = Rng::for_index(12, 0, 0);
        let mut r = |lo: f64, hi: f64| rng.range(lo, hi) as f32;
        for k in 0..2000 {
            let mut node = Node8::EMPTY;
            for c in 0..(k % 8 + 1) {
                for a in 0..3 {
                    let (x, e) = (r(-20.0, 20.0), r(0.0, 5.0));
                    node.planes[2 * a][c] = x;
                    node.planes[2 * a + 1][c] = x + e;
                }
            }
            let mut d = Vec3A::new(r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0));
            if k % 5 == 0 {
                d.x = 0.0;
            }
            let ray = Ray::new(
                Vec3A::new(r(-30.0, 30.0), r(-30.0, 30.0), r(-5.0, 5.0)),
                d,
                0.0,
                40.0,
            );
            let slabs = RaySlabs::new(&ray);
            let (near, mask) = slabs.test_portable(&node, 35.0);
            let (near_v, mask_v) = slabs.test(&node, 35.0);
            assert_eq!(mask, mask_v, "case {k}");
            for c in 0..8 {
                if mask & (1 << c) != 0 {
                    assert_eq!(near[c], near_v[c], "case {k}, child {c}");
                }
            }
            assert_eq!(mask >> (k % 8 + 1), 0, "empty slots never pass");
        }
    }

    #[test]
    fn a_deep_stack_spills_without_losing_entries() {
        let mut s = TraversalStack::new();
        for i in 0..(INLINE_STACK as u32 + 50) {
            s.push((i, i as f32));
        }
        for i in (0..(INLINE_STACK as u32 + 50)).rev() {
            assert_eq!(s.pop(), Some((i, i as f32)));
        }
        assert_eq!(s.pop(), None);
    }
}
