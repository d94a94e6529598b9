// Closest-hit ray casting against one BVH2 of world-space triangles (crates/sim/src/render/gpu.rs).
// One invocation per ray; a per-invocation stack, nearer child first.

struct Node {
    // xyz: box minimum; w: primitive count (bit pattern of a u32; 0 = inner node).
    lo: vec4<f32>,
    // xyz: box maximum; w: first child (inner) or first triangle (leaf), as a u32.
    hi: vec4<f32>,
}

struct Tri {
    v0: vec4<f32>,
    e1: vec4<f32>,
    e2: vec4<f32>,
}

struct RayIn {
    // xyz: origin; w: tmin.
    origin: vec4<f32>,
    // xyz: direction; w: tmax.
    dir: vec4<f32>,
}

struct Params {
    count: u32,
    // Invocations per row of the dispatch grid (x groups x 64).
    row: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<storage, read> nodes: array<Node>;
@group(0) @binding(1) var<storage, read> tris: array<Tri>;
@group(0) @binding(2) var<storage, read> rays: array<RayIn>;
@group(0) @binding(3) var<storage, read_write> hits: array<f32>;
@group(0) @binding(4) var<uniform> params: Params;

const NO_HIT: f32 = 3.0e38;

// Entry distance of the ray into the box within [tmin, tmax], or NO_HIT.
fn box_entry(o: vec3<f32>, inv_d: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>, tmin: f32, tmax: f32) -> f32 {
    let t0 = (lo - o) * inv_d;
    let t1 = (hi - o) * inv_d;
    let near = max(max(min(t0.x, t1.x), min(t0.y, t1.y)), max(min(t0.z, t1.z), tmin));
    let far = min(min(max(t0.x, t1.x), max(t0.y, t1.y)), min(max(t0.z, t1.z), tmax));
    return select(NO_HIT, near, near <= far);
}

// Moller-Trumbore: the hit distance within [tmin, tmax], or NO_HIT.
fn triangle_hit(o: vec3<f32>, d: vec3<f32>, t: Tri, tmin: f32, tmax: f32) -> f32 {
    let p = cross(d, t.e2.xyz);
    let det = dot(t.e1.xyz, p);
    if (abs(det) < 1e-12) {
        return NO_HIT;
    }
    let inv = 1.0 / det;
    let s = o - t.v0.xyz;
    let u = dot(s, p) * inv;
    if (u < 0.0 || u > 1.0) {
        return NO_HIT;
    }
    let q = cross(s, t.e1.xyz);
    let v = dot(d, q) * inv;
    if (v < 0.0 || u + v > 1.0) {
        return NO_HIT;
    }
    let dist = dot(t.e2.xyz, q) * inv;
    return select(NO_HIT, dist, dist >= tmin && dist <= tmax);
}

// A direction component of exactly zero would divide by zero: a tiny one of the same slab
// answer instead.
fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let tiny = vec3<f32>(1e-30);
    let nz = select(d, select(-tiny, tiny, d >= vec3<f32>(0.0)), abs(d) < tiny);
    return 1.0 / nz;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.y * params.row + gid.x;
    if (i >= params.count) {
        return;
    }
    let r = rays[i];
    let o = r.origin.xyz;
    let d = r.dir.xyz;
    let tmin = r.origin.w;
    let inv_d = safe_inverse(d);
    var best = r.dir.w;
    var found = false;
    var stack: array<u32, 64>;
    var sp = 0u;
    if (box_entry(o, inv_d, nodes[0].lo.xyz, nodes[0].hi.xyz, tmin, best) < NO_HIT) {
        stack[0] = 0u;
        sp = 1u;
    }
    while (sp > 0u) {
        sp = sp - 1u;
        let n = nodes[stack[sp]];
        if (box_entry(o, inv_d, n.lo.xyz, n.hi.xyz, tmin, best) >= NO_HIT) {
            continue;
        }
        let count = bitcast<u32>(n.lo.w);
        let first = bitcast<u32>(n.hi.w);
        if (count > 0u) {
            for (var k = 0u; k < count; k = k + 1u) {
                let t = triangle_hit(o, d, tris[first + k], tmin, best);
                if (t < best) {
                    best = t;
                    found = true;
                }
            }
        } else {
            let a = nodes[first];
            let b = nodes[first + 1u];
            let ta = box_entry(o, inv_d, a.lo.xyz, a.hi.xyz, tmin, best);
            let tb = box_entry(o, inv_d, b.lo.xyz, b.hi.xyz, tmin, best);
            // Push the farther first so the nearer is visited first. The host refuses trees
            // deeper than 62 levels, so the stack (at most one entry per level, plus one)
            // never fills; the bounds checks only keep the indexing in range.
            if (ta < NO_HIT && tb < NO_HIT && sp + 2u <= 64u) {
                if (ta < tb) {
                    stack[sp] = first + 1u;
                    stack[sp + 1u] = first;
                } else {
                    stack[sp] = first;
                    stack[sp + 1u] = first + 1u;
                }
                sp = sp + 2u;
            } else if (ta < NO_HIT && sp < 64u) {
                stack[sp] = first;
                sp = sp + 1u;
            } else if (tb < NO_HIT && sp < 64u) {
                stack[sp] = first + 1u;
                sp = sp + 1u;
            }
        }
    }
    hits[i] = select(0.0, best, found);
}
